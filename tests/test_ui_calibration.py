"""The calibration wizard end to end, by keyboard, on the simulated rig (fast clock, camera on):
intrinsics -> step resolution -> sigma -> gamma, each run, accepted, then the record saved and put
in use. Checked against the simulator's hidden truth and by reloading the saved file."""

from __future__ import annotations

import asyncio

import pytest

from shakebot_tui.calibration.procedures import CalibrationSettings
from shakebot_tui.calibration.record import load_latest
from shakebot_tui.engine import api
from shakebot_tui.engine.api import State
from shakebot_tui.ui.screens.calibrate import STEPS, CalibrationScreen
from shakebot_tui.ui.screens.fault import FaultScreen
from shakebot_tui.ui.testing import (
    close_sim_app, on_screen, quick_rig_file, run_virtual_until, screen_text, sim_app, wait_for,
)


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
                    # (the quit guard mid-step: the e-stop test). Right after the previous step the
                    # polled state can still say the bed moves, which refuses a Run with a notice: the
                    # operator presses again, and so does the test until the step has started.
                    for _ in range(20):
                        await pilot.press("enter")
                        if await wait_for(pilot, lambda: scr.running == step.key
                                          or scr.panel(step.key).run is not None, 2):
                            break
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
                # the saved line is scrolled into view (80x24 holds five steps only by scrolling)
                assert await wait_for(pilot, lambda: "saved" in screen_text(app), 5), screen_text(app)
                true_step = app.rig.sim.true_step_m
                rec_path = scr.saved.path
        finally:
            close_sim_app(app)
        rec = load_latest(tmp_path, app.rig.config.name)
        assert rec is not None and rec.path == rec_path
        assert set(rec.measured) == {"step_m", "sigma", "gamma", "intrinsics", "dynamics"}
        assert rec.dynamics.natural_freq_hz == pytest.approx(30.0, rel=0.03)   # the sim's hidden 30 Hz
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
    """The engine runs the step: the header shows its real state (CALIBRATING), and the e-stop
    (pressed at a scheduled virtual time, mid-homing) opens the fault dialog as in a trial; after
    the acknowledge the step shows why it failed. Virtual clock: nothing depends on the machine."""
    import re

    rig_file = quick_rig_file(tmp_path, start_position_m=0.3)
    text = re.sub(r"(?m)^estop_at_s\s*=.*$", "", rig_file.read_text())
    rig_file.write_text(text.replace("[sim.faults]\n", "[sim.faults]\nestop_at_s = 3.0\n"))

    async def go():
        app = sim_app(tmp_path, rig_file=rig_file)
        seen: list = []
        try:
            async with app.run_test(size=(80, 24)) as pilot:
                await pilot.press("c")
                scr = await on_screen(pilot, CalibrationScreen)
                app.add_listener(lambda ev: seen.append(ev))
                moving: list[bool] = []                      # asked at virtual 1.5 s, mid-homing
                app.rig.sim.schedule_fault(app.rig.clock.now() + 1.5, lambda: moving.append(app.moving()))
                scr.run_step("steps")
                fault = await on_screen(pilot, FaultScreen, 20)
                assert fault is not None and fault.fault.reason == "estop", screen_text(app)
                states = [ev.new for ev in seen if isinstance(ev, api.StateChanged)]
                assert states[:2] == [State.CALIBRATING, State.FAULTED], states
                assert any(isinstance(ev, api.CalibrationProgress) for ev in seen)
                assert moving == [True]                      # quitting is refused meanwhile
                n = app.rig.steps.steps_emitted()
                assert n > 200                               # it was moving when the e-stop came
                app.rig.clock.sleep(0.3)
                assert app.rig.steps.steps_emitted() == n    # nothing moves any more
                assert scr.running is None and scr.panel("steps").run is None
                assert app.rig.clock.now() < 3.0 + 0.35      # stopped at the e-stop, not after the step
                await pilot.press("enter")                   # refused: the e-stop is still pressed
                assert await wait_for(pilot, lambda: "still active" in screen_text(app), 10)
                app.rig.sim.faults.release_estop()
                # Textual's Button ignores a press during its 0.2 s "-active" effect: wait it out
                assert await wait_for(pilot, lambda: not fault.query_one("#ack").has_class("-active"), 5)
                await pilot.press("enter")
                assert await on_screen(pilot, CalibrationScreen, 10) is scr
                assert "✗" in screen_text(app) and not scr.query_one("#run-steps").disabled
                assert app.engine.state == State.IDLE        # the procedure was cut: home again
        finally:
            close_sim_app(app)

    asyncio.run(go())


def test_header_shows_calibrating_while_a_step_runs(tmp_path):
    """The header reads the engine's state: CALIBRATING while the step runs, READY after."""
    async def go():
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path))
        headers: list[str] = []
        try:
            async with app.run_test(size=(80, 24)) as pilot:
                await pilot.press("c")
                scr = await on_screen(pilot, CalibrationScreen)
                app.add_listener(lambda ev: headers.append(screen_text(app).splitlines()[0])
                                 if isinstance(ev, api.CalibrationProgress) else None)
                scr.run_step("steps")
                assert await wait_for(pilot, lambda: scr.running is None, 60)
                assert scr.panel("steps").run is not None, screen_text(app)
                assert any("CALIBRATING" in h for h in headers), headers
                assert await wait_for(pilot, lambda: "READY" in screen_text(app).splitlines()[0])
        finally:
            close_sim_app(app)

    asyncio.run(go())


