"""Rocking theory for the trial just played: the Housner block (analysis.trial_theory, the physics
the simulated specimen runs) under the bed acceleration the trial's accelerometer measured, into
the row's theory_outcome / theory_min_scale / theory_note. `analyze --per-trial` reads a stored
time series through the same theory_motion, so both judge the same signal."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from shakebot_tui.analysis.trial_theory import MAX_EVALS, SCALES, trial_theory
from shakebot_tui.engine.results import exc_text
from shakebot_tui.perception.accel import lowpass
from shakebot_tui.perception.resample import samples_at

if TYPE_CHECKING:
    from shakebot_tui.engine.sensors import Recorder
    from shakebot_tui.engine.trial import TrialPlan

LOWPASS_HZ = 25.0      # the run-quality figures' low-pass
GRID_DT = 0.005        # s, the trial-NNNN.csv grid
LEAD_S = 0.25          # s of rest kept before the motion
MAX_SECONDS = 240.0    # longest measured motion integrated (s); longer records are not judged
MOTION_BUDGET_S = 2400.0   # s of motion integrated per trial at most (integrations x duration)
MIN_SAMPLES = 32


def theory_motion(t: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(t s from 0, bed acceleration m/s^2 through the 25 Hz zero-phase low-pass) of samples on a
    regular grid (NaN samples dropped); None with fewer than MIN_SAMPLES."""
    t = np.asarray(t, dtype=float)
    a = np.asarray(a, dtype=float)
    ok = np.isfinite(t) & np.isfinite(a)
    if ok.sum() < MIN_SAMPLES:
        return None
    t, a = t[ok], a[ok]
    rate = (t.size - 1) / float(t[-1] - t[0])
    return t - t[0], lowpass(a, rate, min(LOWPASS_HZ, 0.4 * rate))


def measured_bed_motion(rec: Recorder, plan: TrialPlan, t0: float,
                        settle_s: float) -> tuple[np.ndarray, np.ndarray] | None:
    """The accelerometer's bed acceleration from LEAD_S before the motion (t0, rig clock s) to the
    end of the settle, on the GRID_DT grid (see theory_motion); None without enough samples."""
    ta, ax, _, _ = rec.arrays()
    end = t0 + float(plan.desired.t[-1]) + settle_s
    grid = np.arange(t0 - LEAD_S, end + 1e-12, GRID_DT)
    return theory_motion(grid, samples_at(grid, ta, ax))


def theory_into_row(row: dict[str, Any], rec: Recorder, plan: TrialPlan, t0: float | None, *,
                    settle_s: float) -> None:
    """theory_outcome / theory_min_scale / theory_note of a completed trial whose row gives the
    block (half_width_m, half_height_m, restitution); nothing for a trial without b and h. A failure
    leaves the outcome cells empty and says why in theory_note; it never raises. (Any: row cells.)"""
    b, h, e = row.get("half_width_m"), row.get("half_height_m"), row.get("restitution")
    if not b or not h:
        return
    if row.get("outcome") != "completed" or t0 is None:
        row["theory_note"] = "not computed: the motion did not complete"
        return
    try:
        motion = measured_bed_motion(rec, plan, t0, settle_s)
        if motion is None:
            row["theory_note"] = f"not computed: fewer than {MIN_SAMPLES} accelerometer samples"
            return
        if motion[0][-1] > MAX_SECONDS:
            row["theory_note"] = f"not computed: the motion is longer than {MAX_SECONDS:g} s"
            return
        evals = min(MAX_EVALS, int(MOTION_BUDGET_S / max(float(motion[0][-1]), 1.0)))
        th = trial_theory(*motion, float(b), float(h), None if e is None else float(e), max_evals=evals)
    except Exception as exc:  # noqa: BLE001 - the row is written whatever the theory does
        row["theory_note"] = f"not computed: {exc_text(exc)}"
        return
    row["theory_outcome"] = "toppled" if th.toppled else "balanced"
    row["theory_min_scale"] = th.min_scale
    if th.min_scale is None:
        row["theory_note"] = f"no toppling up to x{SCALES[-1]:g} of the measured motion"
