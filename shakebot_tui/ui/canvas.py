"""A tiny character-cell plotting canvas (braille sub-pixels for lines, whole cells for markers).

Pure Python + rich.Text so widgets and tests can render plots without a running app.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable

from rich.text import Text

# Braille dot bit for sub-pixel (col 0..1, row 0..3) inside one cell.
_BRAILLE_BITS = ((0x01, 0x08), (0x02, 0x10), (0x04, 0x20), (0x40, 0x80))


@dataclass(frozen=True)
class Axis:
    """A data range mapped onto a pixel range; `log` maps log10 of the value."""

    lo: float
    hi: float
    log: bool = False

    def fraction(self, v: float) -> float:
        if self.log:
            if v <= 0 or self.lo <= 0:
                return math.nan
            lo, hi, v = math.log10(self.lo), math.log10(self.hi), math.log10(v)
        else:
            lo, hi = self.lo, self.hi
        if hi == lo:
            return 0.5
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
    """width x height cells; plot() draws polylines in braille, mark() puts a glyph in a cell."""

    def __init__(self, width: int, height: int, x: Axis, y: Axis) -> None:
        self.width = max(1, width)
        self.height = max(1, height)
        self.x = x
        self.y = y
        self._bits = [[0] * self.width for _ in range(self.height)]
        self._style: list[list[str]] = [[""] * self.width for _ in range(self.height)]
        self._marks: dict[tuple[int, int], tuple[str, str]] = {}

    # pixel coordinates: px in [0, 2W), py in [0, 4H) with py = 0 at the top
    def _pixel(self, xv: float, yv: float) -> tuple[int, int] | None:
        fx, fy = self.x.fraction(xv), self.y.fraction(yv)
        if not (math.isfinite(fx) and math.isfinite(fy)):
            return None
        if fx < -1e-9 or fx > 1 + 1e-9 or fy < -1e-9 or fy > 1 + 1e-9:
            return None
        px = min(2 * self.width - 1, max(0, int(round(fx * (2 * self.width - 1)))))
        py = min(4 * self.height - 1, max(0, int(round((1 - fy) * (4 * self.height - 1)))))
        return px, py

    def _set(self, px: int, py: int, style: str) -> None:
        cx, cy = px // 2, py // 4
        self._bits[cy][cx] |= _BRAILLE_BITS[py % 4][px % 2]
        self._style[cy][cx] = style

    def plot(self, xs: Iterable[float], ys: Iterable[float], style: str = "") -> None:
        """Draw the polyline through the points (points outside the axes are skipped)."""
        prev: tuple[int, int] | None = None
        for xv, yv in zip(xs, ys):
            p = self._pixel(float(xv), float(yv))
            if p is None:
                prev = None
                continue
            if prev is None:
                self._set(*p, style)
            else:
                self._line(prev, p, style)
            prev = p

    def points(self, xs: Iterable[float], ys: Iterable[float], style: str = "") -> None:
        """Draw each point alone (no joining line): a sampled measurement reads as dots."""
        for xv, yv in zip(xs, ys):
            p = self._pixel(float(xv), float(yv))
            if p is not None:
                self._set(*p, style)

    def _line(self, a: tuple[int, int], b: tuple[int, int], style: str) -> None:
        (x0, y0), (x1, y1) = a, b
        n = max(abs(x1 - x0), abs(y1 - y0), 1)
        for i in range(n + 1):
            self._set(round(x0 + (x1 - x0) * i / n), round(y0 + (y1 - y0) * i / n), style)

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
        out = []
        for cy in range(self.height):
            t = Text()
            for cx in range(self.width):
                m = self._marks.get((cx, cy))
                if m is not None:
                    t.append(m[0], m[1])
                elif self._bits[cy][cx]:
                    t.append(chr(0x2800 + self._bits[cy][cx]), self._style[cy][cx])
                else:
                    t.append(" ")
            out.append(t)
        return out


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
