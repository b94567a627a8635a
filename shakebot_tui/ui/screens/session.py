"""The PBR session: specimen form, trial form with live envelope check, place-the-PBR confirmation,
live gauges while it shakes, toppled/balanced/skip, and the response diagram after every trial.
The forms themselves are in shakebot_tui.ui.widgets.sessionforms."""

from __future__ import annotations

from typing import Any

from textual import work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.widgets import Button, ContentSwitcher, DataTable, Input, Static

from shakebot_tui.engine import api
from shakebot_tui.engine.api import MOVING, TelemetrySnapshot
from shakebot_tui.ui.boundary import diagram_points, diagram_terms, fit_boundary
from shakebot_tui.ui.preview import Preview, pulse_preview
from shakebot_tui.ui.screens.base import ConsoleScreen
from shakebot_tui.ui.screens.modals import ConfirmNoDefaultScreen, ConfirmScreen, ResponseScreen, ask
from shakebot_tui.ui.widgets.diagram import ResponseDiagram
from shakebot_tui.ui.widgets.runpanel import RunPanel
from shakebot_tui.ui.widgets.sessionforms import (SPECIMEN_FIELDS, parse_specimen, placement_message,
                                                  specimen_view, trial_pane, trial_table_row,
                                                  verdict_text)


class SessionScreen(ConsoleScreen):
    TITLE_TEXT = "PBR session"
    BINDINGS = [
        Binding("ctrl+r", "run_trial", "Run"),
        Binding("m", "app.report", "Report"),
        Binding("g", "acceptance_map", "Acceptance map", show=False),   # the footer is full at 80 columns
        Binding("ctrl+f", "finish", "Finish"),
        Binding("h", "app.home", "Home bed", show=False),
        Binding("a", "app.abort", "Abort", show=False),
        Binding("down", "app.focus_next", "Next field", show=False),   # the forms' ↑↓ (Inputs ignore them)
        Binding("up", "app.focus_previous", "Previous field", show=False),
    ]

    def __init__(self) -> None:
        super().__init__()
        self.specimen: api.SpecimenInfo | None = None
        self.preview: Preview | None = None
        self.preview_texts: tuple[str, str] | None = None   # the inputs the full preview is of
        self.current_trial: int | None = None
        self.rows: list[dict] = []
        self.prediction: tuple[list[float], list[float]] | None = None
        self.theory_note = ""          # "(theory line: computing ...)" while it is
        self.trials_run = 0
        self.awaiting_response = False

    # ------------------------------------------------------------------------------- layout
    def body(self) -> ComposeResult:
        with ContentSwitcher(initial="specimen", id="session-views"):
            yield specimen_view()
            with Horizontal(id="plan"):
                yield trial_pane()
                with Vertical(id="plan-right"):
                    with Vertical(id="diagram-pane") as box:
                        box.border_title = "Responses: PGA (g) vs PGV/PGA (s)"
                        yield ResponseDiagram(id="session-diagram")
                    # big terminals: the live gauges stay beside the plan instead of replacing it
                    yield RunPanel(self.app.mechanics, id="run-side", classes="wide-only")
            yield RunPanel(self.app.mechanics, id="run")
        yield Static("", id="session-status")

    def on_mount(self) -> None:
        super().on_mount()
        self.app.add_listener(self._on_event)
        self.call_after_refresh(lambda: self.query_one("#spec-name", Input).focus())

    def on_unmount(self) -> None:
        self.app.remove_listener(self._on_event)

    @property
    def view(self) -> str:
        return self.query_one(ContentSwitcher).current or ""

    BIG = (140, 40)  # terminal size (columns, rows) from which the gauges sit beside the plan

    @property
    def big(self) -> bool:
        return self.has_class("-big")

    def on_resize(self, event) -> None:
        self.set_class(self.size.width >= self.BIG[0] and self.size.height >= self.BIG[1], "-big")
        if self.big and self.view == "run":
            self.show("plan")

    def show(self, view: str) -> None:
        if view == "run" and self.big:
            view = "plan"
        self.query_one(ContentSwitcher).current = view
        self.refresh_bindings()
        if view == "plan":
            self.query_one("#pga", Input).focus()

    # ------------------------------------------------------------------------------- specimen
    def _specimen_values(self) -> dict[str, str]:
        return {fid: self.query_one(f"#{fid}", Input).value for fid, *_ in SPECIMEN_FIELDS}

    def start_session(self) -> bool:
        spec, errors = parse_specimen(self._specimen_values())
        box = self.query_one("#specimen-errors", Static)
        if errors:
            box.update("\n".join(f"✗ {e}" for e in errors))
            return False
        assert spec is not None  # parse_specimen gave no error, so a specimen
        m = self.app.mechanics
        if spec.mass_kg > m.max_specimen_mass_kg:
            box.update(f"✗ Mass: {spec.mass_kg:g} kg exceeds the rig's {m.max_specimen_mass_kg:g} kg")
            return False
        box.update("")
        try:
            eng = self.app.replace_engine(session_name=spec.name)
        except Exception as exc:  # noqa: BLE001 - show why, keep the form
            box.update(f"✗ could not start the session: {exc}")
            return False
        self.specimen = spec
        for panel in self.query(RunPanel):
            panel.set_mass(spec.mass_kg)
        self.rows = _session_rows(eng)
        self.prediction = None
        self.theory_note = ""
        if spec.half_width_m and spec.half_height_m:
            self.theory_note = "  (theory line: computing ...)"
            self._predict(spec.half_width_m, spec.half_height_m)
        self._refresh_diagram()
        self.show("plan")
        self._update_preview()
        return True

    # ------------------------------------------------------------------------------- trial form
    def on_input_changed(self, event: Input.Changed) -> None:
        if event.input.id in ("pga", "kappa"):
            self._update_preview()

    def on_input_submitted(self, event: Input.Submitted) -> None:
        event.stop()
        if event.input.id and event.input.id.startswith("spec-"):
            self.start_session()
        elif event.input.id in ("pga", "kappa"):
            self.action_run_trial()

    def _texts(self) -> tuple[str, str]:
        return self.query_one("#pga", Input).value, self.query_one("#kappa", Input).value

    def _preview_of(self, texts: tuple[str, str], predict: bool) -> Preview:
        mass = self.specimen.mass_kg if self.specimen else 0.0
        return pulse_preview(*texts, self.app.config, gamma=self.app.gamma, mass_kg=mass,
                             dynamics=self.app.dynamics, step_m=self.app.step_m, predict=predict)

    def _update_preview(self) -> None:
        """The envelope's verdict at once; with an identified plant the schedule and its predicted
        fidelity (shaped steps: 20-120 ms here, several times that on a Pi) on a worker thread, so
        typing never waits for it."""
        texts = self._texts()
        predict = self.app.dynamics is not None
        self._show_preview(texts, self._preview_of(texts, predict=False), pending=predict)
        if predict:
            self._predict_fidelity(texts)

    @work(thread=True, exclusive=True, group="fidelity")
    def _predict_fidelity(self, texts: tuple[str, str]) -> None:
        p = self._preview_of(texts, predict=True)
        self.app.call_from_thread(self._show_preview, texts, p, False)

    def _show_preview(self, texts: tuple[str, str], p: Preview, pending: bool = False) -> None:
        if texts != self._texts():      # typed on meanwhile: a newer prediction is on its way
            return
        self.preview = p
        self.preview_texts = None if pending else texts
        self.query_one("#trial-preview", Static).update("\n".join(p.summary_lines()) if not p.errors
                                                        else "")
        verdict = verdict_text(p)
        if pending and p.ok:
            verdict.append("\npredicting the table's fidelity ...", "dim")
        self.query_one("#verdict", Static).update(verdict)
        self.query_one("#run-btn", Button).disabled = not p.ok
        d = self.query_one(ResponseDiagram)
        if p.ok or (p.amplitude_m is not None):
            d.set_pending((float(texts[1]), float(texts[0])))
        else:
            d.set_pending(None)
        for panel in self.query(RunPanel):
            panel.set_span(p.span_m)

    def on_button_pressed(self, event: Button.Pressed) -> None:
        event.stop()
        bid = event.button.id
        if bid == "start-session":
            self.start_session()
        elif bid == "run-btn":
            self.action_run_trial()
        elif bid == "finish-btn":
            self.action_finish()

    def action_run_trial(self) -> None:
        if self.view != "plan":
            return
        texts = self._texts()
        if self.preview_texts != texts:   # Run before the worker's prediction came: make it now
            self._show_preview(texts, self._preview_of(texts, predict=True))
        p = self.preview
        if p is None or not p.ok:
            self.notify("Fix the trial first: " + "; ".join((p.errors or p.violations) if p else ()),
                        severity="warning")
            return
        if self.app.moving():
            self.notify("The bed is moving.", severity="warning")
            return
        pga = float(self.query_one("#pga", Input).value)
        kappa = float(self.query_one("#kappa", Input).value)
        nominal = getattr(self.app.snapshot, "calibration_nominal", True)
        cmd = api.RunTrial(api.MotionRequest("pulse", pga_g=pga, pgv_pga_s=kappa),
                           self.specimen or api.SpecimenInfo(), accept_nominal=nominal,
                           accept_miss=p.miss is not None)   # the dialog below says the miss
        body = placement_message(self.specimen.name if self.specimen else "", pga, kappa, p,
                                 homed=self.app.snapshot.homed, nominal=nominal)

        def go(yes: bool | None) -> None:
            if yes:
                self._submit_trial(cmd)

        ask(self, ConfirmNoDefaultScreen("Place the PBR", body, go="Shake"), go)

    def _submit_trial(self, cmd: api.RunTrial) -> None:
        for panel in self.query(RunPanel):
            panel.reset(since=self.app.snapshot.t)
            panel.set_title(f"Preparing: {cmd.motion.describe()}")
        self.show("run")
        # the worker runs commands in order: Home (if needed) finishes before the trial starts,
        # and a failed homing makes the trial come back Refused.
        if not self.app.snapshot.homed:
            self.app.engine.submit(api.Home())
        self.app.engine.submit(cmd)

    def action_finish(self) -> None:
        if self.app.moving():
            self.notify("The bed is moving.", severity="warning")
            return
        folder = self._session_dir()

        def done(yes: bool | None) -> None:
            if yes:
                self.notify(f"Session saved in {folder}", title="Session finished", timeout=8)
                self.app.open_screen("home")

        self.app.push_screen(ConfirmScreen(
            "Finish the session?",
            f"{len(self.rows)} trial(s) are saved in\n{folder}\n\nOpen Results (s on Home) to see "
            f"them again.", go="Finish"), done)

    def action_acceptance_map(self) -> None:
        """Where this rig plays pulses, and how well, for the session's specimen (ui.screens.mapview)."""
        from shakebot_tui.ui.screens.mapview import MapScreen

        if self.view == "plan":
            self.app.push_screen(MapScreen(self.specimen.mass_kg if self.specimen else 0.0))

    def _session_dir(self) -> str:
        s = getattr(self.app.engine, "session", None)
        return str(getattr(s, "path", "") or self.app.snapshot.session_dir or "")

    # ------------------------------------------------------------------------------- engine events
    def _on_event(self, ev: Any) -> None:
        if isinstance(ev, api.Refused) and isinstance(ev.command, api.RunTrial):
            if self.view == "run":
                self.show("plan")
        elif isinstance(ev, api.TrialStarted):
            self.current_trial = ev.trial
            for panel in self.query(RunPanel):
                panel.start_trial(ev.trial, ev.motion, ev.desired, self.app.snapshot.t)
        elif isinstance(ev, api.Faulted) and self.view == "run":
            self.show("plan")
        elif isinstance(ev, api.TrialCompleted):
            self._trial_done(dict(ev.row), ev.report)

    def _trial_done(self, row: dict, report: Any = None) -> None:
        self.trials_run += 1
        self.rows = [r for r in self.rows if r.get("trial") != row.get("trial")] + [row]
        self._refresh_diagram()
        self.show("plan")
        if row.get("outcome") != "completed":
            self.notify(f"Trial {row.get('trial')} was {row.get('outcome')}: {row.get('reason', '')}",
                        severity="warning")
            return
        trial = int(row["trial"])
        desc = (f"pulse PGA {row.get('pga_g'):g} g, PGV/PGA {row.get('pgv_pga_s'):g} s"
                if row.get("motion_kind") == "pulse" else str(row.get("record", "")))
        ach = row.get("achieved_pga_g")
        hint = f"achieved PGA {ach:.3f} g" if isinstance(ach, float) else ""
        quality = row.get("run_quality")
        if quality:
            hint += ("; " if hint else "") + f"run quality {quality}"
            if str(quality).startswith("flagged"):
                self.notify(f"Trial {trial}: the bed did not reproduce the target ({quality})",
                            severity="warning", timeout=10)
        sim = report.get("specimen_response") if isinstance(report, dict) else None
        if sim and getattr(self.app.rig, "simulated", False):
            hint += (("\n" if hint else "") + f"The simulated rock {sim} (press {sim[0]} to record it; "
                     "on a real table, look at the rock).")
        self.awaiting_response = True

        def answered(resp: str | None) -> None:
            self.awaiting_response = False
            resp = resp or "unknown"
            self.app.engine.submit(api.SetResponse(trial, resp))
            for r in self.rows:
                if r.get("trial") == trial:
                    r["response"] = resp
            if self.app.last_row is not None and self.app.last_row.get("trial") == trial:
                self.app.last_row["response"] = resp
            self._refresh_diagram()
            self.query_one("#pga", Input).focus()

        self.app.push_screen(ResponseScreen(trial, desc, hint), answered)

    @work(thread=True, exclusive=True, group="prediction")
    def _predict(self, b: float, h: float) -> None:
        """The Housner overturning boundary for this block (analysis.prediction; ~1 s of physics)."""
        try:
            from shakebot_tui.analysis.prediction import rocking_prediction

            ks = [0.02 * (0.4 / 0.02) ** (i / 15) for i in range(16)]
            band = rocking_prediction(b, h, ks, pga_max_g=2.0)
        except Exception:  # noqa: BLE001 - no theory line, the session goes on
            self.app.call_from_thread(self._set_prediction, None)
            return
        pts = [(k, float(a)) for k, a in zip(ks, band.pga_g) if a == a]
        self.app.call_from_thread(self._set_prediction, ([p[0] for p in pts], [p[1] for p in pts]) if pts else None)

    def _set_prediction(self, pred: tuple[list[float], list[float]] | None) -> None:
        self.prediction = pred
        self.theory_note = "" if pred else "  (no theory line for this block)"
        self._refresh_diagram()

    def _refresh_table(self) -> None:
        table = self.query_one("#trial-table", DataTable)
        if not table.columns:
            table.add_columns("#", "PGA g", "PGV/PGA s", "response")
        table.clear()
        for r in reversed(self.rows):
            table.add_row(*trial_table_row(r))

    def _refresh_diagram(self) -> None:
        self._refresh_table()
        terms = diagram_terms(self.rows)
        pts = diagram_points(self.rows, terms)
        boundary = fit_boundary(pts)
        self.query_one(ResponseDiagram).set_data(pts, boundary=boundary, prediction=self.prediction)
        n_t = sum(p.response == "toppled" for p in pts)
        n_b = sum(p.response == "balanced" for p in pts)
        self._status(f"{len(self.rows)} trial(s): {n_t} toppled, {n_b} balanced"
                     + (f", plotted at {terms} PGA" if pts else "")
                     + ("" if boundary else "  (fit once both outcomes are seen)") + self.theory_note)

    def _status(self, text: str) -> None:
        spec = f"{self.specimen.name} ({self.specimen.mass_kg:g} kg) │ " if self.specimen else ""
        self.query_one("#session-status", Static).update(spec + text + "  │ m: last report")

    # ------------------------------------------------------------------------------- telemetry
    def on_telemetry(self, snap: TelemetrySnapshot) -> None:
        if self.view in ("run", "plan") and snap.state.value == "homing":
            for panel in self.query(RunPanel):
                panel.set_title("Homing first: seeking the left switch (x = 0 there) ...")
        if self.view == "run" or snap.state in MOVING or self.big:
            traces = self.app.engine.telemetry.traces() if snap.state in MOVING else None
            for panel in self.query(RunPanel):
                if panel.display:
                    panel.update(snap, traces)

    def check_action(self, action: str, parameters: tuple) -> bool | None:
        """Run / finish / report only where they make sense (hidden from the footer elsewhere)."""
        if action in ("run_trial", "finish"):
            return self.view == "plan"
        return True

    def action_back(self) -> None:
        if self.view == "plan" and not self.app.moving():
            self.action_finish()
            return
        super().action_back()


def _session_rows(engine: Any) -> list[dict]:
    s = getattr(engine, "session", None)
    if s is None:
        return []
    r = s.rows
    return [dict(x) for x in (r() if callable(r) else r)]


__all__ = ["SessionScreen"]
