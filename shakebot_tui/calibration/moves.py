"""Bounded moves for the calibration procedures.

A trajectory becomes an exact step schedule (motion.stepgen) that the rig's StepStreamer (the one
the engine streams trials with) queues in chunks, while the e-stop, driver alarm, limit switches
and the stop flag are watched on ``rig.clock``.
"""

from __future__ import annotations

import threading
from typing import Callable

from drivers.rigtypes import Rig
from drivers.streamer import StepStreamer, StreamTick
from shakebot_tui.calibration.errors import CalibrationStopped, RigStopped
from shakebot_tui.motion.pulses import point_to_point
from shakebot_tui.motion.plan import merge_window_s
from shakebot_tui.motion.stepgen import StepSchedule, generate_steps
from shakebot_tui.motion.trajectory import Trajectory

POSITION_SPEED_MPS = 0.15     # positioning moves between calibration samples
POSITION_ACCEL_MPS2 = 1.5

def run_schedule(rig: Rig, schedule: StepSchedule, *, poll_s: float = 0.025,
                 stop_event: threading.Event | None = None, what: str = "move",
                 on_chunk: Callable[[StreamTick], bool | None] | None = None) -> int:
    """Stream ``schedule`` (times relative to its start) through the rig's StepStreamer after
    anything still queued, and wait until it has been emitted.

    on_chunk(tick) runs after every refill (tick.t0: the schedule's start on the rig clock); when
    it returns True the output stops there (the rest of the schedule is not played).
    Returns the net steps commanded. Raises RigStopped on an e-stop, alarm or limit switch
    and CalibrationStopped on ``stop_event`` (the output is stopped first in every case)."""
    streamer = StepStreamer.for_rig(rig, chunk_s=poll_s)
    streamer.wait_drained()
    if len(schedule) == 0:
        return 0
    start_state = rig.inputs.state()

    def check() -> None:
        st = rig.inputs.state()
        problem = None
        if st.estop:
            problem = "the e-stop was pressed"
        elif st.alarm:
            problem = "the motor driver raised an alarm"
        elif (st.left_limit and not start_state.left_limit) or (st.right_limit and not start_state.right_limit):
            problem = f"a limit switch tripped ({', '.join(st.active())})"
        if problem:
            raise RigStopped(f"{what}: {problem}; motion stopped, nothing saved")
        if stop_event is not None and stop_event.is_set():
            raise CalibrationStopped(f"{what}: stopped by the operator; nothing saved")

    def tick(t: StreamTick) -> bool:
        return bool(on_chunk(t)) if on_chunk is not None else False

    streamer.stream(schedule.times_s, schedule.dirs, check=check, on_chunk=tick)
    return schedule.net_steps


def run_trajectory(rig: Rig, traj: Trajectory, step_m: float, *, gamma: float = 1.0,
                   stop_event: threading.Event | None = None, what: str = "move") -> int:
    """Play a trajectory (relative to the current position); returns the net steps commanded."""
    return run_schedule(rig, generate_steps(traj, step_m, gamma=gamma, merge_s=merge_window_s(rig.config)), stop_event=stop_event, what=what)


def move_to(rig: Rig, x_m: float, step_m: float, *, v_max: float = POSITION_SPEED_MPS,
            a_max: float = POSITION_ACCEL_MPS2, stop_event: threading.Event | None = None,
            what: str = "positioning") -> int:
    """Move to bed coordinate x_m (from the step count after homing); returns the new count."""
    here = rig.steps.position_steps()
    target = int(round(x_m / step_m))
    if target != here:
        traj = point_to_point((target - here) * step_m, v_max, a_max)
        run_schedule(rig, generate_steps(traj, step_m, merge_s=merge_window_s(rig.config)), stop_event=stop_event, what=what)
    return rig.steps.position_steps()


def settle(rig: Rig, seconds: float, stop_event: threading.Event | None = None) -> None:
    """Wait for the bed to come to rest (in slices, so a stop request is seen)."""
    end = rig.clock.now() + seconds
    while rig.clock.now() < end:
        if stop_event is not None and stop_event.is_set():
            raise CalibrationStopped("stopped by the operator; nothing saved")
        rig.clock.sleep(min(0.05, end - rig.clock.now()))
