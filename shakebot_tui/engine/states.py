"""Engine states, the allowed transitions between them and the commands each state accepts."""

from __future__ import annotations

import enum
from typing import Mapping


class State(str, enum.Enum):
    """Engine states. The value is the lower-case name (handy for display and JSON)."""

    IDLE = "idle"                # not homed (start-up, or after a fault that lost the position)
    HOMING = "homing"            # seeking the left switch
    READY = "ready"              # homed, still, accepting Jog / MoveTo / RunTrial
    POSITIONING = "positioning"  # a Jog / MoveTo (or the move to a trial's start) is running
    RUNNING = "running"          # a trial: baseline, streamed motion, settle, return
    STOPPING = "stopping"        # an operator Abort is bringing the bed to rest
    FAULTED = "faulted"          # an interlock tripped; motor stopped; waits for Acknowledge()
    CALIBRATING = "calibrating"  # a calibration procedure (Calibrate) drives the bed


#: The states in which the bed may move (the console refuses to quit, previews wait).
MOVING = frozenset({State.HOMING, State.POSITIONING, State.RUNNING, State.STOPPING, State.CALIBRATING})


#: Every allowed transition (old -> set of new). Anything else is a bug and raises.
TRANSITIONS: Mapping[State, frozenset[State]] = {
    State.IDLE: frozenset({State.HOMING, State.POSITIONING, State.CALIBRATING, State.FAULTED}),
    State.HOMING: frozenset({State.READY, State.STOPPING, State.FAULTED}),
    State.READY: frozenset({State.HOMING, State.POSITIONING, State.RUNNING, State.CALIBRATING, State.FAULTED}),
    State.POSITIONING: frozenset({State.READY, State.IDLE, State.RUNNING, State.STOPPING, State.FAULTED}),
    State.RUNNING: frozenset({State.READY, State.STOPPING, State.FAULTED}),
    State.STOPPING: frozenset({State.READY, State.IDLE, State.FAULTED}),
    State.FAULTED: frozenset({State.IDLE, State.READY}),
    State.CALIBRATING: frozenset({State.READY, State.IDLE, State.STOPPING, State.FAULTED}),
}


class TransitionError(RuntimeError):
    """An engine state change that the transition table does not allow."""


def check_transition(old: State, new: State) -> None:
    """Raise TransitionError unless old -> new is in TRANSITIONS."""
    if new not in TRANSITIONS[old]:
        allowed = ", ".join(sorted(s.value for s in TRANSITIONS[old]))
        raise TransitionError(f"engine state {old.value} -> {new.value} is not allowed "
                              f"(from {old.value}: {allowed})")


# Which commands each state accepts (the worker refuses the rest with a Refused event).
# Abort, Acknowledge, SetResponse and Shutdown are handled in any state (see their docs).
ACCEPTS: Mapping[State, frozenset[str]] = {
    State.IDLE: frozenset({"Home", "Jog", "Calibrate"}),
    State.HOMING: frozenset(),
    State.READY: frozenset({"Home", "Jog", "MoveTo", "RunTrial", "Calibrate"}),
    State.POSITIONING: frozenset(),
    State.RUNNING: frozenset(),
    State.STOPPING: frozenset(),
    State.FAULTED: frozenset(),
    State.CALIBRATING: frozenset(),
}
