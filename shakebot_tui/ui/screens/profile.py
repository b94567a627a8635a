"""Replay an experiment profile (TOML): pick it, see its plan, then each trial is confirmed (place
the rock), shaken with live gauges and answered toppled / balanced / skip; adaptive lines choose
their next PGA from the answers (experiments.plan.ProfilePlan)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.widgets import Button, ContentSwitcher, OptionList, Static
from textual.widgets.option_list import Option

from drivers.rigconfig import PROFILES_DIR
from shakebot_tui.engine import api
from shakebot_tui.engine.api import TelemetrySnapshot
from shakebot_tui.ui.boundary import diagram_points, fit_boundary
from shakebot_tui.ui.screens.base import ConsoleScreen
from shakebot_tui.ui.screens.modals import ConfirmNoDefaultScreen, ResponseScreen, ask
from shakebot_tui.ui.screens.trials import TrialRunner
from shakebot_tui.ui.text import before_shaking
from shakebot_tui.engine.api import MOVING
from shakebot_tui.ui.widgets.diagram import ResponseDiagram
from shakebot_tui.ui.widgets.runpanel import RunPanel


def profile_files(data_dir: Path, kind: str | None = None) -> list[Path]:
    """Experiment (or lesson) profiles shipped in profiles/ and kept in <data>/profiles."""
    from shakebot_tui.experiments.profile import load_profile

    out = []
    for d in (PROFILES_DIR, data_dir / "profiles"):
        if not d.is_dir():
            continue
        for p in sorted(d.glob("*.toml")):
            if p.name.startswith("rig-"):
                continue
            try:
                prof = load_profile(p)
            except Exception:  # noqa: BLE001 - a broken file is listed by the CLI, not here
                continue
            if kind is None or (prof.kind == "lesson") == (kind == "lesson"):
                out.append(p)
    return out


class ProfileScreen(ConsoleScreen):
    TITLE_TEXT = "Replay profile"
    BINDINGS = [Binding("a", "app.abort", "Abort", show=False), Binding("m", "app.report", "Report")]

    def __init__(self, path: str | Path | None = None) -> None:
        super().__init__()
        self.start_path = Path(path).resolve() if path is not None else None  # preselected profile
        self.files: list[Path] = []
        self.profile: Any = None
        self.plan: Any = None
        self.motion: Any = None
        self.rows: list[dict] = []
        self.played: list[Any] = []       # motions of this profile the session holds (profile.toml)
        self.runner: TrialRunner | None = None
        self.finished = False

    def body(self) -> ComposeResult:
        with ContentSwitcher(initial="pick", id="profile-views"):
            with Horizontal(id="pick"):
                yield OptionList(id="profile-list")
                with Vertical(id="profile-pane"):
                    yield Static("Choose a profile on the left.", id="profile-info")
                    yield ResponseDiagram(id="profile-diagram")
                    with Horizontal(classes="trial-buttons"):
                        yield Button("Start (Enter)", id="profile-start", variant="success",
                                     compact=True, disabled=True)
            yield RunPanel(self.app.mechanics, id="run")

    def on_mount(self) -> None:
        super().on_mount()
        self.app.add_listener(self._on_event)
        ol = self.query_one("#profile-list", OptionList)
        ol.border_title = "Profiles"
        self.files = profile_files(self.app.data_dir, kind="experiment")
        if self.start_path is not None:
            self.files = [self.start_path] + [f for f in self.files if f.resolve() != self.start_path]
        ol.add_options([Option(p.stem, id=str(i)) for i, p in enumerate(self.files)])
        if self.files:
            ol.highlighted = 0
            self.choose(self.files[0])
        self.runner = TrialRunner(self.app, self.query_one(RunPanel), on_done=self._trial_done,
                                  on_refused=self._refused, on_fault=self._faulted)
        self.call_after_refresh(ol.focus)

    def on_unmount(self) -> None:
        self.app.remove_listener(self._on_event)

    @property
    def view(self) -> str:
        return self.query_one(ContentSwitcher).current or ""

    def on_option_list_option_highlighted(self, event: OptionList.OptionHighlighted) -> None:
        event.stop()
        if self.plan is None:
            self.choose(self.files[event.option_index])

    def on_option_list_option_selected(self, event: OptionList.OptionSelected) -> None:
        event.stop()
        if self.plan is None:
            self.choose(self.files[event.option_index])
            self.start()

    def choose(self, path: Path) -> None:
        from shakebot_tui.experiments.profile import load_profile

        try:
            prof = load_profile(path)
        except Exception as exc:  # noqa: BLE001 - the message names the file, key and range
            self.query_one("#profile-info", Static).update(Text(f"✗ {exc}", "bold red"))
            return
        self.profile = prof
        plan = self._plan_for(prof)
        sp = prof.specimen
        t = Text()
        t.append(prof.name, "bold")
        t.append(f"  ({path.name})\n", "dim")
        if prof.notes:
            t.append(prof.notes.strip() + "\n")
        t.append(f"specimen {sp.name or '-'}, {sp.mass_kg:g} kg; {plan.planned} trial(s) planned"
                 + (f", {len(prof.adaptive)} adaptive line(s)" if prof.adaptive else ""))
        self.query_one("#profile-info", Static).update(t)
        self.query_one("#profile-start", Button).disabled = False

    def on_button_pressed(self, event: Button.Pressed) -> None:
        event.stop()
        if event.button.id == "profile-start":
            self.start()

    def start(self) -> None:
        """Start the profile, or go on with it: in the session named after it, the motions that
        session already holds are not played again (experiments.resume); a session that holds
        another experiment's trials is left alone and a new one is started."""
        if self.profile is None or self.app.moving():
            return
        if self.plan is not None:                    # paused before a trial: go on from there
            self.query_one("#profile-start", Button).disabled = True
            self.next_trial()
            return
        try:
            self.plan, self.played = self._resumed()
        except Exception as exc:  # noqa: BLE001
            self.notify(f"cannot start: {exc}", severity="error")
            return
        self.rows = [r for r in self.app.engine.session.rows() if r.get("outcome") == "completed"]
        self._refresh()
        self.finished = False
        self.query_one("#profile-start", Button).disabled = True
        self.next_trial()

    def _plan_for(self, prof: Any) -> Any:
        """The profile's plan, asking the engine's verdict before each motion (experiments.verdict):
        nothing the engine would refuse is offered. A predicted miss is offered with its prediction
        in the confirmation, which accepts it."""
        from shakebot_tui.experiments.plan import ProfilePlan
        from shakebot_tui.experiments.verdict import engine_check

        check = engine_check(self.app.config, gamma=self.app.gamma, dynamics=self.app.dynamics,
                             step_m=self.app.step_m, specimen=prof.specimen, caps=prof.classroom, accept_miss=True)
        return ProfilePlan(prof, self.app.mechanics, gamma=self.app.gamma, dynamics=self.app.dynamics, check=check)

    def _resumed(self) -> tuple[Any, list[Any]]:
        """(the plan, the motions already played) in the profile's session."""
        from shakebot_tui.experiments.resume import ResumeError, resume_plan

        prof = self.profile
        section = {"name": prof.name, "source": prof.source, "kind": prof.kind}
        eng = self.app.replace_engine(session_name=prof.name, profile=section)
        plan = self._plan_for(prof)
        rows = eng.session.rows()
        if not rows:
            return plan, []
        try:
            played = resume_plan(plan, rows, Path(eng.session.path))
        except ResumeError:
            self.app.replace_engine(session_name=prof.name, profile=section, new_session=True)
            self.notify(f"The session '{prof.name}' holds other trials: this run goes into a new session.",
                        severity="warning", timeout=8)
            return self._plan_for(prof), []
        if played:
            self.notify(f"Going on with '{prof.name}': {len(played)} trial(s) already in its session are "
                        "not played again.", timeout=8)
        return plan, played

    def next_trial(self) -> None:
        seen = len(self.plan.refusals) if self.plan else 0
        self.motion = self.plan.next_motion() if self.plan else None
        passed = self.plan.refusals[seen:] if self.plan else []
        if passed:   # motions the engine would refuse: never offered, said once
            self.notify("Not played (the rig refuses them): " + "; ".join(
                f"{m.describe()}: {why}" for m, why in passed[:3]) + (" ..." if len(passed) > 3 else ""),
                severity="warning", timeout=10)
        if self.motion is None:
            self._finish()
            return
        n = len(self.played) + 1
        sp = self.profile.specimen
        v = self.plan.verdict(self.motion)
        miss = v.miss if v is not None else None

        def go(yes: bool | None) -> None:
            if not yes:
                self._pause()
                return
            self.query_one(ContentSwitcher).current = "run"
            assert self.runner is not None  # made in on_mount
            self.runner.start(self.motion, sp, caps=self.profile.classroom, accept_miss=miss is not None)

        snap = self.app.snapshot
        first = before_shaking(homed=snap.homed, nominal=snap.calibration_nominal)
        predicted = f"\n{v.predicted}" if v is not None and v.predicted else ""
        asked = ask(self, ConfirmNoDefaultScreen(
            f"Trial {n} of about {self.plan.planned}",
            f"Place '{sp.name or 'the specimen'}' on the bed, upright.\n\nNext: {self.motion.describe()}"
            + predicted + (f"\nThe table is {miss}. Shaking accepts that." if miss else "")
            + (f"\n{first}" if first else "")
            + "\n\nKeep clear of the table. F1 or Esc Esc stops it at once.", go="Shake"), go)
        if not asked:   # another screen is on top (an engine event led here): wait at this motion
            go(False)

    def _pause(self) -> None:
        """Not now: the plan waits at this motion; Start goes on from it."""
        self._save()
        self.query_one("#profile-info", Static).update(
            f"{self.profile.name}: paused before {self.motion.describe()} ({self._counts()}).\n"
            "Start (Enter) goes on from there.")
        btn = self.query_one("#profile-start", Button)
        btn.label, btn.disabled = "Go on (Enter)", False

    def _trial_done(self, row: dict, report: Any) -> None:
        self.query_one(ContentSwitcher).current = "pick"
        completed = row.get("outcome") == "completed"
        if not completed:
            self.rows.append(row)
            self.plan.observe(self.motion, "unknown", completed=False)
            self.notify(f"Trial {row.get('trial')} {row.get('outcome')}: {row.get('reason', '')}",
                        severity="warning")
            self._finish(stopped=True)
            return
        sim = report.get("specimen_response") if isinstance(report, dict) else None
        hint = f"The simulated rock {sim}." if sim and getattr(self.app.rig, "simulated", False) else ""

        def answered(resp: str | None) -> None:
            resp = resp or "unknown"
            self.app.engine.submit(api.SetResponse(int(row["trial"]), resp))
            row["response"] = resp
            self.rows.append(row)
            self.played.append(self.motion)
            self.plan.observe(self.motion, resp)
            self._save()
            self._refresh()
            self.next_trial()

        self.app.push_screen(ResponseScreen(int(row["trial"]), self.motion.describe(), hint), answered)

    def _refused(self, reason: str) -> None:
        self.query_one(ContentSwitcher).current = "pick"
        self.notify(f"skipped {self.motion.describe()}: {reason}", severity="warning", timeout=8)
        self.plan.refuse(self.motion, reason)
        self.next_trial()

    def _faulted(self) -> None:
        self.query_one(ContentSwitcher).current = "pick"
        self._finish(stopped=True)

    def _refresh(self) -> None:
        pts = diagram_points(self.rows)
        self.query_one("#profile-diagram", ResponseDiagram).set_data(pts, boundary=fit_boundary(pts))
        if self.profile is not None:
            self.query_one("#profile-info", Static).update(f"{self.profile.name}: {self._counts()}")

    def _counts(self) -> str:
        """What the session holds (all its trials, not only this run's), with the answers given
        here that the engine may not have stored yet."""
        from shakebot_tui.ui.screens.results import counts_text

        mine = {r.get("trial"): r for r in self.rows}
        rows = [mine.get(r.get("trial"), r) for r in self.app.engine.session.rows()]
        return counts_text(rows).replace(" trial(s)", " trial(s) in the session", 1)

    def _save(self) -> None:
        """profile.toml in the session folder: every trial of this profile it holds, in order."""
        from shakebot_tui.experiments.runner import save_replay

        if self.played:
            try:
                save_replay(self.profile, self.played, Path(self.app.engine.session.path))
            except OSError as exc:
                self.notify(f"profile.toml not saved: {exc}", severity="error")

    def _finish(self, stopped: bool = False) -> None:
        self.finished = True
        self.plan = None
        self._save()
        folder = getattr(self.app.engine.session, "path", "")
        self.query_one("#profile-info", Static).update(
            f"{self.profile.name}: {'stopped' if stopped else 'finished'}: {self._counts()}.\nSaved in {folder}"
            + ("\nStart goes on with the motions not played yet." if stopped else ""))
        btn = self.query_one("#profile-start", Button)
        btn.label, btn.disabled = "Start (Enter)", False

    def _on_event(self, ev: Any) -> None:
        if self.runner is not None:
            self.runner.on_event(ev)

    def on_telemetry(self, snap: TelemetrySnapshot) -> None:
        if self.view == "run" or snap.state in MOVING:
            traces = self.app.engine.telemetry.traces() if snap.state in MOVING else None
            self.query_one(RunPanel).update(snap, traces)
