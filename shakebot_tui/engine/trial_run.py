"""One trial on the worker thread: preflight, move to the start, still baseline, the streamed
motion, settle, return; then the row (always written once the table shook), the time series and
the achieved-motion report."""

from __future__ import annotations

import dataclasses
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any, Callable, Protocol

import numpy as np

from drivers.base import Specimen
from shakebot_tui.engine.commands import Command, RunTrial
from shakebot_tui.engine.deviation import tracking_allowance
from shakebot_tui.engine.events import Event, Message, TrialCompleted, TrialStarted
from shakebot_tui.engine.faults import InterlockPolicy
from shakebot_tui.engine.interlocks import Interlocks
from shakebot_tui.engine.states import State
from shakebot_tui.engine.mover import Interrupted, Mover
from shakebot_tui.engine.results import achieved_into_row, exc_text, flag_step_output, timeseries, trial_report
from shakebot_tui.engine.sensors import Recorder, Sensors, accel_axis
from shakebot_tui.engine.telemetry import Telemetry
from shakebot_tui.engine.theory import theory_into_row
from shakebot_tui.engine.trial import PreflightError, TrialPlan, base_row, plan_trial
from shakebot_tui.motion.stepgen import StepSchedule
from shakebot_tui.perception.sharpness import Focus
from shakebot_tui.storage.session import drive_name, timeseries_name
from shakebot_tui.storage.space import write_error_text

if TYPE_CHECKING:
    from drivers.base import Clock
    from drivers.rigtypes import Rig
    from shakebot_tui.calibration.record import CalibrationRecord
    from shakebot_tui.storage.session import Session


class Host(Protocol):
    """What a trial uses of its worker."""

    rig: Rig
    clock: Clock
    policy: InterlockPolicy
    session: Session
    telemetry: Telemetry
    interlocks: Interlocks
    sensors: Sensors
    mover: Mover
    calibration_record: CalibrationRecord
    gamma: float
    step_m: float
    homed: bool
    trial_no: int

    def position_m(self) -> float | None: ...
    def set_state(self, new: State) -> None: ...
    def emit(self, ev: Event) -> None: ...
    def refuse(self, cmd: Command, reason: str, *, rig: bool = False) -> None: ...
    def finish_interrupted(self, it: Interrupted, *, moving: bool) -> None: ...


@dataclass
class _Shake:
    """What the motion phase left behind."""

    rec: Recorder | None = None
    sched: StepSchedule | None = None
    interrupted: Interrupted | None = None
    specimen_response: str | None = None   # "toppled" / "balanced" (a simulated specimen only)


class RigNotReady(PreflightError):
    """The rig's state, not the motion, forbids the trial (any motion would be refused)."""


def preflight(w: Host, cmd: RunTrial) -> TrialPlan:
    """The plan, or PreflightError saying why the trial may not run (nothing has moved)."""
    if w.calibration_record.nominal and not cmd.accept_nominal:
        raise RigNotReady("the rig has no calibration: calibrate it (shakebot calibrate) or accept the "
                             "nominal values for this trial (accept_nominal / --accept-nominal)")
    if not w.homed:
        raise RigNotReady("the rig is not homed: home it first")
    st = w.rig.inputs.state()
    if st.active():
        raise RigNotReady(f"inputs active: {', '.join(st.active())} (clear them before a trial)")
    if w.rig.accel is not None and w.policy.require_accelerometer:
        h = w.rig.accel.health()
        if not h.ok:
            raise RigNotReady(f"accelerometer not healthy: {h.message or 'no data'}")
    if w.rig.camera is not None and w.policy.require_camera:
        h = w.sensors.camera_health()
        if not h.ok:
            raise RigNotReady(f"camera not healthy: {h.message or 'no frames'}")
    cfg = w.rig.config
    if cmd.caps is not None:  # a stricter envelope for this trial (classroom): never looser
        cfg = dataclasses.replace(cfg, mechanics=cmd.caps.apply(cfg.mechanics))
    drive = cmd.drive
    if drive is None and cmd.motion.drive_path:
        from shakebot_tui.motion.iteration import load_drive

        try:
            drive = load_drive(cmd.motion.drive_path)
        except ValueError as exc:
            raise PreflightError(str(exc)) from None
    plan = plan_trial(cmd.motion, cmd.specimen, cfg, gamma=w.gamma, dynamics=w.calibration_record.dynamics,
                      step_m=w.step_m, merge_s=w.mover.merge_s, drive=drive, accept_miss=cmd.accept_miss,
                      strict=cmd.strict)
    _room_for(w, plan.drive.duration_s)
    return plan


