"""What each simulated device needs from the world it lives in, as small Protocols.

The devices (steps.py, inputs.py, faults.py) hold one of these instead of the SimWorld class, so
they never import world.py; the world (world.py) implements all three and drives the devices
through their public world-side methods (SimStepOutput.peek/take, SimInputs.fire).
"""

from __future__ import annotations

import threading
from typing import Callable, Protocol

from drivers.base import Clock, InputState


class Timeline(Protocol):
    """The world's time line, for the step output: its lock, clock and simulated time."""

    @property
    def lock(self) -> threading.RLock:
        """Serialises every query of the world (re-entrant)."""

    @property
    def clock(self) -> Clock:
        """The rig clock."""

    @property
    def t(self) -> float:
        """Clock time the world has been simulated up to, s."""

    def sync(self) -> None:
        """Bring the world to clock.now()."""


class InputSource(Protocol):
    """The world's input levels, for the switch / e-stop / alarm inputs."""

    def sync(self) -> None:
        """Bring the world to clock.now()."""

    def input_state(self) -> InputState:
        """The levels last reported (after sync())."""

    def close(self) -> None:
        """Stop the world (its real-time ticker)."""


class FaultSink(Protocol):
    """How a fault changes the world: at the current time, with any input edge reported at once."""

    def set_fault(self, apply: Callable[[], None]) -> None:
        """Bring the world to now, run apply(), report the input edges it caused."""

    def schedule_fault(self, t_s: float, apply: Callable[[], None]) -> None:
        """Run apply() when the world reaches clock time t_s (as `[sim.faults]` entries are)."""
