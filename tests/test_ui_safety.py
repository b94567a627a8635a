"""Safety in the console (Textual Pilot, real Engine, simulated rig on a clock the test paces, so
the trial is mid-motion while the test acts however long that takes): the e-stop works from an
input inside a modal (F1 in the command palette) and by Esc Esc over a modal; quitting is refused
while the bed moves; the fault must be acknowledged."""

from __future__ import annotations

import asyncio

from textual import events

from shakebot_tui.engine import api
from shakebot_tui.engine.api import State
from shakebot_tui.storage.session import read_trials
from shakebot_tui.ui.screens.fault import FaultScreen
from shakebot_tui.ui.screens.modals import ConfirmScreen
from shakebot_tui.ui.testing import (close_sim_app, on_screen, quick_rig_file, run_virtual_until,
                                     screen_text, sim_app, wait_for)


async def _start_long_trial(pilot, app) -> None:
    """Home (free fast clock), then run a slow cosine pulse (T = 6.3 s) on the held clock up to 2 %
    of it: the trial stays there, RUNNING, until the test lets virtual time run again."""
    app.engine.submit(api.Home())
    assert await wait_for(pilot, lambda: app.engine.wait_idle(0) and app.snapshot.homed, 30)
    app.rig.clock.hold()
    app.engine.submit(api.RunTrial(api.MotionRequest("pulse", pga_g=0.015, pgv_pga_s=1.0),
                                   accept_nominal=True))
    assert await run_virtual_until(pilot, lambda: app.snapshot.state == State.RUNNING
                                   and app.snapshot.trial_progress > 0.02, 40)
    assert app.snapshot.trial_progress < 0.5
    await pilot.pause(0)


async def _faults_at_once(pilot, app) -> None:
    """The e-stop stops the step output at once (nothing queued, before the worker wakes); the
    engine enters FAULTED at its next check, within one chunk of rig time."""
    assert app.rig.steps.queued_until() <= app.rig.clock.now()
    assert await run_virtual_until(pilot, lambda: app.engine.state == State.FAULTED, 0.5)


def _assert_stopped(app) -> None:
    """E-stopped: faulted on estop, and the step output emits nothing more over 0.2 s of rig time
    (the clock is freed first: the test thread advances it)."""
    snap = app.engine.telemetry.snapshot()
    assert snap.state == State.FAULTED and snap.fault.reason == "estop"
    app.rig.clock.free()
    n0 = app.rig.steps.steps_emitted()
    app.rig.clock.sleep(0.2)
    assert app.rig.steps.steps_emitted() == n0


async def _acknowledge(pilot, app) -> None:
    """The fault modal names the cause and stays up until acknowledged."""
    assert await on_screen(pilot, FaultScreen, 5)
    assert await wait_for(pilot, lambda: "Emergency stop" in screen_text(app), 10)
    await pilot.press("escape")
    await pilot.pause(0)
    assert isinstance(app.screen, FaultScreen)
    await pilot.press("enter")
    assert await wait_for(pilot, lambda: not isinstance(app.screen, FaultScreen), 10)
    assert app.engine.state in (State.IDLE, State.READY)
    rows = read_trials(app.engine.session.path)
    assert rows[-1]["outcome"] == "aborted"


def test_quit_refused_then_estop_from_the_palette_input(tmp_path):
    async def go() -> None:
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path), paced=True)
        try:
            async with app.run_test(size=(80, 24)) as pilot:
                await _start_long_trial(pilot, app)
                await pilot.press("ctrl+q")              # refused while the bed moves
                await pilot.pause(0)
                assert app.is_running and app.engine.state == State.RUNNING
                assert any("Quit refused" in (n.title or "") for n in app._notifications)
                await pilot.press("ctrl+p")              # the command palette: a modal with an Input
                assert await wait_for(pilot, lambda: app.screen.is_modal)
                assert type(app.focused).__name__ == "CommandInput"
                assert app.engine.state == State.RUNNING
                await pilot.press("f1")
                await _faults_at_once(pilot, app)
                _assert_stopped(app)
                await _acknowledge(pilot, app)
                await pilot.press("ctrl+q")              # stopped: quitting is allowed now
                assert await wait_for(pilot, lambda: not app.is_running, 5)
        finally:
            close_sim_app(app)

    asyncio.run(go())


def test_estop_by_escape_escape_over_a_modal(tmp_path):
    async def go() -> None:
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path), paced=True)
        try:
            async with app.run_test(size=(80, 24)) as pilot:
                await _start_long_trial(pilot, app)
                app.push_screen(ConfirmScreen("Question", "a modal over the running trial"))
                assert await on_screen(pilot, ConfirmScreen)
                assert app.engine.state == State.RUNNING
                # a quick double press: both keys arrive together, as from a terminal
                app.post_message(events.Key("escape", None))
                app.post_message(events.Key("escape", None))
                assert await wait_for(pilot, lambda: app.engine.stop_event.is_set(), 10)
                await _faults_at_once(pilot, app)
                _assert_stopped(app)
                await _acknowledge(pilot, app)
        finally:
            close_sim_app(app)

    asyncio.run(go())
