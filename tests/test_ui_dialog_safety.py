"""Dialogs that move the bed or record an answer have no default button, and an e-stop answers
every pending confirmation "no" (issue 14, items 1-2; Pilot, real Engine, fast sim clock):
- the Shake confirmation and the response dialog: Enter does nothing, only y / t b s (or a click);
- F1 while "Place the PBR ... Shake (y)" is up: the fault dialog replaces it, and after the
  acknowledge no Shake dialog is left and y shakes nothing."""

from __future__ import annotations

import asyncio

from shakebot_tui.engine.api import Home, State
from shakebot_tui.storage.session import read_trials
from shakebot_tui.ui.screens.fault import FaultScreen
from shakebot_tui.ui.screens.modals import ConfirmScreen, ResponseScreen
from shakebot_tui.ui.screens.session import SessionScreen
from shakebot_tui.ui.testing import close_sim_app, on_screen, quick_rig_file, sim_app, wait_for


async def _session_plan(pilot, app, name: str) -> SessionScreen:
    app.open_screen("session")
    scr = await on_screen(pilot, SessionScreen)
    inp = scr.query_one("#spec-name")
    inp.focus()
    inp.value = name
    assert scr.start_session()
    assert await wait_for(pilot, lambda: scr.view == "plan")
    app.submit(Home())
    assert await wait_for(pilot, lambda: app.engine.wait_idle(0) and app.snapshot.homed, 30)
    for wid, text in (("pga", "0.2"), ("kappa", "0.1")):
        f = scr.query_one(f"#{wid}")
        f.focus()
        f.value = text
    await pilot.pause()
    return scr


def test_enter_neither_shakes_nor_records_an_answer(tmp_path):
    async def go() -> None:
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path))
        try:
            async with app.run_test(size=(100, 30)) as pilot:
                scr = await _session_plan(pilot, app, "enter")
                scr.action_run_trial()
                dialog = await on_screen(pilot, ConfirmScreen)
                assert app.focused is None
                await pilot.press("enter")
                await pilot.pause(0.2)
                assert app.screen is dialog and app.snapshot.state != State.RUNNING
                await pilot.press("y")
                assert await wait_for(pilot, lambda: isinstance(app.screen, ResponseScreen), 60)
                assert app.focused is None
                await pilot.press("enter")
                await pilot.pause(0.2)
                assert isinstance(app.screen, ResponseScreen)
                await pilot.press("b")
                folder = app.engine.session.path
                assert await wait_for(pilot, lambda: read_trials(folder)
                                      and read_trials(folder)[0]["response"] == "balanced", 10)
                app.action_report()                      # the report shows the answer just entered
                assert await wait_for(pilot, lambda: type(app.screen).__name__ == "ReportScreen", 5)
                assert app.screen.row["response"] == "balanced"
        finally:
            close_sim_app(app)

    asyncio.run(go())


def test_an_estop_answers_the_pending_shake_confirmation_no(tmp_path):
    async def go() -> None:
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path))
        try:
            async with app.run_test(size=(80, 24)) as pilot:
                scr = await _session_plan(pilot, app, "estop")
                scr.action_run_trial()
                await on_screen(pilot, ConfirmScreen)
                await pilot.press("f1")
                assert await on_screen(pilot, FaultScreen, 10)
                assert not any(isinstance(s, ConfirmScreen) for s in app.screen_stack)
                app.screen.query_one("#ack").press()
                assert await wait_for(pilot, lambda: app.engine.state != State.FAULTED
                                      and not isinstance(app.screen, FaultScreen), 10)
                assert app.screen is scr                 # no Shake dialog came back
                await pilot.press("y")
                await pilot.pause(0.5)
                assert app.snapshot.state != State.RUNNING
                assert not (app.engine.session.path / "trials.csv").exists() or not read_trials(app.engine.session.path)
        finally:
            close_sim_app(app)

    asyncio.run(go())
