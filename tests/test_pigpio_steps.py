"""pigpio step output against a recording stand-in of the pigpio client.

The stand-in records every call and plays the waves on a fake clock the way pigpiod does with
WAVE_MODE_ONE_SHOT_SYNC (one wave playing, at most one waiting; a wave waits for the previous one
to end). The truth is the requested step times: the edges the stand-in would put on the pins,
rebuilt from nothing but the pulse delays it received, must match them to 1 us.
"""

from __future__ import annotations

import threading
import time
from collections import namedtuple

import numpy as np
import pytest

from drivers.base import Clock, DriverError
from drivers.clock import ManualClock
from drivers.pigpio_steps import NO_TX_WAVE, WAVE_MODE_ONE_SHOT_SYNC, PigpioStepOutput, connect_pigpio
from drivers.pulses import plan_wave

STEP, DIR = 18, 20
PW_S, SETUP_S = 5e-6, 5e-6
Pulse = namedtuple("Pulse", "gpio_on gpio_off delay")


class FastClock(Clock):
    """Real time running `speed` times faster (for tests with the feeder thread running)."""

    realtime = False

    def __init__(self, speed: float = 20.0, t0: float = 1000.0) -> None:
        self.speed, self.t0, self.m0 = speed, t0, time.monotonic()

    def now(self) -> float:
        return self.t0 + (time.monotonic() - self.m0) * self.speed

    def sleep(self, dt: float) -> None:
        if dt > 0:
            time.sleep(dt / self.speed)


class RecordingPi:
    """Records every pigpio call; simulates the DMA wave player against the fake clock."""

    pulse = staticmethod(Pulse)

    def __init__(self, clock: ManualClock, *, max_pulses: int = 12000, max_cbs: int = 25016,
                 lookahead_s: float | None = None) -> None:
        self.clock = clock
        self.max_pulses, self.max_cbs = max_pulses, max_cbs
        self.lookahead_s = lookahead_s
        self.calls: list[tuple] = []
        self.levels: dict[int, int] = {}
        self.modes: dict[int, int] = {}
        self.building: list[Pulse] = []
        self.waves: dict[int, tuple[list[Pulse], int]] = {}   # id -> (pulses, cbs)
        self.tx: list[list] = []          # [id, start_s, end_s] in play order
        self.played: list[dict] = []      # every sent wave: id, start, pulses, cut (stop time)
        self.max_queued = 0.0
        self.queued_checks = 0
        self.connected = True

    # -- helpers
    def _now(self):
        return self.clock.now()

    def queued(self) -> float:
        now = self._now()
        return max([e[2] - now for e in self.tx] + [0.0])

    def _record(self, *call):
        self.calls.append(call)

    # -- pigpio API
    def set_mode(self, gpio, mode):
        self._record("set_mode", gpio, mode)
        self.modes[gpio] = mode

    def write(self, gpio, level):
        self._record("write", gpio, level)
        self.levels[gpio] = level

    def wave_clear(self):
        self._record("wave_clear")
        self.waves.clear()
        self.building = []
        now = self._now()
        assert not any(e[1] <= now < e[2] or e[1] > now for e in self.tx), "wave_clear while playing"
        self.tx = []

    def wave_add_new(self):
        self._record("wave_add_new")
        self.building = []

    def wave_add_generic(self, pulses):
        self._record("wave_add_generic", len(pulses))
        for p in pulses:
            assert p.delay >= 0 and int(p.delay) == p.delay
        self.building.extend(pulses)
        return len(self.building)

    def wave_get_max_pulses(self):
        return self.max_pulses

    def wave_get_max_cbs(self):
        return self.max_cbs

    def _create(self, share: float) -> int:
        pulses, self.building = self.building, []
        cbs = sum(bool(p.gpio_on) + bool(p.gpio_off) + bool(p.delay) for p in pulses)
        assert len(pulses) <= self.max_pulses * share, f"{len(pulses)} pulses > per-wave limit"
        assert cbs <= self.max_cbs * share, f"{cbs} control blocks > per-wave limit"
        assert sum(c for _, c in self.waves.values()) + cbs <= self.max_cbs, "DMA control blocks exhausted"
        wid = next(i for i in range(10_000) if i not in self.waves)
        self.waves[wid] = (pulses, cbs)
        return wid

    def wave_create(self):
        self._record("wave_create")
        return self._create(1.0)

    def wave_create_and_pad(self, percent):
        self._record("wave_create_and_pad", percent)
        return self._create(percent / 100.0)

    def wave_delete(self, wid):
        self._record("wave_delete", wid)
        now = self._now()
        assert not any(e[0] == wid and e[2] > now for e in self.tx), "deleted a wave still in use"
        del self.waves[wid]

    def wave_send_using_mode(self, wid, mode):
        self._record("wave_send_using_mode", wid, mode)
        assert mode == WAVE_MODE_ONE_SHOT_SYNC
        now = self._now()
        assert not any(e[1] > now for e in self.tx), "a second waiting SYNC wave would replace the first"
        pulses, _ = self.waves[wid]
        busy_until = max([e[2] for e in self.tx if e[2] > now] + [now])
        dur = sum(p.delay for p in pulses) * 1e-6
        self.tx = [e for e in self.tx if e[2] > now] + [[wid, busy_until, busy_until + dur]]
        self.played.append({"id": wid, "start": busy_until, "pulses": list(pulses), "cut": None})
        q = self.queued()
        self.max_queued = max(self.max_queued, q)
        if self.lookahead_s is not None:
            assert q <= self.lookahead_s + 1e-9, f"{q:.4f} s queued > lookahead {self.lookahead_s}"
        return 0

    def wave_tx_at(self):
        now = self._now()
        for e in self.tx:
            if e[1] <= now < e[2]:
                return e[0]
        return NO_TX_WAVE

    def wave_tx_busy(self):
        now = self._now()
        return int(any(e[2] > now for e in self.tx))

    def wave_tx_stop(self):
        self._record("wave_tx_stop")
        now = self._now()
        for rec in self.played:
            if rec["cut"] is None:
                rec["cut"] = now
        self.tx = []


