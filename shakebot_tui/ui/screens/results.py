"""Results: browse the sessions under the data folder, open one, see its trials and diagram."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from textual.app import ComposeResult
from textual.containers import Horizontal, Vertical
from textual.widgets import DataTable, OptionList, Static
from textual.widgets.option_list import Option

from shakebot_tui.ui.boundary import diagram_points, fit_boundary
from shakebot_tui.ui.screens.base import ConsoleScreen
from shakebot_tui.ui.widgets.diagram import ResponseDiagram

TABLE_COLUMNS = (("trial", "#"), ("motion_kind", "motion"), ("pga_g", "PGA g"),
                 ("pgv_pga_s", "PGV/PGA s"), ("achieved_pga_g", "ach. PGA g"), ("result", "result"))


def result_of(row: dict) -> str:
    """One word for a trial: its response, or 'aborted' (an aborted trial has no answer)."""
    if row.get("outcome") == "aborted":
        return "aborted"
    return str(row.get("response") or "unknown")


def counts_text(rows: list[dict]) -> str:
    """Every trial counted, the aborted and unanswered ones too."""
    words = [result_of(r) for r in rows]
    parts = [f"{words.count(w)} {w}" for w in ("toppled", "balanced", "aborted", "unknown") if words.count(w)]
    return f"{len(rows)} trial(s)" + (": " + ", ".join(parts).replace("unknown", "unanswered") if parts else "")


def list_sessions(data_dir: Path) -> list[Path]:
    """Session folders, newest first."""
    from shakebot_tui.storage.session import sessions_dir

    d = sessions_dir(data_dir)
    if not d.is_dir():
        return []
    return sorted((p for p in d.iterdir() if p.is_dir() and (p / "session.toml").exists()),
                  key=lambda p: p.name, reverse=True)


def cell(v: Any) -> str:
    if isinstance(v, float):
        return "-" if not math.isfinite(v) else f"{v:.3g}"
    return "" if v is None else str(v)


class ResultsScreen(ConsoleScreen):
    TITLE_TEXT = "Results"

    def __init__(self) -> None:
        super().__init__()
        self.sessions: list[Path] = []
        self.opened: Path | None = None
        self.rows: list[dict] = []

    def body(self) -> ComposeResult:
        with Horizontal(id="results-body"):
            yield OptionList(id="session-list")
            with Vertical(id="results-pane"):
                yield Static("Choose a session on the left.", id="results-info")
                yield DataTable(id="results-table", zebra_stripes=True, cursor_type="row")
                yield ResponseDiagram(id="results-diagram")

    def on_mount(self) -> None:
        super().on_mount()
        self.query_one("#session-list", OptionList).border_title = "Sessions"
        self.reload()
        self.call_after_refresh(lambda: self.query_one("#session-list", OptionList).focus())

    def reload(self) -> None:
        self.sessions = list_sessions(self.app.data_dir)
        ol = self.query_one("#session-list", OptionList)
        ol.clear_options()
        if not self.sessions:
            self.query_one("#results-info", Static).update(
                f"No sessions yet under {self.app.data_dir}. Run a PBR session first (p on Home).")
            return
        ol.add_options([Option(p.name, id=str(i)) for i, p in enumerate(self.sessions)])
        ol.highlighted = 0
        self.open_session(self.sessions[0])

    def on_option_list_option_selected(self, event: OptionList.OptionSelected) -> None:
        event.stop()
        self.open_session(self.sessions[event.option_index])

    def on_option_list_option_highlighted(self, event: OptionList.OptionHighlighted) -> None:
        event.stop()
        self.open_session(self.sessions[event.option_index])

    def open_session(self, path: Path) -> None:
        from shakebot_tui.storage.session import read_trials

        if path == self.opened:
            return
        self.opened = path
        try:
            self.rows = read_trials(path)
        except (OSError, ValueError) as exc:
            self.query_one("#results-info", Static).update(f"✗ cannot read {path.name}: {exc}")
            return
        table = self.query_one(DataTable)
        table.clear(columns=True)
        table.add_columns(*(label for _, label in TABLE_COLUMNS))
        for r in self.rows:
            table.add_row(*(result_of(r) if k == "result" else cell(r.get(k)) for k, _ in TABLE_COLUMNS))
        pts = diagram_points(self.rows)
        self.query_one(ResponseDiagram).set_data(pts, boundary=fit_boundary(pts))
        self.query_one("#results-info", Static).update(
            f"{path.name}: {counts_text(self.rows)}\n{path}  (Enter on a trial: its report)")

    def on_data_table_row_selected(self, event: DataTable.RowSelected) -> None:
        """Drill down: the selected trial's report (target vs achieved, run quality, ...)."""
        from shakebot_tui.ui.screens.report import ReportScreen

        event.stop()
        if 0 <= event.cursor_row < len(self.rows):
            self.app.push_screen(ReportScreen(self.rows[event.cursor_row]))
