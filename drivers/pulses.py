"""Absolute step times -> 1 us pulse trains (pure); the wave feeder shared by the pigpio and lgpio
step outputs is drivers/wave_feeder.py.

Timing rule: every edge time is rounded on its own from the absolute step time
(``round((t_k - anchor) * 1e6)``) and the pulse delays are the differences of those rounded
times, so the sum of the delays up to step k equals round(t_k - anchor) exactly: rounding never
accumulates, whatever the number of steps.

A stream is a run of back-to-back waves sharing one anchor (the clock time of the first wave's
start). Each wave covers [start_us, end_us) of the stream; the next wave starts exactly at the
previous end, so the hardware (pigpio DMA / lgpio thread) plays a continuous timeline.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


US_PER_S = 1_000_000


# ----------------------------------------------------------------------------- pure helpers


def to_us(times_s: np.ndarray, anchor_s: float) -> np.ndarray:
    """Absolute clock times (s) -> integer microseconds after anchor_s, each rounded on its own."""
    return np.rint((np.asarray(times_s, dtype=np.float64) - anchor_s) * US_PER_S).astype(np.int64)


def pulse_width_us(pulse_width_s: float) -> int:
    """STEP high time in whole microseconds (at least 1)."""
    return max(1, int(round(pulse_width_s * US_PER_S)))


def setup_us(dir_setup_s: float) -> int:
    """DIR-to-STEP setup time in whole microseconds, rounded up (at least 1)."""
    return max(1, int(math.ceil(dir_setup_s * US_PER_S - 1e-9)))


def min_step_interval_s(pulse_width_s: float) -> float:
    """The shortest same-direction step interval the step outputs accept (s): pulse width
    (rounded to whole us) + 2 us, as check_steps demands."""
    return pulse_width_us(pulse_width_s) * 1e-6 + 2e-6


def check_steps(times_s: np.ndarray, dirs: np.ndarray, *, after_s: float | None, after_dir: int,
                pulse_width_s: float, dir_setup_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Validate a block of steps for queueing; return (times float64, dirs int8).

    Rules: same length, finite, strictly increasing, after the last queued step (after_s),
    dirs +1/-1, every interval >= pulse width + 2 us (so the STEP edges stay ordered after
    rounding) and every reversal interval >= pulse width + DIR setup + 2 us.
    """
    t = np.asarray(times_s, dtype=np.float64).ravel()
    d = np.asarray(dirs).ravel()
    if t.shape != d.shape:
        raise ValueError(f"times_s ({t.size}) and dirs ({d.size}) must have the same length")
    if t.size == 0:
        return t, d.astype(np.int8)
    if not np.all(np.isfinite(t)):
        raise ValueError("step times must be finite")
    bad = ~np.isin(d, (-1, 1))
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(f"dirs[{i}] = {d[i]!r}: every direction must be +1 or -1")
    d = d.astype(np.int8)
    prev_t = np.concatenate(([after_s if after_s is not None else -np.inf], t[:-1]))
    prev_d = np.concatenate(([after_dir], d[:-1]))
    gap = t - prev_t
    pw = pulse_width_us(pulse_width_s) * 1e-6
    need = np.where(d != prev_d, pw + setup_us(dir_setup_s) * 1e-6, pw) + 2e-6
    short = gap < need
    if short.any():
        i = int(np.argmax(short))
        where = "the last queued step" if i == 0 else f"step {i - 1}"
        if gap[i] <= 0:
            raise ValueError(f"step times must be strictly increasing and after everything queued: "
                             f"times_s[{i}] = {t[i]:.6f} s is not after {where} ({prev_t[i]:.6f} s)")
        kind = "a direction reversal" if d[i] != prev_d[i] else "a step"
        raise ValueError(f"times_s[{i}] is {gap[i] * 1e6:.2f} us after {where}: {kind} needs at least "
                         f"{need[i] * 1e6:.1f} us (pulse width + DIR setup + 2 us rounding margin)")
    return t, d


@dataclass(frozen=True)
class PulseTrain:
    """One wave: edges as (set mask, clear mask, delay to the next edge in us).

    Masks use the caller's bit numbering (GPIO bits for pigpio, group bits for lgpio).
    """

    start_us: int
    end_us: int
    set_masks: np.ndarray = field(repr=False)
    clear_masks: np.ndarray = field(repr=False)
    delays_us: np.ndarray = field(repr=False)
    step_us: np.ndarray = field(repr=False)    # STEP rising edge of each step in this wave
    step_dirs: np.ndarray = field(repr=False)  # +1/-1 of each step
    end_dir: int = 1                           # logical direction after the wave

    @property
    def n_pulses(self) -> int:
        return int(self.delays_us.size)

    @property
    def n_steps(self) -> int:
        return int(self.step_us.size)

    @property
    def net_steps(self) -> int:
        return int(self.step_dirs.sum(dtype=np.int64))

    @property
    def duration_us(self) -> int:
        return self.end_us - self.start_us


def dir_level(direction: int, invert: bool) -> int:
    """DIR pin level for a logical direction (+1 -> high unless inverted)."""
    return int((direction > 0) != invert)


