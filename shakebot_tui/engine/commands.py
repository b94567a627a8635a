"""Commands for the engine (send with Engine.submit): Home, Jog, MoveTo, RunTrial, Abort, Acknowledge,
SetResponse, Shutdown. Values only; construction raises ValueError for values that can never be valid.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from shakebot_tui.motion.request import finite_number as _finite
from shakebot_tui.motion.request import MotionRequest, SpecimenInfo
from shakebot_tui.motion.trajectory import Trajectory
from shakebot_tui.storage.trialrow import RESPONSES

if TYPE_CHECKING:  # the console imports the commands at start-up; calibration loads with the first Engine
    from drivers.rigconfig import Mechanics
    from shakebot_tui.calibration.procedures import CalibrationSettings
    from shakebot_tui.calibration.record import CalibrationRecord

MAX_MOVE_M = 5.0  # absurdity bound of a jog / move target, m (the envelope refuses much less)


@dataclass(frozen=True)
class Home:
    """Seek the left limit switch and define x = 0 there (IDLE or READY -> HOMING -> READY)."""


@dataclass(frozen=True)
class Jog:
    """Move the bed by delta_m (m, signed; + is towards the right switch). Allowed unhomed (IDLE)
    for short moves (|delta| <= JOG_UNHOMED_MAX_M) so the bed can be backed off a switch."""

    delta_m: float

    def __post_init__(self) -> None:
        v = _finite("jog delta_m", self.delta_m, -MAX_MOVE_M, MAX_MOVE_M, unit="m")
        if v == 0.0:
            raise ValueError("jog delta_m must not be zero")
        object.__setattr__(self, "delta_m", v)


JOG_UNHOMED_MAX_M = 0.02


@dataclass(frozen=True)
class MoveTo:
    """Move the bed to x_m (m, bed coordinate) - READY only, within the switches minus the margin."""

    x_m: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "x_m", _finite("move target x_m", self.x_m, -MAX_MOVE_M, MAX_MOVE_M, unit="m"))


@dataclass(frozen=True)
class EnvelopeCaps:
    """Stricter limits for a trial (e.g. a classroom): each cap that is set replaces the rig's only
    when it is lower, so caps can never loosen the rig's envelope. None = the rig's own limit.

    max_velocity_mps (m/s), max_acceleration_mps2 (m/s^2), max_displacement_m (m, each way from the
    centre of the usable travel)."""

    max_velocity_mps: float | None = None
    max_acceleration_mps2: float | None = None
    max_displacement_m: float | None = None

    def __post_init__(self) -> None:
        for name, hi, unit in (("max_velocity_mps", 5.0, "m/s"), ("max_acceleration_mps2", 100.0, "m/s^2"),
                               ("max_displacement_m", 5.0, "m")):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, _finite(name, v, 0.0, hi, lo_open=True, unit=unit))

    def apply(self, mech: Mechanics) -> Mechanics:
        """The rig's drivers.rigconfig.Mechanics with these caps (never looser than the rig)."""
        import dataclasses

        v, a = mech.max_velocity_mps, mech.max_acceleration_mps2
        margin = mech.travel_margin_m
        if self.max_velocity_mps is not None:
            v = min(v, self.max_velocity_mps)
        if self.max_acceleration_mps2 is not None:
            a = min(a, self.max_acceleration_mps2)
        if self.max_displacement_m is not None:
            usable = mech.travel_between_switches_m - 2 * margin
            margin += max(0.0, (usable - 2 * self.max_displacement_m) / 2)
        return dataclasses.replace(mech, max_velocity_mps=v, max_acceleration_mps2=a, travel_margin_m=margin)


