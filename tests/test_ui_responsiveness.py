"""Responsiveness as behaviour, on the virtual clock (the timing figures - first screen time, gauge
refresh rate and underruns in real time - are `shakebot bench --only ui`): the first screen is up
and usable while the rig is still opening (the opener is held until the test releases it), and while
a trial runs every telemetry poll refreshes the gauges with the engine's live values; the streamed
motion never underruns (engine counters and the saved trial row)."""

from __future__ import annotations

import asyncio
import threading

from shakebot_tui.engine.api import Home, State
from shakebot_tui.storage.session import read_trials
from shakebot_tui.ui.screens.home import HomeScreen
from shakebot_tui.ui.screens.modals import ConfirmScreen, ResponseScreen
from shakebot_tui.ui.screens.session import SessionScreen
from shakebot_tui.ui.testing import (close_sim_app, on_screen, quick_rig_file, run_virtual, screen_text,
                                     sim_app, wait_for)
from shakebot_tui.ui.widgets.gauge import Gauge
from shakebot_tui.ui.widgets.runpanel import RunPanel


def test_first_screen_comes_up_before_the_rig_opens(tmp_path):
    """The rig opens on a worker thread after the first screen: with the opener held, the home
    screen is up, says the rig is opening and refuses to open a screen; released, it shows the rig."""
    entered, release = threading.Event(), threading.Event()
    held_until_released: list[bool] = []

    def before_open() -> None:
        entered.set()
        held_until_released.append(release.wait(60))

    async def go():
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path), lazy=True, before_open=before_open)
        try:
            async with app.run_test(size=(80, 24)) as pilot:
                assert await on_screen(pilot, HomeScreen, 30)
                assert await wait_for(pilot, entered.is_set, 30)   # the opener runs, and waits
                await pilot.pause()
                assert not app.connected and app.first_screen_s is not None
                assert "Opening the rig" in screen_text(app)
                await pilot.press("p")                            # no rig yet: a notice, no screen
                assert isinstance(app.screen, HomeScreen)
                assert any("still opening" in n.message for n in app._notifications)
                release.set()
                assert await wait_for(pilot, lambda: app.connected, 30)
                assert await wait_for(pilot, lambda: "Opening the rig" not in screen_text(app), 10)
                assert "Accelerometer" in screen_text(app)
                assert app.engine.alive
        finally:
            release.set()
            close_sim_app(app)
        assert held_until_released == [True]   # opened because the test released it, not by timeout

    asyncio.run(go())


def test_gauges_follow_every_poll_of_a_trial_on_the_virtual_clock(tmp_path):
    """The rig clock advances 1/poll_hz per telemetry poll (PacedClock): during the trial's RUNNING
    state every poll refreshes the velocity gauge with the engine's value, so the gauge's update
    count is at least the trial's virtual duration x poll_hz, and it sees the pulse's peak."""
    rig_file = quick_rig_file(tmp_path)

    async def go():
        app = sim_app(tmp_path, rig_file=rig_file, paced=True)
        try:
            async with app.run_test(size=(80, 24)) as pilot:
                assert await on_screen(pilot, HomeScreen, 10)
                app.submit(Home())                      # homed first, on the free fast clock
                assert await wait_for(pilot, lambda: app.engine.wait_idle(0) and app.snapshot.homed, 30)
                await pilot.press("p")
                scr = await on_screen(pilot, SessionScreen)
                scr.query_one("#spec-name").value = "speed"
                await pilot.press("enter")
                assert await wait_for(pilot, lambda: scr.view == "plan")
                await pilot.press("enter")
                assert await on_screen(pilot, ConfirmScreen)
                app.rig.clock.hold()
                await pilot.press("y")
                gauge = scr.query_one(RunPanel).query_one("#gauge-v", Gauge)
                tick = 1.0 / app.poll_hz
                running: list[tuple[float, int]] = []   # (virtual t, gauge updates) per RUNNING poll
                shown: list[tuple[float | None, float]] = []   # (gauge value, engine velocity)
                for _ in range(2000):                   # 133 s of virtual time at most
                    assert await run_virtual(pilot, tick)
                    snap = app.snapshot
                    if snap.state == State.RUNNING:
                        running.append((snap.t, gauge.updates))
                        shown.append((gauge.value, snap.velocity_mps))
                    if isinstance(app.screen, ResponseScreen):
                        break
                assert isinstance(app.screen, ResponseScreen)
                stream = (app.last_report or {}).get("stream") or {}
                row = app.last_row
                await pilot.press("b")
        finally:
            close_sim_app(app)
        (ta, ua), (tb, ub) = running[0], running[-1]
        assert tb - ta > 1.0      # baseline + 0.63 s pulse + settle, virtual seconds
        assert ub - ua >= int((tb - ta) * app.poll_hz) - 1, (ub - ua, tb - ta)
        assert all(g == v for g, v in shown)     # the gauge shows the snapshot of that poll
        peak = max(abs(v) for _, v in shown)
        # sampled at poll_hz the half-sine velocity of the pulse still shows > 90 % of its peak
        assert peak > 0.8 * row["desired_pgv_mps"], (peak, row["desired_pgv_mps"])
        assert row["outcome"] == "completed"
        # the engine's counters for the streamed motion: no underrun, no late chunk, queue never dry
        assert row["underruns"] == 0 and row["min_queued_s"] > 0.0
        assert stream.get("underruns") == 0 and stream.get("late_chunks") == 0
        assert read_trials(app.engine.session.path)[-1]["underruns"] == 0

    asyncio.run(go())
