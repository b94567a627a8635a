"""Events the engine publishes (drain with Engine.poll_events())."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from shakebot_tui.engine.commands import Command
from shakebot_tui.engine.faults import Fault
from shakebot_tui.engine.states import State
from shakebot_tui.motion.request import MotionRequest, SpecimenInfo

if TYPE_CHECKING:  # the console imports the events at start-up; calibration loads with the first Engine
    from shakebot_tui.calibration.switch_trips import HomingResult
    from shakebot_tui.calibration.procedures import CalibrationRun


@dataclass(frozen=True)
class StateChanged:
    old: State
    new: State
    t: float = 0.0


@dataclass(frozen=True)
class TrialStarted:
    """desired: the planned motion's peaks {"pga_g", "pgv_mps", "pgd_m"} (what the gauges aim at)."""

    trial: int
    motion: MotionRequest
    specimen: SpecimenInfo
    desired: dict[str, float] | None = None


@dataclass(frozen=True)
class TrialCompleted:
    """A trial ended (completed or aborted) and its row is already on disk (fsynced).

    row: the trials.csv row as a dict (storage.session.TRIAL_COLUMNS; outcome "completed" or
    "aborted", reason = the fault's "reason: detail" or "operator abort").
    report: None when the trial stopped before its baseline, else a dict with
      "desired" / "achieved": {"pga_g", "pgv_mps", "pgd_m"} (achieved None without that sensor),
      "specimen_response": "toppled" / "balanced" from a simulated specimen (None on a real rig:
          ask the operator, then SetResponse),
      "perception": perception.report.AchievedReport (camera trials) or None,
      "stream": {"chunks", "late_chunks", "min_queued_s", "steps_queued", "underruns", "t_stop",
                 "t_start"} of the motion's step streaming."""

    row: dict[str, Any]                  # heterogeneous columns: numbers, text, None
    report: dict[str, Any] | None = None  # heterogeneous sections (see above)


@dataclass(frozen=True)
class Faulted:
    fault: Fault


@dataclass(frozen=True)
class HomingDone:
    ok: bool
    message: str = ""
    result: HomingResult | None = None


@dataclass(frozen=True)
class Refused:
    """A command was not carried out; reason says why (and nothing moved). rig: the reason is the
    rig's state (not homed, an input active, a sensor unhealthy, no calibration, a fault), not this
    command's: the next command will be refused the same way."""

    command: Command
    reason: str
    rig: bool = False


@dataclass(frozen=True)
class Message:
    text: str
    level: str = "info"  # info | warning | error


@dataclass(frozen=True)
class CalibrationProgress:
    what: str
    fraction: float      # 0..1 through the procedure
    message: str


@dataclass(frozen=True)
class CalibrationDone:
    """A Calibrate command ended. ok: run is the calibration.procedures.CalibrationRun (not saved);
    else error says why (a fault, if any, arrives as Faulted too)."""

    what: str
    ok: bool
    run: CalibrationRun | None = None
    error: str = ""


@dataclass(frozen=True)
class CommandFailed:
    """A command broke off with an error (a bug, a device error) before it could report its
    result: the engine has faulted (worker_exception) and `reason` is the cause. A caller waiting
    for TrialCompleted / HomingDone / CalibrationDone stops waiting on this."""

    command: Command
    reason: str


Event = (StateChanged | TrialStarted | TrialCompleted | Faulted | HomingDone | Refused | Message
         | CalibrationProgress | CalibrationDone | CommandFailed)
