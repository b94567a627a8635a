"""Terminal response diagram: PGA (g, vertical) against PGV/PGA (s, horizontal) as plain text.

Pure functions: `grid_cells` maps data points to character cells, `CharGrid` collects marks, and
`response_diagram` returns the finished lines (axes, ticks, legend) for any front end to print or
wrap in rich / textual.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

TOPPLED = "x"
BALANCED = "o"
BOTH = "*"        # toppled and balanced trials in the same cell
BOUNDARY = "-"
EXTRAPOLATED = "."  # the fitted boundary where it lies beyond the PGA tested at that PGV/PGA
BAND = ":"
PREDICTION = "~"


@dataclass(frozen=True)
class Axis:
    """One axis of the diagram: data range and scale."""

    lo: float
    hi: float
    log: bool = True

    def fraction(self, v: np.ndarray) -> np.ndarray:
        """Position in [0, 1] (outside for out-of-range values; NaN for invalid)."""
        v = np.asarray(v, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            if self.log:
                return (np.log(v) - math.log(self.lo)) / (math.log(self.hi) - math.log(self.lo))
            return (v - self.lo) / (self.hi - self.lo)

    def value(self, frac: float) -> float:
        if self.log:
            return math.exp(math.log(self.lo) + frac * (math.log(self.hi) - math.log(self.lo)))
        return self.lo + frac * (self.hi - self.lo)


def axis_for(values: Sequence[float] | np.ndarray, *, log: bool = True, pad: float = 0.05) -> Axis:
    """An axis spanning the finite (positive when log) values with a little padding."""
    v = np.asarray([x for x in np.asarray(values, dtype=float).ravel()
                    if math.isfinite(x) and (x > 0 or not log)])
    if v.size == 0:
        return Axis(0.01, 1.0, log) if log else Axis(0.0, 1.0, log)
    lo, hi = float(v.min()), float(v.max())
    if log:
        llo, lhi = math.log(lo), math.log(hi)
        if lhi - llo < 1e-9:
            llo, lhi = llo - 0.5, lhi + 0.5
        span = lhi - llo
        return Axis(math.exp(llo - pad * span), math.exp(lhi + pad * span), True)
    if hi - lo < 1e-12:
        lo, hi = lo - 0.5, hi + 0.5
    span = hi - lo
    return Axis(lo - pad * span, hi + pad * span, False)


def grid_cells(x, y, x_axis: Axis, y_axis: Axis, width: int, height: int
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(col, row, inside) of each point on a width x height grid; row 0 is the TOP (highest y)."""
    eps = 1e-9
    fx = x_axis.fraction(x)
    fy = y_axis.fraction(y)
    # points exactly on an edge (to rounding) belong to the edge cells
    fx = np.where((fx > -eps) & (fx < 1.0 + eps), np.clip(fx, 0.0, 1.0 - eps), fx)
    fy = np.where((fy > -eps) & (fy < 1.0 + eps), np.clip(fy, eps, 1.0), fy)
    col = np.floor(fx * width)
    row = np.floor((1.0 - fy) * height)
    inside = np.isfinite(col) & np.isfinite(row) & (col >= 0) & (col < width) & (row >= 0) & (row < height)
    col = np.where(inside, col, -1).astype(int)
    row = np.where(inside, row, -1).astype(int)
    return col, row, inside


