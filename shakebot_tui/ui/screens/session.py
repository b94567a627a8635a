"""The PBR session: specimen form, trial form with live envelope check, place-the-PBR confirmation,
live gauges while it shakes, toppled/balanced/skip, and the response diagram after every trial."""

from __future__ import annotations

from typing import Any

from rich.text import Text
from textual import work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.widgets import Button, ContentSwitcher, DataTable, Input, Label, Static


from shakebot_tui.engine import api
from shakebot_tui.engine.api import TelemetrySnapshot
from shakebot_tui.ui.boundary import diagram_points, fit_boundary
from shakebot_tui.ui.preview import Preview, parse_number, pulse_preview
from shakebot_tui.ui.screens.base import ConsoleScreen
from shakebot_tui.ui.screens.modals import ConfirmScreen, ResponseScreen
from shakebot_tui.engine.api import MOVING
from shakebot_tui.ui.widgets.diagram import ResponseDiagram
from shakebot_tui.ui.widgets.number import NumberInput
from shakebot_tui.ui.widgets.runpanel import RunPanel

SPECIMEN_FIELDS = (
    ("spec-name", "Name", "e.g. granite-A", ""),
    ("spec-mass", "Mass (kg)", "0 to 2", "0.5"),
    ("spec-yaw", "Yaw (deg)", "orientation on the bed", "0"),
    ("spec-b", "Half-width b (mm)", "optional, for theory", ""),
    ("spec-h", "Half-height h (mm)", "optional, for theory", ""),
)


def field_row(fid: str, label: str, placeholder: str, value: str, *, number: bool = False) -> Horizontal:
    """A labelled field; number=True: a NumberInput, so the screen's letter keys work from it."""
    cls = NumberInput if number else Input
    return Horizontal(Label(label), cls(value=value, placeholder=placeholder, id=fid, compact=True),
                      classes="field")


def parse_specimen(values: dict[str, str]) -> tuple[api.SpecimenInfo | None, list[str]]:
    """The specimen form -> SpecimenInfo, or the list of problems (each names the field)."""
    errors: list[str] = []
    name = values.get("spec-name", "").strip()
    if not name:
        errors.append("Name: give the specimen a name (it names the session folder)")
    mass, e = parse_number(values.get("spec-mass", ""), "Mass", "kg", lo=0.0, lo_open=False, hi=500.0)
    if e:
        errors.append(e)
    yaw, e = parse_number(values.get("spec-yaw", "") or "0", "Yaw", "deg", lo=-360.0, lo_open=False,
                          hi=360.0)
    if e:
        errors.append(e)
    geo: list[float | None] = []  # b, h in m (None: not given)
    for fid, label in (("spec-b", "Half-width b"), ("spec-h", "Half-height h")):
        txt = values.get(fid, "").strip()
        if not txt:
            geo.append(None)
            continue
        v, e = parse_number(txt, label, "mm", hi=5000.0)
        if e:
            errors.append(e)
        geo.append(None if v is None else v / 1000.0)
    if (geo[0] is None) != (geo[1] is None) and not errors:
        errors.append("give both b and h (or neither) for the rocking prediction")
    if errors:
        return None, errors
    assert mass is not None and yaw is not None  # parse_number gave no error, so a value
    try:
        return api.SpecimenInfo(name=name, mass_kg=mass, yaw_deg=yaw, half_width_m=geo[0],
                                half_height_m=geo[1]), []
    except ValueError as exc:
        return None, [str(exc)]


def verdict_text(p: Preview) -> Text:
    t = Text()
    if p.errors:
        for e in p.errors:
            t.append(f"✗ {e}\n", "bold red")
        return t
    if p.ok:
        t.append("✓ envelope passes", "bold green")
    else:
        t.append("✗ envelope fails\n", "bold red")
        for v in p.violations:
            t.append(f"  {v}\n", "red")
    if p.max_pga_g is not None:
        t.append(f"\nlargest PGA at this PGV/PGA: {p.max_pga_g:.3f} g", "bold" if not p.ok else "")
    return t