def _wave_edges(s_n: np.ndarray, d_n: np.ndarray, rev_n: np.ndarray, *, start_us: int, pw_us: int,
                setup_us_: int, step_mask: int, dir_mask: int,
                invert_dir: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The wave's edges (us, increasing) with their set / clear GPIO masks: STEP rise and fall per
    step, a DIR change setup_us_ before each reversal, coincident edges merged, and a first edge at
    start_us (a pure delay when the first step comes later)."""
    n = int(s_n.size)
    lvl_mask = ((d_n[rev_n] > 0) != invert_dir).astype(np.int64)  # DIR level after each reversal
    t_ev = np.concatenate((s_n, s_n + pw_us, s_n[rev_n] - setup_us_))
    set_ev = np.concatenate((np.full(n, step_mask), np.zeros(n, dtype=np.int64),
                             np.where(lvl_mask == 1, dir_mask, 0)))
    clr_ev = np.concatenate((np.zeros(n, dtype=np.int64), np.full(n, step_mask),
                             np.where(lvl_mask == 1, 0, dir_mask)))
    order = np.argsort(t_ev, kind="stable")
    t_ev, set_ev, clr_ev = t_ev[order], set_ev[order].astype(np.int64), clr_ev[order].astype(np.int64)
    if t_ev.size:
        # merge coincident edges (e.g. a DIR change landing exactly on a STEP fall)
        uniq, first = np.unique(t_ev, return_index=True)
        if uniq.size != t_ev.size:
            set_ev = np.bitwise_or.reduceat(set_ev, first)
            clr_ev = np.bitwise_or.reduceat(clr_ev, first)
            t_ev = uniq
    if t_ev.size == 0 or t_ev[0] > start_us:
        t_ev = np.concatenate(([start_us], t_ev))
        set_ev = np.concatenate(([0], set_ev)).astype(np.int64)
        clr_ev = np.concatenate(([0], clr_ev)).astype(np.int64)
    return t_ev, set_ev, clr_ev


def plan_wave(step_us: np.ndarray, dirs: np.ndarray, *, prev_dir: int, start_us: int,
              max_span_us: int, max_pulses: int, pw_us: int, setup_us_: int,
              step_mask: int, dir_mask: int, invert_dir: bool = False) -> tuple[PulseTrain, int]:
    """Build the next wave of a stream from the pending steps; return (train, steps used).

    step_us/dirs: pending steps (stream microseconds, increasing); prev_dir: direction the DIR
    pin holds at start_us. The wave holds whole step groups (DIR edge if reversing, STEP rise,
    STEP fall), at most max_pulses pulses and at most max_span_us long. It ends where the next
    step group begins (or at start + max_span_us if that comes first); if the pending steps are
    exhausted it ends at the last STEP fall. If no group fits, it is a pure delay.
    """
    if max_pulses < 4:
        raise ValueError("max_pulses must be at least 4")
    if max_span_us < 1:
        raise ValueError("max_span_us must be positive")
    limit = start_us + max_span_us
    avail = min(int(step_us.size), max_pulses // 2 + 1)
    s = np.asarray(step_us[:avail], dtype=np.int64)
    d = np.asarray(dirs[:avail], dtype=np.int8)
    prev = np.concatenate((np.array([prev_dir], dtype=np.int8), d[:-1])) if avail else d
    rev = d != prev
    group_t = np.where(rev, s - setup_us_, s)
    if avail and group_t[0] < start_us:
        raise ValueError(f"step group at {group_t[0]} us starts before the wave ({start_us} us)")
    # pulses needed for the first k+1 steps: 2 per step + 1 per reversal, plus a lead delay when
    # the first group starts after the wave (a wave that starts on its first group has none)
    lead = int(avail > 0 and int(group_t[0]) > start_us)
    need = lead + 2 * np.arange(1, avail + 1) + np.cumsum(rev)
    n_p = int(np.searchsorted(need, max_pulses, side="right"))
    n_s = int(np.searchsorted(s + pw_us, limit, side="right"))
    n = min(n_p, n_s, avail)
    if n == 0 and avail and group_t[0] <= start_us:
        n = 1  # a group starting right at the wave start always goes in (span >> one group)
    if n == 0:
        end = min(int(group_t[0]), limit) if avail else limit
    elif n < int(step_us.size):
        end = min(int(group_t[n]), limit)  # the next group starts the next wave
    else:
        end = int(s[n - 1]) + pw_us        # pending steps exhausted: end at the last STEP fall
    s_n, d_n, rev_n = s[:n], d[:n], rev[:n]
    t_ev, set_ev, clr_ev = _wave_edges(s_n, d_n, rev_n, start_us=start_us, pw_us=pw_us, setup_us_=setup_us_,
                                       step_mask=step_mask, dir_mask=dir_mask, invert_dir=invert_dir)
    end = max(end, int(t_ev[-1]))
    delays = np.diff(np.concatenate((t_ev, [end]))).astype(np.int64)
    end_dir = int(d_n[-1]) if n else int(prev_dir)
    train = PulseTrain(start_us=int(start_us), end_us=int(end), set_masks=set_ev, clear_masks=clr_ev,
                       delays_us=delays, step_us=s_n.copy(), step_dirs=d_n.copy(), end_dir=end_dir)
    return train, n


def edge_times(trains: list[PulseTrain], start_us: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Replay back-to-back trains from their delays only: (edge times us, set masks, clear masks)."""
    t, st, cl = [], [], []
    now = start_us
    for tr in trains:
        times = now + np.concatenate(([0], np.cumsum(tr.delays_us)[:-1]))
        t.append(times)
        st.append(tr.set_masks)
        cl.append(tr.clear_masks)
        now += int(tr.delays_us.sum())
    if not t:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64)
    return np.concatenate(t), np.concatenate(st), np.concatenate(cl)
