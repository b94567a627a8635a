"""The response diagram: PGA (g) against PGV/PGA (s), toppled and balanced marked distinctly,
with the fitted overturning boundary (and optionally a predicted one)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from rich.console import Group
from rich.text import Text
from textual.widget import Widget

from shakebot_tui.ui.canvas import Axis, Canvas, fmt_num, nice_axis, nice_range, tick_rows

TOPPLED = ("✕", "bold red")
BALANCED = ("●", "bold green")
SKIPPED = ("?", "dim")
BOTH = ("✱", "bold yellow")   # toppled and balanced trials in the same cell


@dataclass(frozen=True)
class DiagramPoint:
    pgv_pga_s: float
    pga_g: float
    response: str  # toppled | balanced | skipped / ""
    theory: str = ""   # the row's theory_outcome (engine.theory: rocking under the measured motion)


def diagram_lines(points: Sequence[DiagramPoint], width: int, height: int, *,
                  boundary: tuple[Sequence[float], Sequence[float]] | None = None,
                  prediction: tuple[Sequence[float], Sequence[float]] | None = None,
                  pending: tuple[float, float] | None = None) -> list[Text]:
    label_w = 7
    plot_w = max(6, width - label_w)
    plot_h = max(2, height - 3)
    xs = [p.pgv_pga_s for p in points] + ([pending[0]] if pending else [])
    ys = [p.pga_g for p in points] + ([pending[1]] if pending else [])
    if boundary:
        ys += [v for v in boundary[1]]
    x_lo, x_hi = nice_range(xs, pad=0.15, default=(0.0, 0.3))
    x_lo, x_hi, _ = nice_axis(max(0.0, x_lo), x_hi, 4)     # round numbers at the ends
    if prediction and points:   # the theory line counts where it crosses the trials' PGV/PGA range
        ys += [y for x, y in zip(*prediction) if x_lo <= x <= x_hi]
    y_lo, y_hi = nice_range(ys + [0.0], pad=0.08, default=(0.0, 1.0))
    x_lo, y_lo = max(0.0, x_lo), max(0.0, y_lo)
    y_lo, y_hi, y_ticks = nice_axis(y_lo, y_hi, max(2, min(8, plot_h // 2)))
    cv = Canvas(plot_w, plot_h, Axis(x_lo, x_hi), Axis(y_lo, y_hi))
    if prediction:
        cv.plot(prediction[0], prediction[1], "magenta")
    if boundary:
        cv.plot(boundary[0], boundary[1], "yellow")
    if pending:
        cv.mark(pending[0], pending[1], "◆", "bold cyan")
    seen: dict[tuple[int, int], set[str]] = {}   # braille cell -> responses drawn there
    for p in points:
        glyph, style = (TOPPLED if p.response == "toppled"
                        else BALANCED if p.response == "balanced" else SKIPPED)
        px = cv._pixel(p.pgv_pga_s, p.pga_g)
        cell = seen.setdefault((px[0] // 2, px[1] // 4), set()) if px is not None else set()
        cell.add(p.response)
        if {"toppled", "balanced"} <= cell:
            glyph, style = BOTH
        elif cell & {"toppled", "balanced"} and glyph == SKIPPED[0]:
            continue  # a skipped trial never hides an answered one
        cv.mark(p.pgv_pga_s, p.pga_g, glyph, style)
    items = [(f"{TOPPLED[0]} toppled ", TOPPLED[1]), (f"{BALANCED[0]} balanced ", BALANCED[1])]
    if any({"toppled", "balanced"} <= c for c in seen.values()):
        items.append((f"{BOTH[0]} both ", BOTH[1]))
    if boundary:
        items.append(("━ fit ", "yellow"))
    if prediction:
        items.append(("━ theory ", "magenta"))
    if pending:
        items.append(("◆ next", "bold cyan"))
    head = Text()
    for text, style in items:  # the legend never wraps: what does not fit is left out
        if len(head.plain) + len(text.rstrip()) <= width:
            head.append(text, style)
    out = [head, *_labelled_rows(cv, y_ticks, label_w)]
    a, b = fmt_num(x_lo), fmt_num(x_hi)
    mid = "PGV/PGA (s)"
    gap = max(1, plot_w - len(a) - len(b) - len(mid))
    out.append(Text(" " * label_w + a + " " * (gap // 2) + mid + " " * (gap - gap // 2) + b, "dim"))
    return out


def _labelled_rows(cv: Canvas, y_ticks: Sequence[float], label_w: int) -> list[Text]:
    """The canvas rows with the y ticks (round numbers) at their rows and the unit (g) on top."""
    rows = cv.lines()
    labels = tick_rows(y_ticks, cv.y, len(rows))
    out = []
    for i, row in enumerate(rows):
        lab = fmt_num(labels[i]) if i in labels else ""
        if i == 0:   # the unit on the top row (its tick when there is one)
            lab = f"{lab} g" if len(lab) + 2 <= label_w - 1 else lab or "g"
        line = Text(f"{lab:>{label_w - 1}}{'┤' if i in labels else '▕'}", "dim")
        line.append_text(row)
        out.append(line)
    return out


class ResponseDiagram(Widget):
    DEFAULT_CSS = "ResponseDiagram { height: 12; }"

    def __init__(self, *, id: str | None = None, classes: str | None = None) -> None:
        super().__init__(id=id, classes=classes)
        self.points: list[DiagramPoint] = []
        self.boundary: tuple[list[float], list[float]] | None = None
        self.prediction: tuple[list[float], list[float]] | None = None
        self.pending: tuple[float, float] | None = None

    def set_data(self, points: Sequence[DiagramPoint], *,
                 boundary: tuple[Sequence[float], Sequence[float]] | None = None,
                 prediction: tuple[Sequence[float], Sequence[float]] | None = None) -> None:
        self.points = list(points)
        self.boundary = (list(boundary[0]), list(boundary[1])) if boundary else None
        self.prediction = (list(prediction[0]), list(prediction[1])) if prediction else None
        self.refresh()

    def set_pending(self, pending: tuple[float, float] | None) -> None:
        self.pending = pending
        self.refresh()

    def render(self) -> Group:
        return Group(*diagram_lines(self.points, self.size.width or 60, self.size.height or 12,
                                    boundary=self.boundary, prediction=self.prediction,
                                    pending=self.pending))
