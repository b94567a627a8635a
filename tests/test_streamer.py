"""drivers.streamer.StepStreamer against a recording step output on a manual clock: every step is
handed over before its time and never more than the lookahead ahead, a stall stops the output
without playing anything overdue, on_chunk can end a stream, and a chunk queued under a fault is
discarded."""

from __future__ import annotations

import numpy as np
import pytest

from drivers.base import StepOutput
from drivers.clock import ManualClock
from drivers.streamer import STALL_TOLERANCE_S, SoftStop, StepStreamer, StreamStall, ramp_to_rest


class _Recorder(StepOutput):
    """Keeps every queue() call with the clock time it came at; a step 'plays' when its time has
    passed and it was not stopped before."""

    def __init__(self, clock: ManualClock) -> None:
        self.clock = clock
        self.calls: list[tuple[float, np.ndarray]] = []
        self.pending = np.zeros(0)
        self.played: list[float] = []
        self.stops = 0

    def _play(self) -> None:
        due = self.pending <= self.clock.now()
        self.played.extend(self.pending[due].tolist())
        self.pending = self.pending[~due]

    def queue(self, times_s, dirs):
        self._play()
        times_s = np.asarray(times_s, dtype=float)
        assert times_s[0] >= self.clock.now() - STALL_TOLERANCE_S, "a step handed over after its time"
        self.calls.append((self.clock.now(), times_s))
        self.pending = np.concatenate([self.pending, times_s])

    def queued_until(self):
        self._play()
        return float(self.pending[-1]) if self.pending.size else self.clock.now()

    def position_steps(self):
        return len(self.played)

    def steps_emitted(self):
        self._play()
        return len(self.played)

    def stop(self):
        self._play()
        self.pending = np.zeros(0)
        self.stops += 1

    def zero(self, position_steps=0):
        pass


def _setup(lookahead=0.3, chunk=0.05):
    clock = ManualClock(10.0)
    out = _Recorder(clock)
    return clock, out, StepStreamer(out, clock, lookahead_s=lookahead, chunk_s=chunk)


def test_every_step_plays_on_time_with_a_bounded_lookahead():
    clock, out, streamer = _setup()
    times = np.cumsum(np.full(2000, 1e-3))            # 2 s of 1 kHz steps
    st = streamer.stream(times, np.ones(2000, dtype=np.int8))
    assert len(out.played) == 2000 and st.steps_queued == 2000
    np.testing.assert_allclose(out.played, st.t_start + times)
    for when, batch in out.calls:
        assert batch[-1] - when <= streamer.lookahead_s + 1e-12     # never more than the lookahead
    assert st.min_queued_s >= streamer.lookahead_s - streamer.chunk_s - 1e-9
    assert st.late_chunks == 0 and st.t_start >= 10.0 + streamer.lead_s - 1e-12


def test_a_stall_stops_the_output_and_never_plays_overdue_steps():
    clock, out, streamer = _setup()
    times = np.cumsum(np.full(2000, 1e-3))
    frozen = []

    def freeze(tick):
        if tick.elapsed_s > 0.5 and not frozen:      # the host freezes for 1 s
            frozen.append(clock.now())
            clock.sleep(1.0)
    with pytest.raises(StreamStall, match="stalled"):
        streamer.stream(times, np.ones(2000, dtype=np.int8), on_chunk=freeze)
    t_freeze = frozen[0]
    assert out.stops >= 1 and out.pending.size == 0
    # what had been handed over before the freeze played; nothing was handed over after it
    assert all(when <= t_freeze for when, _ in out.calls)
    assert max(out.played) <= t_freeze + streamer.lookahead_s + 1e-9
    assert len(out.played) < 2000


def test_a_refill_barely_late_is_not_a_stall():
    clock, out, streamer = _setup(lookahead=0.06, chunk=0.02)
    times = np.cumsum(np.full(300, 1e-3))
    late = []

    def slow(tick):   # come back later than the queued horizon, but within the stall tolerance
        if tick.elapsed_s > 0.05 and not late:
            late.append(True)
            clock.sleep(streamer.lookahead_s + 0.5 * STALL_TOLERANCE_S)
    st = streamer.stream(times, np.ones(300, dtype=np.int8), on_chunk=slow)
    assert len(out.played) == 300 and st.late_chunks >= 1
    lateness = max(when - batch[0] for when, batch in out.calls)
    assert 0 < lateness <= STALL_TOLERANCE_S                        # late, but within the tolerance


def test_on_chunk_can_end_a_stream_early_and_the_output_stops():
    clock, out, streamer = _setup()
    times = np.cumsum(np.full(2000, 1e-3))
    st = streamer.stream(times, np.ones(2000, dtype=np.int8), on_chunk=lambda tick: tick.elapsed_s > 0.2)
    assert st.ended_early and out.pending.size == 0 and 150 < len(out.played) < 400


def test_a_chunk_queued_under_a_fault_is_discarded_before_it_plays():
    clock, out, streamer = _setup()
    times = np.cumsum(np.full(2000, 1e-3))
    fault = {"on": False}

    def check():
        if fault["on"]:
            raise RuntimeError("fault")

    def tripped():   # the fault lands while the second chunk is being queued
        if len(out.calls) == 2:
            fault["on"] = True
        return fault["on"]
    with pytest.raises(RuntimeError, match="fault"):
        streamer.stream(times, np.ones(2000, dtype=np.int8), check=check, tripped=tripped)
    second = out.calls[1][1]
    assert not set(second.tolist()) & set(out.played)               # none of that chunk played
    assert out.pending.size == 0



