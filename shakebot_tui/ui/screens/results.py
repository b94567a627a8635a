"""Results: browse the sessions under the data folder, open one, see its trials and diagram."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from textual import work
from textual.app import ComposeResult
from textual.containers import Horizontal, Vertical
from textual.widgets import DataTable, OptionList, Static
from textual.widgets.option_list import Option

from shakebot_tui.ui.boundary import (diagram_points, fit_accuracy, fit_boundary, fragility_lines,
                                      theory_agreement, theory_basis, theory_line)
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


def specimen_bh(rows: list[dict]) -> tuple[float | None, float | None]:
    """The specimen's Housner b, h (m) from its trial rows (the last row that has both)."""
    for r in reversed(rows):
        b, h = r.get("half_width_m"), r.get("half_height_m")
        if isinstance(b, (int, float)) and isinstance(h, (int, float)) and b > 0 and h > 0:
            return float(b), float(h)
    return None, None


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
        self.fit: tuple[list[float], list[float]] | None = None
        self.theory = ""         # what theory says of the session ("computing ..." meanwhile)
        self.generation = 0      # each open_session: a theory worker's result counts for its own only
        self.fit_text = ""       # the fit's accuracy and the lines' fragility, in words
        self.fragility_text = ""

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
        self.fit = fit_boundary(pts)
        right, n = fit_accuracy(pts, self.fit)     # the session's fixed lines, made once per open
        self.fit_text = (f"fit: {right} of {n} answered trials on their side ({100 * right / n:.0f} %)"
                         if self.fit and n else "fit: once both outcomes are seen (4 answered trials)")
        self.fragility_text = "".join(f"\nfragility (lognormal, 90 %), {ln}" for ln in fragility_lines(pts))
        self.query_one(ResponseDiagram).set_data(pts, boundary=self.fit)
        b, h = specimen_bh(self.rows)
        self.theory = "computing ..." if b and h and pts else ""
        self._info()
        self.generation += 1
        if b and h and pts:
            self._compute_theory(self.generation, b, h, pts)

    def _info(self) -> None:
        """The session's counts, the fit's accuracy and theory's, and where it lives."""
        path = self.opened
        assert path is not None   # called once a session is open
        theory = f"  │ theory (Housner): {self.theory}" if self.theory else ""
        self.query_one("#results-info", Static).update(
            f"{path.name}: {counts_text(self.rows)}\n{self.fit_text}{theory}{self.fragility_text}\n{path}"
            "  (Enter on a trial: its report)")

    @work(thread=True, exclusive=True, group="results-theory")
    def _compute_theory(self, gen: int, b: float, h: float, pts: list) -> None:
        try:
            line = theory_line(b, h, pts)
            agree, n, measured = theory_agreement(b, h, pts)
        except Exception as exc:  # noqa: BLE001 - no theory line; the results stay
            self.app.call_from_thread(self._set_theory, gen, None, f"not available ({exc})")
            return
        words = (f"agrees with {agree} of {n} answered trials{theory_basis(measured, n)}" if n
                 else "no answered trials")
        self.app.call_from_thread(self._set_theory, gen, line, words)

    def _set_theory(self, gen: int, line: tuple[list[float], list[float]] | None, words: str) -> None:
        if gen != self.generation:
            return           # the session was opened again (or another one) meanwhile
        self.theory = words
        diagram = self.query_one(ResponseDiagram)
        diagram.set_data(diagram.points, boundary=self.fit, prediction=line)
        self._info()

    def on_data_table_row_selected(self, event: DataTable.RowSelected) -> None:
        """Drill down: the selected trial's report (target vs achieved, run quality, ...)."""
        from shakebot_tui.ui.screens.report import ReportScreen

        event.stop()
        if 0 <= event.cursor_row < len(self.rows):
            self.app.push_screen(ReportScreen(self.rows[event.cursor_row]))
