"""The engine's motion primitives: stream a step schedule, hold still, move by a distance. Every
one goes through the rig's one StepStreamer with the worker's interlock check before each refill
and a sensor sample after it; a stall (steps already due) becomes a step_stall fault."""

from __future__ import annotations

from typing import TYPE_CHECKING, Callable

from drivers.streamer import SoftStop, StepStreamer, StreamStall, StreamStats, StreamTick
from shakebot_tui.engine.interlocks import Interlocks
from shakebot_tui.engine.sensors import MotionCommand, Recorder, Sensors
from shakebot_tui.motion.envelope import usable_travel
from shakebot_tui.motion.plan import merge_window_s
from shakebot_tui.motion.stepgen import StepSchedule
from shakebot_tui.motion.trajectory import Trajectory

if TYPE_CHECKING:
    from drivers.rigtypes import Rig

MOVE_SPEED_MPS = 0.1       # positioning moves (jog, move-to, to/from a trial's start)
MOVE_ACCEL_MPS2 = 1.0
RAMP_FRACTION = 0.5        # an abort's ramp to rest: this fraction of the envelope's acceleration


class Interrupted(Exception):
    """Raised inside a motion when a fault, an operator abort or a shutdown stops it."""

    def __init__(self, kind: str, reason: str) -> None:
        super().__init__(reason)
        self.kind = kind      # fault | abort | shutdown
        self.reason = reason


class Mover:
    """Streams motions for one worker. check() raises Interrupted; sensors sample between chunks."""

    def __init__(self, rig: Rig, streamer: StepStreamer, sensors: Sensors, interlocks: Interlocks,
                 check: Callable[[], None], *, step_m: float, chunk_s: float) -> None:
        self.rig, self.streamer, self.sensors, self.interlocks = rig, streamer, sensors, interlocks
        self.check = check
        self.step_m = step_m
        self.chunk_s = min(chunk_s, streamer.lookahead_s / 3.0)
        self.merge_s = merge_window_s(rig.config)
        self.last_stream: StreamStats | None = None
        self.motion_stats: StreamStats | None = None   # the last trial motion's stream
        self._motion_underruns = 0                      # driver underruns while streaming trial motions
        self._u0: int | None = None
        # on_progress(phase, seconds into it, rig time): a trial's in-flight record (storage.inflight)
        self.on_progress: Callable[[str, float, float], None] | None = None

    def underruns(self) -> int:
        """Underruns while streaming trial motions (what matters for the motion's timing); the late
        first steps of homing/positioning moves are not counted."""
        live = self.rig.steps.underruns() - self._u0 if self._u0 is not None else 0
        return self._motion_underruns + live

    def stream(self, schedule: StepSchedule, traj: Trajectory, *, x0: float | None, phase: str,
               rec: Recorder | None = None, gamma: float = 1.0, bed: Trajectory | None = None,
               bed_lead_s: float = 0.0) -> StreamStats:
        """Stream `schedule` (times relative to the trajectory start): interlocks checked before
        every refill, sensors sampled after it. A stall is a fault: nothing late plays. bed: the
        motion the bed itself should follow when it is not `traj` (a compensated drive's target,
        starting bed_lead_s after the drive), for the camera's deviation check."""
        motion = phase == "motion"
        if motion:
            self._u0 = self.rig.steps.underruns()
        dur = max(traj.duration_s, 1e-9)
        command: MotionCommand | None = None   # bed x = x0 + gamma * traj(t - t0), once the stream knows t0

        def on_chunk(tick: StreamTick) -> bool:
            nonlocal command
            if command is None and x0 is not None:
                command = MotionCommand(traj, tick.t0, x0, gamma)
                if motion:
                    self.sensors.expect = (command if bed is None else
                                           MotionCommand(bed, tick.t0 + bed_lead_s, x0, gamma)).position
            self.sensors.sample(phase=phase, rec=rec, command=command, progress=tick.elapsed_s / dur,
                                queued_s=tick.queued_s, min_queued=tick.min_queued_s)
            if self.on_progress is not None:
                self.on_progress(phase, tick.elapsed_s, self.rig.clock.now())
            return False

        try:
            return self.streamer.stream(schedule.times_s, schedule.dirs, duration_s=traj.duration_s,
                                        check=self.check, on_chunk=on_chunk, tripped=self.interlocks.event.is_set,
                                        soft=self._soft_stop)
        except StreamStall as exc:
            f = self.interlocks.trip("step_stall", f"{phase}: {exc}")
            raise Interrupted("fault", f.describe()) from None
        except Interrupted as it:
            st = self.streamer.last
            if it.kind == "abort" and st is not None and st.ramp_steps:
                it.reason = (f"{it.reason} (brought to rest over {st.ramp_steps * self.step_m * 1e3:.1f} mm "
                             f"in {st.ramp_s * 1e3:.0f} ms)")
            raise
        finally:
            self.last_stream = self.streamer.last
            if motion:
                self.motion_stats = self.streamer.last
                self._motion_underruns += self.streamer.last.underruns if self.streamer.last else 0
                self._u0 = None

    def _soft_stop(self, exc: BaseException) -> SoftStop | None:
        """An operator abort ramps the bed to rest at half the envelope's acceleration (for the
        heaviest specimen the rig takes), harder only if the usable travel needs it; faults,
        limits and shutdowns cut at once (None)."""
        if not (isinstance(exc, Interrupted) and exc.kind == "abort"):
            return None
        m = self.rig.config.mechanics
        lo, hi = usable_travel(m)
        return SoftStop(RAMP_FRACTION * m.max_acceleration_for(m.max_specimen_mass_kg) / self.step_m,
                        lo / self.step_m, hi / self.step_m)

    def still(self, duration_s: float, *, phase: str, rec: Recorder | None) -> None:
        """Hold the bed still for duration_s, sampling (and checking) every chunk."""
        clock = self.rig.clock
        end = clock.now() + duration_s
        while True:
            self.check()
            self.sensors.sample(phase=phase, rec=rec)
            now = clock.now()
            if self.on_progress is not None:
                self.on_progress(phase, duration_s - (end - now), now)
            if now >= end:
                break
            clock.sleep(min(self.chunk_s, end - now))

    def move(self, distance_m: float, *, phase: str, x0: float | None, rec: Recorder | None = None) -> None:
        """A point-to-point move of distance_m (m) from bed x0 at the positioning speed."""
        from shakebot_tui.motion.pulses import point_to_point
        from shakebot_tui.motion.stepgen import generate_steps

        if abs(distance_m) < 0.5 * self.step_m:
            return
        traj = point_to_point(distance_m, MOVE_SPEED_MPS, MOVE_ACCEL_MPS2)
        sched = generate_steps(traj, self.step_m, gamma=1.0, merge_s=self.merge_s)
        self.stream(sched, traj, x0=x0, phase=phase, rec=rec)


def jog_steps(here_m: float, delta_m: float, lo_m: float, hi_m: float, step_m: float) -> int:
    """Whole steps of a jog of delta_m from here_m that end inside [lo_m, hi_m] (the travel's end
    when delta_m would pass it; 0 when the bed is already there)."""
    n = round((min(max(here_m + delta_m, lo_m), hi_m) - here_m) / step_m)
    while n and not lo_m - 1e-9 <= here_m + n * step_m <= hi_m + 1e-9:
        n -= 1 if n > 0 else -1
    return int(n)