@dataclass(frozen=True)
class RunTrial:
    """Run one trial (READY only): preflight, move to the start, baseline, motion, settle, return.

    accept_nominal=True allows running on the nominal (uncalibrated) calibration; otherwise a
    CalibrationRecord must have been given to the Engine (or loaded) or the trial is Refused.
    caps: stricter envelope limits for this trial (EnvelopeCaps; a classroom lesson), checked by
    the engine's preflight like the rig's own. drive: a corrected drive (motion.iteration; a
    motion.trajectory.Trajectory whose meta['lead_s'] places the target in it) played instead of
    the planner's compensated one, judged by the same envelope and achievability checks.
    accept_miss=True plays a motion the identified table is predicted to miss the tolerance by
    (the operator saw the prediction and confirmed it; otherwise it is Refused, naming the miss);
    strict=True refuses such a motion even then (as the rig's [fidelity] strict = true does).
    """

    motion: MotionRequest
    specimen: SpecimenInfo = field(default_factory=SpecimenInfo)
    accept_nominal: bool = False
    caps: EnvelopeCaps | None = None
    drive: Trajectory | None = None
    accept_miss: bool = False
    strict: bool = False

    def __post_init__(self) -> None:
        if self.caps is not None and not isinstance(self.caps, EnvelopeCaps):
            raise ValueError(f"RunTrial.caps must be EnvelopeCaps; got {type(self.caps).__name__}")
        if not isinstance(self.motion, MotionRequest):
            raise ValueError(f"RunTrial.motion must be a MotionRequest; got {type(self.motion).__name__}")
        if not isinstance(self.specimen, SpecimenInfo):
            raise ValueError(f"RunTrial.specimen must be a SpecimenInfo; got {type(self.specimen).__name__}")
        for name in ("accept_nominal", "accept_miss", "strict"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"RunTrial.{name} must be true or false")
        if self.drive is not None and not isinstance(self.drive, Trajectory):
            raise ValueError(f"RunTrial.drive must be a Trajectory; got {type(self.drive).__name__}")


@dataclass(frozen=True)
class Abort:
    """Stop what is running now. A streamed motion (a trial, a positioning move) is brought to
    rest along a ramp at half the envelope's acceleration within one chunk, so no step is lost and
    the rig stays homed; homing and calibration moves (slow) stop at once. A trial is recorded as
    aborted with reason "operator abort (brought to rest over X mm in Y ms)". No fault, no
    Acknowledge needed: HOMING/POSITIONING/RUNNING -> STOPPING -> READY (or IDLE if not homed).
    Ignored when nothing is moving. The e-stop, limits and alarms still cut at once."""


@dataclass(frozen=True)
class Acknowledge:
    """Clear the current fault (FAULTED -> READY if the position is still trusted, else IDLE).
    Refused while the cause is still present (e.g. the e-stop is still pressed)."""


@dataclass(frozen=True)
class SetResponse:
    """Record the operator's answer for a finished trial: 'toppled', 'balanced' or 'unknown'.
    Rewrites trials.csv atomically. Accepted in any state."""

    trial: int
    response: str

    def __post_init__(self) -> None:
        if isinstance(self.trial, bool) or not isinstance(self.trial, int) or self.trial < 1:
            raise ValueError(f"trial must be a trial number >= 1; got {self.trial!r}")
        if self.response not in RESPONSES:
            raise ValueError(f"response must be one of {', '.join(RESPONSES)}; got {self.response!r}")


@dataclass(frozen=True)
class Shutdown:
    """Stop the motor and end the worker thread (Engine.shutdown() sends this and joins)."""


@dataclass(frozen=True)
class Calibrate:
    """Run calibration procedure(s) on the worker (calibration.procedures.run_calibration): the
    engine is CALIBRATING meanwhile, and the e-stop, driver alarm and signals fault it as in a
    trial. Nothing is saved: the result arrives as CalibrationDone(run) and the caller saves what
    the operator accepts. base: the CalibrationRecord to build on (default the engine's);
    settings: calibration.procedures.CalibrationSettings (default ones)."""

    what: str
    settings: CalibrationSettings | None = None
    base: CalibrationRecord | None = None

    def __post_init__(self) -> None:
        from shakebot_tui.calibration.procedures import WHAT

        if self.what not in WHAT:
            raise ValueError(f"calibration {self.what!r}: must be one of {', '.join(WHAT)}")


Command = Home | Jog | MoveTo | RunTrial | Calibrate | Abort | Acknowledge | SetResponse | Shutdown
COMMAND_TYPES = (Home, Jog, MoveTo, RunTrial, Calibrate, Abort, Acknowledge, SetResponse, Shutdown)