def replay(pi: RecordingPi):
    """Pin edges from the recorded waves: (time s, gpio_on mask, gpio_off mask) in play order.

    Back-to-back waves are replayed on one integer microsecond timeline from the first wave's
    start, so the result is exactly what the delays add up to.
    """
    times, on, off = [], [], []
    base, t_us = None, 0
    prev_end = None
    for rec in pi.played:
        if base is None or abs(rec["start"] - prev_end) > 1e-9:  # a new stream (after idle)
            base, t_us = rec["start"], 0
        for p in rec["pulses"]:
            t = base + t_us * 1e-6
            if rec["cut"] is not None and t >= rec["cut"]:
                break
            times.append(t)
            on.append(p.gpio_on)
            off.append(p.gpio_off)
            t_us += p.delay
        prev_end = base + t_us * 1e-6
    return np.array(times), np.array(on, dtype=np.int64), np.array(off, dtype=np.int64)


def step_edges(pi):
    t, on, off = replay(pi)
    return t[(on & (1 << STEP)) != 0]


def played_index(edges, times, tol=0.5e-6 + 1e-9):
    """Index of the requested step each played STEP edge is, checking it was played at its own time
    (to the rounding) - on a ManualClock a stream has no submit latency, so this is exact."""
    k = np.clip(np.searchsorted(times, edges), 1, times.size - 1)
    k = np.where(np.abs(times[k - 1] - edges) < np.abs(times[k] - edges), k - 1, k)
    assert np.all(np.abs(times[k] - edges) <= tol), "a step played away from its requested time"
    assert np.all(np.diff(k) > 0), "a step played twice or out of order"
    return k


def match_runs(edges, times, tol=1.5e-6, m=8):
    """(index of the requested step each played edge is, offset of each edge) when every stream
    plays a run of consecutive requested steps at one constant offset (its submit latency) and a
    restart may skip steps. The requested intervals must be irregular: the intervals of a run's
    first m edges then say where in the schedule it starts."""
    from numpy.lib.stride_tricks import sliding_window_view

    dt_req, dt_ed = np.diff(times), np.diff(edges)
    idx = np.empty(edges.size, np.int64)
    i, k = 0, 0
    while i < edges.size:
        w = min(m, edges.size - 1 - i)
        if w == 0:   # a lone last edge: the next step after the previous run, or a later one
            off = edges[i - 1] - times[idx[i - 1]] if i else 0.0
            c = int(np.argmin(np.abs(times[k:] - (edges[i] - off)))) + k
        else:
            win = sliding_window_view(dt_req[k:], w)
            ok = np.all(np.abs(win - dt_ed[i:i + w]) <= tol, axis=1)
            assert ok.any(), f"edges from {i} on match no run of requested steps"
            c = int(np.argmax(ok)) + k
        # extend the run while the edge intervals equal the requested ones
        r = min(edges.size - 1 - i, times.size - 1 - c)
        bad = np.abs(dt_ed[i:i + r] - dt_req[c:c + r]) > tol
        run = int(np.argmax(bad)) + 1 if bad.any() else r + 1
        idx[i:i + run] = np.arange(c, c + run)
        i, k = i + run, c + run
    return idx, edges - times[idx]


