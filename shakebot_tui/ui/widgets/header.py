"""The shell header: rig, engine state, bed position, calibration age and the e-stop key; a second
row while the tag tracker is short of CPU (widgets.budgetline)."""

from __future__ import annotations

from rich.table import Table
from rich.text import Text
from textual.widget import Widget

from shakebot_tui.engine.api import TelemetrySnapshot
from shakebot_tui.ui.text import STATE_STYLE, age_text
from shakebot_tui.ui.widgets.budgetline import budget_text


def header_text(rig_label: str, snap: TelemetrySnapshot, width: int, title: str = "",
                poll_hz: float | None = None) -> Table:
    left = Text()
    left.append(" SHAKEBOT ", "bold black on yellow")
    if title:
        left.append(f" {title}", "bold")
    left.append(" │ ")
    left.append(f" {snap.state.value.upper()} ", STATE_STYLE.get(snap.state, "bold"))
    x = snap.position_m
    pos = "x --" if x is None else f"x {x * 1000:.1f} mm"
    if not snap.homed:
        pos += " (not homed)"
    left.append(f" │ {pos} │ cal {age_text(snap.calibration_age_s, snap.calibration_nominal)}")
    left.append(f" │ {rig_label}", "dim")
    right = Text(" F1 E-STOP ", "bold white on red")
    grid = Table.grid(expand=True)
    grid.add_column(ratio=1, no_wrap=True, overflow="ellipsis")
    grid.add_column(justify="right", no_wrap=True)
    grid.add_row(left, right)
    if snap.perception_note:   # the tracker skips frames: the second row says why (poll_hz: gauges now)
        grid.add_row(budget_text(snap, poll_hz), Text(""))
    return grid


class ShellHeader(Widget):
    """Docked at the top of every screen; the app refreshes it from each telemetry snapshot."""

    DEFAULT_CSS = "ShellHeader { dock: top; height: 1; background: $panel; }"

    def __init__(self, title: str = "") -> None:
        super().__init__()
        self.title_text = title
        self.snap = TelemetrySnapshot()

    def set_snapshot(self, snap: TelemetrySnapshot) -> None:
        self.snap = snap
        self.styles.height = 2 if snap.perception_note else 1
        self.refresh()

    def render(self) -> Table:
        return header_text(getattr(self.app, "rig_label", ""), self.snap, self.size.width,
                           self.title_text, getattr(self.app, "poll_now_hz", None))
