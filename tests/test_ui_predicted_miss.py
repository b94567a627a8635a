"""A motion the identified table is predicted to miss is offered, not refused (issue 23; on a rig
whose [fidelity] shaping = false, so the shipped plant's 0.05 g pulse misses): the PBR
form shows the prediction and the miss, Run is enabled, the place-the-PBR dialog (no default
button) says what shaking accepts, and the trial row keeps the prediction made before the shake.
A motion within the tolerance is shown with its prediction and asks nothing more."""

from __future__ import annotations

import asyncio
import dataclasses

from shakebot_tui.calibration.record import CalibrationRecord, Fit
from shakebot_tui.motion.dynamics import PlantModel
from shakebot_tui.storage.session import read_trials
from shakebot_tui.ui.screens.modals import ConfirmNoDefaultScreen, ResponseScreen
from shakebot_tui.ui.testing import close_sim_app, quick_rig_file, screen_text, sim_app, wait_for
from test_ui_session import _type, start_session   # typing into a field key by key, as an operator would

PLANT = PlantModel(30.0, 0.06, 0.004, backlash_m=3e-5)   # the shipped sim's truth, as identified


def _app(tmp_path):
    from drivers.rigconfig import load_rig

    rig_file = quick_rig_file(tmp_path)
    rig_file.write_text(rig_file.read_text().replace("shaping = true ", "shaping = false"))   # 0.05 g misses
    cfg = load_rig(rig_file)
    step = Fit(value=cfg.mechanics.step_m * 1.0037, residuals=(0.0,) * 3, samples=3, tolerance_m=5e-4)
    cal = dataclasses.replace(CalibrationRecord.nominal_for(cfg).updated(step=step), dynamics=PLANT)
    return sim_app(tmp_path, rig_file=rig_file, calibration=cal)


def test_a_predicted_miss_is_shown_confirmed_without_a_default_and_recorded(tmp_path):
    async def go() -> None:
        app = _app(tmp_path)
        try:
            async with app.run_test(size=(80, 24)) as pilot:
                app.replace_engine()
                scr = await start_session(pilot, "granite A")
                await _type(pilot, "pga", "0.05")
                await _type(pilot, "kappa", "0.1")
                assert await wait_for(pilot, lambda: scr.preview is not None and scr.preview.miss is not None, 10)
                text = " ".join(str(scr.query_one("#verdict").render()).split())
                assert "envelope passes" in text and "predicted PGA +" in text and "Run asks you to accept" in text
                assert "Run asks you" in screen_text(app)          # on screen at 80x24
                assert not scr.query_one("#run-btn").disabled
                await pilot.press("enter")
                assert await wait_for(pilot, lambda: isinstance(app.screen, ConfirmNoDefaultScreen), 10)
                assert await wait_for(pilot, lambda: "accepts that (recorded)" in screen_text(app)
                                      and "predicted to miss: PGA +" in screen_text(app)
                                      and "Better: " in screen_text(app) and "Shake (y)" in screen_text(app), 10)
                await pilot.press("enter")                 # no default button: Enter does not shake
                await pilot.pause()
                assert isinstance(app.screen, ConfirmNoDefaultScreen)
                await pilot.press("y")
                assert await wait_for(pilot, lambda: isinstance(app.screen, ResponseScreen), 60)
                await pilot.press("b")
                assert await wait_for(pilot, lambda: app.screen is scr)
                row = read_trials(scr._session_dir())[-1]
                assert row["outcome"] == "completed" and row["predicted_fidelity"].startswith("miss accepted: PGA")
                assert row["predicted_pga_error"] > 0.03
                # within the tolerance: the prediction is shown, nothing else is asked
                await _type(pilot, "pga", "0.6")
                await _type(pilot, "kappa", "0.03")
                assert await wait_for(pilot, lambda: scr.preview is not None and scr.preview.ok
                                      and scr.preview.miss is None and scr.preview.predicted is not None, 10)
                text = " ".join(str(scr.query_one("#verdict").render()).split())
                assert "predicted PGA" in text and "accept" not in text
        finally:
            close_sim_app(app)

    asyncio.run(go())
