"""lgpio step output against a recording stand-in of the lgpio module.

The stand-in plays tx_wave() waves back to back on a fake clock (a wave waits for the previous one),
keeps a bounded wave queue with tx_room(), and records every call. Truth = the requested step times.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from drivers.base import DriverError
from drivers.clock import ManualClock
from drivers.lgpio_steps import TX_WAVE, LgpioStepOutput, import_lgpio

STEP, DIR = 18, 20
PW_S, SETUP_S = 5e-6, 5e-6
Pulse = namedtuple("Pulse", "group_bits group_mask pulse_delay")


class RecordingLgpio:
    """Stand-in for the lgpio module: gpiochip/group claims, tx_wave queue, tx_room, tx_busy."""

    TX_PWM, TX_WAVE = 0, 1
    pulse = staticmethod(Pulse)

    def __init__(self, clock, *, capacity: int = 10, frees_on_start: bool = True,
                 lookahead_s: float | None = None) -> None:
        self.clock = clock
        self.capacity = capacity
        self.frees_on_start = frees_on_start   # lgpio may free an entry when its wave starts
        self.lookahead_s = lookahead_s
        self.calls: list[tuple] = []
        self.groups: dict[int, list[int]] = {}
        self.levels: dict[int, int] = {}
        self.tx: list[list] = []       # [start, end]
        self.played: list[dict] = []
        self.max_queued = 0.0

    def gpiochip_open(self, chip):
        self.calls.append(("gpiochip_open", chip))
        return 7

    def gpiochip_close(self, h):
        self.calls.append(("gpiochip_close", h))

    def group_claim_output(self, h, gpios, levels):
        self.calls.append(("group_claim_output", tuple(gpios), tuple(levels)))
        assert gpios[0] not in self.groups, "group already claimed"
        self.groups[gpios[0]] = list(gpios)
        for g, lv in zip(gpios, levels):
            self.levels[g] = lv
        return 0

    def group_free(self, h, leader):
        self.calls.append(("group_free", leader))
        now = self.clock.now()
        for rec in self.played:
            if rec["cut"] is None:
                rec["cut"] = now
        self.tx = []
        self.groups.pop(leader, None)
        return 0

    def gpio_write(self, h, gpio, level):
        self.calls.append(("gpio_write", gpio, level))
        assert any(gpio in g for g in self.groups.values()), "write to an unclaimed GPIO"
        self.levels[gpio] = level

    def _live(self):
        now = self.clock.now()
        self.tx = [e for e in self.tx if e[1] > now]
        return now

    def tx_room(self, h, gpio, kind):
        assert kind == TX_WAVE
        now = self._live()
        used = sum(1 for e in self.tx if e[0] > now or not self.frees_on_start)
        return self.capacity - used

    def tx_busy(self, h, gpio, kind):
        self._live()
        return int(bool(self.tx))

    def tx_wave(self, h, gpio, pulses):
        self.calls.append(("tx_wave", gpio, len(pulses)))
        assert gpio in self.groups, "tx_wave on an unclaimed group"
        assert self.tx_room(h, gpio, TX_WAVE) > 0, "wave queue full"
        now = self._live()
        start = max([e[1] for e in self.tx] + [now])
        dur = sum(p.pulse_delay for p in pulses) * 1e-6
        self.tx.append([start, start + dur])
        self.played.append({"start": start, "pulses": list(pulses), "cut": None})
        q = self.tx[-1][1] - now
        self.max_queued = max(self.max_queued, q)
        if self.lookahead_s is not None:
            assert q <= self.lookahead_s + 1e-9, f"{q} s queued"
        return self.tx_room(h, gpio, TX_WAVE)


def replay(lg):
    times, sets, clears = [], [], []
    base, t_us, prev_end = None, 0, None
    for rec in lg.played:
        if base is None or abs(rec["start"] - prev_end) > 1e-9:
            base, t_us = rec["start"], 0
        for p in rec["pulses"]:
            t = base + t_us * 1e-6
            if rec["cut"] is not None and t >= rec["cut"]:
                break
            times.append(t)
            sets.append(p.group_bits & p.group_mask)
            clears.append(~p.group_bits & p.group_mask)
            t_us += p.pulse_delay
        prev_end = base + t_us * 1e-6
    return np.array(times), np.array(sets, np.int64), np.array(clears, np.int64)


def make(clock, lg, lookahead=0.3):
    return LgpioStepOutput(clock, lg, step_pin=STEP, dir_pin=DIR, pulse_width_s=PW_S, dir_setup_s=SETUP_S,
                           lookahead_s=lookahead, start_thread=False)


def pump(out, lg, clock, lookahead, poll=0.015):
    while out.busy():
        out.service()
        q = max([e[1] - clock.now() for e in lg.tx] + [0.0])
        assert q <= lookahead + 1e-9
        clock.t += poll


@pytest.mark.parametrize("frees_on_start", [True, False])
def test_100k_steps_to_1us_no_drift_bounded_lookahead(frees_on_start):
    clock = ManualClock(500.0)
    lookahead = 0.3
    lg = RecordingLgpio(clock, frees_on_start=frees_on_start, lookahead_s=lookahead)
    out = make(clock, lg, lookahead)
    rng = np.random.default_rng(3)
    n = 100_000
    times = clock.now() + 0.05 + np.cumsum(rng.uniform(150e-6, 1.5e-3, n))
    dirs = np.repeat(np.resize([1, -1], n // 40 + 2), rng.integers(40, 4000, n // 40 + 2))[:n].astype(np.int8)
    out.queue(times, dirs)
    pump(out, lg, clock, lookahead)
    t, sets, clears = replay(lg)
    edges = t[(sets & 1) != 0]   # group bit 0 = STEP
    assert edges.size == n
    err = edges - times
    assert np.max(np.abs(err)) <= 0.5e-6 + 1e-9 and np.max(np.abs(err[-1000:])) <= 0.5e-6 + 1e-9
    assert out.steps_emitted() == n and out.position_steps() == int(dirs.astype(np.int64).sum())
    assert 0.1 < lg.max_queued <= lookahead
    # DIR (group bit 1) at every STEP edge, set >= setup before the first step of each reversal
    level = next(c for c in lg.calls if c[0] == "group_claim_output")[2][1]  # DIR level at claim
    last_change = -np.inf
    k = 0
    for ti, s_, c_ in zip(t, sets, clears):
        if (s_ | c_) & 2:
            new = 1 if s_ & 2 else 0
            if new != level:
                level, last_change = new, ti
        if s_ & 1:
            assert level == (1 if dirs[k] > 0 else 0)
            if k and dirs[k] != dirs[k - 1]:
                assert ti - last_change >= SETUP_S - 1e-9
            k += 1
    assert k == n


def test_stop_cancels_the_group_and_counts_emitted():
    clock = ManualClock(500.0)
    lg = RecordingLgpio(clock)
    out = make(clock, lg)
    n = 3000
    times = clock.now() + 0.01 + np.arange(n) * 1e-3
    out.queue(times, -np.ones(n, np.int8))
    for _ in range(40):
        out.service()
        clock.t += 0.0137
    t_stop = clock.now()
    out.stop()
    expected = int(np.sum(times <= t_stop))
    assert out.steps_emitted() == expected and out.position_steps() == -expected
    assert lg.levels[STEP] == 0 and lg.levels[DIR] == 0 and not lg.tx
    assert ("group_free", STEP) in lg.calls
    out.queue(clock.now() + 0.01 + np.arange(5) * 1e-3, np.ones(5, np.int8))
    pump(out, lg, clock, 0.3)
    assert out.position_steps() == -expected + 5
    out.close()
    assert ("gpiochip_close", 7) in lg.calls


def test_waves_queued_never_exceed_the_queue_room():
    clock = ManualClock(500.0)
    lg = RecordingLgpio(clock, capacity=3, frees_on_start=False)
    out = make(clock, lg, 0.3)
    n = 5000
    out.queue(clock.now() + 0.01 + np.arange(n) * 2e-4, np.ones(n, np.int8))
    pump(out, lg, clock, 0.3, poll=0.01)   # the stand-in asserts room > 0 on every tx_wave
    assert out.steps_emitted() == n
    assert out.max_outstanding == 3


def test_a_full_wave_queue_is_refused_and_the_pins_released():
    clock = ManualClock(500.0)
    lg = RecordingLgpio(clock, capacity=1)
    with pytest.raises(DriverError, match="room for 1 waves, need 2"):
        make(clock, lg)
    assert ("group_free", STEP) in lg.calls and ("gpiochip_close", 7) in lg.calls
    assert not lg.groups


@pytest.mark.parametrize("frees_on_start", [True, False])
def test_a_host_stall_drops_the_overdue_steps_and_plays_the_rest_on_time(frees_on_start):
    """Issue 13, on the lgpio path (same feeder as pigpio): after a 1 s host stall the steps whose
    time has passed are dropped and counted, never played late; the rest plays at its own time."""
    clock = ManualClock(500.0)
    lg = RecordingLgpio(clock, frees_on_start=frees_on_start)
    out = make(clock, lg)
    n = 2000
    times = clock.now() + 0.01 + np.arange(n) * 1e-3
    dirs = np.where(np.arange(n) < 1000, 1, -1).astype(np.int8)   # the reversal falls in the stall
    out.queue(times, dirs)
    out.service()
    dry = max(e[1] for e in lg.tx)        # the queued waves hold motion up to here
    clock.t += 1.0
    t_resume = clock.now()
    pump(out, lg, clock, 0.3)
    t, sets, _ = replay(lg)
    edges = t[(sets & 1) != 0]
    k = np.searchsorted(times, edges - 1e-6)
    assert np.max(np.abs(times[k] - edges)) <= 0.5e-6 + 1e-9     # each played step at its own time
    expect = (times < dry) | (times >= t_resume + out.MIN_LEAD_S)
    assert np.array_equal(k, np.flatnonzero(expect))
    assert out.underruns() == 1 and out.dropped_steps == n - edges.size
    assert out.position_steps() == int(dirs[k].astype(np.int64).sum())


def shortest_wave_s(times, budget, span_s):
    """Lower bound on any but the last wave's duration, s (the argument is in test_pigpio_steps'
    twin): a budget-cut wave holds >= (budget - 1) // 3 steps, a span-cut one lasts >= the span
    (lookahead / waves outstanding) less pulse width and DIR setup; 1 us of rounding."""
    k = max(1, (budget - 1) // 3)
    by_span = span_s - PW_S - SETUP_S - 1e-6
    if times.size <= k:
        return by_span
    return min(by_span, float(np.min(times[k:] - times[:-k])) - SETUP_S - 1e-6)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31), lookahead=st.sampled_from([0.05, 0.3]), capacity=st.sampled_from([2, 3, 10]),
       frees_on_start=st.booleans(), max_pulses=st.sampled_from([13, 300, 4000]),
       poll_frac=st.floats(0.05, 0.45), n=st.integers(1, 2000), rate=st.sampled_from([200.0, 2000.0, 20000.0]))
def test_property_any_feasible_motion_played_exactly(seed, lookahead, capacity, frees_on_start, max_pulses,
                                                      poll_frac, n, rate):
    """lgpio keeps up to 4 waves queued, so polling faster than the shortest wave is more than
    enough to keep it fed (the pigpio test's argument with one waiting wave); then every step
    plays at its time to 0.5 us, none is dropped, the queue never holds more than the lookahead."""
    clock = ManualClock(77.123457)
    lg = RecordingLgpio(clock, capacity=capacity, frees_on_start=frees_on_start, lookahead_s=lookahead)
    out = LgpioStepOutput(clock, lg, step_pin=STEP, dir_pin=DIR, pulse_width_s=PW_S, dir_setup_s=SETUP_S,
                          lookahead_s=lookahead, max_pulses=max_pulses, start_thread=False)
    k = max(1, (out.max_pulses - 1) // 3)
    rng = np.random.default_rng(seed)
    dt = rng.exponential(1.0 / rate, n) + max(2.2e-5, (1e-4 / poll_frac + SETUP_S + 2e-6) / k)
    dirs = np.where(rng.random(n) < 0.02, -1, 1).cumprod().astype(np.int8)
    times = clock.now() + rng.uniform(0.003, 2 * lookahead) + np.cumsum(dt)
    out.queue(times, dirs)
    poll = poll_frac * shortest_wave_s(times, out.max_pulses, out.wave_span_us * 1e-6)
    assert poll >= 1e-4
    pump(out, lg, clock, lookahead, poll=poll)
    t, sets, _ = replay(lg)
    edges = t[(sets & 1) != 0]
    assert edges.size == n and np.max(np.abs(edges - times)) <= 0.5e-6 + 1e-9
    assert out.position_steps() == int(dirs.astype(np.int64).sum())
    assert out.underruns() == 0 and out.dropped_steps == 0


def test_missing_library_names_the_fix():
    try:
        import lgpio  # noqa: F401
    except ImportError:
        with pytest.raises(DriverError, match="pip install"):
            import_lgpio()
    else:
        pytest.skip("lgpio is installed here")