def _room_for(w: Host, duration_s: float) -> None:
    """RigNotReady unless the session folder can take the trial's files (a full disk would lose
    them after the specimen was shaken)."""
    from shakebot_tui.storage.space import DataFolderError, check_data_folder, trial_bytes

    try:
        check_data_folder(w.session.path, need_bytes=trial_bytes(duration_s), option="the session folder")
    except DataFolderError as exc:
        raise RigNotReady(str(exc)) from None


def run_trial(w: Host, cmd: RunTrial) -> None:
    """Run cmd on the worker thread (see the module docstring); events and state as documented in
    engine.api. A refused trial moves nothing and writes nothing."""
    try:
        plan = preflight(w, cmd)
    except PreflightError as exc:
        w.refuse(cmd, str(exc), rig=isinstance(exc, RigNotReady))
        return
    ach = plan.plan.achievability if plan.plan is not None else None
    for warning in ach.warnings if ach is not None else ():
        w.emit(Message(warning, "warning"))
    if plan.plan is not None and plan.plan.miss is not None:   # accepted by the operator: said and recorded
        w.emit(Message(f"accepted: {cmd.motion.describe()} is {plan.plan.miss}", "warning"))
    spec = {k: v for k, v in asdict(cmd.specimen).items() if v is not None}
    if w.session.meta.get("specimen") != spec:
        w.session.update_meta(specimen=spec)   # session.toml (atomic) names the specimen
    n = w.session.reserve_trial()
    w.trial_no = n
    row = base_row(n, plan, cmd.specimen, w.calibration_record)
    w.telemetry.update(trial_number=n, trial_progress=0.0, min_queued_s=None)
    w.telemetry.clear_traces()
    w.set_state(State.RUNNING)
    peaks = {k: row.get(f"desired_{k}") for k in ("pga_g", "pgv_mps", "pgd_m")}
    w.emit(TrialStarted(n, cmd.motion, cmd.specimen,
                        desired={k: float(v) for k, v in peaks.items() if isinstance(v, (int, float))}))
    steps0 = w.rig.steps.steps_emitted()
    w.mover.motion_stats = None
    w.session.in_flight.start(row)            # a crash from here on still leaves this trial's trace
    w.mover.on_progress = w.session.in_flight.progress
    try:
        shake = _shake(w, cmd, plan)
    finally:
        w.mover.on_progress = None
    w.sensors.stop_perception()
    w.sensors.expect = None
    focus = focus_warning(w.calibration_record, w.sensors.reader.focus if w.sensors.reader else None)
    if focus is not None:
        w.emit(Message(f"trial {n}: {focus}", "warning"))
    short = w.sensors.budget_note()   # the tracker skipped frames: the CPU was short (perception.budget)
    if short is not None:
        w.emit(Message(f"trial {n}: {short}", "warning"))
        if shake.rec is not None:     # a gap is judged against the rate it tracked at
            shake.rec.cam_interval_s = w.sensors.tracked_interval_s()
    report = _record(w, n, row, plan, shake, steps0)
    w.session.in_flight.clear()
    w.emit(TrialCompleted(report[0], report[1]))
    if shake.interrupted is None:
        w.set_state(State.READY)
    else:
        w.finish_interrupted(shake.interrupted, moving=True)


