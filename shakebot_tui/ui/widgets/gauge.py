"""A horizontal gauge for a signed quantity against its limit (velocity, acceleration)."""

from __future__ import annotations

import math

from rich.text import Text
from textual.widget import Widget

from shakebot_tui.ui.canvas import append_runs


def gauge_text(label: str, value: float | None, limit: float, unit: str, width: int,
               *, peak: float | None = None, signed: bool = True, scale: float = 1.0,
               planned: float | None = None) -> Text:
    """One line: `label value unit [peak P / plan Q] |bar|` where the bar spans -limit..+limit
    (or 0..limit).

    The bar turns yellow above 80 % of the limit and red beyond it; `peak` (abs) is drawn as a dim
    tick and `planned` (abs, the motion's planned peak) as a cyan one, both also as numbers when
    the line has room. `scale` converts the SI value for display only (e.g. 1/G to show g).
    """
    t = Text()
    shown = "  --  " if value is None or not math.isfinite(value) else f"{value * scale:+7.3f}"
    head = f"{label:<5}{shown} {unit:<5}"
    t.append(head, "bold")
    if planned is not None and width >= 60:
        nums = f"peak {(peak or 0.0) * scale:5.3f} / plan {planned * scale:5.3f} "
        t.append(nums, "cyan")
        head += nums
    bar_w = max(4, width - len(head) - 2)
    frac = 0.0 if value is None or not math.isfinite(value) or limit <= 0 else value / limit
    style = "green"
    if abs(frac) > 1.0:
        style = "bold red"
    elif abs(frac) > 0.8:
        style = "yellow"
    cells = [" "] * bar_w
    styles = [""] * bar_w
    if signed:
        mid = bar_w // 2
        n = int(round(min(1.0, abs(frac)) * (bar_w - mid - 1)))
        rng = range(mid, mid + n + 1) if frac >= 0 else range(mid - n, mid + 1)
        for i in rng:
            if 0 <= i < bar_w:
                cells[i], styles[i] = "█", style
        cells[mid] = "┃" if n == 0 else cells[mid]
        for mark, glyph, mstyle in ((planned, "┆", "cyan"), (peak, "╵", "dim")):
            if mark is None or limit <= 0:
                continue
            for sgn in (1, -1):
                j = mid + sgn * int(round(min(1.0, abs(mark) / limit) * (bar_w - mid - 1)))
                if 0 <= j < bar_w and cells[j] == " ":
                    cells[j], styles[j] = glyph, mstyle
    else:
        n = int(round(min(1.0, max(0.0, frac)) * bar_w))
        for i in range(n):
            cells[i], styles[i] = "█", style
    t.append("▕", "dim")
    append_runs(t, cells, [s or "grey30" for s in styles])
    t.append("▏", "dim")
    return t


class Gauge(Widget):
    """Live value against a limit. `set_value` is cheap; `updates` counts calls (for rate checks)."""

    DEFAULT_CSS = "Gauge { height: 1; }"

    def __init__(self, label: str, unit: str, limit: float, *, scale: float = 1.0,
                 signed: bool = True, id: str | None = None, classes: str | None = None) -> None:
        super().__init__(id=id, classes=classes)
        self.label = label
        self.unit = unit
        self.limit = limit
        self.scale = scale
        self.signed = signed
        self.value: float | None = None
        self.peak = 0.0
        self.planned: float | None = None   # the motion's planned peak (abs, SI), None = none
        self.updates = 0

    def set_value(self, value: float | None, *, limit: float | None = None) -> None:
        self.updates += 1
        if limit is not None:
            self.limit = limit
        self.value = value
        if value is not None and math.isfinite(value):
            self.peak = max(self.peak, abs(value))
        self.refresh()

    def reset_peak(self) -> None:
        self.peak = 0.0
        self.refresh()

    def render(self) -> Text:
        return gauge_text(self.label, self.value, self.limit, self.unit, self.size.width or 40,
                          peak=self.peak or None, signed=self.signed, scale=self.scale,
                          planned=self.planned)
