"""Resuming a profile in the session that already holds some of its trials: the session's rows are
matched, in order, against the profile's plan, the completed ones are fed to the plan as if just
played (so an adaptive search picks up where it stopped), and the run goes on from the first motion
not done. A row that is not the plan's next motion means the session holds something else: the
resume is refused rather than mixing two experiments."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

from shakebot_tui.engine.api import MotionRequest
from shakebot_tui.experiments.iterate import ITERATION_SPECIMEN
from shakebot_tui.experiments.plan import ProfilePlan



class ResumeError(ValueError):
    """The session's trials are not this profile's: the message names the first that differs."""


def _close(a: Any, b: Any) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return math.isclose(float(a), float(b), rel_tol=1e-6, abs_tol=1e-12)


def same_motion(row: dict[str, Any], motion: MotionRequest) -> bool:
    """Whether a trials.csv row is a play of `motion` (its kind and defining numbers)."""
    if row.get("motion_kind") != motion.kind:
        return False
    if motion.kind == "record":
        same_file = row.get("record") == Path(str(motion.record_path)).name
        return same_file and _close(row.get("time_scale"), motion.time_scale) and (
            motion.fit or _close(row.get("scale"), motion.scale))
    return _close(row.get("pga_g"), motion.pga_g) and (motion.kind != "pulse" or _close(row.get("pgv_pga_s"), motion.pgv_pga_s))


def resume_plan(plan: ProfilePlan, rows: list[dict[str, Any]], session_dir: Path) -> list[MotionRequest]:
    """Feed the session's completed rows of this profile to `plan`; returns the motions they played
    (for the saved profile.toml), in order. Aborted rows are played again; drive iteration passes
    are skipped; a listed motion with no row (the rig refused it) is skipped again. ResumeError when
    a row is not a motion the plan has next."""
    played: list[MotionRequest] = []
    for row in rows:
        if row.get("specimen") == ITERATION_SPECIMEN:
            continue
        nxt = plan.next_motion()
        while nxt is not None and not same_motion(row, nxt) and plan.fixed_pending > 0:
            plan.skip()                                  # refused by the rig last time (no row)
            nxt = plan.next_motion()
        if nxt is None or not same_motion(row, nxt):
            want = nxt.describe() if nxt is not None else "nothing (the plan is complete)"
            raise ResumeError(f"the session's trial {row.get('trial')} ({_describe(row)}) is not the profile's next "
                              f"motion, {want}: run the profile in a new session (--new-session)")
        if row.get("outcome") != "completed":
            continue                                     # not done: it is played again
        plan.observe(nxt, str(row.get("response") or "unknown"), completed=True)
        drive = row.get("drive")
        played.append(dataclasses.replace(nxt, drive_path=str(session_dir / drive)) if drive else nxt)
    return played


def _describe(row: dict[str, Any]) -> str:
    kind = row.get("motion_kind")
    if kind == "record":
        return f"record {row.get('record')} x{row.get('scale')}"
    if kind == "pulse":
        return f"pulse PGA {row.get('pga_g')} g, PGV/PGA {row.get('pgv_pga_s')} s"
    return f"{kind} {row.get('pga_g')} g"
