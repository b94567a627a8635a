"""Keys typed ahead reach the screen that was on top when they came: a double Enter in the trial
form (or keys an SSH link delivers together) must not stack a second "shake" confirmation, whose y
would shake the same motion again after the first (and which covered the live gauges meanwhile)."""

from __future__ import annotations

import asyncio

from textual import events

from shakebot_tui.ui.screens.modals import ConfirmScreen
from shakebot_tui.ui.screens.session import SessionScreen
from shakebot_tui.ui.testing import close_sim_app, on_screen, quick_rig_file, sim_app, wait_for


def _confirms(app) -> int:
    return sum(isinstance(s, ConfirmScreen) for s in app.screen_stack)


def test_a_double_enter_in_the_trial_form_asks_once(tmp_path):
    async def go() -> None:
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path))
        try:
            async with app.run_test(size=(80, 24)) as pilot:
                app.open_screen("session")
                scr = await on_screen(pilot, SessionScreen)
                scr.query_one("#spec-name").value = "typeahead"
                assert scr.start_session()
                assert await wait_for(pilot, lambda: scr.view == "plan")
                await pilot.pause(0.2)
                assert app.focused is scr.query_one("#pga")
                for _ in range(3):   # queued together, before the first is handled
                    app.post_message(events.Key("enter", "\r"))
                assert await wait_for(pilot, lambda: _confirms(app) >= 1)
                await pilot.pause(0.3)
                assert _confirms(app) == 1
                await pilot.press("n")                  # cancelled: nothing else is pending
                assert await wait_for(pilot, lambda: app.screen is scr)
                await pilot.pause(0.2)
                assert _confirms(app) == 0 and app.snapshot.trial_number == 0
        finally:
            close_sim_app(app)

    asyncio.run(go())
