"""Classroom mode: a lesson profile's steps (markdown), predict toppled / balanced before each
shake, the result against the prediction, then the explanation; all under the lesson's stricter
classroom envelope (EnvelopeCaps, never looser than the rig's)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical, VerticalScroll
from textual.widgets import Button, ContentSwitcher, Markdown, OptionList, Static
from textual.widgets.option_list import Option

from shakebot_tui.ui.text import before_shaking
from shakebot_tui.engine import api
from shakebot_tui.engine.api import TelemetrySnapshot
from shakebot_tui.ui.screens.base import ConsoleScreen
from shakebot_tui.ui.screens.modals import ConfirmNoDefaultScreen, ConfirmScreen, ResponseScreen
from shakebot_tui.ui.screens.profile import profile_files
from shakebot_tui.ui.screens.trials import TrialRunner
from shakebot_tui.engine.api import MOVING
from shakebot_tui.ui.widgets.runpanel import RunPanel


def theory_text(specimen: api.SpecimenInfo) -> str:
    """The rocking block's quasi-static threshold (Housner): a corner lifts above PGA = g b / h."""
    b, h = specimen.half_width_m, specimen.half_height_m
    if not b or not h:
        return ""
    alpha = math.degrees(math.atan2(b, h))
    return (f"Theory: this block (b = {b * 100:.1f} cm, h = {h * 100:.1f} cm, slenderness "
            f"α = {alpha:.1f}°) starts to rock above PGA = g·b/h = {b / h:.2f} g; whether it then "
            "topples depends on how long the push lasts.")


