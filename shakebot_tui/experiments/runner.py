"""Replay a profile headless through the engine: home, then every trial of its plan in turn.

Responses come from a `Responder` (the simulated specimen, a responses file, or a prompt). Each
trial's row is on disk (fsynced) before the next starts; after the run the session folder gets a
`profile.toml` that replays exactly the trials that were played.
"""

from __future__ import annotations

import dataclasses
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import tomli_w

from drivers.rigconfig import RigConfig
from shakebot_tui.engine.api import (
    CommandFailed, Engine, State, Faulted, HomingDone, Home, MotionRequest, Refused, RunTrial, SetResponse,
    SpecimenInfo,
    TrialCompleted,
)
from shakebot_tui.experiments.plan import LineSummary, ProfilePlan
from shakebot_tui.experiments.profile import Profile, profile_document
from shakebot_tui.storage.atomic import atomic_write_text

# responder(trial_row, report) -> "toppled" | "balanced" | "unknown"
Responder = Callable[[dict, Any], str]
SAVED_PROFILE = "profile.toml"


class RunError(RuntimeError):
    """The run could not start or continue (homing failed, engine gone, timeout)."""


@dataclass
class RunResult:
    session_dir: Path
    rows: list[dict] = field(default_factory=list)
    refused: list[tuple[str, str]] = field(default_factory=list)  # (motion, reason)
    lines: list[LineSummary] = field(default_factory=list)
    fault: str | None = None
    saved_profile: Path | None = None

    def as_dict(self) -> dict:
        return {
            "session_dir": str(self.session_dir),
            "trials": self.rows,
            "refused": [{"motion": m, "reason": r} for m, r in self.refused],
            "adaptive": [dataclasses.asdict(x) for x in self.lines],
            "fault": self.fault,
            "saved_profile": str(self.saved_profile) if self.saved_profile else None,
        }


def simulated_responder(row: dict, report: Any) -> str:
    """The simulated specimen's outcome (rig-sim only); 'unknown' when there is none."""
    r = (report or {}).get("specimen_response") if isinstance(report, dict) else None
    return r if r in ("toppled", "balanced") else "unknown"


def file_responder(path: str | Path) -> Responder:
    """Responses in order from a text file: one per line (toppled/balanced, 1/0, yes/no, true/false;
    blank or unknown skips). Raises ValueError naming the line of a bad entry."""
    from shakebot_tui.analysis.outcomes import parse_response

    p = Path(path)
    answers: list[str] = []
    for i, line in enumerate(p.read_text().splitlines(), 1):
        text = line.split("#", 1)[0].strip().split(",")[-1].strip()
        if not text and not line.strip():
            continue
        try:
            v = parse_response(text)
        except ValueError as exc:
            raise ValueError(f"{p}:{i}: {exc}") from None
        answers.append("unknown" if v is None else ("toppled" if v else "balanced"))
    return _ScriptedResponder(answers)


class _ScriptedResponder:
    """A Responder giving `answers` in order, then 'unknown'; `count` (how many the file held) is
    checked against the trials played."""

    def __init__(self, answers: list[str]) -> None:
        self.count = len(answers)
        self._it = iter(answers)

    def __call__(self, row: dict, report: Any) -> str:
        return next(self._it, "unknown")


def _wait_for(engine: Engine, want: tuple[type, ...], timeout_s: float, log: Callable[[str], None]):
    deadline = time.monotonic() + timeout_s
    while True:
        for ev in engine.poll_events():
            if isinstance(ev, Faulted):
                log(f"FAULT {ev.fault.describe()}")
            if isinstance(ev, CommandFailed):
                raise RunError(f"the engine failed: {ev.reason}")
            if isinstance(ev, want):
                return ev
        if time.monotonic() > deadline:
            raise RunError(f"the engine did not answer within {timeout_s:g} s")
        if not engine.alive:
            raise RunError("the engine stopped")
        time.sleep(0.005)