class CharGrid:
    """A width x height canvas of characters; later marks overwrite earlier ones unless `merge`."""

    def __init__(self, width: int, height: int, x_axis: Axis, y_axis: Axis, fill: str = " "):
        if width < 2 or height < 2:
            raise ValueError(f"diagram size {width}x{height}: needs at least 2x2 cells")
        self.width, self.height = width, height
        self.x_axis, self.y_axis = x_axis, y_axis
        self.cells = [[fill] * width for _ in range(height)]
        self.fill = fill

    def points(self, x, y, char: str, *, merge: dict[str, str] | None = None) -> int:
        """Mark points; `merge` maps an existing char to the one to write instead (e.g. o -> *).
        Returns how many fell inside."""
        col, row, inside = grid_cells(x, y, self.x_axis, self.y_axis, self.width, self.height)
        for c, r in zip(col[inside].tolist(), row[inside].tolist()):
            old = self.cells[r][c]
            self.cells[r][c] = merge.get(old, char) if merge else char
        return int(inside.sum())

    def curve(self, x, y, char: str, *, only_empty: bool = False) -> None:
        """Draw y(x) through every column it spans (interpolated in the axes' scales)."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        ok = np.isfinite(x) & np.isfinite(y) & ((x > 0) | (not self.x_axis.log)) & \
            ((y > 0) | (not self.y_axis.log))
        x, y = x[ok], y[ok]
        if x.size < 2:
            if x.size == 1:
                self.points(x, y, char)
            return
        order = np.argsort(x)
        fx = self.x_axis.fraction(x[order])
        fy = self.y_axis.fraction(y[order])
        cols = (np.arange(self.width) + 0.5) / self.width
        keep = (cols >= fx[0]) & (cols <= fx[-1])
        fyc = np.interp(cols[keep], fx, fy)
        for c, f in zip(np.flatnonzero(keep).tolist(), fyc.tolist()):
            r = int(math.floor((1.0 - f) * self.height))
            if 0 <= r < self.height and (not only_empty or self.cells[r][c] == self.fill):
                self.cells[r][c] = char

    def lines(self) -> list[str]:
        return ["".join(r) for r in self.cells]


def _tick(v: float) -> str:
    if v == 0:
        return "0"
    if abs(v) >= 100 or abs(v) < 0.01:
        return f"{v:.1e}"
    return f"{v:.3g}"


def _diagram_axes(k: np.ndarray, a: np.ndarray, extras: tuple[tuple | None, ...], log_x: bool,
                  log_y: bool) -> tuple[Axis, Axis]:
    """Axes spanning the trials (k s, a g) and every extra curve (x first, then its y columns)."""
    xs = [k]
    ys = [a]
    for extra in extras:
        if extra is not None:
            xs.append(np.asarray(extra[0], dtype=float))
            for c in extra[1:]:
                ys.append(np.asarray(c, dtype=float))
    return (axis_for(np.concatenate(xs) if xs else [], log=log_x),
            axis_for(np.concatenate(ys) if ys else [], log=log_y))


def _framed(body: list[str], y_axis: Axis, x_axis: Axis, width: int, height: int,
            label_w: int = 8) -> list[str]:
    """The plot lines framed, with three y tick labels (top, middle, bottom) on the left and three
    x tick labels (left, middle, right) under it."""
    out = [f"{'PGA g':>{label_w}}"]
    for i, line in enumerate(body):
        if i in (0, height // 2, height - 1):
            frac = 1.0 - (i + 0.5) / height
            lab = _tick(y_axis.value(frac))
        else:
            lab = ""
        out.append(f"{lab:>{label_w}} |{line}|")
    out.append(" " * label_w + " +" + "-" * width + "+")
    # x ticks under the left edge, the middle and the right edge of the plot
    row = [" "] * (width + 12)
    for frac in (0.0, 0.5, 1.0):
        text = _tick(x_axis.value(min(max(frac, 0.5 / width), 1 - 0.5 / width)))
        pos = int(round(frac * (width - 1)))
        start = max(0, min(len(row) - len(text), pos - len(text) // 2 + 2))
        row[start:start + len(text)] = list(text)
    out.append(" " * label_w + "".join(row).rstrip() + "   PGV/PGA s")
    return out


def _legend(boundary: bool, band: bool, prediction: bool, label_w: int = 8,
            extrapolated: bool = False, band_label: str = "confidence band") -> str:
    """The legend line: the trial marks, then the curves that are drawn."""
    legend = f"{' ' * label_w}  {TOPPLED} toppled  {BALANCED} balanced  {BOTH} both"
    if boundary:
        legend += f"  {BOUNDARY} fitted boundary"
    if extrapolated:
        legend += f"  {EXTRAPOLATED} extrapolated"
    if band:
        legend += f"  {BAND} {band_label}"
    if prediction:
        legend += f"  {PREDICTION} rocking theory"
    return legend


def _draw_boundary(g: CharGrid, boundary: tuple, supported: Sequence[bool] | None) -> None:
    """The boundary: '-' between consecutive supported points, '.' elsewhere."""
    k = np.asarray(boundary[0], dtype=float)
    a = np.asarray(boundary[1], dtype=float)
    if supported is None or all(supported):
        g.curve(k, a, BOUNDARY)
        return
    g.curve(k, a, EXTRAPOLATED)
    ok = list(supported)
    for j in range(len(ok) - 1):
        if ok[j] and ok[j + 1]:
            g.curve(k[j:j + 2], a[j:j + 2], BOUNDARY)
    for j in range(len(ok)):
        if ok[j] and not (j > 0 and ok[j - 1]) and not (j + 1 < len(ok) and ok[j + 1]):
            g.points(k[j:j + 1], a[j:j + 1], BOUNDARY)


def response_diagram(pga_g, pgv_pga_s, toppled, *, boundary: tuple | None = None,
                     band: tuple | None = None, prediction: tuple | None = None,
                     width: int = 60, height: int = 18, log_x: bool = True, log_y: bool = True,
                     title: str = "", supported: Sequence[bool] | None = None,
                     clip_to_data: bool = False, band_label: str = "confidence band") -> list[str]:
    """The response diagram as text lines.

    boundary = (pgv_pga_s, pga_g) curve; supported = per boundary point, False where it lies beyond
    the PGA tested there (the curve is '.' except between two supported points); band = (pgv_pga_s, lower_g, upper_g); prediction = a
    rocking-theory curve (pgv_pga_s, pga_g) or band (pgv_pga_s, lower_g, upper_g). Toppled trials
    are 'x', balanced 'o', a cell holding both '*'. clip_to_data: the axes span the trials only
    (curves are cut at the edges) instead of stretching to every curve.
    """
    a = np.asarray(pga_g, dtype=float)
    k = np.asarray(pgv_pga_s, dtype=float)
    y = np.asarray(toppled, dtype=bool)
    extras = () if clip_to_data else (boundary, band, prediction)
    x_axis, y_axis = _diagram_axes(k, a, extras, log_x, log_y)
    g = CharGrid(width, height, x_axis, y_axis)
    if band is not None:
        g.curve(band[0], band[1], BAND)
        g.curve(band[0], band[2], BAND)
    if prediction is not None:
        for c in prediction[1:]:
            g.curve(prediction[0], c, PREDICTION)
    if boundary is not None:
        _draw_boundary(g, boundary, supported)
    g.points(k[~y], a[~y], BALANCED)
    g.points(k[y], a[y], TOPPLED, merge={BALANCED: BOTH, BOTH: BOTH})
    out = [title] if title else []
    out += _framed(g.lines(), y_axis, x_axis, width, height)
    out.append(_legend(boundary is not None, band is not None, prediction is not None,
                       extrapolated=supported is not None and not all(supported),
                       band_label=band_label))
    return out
