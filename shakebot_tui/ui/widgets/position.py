"""The bed position along the travel between the limit switches, with margins and a planned span."""

from __future__ import annotations

import math

from rich.text import Text
from textual.widget import Widget

from shakebot_tui.ui.canvas import append_runs


def position_text(x_m: float | None, travel_m: float, margin_m: float, width: int, *,
                  span: tuple[float, float] | None = None, homed: bool = True) -> Text:
    """`L|··[====●====]··|R  123.4 mm`: margins shaded, planned excursion bracketed."""
    t = Text()
    label = "  --.- mm" if x_m is None or not math.isfinite(x_m) else f"{x_m * 1000:7.1f} mm"
    if not homed:
        label += " (not homed)"
    bar_w = max(8, width - len(label) - 5)

    def col(x: float) -> int:
        return min(bar_w - 1, max(0, int(round(x / travel_m * (bar_w - 1)))))

    cells = ["─"] * bar_w
    styles = ["grey50"] * bar_w
    m0, m1 = col(margin_m), col(travel_m - margin_m)
    for i in list(range(0, m0)) + list(range(m1 + 1, bar_w)):
        cells[i], styles[i] = "░", "red"
    if span is not None:
        a, b = col(max(0.0, span[0])), col(min(travel_m, span[1]))
        bad = span[0] < margin_m - 1e-9 or span[1] > travel_m - margin_m + 1e-9
        for i in range(a, b + 1):
            cells[i], styles[i] = "═", "bold red" if bad else "cyan"
    if x_m is not None and math.isfinite(x_m):
        i = col(x_m)
        cells[i], styles[i] = "●", "bold yellow" if homed else "bold magenta"
    t.append("L┃", "bold")
    append_runs(t, cells, styles)
    t.append("┃R ", "bold")
    t.append(label)
    return t


class PositionBar(Widget):
    DEFAULT_CSS = "PositionBar { height: 1; }"

    def __init__(self, travel_m: float, margin_m: float, *, id: str | None = None,
                 classes: str | None = None) -> None:
        super().__init__(id=id, classes=classes)
        self.travel_m = travel_m
        self.margin_m = margin_m
        self.x_m: float | None = None
        self.span: tuple[float, float] | None = None
        self.homed = True
        self.updates = 0

    def set_position(self, x_m: float | None, *, homed: bool = True) -> None:
        self.updates += 1
        self.x_m = x_m
        self.homed = homed
        self.refresh()

    def set_span(self, span: tuple[float, float] | None) -> None:
        self.span = span
        self.refresh()

    def render(self) -> Text:
        return position_text(self.x_m, self.travel_m, self.margin_m, self.size.width or 60,
                             span=self.span, homed=self.homed)
