"""The calibration wizard end to end, by keyboard, on the simulated rig (fast clock, camera on):
intrinsics -> step resolution -> sigma -> gamma, each run, accepted, then the record saved and put
in use. Checked against the simulator's hidden truth and by reloading the saved file."""

from __future__ import annotations

import asyncio

import pytest

from shakebot_tui.calibration.procedures import CalibrationSettings
from shakebot_tui.calibration.record import load_latest
from shakebot_tui.ui.screens.calibrate import STEPS, CalibrationScreen
from shakebot_tui.ui.testing import close_sim_app, on_screen, quick_rig_file, screen_text, sim_app, wait_for


def test_calibration_wizard_end_to_end(tmp_path):
    async def go():
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path, camera=True))
        app.calibration_settings = CalibrationSettings(samples=6, views=10, seed=3)
        try:
            async with app.run_test(size=(80, 24)) as pilot:
                await pilot.press("c")
                scr = await on_screen(pilot, CalibrationScreen)
                for step in STEPS:
                    # focus sits on this step's Run button: Enter runs it, Enter again accepts it
                    assert await wait_for(pilot, lambda: app.focused is not None
                                          and app.focused.id == f"run-{step.key}")
                    await pilot.press("enter")
                    if scr.running == step.key:
                        assert app.moving()                  # quitting is refused meanwhile
                    assert await wait_for(pilot, lambda: scr.running is None, 60)
                    assert scr.panel(step.key).run is not None, screen_text(app)
                    assert await wait_for(pilot, lambda: app.focused is not None
                                          and app.focused.id == f"accept-{step.key}")
                    await pilot.press("enter")
                    assert scr.panel(step.key).accepted
                assert await wait_for(pilot, lambda: app.focused is not None and app.focused.id == "cal-save")
                await pilot.press("enter")
                assert await wait_for(pilot, lambda: scr.saved is not None, 5)
                assert await wait_for(pilot, lambda: not app.engine.telemetry.snapshot().calibration_nominal, 5)
                assert app.engine.telemetry.snapshot().calibration_id == scr.saved.id
                assert "saved" in screen_text(app)
                true_step = app.rig.sim.true_step_m
                rec_path = scr.saved.path
        finally:
            close_sim_app(app)
        rec = load_latest(tmp_path, app.rig.config.name)
        assert rec is not None and rec.path == rec_path
        assert set(rec.measured) == {"step_m", "sigma", "gamma", "intrinsics"}
        assert rec.step_m == pytest.approx(true_step, rel=0.002)   # the simulator's hidden truth
        assert 0.9 < rec.sigma < 1.1 and 0.9 < rec.gamma < 1.1

    asyncio.run(go())


def test_calibration_step_failure_is_shown_and_redoable(tmp_path):
    """Gamma without a calibrated sigma is refused by the procedure: the wizard shows why and the
    step stays runnable; nothing is saved."""
    async def go():
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path))
        try:
            async with app.run_test(size=(80, 24)) as pilot:
                await pilot.press("c")
                scr = await on_screen(pilot, CalibrationScreen)
                scr.run_step("gamma")
                assert await wait_for(pilot, lambda: scr.running is None, 20)
                assert scr.panel("gamma").run is None
                assert "sigma" in screen_text(app)
                assert not scr.query_one("#run-gamma").disabled
                await pilot.press("ctrl+s")
                assert scr.saved is None
        finally:
            close_sim_app(app)
        assert load_latest(tmp_path, app.rig.config.name) is None

    asyncio.run(go())


def test_estop_stops_a_running_calibration_step(tmp_path):
    async def go():
        app = sim_app(tmp_path, realtime=True, rig_file=quick_rig_file(tmp_path, start_position_m=0.3))
        try:
            async with app.run_test(size=(80, 24)) as pilot:
                await pilot.press("c")
                scr = await on_screen(pilot, CalibrationScreen)
                scr.run_step("steps")
                assert await wait_for(pilot, lambda: app.rig.steps.steps_emitted() > 200, 20)
                await pilot.press("ctrl+q")                  # refused: the bed is moving
                await pilot.pause(0.05)
                assert app.is_running
                await pilot.press("f1")
                assert await wait_for(pilot, lambda: scr.running is None, 10)
                n = app.rig.steps.steps_emitted()
                app.rig.clock.sleep(0.3)
                assert app.rig.steps.steps_emitted() == n    # nothing moves any more
                assert scr.panel("steps").run is None and "✗" in screen_text(app)
        finally:
            close_sim_app(app)

    asyncio.run(go())
