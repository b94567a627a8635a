"""Profile replay and classroom mode in the console (Pilot, real Engine, fast sim clock)."""

from __future__ import annotations

import asyncio
import shutil

from drivers.rigconfig import PROFILES_DIR
from shakebot_tui.storage.session import read_trials
from shakebot_tui.ui.screens.classroom import ClassroomScreen
from shakebot_tui.ui.screens.modals import ConfirmScreen, ResponseScreen
from shakebot_tui.ui.screens.profile import ProfileScreen
from shakebot_tui.ui.testing import close_sim_app, on_screen, quick_rig_file, screen_text, sim_app, wait_for

PROFILE = """
kind = "experiment"
name = "ui three pulses"
[specimen]
name = "block"
mass_kg = 0.3
[[pulses]]
pga_g = 0.2
pgv_pga_s = 0.1
[[pulses]]
pga_g = 0.3
pgv_pga_s = 0.1
[[pulses]]
pga_g = 0.25
pgv_pga_s = 0.12
"""


def _info(scr) -> str:
    """The profile pane's text, unwrapped."""
    return str(scr.query_one("#profile-info").render()).replace("\n", " ")


async def _start_three(pilot):
    """Run profile (f) on ui-three.toml, started; returns its screen."""
    await pilot.press("f")
    scr = await on_screen(pilot, ProfileScreen)
    scr.choose(scr.files[[p.name for p in scr.files].index("ui-three.toml")])
    scr.start()
    return scr


async def _shake(pilot, app, key="b"):
    """The asked trial confirmed (y), shaken and answered (key)."""
    assert await on_screen(pilot, ConfirmScreen, 30)
    await pilot.press("y")
    assert await wait_for(pilot, lambda: isinstance(app.screen, ResponseScreen), 30)
    await pilot.press(key)


def test_profile_replay_plays_every_trial_and_records_answers(tmp_path):
    (tmp_path / "profiles").mkdir()
    (tmp_path / "profiles" / "ui-three.toml").write_text(PROFILE)
    answers = ["b", "t", "s"]

    async def go():
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path))
        try:
            async with app.run_test(size=(80, 24)) as pilot:
                await pilot.press("f")
                scr = await on_screen(pilot, ProfileScreen)
                idx = [p.name for p in scr.files].index("ui-three.toml")
                scr.choose(scr.files[idx])
                assert "3 trial(s) planned" in screen_text(app)
                scr.start()
                for key in answers:
                    assert await on_screen(pilot, ConfirmScreen, 30)
                    await pilot.press("y")
                    assert await wait_for(pilot, lambda: isinstance(app.screen, ResponseScreen), 30)
                    await pilot.press(key)
                assert await wait_for(pilot, lambda: scr.finished, 10)
                assert "finished: 3 trial(s) in the session" in _info(scr)
                folder = app.engine.session.path
                assert await wait_for(pilot, lambda: app.engine.wait_idle(0.01))
        finally:
            close_sim_app(app)
        rows = read_trials(folder)
        assert [(r["pga_g"], r["pgv_pga_s"]) for r in rows] == [(0.2, 0.1), (0.3, 0.1), (0.25, 0.12)]
        assert [r["response"] for r in rows] == ["balanced", "toppled", "unknown"]

    asyncio.run(go())


