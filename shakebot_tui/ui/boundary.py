"""Trial rows -> response-diagram points, and the fitted overturning boundary (analysis package)."""

from __future__ import annotations

import math
from typing import Iterable, Sequence

from shakebot_tui.analysis import boundary as ab
from shakebot_tui.ui.widgets.diagram import DiagramPoint

MIN_POINTS_FOR_FIT = 4


def _finite_pos(v: object) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v) and v > 0


def diagram_terms(rows: Iterable[dict]) -> str:
    """'achieved' when every completed pulse trial has the bed's measured PGA and PGV/PGA (as
    `analyze` fits by default), else 'requested'."""
    done = [r for r in rows if r.get("outcome", "completed") == "completed" and r.get("motion_kind", "pulse") == "pulse"]
    ok = done and all(_finite_pos(r.get("achieved_pga_g")) and _finite_pos(r.get("achieved_pgv_pga_s")) for r in done)
    return "achieved" if ok else "requested"


def diagram_points(rows: Iterable[dict], terms: str | None = None) -> list[DiagramPoint]:
    """Completed pulse trials as points (records have no single PGV/PGA and are left out), in
    `terms` (default diagram_terms(rows))."""
    rows = list(rows)
    terms = terms or diagram_terms(rows)
    cols = ("achieved_pga_g", "achieved_pgv_pga_s") if terms == "achieved" else ("pga_g", "pgv_pga_s")
    out = []
    for r in rows:
        if r.get("outcome", "completed") != "completed":
            continue
        if terms == "achieved" and r.get("motion_kind", "pulse") != "pulse":
            continue
        pga, kappa = r.get(cols[0]), r.get(cols[1])
        if not isinstance(pga, (int, float)) or not isinstance(kappa, (int, float)):
            continue
        if not (math.isfinite(pga) and math.isfinite(kappa)):
            continue
        theory = str(r.get("theory_outcome") or "")
        out.append(DiagramPoint(float(kappa), float(pga), str(r.get("response") or ""),
                                theory if theory in ("toppled", "balanced") else ""))
    return out


def fit_boundary(points: Sequence[DiagramPoint]) -> tuple[list[float], list[float]] | None:
    """(PGV/PGA s, PGA g) points of the fitted boundary, or None until there are enough answered
    points with both outcomes."""
    answered = [p for p in points if p.response in ("toppled", "balanced")]
    if len(answered) < MIN_POINTS_FOR_FIT or len({p.response for p in answered}) < 2:
        return None
    kappa = [p.pgv_pga_s for p in answered]
    try:
        fit = ab.fit_boundary([p.pga_g for p in answered], kappa,
                              [1 if p.response == "toppled" else 0 for p in answered],
                              curvature=len(set(kappa)) >= 3)
        lo, hi = min(kappa), max(kappa)
        if hi - lo < 1e-9:
            lo, hi = lo * 0.85, hi * 1.15
        xs = [lo + (hi - lo) * i / 40 for i in range(41)]
        ys = [float(v) for v in fit.boundary_pga(xs)]
    except Exception:  # noqa: BLE001 - a fit that fails is simply not drawn
        return None
    pairs = [(x, y) for x, y in zip(xs, ys) if math.isfinite(y) and y > 0]
    if not pairs:
        return None
    return [p[0] for p in pairs], [p[1] for p in pairs]


def fit_accuracy(points: Sequence[DiagramPoint], line: tuple[list[float], list[float]] | None) -> tuple[int, int]:
    """(right, answered): answered trials on the side of a boundary line (PGV/PGA s, PGA g)
    that their answer says (toppled at or above it, balanced below), the line interpolated in
    log PGV/PGA and held flat beyond its ends."""
    answered = [p for p in points if p.response in ("toppled", "balanced")]
    if line is None or not line[0] or not answered:
        return 0, len(answered)
    import numpy as np

    lk = np.log(np.asarray(line[0], float))
    right = 0
    for p in answered:
        edge = float(np.interp(math.log(p.pgv_pga_s), lk, np.asarray(line[1], float)))
        right += (p.pga_g >= edge) == (p.response == "toppled")
    return right, len(answered)


