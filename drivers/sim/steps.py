"""SimStepOutput: the simulated hardware-timed step/dir output.

Steps are queued at absolute clock times; the world's plant consumes every step whose time has
come (t <= now) each time the world advances. Like the real DMA queue, stop() throws away what is
queued and the motor stops when the queue runs dry.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from drivers.base import StepOutput
from drivers.pulses import check_steps
from drivers.sim.links import Timeline


class SimStepOutput(StepOutput):
    def __init__(self, world: Timeline, *, pulse_width_s: float, dir_setup_s: float) -> None:
        """pulse_width_s: the STEP pulse (stepper.pulse_width_s), dir_setup_s: DIR setup before a
        reversed step (mechanics.dir_setup_s), s: the real outputs' rules this one enforces too."""
        self._world = world
        self._q: deque[tuple[np.ndarray, np.ndarray]] = deque()
        self._last_t = -np.inf      # time of the last step queued (and not discarded)
        self._last_emitted = -np.inf
        self._net = 0               # net emitted steps
        self._total = 0
        self._offset = 0
        self._underruns = 0
        self._late_steps = 0
        self._last_dir = 1          # direction of the last step queued
        self._restart = True        # nothing queued since construction or the last stop()
        self.max_ahead_s = 0.0      # most motion ever queued ahead of the clock, s (see queue())
        self.pulse_width_s = float(pulse_width_s)
        self.dir_setup_s = float(dir_setup_s)

    # ----------------------------------------------------------- StepOutput
    def queue(self, times_s: np.ndarray, dirs: np.ndarray) -> None:
        """Same rules as the real step outputs (drivers.pulses.check_steps): what the Pi's driver
        would refuse (steps closer than the STEP pulse, a reversal without the DIR setup time) the
        simulated one refuses too, so sim tests catch it."""
        with self._world.lock:
            t, d = check_steps(times_s, dirs, after_s=None if self._restart else self._last_t,
                               after_dir=self._last_dir, pulse_width_s=self.pulse_width_s,
                               dir_setup_s=self.dir_setup_s)
            if t.size == 0:
                return
            if t[0] <= self._last_t:
                raise ValueError(f"step times must come after everything already queued "
                                 f"(first {t[0]:.6f} s <= last queued {self._last_t:.6f} s)")
            if t[0] < self._world.t:
                # these steps should already have been emitted: the feeder fell behind
                self._underruns += 1
                self._late_steps += int(np.count_nonzero(t < self._world.t))
            self._q.append((t, d.astype(np.int8)))
            self._last_t = float(t[-1])
            # how far ahead of now the queue reaches: a feeder that keeps this within the rig's
            # lookahead stops the motor within it if it dies (tests can assert on it)
            self.max_ahead_s = max(self.max_ahead_s, self._last_t - self._world.clock.now())
            self._last_dir = int(d[-1])
            self._restart = False

    def queued_until(self) -> float:
        self._world.sync()
        with self._world.lock:
            if self._q:
                return float(self._q[-1][0][-1])
            return self._world.clock.now()

    def position_steps(self) -> int:
        self._world.sync()
        with self._world.lock:
            return self._net + self._offset

    def steps_emitted(self) -> int:
        self._world.sync()
        with self._world.lock:
            return self._total

    def stop(self) -> None:
        self._world.sync()
        with self._world.lock:
            self._q.clear()
            self._last_t = self._last_emitted
            self._restart = True

    def zero(self, position_steps: int = 0) -> None:
        self._world.sync()
        with self._world.lock:
            self._offset = int(position_steps) - self._net

    def underruns(self) -> int:
        return self._underruns

    # --------------------------------------------------------------- extras
    def queued_steps(self) -> int:
        """Steps queued and not yet emitted."""
        with self._world.lock:
            return sum(len(t) for t, _ in self._q)

    @property
    def late_steps(self) -> int:
        """Steps that were queued after their time had already passed."""
        return self._late_steps

    # ------------------------------------------------- world side (locked)
    def peek(self, t_end: float) -> tuple[np.ndarray, np.ndarray]:
        """Queued steps with t <= t_end, without removing them."""
        ts, ds = [], []
        for t, d in self._q:
            if t[0] > t_end:
                break
            n = int(np.searchsorted(t, t_end, side="right"))
            ts.append(t[:n])
            ds.append(d[:n])
            if n < len(t):
                break
        if not ts:
            return np.zeros(0), np.zeros(0, dtype=np.int8)
        if len(ts) == 1:
            return ts[0], ds[0]
        return np.concatenate(ts), np.concatenate(ds)

    def take(self, t_end: float) -> tuple[np.ndarray, np.ndarray]:
        """Remove and return the queued steps with t <= t_end (they are emitted now)."""
        t, d = self.peek(t_end)
        n = len(t)
        left = n
        while left and self._q:
            qt, qd = self._q[0]
            if len(qt) <= left:
                self._q.popleft()
                left -= len(qt)
            else:
                self._q[0] = (qt[left:], qd[left:])
                left = 0
        if n:
            self._last_emitted = float(t[-1])
            self._net += int(d.astype(np.int64).sum())
            self._total += n
        return t, d
