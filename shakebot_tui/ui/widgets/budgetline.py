"""The status line under the header while the tag tracker is short of CPU (perception.budget):
"camera processed at 50 of 100 fps: the CPU is short (tracker 1.9 ms per frame)", and that the
gauges refresh slower meanwhile. The shell header (widgets.header) shows it as its second row, only
while the tracker skips frames."""

from __future__ import annotations

from rich.text import Text

from shakebot_tui.engine.api import TelemetrySnapshot


def budget_text(snap: TelemetrySnapshot, poll_hz: float | None = None) -> Text:
    """The line for this snapshot ('' when the tracker keeps up); poll_hz: the gauges' rate now."""
    if not snap.perception_note:
        return Text("")
    t = Text(" ⚠ ", "bold black on yellow")
    t.append(f" {snap.perception_note}", "bold yellow")
    if poll_hz:
        t.append(f"; gauges at {poll_hz:g} Hz meanwhile", "dim")
    return t