def theory_line(b: float, h: float, points: Sequence[DiagramPoint], *, n: int = 12,
                pga_max_g: float = 1.5, k_range: tuple[float, float] | None = None
                ) -> tuple[list[float], list[float]] | None:
    """Housner's cosine-pulse overturning boundary for the block (b, h m) across the trials'
    PGV/PGA range, or k_range (s) (log-spaced, n points; ~0.5 s of physics: run it off the UI
    thread). pga_max_g: the scan's top (the bed tops out at 1.2 g)."""
    from drivers.physics.rocking import cosine_pulse_overturn_boundary

    ks = [p.pgv_pga_s for p in points if p.pgv_pga_s > 0] or [0.024, 0.33]
    lo, hi = k_range if k_range is not None else (min(ks) / 1.2, max(ks) * 1.2)
    grid = [lo * (hi / lo) ** (i / (n - 1)) for i in range(n)]
    pts = [(q.pgv_pga_s, q.pga_g) for q in cosine_pulse_overturn_boundary(b, h, grid, pga_max_g=pga_max_g)
           if q.pga_g is not None]
    return ([k for k, _ in pts], [a for _, a in pts]) if pts else None


def theory_agreement(b: float, h: float, points: Sequence[DiagramPoint]) -> tuple[int, int, int]:
    """(agree, answered, measured): answered trials whose outcome theory shares, and how many of
    those were judged under their measured bed motion. A point's stored theory (its row's
    theory_outcome, which the engine integrated under the motion the bed made) is used when it
    has one; otherwise Housner's block under the point's cosine pulse (integrated per trial, so
    safe islands count; ~40 ms a trial)."""
    from drivers.physics.rocking import topples_cosine

    answered = [p for p in points if p.response in ("toppled", "balanced")]
    agree = measured = 0
    for p in answered:
        if p.theory:
            predicted, measured = p.theory == "toppled", measured + 1
        else:
            predicted = topples_cosine(p.pga_g, p.pgv_pga_s, b, h)
        agree += predicted == (p.response == "toppled")
    return agree, len(answered), measured


def theory_basis(measured: int, answered: int) -> str:
    """' (...)': what theory_agreement judged the answered trials under, for the results line."""
    if answered <= 0:
        return ""
    if measured >= answered:
        return " (under the measured bed motion)"
    if measured == 0:
        return " (under each trial's cosine pulse)"
    return f" ({measured} under the measured bed motion, {answered - measured} under their cosine pulse)"


def fragility_lines(points: Sequence[DiagramPoint], *, level: float = 0.9) -> list[str]:
    """Per PGV/PGA line with enough answered trials (analysis.fragility, 4 or more): the lognormal
    fragility's median PGA with its `level` interval and beta, in words, one line each."""
    from shakebot_tui.analysis.fragility import line_fragilities

    answered = [p for p in points if p.response in ("toppled", "balanced")]
    if not answered:
        return []
    out = []
    for f in line_fragilities([p.pga_g for p in answered], [p.pgv_pga_s for p in answered],
                              [p.response == "toppled" for p in answered], level=level):
        head = f"PGV/PGA {f.pgv_pga_s:.3g} s ({f.n} trials): "
        if f.median_g is None:
            out.append(head + f"no median yet ({f.note})")
            continue
        ci = (f" [{f.median_lo_g:.3f}, {f.median_hi_g:.3f}]"
              if f.median_lo_g is not None and f.median_hi_g is not None else "")
        beta = f", beta {f.beta:.2f}" if f.beta is not None else " (outcomes separate: no beta)"
        out.append(head + f"median {f.median_g:.3f} g{ci}{beta}")
    return out