def run_profile(engine: Engine, rig_cfg: RigConfig, profile: Profile, *, responder: Responder,
                accept_nominal: bool = False, accept_miss: bool = False, strict: bool = False,
                log: Callable[[str], None] = lambda s: None,
                trial_timeout_s: float = 600.0, pause: Callable[[float], None] | None = None,
                gamma: float = 1.0, dynamics: Any = None, calibration: Any = None,
                resume: bool = False) -> RunResult:
    """Play `profile` with the engine (already started) on the rig `rig_cfg` describes; gamma,
    dynamics: the engine's calibration's velocity factor and identified plant (motions are planned
    as the engine plays them). calibration: its CalibrationRecord, which `iterate = N` needs (each
    motion is then iterated with a dummy specimen first and played once from the final drive).

    A motion the engine would refuse is never proposed (experiments.verdict: a refused adaptive PGA
    cuts its line and the search goes on) and is noted; the run stops at a fault, an aborted trial
    or a rig that is not ready, every earlier row on disk. resume: the session's trials of this
    profile are not played again (profile.toml lists them too; ResumeError if they are another's)."""
    plan = _checked_plan(rig_cfg, profile, gamma=gamma, dynamics=dynamics, calibration=calibration,
                         accept_miss=accept_miss or profile.accept_miss, strict=strict)
    result = RunResult(session_dir=Path(engine.session.path))
    played: list[MotionRequest] = _resumed(plan, engine, result.session_dir, log) if resume else []
    _home(engine, trial_timeout_s, log)
    n = len(played)
    while (planned := _next(plan, log)) is not None:
        n += 1
        motion, n = (_iterated(engine, rig_cfg, profile, planned, calibration, accept_nominal, trial_timeout_s,
                               result, log), len(result.rows) + 1) if profile.iterate else (planned, n)
        log(f"trial {n}: {motion.describe()}")
        engine.submit(RunTrial(motion, profile.specimen, accept_nominal=accept_nominal, caps=profile.classroom,
                               accept_miss=accept_miss or profile.accept_miss, strict=strict))
        ev = _wait_for(engine, (TrialCompleted, Refused), trial_timeout_s, log)
        if isinstance(ev, Refused):
            log(f"refused {motion.describe()}: {ev.reason}")
            plan.refuse(planned, ev.reason)
            engine.wait_idle(10.0)
            if engine.state == State.READY and not ev.rig:
                continue  # this motion does not fit; the next may (a rig that is not ready refuses them all)
            result.fault = f"refused: {ev.reason}"
            break
        row = dict(ev.row)
        completed = row.get("outcome") == "completed"
        response = responder(row, ev.report) if completed else "unknown"
        if completed and response != "unknown":
            engine.submit(SetResponse(int(row["trial"]), response))
            row["response"] = response
        result.rows.append(row)
        # a pass played from a drive is replayed from the drive this session kept of it
        played.append(dataclasses.replace(motion, drive_path=str(result.session_dir / row["drive"]))
                      if row.get("drive") else motion)
        plan.observe(planned, response, completed=completed)
        log(f"  -> {row.get('outcome')} {response}" + (f" ({row.get('reason')})" if row.get("reason") else ""))
        result.fault = _stop_reason(row)
        if result.fault is not None:
            break
        if profile.pause_s and pause is not None and plan.next_motion() is not None:
            pause(profile.pause_s)
    engine.wait_idle(30.0)
    result.refused = [(m.describe(), why) for m, why in plan.refusals]
    result.lines = plan.lines()
    if played:
        result.saved_profile = save_replay(profile, played, result.session_dir)
    return result


def _checked_plan(rig_cfg: RigConfig, profile: Profile, *, gamma: float, dynamics: Any, calibration: Any,
                  accept_miss: bool, strict: bool) -> ProfilePlan:
    """The profile's plan, asking the engine's verdict (experiments.verdict) before each motion."""
    from shakebot_tui.experiments.verdict import engine_check

    step_m = float(getattr(calibration, "step_m", None) or rig_cfg.mechanics.step_m)
    check = engine_check(rig_cfg, gamma=gamma, dynamics=dynamics, step_m=step_m, specimen=profile.specimen,
                         caps=profile.classroom, accept_miss=accept_miss, strict=strict)
    return ProfilePlan(profile, rig_cfg.mechanics, gamma=gamma, dynamics=dynamics, check=check)


