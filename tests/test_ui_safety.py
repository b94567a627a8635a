"""Safety in the console (Textual Pilot, real Engine, simulated rig on the virtual clock, the worker
held mid-motion by a chunk hook so there is time to act whatever the machine's load): the e-stop
works from an input inside a modal (F1 in the command palette) and by Esc Esc over a modal;
quitting is refused while the bed moves; the fault must be acknowledged."""

from __future__ import annotations

import asyncio
import threading

from textual import events

from shakebot_tui.engine import api
from shakebot_tui.engine.api import State
from shakebot_tui.storage.session import read_trials
from shakebot_tui.ui.screens.fault import FaultScreen
from shakebot_tui.ui.screens.modals import ConfirmScreen
from shakebot_tui.ui.testing import close_sim_app, on_screen, quick_rig_file, screen_text, sim_app, wait_for


async def _start_long_trial(pilot, app) -> threading.Event:
    """Home and run a slow cosine pulse (T = 6.3 s); the worker waits mid-motion in a chunk hook
    until the returned gate is set (virtual time stands still meanwhile: no step plays late)."""
    gate = threading.Event()

    def hold(info) -> None:
        if info.phase == "motion" and info.progress > 0.02:
            gate.wait(60)
    app.engine.add_chunk_hook(hold)
    app.engine.submit(api.Home())
    app.engine.submit(api.RunTrial(api.MotionRequest("pulse", pga_g=0.015, pgv_pga_s=1.0),
                                   accept_nominal=True))
    assert await wait_for(pilot, lambda: app.snapshot.state == State.RUNNING and
                          app.snapshot.trial_progress > 0.02, 30)
    return gate


def _assert_stopped(app) -> None:
    """E-stopped: faulted on estop, and the step output emits nothing more."""
    snap = app.engine.telemetry.snapshot()
    assert snap.state == State.FAULTED and snap.fault.reason == "estop"
    n0 = app.rig.steps.steps_emitted()
    app.rig.clock.sleep(0.2)
    assert app.rig.steps.steps_emitted() == n0


async def _acknowledge(pilot, app) -> None:
    """The fault modal names the cause and stays up until acknowledged."""
    assert await on_screen(pilot, FaultScreen, 5)
    await pilot.pause(0.1)
    assert "Emergency stop" in screen_text(app)
    await pilot.press("escape")
    await pilot.pause(0.1)
    assert isinstance(app.screen, FaultScreen)
    await pilot.press("enter")
    assert await wait_for(pilot, lambda: not isinstance(app.screen, FaultScreen), 10)
    assert app.engine.state in (State.IDLE, State.READY)
    rows = read_trials(app.engine.session.path)
    assert rows[-1]["outcome"] == "aborted"


def test_quit_refused_then_estop_from_the_palette_input(tmp_path):
    async def go() -> None:
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path))
        try:
            async with app.run_test(size=(80, 24)) as pilot:
                gate = await _start_long_trial(pilot, app)
                await pilot.press("ctrl+q")              # refused while the bed moves
                await pilot.pause(0.1)
                assert app.is_running and app.engine.state == State.RUNNING
                assert any("Quit refused" in (n.title or "") for n in app._notifications)
                await pilot.press("ctrl+p")              # the command palette: a modal with an Input
                assert await wait_for(pilot, lambda: app.screen.is_modal)
                assert type(app.focused).__name__ == "CommandInput"
                assert app.engine.state == State.RUNNING
                await pilot.press("f1")
                assert await wait_for(pilot, lambda: app.engine.stop_event.is_set(), 5)  # worker still held
                gate.set()
                assert await wait_for(pilot, lambda: app.engine.state == State.FAULTED, 5)
                _assert_stopped(app)
                await _acknowledge(pilot, app)
                await pilot.press("ctrl+q")              # stopped: quitting is allowed now
                assert await wait_for(pilot, lambda: not app.is_running, 5)
        finally:
            close_sim_app(app)

    asyncio.run(go())


def test_estop_by_escape_escape_over_a_modal(tmp_path):
    async def go() -> None:
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path))
        try:
            async with app.run_test(size=(80, 24)) as pilot:
                gate = await _start_long_trial(pilot, app)
                app.push_screen(ConfirmScreen("Question", "a modal over the running trial"))
                assert await on_screen(pilot, ConfirmScreen)
                assert app.engine.state == State.RUNNING
                # a quick double press: both keys arrive together, as from a terminal
                app.post_message(events.Key("escape", None))
                app.post_message(events.Key("escape", None))
                assert await wait_for(pilot, lambda: app.engine.stop_event.is_set(), 5)  # worker still held
                gate.set()
                assert await wait_for(pilot, lambda: app.engine.state == State.FAULTED, 5)
                _assert_stopped(app)
                await _acknowledge(pilot, app)
        finally:
            close_sim_app(app)

    asyncio.run(go())