# ---- soft stop: an operator abort ramps to rest, anything else cuts ----------------------------

def test_ramp_to_rest_is_exact_constant_deceleration():
    v0, a = 4000.0, 50_000.0                          # steps/s, steps/s^2
    t = ramp_to_rest(v0, a)
    assert t.size == int(v0 * v0 / (2 * a))           # 160 steps: the distance v0^2 / 2a
    s = v0 * t - 0.5 * a * t * t                       # s(t) of the constant deceleration
    np.testing.assert_allclose(s, np.arange(1, t.size + 1), atol=1e-6)
    assert np.all(np.diff(t) > 0) and t[-1] <= v0 / a + 1e-12
    assert np.all(np.diff(np.diff(t)) > 0)             # every interval longer than the one before
    assert ramp_to_rest(0.0, a).size == 0 and ramp_to_rest(v0, 0.0).size == 0


class _Abort(Exception):
    pass


def _aborting(clock, at_s):
    t_abort = {"t": None}

    def check():
        if t_abort["t"] is None and clock.now() >= at_s:
            t_abort["t"] = clock.now()
        if t_abort["t"] is not None:
            raise _Abort()
    return check, t_abort


def test_a_soft_stop_follows_the_schedule_then_decelerates_to_rest():
    clock, out, streamer = _setup()
    times = np.cumsum(np.full(4000, 2.5e-4))           # 4 kHz steps for 1 s
    check, when = _aborting(clock, 10.4)
    decel = 40_000.0                                    # steps/s^2: 4000 steps/s stop in 0.1 s, 200 steps
    with pytest.raises(_Abort):
        streamer.stream(times, np.ones(4000, dtype=np.int8), check=check,
                        soft=lambda exc: SoftStop(decel, -1e9, 1e9) if isinstance(exc, _Abort) else None)
    clock.sleep(1.0)
    out._play()
    played = np.asarray(out.played)
    st = streamer.last
    t_abort = when["t"]
    before = played[played <= t_abort]
    np.testing.assert_allclose(before, st.t_start + times[: before.size])   # the plan up to the abort
    gaps = np.diff(played)
    n = before.size
    assert gaps[n - 2: n + 10].max() < 2.5e-4 * 1.05       # no hole in the train where the ramp takes over
    assert np.all(gaps[before.size:] >= 2.5e-4 - 1e-12)  # never faster than the schedule's speed
    assert st.ramp_steps == pytest.approx(200, abs=2) and len(played) - before.size == pytest.approx(200 + 4, abs=6)
    assert played[-1] - t_abort == pytest.approx(st.ramp_s, abs=1e-9) and st.ramp_s <= 0.1 + 0.002
    # the speed falls at the given rate: v = 1 / gap against time is a line of slope -decel
    ramp_t, v = played[-200:-1], 1.0 / gaps[-199:]
    slope = np.polyfit(ramp_t, v, 1)[0]
    assert slope == pytest.approx(-decel, rel=0.03)


def test_a_soft_stop_is_harder_near_the_travel_end_and_cuts_at_it():
    clock, out, streamer = _setup()
    times = np.cumsum(np.full(4000, 2.5e-4))
    check, when = _aborting(clock, 10.4)
    with pytest.raises(_Abort):                         # 50 steps of room left: v0^2 / 2 x 50 = 160,000 steps/s^2
        streamer.stream(times, np.ones(4000, dtype=np.int8), check=check,
                        soft=lambda exc: SoftStop(40_000.0, -1e9, 1430.0 + 50.0))
    clock.sleep(1.0)
    out._play()
    assert len(out.played) <= 1430 + 50 + 1
    assert streamer.last.ramp_steps > 0


def test_anything_but_a_soft_stop_cuts_at_once():
    clock, out, streamer = _setup()
    times = np.cumsum(np.full(4000, 2.5e-4))
    check, when = _aborting(clock, 10.4)
    with pytest.raises(_Abort):
        streamer.stream(times, np.ones(4000, dtype=np.int8), check=check, soft=lambda exc: None)
    clock.sleep(1.0)
    out._play()
    assert max(out.played) <= when["t"] and streamer.last.ramp_steps == 0


def test_a_fault_during_the_ramp_cuts_it():
    """An e-stop 20 ms into an abort's ramp: nothing of the ramp plays after it (the interlocks
    stop the output; the ramp must not be queued again or waited out)."""
    clock, out, streamer = _setup()
    times = np.cumsum(np.full(4000, 2.5e-4))
    check, when = _aborting(clock, 10.4)
    trip = {"at": None}

    def tripped():
        if when["t"] is not None and clock.now() >= when["t"] + 0.02:
            if trip["at"] is None:
                trip["at"] = clock.now()
                out.stop()                                # what Interlocks.trip() does
            return True
        return False
    with pytest.raises(_Abort):
        streamer.stream(times, np.ones(4000, dtype=np.int8), check=check, tripped=tripped,
                        soft=lambda exc: SoftStop(40_000.0, -1e9, 1e9))
    clock.sleep(1.0)
    out._play()
    assert trip["at"] is not None and max(out.played) <= trip["at"] + 1e-9
    assert streamer.last.ramp_steps == 0                  # the row does not claim a ramp to rest