def make_output(clock, pi, lookahead=0.3, **kw):
    return PigpioStepOutput(clock, pi, step_pin=STEP, dir_pin=DIR, pulse_width_s=PW_S,
                            dir_setup_s=SETUP_S, lookahead_s=lookahead, start_thread=False, **kw)


def random_motion(n: int, t0: float, seed: int = 1):
    """n steps: intervals 150 us .. 1.5 ms with sub-microsecond fractions, reversals every 50-3000."""
    rng = np.random.default_rng(seed)
    dt = rng.uniform(150e-6, 1.5e-3, n)
    times = t0 + np.cumsum(dt)
    runs = rng.integers(50, 3000, n // 50 + 2)
    dirs = np.repeat(np.resize([1, -1], runs.size), runs)[:n].astype(np.int8)
    return times, dirs


def pump(out, pi, clock, lookahead, poll=0.03, limit=1e6):
    """Run the feeder like its thread would; check the hardware queue at every iteration."""
    worst = 0.0
    steps = 0
    while out.busy() and steps < limit:
        out.service()
        q = pi.queued()
        worst = max(worst, q)
        assert q <= lookahead + 1e-9, f"{q} s queued at t={clock.now()}"
        clock.t += poll
        steps += 1
    return worst


def test_100k_steps_reproduced_to_1us_without_drift_and_bounded_queue():
    clock = ManualClock(1000.0)
    lookahead = 0.3
    pi = RecordingPi(clock, lookahead_s=lookahead)
    out = make_output(clock, pi, lookahead)
    times, dirs = random_motion(100_000, clock.now() + 0.05)
    out.queue(times, dirs)
    worst = pump(out, pi, clock, lookahead)
    edges = step_edges(pi)
    assert edges.size == times.size
    err = edges - times
    assert np.max(np.abs(err)) <= 0.5e-6 + 1e-9          # each step within rounding of its time
    assert np.max(np.abs(err[-1000:])) <= 0.5e-6 + 1e-9  # ... also at the end: no drift
    # integer check: the summed delays equal the rounded absolute times exactly
    anchor = pi.played[0]["start"]
    assert np.array_equal(np.rint((edges - anchor) * 1e6), np.rint((times - anchor) * 1e6))
    assert out.steps_emitted() == 100_000
    assert out.position_steps() == int(dirs.astype(np.int64).sum())
    assert 0.1 < worst <= lookahead
    assert out.underruns() == 0
    assert not pi.waves  # every finished wave was deleted
    # STEP pulses are pulse_width wide
    t, on, off = replay(pi)
    falls = t[(off & (1 << STEP)) != 0]
    assert np.allclose(falls - edges, PW_S, atol=1e-9)


def test_chunked_feeding_like_the_engine_is_seamless():
    clock = ManualClock(1000.0)
    pi = RecordingPi(clock, lookahead_s=0.2)
    out = make_output(clock, pi, 0.2)
    times, dirs = random_motion(20_000, clock.now() + 0.05, seed=7)
    i = 0
    while i < times.size or out.busy():
        # the engine keeps ~0.25 s queued on the host, in 0.1 s chunks
        while i < times.size and times[i] < clock.now() + 0.25:
            j = int(np.searchsorted(times, times[i] + 0.1))
            out.queue(times[i:j], dirs[i:j])
            i = j
        out.service()
        assert pi.queued() <= 0.2 + 1e-9
        clock.t += 0.02
    edges = step_edges(pi)
    assert edges.size == times.size
    assert np.max(np.abs(edges - times)) <= 0.5e-6 + 1e-9
    assert out.underruns() == 0


def test_direction_reversals_get_the_setup_time():
    clock = ManualClock(1000.0)
    pi = RecordingPi(clock)
    out = make_output(clock, pi)
    t0 = clock.now() + 0.01
    # alternate direction every 3 steps with the tightest legal reversal gap
    gap = PW_S + SETUP_S + 2.2e-6
    n = 3000
    dirs = np.repeat(np.resize([1, -1], n // 3 + 1), 3)[:n].astype(np.int8)
    dt = np.where(np.diff(dirs, prepend=dirs[0]) != 0, gap, 50e-6)
    times = t0 + np.cumsum(dt)
    out.queue(times, dirs)
    pump(out, pi, clock, 0.3, poll=0.01)
    t, on, off = replay(pi)
    dir_bit, step_bit = 1 << DIR, 1 << STEP
    level = pi.calls and [c for c in pi.calls if c[:2] == ("write", DIR)][-1][2]
    last_change = -np.inf
    last_fall = -np.inf
    k = 0
    for ti, o, f in zip(t, on, off):
        if (o | f) & dir_bit:
            new = 1 if o & dir_bit else 0
            if new != level:
                assert ti >= last_fall - 1e-9, "DIR changed while STEP was high"
                last_change, level = ti, new
        if o & step_bit:
            assert level == (1 if dirs[k] > 0 else 0), f"step {k} sent with the wrong DIR"
            if k and dirs[k] != dirs[k - 1]:
                assert ti - last_change >= SETUP_S - 1e-9, f"step {k}: DIR set only {ti - last_change} s before"
            k += 1
        if f & step_bit:
            last_fall = ti
    assert k == n
    assert out.position_steps() == int(dirs.astype(np.int64).sum())


def test_first_step_of_a_stream_in_the_other_direction_gets_setup():
    clock = ManualClock(1000.0)
    pi = RecordingPi(clock)
    out = make_output(clock, pi)
    out.queue(clock.now() + 0.001 + np.arange(5) * 1e-3, -np.ones(5, np.int8))
    pump(out, pi, clock, 0.3, poll=0.01)
    t, on, off = replay(pi)
    dir_low = t[(off & (1 << DIR)) != 0]
    first_step = t[(on & (1 << STEP)) != 0][0]
    assert dir_low.size == 1 and first_step - dir_low[0] >= SETUP_S - 1e-9
    assert out.position_steps() == -5


def test_per_wave_pulse_and_control_block_limits_respected():
    clock = ManualClock(1000.0)
    lookahead = 0.1
    pi = RecordingPi(clock, max_pulses=300, max_cbs=900, lookahead_s=lookahead)  # tiny limits
    out = make_output(clock, pi, lookahead)
    n = 20_000
    times = clock.now() + 0.01 + np.arange(n) / 6142.0   # 0.5 m/s worth of steps
    out.queue(times, np.ones(n, np.int8))
    pump(out, pi, clock, lookahead, poll=0.002)
    sizes = [len(r["pulses"]) for r in pi.played]
    assert max(sizes) <= 300 * 0.33 and max(sizes) <= 900 * 0.33 / 3 + 1
    assert len(sizes) > n * 2 / 100  # many small waves were needed
    edges = step_edges(pi)
    assert edges.size == n and np.max(np.abs(edges - times)) <= 0.5e-6 + 1e-9


def test_stop_discards_queue_and_counts_only_emitted_steps():
    clock = ManualClock(1000.0)
    pi = RecordingPi(clock)
    out = make_output(clock, pi)
    n = 5000
    times = clock.now() + 0.01 + np.arange(n) * 1e-3
    out.queue(times, np.ones(n, np.int8))
    for _ in range(30):   # 0.6 s
        out.service()
        clock.t += 0.02
    t_stop = clock.now()
    out.stop()
    out.stop()  # repeatable
    expected = int(np.sum(times <= t_stop))
    assert out.steps_emitted() == expected == out.position_steps()
    assert step_edges(pi).size == expected
    assert pi.levels[STEP] == 0 and not pi.wave_tx_busy()
    sent = len(pi.played)
    for _ in range(20):
        out.service()
        clock.t += 0.02
    assert len(pi.played) == sent  # nothing plays after a stop
    assert out.queued_until() == clock.now()
    # queueing again after a stop works
    out.queue(clock.now() + 0.01 + np.arange(10) * 1e-3, -np.ones(10, np.int8))
    pump(out, pi, clock, 0.3)
    assert out.position_steps() == expected - 10
    out.zero(0)
    assert out.position_steps() == 0


def test_steps_of_the_second_wave_count_before_the_feeder_retires_the_first():
    """Between two feeder polls the oldest wave may have finished while the next one plays: the
    steps of both count (in the live count and in what a stop() keeps), not only the oldest's."""
    clock = ManualClock(1000.0)
    pi = RecordingPi(clock)
    out = make_output(clock, pi)
    n = 5000
    times = clock.now() + 0.01 + np.arange(n) * 1e-3
    out.queue(times, np.ones(n, np.int8))
    out.service()                      # two waves outstanding, no further poll
    first_end = pi.tx[0][2]
    clock.t = first_end + 0.05         # the first wave is over, the second plays
    due = int(np.sum(times <= clock.now()))
    assert due > int(np.sum(times <= first_end)) + 40
    assert out.steps_emitted() == due == out.position_steps()
    out.stop()
    assert step_edges(pi).size == due  # what really reached the pins ...
    assert out.steps_emitted() == due == out.position_steps()  # ... is what the count keeps


def test_stop_from_another_thread_while_the_feeder_thread_runs():
    # 4x real time: the 0.3 s lookahead is 75 ms of wall time, so a loaded CI machine that starves
    # the feeder thread for a while rarely underruns; if it does, the steps it could no longer play
    # on time are dropped and the stream restarts on time, which is checked below
    speed = 4.0
    clock = FastClock(speed=speed)
    pi = RecordingPi(clock)
    out = PigpioStepOutput(clock, pi, step_pin=STEP, dir_pin=DIR, lookahead_s=0.3, poll_s=0.02)
    n = 100_000
    rng = np.random.default_rng(5)
    times = clock.now() + 0.1 + np.cumsum(rng.uniform(0.5e-3, 1.5e-3, n))   # 100 s of motion
    out.queue(times, np.ones(n, np.int8))
    while clock.now() < times[0] + 2.0:
        time.sleep(0.002)
    stopper = threading.Thread(target=out.stop)
    t_call = clock.now()
    stopper.start()
    stopper.join(1.0)
    t_stop = clock.now()
    assert not pi.wave_tx_busy()
    emitted = out.steps_emitted()
    assert 1000 < emitted < int(np.sum(times <= t_stop)) + 1
    edges = step_edges(pi)
    # counted from the stop instant: +-1 step at the cut, plus the steps due while stop() itself
    # ran (the driver reads its clock a moment before or after the hardware halts; on a loaded
    # machine that moment can span a few steps)
    slack = 1 + int(np.sum((times > t_call) & (times <= t_stop)))
    assert abs(edges.size - emitted) <= slack
    # each stream plays a run of consecutive steps at one constant submit latency, no drift; a new
    # run starts only where the queue ran dry, after the steps it could no longer play on time
    # were dropped (never played late)
    idx, err = match_runs(edges, times)
    starts = np.flatnonzero(np.diff(idx) > 1) + 1
    assert starts.size <= out.underruns()
    jump = np.abs(np.diff(err)) > 2e-6
    assert np.all(np.diff(idx)[jump] > 1)     # the offset changes only where steps were dropped
    skipped = int(idx[0]) + int(np.sum(np.diff(idx) - 1))
    assert skipped <= out.dropped_steps       # every step not played was dropped and counted
    assert out.underruns() > 0 or (skipped == out.dropped_steps == 0)
    assert 0 <= err[0] < 0.5                  # the first stream starts within 125 ms of wall time
    assert out.latency_s() == pytest.approx(err[-1], abs=0.005 * speed)  # and the driver knows it
    time.sleep(0.05)
    assert out.steps_emitted() == emitted  # nothing more after the stop
    out.close()
    assert out.error is None


def test_a_feeder_that_dies_stops_the_motor_and_refuses_more_steps():
    """A hardware error in the feeder halts the output, and the next queue() says so instead of
    buffering steps nobody will ever play (a trial would otherwise 'complete' without moving)."""
    clock = ManualClock(1000.0)

    class BrokenPi(RecordingPi):
        def wave_add_generic(self, pulses):
            if len(self.played) >= 1:
                raise ConnectionResetError("pigpiod went away")
            return super().wave_add_generic(pulses)

    pi = BrokenPi(clock)
    out = make_output(clock, pi)
    n = 2000
    out.queue(clock.now() + 0.01 + np.arange(n) * 1e-3, np.ones(n, np.int8))
    out._run()                         # the feeder thread's loop, in this thread: returns on death
    assert isinstance(out.error, DriverError) and isinstance(out.error.__cause__, ConnectionResetError)
    assert not pi.wave_tx_busy() and pi.levels[STEP] == 0
    assert not out.busy()
    with pytest.raises(DriverError, match="feeder stopped.*pigpiod went away"):
        out.queue(np.array([clock.now() + 1.0]), np.array([1]))


def test_a_stop_whose_hardware_call_fails_still_discards_the_buffer():
    """If the daemon connection breaks during stop(), the caller hears about it, and the steps
    buffered on the host are gone anyway: they must never play when motion is queued again."""
    clock = ManualClock(1000.0)

    class FlakyPi(RecordingPi):
        fail = False

        def wave_tx_stop(self):
            super().wave_tx_stop()
            if self.fail:
                raise ConnectionResetError("pigpiod connection lost")

    pi = FlakyPi(clock)
    out = make_output(clock, pi)
    n = 5000
    times = clock.now() + 0.01 + np.arange(n) * 1e-3   # 5 s of motion
    out.queue(times, np.ones(n, np.int8))
    for _ in range(10):
        out.service()
        clock.t += 0.02
    pi.fail = True
    with pytest.raises(ConnectionResetError):
        out.stop()
    pi.fail = False
    assert not out.busy()
    done = out.steps_emitted()
    assert done == int(np.sum(times <= clock.now()))
    out.queue(np.array([clock.now() + 0.01]), np.array([-1]))   # a new, one-step motion
    pump(out, pi, clock, 0.3)
    assert out.steps_emitted() == done + 1 and out.position_steps() == done - 1


def test_a_host_stall_drops_the_overdue_steps_and_plays_the_rest_on_time():
    """Issue 13: steps whose time has passed are never played. The host stalls for 1 s with steps
    still buffered: the hardware plays what it holds and runs dry; on resume the feeder drops every
    step it can no longer play at its own time, counts one underrun and plays the rest on time
    (the old feeder replayed the rest of the motion ~1 s late)."""
    clock = ManualClock(1000.0)
    pi = RecordingPi(clock)
    out = make_output(clock, pi)
    n = 2000
    times = clock.now() + 0.01 + np.arange(n) * 1e-3
    out.queue(times, np.ones(n, np.int8))
    out.service()
    dry = pi.tx[-1][2]      # the hardware holds motion up to here
    clock.t += 1.0          # the host stalls for 1 s: the queue runs dry
    t_resume = clock.now()
    pump(out, pi, clock, 0.3, poll=0.02)
    assert out.underruns() == 1
    edges = step_edges(pi)
    k = played_index(edges, times)           # every played step at its own time, to 0.5 us
    lead = out.MIN_LEAD_S
    expect = (times < dry) | (times >= t_resume + lead)
    assert np.array_equal(k, np.flatnonzero(expect))   # played: held before the stall, due after it
    assert out.dropped_steps == n - edges.size == int(np.sum((times >= dry) & (times < t_resume + lead)))
    assert out.steps_emitted() == edges.size == out.position_steps()
    assert out.latency_s() == 0.0


def test_a_motion_queued_late_after_the_stream_ended_drops_its_passed_steps():
    """The stream had ended (everything played, nothing buffered) when the host stalled; the
    caller then queues the schedule it owes, already overdue: its passed steps are dropped and
    counted, the rest plays on time. A first step overdue by less than one feeder poll (the
    feeder's own wake-up delay) still plays, at one constant offset that latency_s() reports."""
    clock = ManualClock(1000.0)
    pi = RecordingPi(clock)
    out = make_output(clock, pi)
    assert out.poll_s == pytest.approx(0.03)
    n = 1000
    times = clock.now() - 0.5 + np.arange(n) * 1e-3      # 0.5 s overdue
    out.queue(times, np.ones(n, np.int8))
    t_start = clock.now()
    pump(out, pi, clock, 0.3, poll=0.02)
    edges = step_edges(pi)
    k = played_index(edges, times)
    assert np.array_equal(k, np.flatnonzero(times >= t_start + out.MIN_LEAD_S))
    assert out.underruns() == 1 and out.dropped_steps == n - edges.size
    # within one poll: played whole, late by a constant offset of poll + lead at most
    clock.t += 1.0
    times2 = clock.now() - 0.01 + np.arange(50) * 1e-3
    out.queue(times2, np.ones(50, np.int8))
    pump(out, pi, clock, 0.3, poll=0.02)
    late = step_edges(pi)[edges.size:] - times2
    assert late.size == 50 and np.ptp(late) <= 1e-6 + 1e-9
    assert 0.01 <= late[0] <= out.poll_s + out.MIN_LEAD_S
    assert out.latency_s() == pytest.approx(late[0], abs=1e-6)
    assert out.underruns() == 1


def test_a_feeder_polling_slower_than_its_shortest_wave_drops_steps_never_plays_them_late():
    """A tiny pulse budget (13 pulses: at most 6 steps a wave) and a burst of steps 0.3 ms apart:
    a wave then lasts ~1.8 ms while the feeder polls every 5 ms, and pigpio holds only one waiting
    wave, so the hardware must run dry. The feeder drops what it can no longer play on time and
    counts it; no step is ever played late, and the motion after the burst plays whole."""
    clock = ManualClock(1000.0)
    pi = RecordingPi(clock, max_pulses=40, max_cbs=120)
    out = make_output(clock, pi)
    assert out.max_pulses == 13
    t0 = clock.now() + 0.01
    times = np.concatenate((t0 + np.arange(20) * 10e-3,               # 100 steps/s
                            t0 + 0.2 + np.arange(60) * 0.3e-3,        # the burst
                            t0 + 0.25 + np.arange(40) * 10e-3))
    dirs = np.ones(times.size, np.int8)
    dirs[70:] = -1                                                     # a reversal in the burst
    out.queue(times, dirs)
    pump(out, pi, clock, 0.3, poll=0.005)
    durations = [sum(p.delay for p in r["pulses"]) * 1e-6 for r in pi.played]
    assert min(durations) < 0.005                  # the hardware really could not be kept fed
    edges = step_edges(pi)
    k = played_index(edges, times)                 # every played step at its own time
    assert out.underruns() >= 1 and out.dropped_steps == times.size - edges.size > 0
    assert np.all(np.isin(np.arange(20), k)) and np.all(np.isin(np.arange(80, 120), k))
    assert out.position_steps() == int(dirs[k].astype(np.int64).sum())


def test_a_wave_that_starts_on_its_first_step_uses_the_whole_pulse_budget():
    """A wave needs 2 pulses a step, 1 a reversal, and a lead delay only when its first step group
    comes after the wave start. Mid-stream a wave starts exactly on its first group, so no lead:
    6 steps with one reversal fill a 13-pulse budget (the planner used to reserve the lead pulse
    anyway and stopped at 5)."""
    s_us = 1000 + np.arange(10) * 100
    dirs = np.array([1, 1, 1, -1, -1, -1, -1, -1, -1, -1], np.int8)
    kw = dict(prev_dir=1, max_span_us=10**6, max_pulses=13, pw_us=5, setup_us_=5, step_mask=1, dir_mask=2)
    on_group, n = plan_wave(s_us, dirs, start_us=1000, **kw)
    assert n == 6 and on_group.n_pulses == 2 * 6 + 1 == 13
    assert on_group.delays_us[0] == 5             # no lead delay: the first pulse is the STEP rise
    ahead, n = plan_wave(s_us, dirs, start_us=900, **kw)
    assert n == 5 and ahead.n_pulses == 1 + 2 * 5 + 1 == 12   # lead delay + 5 steps + reversal


def test_bad_steps_are_refused_with_a_clear_message():
    clock = ManualClock(1000.0)
    out = make_output(clock, RecordingPi(clock))
    with pytest.raises(ValueError, match="strictly increasing"):
        out.queue(np.array([1.0, 1.0]), np.array([1, 1]))
    with pytest.raises(ValueError, match="direction reversal"):
        out.queue(np.array([2.0, 2.0 + 8e-6]), np.array([1, -1]))
    with pytest.raises(ValueError, match=r"\+1 or -1"):
        out.queue(np.array([3.0]), np.array([0]))
    out.queue(np.array([4.0]), np.array([1]))
    with pytest.raises(ValueError, match="after everything queued"):
        out.queue(np.array([3.5]), np.array([1]))


def test_pins_are_claimed_as_outputs_low():
    clock = ManualClock(1000.0)
    pi = RecordingPi(clock)
    make_output(clock, pi)
    assert pi.modes == {STEP: 1, DIR: 1}
    assert pi.levels[STEP] == 0


def test_missing_pigpio_library_names_the_fix():
    try:
        import pigpio  # noqa: F401
    except ImportError:
        with pytest.raises(DriverError, match="pip install"):
            connect_pigpio()
    else:
        pytest.skip("pigpio is installed here")


from hypothesis import example, given, settings, strategies as st  # noqa: E402


def shortest_wave_s(times: np.ndarray, budget: int, lookahead: float) -> float:
    """A lower bound on how long any wave but the last of a stream of `times` lasts, s.

    A wave of k steps needs 2k pulses + 1 per reversal (+ 1 lead delay), at most 3k + 1, so a
    wave the pulse budget cuts short holds k >= (budget - 1) // 3 steps; it starts at (or before)
    its first step and ends where the next wave's first step group begins (at most the DIR setup
    before that step), so it lasts at least k consecutive step intervals less the setup, less 1 us
    of rounding. A wave the span cuts short lasts at least the span less pulse width and setup,
    and the span is lookahead/2: with one wave playing (at most lookahead/2 of it left) the room
    for the next is at least lookahead/2."""
    k = max(1, (budget - 1) // 3)
    by_span = lookahead / 2 - PW_S - SETUP_S - 1e-6
    if times.size <= k:
        return by_span
    return min(by_span, float(np.min(times[k:] - times[:-k])) - SETUP_S - 1e-6)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31), lookahead=st.sampled_from([0.05, 0.1, 0.3, 1.0]),
       max_pulses=st.sampled_from([40, 300, 12000]), poll_frac=st.floats(0.05, 0.45),
       n=st.integers(1, 3000), rate=st.sampled_from([200.0, 2000.0, 6142.0, 20000.0]))
# once failed: the poll (5 ms, from the mean rate) was longer than a 4 ms wave of 5 fast steps
@example(seed=1, lookahead=0.3, max_pulses=40, poll_frac=0.25, n=850, rate=200.0)
def test_property_any_motion_reproduced_exactly_within_limits(seed, lookahead, max_pulses, poll_frac, n, rate):
    """Any motion the hardware can be kept fed with plays every step at its time, to 0.5 us.

    Feasible means: pigpio holds one playing and one waiting wave, so after a wave ends the feeder
    must submit the next before the waiting one ends, i.e. poll faster than the shortest wave
    (shortest_wave_s). The poll is poll_frac (<= 0.45) of that bound. A floor on the step
    intervals keeps the bound >= 0.1 ms / poll_frac, so the poll stays >= 0.1 ms (test run time):
    a small budget then caps the step rate (40 pulses, 13 a wave: k = 4 steps >= 0.5 ms apart at
    poll_frac 0.05), as it would on the Pi."""
    clock = ManualClock(123.456789)
    pi = RecordingPi(clock, max_pulses=max_pulses, max_cbs=3 * max_pulses, lookahead_s=lookahead)
    out = make_output(clock, pi, lookahead)
    k = max(1, (out.max_pulses - 1) // 3)
    dt_min = max(2.2e-5, (1e-4 / poll_frac + SETUP_S + 2e-6) / k)   # every legal spacing, incl. reversals
    rng = np.random.default_rng(seed)
    dt = rng.exponential(1.0 / rate, n) + dt_min
    dirs = np.where(rng.random(n) < 0.02, -1, 1).cumprod().astype(np.int8)
    times = clock.now() + rng.uniform(0.003, 2 * lookahead) + np.cumsum(dt)  # >= the 2 ms start lead
    out.queue(times, dirs)
    poll = poll_frac * shortest_wave_s(times, out.max_pulses, lookahead)
    assert poll >= 1e-4
    pump(out, pi, clock, lookahead, poll=poll)
    edges = step_edges(pi)
    assert edges.size == n
    assert np.max(np.abs(edges - times)) <= 0.5e-6 + 1e-9
    assert out.position_steps() == int(dirs.astype(np.int64).sum())
    assert out.underruns() == 0 and out.dropped_steps == 0
