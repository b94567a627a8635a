"""The session screen's letter keys (a abort, m last report) reach their actions while a number
field of the trial form has the focus - which it always has in the plan view, and during a trial on
a big terminal, where the gauges sit beside the form (the Input used to swallow 'a' and 'm' as text).
The rig clock is paced by the test (PacedClock): the trial is mid-motion when 'a' is pressed
however long the key press takes."""

from __future__ import annotations

import asyncio

from shakebot_tui.engine.api import Home, State
from shakebot_tui.storage.session import read_trials
from shakebot_tui.ui.screens.modals import ConfirmScreen
from shakebot_tui.ui.screens.report import ReportScreen
from shakebot_tui.ui.screens.session import SessionScreen
from shakebot_tui.ui.testing import (close_sim_app, on_screen, quick_rig_file, run_virtual_until, sim_app,
                                     wait_for)


async def _set(pilot, widget_id: str, text: str) -> None:
    """Fill a field directly: on a big terminal the live panel keeps the app busy, so each Pilot key
    press waits ~2 s for an idle loop (only the keys under test are pressed)."""
    inp = pilot.app.screen.query_one(f"#{widget_id}")
    inp.focus()
    inp.value = text
    await pilot.pause()


def test_abort_and_report_keys_work_from_the_trial_form_on_a_big_terminal(tmp_path):
    async def go() -> None:
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path), paced=True)
        try:
            async with app.run_test(size=(160, 48)) as pilot:
                # getting there by direct calls (the session flow's keys have their own tests)
                app.open_screen("session")
                scr = await on_screen(pilot, SessionScreen)
                await _set(pilot, "spec-name", "keys")
                assert scr.start_session()
                assert await wait_for(pilot, lambda: scr.view == "plan")
                assert scr.big
                app.submit(Home())                       # homed on the free fast clock
                assert await wait_for(pilot, lambda: app.engine.wait_idle(0) and app.snapshot.homed, 30)
                # trial 1: a slow pulse (T = 6.3 s), aborted with 'a' while it shakes
                await _set(pilot, "pga", "0.015")
                await _set(pilot, "kappa", "1")
                app.rig.clock.hold()
                scr.action_run_trial()
                assert await on_screen(pilot, ConfirmScreen)
                app.screen.action_answer(True)
                assert await run_virtual_until(pilot, lambda: app.snapshot.state == State.RUNNING
                                               and app.snapshot.trial_progress > 0.02, 40)
                assert app.snapshot.trial_progress < 0.5
                await pilot.pause(0)                     # the UI handles what those polls posted
                assert app.focused is scr.query_one("#pga")   # big terminal: the form keeps the focus
                await pilot.press("a")
                trials = app.engine.session.path / "trials.csv"
                # the bed is brought to rest in virtual time, then the row is written
                assert await run_virtual_until(pilot, lambda: trials.exists()
                                               and len(read_trials(app.engine.session.path)) == 1, 40)
                app.rig.clock.free()
                row = read_trials(app.engine.session.path)[0]
                assert row["outcome"] == "aborted" and row["reason"].startswith("operator abort")
                assert scr.query_one("#pga").value == "0.015"  # 'a' was not typed into the field
                table = scr.query_one("#trial-table")
                assert await wait_for(pilot, lambda: table.row_count == 1, 5)
                assert str(table.get_row_at(0)[-1]) == "aborted"   # not 'unknown'
                # the report of that trial is one key away from the form
                assert await wait_for(pilot, lambda: app.last_row is not None, 5)
                await pilot.pause(0.2)
                assert app.focused is scr.query_one("#pga")
                await pilot.press("m")
                assert await on_screen(pilot, ReportScreen, 5)
                app.screen.action_close()
                assert await wait_for(pilot, lambda: app.screen is scr)
                # digits still go into the field
                await pilot.press("end", "5")
                assert scr.query_one("#pga").value == "0.0155"
        finally:
            close_sim_app(app)

    asyncio.run(go())
