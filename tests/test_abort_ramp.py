"""An operator abort brings the bed to rest along a ramp; the e-stop still cuts at once (issue 13
item 13). Judged on the simulator's hidden truth, with its plant varied: the true bed acceleration
after the stop, the steps the motor lost, and whether the engine still knows where the bed is."""

from __future__ import annotations

import numpy as np
import pytest

from shakebot_tui.engine.api import Abort, Acknowledge, Engine, Home, MotionRequest, RunTrial, TrialCompleted
from shakebot_tui.engine.mover import RAMP_FRACTION
from shakebot_tui.engine.states import State
from simrig import sim_rig

G = 9.80665
PULSE = RunTrial(MotionRequest("pulse", pga_g=0.5, pgv_pga_s=0.1), accept_nominal=True)   # 0.49 m/s peak


def _stop_at(truth: dict, progress: float, how: str, tmp_path):
    """Play PULSE and stop it `how` (abort | estop) at the first chunk past `progress`; returns
    (row, true peak |a| before and after the stop in g, lost steps, position error m, stats)."""
    rig = sim_rig(0.03, truth=truth, camera=False)
    eng = Engine(rig, data_dir=tmp_path / how, session_name="r", use_camera=False)
    eng.start()
    try:
        eng.submit(Home())
        assert eng.wait_idle(60) and eng.state is State.READY
        fired: list[float] = []

        def hook(info) -> None:
            if info.phase == "motion" and info.progress >= progress and not fired:
                fired.append(rig.clock.now())
                eng.submit(Abort()) if how == "abort" else rig.sim.faults.press_estop()
        eng.add_chunk_hook(hook)
        eng.submit(PULSE)
        assert eng.wait_idle(120)
        row = [e for e in eng.poll_events() if isinstance(e, TrialCompleted)][0].row
        st = eng._worker.mover.motion_stats
        t_stop = st.t_stop - st.ramp_s                 # when the output left the planned schedule
        rig.clock.sleep(0.6)                           # the truth after the stop, long enough to ring out
        _, a_before = rig.sim.true_acceleration(t_stop - 0.3, t_stop)
        _, a_after = rig.sim.true_acceleration(t_stop, t_stop + 0.5)
        belt = rig.sim.true_step_m / rig.config.mechanics.step_m
        left = float(rig.sim.plant.limits.left_trip_m)
        x_true = (float(rig.sim.true_position(rig.clock.now())) - left) / belt
        pos = eng._worker.position_m()
        err = abs(x_true - pos) if pos is not None else None
        if how == "estop":
            rig.sim.faults.release_estop()
            eng.submit(Acknowledge())
            eng.wait_idle(10)
        return (row, np.max(np.abs(a_before)) / G, np.max(np.abs(a_after)) / G, rig.sim.plant.lost_steps, err, st)
    finally:
        eng.shutdown()
        rig.close()


PLANTS = [dict(), dict(natural_freq_hz=18.0, damping_ratio=0.03, driver_lag_s=0.006),
          dict(natural_freq_hz=45.0, damping_ratio=0.1, driver_lag_s=0.003)]


@pytest.mark.parametrize("truth", PLANTS, ids=["shipped", "18Hz-0.03", "45Hz-0.10"])
@pytest.mark.parametrize("progress", [0.3, 0.7])
def test_an_abort_ramps_to_rest_and_an_estop_cuts(truth, progress, tmp_path):
    row, before, after, lost, err, st = _stop_at(truth, progress, "abort", tmp_path)
    e_row, e_before, e_after, _, e_err, _ = _stop_at(truth, progress, "estop", tmp_path)
    from drivers.rigconfig import load_rig

    m = load_rig().mechanics
    ramp_g = RAMP_FRACTION * m.max_acceleration_for(m.max_specimen_mass_kg) / G
    print(f"\n{truth or 'shipped'} at {progress}: abort {after:.2f} g after ({before:.2f} g before, "
          f"{row['reason']}); e-stop {e_after:.2f} g after")
    assert row["outcome"] == "aborted" and "brought to rest over" in row["reason"]
    assert st.ramp_steps > 20                                    # it was moving fast: a real ramp
    assert lost == 0 and err is not None and err < 2e-4          # no step lost: still homed, position known
    assert after <= 2.5 * max(before, ramp_g)                    # the ramp, plus the belt's ringing
    # the e-stop cut at once: no ramp, the bed rings far harder, and the rig must be homed again
    assert e_row["outcome"] == "aborted" and e_row["reason"].startswith("estop")
    assert e_err is None and e_after > 2.0 * after
    # the README's figures (Safety): 0.7-1.0 g after an abort, 2.4-3.8 g after an e-stop
    assert 0.65 <= after <= 1.05 and 2.3 <= e_after <= 3.9
