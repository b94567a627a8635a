"""build_sim_rig end to end: every driver present, camera/specimen wired to the world's truth,
fault switches reach the camera, real-time mode advances on its own, concurrent queries are safe."""

from __future__ import annotations

import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from drivers.base import Accelerometer, Camera, Inputs, Specimen, StepOutput
from drivers.rig import build_rig

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_sim_plant import cycloid_steps, make_rig, run_until  # noqa: E402


def test_default_profile_builds_a_complete_simulated_rig():
    rig = build_rig(realtime=False)
    try:
        assert rig.simulated and rig.sim is not None
        assert isinstance(rig.steps, StepOutput) and isinstance(rig.inputs, Inputs)
        assert isinstance(rig.accel, Accelerometer) and isinstance(rig.camera, Camera)
        assert isinstance(rig.specimen, Specimen)
        assert rig.clock is rig.sim.clock and not rig.clock.realtime
        # the profile's own choice is real time (the console's live demo)
        assert rig.sim.config.seed == 20260613
    finally:
        rig.close()


def test_camera_faults_act_on_the_cameras_fault_object():
    rig = build_rig(realtime=False)
    try:
        f = rig.sim.faults
        assert rig.camera.faults is f.camera
        f.occlude_tag(2)
        assert f.camera.occluded == {2}
        f.occlude_tag(None)
        assert f.camera.occluded == set()
        f.camera_drop_rate(0.25)
        assert f.camera.drop_rate == 0.25
        f.camera_lost(True)
        rig.clock.sleep(0.5)
        assert rig.camera.read() == [] and not rig.camera.health().ok
        with pytest.raises(ValueError, match="probability"):
            f.camera_drop_rate(1.5)
    finally:
        rig.close()


def test_camera_sees_the_true_bed_position():
    rig = build_rig(realtime=False)
    try:
        assert rig.camera.bed_position == rig.sim.true_position
    finally:
        rig.close()


def test_a_missing_sim_module_is_an_error_not_a_rig_without_it(monkeypatch):
    """A part of the project that does not import is a bug to report: the rig is not built
    without that sensor (it was, silently, before)."""
    monkeypatch.setitem(sys.modules, "drivers.sim.camera", None)
    with pytest.raises(ImportError, match="drivers.sim.camera"):
        make_rig(camera=True)


def test_camera_disabled_in_the_toml_builds_without_one():
    rig = make_rig(camera=False)
    try:
        assert rig.camera is None and rig.steps is not None
        with pytest.raises(RuntimeError, match=r"no camera \(\[camera\] enabled = false\)"):
            rig.sim.faults.camera_lost(True)
    finally:
        rig.close()


def test_specimen_is_driven_by_the_true_bed_acceleration():
    rig = make_rig()
    s = rig.config.mechanics.step_m
    rig.specimen.reset()
    # a gentle move far below the block's uplift acceleration g tan(alpha): it stays up
    t, d = cycloid_steps(0.03, 0.8, s, rig.clock.now() + 0.05)
    rig.steps.queue(t, d)
    run_until(rig, 1.2)
    assert rig.specimen.response() == "balanced"


def test_realtime_world_advances_by_itself_and_fires_callbacks():
    rig = make_rig(sim={"realtime": True, "start_position_m": 0.004}, realtime=None)
    try:
        assert rig.clock.realtime
        events = []
        rig.inputs.add_callback(lambda n, a, t: events.append((n, a, t, threading.current_thread().name)))
        s = rig.config.mechanics.step_m
        t0 = rig.clock.now() + 0.02
        n = 100  # 8 mm left at 0.1 m/s: crosses x = 0 after ~40 ms
        rig.steps.queue(t0 + np.arange(n) * s / 0.1, -np.ones(n, dtype=np.int8))
        deadline = time.monotonic() + 5.0  # generous for a loaded machine; ~60 ms when idle
        while not events and time.monotonic() < deadline:
            time.sleep(0.01)          # nobody queries the rig: the world's ticker advances it
        assert events and events[0][:2] == ("left_limit", True)
        assert events[0][3] == "sim-world"
        assert events[0][2] == pytest.approx(t0 + 0.004 / (0.1 * rig.sim.config.truth.belt_factor), abs=0.02)
    finally:
        rig.close()


def test_concurrent_queries_while_the_clock_runs():
    rig = make_rig(accel=True)
    s = rig.config.mechanics.step_m
    t, d = cycloid_steps(0.1, 1.0, s, 0.05)
    rig.steps.queue(t, d)
    errors = []
    stop = threading.Event()

    def hammer():
        try:
            while not stop.is_set():
                rig.inputs.state()
                rig.sim.true_position(np.array([rig.clock.now()]))
                rig.accel.health()
                rig.steps.position_steps()
        except Exception as exc:  # noqa: BLE001
            errors.append(exc)

    threads = [threading.Thread(target=hammer) for _ in range(2)]
    for th in threads:
        th.start()
    samples = []
    while rig.clock.now() < 1.5:
        rig.clock.sleep(0.01)
        samples += rig.accel.read()
    stop.set()
    for th in threads:
        th.join()
    assert errors == []
    assert rig.steps.position_steps() == len(t)
    ts = np.array([x.t for x in samples])
    assert np.all(np.diff(ts) > 0) and len(ts) == pytest.approx(300, abs=3)
