"""Driver interfaces. Every time is in seconds on the rig's Clock; every length in metres.

The engine talks only to these. Real implementations live beside this file (pigpio_steps.py,
lgpio_steps.py, gpio_inputs.py, hwt905.py, cv_camera.py); the simulated ones in drivers/sim/.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from typing import Callable

import numpy as np


class DriverError(RuntimeError):
    """A device is missing, unreachable or misbehaving; the message says which and how to fix it."""


class Clock(abc.ABC):
    """Monotonic time base shared by every driver of one rig."""

    realtime: bool = True

    @abc.abstractmethod
    def now(self) -> float:
        """Current time, s."""

    @abc.abstractmethod
    def sleep(self, dt: float) -> None:
        """Wait dt seconds (a fast simulated clock advances its virtual time instead)."""

    def sleep_until(self, t: float) -> None:
        dt = t - self.now()
        if dt > 0:
            self.sleep(dt)


class StepOutput(abc.ABC):
    """Hardware-timed step/dir output fed with absolute step times.

    The queue is short (a few hundred ms): if the host stops feeding it, the motor stops.
    """

    @abc.abstractmethod
    def queue(self, times_s: np.ndarray, dirs: np.ndarray) -> None:
        """Append steps at absolute clock times (strictly increasing, after everything queued)
        with direction +1/-1 each."""

    @abc.abstractmethod
    def queued_until(self) -> float:
        """Clock time of the last queued step not yet emitted, or now() if nothing is queued."""

    @abc.abstractmethod
    def position_steps(self) -> int:
        """Net signed count of steps emitted so far (since construction or the last zero())."""

    @abc.abstractmethod
    def steps_emitted(self) -> int:
        """Total steps emitted so far, either direction."""

    @abc.abstractmethod
    def stop(self) -> None:
        """Stop now: discard everything queued. Safe to call from any thread, repeatedly."""

    @abc.abstractmethod
    def zero(self, position_steps: int = 0) -> None:
        """Redefine the current position count (after homing)."""

    def underruns(self) -> int:
        """Times the queue ran dry while more steps were expected (0 if not tracked)."""
        return 0

    def close(self) -> None:
        self.stop()


INPUT_NAMES = ("left_limit", "right_limit", "estop", "alarm")


@dataclass(frozen=True)
class InputState:
    left_limit: bool = False
    right_limit: bool = False
    estop: bool = False
    alarm: bool = False

    def active(self) -> list[str]:
        return [n for n in INPUT_NAMES if getattr(self, n)]


InputCallback = Callable[[str, bool, float], None]  # (input name, active, clock time)


class Inputs(abc.ABC):
    """Limit switches, e-stop and driver alarm (True = tripped/pressed/alarming)."""

    @abc.abstractmethod
    def state(self) -> InputState: ...

    @abc.abstractmethod
    def add_callback(self, callback: InputCallback) -> None:
        """Call callback(name, active, t) on every debounced edge, from a driver thread."""

    @abc.abstractmethod
    def remove_callback(self, callback: InputCallback) -> None:
        """Stop calling `callback` (no-op if it is not registered)."""

    def close(self) -> None:
        pass


@dataclass(frozen=True)
class AccelSample:
    """One accelerometer sample in the sensor frame, m/s^2 (gravity included)."""

    t: float
    ax: float
    ay: float
    az: float


@dataclass(frozen=True)
class SensorHealth:
    ok: bool
    rate_hz: float = 0.0
    last_t: float | None = None
    errors: int = 0          # checksum errors / failed grabs
    dropped: int = 0         # bytes or frames dropped
    message: str = ""


class Accelerometer(abc.ABC):
    @abc.abstractmethod
    def read(self) -> list[AccelSample]:
        """All samples that arrived since the last call, oldest first (never blocks long)."""

    @abc.abstractmethod
    def health(self) -> SensorHealth: ...

    def close(self) -> None:
        pass


@dataclass(frozen=True)
class Frame:
    """One grey camera frame, timestamped at exposure on the rig clock."""

    t: float
    index: int
    image: np.ndarray = field(repr=False)


class Camera(abc.ABC):
    width: int
    height: int
    fps: float

    @abc.abstractmethod
    def read(self) -> list[Frame]:
        """Frames captured since the last call, oldest first (bounded; the oldest drop first)."""

    @abc.abstractmethod
    def health(self) -> SensorHealth: ...

    def close(self) -> None:
        pass


class Specimen(abc.ABC):
    """The thing on the bed. Only the simulated rig can observe it; on a real rig the operator does."""

    @abc.abstractmethod
    def reset(self) -> None:
        """Stand the specimen upright, at rest."""

    @abc.abstractmethod
    def response(self) -> str:
        """'toppled' or 'balanced' for the motion since the last reset."""
