"""Rocking-theory prediction: the Housner overturning boundary for single cosine pulses.

The physics is drivers.physics.rocking (the same code the simulated specimen runs - shared, not
copied). A prediction is a band: the nominal block plus geometry toleranced blocks (fatter /
slimmer by +/- geometry_tolerance on b and h) and the restitution range, the band being the
lowest and highest boundary PGA among them at each PGV/PGA.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drivers.physics.rocking import block_geometry, cosine_pulse_overturn_boundary, housner_restitution


@dataclass(frozen=True)
class PredictionBand:
    """Housner boundary PGA (g) per PGV/PGA (s): nominal and [lower, upper]; NaN = no toppling
    found up to pga_max_g."""

    pgv_pga_s: np.ndarray
    pga_g: np.ndarray
    lower_g: np.ndarray
    upper_g: np.ndarray
    half_width_m: float
    half_height_m: float
    restitution: float
    restitution_range: tuple[float, float]
    geometry_tolerance: float
    uplift_g: float

    def contains(self, pgv_pga_s, pga_g, *, slack_g: float = 0.0) -> np.ndarray:
        """True where pga_g lies within the band (+/- slack_g) at that PGV/PGA (interpolated in log k)."""
        k = np.atleast_1d(np.asarray(pgv_pga_s, dtype=float))
        a = np.atleast_1d(np.asarray(pga_g, dtype=float))
        lk = np.log(self.pgv_pga_s)
        lo = np.interp(np.log(k), lk, self.lower_g)
        hi = np.interp(np.log(k), lk, self.upper_g)
        return (a >= lo - slack_g) & (a <= hi + slack_g)


def rocking_prediction(half_width_m: float, half_height_m: float, pgv_pga_values, *,
                       restitution: float | None = None, restitution_spread: float = 0.03,
                       geometry_tolerance: float = 0.05, pga_max_g: float = 2.0,
                       scan_step_g: float = 0.02, tol_g: float = 2e-3) -> PredictionBand:
    """Housner boundary band for cosine pulses at each PGV/PGA (s).

    restitution None = Housner's e = 1 - 1.5 sin^2(alpha); the band spans e +/- restitution_spread
    (clipped to [0, 1]) and b, h each off by the relative geometry_tolerance.
    """
    if restitution is None and half_width_m > 0 and half_height_m > 0:
        e = housner_restitution(math.atan2(half_width_m, half_height_m))
        if e < 0:
            raise ValueError(f"half_width_m / half_height_m = {half_width_m / half_height_m:.3g}: a block "
                             f"this squat has no Housner restitution (1 - 1.5 sin^2 alpha = {e:.3g} < 0; "
                             f"b/h must be <= 1.41); give the restitution e in [0, 1] explicitly")
    geo = block_geometry(half_width_m, half_height_m, restitution)
    if not 0 <= geometry_tolerance < 0.5:
        raise ValueError(f"geometry_tolerance = {geometry_tolerance!r}: must be in [0, 0.5)")
    if restitution_spread < 0:
        raise ValueError(f"restitution_spread = {restitution_spread!r}: must be >= 0")
    k = np.atleast_1d(np.asarray(pgv_pga_values, dtype=float))
    if k.size == 0 or not np.all(k > 0):
        raise ValueError("pgv_pga_values must be positive seconds")
    b, h, e = geo.half_width_m, geo.half_height_m, geo.restitution
    e_lo, e_hi = max(0.0, e - restitution_spread), min(1.0, e + restitution_spread)
    t = geometry_tolerance
    variants = [(b, h, e), (b * (1 + t), h * (1 - t), e), (b * (1 - t), h * (1 + t), e),
                (b, h, e_lo), (b, h, e_hi)]
    seen = []
    curves = []
    for v in variants:
        if v in seen:
            continue
        seen.append(v)
        pts = cosine_pulse_overturn_boundary(v[0], v[1], k, v[2], pga_max_g=pga_max_g,
                                             scan_step_g=scan_step_g, tol_g=tol_g)
        curves.append([math.nan if p.pga_g is None else p.pga_g for p in pts])
    c = np.asarray(curves, dtype=float)
    with np.errstate(all="ignore"):
        lower = np.nanmin(np.where(np.isnan(c), np.inf, c), axis=0)
        upper = np.nanmax(np.where(np.isnan(c), -np.inf, c), axis=0)
    lower = np.where(np.isfinite(lower), lower, np.nan)
    upper = np.where(np.isfinite(upper), upper, np.nan)
    return PredictionBand(pgv_pga_s=k, pga_g=c[0], lower_g=lower, upper_g=upper,
                          half_width_m=b, half_height_m=h, restitution=e,
                          restitution_range=(e_lo, e_hi), geometry_tolerance=t,
                          uplift_g=geo.uplift_g)
