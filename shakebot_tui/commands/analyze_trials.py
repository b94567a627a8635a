"""`analyze --per-trial`: rocking theory under each trial's measured bed acceleration (the
trial-NNNN.csv accelerometer column through the same 25 Hz zero-phase low-pass as the run-quality
figures), against what the specimen did."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from shakebot_tui.analysis.trial_theory import trial_theory
from shakebot_tui.perception.accel import lowpass

LOWPASS_HZ = 25.0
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
    ok = np.isfinite(t) & np.isfinite(a)
    if ok.sum() < 32:
        return None
    t, a = t[ok], a[ok]
    rate = (t.size - 1) / float(t[-1] - t[0])
    return t - t[0], lowpass(a, rate, min(LOWPASS_HZ, 0.4 * rate))


def per_trial(folder: Path, rows: list[dict], b: float, h: float, e: float | None) -> dict:
    """Per completed, answered trial with a time series: the theory's outcome, its minimum
    toppling scale and whether the specimen agreed; with the agreement over all of them."""
    out = []
    for r in rows:
        resp = (r.get("response") or "").strip().lower()
        if (r.get("outcome") or "") != "completed" or resp not in ("toppled", "balanced") \
                or not (r.get("timeseries") or "").strip():
            continue
        motion = measured_motion(folder / r["timeseries"].strip())
        if motion is None:
            continue
        th = trial_theory(*motion, b, h, e)
        out.append({"trial": int(r["trial"]), "response": resp,
                    "theory": "toppled" if th.toppled else "balanced",
                    "min_topple_scale": th.min_scale,
                    "agrees": (resp == "toppled") == th.toppled})
    agree = [bool(x["agrees"]) for x in out]
    return {"trials": out, "n": len(out),
            "agreement": float(np.mean(agree)) if agree else math.nan}
