"""One specimen's entry of `shakebot analyze`: the fit, held-out scores, the bootstrap bands and
where the boundary is extrapolated, as a JSON-ready dict (keys starting with _ are not printed)."""

from __future__ import annotations

import argparse
import math
from typing import Any

import numpy as np

from shakebot_tui.analysis.bootstrap import BoundaryBand, bootstrap_band
from shakebot_tui.analysis.boundary import BoundaryFit, fit_boundary, log_grid
from shakebot_tui.analysis.fragility import CONTOUR_LEVELS, line_fragilities, probability_contours
from shakebot_tui.analysis.outcomes import Outcomes
from shakebot_tui.analysis.scores import HeldOutScores, cross_validate
from shakebot_tui.analysis.support import supported_range

GRID_POINTS = 12


def f_or_none(v: Any) -> float | None:
    """A finite float, else None (JSON null)."""
    v = float(v)
    return v if math.isfinite(v) else None


def has_groups(s: Outcomes) -> bool:
    """True when the trials come in groups (some group holds two or more trials)."""
    return s.groups is not None and 2 <= s.n_groups < s.n


def _scores_dict(sc: HeldOutScores) -> dict:
    return {"folds": sc.n_folds, "accuracy": sc.accuracy, "log_loss": sc.log_loss,
            "brier": sc.brier, "base_log_loss": sc.base_log_loss, "base_brier": sc.base_brier}


def _scores(s: Outcomes, args: argparse.Namespace, curv: bool, entry: dict) -> None:
    """k-fold and / or leave-one-group-out scores (by --cv) into the entry."""
    cv = getattr(args, "cv", "both")
    folds = min(args.folds, s.n_toppled, s.n - s.n_toppled)
    entry["folds"] = folds
    entry["scores"] = {}
    if cv in ("kfold", "both") and folds >= 2:
        entry["scores"]["kfold"] = _scores_dict(cross_validate(
            s.pga_g, s.pgv_pga_s, s.toppled, scheme="kfold", folds=folds, seed=args.seed, curvature=curv))
    if cv in ("group", "both") and has_groups(s):
        sc = cross_validate(s.pga_g, s.pgv_pga_s, s.toppled, scheme="group", groups=s.groups,
                            curvature=curv)
        entry["scores"]["group"] = _scores_dict(sc) | {"column": s.group_column}
    first = entry["scores"].get("kfold") or entry["scores"].get("group")
    entry["accuracy"] = first["accuracy"] if first else None


def _band_meta(band: BoundaryBand, s: Outcomes, n_asked: int) -> dict:
    return {"level": band.level, "pointwise": True, "simultaneous": True, "resample": band.resample,
            "group_column": s.group_column if band.resample == "group" else None,
            "n_groups": band.n_groups, "n_boot": band.n_boot, "n_boot_asked": n_asked}


def _boundary_points(s: Outcomes, fit: BoundaryFit, grid: np.ndarray, band: BoundaryBand | None) -> list[dict]:
    """Boundary points: PGV/PGA s, PGA g, the bands g, the PGA range tested there and whether the
    boundary is extrapolated beyond it (None where not finite)."""
    pga = fit.boundary_pga(grid)
    nan = np.full(grid.shape, np.nan)
    lo, hi = (band.lower_g, band.upper_g) if band is not None else (nan, nan)
    s_lo = band.simultaneous_lower_g if band is not None and band.simultaneous_lower_g is not None else nan
    s_hi = band.simultaneous_upper_g if band is not None and band.simultaneous_upper_g is not None else nan
    tested = supported_range(s.pga_g, s.pgv_pga_s, grid)
    extra = tested.extrapolated(pga)
    return [{"pgv_pga_s": float(grid[j]), "pga_g": f_or_none(pga[j]), "lower_g": f_or_none(lo[j]),
             "upper_g": f_or_none(hi[j]), "simultaneous_lower_g": f_or_none(s_lo[j]),
             "simultaneous_upper_g": f_or_none(s_hi[j]),
             "tested_pga_min_g": float(tested.pga_min_g[j]), "tested_pga_max_g": float(tested.pga_max_g[j]),
             "extrapolated": bool(extra[j])} for j in range(grid.size)]


