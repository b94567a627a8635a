"""The wave feeder shared by the pigpio and lgpio step outputs: steps queued by the engine wait
in a host buffer and a feeder turns them into back-to-back hardware waves (drivers.pulses) so that
at most the lookahead is ever queued in hardware; a stream that ran dry never plays its overdue
steps late."""

from __future__ import annotations

import abc
import threading
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from drivers.base import Clock, DriverError, StepOutput
from drivers.pulses import (
    US_PER_S, PulseTrain, check_steps, dir_level, plan_wave, pulse_width_us, setup_us, to_us,
)


# ----------------------------------------------------------------------------- the feeder


@dataclass
class SentWave:
    train: PulseTrain
    handle: Any
    anchor_s: float

    @property
    def start_s(self) -> float:
        return self.anchor_s + self.train.start_us * 1e-6

    @property
    def end_s(self) -> float:
        return self.anchor_s + self.train.end_us * 1e-6


class WaveStepOutput(StepOutput, abc.ABC):
    """StepOutput over a hardware wave queue, with a feeder keeping a bounded lookahead.

    Subclasses provide the hardware calls (_hw_*). Steps queued by the engine wait in a host
    buffer; the feeder (a thread, or `service()` called by tests) turns the next part of the
    buffer into waves so that at most `lookahead_s` of motion is ever queued in the hardware.
    Emitted steps are counted from the waves the hardware reports finished, plus, for the wave
    playing now, the steps whose time has passed.

    Steps whose time has passed are never played (issue 13). When the hardware queue ran dry
    while steps were pending (a host stall, a feeder too slow for the waves), or a new stream's
    first step is overdue by more than one feeder poll (the caller fell behind), every pending
    step that can no longer be played at its own time is dropped (`dropped_steps`), one underrun
    is counted, and the rest plays at its requested times. Only a new stream whose first step is
    overdue by at most one poll (the feeder's own wake-up delay) is played late, by a constant
    offset of at most poll_s + MIN_LEAD_S, which `latency_s()` reports.
    """

    MIN_LEAD_S = 0.002  # first step of a (re)started stream at least this far after the wave starts

    def __init__(self, clock: Clock, *, step_pin: int, dir_pin: int, pulse_width_s: float,
                 dir_setup_s: float, lookahead_s: float = 0.3, invert_dir: bool = False,
                 max_outstanding: int = 2, max_pulses: int = 4000, poll_s: float | None = None,
                 start_thread: bool = True) -> None:
        if lookahead_s <= 0:
            raise ValueError("lookahead_s must be positive")
        self.clock = clock
        self.step_pin = step_pin
        self.dir_pin = dir_pin
        self.pulse_width_s = pulse_width_s
        self.dir_setup_s = dir_setup_s
        self.pw_us = pulse_width_us(pulse_width_s)
        self.setup_us = setup_us(dir_setup_s)
        self.lookahead_s = float(lookahead_s)
        self.invert_dir = invert_dir
        self.max_outstanding = max(1, int(max_outstanding))
        self.max_pulses = int(max_pulses)
        self.wave_span_us = max(1000, int(self.lookahead_s * US_PER_S) // self.max_outstanding)
        self.poll_s = poll_s if poll_s is not None else self.wave_span_us * 1e-6 / 5
        self._lead_us = max(int(self.MIN_LEAD_S * US_PER_S), self.setup_us + 1)
        self._lock = threading.RLock()
        self._halt = threading.Event()      # set by stop(): no submission until the buffer is refilled
        self._closed = threading.Event()
        self._buf_t = np.zeros(0)           # pending steps (clock s, before shift)
        self._buf_d = np.zeros(0, np.int8)
        self._last_t: float | None = None   # last step ever queued (validation continuity)
        self._last_dir = 1
        self._sent: deque[SentWave] = deque()
        self._anchor = 0.0                  # clock time the stream's microseconds count from
        self._latency_s = 0.0               # stream start on the clock = anchor + latency
        self._latency_est = 0.0             # measured plan-to-start delay of the last restart
        self._late_s = 0.0                  # actual - requested step times of the last stream
        self._shift_us = 0                  # delay added to a late-started stream's steps (us)
        self._next_us = 0                   # end of the last submitted wave (stream us)
        self._wave_dir = 1                  # DIR the pin holds at the end of the submitted waves
        self._done_steps = 0
        self._done_net = 0
        self._offset = 0
        self._underruns = 0
        self._starved = False               # hardware ran dry while steps were pending
        self.dropped_steps = 0              # steps never played because their time had passed
        self.waves_sent = 0
        self.error: BaseException | None = None
        self._thread: threading.Thread | None = None
        if start_thread:
            self._thread = threading.Thread(target=self._run, name=f"{type(self).__name__}-feeder",
                                            daemon=True)
            self._thread.start()

    # -- hardware hooks
    @abc.abstractmethod
    def _hw_submit(self, train: PulseTrain) -> Any:
        """Queue one wave to play right after the previous one; return its handle."""

    @abc.abstractmethod
    def _hw_finished(self, sent: list[SentWave]) -> int:
        """How many of the outstanding waves (oldest first) have finished playing."""

    @abc.abstractmethod
    def _hw_release(self, handles: list[Any]) -> None:
        """Free finished waves."""

    @abc.abstractmethod
    def _hw_halt(self) -> None:
        """Stop transmission now, discard every queued wave, leave STEP low."""

    @abc.abstractmethod
    def _hw_set_dir(self, level: int) -> None:
        """Drive the DIR pin to level now (hardware idle)."""

    def _hw_close(self) -> None:
        pass

    # -- StepOutput
    def queue(self, times_s: np.ndarray, dirs: np.ndarray) -> None:
        if self.error is not None:  # the feeder died: queued steps would never play
            raise DriverError(f"{type(self).__name__}: the wave feeder stopped on an error "
                              f"({type(self.error).__name__}: {self.error}); the motor is stopped. "
                              "Fix the cause (see the message) and rebuild the rig.")
        with self._lock:
            t, d = check_steps(times_s, dirs, after_s=self._last_t, after_dir=self._last_dir,
                               pulse_width_s=self.pulse_width_s, dir_setup_s=self.dir_setup_s)
            if t.size == 0:
                return
            self._buf_t = np.concatenate((self._buf_t, t))
            self._buf_d = np.concatenate((self._buf_d, d))
            self._last_t = float(t[-1])
            self._last_dir = int(d[-1])
            self._halt.clear()

    def queued_until(self) -> float:
        with self._lock:
            now = self.clock.now()
            if self._buf_t.size:
                return float(self._buf_t[-1]) + self._shift_us * 1e-6
            if self._sent:
                last = self._sent[-1]
                if last.train.n_steps:
                    return max(now, last.anchor_s + last.train.step_us[-1] * 1e-6)
            return now

    def _partial(self, now: float) -> tuple[int, int]:
        """(steps, net) of the submitted, not yet retired waves whose STEP edge time has passed.

        Every outstanding wave counts, not only the oldest: a wave that finished since the last
        feeder poll is still outstanding while its successor plays."""
        k_all = net_all = 0
        for sent in self._sent:
            if sent.start_s > now:
                break
            tr = sent.train
            if tr.n_steps == 0:
                continue
            k = int(np.searchsorted(tr.step_us, (now - sent.anchor_s) * US_PER_S, side="right"))
            k_all += k
            net_all += int(tr.step_dirs[:k].sum(dtype=np.int64))
            if k < tr.n_steps:
                break
        return k_all, net_all

    def position_steps(self) -> int:
        with self._lock:
            _, net = self._partial(self.clock.now())
            return self._offset + self._done_net + net

    def steps_emitted(self) -> int:
        with self._lock:
            k, _ = self._partial(self.clock.now())
            return self._done_steps + k

    def zero(self, position_steps: int = 0) -> None:
        with self._lock:
            _, net = self._partial(self.clock.now())
            self._offset = int(position_steps) - self._done_net - net

    def underruns(self) -> int:
        """Times steps had to be dropped because their time passed before they could be played."""
        return self._underruns

    def latency_s(self) -> float:
        """How late the current (or last) stream plays against the requested times, s: the time
        from planning its first wave to the hardware accepting it, less what was planned ahead, plus
        the delay of a new stream whose first step was due within one feeder poll (see the class)."""
        return self._late_s

    def queued_s(self) -> float:
        """Motion queued in the hardware now, s (end of the last submitted wave - now)."""
        with self._lock:
            if not self._sent:
                return 0.0
            return max(0.0, self._sent[-1].end_s - self.clock.now())

    def busy(self) -> bool:
        with self._lock:
            return bool(self._sent) or bool(self._buf_t.size)

    def stop(self) -> None:
        self._halt.set()
        t_halt = self.clock.now()
        try:
            self._hw_halt()  # at once, before waiting for the feeder's lock
        except Exception:  # noqa: BLE001 - still clear the host side below
            pass
        with self._lock:
            try:
                self._hw_halt()  # again: kills anything submitted while we waited
                self._hw_set_dir(dir_level(self._wave_dir, self.invert_dir))  # known DIR for the next stream
            finally:  # even if the hardware call failed, nothing buffered may ever play later
                k, net = self._partial(t_halt)
                self._done_steps += k
                self._done_net += net
                self._sent.clear()
                self._buf_t = np.zeros(0)
                self._buf_d = np.zeros(0, np.int8)
                self._last_t = None
                self._starved = False
                self._shift_us = 0

    def close(self) -> None:
        self._closed.set()
        self.stop()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        self._hw_close()

    # -- the feeder
    def _run(self) -> None:
        while not self._closed.is_set():
            try:
                self.service()
            except Exception as exc:  # noqa: BLE001 - a dead feeder must stop the motor
                if self._halt.is_set():  # a stop() from another thread raced this iteration
                    self.clock.sleep(self.poll_s)
                    continue
                self.error = exc
                try:
                    self.stop()
                finally:
                    return
            self.clock.sleep(self.poll_s)

    def service(self) -> None:
        """One feeder iteration: retire finished waves, then top up the hardware queue."""
        with self._lock:
            self._retire()
            if self._halt.is_set():
                return
            while self._buf_t.size and len(self._sent) < self.max_outstanding:
                if not self._submit_next():
                    break

    def _retire(self) -> None:
        if not self._sent:
            return
        n = min(self._hw_finished(list(self._sent)), len(self._sent))
        if n <= 0:
            return
        done = [self._sent.popleft() for _ in range(n)]
        for s in done:
            self._done_steps += s.train.n_steps
            self._done_net += s.train.net_steps
        self._hw_release([s.handle for s in done])
        if not self._sent:
            if self._buf_t.size:
                self._starved = True
            else:
                self._shift_us = 0  # stream over: the next motion keeps its own times

    def _restart(self, now: float) -> bool:
        """Anchor a new stream at the expected hardware start; drop the steps it can no longer play
        at their own time (see the class docstring). False: nothing to start now."""
        self._anchor = now + self._latency_est
        self._next_us = 0
        s0 = int(to_us(self._buf_t[:1], self._anchor)[0])
        if self._starved or s0 < -int(self.poll_s * US_PER_S):
            s_us = to_us(self._buf_t, self._anchor)
            k = int(np.searchsorted(s_us, self._lead_us, side="left"))  # can't make it on time
            if k:
                self._buf_t, self._buf_d = self._buf_t[k:], self._buf_d[k:]
                self.dropped_steps += k
                self._underruns += 1
            self._starved = False
            if k == s_us.size:
                return False
            s0 = int(s_us[k])
        self._shift_us = max(0, self._lead_us - s0)
        return s0 <= self.wave_span_us  # first step still far ahead: start later

    def _submit_next(self) -> bool:
        now = self.clock.now()
        if not self._sent and not self._restart(now):
            return False
        origin = self._anchor + (self._latency_s if self._sent else 0.0)
        room_us = int((self.lookahead_s - (origin - now)) * US_PER_S) - self._next_us
        span = min(self.wave_span_us, room_us)
        if span < min(1000, self.wave_span_us // 4):
            return False
        n_take = min(self._buf_t.size, self.max_pulses // 2 + 1)
        s_us = to_us(self._buf_t[:n_take], self._anchor) + self._shift_us
        train, n = plan_wave(s_us, self._buf_d[:n_take], prev_dir=self._wave_dir, start_us=self._next_us,
                             max_span_us=span, max_pulses=self.max_pulses, pw_us=self.pw_us,
                             setup_us_=self.setup_us, step_mask=self._step_mask, dir_mask=self._dir_mask,
                             invert_dir=self.invert_dir)
        if self._halt.is_set():
            return False
        restart = not self._sent
        handle = self._hw_submit(train)
        if restart:
            # the first wave starts when the hardware gets it, not when planned: map the stream
            # onto the clock from the time the submit returned (a constant offset for the whole
            # stream), and plan the next restart that much ahead
            t_after = self.clock.now()
            self._latency_s = t_after - self._anchor
            self._late_s = self._latency_s + self._shift_us * 1e-6
            self._latency_est = min(0.05, 0.5 * self._latency_est + 0.5 * (t_after - now))
        self.waves_sent += 1
        self._sent.append(SentWave(train, handle, self._anchor + self._latency_s))
        self._next_us = train.end_us
        self._wave_dir = train.end_dir
        self._buf_t = self._buf_t[n:]
        self._buf_d = self._buf_d[n:]
        return True

    # bit masks for plan_wave, set by subclasses
    _step_mask: int = 1
    _dir_mask: int = 2