class SessionScreen(ConsoleScreen):
    TITLE_TEXT = "PBR session"
    BINDINGS = [
        Binding("ctrl+r", "run_trial", "Run trial"),
        Binding("m", "app.report", "Last report"),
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
        self.current_trial: int | None = None
        self.rows: list[dict] = []
        self.prediction: tuple[list[float], list[float]] | None = None
        self.trials_run = 0
        self.awaiting_response = False

    # ------------------------------------------------------------------------------- layout
    def body(self) -> ComposeResult:
        with ContentSwitcher(initial="specimen", id="session-views"):
            with Vertical(id="specimen"):
                with Vertical(id="specimen-form", classes="form-box") as box:
                    box.border_title = "Specimen: the rock on the bed"
                    for fid, label, ph, val in SPECIMEN_FIELDS:
                        yield field_row(fid, label, ph, val)
                    yield Static("", id="specimen-errors", classes="field-error")
                    yield Static("Tab / ↑↓ move between fields. The trials are saved under "
                                 "sessions/<date>-<name>/ in the data folder; an existing session "
                                 "with that name is resumed.", classes="dim")
                    with Horizontal(classes="trial-buttons"):
                        yield Button("Start session (Enter)", id="start-session", variant="primary",
                                     compact=True)
            with Horizontal(id="plan"):
                with Vertical(id="trial-pane", classes="form-box") as box:
                    box.border_title = "Next trial: cosine pulse"
                    yield field_row("pga", "PGA (g)", "e.g. 0.3", "0.3", number=True)
                    yield field_row("kappa", "PGV/PGA (s)", "e.g. 0.1", "0.1", number=True)
                    yield Static("", id="trial-preview")
                    yield Static("", id="verdict")
                    with Horizontal(classes="trial-buttons"):
                        yield Button("Run (Enter)", id="run-btn", variant="success", compact=True)
                        yield Button("Finish", id="finish-btn", compact=True)
                    yield DataTable(id="trial-table", cursor_type="row", zebra_stripes=True)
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
        if spec.half_width_m and spec.half_height_m:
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

    def _update_preview(self) -> None:
        mass = self.specimen.mass_kg if self.specimen else 0.0
        p = pulse_preview(self.query_one("#pga", Input).value, self.query_one("#kappa", Input).value,
                          self.app.mechanics, gamma=self.app.gamma, mass_kg=mass)
        self.preview = p
        self.query_one("#trial-preview", Static).update("\n".join(p.summary_lines()) if not p.errors
                                                        else "")
        self.query_one("#verdict", Static).update(verdict_text(p))
        self.query_one("#run-btn", Button).disabled = not p.ok
        d = self.query_one(ResponseDiagram)
        if p.ok or (p.amplitude_m is not None):
            d.set_pending((float(self.query_one("#kappa", Input).value),
                           float(self.query_one("#pga", Input).value)))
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
                           self.specimen or api.SpecimenInfo(), accept_nominal=nominal)
        snap = self.app.snapshot
        assert p.amplitude_m is not None  # a pulse preview that passed has its amplitude
        body = (f"Place the PBR '{self.specimen.name if self.specimen else ''}' on the bed, upright, "
                f"then confirm.\n\nMotion: pulse PGA {pga:g} g, PGV/PGA {kappa:g} s "
                f"(A {p.amplitude_m * 1000:.1f} mm, {p.duration_s:.2f} s).")
        if not snap.homed:
            body += "\nThe bed is not homed: it will home first."
        if nominal:
            body += "\nNo calibration saved: the nominal calibration will be used."
        body += "\n\nKeep clear of the table. F1 or Esc Esc stops it at once."

        def go(yes: bool | None) -> None:
            if yes:
                self._submit_trial(cmd)

        self.app.push_screen(ConfirmScreen("Place the PBR", body, go="Shake"), go)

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
                panel.reset(since=self.app.snapshot.t)
                panel.set_title(f"Trial {ev.trial}: {ev.motion.describe()}  (a: abort, F1: e-stop)")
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
            return
        pts = [(k, float(a)) for k, a in zip(ks, band.pga_g) if a == a]
        if pts:
            self.app.call_from_thread(self._set_prediction, ([p[0] for p in pts], [p[1] for p in pts]))

    def _set_prediction(self, pred: tuple[list[float], list[float]]) -> None:
        self.prediction = pred
        self._refresh_diagram()

    def _refresh_table(self) -> None:
        table = self.query_one("#trial-table", DataTable)
        if not table.columns:
            table.add_columns("#", "PGA g", "PGV/PGA s", "response")
        table.clear()
        for r in reversed(self.rows):
            # an aborted trial has no answer (its row says 'unknown'): say what happened instead
            resp = "aborted" if r.get("outcome") == "aborted" else (r.get("response") or "-")
            style = {"toppled": "bold red", "balanced": "bold green"}.get(resp, "dim")
            table.add_row(str(r.get("trial", "")), _num(r.get("pga_g")), _num(r.get("pgv_pga_s")),
                          Text(resp, style))

    def _refresh_diagram(self) -> None:
        self._refresh_table()
        pts = diagram_points(self.rows)
        boundary = fit_boundary(pts)
        self.query_one(ResponseDiagram).set_data(pts, boundary=boundary, prediction=self.prediction)
        n_t = sum(p.response == "toppled" for p in pts)
        n_b = sum(p.response == "balanced" for p in pts)
        self._status(f"{len(self.rows)} trial(s): {n_t} toppled, {n_b} balanced"
                     + ("" if boundary else "  (fit once both outcomes are seen)"))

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


def _num(v: Any) -> str:
    return f"{v:.3g}" if isinstance(v, (int, float)) and not isinstance(v, bool) else "-"


def _session_rows(engine: Any) -> list[dict]:
    s = getattr(engine, "session", None)
    if s is None:
        return []
    r = s.rows
    return [dict(x) for x in (r() if callable(r) else r)]


__all__ = ["SessionScreen", "parse_specimen"]
