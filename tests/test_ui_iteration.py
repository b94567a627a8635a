"""Drive iteration from the console (Pilot, real Engine, fast sim clock): ctrl+t on the playback
screen asks first with no default button (Enter does nothing), then plays passes with a dummy
specimen until the run quality is within tolerance or the passes run out, and says what it kept;
an e-stop during a pass ends the iteration (no pass after it)."""

from __future__ import annotations

import asyncio
import dataclasses
import threading
from pathlib import Path

from shakebot_tui.calibration.record import CalibrationRecord, Fit
from shakebot_tui.motion.dynamics import PlantModel
from shakebot_tui.storage.session import read_trials
from shakebot_tui.ui.iteration import ITERATION_SPECIMEN, summary
from shakebot_tui.ui.screens.modals import ConfirmNoDefaultScreen
from shakebot_tui.ui.screens.playback import PlaybackScreen
from shakebot_tui.ui.testing import close_sim_app, on_screen, pick_record, quick_rig_file, sim_app, wait_for

RECORD = "burst.csv"


def _write_burst(path: Path) -> None:
    """A short synthetic accelerogram (t_s, acc_g): 3-7 Hz wavelets under a 2.5 s window, 0.6 g."""
    import numpy as np

    t = np.arange(0.0, 2.5, 0.005)
    w = np.sin(np.pi * t / 2.5) ** 2
    a = w * (np.sin(2 * np.pi * 3.1 * t) + 0.6 * np.sin(2 * np.pi * 6.7 * t + 1.0))
    a *= 0.6 / np.max(np.abs(a))
    path.write_text("t_s,acc_g\n" + "".join(f"{ti:.3f},{ai:.6f}\n" for ti, ai in zip(t, a)))


def _app(tmp_path: Path, model: PlantModel):
    from drivers.rigconfig import load_rig

    rig_file = quick_rig_file(tmp_path)
    rig_file.write_text(rig_file.read_text().replace("shaping = true ", "shaping = false"))   # pass 1 misses
    cfg = load_rig(rig_file)
    base = CalibrationRecord.nominal_for(cfg)
    step = Fit(value=cfg.mechanics.step_m, residuals=(0.0,) * 3, samples=3, tolerance_m=5e-4)
    cal = dataclasses.replace(base.updated(step=step), dynamics=model)
    return sim_app(tmp_path, rig_file=rig_file, calibration=cal)


async def _pick_record(pilot, app, root: Path) -> PlaybackScreen:
    app.replace_engine()                                 # the engine serves the calibration
    await pilot.press("r")
    scr = await on_screen(pilot, PlaybackScreen)
    await pick_record(pilot, scr, root, RECORD)
    assert await wait_for(pilot, lambda: scr.ok, 30), scr.query_one("#record-verdict").render()
    return scr


def test_iterate_a_record_from_the_playback_screen(tmp_path):
    root = tmp_path / "records"
    root.mkdir()
    _write_burst(root / RECORD)

    async def go():
        app = _app(tmp_path, PlantModel(26.0, 0.3, 0.008, backlash_m=3e-5))   # true: 30 / 0.06 / 4 ms
        try:
            async with app.run_test(size=(100, 30)) as pilot:
                scr = await _pick_record(pilot, app, root)
                scr.query_one("#rec-passes").value = "3"
                await pilot.press("ctrl+t")
                dialog = await on_screen(pilot, ConfirmNoDefaultScreen)
                assert app.focused is None or app.focused.id not in ("go", "cancel")
                assert "glued or dummy specimen" in str(dialog.body_text)
                await pilot.press("enter")                  # no default: nothing happens
                await pilot.pause(0.3)
                assert isinstance(app.screen, ConfirmNoDefaultScreen) and scr.iteration is None
                await pilot.press("y")
                assert await wait_for(pilot, lambda: scr.iteration_result is not None, 240)
                res = scr.iteration_result
                folder = Path(app.engine.session.path)
        finally:
            close_sim_app(app)
        rows = read_trials(folder)
        print(f"\n{res.reason}: " + ", ".join(f"{r['run_pga_ratio']:.3f}/{r['run_rms_error']:.3f}" for r in rows))
        assert 2 <= len(rows) <= 3 and all(r["specimen"] == ITERATION_SPECIMEN for r in rows)
        assert abs(rows[0]["run_pga_ratio"] - 1.0) > 0.02        # the wrong model misses on pass 1
        assert res.converged and res.rows[-1]["trial"] == rows[-1]["trial"]
        assert rows[-1]["compensation"].startswith("identified, iterated") and (folder / rows[-1]["drive"]).is_file()
        assert f"its drive is kept as {rows[-1]['drive']}" in summary(res)

    asyncio.run(go())


def test_an_estop_during_a_pass_ends_the_iteration(tmp_path):
    from shakebot_tui.ui.screens.fault import FaultScreen

    root = tmp_path / "records"
    root.mkdir()
    _write_burst(root / RECORD)

    async def go():
        app = _app(tmp_path, PlantModel(26.0, 0.3, 0.008, backlash_m=3e-5))
        try:
            async with app.run_test(size=(100, 30)) as pilot:
                scr = await _pick_record(pilot, app, root)
                # the worker holds (virtual time stands still) a fifth into pass 1's motion until
                # F1 is pressed: the e-stop lands mid-pass however fast or busy the machine is
                reached, go_on = threading.Event(), threading.Event()

                def hold(info) -> None:
                    if info.phase == "motion" and info.progress > 0.2 and not reached.is_set():
                        reached.set()
                        go_on.wait(30.0)

                replace = app.replace_engine                # the iteration's engine gets it too

                def replaced(**kw):
                    new = replace(**kw)
                    new.add_chunk_hook(hold)
                    return new

                app.replace_engine = replaced
                app.engine.add_chunk_hook(hold)
                await pilot.press("ctrl+t")
                await on_screen(pilot, ConfirmNoDefaultScreen)
                await pilot.press("y")
                assert await wait_for(pilot, reached.is_set, 60)
                await pilot.press("f1")
                go_on.set()
                assert await on_screen(pilot, FaultScreen)
                assert await wait_for(pilot, lambda: scr.iteration_result is not None, 60)
                res = scr.iteration_result
                folder = Path(app.engine.session.path)
        finally:
            close_sim_app(app)
        rows = read_trials(folder)
        assert len(rows) == 1 and rows[0]["outcome"] == "aborted" and rows[0]["reason"].startswith("estop: pressed in the console")
        assert not res.converged and res.reason.startswith("pass 1 was aborted")

    asyncio.run(go())