class ClassroomScreen(ConsoleScreen):
    TITLE_TEXT = "Classroom"
    BINDINGS = [Binding("t", "predict('toppled')", "Predict toppled"),
                Binding("b", "predict('balanced')", "Predict balanced"),
                Binding("n", "next_step", "Next step"),
                Binding("a", "app.abort", "Abort", show=False)]

    def __init__(self, path: str | Path | None = None) -> None:
        super().__init__()
        self.start_path = Path(path).resolve() if path is not None else None  # preselected profile
        self.files: list[Path] = []
        self.lesson: Any = None
        self.index = -1
        self.prediction: str | None = None
        self.results: list[tuple[str, str, str]] = []   # (step title, predicted, observed)
        self.stage = "pick"     # pick | explain | predict | shaking | after | done
        self.runner: TrialRunner | None = None

    def body(self) -> ComposeResult:
        with ContentSwitcher(initial="pick", id="class-views"):
            with Horizontal(id="pick"):
                yield OptionList(id="lesson-list")
                yield Static("Choose a lesson on the left and press Enter.", id="lesson-info")
            with Vertical(id="lesson"):
                with VerticalScroll(id="lesson-text-box"):
                    yield Markdown("", id="lesson-text")
                yield Static("", id="lesson-status")
                with Horizontal(classes="trial-buttons"):
                    yield Button("Predict: toppled (t)", id="pred-t", variant="error", compact=True)
                    yield Button("Predict: balanced (b)", id="pred-b", variant="success", compact=True)
                    yield Button("Next (n)", id="next", variant="primary", compact=True)
            yield RunPanel(self.app.mechanics, id="run")

    def on_mount(self) -> None:
        super().on_mount()
        self.app.add_listener(self._on_event)
        ol = self.query_one("#lesson-list", OptionList)
        ol.border_title = "Lessons"
        self.files = profile_files(self.app.data_dir, kind="lesson")
        if self.start_path is not None:
            self.files = [self.start_path] + [f for f in self.files if f.resolve() != self.start_path]
        ol.add_options([Option(p.stem, id=str(i)) for i, p in enumerate(self.files)])
        if self.files:
            ol.highlighted = 0
        self.runner = TrialRunner(self.app, self.query_one(RunPanel), on_done=self._shaken,
                                  on_refused=self._refused, on_fault=self._faulted)
        self.call_after_refresh(ol.focus)

    def on_unmount(self) -> None:
        self.app.remove_listener(self._on_event)

    def on_option_list_option_selected(self, event: OptionList.OptionSelected) -> None:
        event.stop()
        self.open_lesson(self.files[event.option_index])

    def open_lesson(self, path: Path) -> None:
        from shakebot_tui.experiments.profile import load_profile

        try:
            self.lesson = load_profile(path)
        except Exception as exc:  # noqa: BLE001
            self.query_one("#lesson-info", Static).update(f"✗ {exc}")
            return
        try:
            self.app.replace_engine(session_name=f"lesson-{self.lesson.name}")
        except Exception as exc:  # noqa: BLE001
            self.notify(f"cannot start the lesson: {exc}", severity="error")
            return
        self.index = -1
        self.results = []
        self.query_one(ContentSwitcher).current = "lesson"
        self.action_next_step()

    # ------------------------------------------------------------------------------- steps
    @property
    def step(self) -> Any:
        return self.lesson.steps[self.index]

    def _show(self, markdown: str, status: str) -> None:
        self.query_one("#lesson-text", Markdown).update(markdown)
        self.query_one("#lesson-status", Static).update(status)
        has_motion = self.stage == "predict"
        self.query_one("#pred-t", Button).display = has_motion
        self.query_one("#pred-b", Button).display = has_motion
        self.query_one("#next", Button).display = self.stage in ("explain", "after", "done")
        self.refresh_bindings()

    def check_action(self, action: str, parameters: tuple) -> bool | None:
        if action == "predict":
            return self.stage == "predict"
        if action == "next_step":
            return self.stage in ("explain", "after", "done")
        return True

    def action_next_step(self) -> None:
        if self.lesson is None or self.stage == "shaking":
            return
        if self.stage == "done":
            self.app.open_screen("home")
            return
        self.index += 1
        if self.index >= len(self.lesson.steps):
            self.stage = "done"
            right = sum(p == o for _, p, o in self.results)
            lines = "\n".join(f"| {t} | {p} | {o} | {'✓' if p == o else '✗'} |" for t, p, o in self.results)
            md = (f"# Well done\n\nPredictions right: **{right} of {len(self.results)}**.\n\n"
                  "| step | predicted | observed | |\n|---|---|---|---|\n" + lines)
            self._show(md, "The lesson is over: n returns to Home.")
            return
        st = self.step
        n, total = self.index + 1, len(self.lesson.steps)
        md = f"# {st.title}\n\n{st.text}"
        if st.motion is None:
            self.stage = "explain"
            self._show(md, f"Step {n} of {total}. n: next")
        elif st.predict:
            self.stage = "predict"
            self._show(md, f"Step {n} of {total}: {st.motion.describe()}. Class, predict first: t or b.")
        else:
            self.stage = "predict"
            self.prediction = None
            self._shake()

    def action_predict(self, what: str) -> None:
        if self.stage != "predict":
            return
        self.prediction = what
        self._shake()

    def _shake(self) -> None:
        st = self.step
        sp = self.lesson.specimen

        def go(yes: bool | None) -> None:
            if not yes:
                return
            self.stage = "shaking"
            self.query_one(ContentSwitcher).current = "run"
            assert self.runner is not None  # made in on_mount
            self.runner.start(st.motion, sp, caps=self.lesson.classroom)

        said = f"You predicted: {self.prediction}.\n\n" if self.prediction else ""
        snap = self.app.snapshot
        first = before_shaking(homed=snap.homed, nominal=snap.calibration_nominal)
        self.app.push_screen(ConfirmNoDefaultScreen(
            "Ready to shake", f"{said}Stand the block '{sp.name}' upright on the bed.\n"
            f"Motion: {st.motion.describe()} (classroom limits apply)." + (f"\n{first}" if first else "")
            + "\n\nEverybody stand back. F1 stops the table at once.", go="Shake"), go)

    def _shaken(self, row: dict, report: Any) -> None:
        self.query_one(ContentSwitcher).current = "lesson"
        if row.get("outcome") != "completed":
            self.stage = "predict"
            self._show(f"# {self.step.title}\n\nThe shake was stopped ({row.get('reason', '')}).",
                       "Press t or b to try again.")
            return
        sim = report.get("specimen_response") if isinstance(report, dict) else None
        hint = f"The simulated block {sim}." if sim and getattr(self.app.rig, "simulated", False) else ""

        def answered(resp: str | None) -> None:
            resp = resp or "unknown"
            self.app.engine.submit(api.SetResponse(int(row["trial"]), resp))
            st = self.step
            if self.prediction:
                self.results.append((st.title, self.prediction, resp))
                verdict = ("**right**" if resp == self.prediction else "**not this time**")
                head = f"Predicted **{self.prediction}**, the block **{resp}**: {verdict}.\n\n"
            else:
                head = f"The block **{resp}**.\n\n"
            theory = theory_text(self.lesson.specimen)
            self.stage = "after"
            self._show(f"# {st.title}\n\n{head}{st.after}\n\n{theory}",
                       f"Step {self.index + 1} of {len(self.lesson.steps)} done. n: next")

        self.app.push_screen(ResponseScreen(int(row["trial"]), "What did the block do?", hint), answered)

    def _refused(self, reason: str) -> None:
        self.query_one(ContentSwitcher).current = "lesson"
        self.stage = "after"
        self._show(f"# {self.step.title}\n\nThis shake is outside the classroom limits: {reason}",
                   "n: next step")

    def _faulted(self) -> None:
        self.query_one(ContentSwitcher).current = "lesson"
        self.stage = "predict"
        self._show(f"# {self.step.title}\n\nThe table was stopped.", "Acknowledge, then t or b to retry.")

    def on_button_pressed(self, event: Button.Pressed) -> None:
        event.stop()
        {"pred-t": lambda: self.action_predict("toppled"),
         "pred-b": lambda: self.action_predict("balanced"),
         "next": self.action_next_step}.get(event.button.id or "", lambda: None)()

    def _on_event(self, ev: Any) -> None:
        if self.runner is not None:
            self.runner.on_event(ev)

    def on_telemetry(self, snap: TelemetrySnapshot) -> None:
        if self.stage == "shaking" or snap.state in MOVING:
            traces = self.app.engine.telemetry.traces() if snap.state in MOVING else None
            self.query_one(RunPanel).update(snap, traces)
