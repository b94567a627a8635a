"""Small bounded motion executor for the calibration procedures (the engine has its own for trials).

A trajectory becomes an exact step schedule (motion.stepgen) that is queued on ``rig.steps`` in
chunks with a short lookahead, while the e-stop, driver alarm, limit switches and the stop flag are
watched on ``rig.clock``.
"""

from __future__ import annotations

import threading

import numpy as np

from drivers.rigtypes import Rig
from shakebot_tui.calibration.errors import CalibrationError, CalibrationStopped
from shakebot_tui.motion.pulses import point_to_point
from shakebot_tui.motion.stepgen import StepSchedule, generate_steps
from shakebot_tui.motion.trajectory import Trajectory

POSITION_SPEED_MPS = 0.15     # positioning moves between calibration samples
POSITION_ACCEL_MPS2 = 1.5

LEAD_S = 0.02  # s: a new move starts this far ahead, so its first steps are never already due when
               # they reach the driver (pigpio needs >= 2 ms; a loaded Pi can stall a thread ~10 ms)


def earliest_start(rig: Rig, lead_s: float = LEAD_S) -> float:
    """Clock time at which a new move may begin: after now and after anything still queued."""
    return max(rig.clock.now(), rig.steps.queued_until()) + lead_s


def run_schedule(rig: Rig, schedule: StepSchedule, *, lookahead_s: float = 0.1, poll_s: float = 0.025,
                 stop_event: threading.Event | None = None, what: str = "move") -> int:
    """Queue ``schedule`` (times relative to now) and wait until it has been emitted.

    Returns the net steps commanded. Raises CalibrationError on an e-stop, alarm or limit switch
    and CalibrationStopped on ``stop_event`` (the output is stopped first in every case)."""
    clock = rig.clock
    limit = clock.now() + 2.0
    while rig.steps.queued_until() > clock.now():  # let a previous move finish (bounded)
        if clock.now() > limit:
            rig.steps.stop()
            break
        clock.sleep(0.005)
    n = len(schedule)
    if n == 0:
        return 0
    t0 = earliest_start(rig)
    times = schedule.times_s + t0
    # stepgen may emit simultaneous steps at a reversal; the output wants strictly increasing times
    if n > 1:
        times = np.maximum.accumulate(times)
        bump = np.concatenate([[0.0], np.diff(times)]) <= 0
        if bump.any():
            times = times + np.cumsum(bump) * 1e-7
    dirs = schedule.dirs
    queued = 0
    start_state = rig.inputs.state()
    while True:
        now = clock.now()
        st = rig.inputs.state()
        problem = None
        if st.estop:
            problem = "the e-stop was pressed"
        elif st.alarm:
            problem = "the motor driver raised an alarm"
        elif (st.left_limit and not start_state.left_limit) or (st.right_limit and not start_state.right_limit):
            problem = f"a limit switch tripped ({', '.join(st.active())})"
        if problem:
            rig.steps.stop()
            raise CalibrationError(f"{what}: {problem}; motion stopped, nothing saved")
        if stop_event is not None and stop_event.is_set():
            rig.steps.stop()
            raise CalibrationStopped(f"{what}: stopped by the operator; nothing saved")
        if queued == n and now >= times[-1]:
            return schedule.net_steps
        j = int(np.searchsorted(times, now + lookahead_s, side="right"))
        if j > queued:
            rig.steps.queue(times[queued:j], dirs[queued:j])
            queued = j
        nxt = times[-1] - now if queued == n else poll_s
        clock.sleep(max(1e-4, min(poll_s, nxt)))


def run_trajectory(rig: Rig, traj: Trajectory, step_m: float, *, gamma: float = 1.0,
                   stop_event: threading.Event | None = None, what: str = "move") -> int:
    """Play a trajectory (relative to the current position); returns the net steps commanded."""
    return run_schedule(rig, generate_steps(traj, step_m, gamma=gamma), stop_event=stop_event, what=what)


def move_to(rig: Rig, x_m: float, step_m: float, *, v_max: float = POSITION_SPEED_MPS,
            a_max: float = POSITION_ACCEL_MPS2, stop_event: threading.Event | None = None,
            what: str = "positioning") -> int:
    """Move to bed coordinate x_m (from the step count after homing); returns the new count."""
    here = rig.steps.position_steps()
    target = int(round(x_m / step_m))
    if target != here:
        traj = point_to_point((target - here) * step_m, v_max, a_max)
        run_schedule(rig, generate_steps(traj, step_m), stop_event=stop_event, what=what)
    return rig.steps.position_steps()


def settle(rig: Rig, seconds: float, stop_event: threading.Event | None = None) -> None:
    """Wait for the bed to come to rest (in slices, so a stop request is seen)."""
    end = rig.clock.now() + seconds
    while rig.clock.now() < end:
        if stop_event is not None and stop_event.is_set():
            raise CalibrationStopped("stopped by the operator; nothing saved")
        rig.clock.sleep(min(0.05, end - rig.clock.now()))
