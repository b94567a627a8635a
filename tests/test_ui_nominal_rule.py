"""One rule for the nominal calibration (issue 14 item 7): every dialog that shakes the bed says the
same words when the rig has no saved calibration (and the trial's row records it), whichever
screen it comes from; the clock flags are the same on every command."""

from __future__ import annotations

import asyncio

import pytest

from shakebot_tui.cli import build_parser
from shakebot_tui.ui.screens.modals import ConfirmScreen
from shakebot_tui.ui.screens.profile import ProfileScreen
from shakebot_tui.ui.testing import close_sim_app, on_screen, quick_rig_file, sim_app
from shakebot_tui.ui.text import NOMINAL_NOTE
from test_ui_dialog_safety import _session_plan
from test_ui_experiments import PROFILE


def _body(app) -> str:
    return str(app.screen.body_text)


def test_the_pbr_and_profile_dialogs_say_the_same_about_nominal_values(tmp_path):
    (tmp_path / "profiles").mkdir()
    (tmp_path / "profiles" / "ui-three.toml").write_text(PROFILE)

    async def go() -> None:
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path))
        try:
            async with app.run_test(size=(100, 30)) as pilot:
                assert app.snapshot.calibration_nominal
                scr = await _session_plan(pilot, app, "nominal")
                scr.action_run_trial()
                await on_screen(pilot, ConfirmScreen)
                pbr = _body(app)
                await pilot.press("n")
                app.open_screen("profile")
                prof = await on_screen(pilot, ProfileScreen)
                prof.choose(prof.files[[p.name for p in prof.files].index("ui-three.toml")])
                prof.start()
                await on_screen(pilot, ConfirmScreen, 30)
                profile = _body(app)
                await pilot.press("n")
        finally:
            close_sim_app(app)
        assert NOMINAL_NOTE in pbr and NOMINAL_NOTE in profile

    asyncio.run(go())


@pytest.mark.parametrize("argv", [["console"], ["run-motion", "pulse"], ["run", "p.toml"], ["calibrate"]])
def test_every_rig_command_takes_both_clock_flags(argv):
    parser, _ = build_parser()
    for flag in ("--fast", "--realtime"):
        extra = ["--pga", "0.1", "--pgv-pga", "0.1"] if argv[0] == "run-motion" else []
        ns = parser.parse_args([*argv, *extra, flag])
        assert getattr(ns, flag[2:]) is True