def _next(plan: ProfilePlan, log: Callable[[str], None]) -> MotionRequest | None:
    """plan.next_motion(), saying each motion it passed over because the engine would refuse it."""
    seen = len(plan.refusals)
    nxt = plan.next_motion()
    for m, why in plan.refusals[seen:]:
        log(f"not played: {m.describe()}: {why}")
    return nxt


def _home(engine: Engine, timeout_s: float, log: Callable[[str], None]) -> None:
    log("homing ...")
    engine.submit(Home())
    done = _wait_for(engine, (HomingDone,), timeout_s, log)
    if not done.ok:
        raise RunError(f"homing failed: {done.message}")


def _resumed(plan: ProfilePlan, engine: Engine, session_dir: Path, log: Callable[[str], None]) -> list[MotionRequest]:
    """The motions the session already played of this profile (fed to the plan), said in the log."""
    from shakebot_tui.experiments.resume import resume_plan

    done = resume_plan(plan, engine.session.rows(), session_dir)
    nxt = plan.next_motion()
    log(f"resuming: {len(done)} trial(s) of this profile are already in the session; "
        + ("the plan is complete" if nxt is None else f"next: {nxt.describe()}"))
    return done


def _stop_reason(row: dict) -> str | None:
    """Why the run stops after this row (None: it goes on): an aborted trial, or a file of it
    that could not be written (a full disk: the next trials would lose their data too)."""
    if row.get("outcome") != "completed":
        return str(row.get("reason") or "aborted")
    if row.get("lost"):
        return f"data not saved: {row['lost']}"
    return None


def _iterated(engine: Engine, rig_cfg: RigConfig, profile: Profile, motion: MotionRequest, calibration: Any,
              accept_nominal: bool, timeout_s: float, result: RunResult, log: Callable[[str], None]) -> MotionRequest:
    """`iterate = N`: the motion's drive iterated with a dummy specimen (experiments.iterate);
    returns the motion to play for the record (from the final drive, when one was made). A motion
    that already names a drive is played from it as is."""
    from shakebot_tui.experiments.iterate import ITERATION_SPECIMEN, iterate

    if motion.drive_path:
        return motion
    log(f"iterating {motion.describe()}: use a glued or dummy specimen for these passes")

    def one(drive: Any) -> dict | None:
        # iteration is the remedy for a predicted miss: its passes (a dummy specimen) accept it
        engine.submit(RunTrial(motion, SpecimenInfo(ITERATION_SPECIMEN, profile.specimen.mass_kg),
                               accept_nominal=accept_nominal, caps=profile.classroom, drive=drive,
                               accept_miss=True))
        ev = _wait_for(engine, (TrialCompleted, Refused), timeout_s, log)
        if isinstance(ev, Refused):
            log(f"iteration pass refused: {ev.reason}")
            engine.wait_idle(10.0)
            return None
        row = dict(ev.row)
        result.rows.append(row)
        return row

    it = iterate(one, motion, rig_cfg, calibration, result.session_dir, passes=profile.iterate,
                 mass_kg=profile.specimen.mass_kg, log=log)
    log(f"iteration: {it.reason}; place the specimen {profile.specimen.name or ''} for the trial")
    last = it.rows[-1] if it.rows else {}
    return dataclasses.replace(motion, drive_path=str(result.session_dir / last["drive"])) if last.get("drive") else motion


def replay_name(name: str, session_folder: str) -> str:
    """The saved replay profile's name: `name (replay of FOLDER)`, one suffix however often a
    replay is replayed (it used to double each time until the folder name was too long)."""
    base = re.sub(r"( \(replay of [^()]*\))+$", "", name)
    return f"{base} (replay of {session_folder})"


def save_replay(profile: Profile, played: list[MotionRequest], session_dir: Path) -> Path:
    """profile.toml in the session folder: replays the played motions (and drives) in order."""
    doc = profile_document(replay_name(profile.name, session_dir.name), profile.specimen,
                           played, notes=profile.notes, pause_s=profile.pause_s, base=session_dir,
                           accept_miss=profile.accept_miss)
    if profile.classroom is not None:
        doc["classroom"] = dataclasses.asdict(profile.classroom)
    out = session_dir / SAVED_PROFILE
    atomic_write_text(out, tomli_w.dumps(doc))
    return out
