"""The engine's public contract: states, commands, values, events and the `Engine` facade.

This is the only engine module the UI needs: it re-exports the small modules that hold each part
(states, requests, commands, faults, snapshot, events, facade). Inside the engine package nothing
imports this module, so it can never close a circle. Threading model:

- The application creates ONE `Engine`, calls `start()` once (the worker thread starts) and
  `shutdown()` on exit (the worker is joined). Screens never start or stop it.
- The UI sends commands with `submit(cmd)` (thread-safe, never blocks). `submit` raises
  `ValueError` at once for values that can never be valid; commands that are refused because of the
  current state or the rig (not homed, envelope fails, ...) come back as a `Refused` event.
- The UI polls `telemetry.snapshot()` / `telemetry.traces()` and `poll_events()` from a
  `set_interval` timer (10-20 Hz). None of these block the worker for more than a copy; the worker
  never calls into the UI.
- `estop(reason)` is the one immediate call: from any thread it stops the step output directly and
  sets an Event the worker checks between every streamed chunk. The engine ends in `FAULTED` and
  stays there until an `Acknowledge()` command; nothing restarts by itself.

Units are SI (m, s, m/s, m/s^2, kg); g only in `pga_g`. Bed coordinate x = 0 at the left switch.
"""

from shakebot_tui.engine.commands import (
    COMMAND_TYPES, JOG_UNHOMED_MAX_M, MAX_MOVE_M, Abort, Acknowledge, Calibrate, Command,
    EnvelopeCaps, Home, Jog, MoveTo, RunTrial, SetResponse, Shutdown,
)
from shakebot_tui.engine.events import (
    CalibrationDone, CalibrationProgress, CommandFailed, Event, Faulted, HomingDone, Message, Refused,
    StateChanged, TrialCompleted, TrialStarted,
)
from shakebot_tui.engine.facade import Engine
from shakebot_tui.engine.port import EnginePort
from shakebot_tui.engine.faults import FAULT_REASONS, Fault, FaultReason, InterlockPolicy
from shakebot_tui.engine.snapshot import TelemetrySnapshot
from shakebot_tui.engine.states import ACCEPTS, MOVING, TRANSITIONS, State, TransitionError, check_transition
from shakebot_tui.motion.request import (
    MAX_MASS_KG, MAX_PGA_G, MAX_PGV_PGA_S, MAX_SCALE, MAX_TIME_SCALE, MOTION_KINDS, RECORD_UNITS,
    MotionRequest, SpecimenInfo,
)
from shakebot_tui.storage.trialrow import RESPONSES

__all__ = [
    # states
    "State", "TRANSITIONS", "TransitionError", "check_transition", "ACCEPTS", "MOVING",
    # what a trial plays
    "MotionRequest", "SpecimenInfo", "MOTION_KINDS", "RECORD_UNITS",
    "MAX_PGA_G", "MAX_PGV_PGA_S", "MAX_SCALE", "MAX_TIME_SCALE", "MAX_MASS_KG",
    # commands
    "Home", "Jog", "JOG_UNHOMED_MAX_M", "MoveTo", "MAX_MOVE_M", "EnvelopeCaps", "RunTrial", "Abort",
    "Acknowledge", "SetResponse", "RESPONSES", "Shutdown", "Calibrate", "Command", "COMMAND_TYPES",
    # values published by the engine
    "FAULT_REASONS", "FaultReason", "Fault", "InterlockPolicy", "TelemetrySnapshot",
    # events
    "StateChanged", "TrialStarted", "TrialCompleted", "Faulted", "HomingDone", "Refused", "Message",
    "CalibrationProgress", "CalibrationDone", "CommandFailed", "Event",
    # the facade, and what the console needs of it
    "Engine", "EnginePort",
]
