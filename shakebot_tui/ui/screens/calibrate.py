"""Calibration wizard: intrinsics, step resolution, perception scale sigma, velocity factor gamma
and the table's dynamics as guided steps (progress, live message, value and residuals, accept /
redo), then save the record.

Each procedure runs in the engine (the rig's only owner) as an `api.Calibrate` command: the header
shows CALIBRATING, the e-stop and every interlock fault it as in a trial, and the screen follows
its CalibrationProgress / CalibrationDone events."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical, VerticalScroll
from textual.widgets import Button, ProgressBar, Static

from shakebot_tui.engine import api
from shakebot_tui.engine.api import MOVING
from shakebot_tui.ui.screens.base import ConsoleScreen


@dataclass(frozen=True)
class CalStep:
    key: str                 # the procedure name run_calibration knows
    title: str
    help: str


STEPS = (
    CalStep("intrinsics", "1. Camera intrinsics",
            "Chessboard/ChArUco views -> focal length, centre, distortion."),
    CalStep("steps", "2. Step resolution",
            "Homes, then drives switch to switch counting steps."),
    CalStep("sigma", "3. Perception scale σ",
            "Random positions: step count vs the camera's tag displacement."),
    CalStep("gamma", "4. Velocity factor γ",
            "Random half-cosine moves: desired vs tag-measured displacement."),
    CalStep("identify", "5. Table dynamics",
            "A 12 s sine sweep (2-85 Hz) read by the accelerometer: resonance, damping, lag, backlash. "
            "Every motion is then compensated. Use a glued or dummy specimen."),
)


def _rms_mm(fit: Any) -> float:
    r = getattr(fit, "rms_m", math.nan)
    return float(r() if callable(r) else r) * 1e3


def _camera_text(check: Any, camera: bool = True) -> str:
    """The camera's switch distance beside the rig file's, or why it was not cross-checked (no
    camera, or no calibrated intrinsics to measure with)."""
    if check is None:
        return "; switch distance not cross-checked by the camera " + (
            "(Accept the camera intrinsics first, then Redo this step)" if camera else "(no camera)")
    s = f"; switch distance by the camera {check.camera_m * 1e3:.2f} mm ({check.deviation * 100:+.2f} %)"
    return s + (" CHECK IT: see the warning" if check.warning else "")


def run_text(key: str, run: Any, nominal_step_m: float, *, camera: bool = True) -> str:
    """The measured value of one procedure with its residuals, in words (camera: the rig has one)."""
    if key == "intrinsics":
        f = run.intrinsics.fit
        return (f"fx {f.fx:.1f} px, fy {f.fy:.1f} px; reprojection rms {f.rms_px:.3f} px "
                f"over {f.views} views")
    if key == "steps":
        fit = run.travel.fit()
        v = fit.value
        return (f"step {v * 1e6:.4f} µm ({(v / nominal_step_m - 1) * 100:+.3f} % vs nominal); "
                f"passes {', '.join(f'{c:.1f}' for c in run.travel.corrected or run.travel.counts)} steps"
                + _camera_text(run.travel.camera, camera))
    if key == "identify":
        m = run.identify.model
        return (f"{m.natural_freq_hz:.1f} Hz, damping {m.damping_ratio:.3f}, lag {m.lag_s * 1e3:.1f} ms, "
                f"backlash {m.backlash_m * 1e6:.0f} µm; coherence {m.coherence:.2f} to {m.band_hz[1]:.0f} Hz, "
                f"misfit {m.residual:.1%}")
    fit = (run.sigma if key == "sigma" else run.gamma).fit()
    name = "σ" if key == "sigma" else "γ"
    s = f"{name} = {fit.value:.5f}; residual rms {_rms_mm(fit):.3f} mm over {fit.samples} samples"
    if fit.rejected:
        s += f" ({fit.rejected} rejected)"
    return s


class StepPanel(Vertical):
    def __init__(self, step: CalStep, available: bool = True) -> None:
        super().__init__(classes="cal-step", id=f"cal-{step.key}")
        self.step = step
        self.available = available
        self.run: Any = None      # the CalibrationRun of the last attempt
        self.accepted = False

    def compose(self) -> ComposeResult:
        self.border_title = self.step.title
        yield Static(self.step.help, classes="dim")
        with Horizontal():
            yield ProgressBar(total=1.0, show_eta=False, id=f"prog-{self.step.key}")
            yield Button("Run", id=f"run-{self.step.key}", compact=True, variant="primary",
                         disabled=not self.available)
            yield Button("Accept", id=f"accept-{self.step.key}", compact=True, variant="success",
                         disabled=True)
            yield Button("Redo", id=f"redo-{self.step.key}", compact=True, disabled=True)
        yield Static("not available in this build" if not self.available else "not run yet",
                     classes="cal-live", id=f"live-{self.step.key}")


class CalibrationScreen(ConsoleScreen):
    """Each step is an engine Calibrate(step, base=<working record>) command (nothing saved by the
    engine): accepting a step makes its record the working one (so sigma uses the
    accepted step size and intrinsics, gamma the accepted sigma); Save writes the working record."""

    TITLE_TEXT = "Calibrate"
    BINDINGS = [Binding("a", "stop", "Stop step"), Binding("ctrl+s", "save", "Save record")]

    def __init__(self, settings: Any = None) -> None:
        super().__init__()
        self.settings = settings
        self.running: str | None = None
        self.saved: Any = None
        self.working: Any = None   # the record the next step builds on
        self.unsaved = False       # accepted values that Save has not written yet

    def body(self) -> ComposeResult:
        with VerticalScroll(id="cal-body"):
            yield Static("", id="cal-base")
            for s in STEPS:
                yield StepPanel(s)
            with Horizontal(classes="trial-buttons"):
                yield Button("Save calibration (ctrl+s)", id="cal-save", variant="success",
                             compact=True, disabled=True)
            yield Static("", id="cal-saved")

    def _base_text(self, rec: Any) -> str:
        if rec is None or getattr(rec, "nominal", False):
            return "Working values: nominal (uncalibrated). Each step moves the bed; F1 stops it."
        done = ", ".join(rec.measured) or "nothing"
        return (f"Working record: step {rec.step_m * 1e6:.4f} µm, σ {rec.sigma:.5f}, γ {rec.gamma:.5f}"
                f" (measured: {done})")

    def on_mount(self) -> None:
        from shakebot_tui.calibration.record import CalibrationRecord

        super().on_mount()
        self.working = self.app.calibration or CalibrationRecord.nominal_for(self.app.rig.config)
        self.query_one("#cal-base", Static).update(self._base_text(self.working))
        self.app.add_listener(self._on_engine_event)
        self.call_after_refresh(lambda: self.query_one(f"#run-{STEPS[0].key}", Button).focus())

    def on_unmount(self) -> None:
        self.app.remove_listener(self._on_engine_event)

    def _on_engine_event(self, ev: Any) -> None:
        if self.running is None or getattr(ev, "what", None) != self.running:
            return
        if isinstance(ev, api.CalibrationProgress):
            self._progress(ev.what, ev.fraction, ev.message)
        elif isinstance(ev, api.CalibrationDone):
            if ev.ok:
                self._step_done(ev.what, ev.run)
            else:
                self._step_failed(ev.what, ev.error)
        elif isinstance(ev, api.Refused) and isinstance(ev.command, api.Calibrate):
            self._step_failed(self.running, ev.reason)

    def panel(self, key: str) -> StepPanel:
        return self.query_one(f"#cal-{key}", StepPanel)

    # ------------------------------------------------------------------------------- buttons
    def on_button_pressed(self, event: Button.Pressed) -> None:
        event.stop()
        bid = event.button.id or ""
        if bid == "cal-save":
            self.action_save()
            return
        action, _, key = bid.partition("-")
        if action in ("run", "redo"):
            self.run_step(key)
        elif action == "accept":
            self.accept_step(key)

    def run_step(self, key: str) -> None:
        if self.running is not None:
            self.notify(f"{self.running} is still running.", severity="warning")
            return
        if self.app.snapshot.state in MOVING:
            self.notify("The bed is moving: wait for it to stop.", severity="warning")
            return
        need = self._needs(key)
        if need:
            self.query_one(f"#live-{key}", Static).update(f"[b red]✗[/] {need}")
            self.notify(need, severity="warning", timeout=8)
            return
        settings = self.settings or getattr(self.app, "calibration_settings", None)
        if not self.app.submit(api.Calibrate(key, settings=settings, base=self.working)):
            return
        p = self.panel(key)
        p.run, p.accepted = None, False
        p.remove_class("-done")
        p.add_class("-active")
        self.running = key
        for b in ("run", "accept", "redo"):
            self.query_one(f"#{b}-{key}", Button).disabled = True
        self.query_one(f"#live-{key}", Static).update("starting ...")
        self.query_one(f"#prog-{key}", ProgressBar).update(progress=0.0)

    def _needs(self, key: str) -> str | None:
        """What the step needs first, in the wizard's own terms (None: it can run): sigma builds on
        an accepted step size, gamma on an accepted sigma."""
        before = {"sigma": ("steps", "step_fit", "the step size"), "gamma": ("sigma", "sigma_fit", "sigma")}.get(key)
        settings = self.settings or getattr(self.app, "calibration_settings", None)
        if before is None or getattr(self.working, before[1], None) is not None or getattr(settings, "allow_nominal", False):
            return None
        prev, _, what = before
        title = next(s.title for s in STEPS if s.key == prev)
        if self.panel(prev).run is not None and not self.panel(prev).accepted:
            return f"{title} has a result that is not accepted yet: press its Accept first ({key} uses {what})."
        return f"{key} uses a calibrated {what}: run {title} and Accept it first."

    def _progress(self, key: str, fraction: float, message: str) -> None:
        self.query_one(f"#prog-{key}", ProgressBar).update(progress=max(0.0, min(1.0, fraction)))
        self.query_one(f"#live-{key}", Static).update(message)

    def _finish(self, key: str) -> None:
        self.running = None
        self.query_one(f"#redo-{key}", Button).disabled = False
        self.panel(key).remove_class("-active")

    def _step_failed(self, key: str, error: str) -> None:
        self._finish(key)
        self.query_one(f"#live-{key}", Static).update(Text.assemble(("✗ ", "b red"), (str(error), "red")))
        self.query_one(f"#run-{key}", Button).disabled = False

    def _step_done(self, key: str, run: Any) -> None:
        self._finish(key)
        self.panel(key).run = run
        self.query_one(f"#prog-{key}", ProgressBar).update(progress=1.0)
        text = run_text(key, run, self.app.mechanics.step_m, camera=self.app.rig.camera is not None)
        self.query_one(f"#live-{key}", Static).update(f"[green]✓[/] {text}")
        self.query_one(f"#accept-{key}", Button).disabled = False
        self.query_one(f"#accept-{key}", Button).focus()

    def accept_step(self, key: str) -> None:
        p = self.panel(key)
        if p.run is None:
            return
        p.accepted = True
        p.add_class("-done")
        self.unsaved = True
        self.working = p.run.record
        self.query_one("#cal-base", Static).update(self._base_text(self.working))
        self.query_one(f"#accept-{key}", Button).disabled = True
        self.query_one("#cal-save", Button).disabled = False
        keys = [s.key for s in STEPS]
        later = [k for k in keys[keys.index(key) + 1:] if not self.panel(k).accepted]
        self.query_one(f"#run-{later[0]}" if later else "#cal-save", Button).focus()

    def action_stop(self) -> None:
        if self.running:
            self.app.submit(api.Abort())

    def action_back(self) -> None:
        """Leaving with accepted, unsaved values asks first (Esc used to discard them silently)."""
        if not self.unsaved or self.app.moving():
            super().action_back()
            return
        from shakebot_tui.ui.screens.modals import ConfirmNoDefaultScreen

        done = [s.title for s in STEPS if self.panel(s.key).accepted]
        body = (f"Accepted but not saved: {', '.join(done)}.\n\nSave them first (n, then ctrl+s), or leave and "
                "discard them (y). The rig keeps its current calibration either way.")
        self.app.push_screen(ConfirmNoDefaultScreen("Leave without saving?", body, go="Discard and leave"),
                             lambda yes: super(CalibrationScreen, self).action_back() if yes else None)

    # ------------------------------------------------------------------------------- save
    def action_save(self) -> None:
        from shakebot_tui.calibration.record import save

        if self.running or not any(self.panel(s.key).accepted for s in STEPS):
            self.notify("Accept at least one measured value first.", severity="warning")
            return
        try:
            rec = save(self.working, self.app.data_dir)
        except Exception as exc:  # noqa: BLE001 - refused: say why, nothing was written
            self.query_one("#cal-saved", Static).update(f"[b red]✗ not saved:[/] {exc}")
            return
        self.saved = rec
        self.unsaved = False
        self.app.calibration = rec
        try:   # the engine takes the new record (and the session its snapshot); homed stays homed
            self.app.replace_engine(session_name=self.app.default_session, calibration=rec)
        except Exception as exc:  # noqa: BLE001
            self.notify(f"engine restart failed: {exc}", severity="error")
        saved = self.query_one("#cal-saved", Static)
        saved.update(f"[green]✓ saved[/] {rec.path}")
        self.call_after_refresh(saved.scroll_visible)
        self.notify(f"Calibration {rec.id} saved and in use.", timeout=6)
