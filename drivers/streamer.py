"""The one step streamer: every moving phase (trial, positioning move, homing drive, calibration
move) hands its exact step schedule to the rig's step output through a `StepStreamer`.

The schedule (absolute clock times) is queued in chunks so that at most the rig's lookahead is ever
queued; between chunks the caller's `check()` runs (interlocks: raise to stop) and after every
refill its `on_chunk(tick)` (sensors, progress; return True to end the stream early, e.g. a homing
drive whose switch tripped). If the host stalls (a frozen process, a swap storm) and steps whose
time has already passed would be queued, the output is stopped and `StreamStall` is raised: passed
steps are never played, so a motion never restarts late by itself.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from drivers.base import Clock, StepOutput

LEAD_S = 0.05              # s: a stream's first step comes this long after it starts (never already due)
STALL_TOLERANCE_S = 0.002  # s: a step may reach the output at most this late; later is a stall
DRAIN_LIMIT_S = 2.0        # s: the most a stream waits for an earlier stream's queue to run out
RAMP_LEAD_S = 0.001        # s: a ramp's first step comes at least this long after the stop


class StreamStall(RuntimeError):
    """Steps whose time had passed would have been queued: the output was stopped instead."""

    def __init__(self, late_s: float, steps_left: int) -> None:
        super().__init__(f"the step stream stalled: the next step was due {late_s * 1e3:.1f} ms ago "
                         f"(allowed {STALL_TOLERANCE_S * 1e3:.0f} ms); output stopped with {steps_left} "
                         f"steps unplayed")
        self.late_s = late_s
        self.steps_left = steps_left


@dataclass
class StreamStats:
    """What one stream did (times on the rig clock, s)."""

    chunks: int = 0
    late_chunks: int = 0                 # refills that came after the handed-over horizon
    min_queued_s: float | None = None    # smallest lookahead left when the streamer came back
    steps_queued: int = 0
    underruns: int = 0                   # the driver's own count during this stream
    t_stop: float | None = None          # when an interruption stopped the output
    t_start: float | None = None         # clock time of the schedule's t = 0
    ended_early: bool = False            # on_chunk() asked to end (the output was stopped)
    ramp_steps: int = 0                  # steps of the ramp to rest a soft stop played
    ramp_s: float = 0.0                  # how long that ramp took, s


@dataclass(frozen=True)
class SoftStop:
    """How a stream is brought to rest instead of cut: the deceleration, steps/s^2, and the step
    positions (rig.steps.position_steps() units) the ramp must stay within."""

    decel_sps2: float
    lo_steps: float
    hi_steps: float


@dataclass(frozen=True)
class StreamTick:
    """What `on_chunk` sees after a refill."""

    now: float               # clock time of this refill, s
    t0: float                # clock time of the schedule's t = 0, s
    queued: int              # steps handed to the output so far
    total: int               # steps in the schedule
    queued_s: float          # lookahead queued now, s
    min_queued_s: float | None

    @property
    def elapsed_s(self) -> float:
        return self.now - self.t0


@dataclass
class _Run:
    """One stream in progress: its absolute schedule and how far it has been handed over."""

    times: np.ndarray          # absolute clock times, s
    dirs: np.ndarray
    stats: StreamStats
    idx: int = 0               # steps handed to the output
    handed: float | None = None  # clock time up to which steps were handed over, s

    @property
    def n(self) -> int:
        return int(self.times.size)

    def tick(self, now: float, t0: float) -> StreamTick:
        queued = max(0.0, (self.handed if self.handed is not None else now) - now)
        return StreamTick(now, t0, self.idx, self.n, queued, self.stats.min_queued_s)


class StepStreamer:
    """Feeds a step output from a schedule with a bounded lookahead (see the module docstring).

    lookahead_s: the most ever queued (the rig's stepper.lookahead_s); chunk_s: how often the
    streamer comes back (at most lookahead/3); lead_s: delay of a stream's first step after start."""

    def __init__(self, steps: StepOutput, clock: Clock, *, lookahead_s: float, chunk_s: float = 0.05,
                 lead_s: float = LEAD_S) -> None:
        if not lookahead_s > 0:
            raise ValueError(f"lookahead_s = {lookahead_s!r}: must be > 0 s")
        self.steps = steps
        self.clock = clock
        self.lookahead_s = float(lookahead_s)
        self.chunk_s = min(float(chunk_s), self.lookahead_s / 3.0)
        self.lead_s = float(lead_s)
        self.last: StreamStats | None = None

    @classmethod
    def for_rig(cls, rig: Any, *, chunk_s: float = 0.05, lead_s: float = LEAD_S) -> "StepStreamer":
        """The streamer of a drivers.rig.Rig: its step output, clock and configured lookahead."""
        return cls(rig.steps, rig.clock, lookahead_s=float(rig.config.stepper.lookahead_s), chunk_s=chunk_s,
                   lead_s=lead_s)

    def earliest_start(self) -> float:
        """Clock time at which a new stream may begin: after now and after anything still queued."""
        return max(self.clock.now(), self.steps.queued_until()) + self.lead_s

    def wait_drained(self, limit_s: float = DRAIN_LIMIT_S) -> None:
        """Let anything still queued run out (bounded: past the limit the output is stopped)."""
        clock = self.clock
        limit = clock.now() + limit_s
        while self.steps.queued_until() > clock.now():
            if clock.now() > limit:
                self.steps.stop()
                break
            clock.sleep(min(self.chunk_s, max(1e-4, self.steps.queued_until() - clock.now())))

    def stream(self, times_s: np.ndarray, dirs: np.ndarray, *, duration_s: float | None = None,
               check: Callable[[], None] | None = None,
               on_chunk: Callable[[StreamTick], bool | None] | None = None,
               tripped: Callable[[], bool] | None = None, chunk_s: float | None = None,
               t0: float | None = None,
               soft: Callable[[BaseException], SoftStop | None] | None = None) -> StreamStats:
        """Play `times_s` (relative to the schedule start, s; strictly increasing) with `dirs` (+1/-1).

        The schedule starts at t0 (default `earliest_start()` right after the first check(); read it
        back from the ticks or the returned stats) and the stream ends once every step
        has been emitted and `duration_s` (default the last step time) has passed. check() runs
        before every refill (raise to stop); tripped() right after every queue() (True: a fault
        landed while queuing, the chunk is discarded and check() raises); on_chunk(tick) after
        every refill (True: end now, the output is stopped). On any exception the output is stopped
        first, unless soft(exception) gives a SoftStop: then the bed is brought to rest along a
        ramp at its deceleration from the schedule's speed (an operator abort; an e-stop
        still cuts at once, since the interlocks stop the output themselves). Raises StreamStall
        (output stopped) when a refill comes too late."""
        clock = self.clock
        chunk = self.chunk_s if chunk_s is None else max(1e-4, min(float(chunk_s), self.lookahead_s / 3.0))
        if check is not None:
            check()
        # anchored after the first check: time spent before the first refill never makes it late
        t0 = self.earliest_start() if t0 is None else float(t0)
        run = _Run(np.asarray(times_s, dtype=float) + t0, np.asarray(dirs, dtype=np.int8), StreamStats(t_start=t0))
        end_t = t0 + (float(duration_s) if duration_s is not None else (float(times_s[-1]) if run.n else 0.0))
        self.last = run.stats
        u0 = self.steps.underruns()
        try:
            while True:
                if check is not None:
                    check()
                now = clock.now()
                self._refill(run, now, check, tripped)
                if on_chunk is not None and on_chunk(run.tick(now, t0)):
                    self.steps.stop()
                    run.stats.ended_early = True
                    run.stats.t_stop = clock.now()
                    break
                if run.idx >= run.n and now >= end_t and self.steps.queued_until() <= clock.now():
                    break
                clock.sleep_until(now + chunk)   # one chunk after this refill began
        except BaseException as exc:
            how = soft(exc) if soft is not None else None
            if how is not None and not (tripped is not None and tripped()):
                self._ramp_down(run, how, tripped)
            else:
                self.steps.stop()
            run.stats.t_stop = clock.now()
            raise
        finally:
            run.stats.underruns = self.steps.underruns() - u0
        return run.stats

    def _ramp_down(self, run: _Run, how: SoftStop, tripped: Callable[[], bool] | None) -> None:
        """Replace what is queued by a constant-deceleration ramp to rest from the speed the
        schedule has now (harder if needed to end within how's bounds and the lookahead), and let
        it play. Any failure, or a fault while it plays, stops the output at once."""
        try:
            self.steps.stop()
            now = self.clock.now()        # after the stop: what is due before it was emitted
            # the schedule's steps up to RAMP_LEAD_S from now are played again as planned (the stop
            # dropped them): the ramp then starts from the schedule's own speed, with no gap
            k0 = int(np.searchsorted(run.times, now, side="right"))
            k = max(k0, min(int(np.searchsorted(run.times, now + RAMP_LEAD_S, side="left")), run.idx))
            if k0 == 0 or k >= run.n or run.dirs[k] != run.dirs[k - 1] or k < 2:
                return                                     # not moving yet, done, or at a reversal
            v0 = 1.0 / max(float(run.times[k - 1] - run.times[k - 2]), 1e-9)
            here = float(self.steps.position_steps()) + float(np.sum(run.dirs[k0:k]))
            room = how.hi_steps - here if run.dirs[k] > 0 else here - how.lo_steps
            if room < 1.0:
                return                                     # at the travel's end already: cut
            rel = ramp_to_rest(v0, max(how.decel_sps2, v0 / self.lookahead_s, v0 * v0 / (2.0 * room)))
            times = np.concatenate([run.times[k0:k], float(run.times[k - 1]) + rel])
            if times.size == 0:
                return
            times += max(0.0, now + 1e-6 - float(times[0]))   # after a stall: from now, not in the past
            self.steps.queue(times, np.concatenate([run.dirs[k0:k], np.full(rel.size, run.dirs[k], dtype=np.int8)]))
            while self.clock.now() < times[-1]:
                if tripped is not None and tripped():   # a fault (even one that came before the
                    self.steps.stop()                   # queue() above) cuts the ramp at once
                    return
                self.clock.sleep(min(self.chunk_s, float(times[-1]) - self.clock.now() + 1e-6))
            run.stats.ramp_steps, run.stats.ramp_s = int(rel.size), float(times[-1] - now)
        except BaseException:
            self.steps.stop()
            raise

    def _refill(self, run: _Run, now: float, check: Callable[[], None] | None,
                tripped: Callable[[], bool] | None) -> None:
        """Queue the steps due up to now + lookahead (the stall rule first)."""
        st = run.stats
        st.chunks += 1
        if run.idx >= run.n:
            return
        if run.handed is not None:
            margin = run.handed - now
            st.min_queued_s = margin if st.min_queued_s is None else min(st.min_queued_s, margin)
            if margin < 0:
                st.late_chunks += 1
        late = now - float(run.times[run.idx])
        if late > STALL_TOLERANCE_S:
            raise StreamStall(late, run.n - run.idx)
        j = int(np.searchsorted(run.times, now + self.lookahead_s, side="right"))
        if j > run.idx:
            self.steps.queue(run.times[run.idx:j], run.dirs[run.idx:j])
            if tripped is not None and tripped():   # never play a chunk queued under a fault
                self.steps.stop()
                if check is not None:
                    check()
            st.steps_queued += j - run.idx
            run.idx = j
        run.handed = now + self.lookahead_s


def ramp_to_rest(v0_sps: float, decel_sps2: float) -> np.ndarray:
    """Step times (s, from the last step played) that bring a motor turning at v0 steps/s to rest
    at a constant deceleration a (steps/s^2): step j when v0 t - a t^2 / 2 = j, that is
    t_j = (v0 - sqrt(v0^2 - 2 a j)) / a for j = 1 .. floor(v0^2 / 2a). Empty below one step."""
    v0, a = float(v0_sps), float(decel_sps2)
    if not (v0 > 0 and a > 0):
        return np.empty(0)
    n = int(np.floor(v0 * v0 / (2.0 * a) + 1e-9))
    j = np.arange(1, n + 1, dtype=float)
    out: np.ndarray = (v0 - np.sqrt(np.maximum(v0 * v0 - 2.0 * a * j, 0.0))) / a
    return out
