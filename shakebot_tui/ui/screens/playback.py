"""Record playback: pick an accelerogram (.AT2 / .csv / .txt), see its source peaks and trace,
choose scale / fit / time scale, see the planner's verdict on the commanded trace (the engine's,
for the calibration's gamma), run it."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from rich.text import Text
from textual import work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.widgets import Button, Checkbox, ContentSwitcher, DirectoryTree, Input, Label, Static

from drivers.rigconfig import G
from shakebot_tui.ui.text import before_shaking
from shakebot_tui.engine import api
from shakebot_tui.engine.api import MOVING, TelemetrySnapshot
from shakebot_tui.experiments.iterate import IterationError, IterationResult
from shakebot_tui.ui.iteration import DEFAULT_PASSES, ConsoleIteration, summary
from shakebot_tui.ui.preview import Preview, motion_preview, parse_number
from shakebot_tui.ui.screens.base import ConsoleScreen
from shakebot_tui.ui.screens.modals import ConfirmNoDefaultScreen, ask
from shakebot_tui.ui.widgets.records import RecordTree, default_record_dir, record_places
from shakebot_tui.ui.widgets.runpanel import RunPanel
from shakebot_tui.ui.widgets.trace import Series, TracePlot

class PlaybackScreen(ConsoleScreen):
    TITLE_TEXT = "Play record"
    BINDINGS = [Binding("ctrl+r", "run_record", "Run"), Binding("ctrl+t", "iterate_record", "Iterate"),
                Binding("backspace", "folder_up", "Up a folder", show=False),
                Binding("ctrl+o", "next_place", "Other folder", show=False),
                Binding("m", "app.report", "Report"), Binding("a", "app.abort", "Abort", show=False)]

    def __init__(self, root: str | Path | None = None) -> None:
        super().__init__()
        self.root = Path(root) if root else None
        self.record_path: Path | None = None
        self.acc: Any = None
        self.traj: Any = None
        self.ok = False
        self.miss: str | None = None
        self.plans = 0
        self.iteration: ConsoleIteration | None = None
        self.iteration_result: IterationResult | None = None
        self.mass_kg = 0.0                 # the specimen's mass field, kg

    def body(self) -> ComposeResult:
        root = self.root or default_record_dir(self.app.data_dir)
        with ContentSwitcher(initial="pick", id="playback-views"):
            with Horizontal(id="pick"):
                with Vertical(id="record-tree-pane"):
                    yield Input(str(root), placeholder="folder with records", id="record-dir",
                                compact=True)
                    yield Label("⌫ up a folder, ^o other folders", classes="hint")
                    yield RecordTree(root, id="record-tree")
                with Vertical(id="record-pane"):
                    yield Static("Choose a record (.AT2, .csv, .txt) on the left.", id="record-info")
                    with Horizontal(classes="field"):
                        yield Label("scale", classes="short")
                        yield Input("1", id="rec-scale", compact=True, classes="short-input")
                        yield Checkbox("fit: off", id="rec-fit", compact=True)
                    with Horizontal(classes="field"):   # a row of its own: 80 columns fit both
                        yield Label("time scale λ", classes="short")
                        yield Input("1", id="rec-lambda", compact=True, classes="short-input")
                        yield Label(" specimen kg", classes="short")
                        yield Input("0", id="rec-mass", compact=True, classes="short-input")
                    yield TracePlot(unit="g", title="source", id="record-trace")
                    yield TracePlot(unit="mm", title="table", id="command-trace")
                    yield Static("", id="record-verdict")
                    with Horizontal(classes="trial-buttons"):
                        yield Button("Run (ctrl+r)", id="rec-run", variant="success", compact=True,
                                     disabled=True)
                        yield Button("Iterate (ctrl+t)", id="rec-iterate", compact=True, disabled=True)
                        yield Label("passes ", classes="short")
                        yield Input(str(DEFAULT_PASSES), id="rec-passes", compact=True, classes="short-input")
            yield RunPanel(self.app.mechanics, id="run")

    def on_mount(self) -> None:
        super().on_mount()
        self.app.add_listener(self._on_event)
        self.call_after_refresh(lambda: self.query_one(RecordTree).focus())

    def on_unmount(self) -> None:
        self.app.remove_listener(self._on_event)

    @property
    def view(self) -> str:
        return self.query_one(ContentSwitcher).current or ""

    # ------------------------------------------------------------------------------- picking
    def on_input_submitted(self, event: Input.Submitted) -> None:
        event.stop()
        if event.input.id == "record-dir":
            p = Path(event.value).expanduser()
            if not p.is_dir():
                self.notify(f"{p} is not a folder", severity="warning")
                return
            self.go_to(p)
        else:
            self.action_run_record()

    def go_to(self, folder: Path) -> None:
        """Show `folder` in the picker (and its path in the folder field)."""
        self.query_one(RecordTree).path = folder
        self.query_one("#record-dir", Input).value = str(folder)

    def action_folder_up(self) -> None:
        """Backspace on the picker: the folder above (the tree alone cannot leave its root)."""
        if not isinstance(self.app.focused, RecordTree):
            return
        here = Path(self.query_one(RecordTree).path).resolve()
        if here.parent != here:
            self.go_to(here.parent)

    def action_next_place(self) -> None:
        """ctrl+o: the next of the usual record folders (record_places), the shipped ones included."""
        places = record_places(self.app.data_dir)
        here = Path(self.query_one(RecordTree).path).resolve()
        idx = next((i for i, p in enumerate(places) if p.resolve() == here), -1)
        self.go_to(places[(idx + 1) % len(places)])

    def on_directory_tree_file_selected(self, event: DirectoryTree.FileSelected) -> None:
        event.stop()
        self.open_record(Path(event.path))

    def open_record(self, path: Path) -> None:
        """Read the record (on a worker thread) and plan it with the current settings."""
        self.record_path = path
        self.query_one("#record-info", Static).update(f"reading {path.name} ...")
        self._read(path)

    @work(thread=True, exclusive=True, group="record")
    def _read(self, path: Path) -> None:
        from shakebot_tui.motion.records import read_record

        try:
            acc = read_record(path)
        except (ValueError, OSError) as exc:
            self.app.call_from_thread(self._show_error, str(exc))
            return
        self.app.call_from_thread(self._record_loaded, acc)

    def _show_error(self, text: str) -> None:
        self.acc = None
        self.ok = False
        self.query_one("#record-info", Static).update(Text(f"✗ {text}", "bold red"))
        self.query_one("#rec-run", Button).disabled = True

    def _record_loaded(self, acc: Any) -> None:
        from shakebot_tui.motion.processing import source_peaks

        self.acc = acc
        pk = source_peaks(acc)
        info = Text()
        info.append(f"{acc.name}", "bold")
        info.append(f"  {acc.npts} pts, dt {acc.dt:g} s, {acc.duration_s:.1f} s ({acc.units})\n")
        info.append(f"source PGA {pk['source_pga_g']:.3f} g  PGV {pk['source_pgv_mps']:.3f} m/s  "
                    f"PGD {pk['source_pgd_m'] * 1000:.1f} mm")
        self.query_one("#record-info", Static).update(info)
        self.query_one("#record-trace", TracePlot).set_series(
            [Series("acceleration", acc.t, acc.acc_mps2 / G, "cyan")])
        self.replan()

    # ------------------------------------------------------------------------------- settings
    def on_input_changed(self, event: Input.Changed) -> None:
        if event.input.id in ("rec-scale", "rec-lambda", "rec-mass"):
            self.replan()

    def on_checkbox_changed(self, event: Checkbox.Changed) -> None:
        event.checkbox.label = "fit: on (largest scale that passes)" if event.value else "fit: off"
        self.query_one("#rec-scale", Input).disabled = event.value
        self.replan()

    def settings(self) -> tuple[float | None, bool, float | None, list[str]]:
        fit = self.query_one("#rec-fit", Checkbox).value
        errs = []
        scale: float | None = 1.0
        if not fit:
            scale, e = parse_number(self.query_one("#rec-scale", Input).value, "scale", "x", hi=100.0)
            if e:
                errs.append(e)
        lam, e = parse_number(self.query_one("#rec-lambda", Input).value, "time scale λ", "(model 1:λ)",
                              hi=1000.0)
        if e:
            errs.append(e)
        mass, e = parse_number(self.query_one("#rec-mass", Input).value, "specimen mass", "kg", lo=0.0,
                               hi=self.app.mechanics.max_specimen_mass_kg, lo_open=False)
        if e:
            errs.append(e)
        self.mass_kg = mass if mass is not None else 0.0
        return scale, fit, lam, errs

    def replan(self) -> None:
        if self.acc is None:
            return
        scale, fit, lam, errs = self.settings()
        if errs:
            self._verdict(Text("\n".join(f"✗ {e}" for e in errs), "bold red"), False)
            return
        try:
            req = self.request()
        except ValueError as exc:
            self._verdict(Text(f"✗ {exc}", "bold red"), False)
            return
        if req is not None:
            self._plan(req, self.app.gamma, self.mass_kg)

    @work(thread=True, exclusive=True, group="plan")
    def _plan(self, req: api.MotionRequest, gamma: float, mass_kg: float) -> None:
        """The engine's plan of `req` (motion.plan), for the calibration's gamma and the specimen's
        mass (the motor's torque limit depends on it)."""
        p = motion_preview(req, self.app.config, gamma=gamma, mass_kg=mass_kg, dynamics=self.app.dynamics,
                           step_m=self.app.step_m)
        self.app.call_from_thread(self._planned, p)

    def _planned(self, p: Preview) -> None:
        if p.plan is None:
            self._verdict(Text("\n".join(f"✗ {e}" for e in p.errors), "bold red"), False)
            return
        self.plans += 1
        plan = p.plan
        traj = self.traj = plan.desired
        meta = traj.meta
        self.query_one("#command-trace", TracePlot).set_series(
            [Series("commanded x", plan.commanded.t, plan.commanded.x * 1000.0, "yellow")])
        t = Text()
        t.append(f"table: PGA {meta.get('pga_g', math.nan):.3f} g  PGV {meta.get('pgv_mps', math.nan):.3f} "
                 f"m/s  PGD {meta.get('pgd_m', math.nan) * 1000:.1f} mm  scale x{plan.scale:.3g}"
                 f"  {traj.duration_s:.1f} s\n")
        self.miss = p.miss
        if p.ok:
            t.append("✓ envelope passes", "bold green")
            if p.predicted:
                t.append(f"  {p.predicted}", "yellow" if p.miss else "green")
            if p.miss:
                t.append(f"\n⚠ {p.miss}: Play asks you to accept it", "bold yellow")
        else:
            t.append("✗ envelope fails: ", "bold red")
            t.append("; ".join(p.violations), "red")
        if plan.max_request_scale is not None:
            t.append(f"   largest scale that fits: x{plan.max_request_scale:.3g}")
        self._verdict(t, p.ok)
        self.query_one(RunPanel).set_span(p.span_m)

    def _verdict(self, text: Text, ok: bool) -> None:
        self.ok = ok
        self.query_one("#record-verdict", Static).update(text)
        self.query_one("#rec-run", Button).disabled = not ok
        self.query_one("#rec-iterate", Button).disabled = not ok

    # ------------------------------------------------------------------------------- running
    def on_button_pressed(self, event: Button.Pressed) -> None:
        event.stop()
        if event.button.id == "rec-run":
            self.action_run_record()
        elif event.button.id == "rec-iterate":
            self.action_iterate_record()

    def request(self) -> api.MotionRequest | None:
        scale, fit, lam, errs = self.settings()
        if errs or self.record_path is None or scale is None or lam is None:  # no error: both parsed
            return None
        return api.MotionRequest("record", record_path=str(self.record_path),
                                 scale=1.0 if fit else scale, fit=fit, time_scale=lam)

    def action_run_record(self) -> None:
        if self.view != "pick":
            return
        req = self.request()
        if req is None or not self.ok:
            self.notify("Choose a record whose motion passes the envelope first.", severity="warning")
            return
        if self.app.moving():
            self.notify("The bed is moving.", severity="warning")
            return
        snap = self.app.snapshot
        nominal = snap.calibration_nominal
        first = before_shaking(homed=snap.homed, nominal=nominal)
        miss = self.miss
        body = (f"Play {req.describe()} ({self.traj.duration_s:.1f} s)." + (f"\n{first}" if first else "")
                + (f"\n\nThe table is {miss}. Shaking accepts that; the prediction is recorded." if miss else "")
                + "\n\nKeep clear of the table. F1 or Esc Esc stops it at once.")
        cmd = api.RunTrial(req, api.SpecimenInfo(mass_kg=self.mass_kg), accept_nominal=nominal,
                           accept_miss=miss is not None)

        def go(yes: bool | None) -> None:
            if yes:
                try:
                    self.app.use_default_session()
                except Exception as exc:  # noqa: BLE001 - say why, play nothing
                    self.notify(f"Cannot start the record: {exc}", severity="error")
                    return
                panel = self.query_one(RunPanel)
                panel.reset(since=self.app.snapshot.t)
                panel.set_title(f"Preparing: {req.describe()}")
                self.query_one(ContentSwitcher).current = "run"
                if not self.app.snapshot.homed:
                    self.app.engine.submit(api.Home())
                self.app.engine.submit(cmd)

        ask(self, ConfirmNoDefaultScreen("Play the record", body, go="Shake"), go)

    def _on_event(self, ev: Any) -> None:
        if self.iteration is not None:
            got = self.iteration.on_event(ev)
            if got is not False:
                self._after_pass(self.iteration, got)
            if isinstance(ev, api.TrialStarted):
                self.query_one(RunPanel).start_trial(ev.trial, ev.motion, ev.desired, self.app.snapshot.t)
            return
        if isinstance(ev, api.TrialStarted):
            self.query_one(RunPanel).start_trial(ev.trial, ev.motion, ev.desired, self.app.snapshot.t)
        elif isinstance(ev, api.TrialCompleted):
            row = ev.row
            self.query_one(ContentSwitcher).current = "pick"
            ach = row.get("achieved_pga_g")
            q = row.get("run_quality")
            self.notify(f"Trial {row.get('trial')} {row.get('outcome')}"
                        + (f": achieved PGA {ach:.3f} g" if isinstance(ach, float) else "")
                        + (f", run quality {q}" if q else "") + "  (m: report)", timeout=8,
                        severity="warning" if str(q).startswith("flagged") else "information")
        elif isinstance(ev, api.Refused) and isinstance(ev.command, api.RunTrial):
            self.query_one(ContentSwitcher).current = "pick"

    # ------------------------------------------------------------------------------- iterating
    def action_iterate_record(self) -> None:
        """Drive iteration of the chosen record (ui.iteration), after a confirmation with no default."""
        if self.view != "pick" or self.iteration is not None:
            return
        req = self.request()
        if req is None or not self.ok:
            self.notify("Choose a record whose motion passes the envelope first.", severity="warning")
            return
        if self.app.dynamics is None:
            self.notify("Drive iteration needs the identified plant: run the calibration wizard's Table "
                        "dynamics step (or `shakebot calibrate identify`) first.", severity="warning")
            return
        passes, err = parse_number(self.query_one("#rec-passes", Input).value, "passes", "passes", lo=1.0,
                                   lo_open=False, hi=20.0)
        if err or passes is None or passes != int(passes):
            self.notify(err or "passes: a whole number of passes in [1, 20]", severity="warning")
            return
        if self.app.moving():
            self.notify("The bed is moving.", severity="warning")
            return
        body = (f"Iterate the drive of {req.describe()}: up to {int(passes)} passes of "
                f"{self.traj.duration_s:.1f} s, until PGA is within 2 % and the RMS error within 10 %."
                + ("\nThe bed is not homed: it will home first." if not self.app.snapshot.homed else "") + "\n\n"
                "Every pass shakes the bed. Fix a glued or dummy specimen, not the rock under test.\n"
                "Keep clear of the table. F1 or Esc Esc stops it at once.")
        ask(self, ConfirmNoDefaultScreen("Drive iteration", body, go="Iterate"),
            lambda yes: self._start_iteration(req, int(passes)) if yes else None)

    def _start_iteration(self, req: api.MotionRequest, passes: int) -> None:
        try:
            self.app.use_default_session()
            run = ConsoleIteration.create(self.app, req, passes, submit=self.app.engine.submit,
                                          report=lambda text: self.query_one(RunPanel).set_title(text),
                                          done=self._iteration_done)
        except (IterationError, RuntimeError) as exc:
            self.notify(f"Cannot iterate: {exc}", severity="error")
            return
        self.iteration, self.iteration_result = run, None
        self.query_one(RunPanel).reset(since=self.app.snapshot.t)
        self.query_one(ContentSwitcher).current = "run"
        if not self.app.snapshot.homed:
            self.app.engine.submit(api.Home())
        run.start()

    @work(thread=True, exclusive=True, group="iterate")
    def _after_pass(self, run: ConsoleIteration, row: dict[str, Any] | None) -> None:
        more = run.after(row)
        self.app.call_from_thread(run.next_or_done, more)

    def _iteration_done(self, res: IterationResult) -> None:
        self.iteration, self.iteration_result = None, res
        self.query_one(ContentSwitcher).current = "pick"
        self.notify(summary(res), timeout=12, severity="information" if res.converged else "warning")

    def on_telemetry(self, snap: TelemetrySnapshot) -> None:
        if self.view == "run" or snap.state in MOVING:
            traces = self.app.engine.telemetry.traces() if snap.state in MOVING else None
            self.query_one(RunPanel).update(snap, traces)
