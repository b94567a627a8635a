"""`analyze --per-trial`: rocking theory under each trial's measured bed acceleration, against
what the specimen did. The engine stores it in each row (theory_outcome, theory_min_scale) when
the block was known; a row without it (an older session, another block) is recomputed from its
trial-NNNN.csv accelerometer column through the same engine.theory.theory_motion."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from shakebot_tui.analysis.trial_theory import TrialTheory, trial_theory
from shakebot_tui.engine.theory import theory_motion

ACCEL_COLUMN = "accel_mps2"


def measured_motion(path: Path) -> tuple[np.ndarray, np.ndarray] | None:
    """(t s, low-passed bed acceleration m/s^2) of a trial's time series; None without samples."""
    try:
        with open(path, newline="") as fh:
            rows = list(csv.DictReader(fh))
    except OSError:
        return None
    t = np.array([float(r.get("t_s") or "nan") for r in rows])
    a = np.array([float(r.get(ACCEL_COLUMN) or "nan") for r in rows])
    return theory_motion(t, a)


def _cell(r: dict, key: str) -> str:
    return str(r.get(key) or "").strip()


def stored_theory(r: dict, b: float, h: float, e: float | None) -> TrialTheory | None:
    """The row's own theory when the engine computed it for this block (b, h, e), else None."""
    outcome = _cell(r, "theory_outcome")
    if outcome not in ("toppled", "balanced"):
        return None
    try:
        same = math.isclose(float(_cell(r, "half_width_m")), b) and math.isclose(float(_cell(r, "half_height_m")), h)
        e_row = float(_cell(r, "restitution")) if _cell(r, "restitution") else None
        scale = float(_cell(r, "theory_min_scale")) if _cell(r, "theory_min_scale") else None
    except ValueError:
        return None
    if not same or (e_row is None) != (e is None) or (e is not None and not math.isclose(e_row or 0.0, e)):
        return None
    return TrialTheory(outcome == "toppled", scale)


def _theory_of(folder: Path, r: dict, b: float, h: float, e: float | None) -> tuple[TrialTheory, str] | None:
    """(theory, where it came from: 'row' | 'timeseries') or None when neither has it."""
    th = stored_theory(r, b, h, e)
    if th is not None:
        return th, "row"
    if not _cell(r, "timeseries"):
        return None
    motion = measured_motion(folder / _cell(r, "timeseries"))
    return None if motion is None else (trial_theory(*motion, b, h, e), "timeseries")


def per_trial(folder: Path, rows: list[dict], b: float, h: float, e: float | None) -> dict:
    """Per completed, answered trial with a theory (stored or from its time series): the theory's
    outcome, its minimum toppling scale and whether the specimen agreed; with the agreement over
    all of them."""
    out = []
    for r in rows:
        resp = _cell(r, "response").lower()
        if _cell(r, "outcome") != "completed" or resp not in ("toppled", "balanced"):
            continue
        found = _theory_of(folder, r, b, h, e)
        if found is None:
            continue
        th, source = found
        out.append({"trial": int(r["trial"]), "response": resp,
                    "theory": "toppled" if th.toppled else "balanced",
                    "min_topple_scale": th.min_scale, "source": source,
                    "agrees": (resp == "toppled") == th.toppled})
    agree = [bool(x["agrees"]) for x in out]
    return {"trials": out, "n": len(out),
            "agreement": float(np.mean(agree)) if agree else math.nan}
