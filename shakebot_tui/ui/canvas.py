"""A tiny character-cell plotting canvas (braille sub-pixels for lines, whole cells for markers).

numpy + rich.Text so widgets and tests can render plots without a running app.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np
from rich.text import Text

# Braille dot bit for sub-pixel (row 0..3, col 0..1) inside one cell.
_BRAILLE_BITS = np.array(((0x01, 0x08), (0x02, 0x10), (0x04, 0x20), (0x40, 0x80)), dtype=np.uint8)
# The glyph of a cell's dot bits (no dot: a space).
_GLYPHS = np.array([" "] + [chr(0x2800 + b) for b in range(1, 256)], dtype=object)


@dataclass(frozen=True)
class Axis:
    """A data range mapped onto a pixel range; `log` maps log10 of the value."""

    lo: float
    hi: float
    log: bool = False

    def fraction(self, v: float) -> float:
        """Where v falls along the axis: 0 at lo, 1 at hi (NaN where it has no place)."""
        return float(self.fractions(np.array([v], dtype=float))[0])

    def fractions(self, v: np.ndarray) -> np.ndarray:
        """fraction() of every value (NaN for a non-finite one, or one a log axis cannot place;
        0.5 for all others on a zero-length axis)."""
        v = np.asarray(v, dtype=float)
        if self.log:
            if self.lo <= 0:
                return np.full(v.shape, np.nan)
            lo, hi = math.log10(self.lo), math.log10(self.hi)
            with np.errstate(divide="ignore", invalid="ignore"):
                v = np.where(v > 0, np.log10(np.where(v > 0, v, 1.0)), np.nan)
        else:
            lo, hi = self.lo, self.hi
        if hi == lo:
            return np.where(np.isfinite(v), 0.5, np.nan)
        return (v - lo) / (hi - lo)


def nice_range(values: Iterable[float], *, pad: float = 0.05, log: bool = False,
               default: tuple[float, float] = (0.0, 1.0)) -> tuple[float, float]:
    """Min/max of the finite values with a little padding (multiplicative when log)."""
    vals = [v for v in values if math.isfinite(v) and (v > 0 or not log)]
    if not vals:
        return default
    lo, hi = min(vals), max(vals)
    if log:
        if hi <= lo:
            return lo / 1.5, hi * 1.5
        f = (hi / lo) ** pad
        return lo / f, hi * f
    if hi <= lo:
        span = abs(hi) or 1.0
        return lo - 0.5 * span, hi + 0.5 * span
    d = (hi - lo) * pad
    return lo - d, hi + d


class Canvas:
    """width x height cells; plot() draws polylines in braille, mark() puts a glyph in a cell.

    Dots and styles are numpy arrays and whole polylines are drawn at once: a 200 x 45 plot of a
    4000-point trace costs milliseconds, not the tens a cell-by-cell loop took on every redraw."""

    def __init__(self, width: int, height: int, x: Axis, y: Axis) -> None:
        self.width = max(1, width)
        self.height = max(1, height)
        self.x = x
        self.y = y
        self._bits = np.zeros((self.height, self.width), dtype=np.uint8)
        self._style = np.zeros((self.height, self.width), dtype=np.int32)   # index into _names
        self._names: list[str] = [""]
        self._marks: dict[tuple[int, int], tuple[str, str]] = {}

    # pixel coordinates: px in [0, 2W), py in [0, 4H) with py = 0 at the top
    def _pixel(self, xv: float, yv: float) -> tuple[int, int] | None:
        px, py, ok = self._pixels(np.array([xv], dtype=float), np.array([yv], dtype=float))
        return (int(px[0]), int(py[0])) if ok[0] else None

    def _pixels(self, xs: np.ndarray, ys: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pixel columns and rows of the points, and which of them fall inside the axes."""
        fx, fy = self.x.fractions(xs), self.y.fractions(ys)
        with np.errstate(invalid="ignore"):
            ok = (np.isfinite(fx) & np.isfinite(fy) & (fx >= -1e-9) & (fx <= 1 + 1e-9)
                  & (fy >= -1e-9) & (fy <= 1 + 1e-9))
        fx, fy = np.where(ok, fx, 0.0), np.where(ok, fy, 0.0)
        px = np.clip(np.rint(fx * (2 * self.width - 1)), 0, 2 * self.width - 1).astype(np.int64)
        py = np.clip(np.rint((1 - fy) * (4 * self.height - 1)), 0, 4 * self.height - 1).astype(np.int64)
        return px, py, ok

    def _style_index(self, style: str) -> int:
        if style not in self._names:
            self._names.append(style)
        return self._names.index(style)

    def _set(self, px: np.ndarray, py: np.ndarray, style: str) -> None:
        cx, cy = px // 2, py // 4
        np.bitwise_or.at(self._bits, (cy, cx), _BRAILLE_BITS[py % 4, px % 2])
        self._style[cy, cx] = self._style_index(style)

    def plot(self, xs: Iterable[float], ys: Iterable[float], style: str = "") -> None:
        """Draw the polyline through the points (points outside the axes break it)."""
        px, py, ok = self._pixels(np.fromiter(xs, dtype=float), np.fromiter(ys, dtype=float))
        self._set(px[ok], py[ok], style)
        seg = np.flatnonzero(ok[:-1] & ok[1:])   # segments i -> i + 1 with both ends inside
        if seg.size == 0:
            return
        x0, y0 = px[seg], py[seg]
        dx, dy = px[seg + 1] - x0, py[seg + 1] - y0
        n = np.maximum(np.maximum(np.abs(dx), np.abs(dy)), 1)
        owner = np.repeat(np.arange(seg.size), n + 1)
        i = np.arange(owner.size) - np.repeat(np.cumsum(n + 1) - (n + 1), n + 1)
        lx = np.rint(x0[owner] + dx[owner] * i / n[owner]).astype(np.int64)
        ly = np.rint(y0[owner] + dy[owner] * i / n[owner]).astype(np.int64)
        self._set(lx, ly, style)

    def points(self, xs: Iterable[float], ys: Iterable[float], style: str = "") -> None:
        """Draw each point alone (no joining line): a sampled measurement reads as dots."""
        px, py, ok = self._pixels(np.fromiter(xs, dtype=float), np.fromiter(ys, dtype=float))
        self._set(px[ok], py[ok], style)

    def hline(self, yv: float, style: str = "") -> None:
        self.plot([self.x.lo, self.x.hi], [yv, yv], style)

    def mark(self, xv: float, yv: float, glyph: str, style: str = "") -> bool:
        """Put glyph in the cell holding (xv, yv); False when outside the axes."""
        p = self._pixel(xv, yv)
        if p is None:
            return False
        self._marks[(p[0] // 2, p[1] // 4)] = (glyph, style)
        return True

    def lines(self) -> list[Text]:
        """One Text per row; neighbouring cells of one style are one run (append_runs)."""
        chars = _GLYPHS[self._bits]
        styles = np.where(self._bits > 0, self._style, 0)
        for (cx, cy), (glyph, style) in self._marks.items():
            chars[cy, cx], styles[cy, cx] = glyph, self._style_index(style)
        names = np.array(self._names, dtype=object)[styles]
        return [append_runs(Text(), row_chars, row_names)
                for row_chars, row_names in zip(chars.tolist(), names)]


def append_runs(t: Text, cells: list[str], styles: Sequence[str]) -> Text:
    """Append one-cell glyphs to t, one span per run of equal style ("" = none): a span per cell
    made a 200-column gauge cost 15 ms and a 200 x 45 plot 70 ms per redraw in Textual."""
    if not cells:
        return t
    s = np.asarray(styles, dtype=object)
    cuts = [0, *(np.flatnonzero(s[1:] != s[:-1]) + 1).tolist(), len(cells)]
    for a, b in zip(cuts[:-1], cuts[1:]):
        t.append("".join(cells[a:b]), s[a] or None)
    return t


def nice_step(span: float, n: int) -> float:
    """A round tick step (1, 2 or 5 x 10^k) giving about n intervals over span."""
    if not (span > 0 and math.isfinite(span)):
        return 1.0
    raw = span / max(1, n)
    mag = 10.0 ** math.floor(math.log10(raw))
    return next(m * mag for m in (1.0, 2.0, 5.0, 10.0) if m * mag >= raw * (1 - 1e-9))


def nice_axis(lo: float, hi: float, n: int) -> tuple[float, float, list[float]]:
    """(lo, hi) widened to round numbers, and the round ticks between them (about n intervals)."""
    step = nice_step(hi - lo, n)
    a, b = math.floor(lo / step + 1e-9) * step, math.ceil(hi / step - 1e-9) * step
    ticks = [round(a + i * step, 12) for i in range(int(round((b - a) / step)) + 1)]
    return a, b, ticks


def tick_rows(ticks: Iterable[float], axis: Axis, rows: int) -> dict[int, float]:
    """Row index (0 = top) of each tick on a `rows`-high plot; ticks sharing a row keep the first."""
    out: dict[int, float] = {}
    for v in ticks:
        f = axis.fraction(v)
        if math.isfinite(f) and -1e-9 <= f <= 1 + 1e-9:
            out.setdefault(int(round((1 - f) * (rows - 1))), v)
    return out


def fmt_num(v: float, digits: int = 3) -> str:
    """Short human number: 0.25, 1.2, 12, 1.2e-03."""
    if v == 0 or not math.isfinite(v):
        return "0" if v == 0 else "-"
    a = abs(v)
    if a >= 1000 or a < 0.001:
        return f"{v:.1e}"
    return f"{v:.{digits}g}"
