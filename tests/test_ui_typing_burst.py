"""Keys typed in one burst land in the field they were typed for (issue 14 item 13): Tab,
shift+Tab and a form's Enter move the focus in the app's key dispatch (priority bindings), before
the next key is forwarded. Keys are posted without waiting (ui.testing.key_burst), as tmux or a
fast typist over SSH deliver them; Pilot.press waits for each key and would hide the race."""

from __future__ import annotations

import asyncio
import shutil

from drivers.rigconfig import PROFILES_DIR
from shakebot_tui.ui.screens.modals import ConfirmScreen
from shakebot_tui.ui.screens.session import SessionScreen
from shakebot_tui.ui.testing import (close_sim_app, key_burst, lesson_first_vote, on_screen, quick_rig_file,
                                     sim_app, wait_for)


def test_a_burst_across_the_specimen_fields_fills_each_field(tmp_path):
    async def go():
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path))
        try:
            async with app.run_test(size=(80, 24)) as pilot:
                app.open_screen("session")
                scr = await on_screen(pilot, SessionScreen)
                name = scr.query_one("#spec-name")
                name.focus()
                await pilot.pause()
                for f in ("spec-mass", "spec-yaw"):
                    scr.query_one(f"#{f}").value = ""
                key_burst(app, ["g", "r", "a", "n", "i", "t", "e", "tab", "0", ".", "7", "tab", "1", "5",
                                "tab", "2", "0", "tab", "8", "0"])
                assert await wait_for(pilot, lambda: scr.query_one("#spec-h").value == "80", 5)
                values = {f: scr.query_one(f"#{f}").value for f in
                          ("spec-name", "spec-mass", "spec-yaw", "spec-b", "spec-h")}
        finally:
            close_sim_app(app)
        assert values == {"spec-name": "granite", "spec-mass": "0.7", "spec-yaw": "15",
                          "spec-b": "20", "spec-h": "80"}

    asyncio.run(go())


def test_a_burst_of_votes_with_enter_between_fills_both_tallies(tmp_path):
    (tmp_path / "profiles").mkdir()
    shutil.copy(PROFILES_DIR / "classroom-lesson.toml", tmp_path / "profiles" / "lesson.toml")

    async def go():
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path))
        try:
            async with app.run_test(size=(80, 24)) as pilot:
                scr = await lesson_first_vote(pilot)
                key_burst(app, ["1", "4", "enter", "1", "1", "enter"])
                assert await on_screen(pilot, ConfirmScreen, 5)
                votes = scr.votes
        finally:
            close_sim_app(app)
        assert votes is not None and (votes.toppled, votes.balanced) == (14, 11)

    asyncio.run(go())