def fragility_entry(s: Outcomes, fit: BoundaryFit, grid: np.ndarray, level: float) -> dict:
    """P(topple) contours of the fit (10/50/90 %) on the grid, and per PGV/PGA line a lognormal
    fragility (median, beta, `level` intervals) from that line's own outcomes."""
    contours = probability_contours(fit, grid, CONTOUR_LEVELS)
    lines = line_fragilities(s.pga_g, s.pgv_pga_s, s.toppled, level=level)
    return {"level": level,
            "contours": [{"p": p, "pgv_pga_s": [float(x) for x in grid],
                          "pga_g": [f_or_none(v) for v in a]} for p, a in contours.items()],
            "lines": [{"pgv_pga_s": f.pgv_pga_s, "pgv_pga_min_s": f.pgv_pga_range[0],
                       "pgv_pga_max_s": f.pgv_pga_range[1], "n": f.n, "n_toppled": f.n_toppled,
                       "median_g": f.median_g, "median_lo_g": f.median_lo_g, "median_hi_g": f.median_hi_g,
                       "beta": f.beta, "beta_lo": f.beta_lo, "beta_hi": f.beta_hi, "note": f.note}
                      for f in lines]}


def fit_specimen(s: Outcomes, args: argparse.Namespace) -> dict:
    """One specimen's entry: the boundary fit, its held-out scores, coefficients and the boundary
    with its bootstrap bands and support (or a note saying why there is none)."""
    entry: dict = {"name": s.name, "n": s.n, "n_toppled": s.n_toppled, "dropped": s.dropped,
                   "accuracy": None, "train_accuracy": None, "folds": args.folds, "scores": {},
                   "groups": ({"column": s.group_column, "n": s.n_groups} if has_groups(s) else None),
                   "boundary": [], "coef": None, "note": "", "_data": s}
    if s.n < 4 or s.n_toppled == 0 or s.n_toppled == s.n:
        entry["note"] = ("cannot fit a boundary: needs both toppled and balanced outcomes "
                         f"({s.n_toppled} toppled of {s.n})")
        return entry
    curv = not args.no_curvature and len(np.unique(np.round(s.pgv_pga_s, 9))) >= 3
    fit = fit_boundary(s.pga_g, s.pgv_pga_s, s.toppled, curvature=curv)
    _scores(s, args, curv, entry)
    entry["train_accuracy"] = fit.train_accuracy
    names = ["intercept", "ln_pga", "ln_pgv_pga"] + (["ln_pgv_pga_sq"] if curv else [])
    entry["coef"] = dict(zip(names, [float(c) for c in fit.coef]))
    if not fit.increasing:
        entry["note"] = "the fit does not topple more with PGA: no boundary"
        return entry
    lo_k, hi_k = fit.pgv_pga_range
    grid = log_grid(lo_k, hi_k, GRID_POINTS) if hi_k > lo_k else np.array([lo_k])
    band = None
    if args.bootstrap > 0:
        band = bootstrap_band(s.pga_g, s.pgv_pga_s, s.toppled, grid, n_boot=args.bootstrap,
                              level=getattr(args, "level", 0.9), seed=args.seed, curvature=curv,
                              groups=s.groups if has_groups(s) else None)
        entry["band"] = _band_meta(band, s, args.bootstrap)
        entry["band_level"] = band.level
    entry["boundary"] = _boundary_points(s, fit, grid, band)
    entry["fragility"] = fragility_entry(s, fit, grid, getattr(args, "level", 0.9))
    entry["extrapolated_pgv_pga_s"] = [p["pgv_pga_s"] for p in entry["boundary"] if p["extrapolated"]]
    entry["_fit"] = fit
    return entry
