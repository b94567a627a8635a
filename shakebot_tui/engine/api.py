"""The engine's public contract: states, commands, values, events and the `Engine` facade.

This is the only engine module the UI needs. Threading model:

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

from __future__ import annotations

import enum
import math
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

# --------------------------------------------------------------------------------------------------
# State machine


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

# --------------------------------------------------------------------------------------------------
# Validation helpers


def _finite(name: str, v: Any, lo: float, hi: float, *, lo_open: bool = False, unit: str = "") -> float:
    u = f" {unit}" if unit else ""
    left = "(" if lo_open else "["
    allowed = f"{name} must be a finite number in {left}{lo:g}, {hi:g}]{u}"
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ValueError(f"{allowed}; got {v!r}")
    fv = float(v)
    if not math.isfinite(fv) or fv < lo or fv > hi or (lo_open and fv == lo):
        raise ValueError(f"{allowed}; got {v!r}")
    return fv


MOTION_KINDS = ("pulse", "record")
RECORD_UNITS = ("g", "m/s2", "cm/s2")  # aliases (m/s^2, gal, ...) accepted too
RESPONSES = ("toppled", "balanced", "unknown")

# Absurdity bounds (the rig's envelope check refuses much less; these catch typos and garbage).
MAX_PGA_G = 5.0
MAX_PGV_PGA_S = 5.0
MAX_SCALE = 100.0
MAX_TIME_SCALE = 1000.0
MAX_MASS_KG = 500.0
MAX_MOVE_M = 5.0


@dataclass(frozen=True)
class MotionRequest:
    """One ground motion to play.

    kind "pulse": a single cosine pulse given `pga_g` (g, > 0) and `pgv_pga_s` (PGV/PGA, s, > 0).
    kind "record": an accelerogram file `record_path` (PEER .AT2, or one/two-column text/CSV with
    `units` in RECORD_UNITS and `dt` s for one-column files), amplitude `scale` (> 0) or `fit=True`
    (scale to the largest that fits the rig's envelope), and `time_scale` = the similitude factor
    lambda (time x sqrt(lambda), displacement x lambda) - 1.0 plays the record as is.

    Construction raises ValueError naming the field and the allowed range for NaN, negative,
    absurd values, unknown kinds and contradictory fields.
    """

    kind: str
    pga_g: float | None = None
    pgv_pga_s: float | None = None
    record_path: str | None = None
    units: str | None = None
    dt: float | None = None
    scale: float = 1.0
    fit: bool = False
    time_scale: float = 1.0

    def __post_init__(self) -> None:
        if self.kind not in MOTION_KINDS:
            raise ValueError(f"motion kind must be one of {', '.join(MOTION_KINDS)}; got {self.kind!r}")
        if self.kind == "pulse":
            if self.pga_g is None or self.pgv_pga_s is None:
                raise ValueError("a pulse needs both pga_g (g) and pgv_pga_s (s)")
            object.__setattr__(self, "pga_g", _finite("pga_g", self.pga_g, 0.0, MAX_PGA_G, lo_open=True, unit="g"))
            object.__setattr__(self, "pgv_pga_s",
                               _finite("pgv_pga_s", self.pgv_pga_s, 0.0, MAX_PGV_PGA_S, lo_open=True, unit="s"))
            if self.record_path is not None:
                raise ValueError("a pulse takes no record_path (use kind='record')")
            if self.fit:
                raise ValueError("fit applies to records only; a pulse is given by pga_g and pgv_pga_s")
        else:
            if not isinstance(self.record_path, (str, Path)) or not str(self.record_path).strip():
                raise ValueError("a record needs record_path (an accelerogram file)")
            object.__setattr__(self, "record_path", str(self.record_path))
            if self.pga_g is not None or self.pgv_pga_s is not None:
                raise ValueError("a record takes no pga_g / pgv_pga_s (scale it with scale or fit)")
            if self.units is not None:
                from shakebot_tui.motion.records import normalise_units

                if not isinstance(self.units, str):
                    raise ValueError(f"units must be one of {', '.join(RECORD_UNITS)}; got {self.units!r}")
                normalise_units(self.units)  # ValueError naming the allowed units
            if self.dt is not None:
                object.__setattr__(self, "dt", _finite("dt", self.dt, 0.0, 1.0, lo_open=True, unit="s"))
        if not isinstance(self.fit, bool):
            raise ValueError(f"fit must be true or false; got {self.fit!r}")
        object.__setattr__(self, "scale", _finite("scale", self.scale, 0.0, MAX_SCALE, lo_open=True))
        if self.fit and self.scale != 1.0:
            raise ValueError("give either scale or fit, not both")
        object.__setattr__(self, "time_scale",
                           _finite("time_scale", self.time_scale, 0.0, MAX_TIME_SCALE, lo_open=True))
        if self.kind == "pulse" and self.time_scale != 1.0:
            raise ValueError("time_scale applies to records only")

    def describe(self) -> str:
        if self.kind == "pulse":
            return f"pulse PGA {self.pga_g:g} g, PGV/PGA {self.pgv_pga_s:g} s"
        s = "fit" if self.fit else f"x{self.scale:g}"
        return f"record {Path(str(self.record_path)).name} {s}, time scale {self.time_scale:g}"


@dataclass(frozen=True)
class SpecimenInfo:
    """The specimen on the bed (a down-scaled rock). mass_kg counts in the envelope's force limit."""

    name: str = ""
    mass_kg: float = 0.0
    yaw_deg: float = 0.0
    half_width_m: float | None = None   # Housner b, m (for the rocking prediction / sim specimen)
    half_height_m: float | None = None  # Housner h, m

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise ValueError(f"specimen name must be text; got {self.name!r}")
        if any(c in self.name for c in "\n\r"):
            raise ValueError("specimen name must be one line")
        object.__setattr__(self, "mass_kg", _finite("specimen mass_kg", self.mass_kg, 0.0, MAX_MASS_KG, unit="kg"))
        object.__setattr__(self, "yaw_deg", _finite("specimen yaw_deg", self.yaw_deg, -360.0, 360.0, unit="deg"))
        for n in ("half_width_m", "half_height_m"):
            v = getattr(self, n)
            if v is not None:
                object.__setattr__(self, n, _finite(f"specimen {n}", v, 0.0, 5.0, lo_open=True, unit="m"))


# --------------------------------------------------------------------------------------------------
# Commands (send with Engine.submit)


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

    def apply(self, mech: Any) -> Any:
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
    the engine's preflight like the rig's own.
    """

    motion: MotionRequest
    specimen: SpecimenInfo = field(default_factory=SpecimenInfo)
    accept_nominal: bool = False
    caps: EnvelopeCaps | None = None

    def __post_init__(self) -> None:
        if self.caps is not None and not isinstance(self.caps, EnvelopeCaps):
            raise ValueError(f"RunTrial.caps must be EnvelopeCaps; got {type(self.caps).__name__}")
        if not isinstance(self.motion, MotionRequest):
            raise ValueError(f"RunTrial.motion must be a MotionRequest; got {type(self.motion).__name__}")
        if not isinstance(self.specimen, SpecimenInfo):
            raise ValueError(f"RunTrial.specimen must be a SpecimenInfo; got {type(self.specimen).__name__}")
        if not isinstance(self.accept_nominal, bool):
            raise ValueError("RunTrial.accept_nominal must be true or false")


@dataclass(frozen=True)
class Abort:
    """Stop what is running now (motor stopped at once). A trial is recorded as aborted with
    reason "operator abort". No fault, no Acknowledge needed: HOMING/POSITIONING/RUNNING ->
    STOPPING -> READY (or IDLE if not homed). Ignored when nothing is moving."""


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
    settings: Any = None
    base: Any = None

    def __post_init__(self) -> None:
        from shakebot_tui.calibration.procedures import WHAT

        if self.what not in WHAT:
            raise ValueError(f"calibration {self.what!r}: must be one of {', '.join(WHAT)}")


Command = Home | Jog | MoveTo | RunTrial | Calibrate | Abort | Acknowledge | SetResponse | Shutdown
COMMAND_TYPES = (Home, Jog, MoveTo, RunTrial, Calibrate, Abort, Acknowledge, SetResponse, Shutdown)

# --------------------------------------------------------------------------------------------------
# Values published by the engine

# Fault reasons (Fault.reason). The detail carries the specifics.
FAULT_REASONS = (
    "estop",               # hardware e-stop input or Engine.estop()
    "limit_switch",        # a limit switch tripped outside homing
    "driver_alarm",        # the CL86T alarm output
    "accelerometer_lost",  # no accelerometer samples for longer than the policy allows
    "camera_lost",         # no camera frames for longer than the policy allows
    "position_deviation",  # measured bed position far from the commanded one
    "worker_exception",    # a bug or device error inside the worker
    "signal",              # SIGTERM / SIGHUP (SSH drop)
    "homing_failed",
    "step_stall",          # the step stream fell behind: steps already due were not played
    "calibration_failed",  # a calibration procedure the engine ran stopped on a rig problem
)


@dataclass(frozen=True)
class Fault:
    """Why the engine stopped. `t` is the rig clock time, s. requires_ack: the engine stays
    FAULTED until Acknowledge()."""

    reason: str
    detail: str = ""
    t: float = 0.0
    requires_ack: bool = True

    def describe(self) -> str:
        return f"{self.reason}: {self.detail}" if self.detail else self.reason


@dataclass(frozen=True)
class InterlockPolicy:
    """Configurable interlock thresholds (SI).

    sensor_lost_s: a trial faults when the accelerometer (or camera, when used) delivered nothing
    for longer than this. position_tolerance_m: |measured - commanded| beyond this faults (only
    checked when a measurement exists). require_accelerometer / require_camera: whether losing that
    sensor faults a trial (a rig without the device never requires it).
    """

    sensor_lost_s: float = 0.2
    position_tolerance_m: float = 0.01
    require_accelerometer: bool = True
    require_camera: bool = True
    chunk_s: float = 0.05        # how much motion each streamed chunk covers, s
    baseline_s: float = 0.5      # still recording before the motion, s
    settle_s: float = 0.3        # still recording after the motion, s

    def __post_init__(self) -> None:
        _finite("sensor_lost_s", self.sensor_lost_s, 0.0, 10.0, lo_open=True, unit="s")
        _finite("position_tolerance_m", self.position_tolerance_m, 0.0, 1.0, lo_open=True, unit="m")
        _finite("chunk_s", self.chunk_s, 0.0, 1.0, lo_open=True, unit="s")
        _finite("baseline_s", self.baseline_s, 0.0, 10.0, unit="s")
        _finite("settle_s", self.settle_s, 0.0, 10.0, unit="s")


@dataclass(frozen=True)
class TelemetrySnapshot:
    """The latest engine view, copied under a lock (immutable; safe to keep).

    position_m: best estimate of the bed position (commanded from the step count once homed),
    commanded_m: the trajectory's commanded position now, measured_m: camera-measured position
    (None without a camera fix). velocity_mps / acceleration_mps2: latest estimates (acceleration
    from the accelerometer's x axis, gravity-free). accel_rate_hz / camera_fps: measured sensor
    rates. inputs: active input names (left_limit, right_limit, estop, alarm). trial_progress 0..1.
    queued_s: step lookahead queued now, min_queued_s: smallest lookahead seen during the current
    trial's streaming, underruns: step-queue underruns while this engine streamed trial motions
    (late first steps of homing / positioning moves are not counted).
    """

    state: State = State.IDLE
    homed: bool = False
    t: float = 0.0
    position_m: float | None = None
    commanded_m: float | None = None
    measured_m: float | None = None
    velocity_mps: float = 0.0
    acceleration_mps2: float = 0.0
    accel_rate_hz: float = 0.0
    camera_fps: float = 0.0
    inputs: tuple[str, ...] = ()
    fault: Fault | None = None
    trial_number: int = 0          # the running trial, else the last one (0 = none yet)
    trial_progress: float = 0.0
    queued_s: float = 0.0
    underruns: int = 0
    min_queued_s: float | None = None
    calibration_id: str | None = None
    calibration_age_s: float | None = None
    calibration_nominal: bool = True
    session_dir: str | None = None
    message: str = ""


# --------------------------------------------------------------------------------------------------
# Events (drain with Engine.poll_events())


@dataclass(frozen=True)
class StateChanged:
    old: State
    new: State
    t: float = 0.0


@dataclass(frozen=True)
class TrialStarted:
    trial: int
    motion: MotionRequest
    specimen: SpecimenInfo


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

    row: dict
    report: Any = None


@dataclass(frozen=True)
class Faulted:
    fault: Fault


@dataclass(frozen=True)
class HomingDone:
    ok: bool
    message: str = ""
    result: Any = None


@dataclass(frozen=True)
class Refused:
    """A command was not carried out; reason says why (and nothing moved)."""

    command: Any
    reason: str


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
    run: Any = None
    error: str = ""


Event = (StateChanged | TrialStarted | TrialCompleted | Faulted | HomingDone | Refused | Message
         | CalibrationProgress | CalibrationDone)

# --------------------------------------------------------------------------------------------------
# The engine facade


class Engine:
    """The background worker that owns the rig while the console runs.

    Engine(rig, data_dir=..., session_name="pbr-1") creates (or, when a session folder with that
    name already exists under data_dir/sessions, reopens and resumes) a session. `calibration` is a
    shakebot_tui.calibration.record.CalibrationRecord (None: the nominal calibration, which trials
    accept only with RunTrial(accept_nominal=True)). `clock` defaults to rig.clock. `policy`
    sets interlock thresholds. `use_camera` (default: when the rig has a camera) runs the tag
    perception during trials: measured position in telemetry and the time series, the
    position-deviation interlock, and the achieved-motion report (perception.report).
    `homed=True` starts READY without homing: only for a rig whose previous engine reported
    `homed_at_rest` (homed, shut down at rest, no fault), so the step count is still x.
    """

    def __init__(self, rig: Any, *, data_dir: str | Path, session_name: str | None = None,
                 calibration: Any = None, clock: Any = None, policy: InterlockPolicy | None = None,
                 session_dir: str | Path | None = None, profile: Mapping[str, Any] | None = None,
                 use_camera: bool | None = None, homed: bool = False) -> None:
        from shakebot_tui.engine.worker import Worker

        self._worker = Worker(rig, data_dir=Path(data_dir), session_name=session_name,
                              calibration=calibration, clock=clock or rig.clock,
                              policy=policy or InterlockPolicy(), session_dir=session_dir,
                              profile=dict(profile or {}), use_camera=use_camera, homed=homed)
        self.telemetry = self._worker.telemetry  # .snapshot() -> TelemetrySnapshot, .traces() -> dict

    # lifecycle -----------------------------------------------------------------------------------
    def start(self) -> None:
        """Start the worker thread (once). Registers the input callbacks."""
        self._worker.start()

    def shutdown(self, timeout: float = 5.0) -> None:
        """Stop the motor, end the worker and join it (at most `timeout` s), release nothing else:
        the caller closes the rig."""
        self._worker.shutdown(timeout)

    # commands ------------------------------------------------------------------------------------
    def submit(self, cmd: Command) -> None:
        """Queue a command for the worker (thread-safe, non-blocking). Raises ValueError for a value
        that is not a command or not valid; state refusals arrive as Refused events."""
        if not isinstance(cmd, COMMAND_TYPES):
            raise ValueError(f"not an engine command: {cmd!r} (allowed: "
                             f"{', '.join(c.__name__ for c in COMMAND_TYPES)})")
        self._worker.submit(cmd)

    def estop(self, reason: str = "operator") -> None:
        """Emergency stop from any thread: stops the step output now and faults the engine."""
        self._worker.estop(reason)

    def trip(self, reason: str, detail: str = "") -> Fault:
        """Raise a fault (one of FAULT_REASONS) from any thread: stops the step output now; the
        engine ends FAULTED until Acknowledge(). Used by engine.signals; estop() is trip("estop")."""
        return self._worker.trip(reason, detail)

    def add_chunk_hook(self, hook: Any) -> None:
        """Call hook(ChunkInfo) in the worker thread between streamed chunks (tests, benchmarks).
        An exception raised by a hook is a worker exception (fault)."""
        self._worker.chunk_hooks.append(hook)

    # observation ---------------------------------------------------------------------------------
    def poll_events(self) -> list[Event]:
        """Every event since the last call, oldest first (never blocks)."""
        return self._worker.poll_events()

    @property
    def state(self) -> State:
        return self._worker.state

    @property
    def session(self) -> Any:
        """The storage.session.Session being written (folder, trial rows)."""
        return self._worker.session

    @property
    def alive(self) -> bool:
        return self._worker.alive

    @property
    def homed_at_rest(self) -> bool:
        """After shutdown(): True if the rig was homed and stopped at rest without a fault, so a new
        Engine on the same rig may start with homed=True."""
        return self._worker.homed_at_rest

    @property
    def stop_event(self) -> threading.Event:
        """Set by estop() and by every fault; cleared by Acknowledge."""
        return self._worker.estop_event

    def wait_idle(self, timeout: float = 30.0) -> bool:
        """Block (not on the UI thread!) until the command queue is drained and the engine is not
        moving; True if that happened within timeout (wall seconds). For tests and the CLI."""
        return self._worker.wait_idle(timeout)
