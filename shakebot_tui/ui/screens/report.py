"""The achieved-motion report of the last trial: desired vs achieved peaks, run counters."""

from __future__ import annotations

import math
from typing import Any

from rich.table import Table
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, VerticalScroll
from textual.screen import ModalScreen
from textual.widgets import Button, Label, Static


def _f(v: Any, fmt: str = ".3f") -> str:
    if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
        return format(v, fmt)
    return "-" if v in (None, "") else str(v)


def _err(d: Any, a: Any) -> str:
    try:
        d, a = float(d), float(a)
    except (TypeError, ValueError):
        return "-"
    if not (math.isfinite(d) and math.isfinite(a)) or d == 0:
        return "-"
    return f"{(a - d) / abs(d) * 100:+.1f} %"


def _ratio(d: Any, a: Any) -> str:
    try:
        d, a = float(d), float(a)
    except (TypeError, ValueError):
        return "-"
    return f"{a / d:.3f}" if math.isfinite(d) and math.isfinite(a) and d != 0 else "-"


def report_table(row: dict) -> Table:
    """Target against achieved: each peak, the ratio and the error."""
    t = Table(title=f"Trial {row.get('trial', '?')}: target vs achieved", expand=True)
    t.add_column("peak")
    t.add_column("target", justify="right")
    t.add_column("achieved", justify="right")
    t.add_column("ratio", justify="right")
    t.add_column("error", justify="right")
    for label, key, scale, fmt in (("PGA (g)", "pga_g", 1.0, ".3f"),
                                   ("PGV (m/s)", "pgv_mps", 1.0, ".3f"),
                                   ("PGD (mm)", "pgd_m", 1000.0, ".1f")):
        d, a = row.get(f"desired_{key}"), row.get(f"achieved_{key}")
        ds = d * scale if isinstance(d, (int, float)) else d
        as_ = a * scale if isinstance(a, (int, float)) else a
        t.add_row(label, _f(ds, fmt), _f(as_, fmt), _ratio(d, a), _err(d, a))
    return t


def report_extra(row: dict, report: Any) -> str:
    """The rest of the trial in sentences: how it ended, the run quality, the step stream, the
    specimen, the sensors (curated and labelled, not a dump of keys)."""
    lines = [f"Motion: {row.get('motion_kind', '')}, {row.get('outcome', '')}"
             + (f" ({row.get('reason')})" if row.get("reason") else ""),
             "Run quality (accelerometer): " + (row.get("run_quality") or "not computed")]
    figures = [(k, lab, fmt) for k, lab, fmt in (("run_pga_ratio", "PGA ratio", ".3f"),
               ("run_rms_error", "RMS error", ".1%"), ("run_trac", "TRAC", ".3f"),
               ("run_sa_outside", "spectrum outside the band", ".0%"), ("run_lag_s", "lag (s)", ".4f"))
               if isinstance(row.get(k), (int, float))]
    if figures:
        lines.append("  " + ", ".join(f"{lab} {format(row[k], fmt)}" for k, lab, fmt in figures))
    lines.append(f"Steps: {row.get('steps_emitted', '-')} emitted, {row.get('underruns', 0) or 0} underrun(s), "
                 f"smallest lookahead left {_f(row.get('min_queued_s'))} s; drive: {row.get('compensation') or '-'}")
    lines.append(f"Calibration: {row.get('calibration_id') or '-'}"
                 + (" (nominal values)" if row.get("nominal_calibration") else ""))
    sim = row.get("sim_response") or (report.get("specimen_response") if isinstance(report, dict) else None)
    lines.append(f"Response: {row.get('response') or 'not entered'}"
                 + (f" (the simulated specimen {sim})" if sim else ""))
    perc = report.get("perception") if isinstance(report, dict) else None
    if perc is not None and hasattr(perc, "as_dict"):
        try:
            d = perc.as_dict()
            lines.append(f"Sensors: {d.get('n_camera', 0)} camera frames, {d.get('n_accel', 0)} accelerometer "
                         f"samples, camera latency {_f(d.get('camera_latency_s'), '.3f')} s")
            if d.get("notes"):
                lines.append(f"  notes: {d['notes']}")
        except Exception:  # noqa: BLE001 - a report that cannot be read is left out, not shown raw
            pass
    if row.get("lost"):
        lines.append(f"NOT SAVED: {row['lost']}")
    return "\n".join(lines)


class ReportScreen(ModalScreen):
    BINDINGS = [Binding("escape,enter,m,q", "close", "Close")]

    def __init__(self, row: dict, report: Any = None) -> None:
        super().__init__()
        self.row, self.report = row, report

    def compose(self) -> ComposeResult:
        with VerticalScroll(classes="modal-box", id="report-box"):
            yield Label("Achieved motion", classes="modal-title")
            yield Static(report_table(self.row))
            yield Static(report_extra(self.row, self.report))
            with Horizontal(classes="modal-buttons"):
                yield Button("Close (Enter)", id="close")

    def on_button_pressed(self, event: Button.Pressed) -> None:
        event.stop()
        self.dismiss(None)

    def action_close(self) -> None:
        self.dismiss(None)