@pytest.mark.parametrize("key", ["sigma", "gamma"])
def test_f1_mid_sample_of_a_camera_step_opens_the_fault_dialog(tmp_path, key):
    """Sigma and gamma drive the bed between camera samples: F1 pressed while the worker is held
    mid-sample (paced virtual clock) stops the output at once, faults the engine, opens the fault
    dialog and leaves nothing measured; the step can be run again after the acknowledge."""
    async def go():
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path, camera=True), paced=True)
        app.calibration_settings = CalibrationSettings(samples=6, frames=2, seed=5, allow_nominal=True)
        progress: list[str] = []
        app.add_listener(lambda ev: progress.append(ev.message)
                         if isinstance(ev, api.CalibrationProgress) else None)
        try:
            async with app.run_test(size=(80, 24)) as pilot:
                await pilot.press("c")
                scr = await on_screen(pilot, CalibrationScreen)
                app.rig.clock.hold()
                scr.run_step(key)
                # run virtual time until the procedure has taken its second sample, then hold
                taken = lambda: sum(m.startswith(f"{key}: ") and "/" in m for m in progress)  # noqa: E731
                assert await run_virtual_until(pilot, lambda: taken() >= 2, 120), progress[-4:]
                assert taken() < 6                                         # still mid-procedure
                assert app.engine.state == State.CALIBRATING and "CALIBRATING" in screen_text(app)
                await pilot.press("f1")
                assert app.rig.steps.queued_until() <= app.rig.clock.now()   # stopped before the worker wakes
                n = app.rig.steps.steps_emitted()
                assert await run_virtual_until(pilot, lambda: app.engine.state == State.FAULTED, 1.0)
                fault = await on_screen(pilot, FaultScreen, 10)
                assert fault is not None and fault.fault.reason == "estop"
                assert app.rig.steps.steps_emitted() == n                   # nothing played after F1
                app.rig.clock.free()
                await pilot.press("enter")
                assert await on_screen(pilot, CalibrationScreen, 10) is scr
                assert scr.running is None and scr.panel(key).run is None
                assert not scr.query_one(f"#run-{key}").disabled
        finally:
            close_sim_app(app)

    asyncio.run(go())


def test_leaving_with_accepted_unsaved_values_asks_and_the_hint_names_the_accept(tmp_path):
    """Issue 14 item 4: Esc with an accepted, unsaved value asks first (no default button: Enter
    does nothing, n stays, y leaves); sigma after a steps run that is not accepted says to press its
    Accept (it used to say 'run the steps calibration first' and offer a nominal option)."""
    from shakebot_tui.calibration.record import CalibrationRecord, Fit
    from shakebot_tui.ui.screens.home import HomeScreen
    from shakebot_tui.ui.screens.modals import ConfirmNoDefaultScreen

    async def go():
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path))
        try:
            async with app.run_test(size=(100, 30)) as pilot:
                await pilot.press("c")
                scr = await on_screen(pilot, CalibrationScreen)
                base = CalibrationRecord.nominal_for(app.rig.config)
                fit = Fit(value=app.rig.config.mechanics.step_m * 1.001, residuals=(0.0,) * 3, samples=3,
                          tolerance_m=5e-4)

                class Run:                       # what a finished steps run hands the wizard
                    record = base.updated(step=fit)

                scr.panel("steps").run = Run()
                scr.run_step("sigma")
                assert scr.running is None
                await pilot.pause()
                assert any("not accepted yet" in n.message and "Accept" in n.message for n in app._notifications), [n.message for n in app._notifications]
                scr.accept_step("steps")
                assert scr.unsaved and scr.working.step_fit is not None
                await pilot.press("escape")
                dialog = await on_screen(pilot, ConfirmNoDefaultScreen)
                assert "2. Step resolution" in dialog.body_text and app.focused is None
                await pilot.press("enter")
                await pilot.pause(0.2)
                assert app.screen is dialog
                await pilot.press("n")
                assert await wait_for(pilot, lambda: app.screen is scr)
                await pilot.press("escape")
                await on_screen(pilot, ConfirmNoDefaultScreen)
                await pilot.press("y")
                assert await wait_for(pilot, lambda: isinstance(app.screen, HomeScreen))
        finally:
            close_sim_app(app)
        assert load_latest(tmp_path, app.rig.config.name) is None

    asyncio.run(go())


def test_the_step_result_says_why_the_switch_distance_was_not_cross_checked():
    """Without calibrated intrinsics the step count is not cross-checked by the camera; the panel
    says so and what to do (the procedure's own reason used to be overwritten by the result)."""
    from types import SimpleNamespace

    from shakebot_tui.ui.screens.calibrate import run_text

    travel = SimpleNamespace(fit=lambda: SimpleNamespace(value=81.6935e-6), corrected=[4712.7, 4712.7],
                             counts=[4715, 4715], camera=None)
    run = SimpleNamespace(travel=travel)
    text = run_text("steps", run, 81.4e-6)
    assert text.startswith("step 81.6935 µm (+0.361 % vs nominal); passes 4712.7, 4712.7 steps")
    assert "not cross-checked by the camera (Accept the camera intrinsics first, then Redo this step)" in text
    assert run_text("steps", run, 81.4e-6, camera=False).endswith("not cross-checked by the camera (no camera)")
    check = SimpleNamespace(camera_m=0.36042, deviation=0.00117, warning=None)
    checked = run_text("steps", SimpleNamespace(travel=SimpleNamespace(**{**vars(travel), "camera": check})), 81.4e-6)
    assert checked.endswith("switch distance by the camera 360.42 mm (+0.12 %)")