def focus_warning(calibration: CalibrationRecord, now: Focus | None) -> str | None:
    """A warning when the tags' edge blur at this trial's reference differs from the one sigma was
    calibrated at (the record's sigma inputs blur_px, tag_side_px) beyond sharpness.FOCUS_CHANGE_PX."""
    fit = calibration.sigma_fit
    if now is None or fit is None:
        return None
    b, side = fit.inputs.get("blur_px"), fit.inputs.get("tag_side_px")
    if not isinstance(b, (int, float)) or not isinstance(side, (int, float)) or side <= 0:
        return None
    return Focus(float(b), float(side)).warning(now)


def _shake(w: Host, cmd: RunTrial, plan: TrialPlan) -> _Shake:
    """Move to the start, baseline, motion, settle, return. Any interruption is kept, not raised."""
    from shakebot_tui.motion.dynamics import ring_down_s
    from shakebot_tui.motion.stepgen import generate_steps

    out = _Shake()
    mover = w.mover
    try:
        w.rig.set_payload_mass(cmd.specimen.mass_kg or 0.0)   # the motor carries the specimen too
        _approach(w, plan)
        _reset_specimen(w.rig.specimen, cmd)
        out.rec = rec = Recorder(t_begin=w.clock.now(), axis=accel_axis(w.calibration_record))
        w.sensors.expect = _constant(plan.start_m)
        w.sensors.start_perception(plan.start_m, w.calibration_record)
        # the still baseline lasts until the approach's ringing has died down (motion.dynamics)
        ring = ring_down_s(w.calibration_record.dynamics)
        mover.still(max(w.policy.baseline_s, ring), phase="baseline", rec=rec)
        rec.take_bias()
        # the plan's own schedule (the one `plan --steps-out` writes and the preflight judged)
        out.sched = plan.plan.schedule if plan.plan is not None and plan.plan.schedule is not None else \
            generate_steps(plan.drive, w.step_m, gamma=w.gamma, merge_s=mover.merge_s)
        bed = plan.desired if plan.compensated else None     # what the bed should follow, if not the drive
        w.sensors.tracking_allowance_m = tracking_allowance(
            bed or plan.drive, plan.drive, w.calibration_record.dynamics, gamma=w.gamma,
            max_lag_s=w.policy.camera_lag_max_s)
        try:
            mover.stream(out.sched, plan.drive, x0=plan.start_m, phase="motion", rec=rec, gamma=w.gamma,
                         bed=bed, bed_lead_s=plan.lead_s)
        finally:
            w.sensors.tracking_allowance_m = 0.0
        mover.still(w.policy.settle_s, phase="settle", rec=rec)
        w.sensors.await_perception(rec, w.clock.now() - 0.05, mover.check)
        if w.rig.specimen is not None:
            out.specimen_response = w.rig.specimen.response()
        mover.move(plan.start_m - _here(w), phase="returning", x0=w.position_m())
    except Interrupted as it:
        out.interrupted = it
        w.rig.steps.stop()
    except Exception as exc:  # noqa: BLE001 - a bug or a device error mid-trial is a fault
        f = w.interlocks.trip("worker_exception", exc_text(exc))
        out.interrupted = Interrupted("fault", f.describe())
    return out


def _approach(w: Host, plan: TrialPlan) -> None:
    """Move to the start; a compensated plan's last take_up_m is travelled in the motion's first
    direction, so the belt's dead band is taken up the way the backlash correction assumes."""
    up = plan.take_up_m
    d = plan.start_m - _here(w)
    if up and (d == 0.0 or np.sign(d) != np.sign(up) or abs(d) < abs(up)):
        w.mover.move(plan.start_m - up - _here(w), phase="moving to start", x0=w.position_m())
        d = plan.start_m - _here(w)
    w.mover.move(d, phase="moving to start", x0=w.position_m())


def _here(w: Host) -> float:
    """The bed x (m) of the homed rig a trial runs on (preflight refuses an unhomed one)."""
    x = w.position_m()
    if x is None:
        raise RuntimeError("the rig is no longer homed")
    return x