def test_a_profile_paused_and_started_again_goes_on_and_keeps_its_files(tmp_path):
    """Issue 14 item 6: 'n' at a trial pauses the run (it does not end it); Start goes on from that
    motion, never from trial 1; starting the finished profile again plays nothing more; the session
    keeps a profile.toml listing every trial and a [profile] section, and the summary counts the
    session's trials."""
    import tomllib

    from shakebot_tui.experiments.profile import load_profile

    (tmp_path / "profiles").mkdir()
    (tmp_path / "profiles" / "ui-three.toml").write_text(PROFILE)

    async def go():
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path))
        try:
            async with app.run_test(size=(100, 30)) as pilot:
                scr = await _start_three(pilot)
                await _shake(pilot, app)
                assert await on_screen(pilot, ConfirmScreen, 30)
                await pilot.press("n")                        # not now
                assert await wait_for(pilot, lambda: "paused before pulse PGA 0.3 g" in _info(scr), 10)
                assert not scr.finished
                scr.start()                                   # goes on with trial 2, not trial 1
                await _shake(pilot, app, "t")
                await _shake(pilot, app, "b")
                assert await wait_for(pilot, lambda: scr.finished, 10)
                assert "finished: 3 trial(s) in the session" in _info(scr)
                folder = app.engine.session.path
                assert await wait_for(pilot, lambda: app.engine.wait_idle(0.01))
                scr.start()                                   # all done: nothing is shaken again
                assert await wait_for(pilot, lambda: scr.finished, 10)
                await pilot.pause(0.3)
                assert not isinstance(app.screen, ConfirmScreen)
                assert app.engine.session.path == folder
        finally:
            close_sim_app(app)
        rows = read_trials(folder)
        assert [(r["pga_g"], r["pgv_pga_s"]) for r in rows] == [(0.2, 0.1), (0.3, 0.1), (0.25, 0.12)]
        assert [r["response"] for r in rows] == ["balanced", "toppled", "balanced"]
        saved = load_profile(folder / "profile.toml").planned_trials()
        assert [(m.pga_g, m.pgv_pga_s) for m in saved] == [(0.2, 0.1), (0.3, 0.1), (0.25, 0.12)]
        with open(folder / "session.toml", "rb") as fh:
            assert tomllib.load(fh)["profile"]["name"] == "ui three pulses"

    asyncio.run(go())


def test_shakebot_run_opens_the_console_on_the_given_profile_or_lesson(tmp_path):
    """`shakebot run PROFILE` (no --headless) = the console started on that profile's screen with it
    preselected, even when it lives outside profiles/ (e.g. a session's saved profile.toml)."""
    saved = tmp_path / "elsewhere" / "profile.toml"
    saved.parent.mkdir()
    saved.write_text(PROFILE)
    lesson = PROFILES_DIR / "classroom-lesson.toml"

    async def go(path, screen_cls):
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path), start_screen="profile"
                      if screen_cls is ProfileScreen else "classroom", start_profile=path)
        try:
            async with app.run_test(size=(80, 24)) as pilot:
                scr = await on_screen(pilot, screen_cls)
                assert scr.files[0] == path.resolve()
                if screen_cls is ProfileScreen:
                    assert "ui three pulses" in screen_text(app) and "3 trial(s) planned" in screen_text(app)
                else:
                    assert "classroom-lesson" in screen_text(app)
        finally:
            close_sim_app(app)

    asyncio.run(go(saved, ProfileScreen))
    asyncio.run(go(lesson, ClassroomScreen))


def test_a_profile_whose_next_trial_comes_under_another_screen_pauses(tmp_path):
    """A confirmation is only asked while its screen is on top (modals.ask: a typed-ahead key must
    not stack a second one). When an engine event leads to the next trial while another screen
    covers the profile (its report here), the run pauses at that motion instead of waiting for
    a dialog that never shows; Start goes on from it."""
    from shakebot_tui.ui.screens.report import ReportScreen

    (tmp_path / "profiles").mkdir()
    (tmp_path / "profiles" / "ui-three.toml").write_text(PROFILE)

    async def go():
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path))
        try:
            async with app.run_test(size=(100, 30)) as pilot:
                scr = await _start_three(pilot)
                await _shake(pilot, app)
                assert await on_screen(pilot, ConfirmScreen, 30)   # trial 2 asks
                await pilot.press("n")
                assert await wait_for(pilot, lambda: "paused before pulse PGA 0.3 g" in _info(scr), 10)
                app.push_screen(ReportScreen(dict(app.last_row or {})))
                assert await on_screen(pilot, ReportScreen, 10)
                scr.start()   # Start disabled, then the next trial asked: as a Refused event does
                await pilot.pause(0.2)
                assert not any(isinstance(s, ConfirmScreen) for s in app.screen_stack)
                assert "paused before pulse PGA 0.3 g" in _info(scr)
                assert not scr.query_one("#profile-start").disabled
                app.pop_screen()
                assert await wait_for(pilot, lambda: app.screen is scr, 10)
                scr.start()
                assert await on_screen(pilot, ConfirmScreen, 30)   # goes on: trial 2 asks again
        finally:
            close_sim_app(app)

    asyncio.run(go())
