"""The camera position-deviation interlock (issue 13 item 3): a camera latency of tens of ms (real
USB cameras) and the table's own lag never trip it on a fast trial, while a bed that cannot follow
still does. Judged against the simulator with its hidden camera latency varied."""

from __future__ import annotations

import numpy as np
import pytest

from shakebot_tui.engine.api import Engine, Home, MotionRequest, RunTrial, TrialCompleted
from shakebot_tui.engine.deviation import worst_deviation
from shakebot_tui.engine.states import State
from simrig import sim_rig


def _sine(t):
    return 0.03 * np.sin(2 * np.pi * 3.0 * np.asarray(t))     # 0.57 m/s peak


def test_a_common_lag_is_found_and_removed():
    t = np.arange(0.0, 1.0, 0.01)
    seen = _sine(t - 0.037) + np.random.default_rng(1).normal(0, 2e-4, t.size)
    d = worst_deviation(t, seen, _sine, new=5, max_lag_s=0.1)
    assert d is not None and d.lag_s == pytest.approx(0.037, abs=0.002) and d.error_m < 1.5e-3
    # the same frames against the command at their own time stamps are 20 mm off
    assert np.max(np.abs(seen - _sine(t))) > 0.02


def test_a_bed_that_stops_following_is_a_deviation_whatever_the_lag():
    t = np.arange(0.0, 1.0, 0.01)
    seen = _sine(t - 0.02)
    seen[-10:] = seen[-11]                                     # stuck for the last 0.1 s
    d = worst_deviation(t, seen, _sine, new=10, max_lag_s=0.1)
    assert d is not None and d.error_m > 0.01


def _trial(latency_s: float, tmp_path, payload_kg: float | None = None) -> dict:
    rig = sim_rig(0.03, camera_truth={"latency_s": latency_s})
    eng = Engine(rig, data_dir=tmp_path, session_name="cam", use_camera=True)
    eng.start()
    try:
        eng.submit(Home())
        assert eng.wait_idle(60) and eng.state is State.READY
        if payload_kg is not None:
            def hook(info) -> None:
                if info.phase == "motion" and info.progress >= 0.2:
                    rig.sim.set_payload_mass(payload_kg)
            eng.add_chunk_hook(hook)
        eng.submit(RunTrial(MotionRequest("pulse", pga_g=0.5, pgv_pga_s=0.1), accept_nominal=True))
        assert eng.wait_idle(180)
        return [e for e in eng.poll_events() if isinstance(e, TrialCompleted)][0].row
    finally:
        eng.shutdown()
        rig.close()


@pytest.mark.parametrize("latency_s", [0.009, 0.04, 0.07])
def test_a_fast_trial_does_not_trip_on_camera_latency(latency_s, tmp_path):
    """0.5 g / 0.1 s (0.49 m/s): at 40 ms latency the frames trail the command by 20 mm."""
    row = _trial(latency_s, tmp_path)
    assert row["outcome"] == "completed", row["reason"]


def test_a_bed_that_cannot_follow_still_trips_with_a_slow_camera(tmp_path):
    row = _trial(0.05, tmp_path, payload_kg=200.0)            # the motor loses steps from 20 % on
    assert row["outcome"] == "aborted" and row["reason"].startswith("position_deviation"), row["reason"]
    assert "best lag" in row["reason"]


def test_the_tolerance_grows_by_what_the_identified_plant_explains():
    """An uncompensated fast pulse on a lightly damped belt: the model says the bed overshoots the
    command by about a millimetre beyond any common lag; a well damped belt adds next to nothing,
    and no model adds nothing."""
    from shakebot_tui.engine.deviation import tracking_allowance
    from shakebot_tui.motion.dynamics import PlantModel
    from shakebot_tui.motion.pulses import cosine_pulse

    pulse = cosine_pulse(0.5, 0.05)                             # 0.5 g, PGV/PGA 0.05 s: ~3 Hz
    light = tracking_allowance(pulse, pulse, PlantModel(15.0, 0.03, 0.004))
    damped = tracking_allowance(pulse, pulse, PlantModel(60.0, 0.7, 0.002))
    assert tracking_allowance(pulse, pulse, None) == 0.0
    assert damped < 0.2e-3 < light < 0.5 * float(np.max(np.abs(pulse.x)))
