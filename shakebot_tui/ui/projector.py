"""The projector view: a read-only Textual app for the class's screen (a browser through
textual-serve, or a second terminal). It shows the running console's board (ui.board) read from
the projector feed (ui.feed): the step, the countdown or live PGA in big digits, the result, the
gauges, the diagram and what theory says. It has no control at all: the e-stop and every command
stay on the console."""

from __future__ import annotations

from typing import Any

from rich.text import Text
from textual.app import App, ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.css.query import NoMatches
from textual.widgets import Label, Static

from shakebot_tui.ui.widgets.bigboard import BigBoard, ResultBanner
from shakebot_tui.ui.widgets.diagram import DiagramPoint, ResponseDiagram
from shakebot_tui.ui.widgets.gauge import Gauge


def status_line(board: dict[str, Any] | None, error: str) -> Text:
    """The top line: read-only, the rig's state and phase (or why there is nothing to show)."""
    t = Text(" SHAKEBOT projector · read-only ", "bold reverse")
    if board is None:
        t.append(f"  {error or 'waiting for the console'}", "yellow")
        return t
    state = str(board.get("state", "?")).upper()
    t.append(f"  {state} ", "bold red" if board.get("fault") else "bold")
    phase = board.get("phase") or ""
    if phase and board.get("state") in ("running", "homing", "calibrating", "stopping"):
        t.append(f"  {phase}")
    if board.get("fault"):
        t.append(f"  {board['fault']}", "bold red")
    return t


def diagram_data(board: dict[str, Any]) -> tuple[list[DiagramPoint], tuple[list[float], list[float]] | None]:
    """The board's diagram as the widget's points and theory line (bad entries are skipped)."""
    d = board.get("diagram") or {}
    pts = []
    for p in d.get("points") or []:
        try:
            pts.append(DiagramPoint(float(p[0]), float(p[1]), str(p[2])))
        except (TypeError, ValueError, IndexError):
            continue
    line = d.get("theory")
    if not (isinstance(line, list) and len(line) == 2 and all(isinstance(v, list) for v in line)) or not line[0]:
        return pts, None
    try:
        return pts, (list(map(float, line[0])), list(map(float, line[1])))
    except (TypeError, ValueError):
        return pts, None


class ProjectorApp(App):
    """feed: anything with `.latest` (the newest board dict or None) and `.error` (ui.feed.FeedClient)."""

    CSS = """
    #proj-status { height: 1; }
    #proj-title { height: auto; text-style: bold; padding: 0 1; }
    #proj-main { height: 1fr; }
    #proj-left { width: 1fr; padding: 0 1; }
    #proj-diagram { width: 1fr; height: 1fr; min-height: 8; border: round $primary-darken-2; }
    #proj-theory, #proj-line { height: auto; padding: 0 1; }
    Gauge { height: 1; }
    """
    TITLE = "Shakebot projector"
    BINDINGS = [Binding("ctrl+q", "quit", "Quit", priority=True)]

    def __init__(self, feed: Any, *, refresh_hz: float = 10.0) -> None:
        super().__init__()
        self.feed = feed
        self.refresh_hz = refresh_hz
        self.shown: dict[str, Any] | None = None

    def compose(self) -> ComposeResult:
        yield Static("", id="proj-status")
        yield Label("", id="proj-title")
        with Horizontal(id="proj-main"):
            with Vertical(id="proj-left"):
                yield BigBoard(id="proj-board")
                yield ResultBanner(id="proj-banner")
                yield Static("", id="proj-votes")
                yield Gauge("vel", "m/s", 1.0, id="proj-v")
                yield Gauge("acc", "g", 1.0, id="proj-a")
                yield Static("", id="proj-theory")
            yield ResponseDiagram(id="proj-diagram")
        yield Static("", id="proj-line")

    def on_mount(self) -> None:
        self.query_one("#proj-diagram", ResponseDiagram).border_title = "PGA (g) vs PGV/PGA (s)"
        self.set_interval(1.0 / self.refresh_hz, self.refresh_board)
        self.call_after_refresh(self.refresh_board)

    def refresh_board(self) -> None:
        board = self.feed.latest
        try:
            status = self.query_one("#proj-status", Static)
        except NoMatches:      # starting up or shutting down: no widgets to fill
            return
        status.update(status_line(board, self.feed.error))
        if board is None or board is self.shown:
            return
        self.shown = board
        self.query_one("#proj-title", Label).update(Text(str(board.get("title") or "")))   # never markup
        self.query_one("#proj-board", BigBoard).show(str(board.get("caption") or ""), str(board.get("big") or ""))
        self.query_one("#proj-banner", ResultBanner).set_result(str(board.get("result") or ""))
        votes = board.get("votes")
        self.query_one("#proj-votes", Static).update(Text(
            f"The class voted {votes[0]} toppled / {votes[1]} balanced" if isinstance(votes, list)
            and len(votes) == 2 else ""))
        for wid, key, lim in (("#proj-v", "velocity_mps", "velocity_limit_mps"),
                              ("#proj-a", "acceleration_g", "acceleration_limit_g")):
            v, limit = board.get(key), board.get(lim)
            if isinstance(v, (int, float)):
                self.query_one(wid, Gauge).set_value(float(v), limit=float(limit) if isinstance(
                    limit, (int, float)) and limit > 0 else None)
        self.query_one("#proj-theory", Static).update(Text(str(board.get("theory") or "")))
        pts, line = diagram_data(board)
        self.query_one("#proj-diagram", ResponseDiagram).set_data(pts, prediction=line)
        self.query_one("#proj-line", Static).update(Text(str(board.get("status") or "")))