def _record(w: Host, n: int, row: dict[str, Any], plan: TrialPlan, shake: _Shake,
            steps0: int) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """The row (written whatever fails after the table shook: a full disk, a bad sample) and the
    report. Returns (stored row, report); both hold values of several types."""
    stats = w.mover.motion_stats
    # the desired motion's t = 0 on the rig clock (a compensated drive starts lead_s before it)
    t0 = stats.t_start + plan.lead_s if stats is not None and stats.t_start is not None else None
    it = shake.interrupted
    row.update(outcome="completed" if it is None else "aborted", reason=None if it is None else it.reason,
               steps_emitted=w.rig.steps.steps_emitted() - steps0,
               underruns=stats.underruns if stats else 0, min_queued_s=stats.min_queued_s if stats else None)
    report: dict[str, Any] | None = None
    rec = shake.rec
    if rec is not None:
        perception = None
        try:
            perception, why = achieved_into_row(row, rec, plan, t0, complete=it is None, gamma=w.gamma,
                                                settle_s=w.policy.settle_s)
            if why:
                w.emit(Message(why, "warning"))
        except Exception as exc:  # noqa: BLE001 - reported; the row is still written
            w.emit(Message(f"trial {n}: achieved motion not computed: {exc_text(exc)}", "error"))
        theory_into_row(row, rec, plan, t0, settle_s=w.policy.settle_s)   # never raises
        if str(row.get("theory_note") or "").startswith("not computed"):
            w.emit(Message(f"trial {n}: rocking theory {row['theory_note']}", "warning"))
        report = trial_report(row, perception, stats, shake.specimen_response)
        _save(w, n, row, "drive", drive_name(n), lambda: _save_drive(w, n, plan))
        _save(w, n, row, "timeseries", timeseries_name(n), lambda: w.session.write_timeseries(
            n, timeseries(rec, plan, shake.sched.shifted(-plan.lead_s) if shake.sched is not None else None, t0,
                          stats, gamma=w.gamma, t_end=w.clock.now())).name)
    flag_step_output(row)
    row["sim_response"] = shake.specimen_response
    return w.session.append_trial(row), report


def _save(w: Host, n: int, row: dict[str, Any], column: str, file: str, write: Callable[[], str | None]) -> None:
    """row[column] = write() (the file's name); when it fails the row's `lost` names the file and
    why (a full disk, ...) and the operator is told. The row is still written."""
    try:
        name = write()
    except Exception as exc:  # noqa: BLE001 - reported in the row; the row is still written
        why = write_error_text(exc) if isinstance(exc, OSError) else f"not computed ({exc_text(exc)})"
        row["lost"] = f"{row['lost']}; {file}: {why}" if row.get("lost") else f"{file}: {why}"
        w.emit(Message(f"trial {n}: {file} NOT saved: {why}", "error"))
        return
    if name is not None:
        row[column] = name


def _save_drive(w: Host, n: int, plan: TrialPlan) -> str | None:
    """An iterated drive is kept in the session (drive-NNNN.csv, t from the target's start) so the
    pass can be replayed as it was played; None when the drive was not iterated."""
    d = plan.drive
    if not d.meta.get("iterated"):
        return None
    cols = {"t_s": d.t - plan.lead_s, "x_m": d.x, "v_mps": d.v, "a_mps2": d.a}
    return w.session.write_timeseries(n, cols, name=drive_name(n)).name


def _reset_specimen(specimen: Specimen | None, cmd: RunTrial) -> None:
    if specimen is None:
        return
    sp = cmd.specimen
    if hasattr(specimen, "set_geometry"):
        if sp.half_width_m and sp.half_height_m:
            # the profile's block, with its restitution (None: Housner's for that block)
            specimen.set_geometry(sp.half_width_m, sp.half_height_m, sp.restitution)
        elif sp.restitution is not None and hasattr(specimen, "geometry"):
            geo = specimen.geometry  # the rig's block, the profile's restitution
            specimen.set_geometry(geo.half_width_m, geo.half_height_m, sp.restitution)
    specimen.reset()


def _constant(x_m: float) -> Callable[[np.ndarray], np.ndarray]:
    return lambda t: np.full(np.shape(t), x_m)
