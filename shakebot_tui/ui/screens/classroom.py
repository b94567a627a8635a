"""Classroom mode, for a room of 25: a lesson profile's steps (markdown); before each shake the
teacher types the class's vote tally; a countdown, the shake with the live PGA in big digits, the
result as a banner, what rocking theory says of *this* pulse, the class's trials on the diagram with
the theory line, and a summary at the end. All under the lesson's stricter classroom envelope
(EnvelopeCaps, never looser than the rig's)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from textual import work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical, VerticalScroll
from textual.timer import Timer
from textual.widgets import Button, ContentSwitcher, Input, Label, Markdown, OptionList, Static
from textual.widgets.option_list import Option

from drivers.rigconfig import G
from shakebot_tui.engine import api
from shakebot_tui.engine.api import MOVING, TelemetrySnapshot
from shakebot_tui.ui.boundary import theory_line
from shakebot_tui.ui.lesson import StepResult, Votes, lesson_summary, parse_votes, pulse_theory, theory_text
from shakebot_tui.ui.screens.base import ConsoleScreen
from shakebot_tui.ui.screens.modals import ConfirmNoDefaultScreen, ResponseScreen, ask
from shakebot_tui.ui.screens.profile import profile_files
from shakebot_tui.ui.screens.trials import TrialRunner
from shakebot_tui.ui.text import before_shaking, phase_text
from shakebot_tui.ui.widgets.bigboard import BigBoard, ResultBanner
from shakebot_tui.ui.widgets.diagram import DiagramPoint, ResponseDiagram
from shakebot_tui.ui.widgets.runpanel import RunPanel



class ClassroomScreen(ConsoleScreen):
    TITLE_TEXT = "Classroom"
    FORM_CHAINS = (("votes-t", "votes-b"),)
    BINDINGS = [Binding("n", "next_step", "Next step"),
                Binding("a", "abort", "Abort", show=False)]

    def __init__(self, path: str | Path | None = None) -> None:
        super().__init__()
        self.start_path = Path(path).resolve() if path is not None else None  # preselected profile
        self.files: list[Path] = []
        self.lesson: Any = None
        self.index = -1
        self.votes: Votes | None = None
        self.results: list[StepResult] = []
        self.stage = "pick"     # pick | explain | predict | countdown | shaking | answer | after | done
        self.runner: TrialRunner | None = None
        self.count = 0                       # countdown seconds left
        self._countdown: Timer | None = None
        self.live_pga_g = 0.0                # peak |bed acceleration| of the shake so far, g
        self.theory_line: tuple[list[float], list[float]] | None = None

    def body(self) -> ComposeResult:
        with ContentSwitcher(initial="pick", id="class-views"):
            with Horizontal(id="pick"):
                yield OptionList(id="lesson-list")
                yield Static("Choose a lesson on the left and press Enter.", id="lesson-info")
            with Vertical(id="lesson"):
                with Horizontal(id="lesson-main"):
                    with VerticalScroll(id="lesson-text-box"):
                        yield Markdown("", id="lesson-text")
                    with Vertical(id="lesson-side"):
                        yield BigBoard(id="lesson-board")
                        yield ResultBanner(id="lesson-banner")
                        yield Static("", id="lesson-theory")
                        yield ResponseDiagram(id="lesson-diagram")
                with Horizontal(id="vote-row"):
                    yield Label("Votes: toppled")
                    yield Input(placeholder="0", type="integer", id="votes-t", compact=True)
                    yield Label("balanced")
                    yield Input(placeholder="0", type="integer", id="votes-b", compact=True)
                    yield Button("Shake", id="shake", variant="warning", compact=True)
                yield Static("", id="lesson-status")
                with Horizontal(classes="trial-buttons"):
                    yield Button("Next (n)", id="next", variant="primary", compact=True)
            with Vertical(id="run-view"):
                yield BigBoard(id="live-board")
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
        self.query_one("#lesson-diagram", ResponseDiagram).border_title = "PGA (g) vs PGV/PGA (s)"
        self.call_after_refresh(ol.focus)

    def on_resize(self, event: Any) -> None:
        self.set_class(event.size.width >= 120, "-wide")   # big terminals: a bigger diagram

    def on_screen_suspend(self) -> None:
        """Anything pushed over the classroom (the palette, a dialog) cancels a countdown."""
        if self.stage == "countdown":
            self._stopped("The countdown was interrupted: the table did not move.")

    def on_unmount(self) -> None:
        self._cancel_countdown()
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
        self.index, self.results, self.stage = -1, [], "explain"
        self.theory_line = None
        self.query_one(ContentSwitcher).current = "lesson"
        sp = self.lesson.specimen
        if sp.half_width_m and sp.half_height_m:
            self.query_one("#lesson-theory", Static).update("Theory line: computing ...")
            self._compute_theory_line(sp.half_width_m, sp.half_height_m)
        self.action_next_step()

    @work(thread=True, exclusive=True, group="lesson-theory")
    def _compute_theory_line(self, b: float, h: float) -> None:
        """The Housner boundary across PGV/PGA 0.02-0.4 s for the lesson's block (~0.5 s of physics)."""
        try:
            line = theory_line(b, h, [], k_range=(0.02, 0.4))
        except Exception:  # noqa: BLE001 - no theory line; the lesson goes on
            line = None
        self.app.call_from_thread(self._set_theory_line, line)

    def _set_theory_line(self, line: tuple[list[float], list[float]] | None) -> None:
        self.theory_line = line
        self.query_one("#lesson-theory", Static).update(
            "━ theory: where this block topples (Housner)" if self.theory_line else "")
        self._refresh_diagram()

    # ------------------------------------------------------------------------------- steps
    @property
    def step(self) -> Any:
        return self.lesson.steps[self.index]

    def _show(self, markdown: str, status: str) -> None:
        self.query_one("#lesson-text", Markdown).update(markdown)
        self.query_one("#lesson-status", Static).update(status)
        self.query_one("#vote-row").display = self.stage == "predict"
        for w in self.query("#vote-row Input, #vote-row Label"):
            w.display = self.lesson is None or not 0 <= self.index < len(self.lesson.steps) or self.step.predict
        self.query_one("#next", Button).display = self.stage in ("explain", "after", "done")
        self.refresh_bindings()

    def check_action(self, action: str, parameters: tuple) -> bool | None:
        allowed = {"next_step": ("explain", "after", "done"), "abort": ("countdown", "shaking")}
        return self.stage in allowed[action] if action in allowed else True

    def action_next_step(self) -> None:
        if self.lesson is None or self.stage in ("shaking", "countdown"):
            return
        if self.stage == "done":
            self.app.open_screen("home")
            return
        self.index += 1
        self._set_board("", "")
        self.query_one("#lesson-banner", ResultBanner).set_result("")
        if self.index >= len(self.lesson.steps):
            self.stage = "done"
            self._show(lesson_summary(self.results), "The lesson is over: n returns to Home.")
            return
        st = self.step
        n, total = self.index + 1, len(self.lesson.steps)
        md = f"# {st.title}\n\n{st.text}"
        self.votes = None
        if st.motion is None:
            self.stage = "explain"
            self._show(md, f"Step {n} of {total}. n: next")
        elif st.predict:
            self.stage = "predict"
            for i in self.query("#vote-row Input").results(Input):
                i.value = ""
            self._show(md, f"Step {n} of {total}: {st.motion.describe()}. Class, vote first: type how "
                           "many say toppled and how many balanced, then Enter.")
            self.query_one("#votes-t", Input).focus()
        else:
            self.stage = "predict"
            self._confirm()

    # ------------------------------------------------------------------------------- votes
    def on_input_submitted(self, event: Input.Submitted) -> None:
        event.stop()
        if event.input.id == "votes-t":
            self.query_one("#votes-b", Input).focus()
        else:
            self._take_votes()

    def _take_votes(self) -> None:
        if self.stage != "predict":
            return
        if not self.step.predict:          # a step shaken without a prediction: no votes to take
            self.votes = None
            self._confirm()
            return
        try:
            self.votes = parse_votes(self.query_one("#votes-t", Input).value,
                                     self.query_one("#votes-b", Input).value)
        except ValueError as exc:
            self.query_one("#lesson-status", Static).update(f"✗ {exc}")
            return
        self._set_board("Class votes: toppled : balanced", f"{self.votes.toppled}:{self.votes.balanced}")
        self._confirm()

    def _confirm(self) -> None:
        st, sp = self.step, self.lesson.specimen

        faults = self.app.faults_seen

        def go(yes: bool | None) -> None:
            if yes and self.stage == "predict" and self.app.faults_seen == faults:
                self._start_countdown()
            elif self.stage == "predict":
                self._show(f"# {st.title}\n\n{st.text}", "Not shaken. Shake (or Enter in the votes) when ready.")

        said = f"The class voted {self.votes.text()}.\n\n" if self.votes else ""
        snap = self.app.snapshot
        first = before_shaking(homed=snap.homed, nominal=snap.calibration_nominal)
        if not ask(self, ConfirmNoDefaultScreen(
                "Ready to shake", f"{said}Stand the block '{sp.name}' upright on the bed.\n"
                f"Motion: {st.motion.describe()} (classroom limits apply)." + (f"\n{first}" if first else "")
                + "\n\nEverybody stand back. F1 stops the table at once.", go="Shake"), go):
            go(False)   # another screen is on top: not shaken, Shake asks again

    # ------------------------------------------------------------------------------- countdown
    def _start_countdown(self) -> None:
        self.stage = "countdown"
        self.count = int(self.app.countdown_s)
        self.live_pga_g = 0.0
        self.query_one("#vote-row").display = False
        self.query_one(ContentSwitcher).current = "run-view"
        self.query_one(RunPanel).set_title(f"Get ready: {self.step.motion.describe()}  (a: cancel, F1: e-stop)")
        self.refresh_bindings()
        if self.count <= 0:
            self._go()
            return
        self._set_board("Shaking in", str(self.count), live=True)
        self._countdown = self.set_interval(float(self.app.countdown_tick_s), self._tick)

    def _tick(self) -> None:
        if self.stage != "countdown":
            self._cancel_countdown()
            return
        if self.app.snapshot.state == api.State.FAULTED:
            self._stopped("The table was stopped before the shake: nothing moved.")
            return
        self.count -= 1
        if self.count > 0:
            self._set_board("Shaking in", str(self.count), live=True)
            return
        self._cancel_countdown()
        self._go()

    def _go(self) -> None:
        """The countdown ran out: shake, unless anything stopped the table meanwhile or the
        classroom is no longer the screen on top (a palette, a dialog, another screen)."""
        if self.stage != "countdown":
            return
        if self.app.screen is not self or self.app.engine.state == api.State.FAULTED:
            self._stopped("The countdown was interrupted: the table did not move.")
            return
        self.stage = "shaking"
        self._set_board("Getting ready", "--", live=True)
        assert self.runner is not None  # made in on_mount
        self.runner.start(self.step.motion, self.lesson.specimen, caps=self.lesson.classroom, accept_miss=self.lesson.accept_miss)

    def _cancel_countdown(self) -> None:
        if self._countdown is not None:
            self._countdown.stop()
            self._countdown = None

    def _stopped(self, why: str) -> None:
        self._cancel_countdown()
        self.stage = "predict"
        self.query_one(ContentSwitcher).current = "lesson"
        self._set_board("", "")
        self._show(f"# {self.step.title}\n\n{why}", "Type the votes again (or keep them) and Enter to retry."
                   if self.step.predict else "Shake when ready to try again.")

    def action_abort(self) -> None:
        if self.stage == "countdown":
            self._stopped("The countdown was cancelled: the table did not move.")
        elif self.stage == "shaking":
            self.app.action_abort()

    def action_back(self) -> None:
        if self.stage == "countdown":
            self.action_abort()
            return
        super().action_back()

    # ------------------------------------------------------------------------------- results
    def _shaken(self, row: dict, report: Any) -> None:
        self.query_one(ContentSwitcher).current = "lesson"
        if row.get("outcome") != "completed":
            self._stopped(f"The shake was stopped ({row.get('reason', '')}).")
            return
        self.stage = "answer"     # the shake is over; the teacher records what the block did
        sim = report.get("specimen_response") if isinstance(report, dict) else None
        hint = f"The simulated block {sim}." if sim and getattr(self.app.rig, "simulated", False) else ""
        achieved = row.get("achieved_pga_g")

        def answered(resp: str | None) -> None:
            resp = resp or "unknown"
            self.app.engine.submit(api.SetResponse(int(row["trial"]), resp))
            self._record(resp, achieved if isinstance(achieved, float) else None)

        self.app.push_screen(ResponseScreen(int(row["trial"]), "What did the block do?", hint), answered)

    def _record(self, resp: str, achieved_g: float | None) -> None:
        st, sp = self.step, self.lesson.specimen
        th = pulse_theory(st.motion, sp.half_width_m, sp.half_height_m,
                          getattr(sp, "restitution", None), pga_g=achieved_g)
        self.results.append(StepResult(st.title, self.votes, resp, th))
        if self.votes is not None and self.votes.majority:
            verdict = "**right**" if resp == self.votes.majority else "**not this time**"
            head = f"The class said **{self.votes.majority}** ({self.votes.text()}); the block **{resp}**: {verdict}.\n\n"
        else:
            head = f"The block **{resp}**.\n\n"
        self.stage = "after"
        if achieved_g is not None:
            self._set_board("Achieved PGA, g", f"{achieved_g:.2f}")
        self.query_one("#lesson-banner", ResultBanner).set_result(resp if resp != "unknown" else "")
        theory = th.sentence() if th else theory_text(sp)
        self._refresh_diagram()
        self._show(f"# {st.title}\n\n{head}{st.after}\n\n{theory}",
                   f"Step {self.index + 1} of {len(self.lesson.steps)} done. n: next")

    def _refresh_diagram(self) -> None:
        pts = [DiagramPoint(r.theory.pgv_pga_s, r.theory.pga_g, r.observed)
               for r in self.results if r.theory is not None]
        self.query_one("#lesson-diagram", ResponseDiagram).set_data(pts, prediction=self.theory_line)

    def _refused(self, reason: str) -> None:
        self.query_one(ContentSwitcher).current = "lesson"
        self.stage = "after"
        self._set_board("", "")
        self._show(f"# {self.step.title}\n\nThe table refused this shake: {reason}",
                   "n: next step")

    def _faulted(self) -> None:
        self._stopped("The table was stopped.")
        self.query_one("#lesson-status", Static).update("Acknowledge, then Enter in the votes to retry.")

    def _set_board(self, caption: str, value: str, *, live: bool = False) -> None:
        self.query_one("#live-board" if live else "#lesson-board", BigBoard).show(caption, value)

    def board(self) -> dict[str, Any]:
        """What the projector shows of the lesson (ui.board.lesson_board)."""
        from shakebot_tui.ui.board import lesson_board

        live = self.stage in ("countdown", "shaking", "answer")
        big = self.query_one("#live-board" if live else "#lesson-board", BigBoard)
        return lesson_board(self.lesson, self.index, self.stage, self.results, self.votes, self.theory_line,
                            big=(big.caption, big.value), result=self.query_one("#lesson-banner", ResultBanner).result)

    def on_button_pressed(self, event: Button.Pressed) -> None:
        {"shake": self._take_votes, "next": self.action_next_step}.get(event.button.id or "", lambda: None)()

    def _on_event(self, ev: Any) -> None:
        if isinstance(ev, api.Faulted) and self.stage == "countdown":
            self._stopped("The table was stopped before the shake: nothing moved.")
        if self.runner is not None:
            self.runner.on_event(ev)

    def on_telemetry(self, snap: TelemetrySnapshot) -> None:
        if self.stage == "shaking" or snap.state in MOVING:
            traces = self.app.engine.telemetry.traces() if snap.state in MOVING else None
            self.query_one(RunPanel).update(snap, traces)
            if self.stage != "shaking":
                return
            if snap.state == api.State.RUNNING and snap.message in ("motion", "settle"):
                if math.isfinite(snap.acceleration_mps2):
                    self.live_pga_g = max(self.live_pga_g, abs(snap.acceleration_mps2) / G)
                self._set_board("Peak ground acceleration, g", f"{self.live_pga_g:.2f}", live=True)
            elif snap.state in MOVING:
                self._set_board(f"Getting ready: {phase_text(snap.state, snap.message, snap.trial_progress)}",
                                "--", live=True)
