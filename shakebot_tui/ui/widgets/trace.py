"""A time-series plot (commanded vs measured) drawn with braille dots."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from rich.console import Console
from rich.segment import Segment
from rich.style import Style
from rich.text import Text
from textual.strip import Strip
from textual.widget import Widget

from shakebot_tui.ui.canvas import Axis, Canvas, fmt_num, nice_range


@dataclass(frozen=True)
class Series:
    """One trace: a line (a command), or dots (samples of a measurement), so the two differ by
    shape as well as by colour."""

    name: str
    t: np.ndarray
    y: np.ndarray
    style: str = "cyan"
    dots: bool = False

    @property
    def glyph(self) -> str:
        return "──" if not self.dots else "··"


def _decimate(t: np.ndarray, y: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Keep at most ~2n points, preserving each bucket's min and max (so peaks stay visible)."""
    if len(t) <= 2 * n or n <= 0:
        return t, y
    edges = np.unique(np.linspace(0, len(t), n + 1).astype(int))
    starts, ends = edges[:-1], edges[1:]
    bucket = np.repeat(np.arange(starts.size), ends - starts)
    idx = np.arange(len(t))
    lo = np.minimum.reduceat(y, starts)
    hi = np.maximum.reduceat(y, starts)
    # the first index of each bucket's min and max (as argmin / argmax would pick)
    i_lo = np.minimum.reduceat(np.where(y == lo[bucket], idx, len(t)), starts)
    i_hi = np.minimum.reduceat(np.where(y == hi[bucket], idx, len(t)), starts)
    i_lo, i_hi = (np.where(i < len(t), i, starts) for i in (i_lo, i_hi))   # a NaN bucket: its start
    keep = np.sort(np.stack([i_lo, i_hi], axis=1), axis=1).ravel()
    return t[keep], y[keep]


def trace_lines(series: Sequence[Series], width: int, height: int, *, unit: str = "",
                scale: float = 1.0, title: str = "") -> list[Text]:
    """Legend line + plot rows; y labels on the left, time span under it."""
    label_w = 7
    plot_w = max(4, width - label_w)
    plot_h = max(1, height - 2)
    live = [s for s in series if len(s.t) > 1]
    t_lo, t_hi = nice_range([v for s in live for v in (float(s.t[0]), float(s.t[-1]))], pad=0.0)
    y_lo, y_hi = nice_range([float(v) * scale for s in live for v in (np.min(s.y), np.max(s.y))],
                            pad=0.08, default=(-1.0, 1.0))
    if y_lo < 0 < y_hi:  # keep zero centred-ish for signed traces
        m = max(-y_lo, y_hi)
        y_lo, y_hi = -m, m
    cv = Canvas(plot_w, plot_h, Axis(t_lo, t_hi), Axis(y_lo, y_hi))
    if y_lo < 0 < y_hi:
        cv.hline(0.0, "grey30")
    for s in live:
        ts, ys = _decimate(np.asarray(s.t, float), np.asarray(s.y, float) * scale, plot_w * 2)
        if s.dots:
            step = max(1, len(ts) // max(1, plot_w // 2))  # a dot every other column: visibly sampled
            cv.points(ts[::step], ys[::step], s.style)
        else:
            cv.plot(ts, ys, s.style)
    head = Text(f"{title}{f' ({unit})' if unit else ''}: " if title or unit else "", "bold")
    for s in series:
        head.append(f"{s.glyph} ", s.style)
        head.append(f"{s.name}  ")
    rows = cv.lines()
    out = [head]
    for i, row in enumerate(rows):
        if i == 0:
            lab = fmt_num(y_hi)
        elif i == len(rows) - 1:
            lab = fmt_num(y_lo)
        else:
            lab = ""
        if len(lab) > label_w - 1:   # e.g. -0.0467: one digit less keeps the axis straight
            lab = fmt_num(y_hi if i == 0 else y_lo, 2)
        line = Text(f"{lab:>{label_w - 1}}▕", "dim")
        line.append_text(row)
        out.append(line)
    foot = Text(" " * label_w, "dim")
    span = f"{fmt_num(t_lo)} s" if live else ""
    end = f"{fmt_num(t_hi)} s" if live else "no data yet"
    mid = "time (s)" if live else ""
    gap = max(2, plot_w - len(span) - len(end) - len(mid))
    foot.append(span + " " * (gap // 2) + mid + " " * (gap - gap // 2) + end, "dim")
    out.append(foot)
    return out


def _strip(t: Text, console: Console, base: Style, fill: Style, width: int) -> Strip:
    """One plot row as a strip `width` cells wide: t's runs on the widget's base style, padded
    with fill. The rows' spans do not overlap (one per run), so each is one segment."""
    own = base + console.get_style(t.style) if t.style else base
    plain, pos = t.plain, 0
    segs: list[Segment] = []
    for sp in t.spans:
        if sp.start < pos:   # overlapping spans: Rich resolves them
            strip = Strip(list(Text().append_text(t).render(console)), t.cell_len).apply_style(base)
            return strip.crop_extend(0, width, fill)
        if sp.start > pos:
            segs.append(Segment(plain[pos:sp.start], own))
        segs.append(Segment(plain[sp.start:sp.end], own + console.get_style(sp.style)))
        pos = sp.end
    if pos < len(plain):
        segs.append(Segment(plain[pos:], own))
    return Strip(segs, t.cell_len).crop_extend(0, width, fill)


class TracePlot(Widget):
    """Holds a few series; `set_series` replaces them and redraws (a live run panel redraws it
    at most every runpanel.TRACE_PERIOD_S). Drawn line by line (Textual's line API): the rows go
    straight to strips, without Rich's wrapping and re-styling of a renderable. A 200 x 45 redraw
    cost 28 ms of the UI thread through Rich, 11 ms so (3 ms of it building the rows); the cells
    are the same (tests/test_ui_load.py)."""

    DEFAULT_CSS = "TracePlot { height: 8; }"

    def __init__(self, *, unit: str = "", scale: float = 1.0, title: str = "",
                 id: str | None = None, classes: str | None = None) -> None:
        super().__init__(id=id, classes=classes)
        self.unit = unit
        self.scale = scale
        self.title = title
        self.series: list[Series] = []
        self.updates = 0
        self._strips: list[Strip] = []
        self._drawn: tuple[Any, ...] | None = None   # what _strips were drawn for

    def set_series(self, series: Sequence[Series]) -> None:
        self.updates += 1
        self.series = list(series)
        self.refresh()

    def draw(self, width: int, height: int) -> list[Strip]:
        """The plot's rows as strips, width x height cells, on the widget's colours."""
        base = self.visual_style.rich_style   # the widget's colour and background
        fill = Style(bgcolor=base.bgcolor)     # beyond a row's end: the background only
        rows = trace_lines(self.series, width or 60, height or 8, unit=self.unit,
                           scale=self.scale, title=self.title)
        return [_strip(t, self.app.console, base, fill, width) for t in rows]

    def render_line(self, y: int) -> Strip:
        width, height = self.size
        key = (width, height, self.updates, self.visual_style.rich_style)
        if key != self._drawn:
            self._strips, self._drawn = self.draw(width, height), key
        return self._strips[y] if 0 <= y < len(self._strips) else Strip.blank(width, key[3])
