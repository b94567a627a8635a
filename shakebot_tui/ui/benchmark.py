"""Console benchmark (`shakebot bench --only ui`): the console's timing in REAL time, as ratios
against baselines measured in the same process (the tests assert the behaviour on the virtual
clock; these figures depend on the machine and its load, so they live here).

- ui.first_screen: ShakebotApp (shipped sim rig, opened lazily on a worker thread as `shakebot`
  does; --quick: without the camera) from construction to its first frame, headless, vs a bare
  Textual App with one Static (ratio bare / ours: 1 = no cost over Textual's own first frame);
  the note gives the time until the rig was open behind it.
- ui.gauge_rate: velocity gauge updates per wall second while a real-time trial is RUNNING in the
  PBR session screen, vs the console's telemetry poll rate (ratio: 1 = every poll refreshed it).
- ui.underruns: the engine's underruns + late refills for that trial, streamed in real time with
  the console running in the same process (baseline 0).
Lives in ui/ (it drives Textual); commands/bench.py runs it with the other benchmarks.
"""

from __future__ import annotations

import asyncio
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

from textual.app import App, ComposeResult
from textual.widgets import Input, Static

from shakebot_tui.benchmarks import BenchResult

SIZE = (80, 24)


class BareApp(App):
    """The baseline: Textual with one Static, first frame timed like ShakebotApp.first_screen_s."""

    def __init__(self) -> None:
        super().__init__()
        self.started_at = time.perf_counter()
        self.first_screen_s: float | None = None

    def compose(self) -> ComposeResult:
        yield Static("Shakebot")

    def on_mount(self) -> None:
        self.call_after_refresh(self._mark)

    def _mark(self) -> None:
        self.first_screen_s = time.perf_counter() - self.started_at


async def _until(cond: Callable[[], bool], timeout: float, step: float = 0.01) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        await asyncio.sleep(step)
    return cond()


async def _first_screen(make: Callable[[], Any],
                        after: Callable[[Any], Any] | None = None) -> tuple[float, Any]:
    """(first_screen_s, what after(app) returned while the app still ran)."""
    app = make()
    extra = None
    try:
        async with app.run_test(size=SIZE):
            if not await _until(lambda: app.first_screen_s is not None, 60):
                raise RuntimeError("no first screen within 60 s")
            if after is not None:
                extra = await after(app)
    finally:
        release = getattr(app, "release", None)
        if release is not None:
            release()
    return float(app.first_screen_s), extra


def first_screen(repeats: int, folder: Path, *, camera: bool = True) -> tuple[float, float, float]:
    """Best of `repeats`: (console first screen s, bare App first screen s, rig open s) on the
    shipped sim rig (camera=False: without its camera, whose tables take seconds to build)."""
    from shakebot_tui.ui.testing import quick_rig_file, sim_app

    rig_file = None if camera else quick_rig_file(folder, start_position_m=0.1)

    def console():
        return sim_app(folder, realtime=True, lazy=True, rig_file=rig_file)

    async def wait_open(app) -> float:
        if not await _until(lambda: app.connected, 120):
            raise RuntimeError(f"the rig did not open: {app.connect_error}")
        return time.perf_counter() - app.started_at

    ours, bare, rig = [], [], []
    for _ in range(repeats):
        s, open_s = asyncio.run(_first_screen(console, wait_open))
        ours.append(s)
        rig.append(open_s)
        bare.append(asyncio.run(_first_screen(BareApp))[0])
    return min(ours), min(bare), min(rig)


async def _home(app: Any) -> None:
    """Home the real-time rig; a loaded machine can stall real-time homing (a step_stall fault):
    acknowledge and home again, up to three times. RuntimeError when it never homes."""
    from shakebot_tui.engine.api import Acknowledge, Home, State

    for _ in range(3):
        app.submit(Home())
        if await _until(lambda: (app.snapshot.homed and app.engine.wait_idle(0))
                        or app.engine.state == State.FAULTED, 120) and app.snapshot.homed:
            return
        if app.engine.state == State.FAULTED:
            app.submit(Acknowledge())
            await _until(lambda: app.engine.state != State.FAULTED, 10)
    if not app.snapshot.homed:
        raise RuntimeError("homing did not finish")


def trial_in_real_time(folder: Path) -> dict:
    """One default PBR-session pulse on the real-time sim rig through the session screen: gauge
    updates and wall time while RUNNING, the app's poll rate, the trial's row and stream report."""
    from shakebot_tui.engine.api import State
    from shakebot_tui.ui.screens.fault import FaultScreen
    from shakebot_tui.ui.screens.modals import ConfirmScreen, ResponseScreen
    from shakebot_tui.ui.screens.session import SessionScreen
    from shakebot_tui.ui.testing import quick_rig_file, sim_app
    from shakebot_tui.ui.widgets.gauge import Gauge
    from shakebot_tui.ui.widgets.runpanel import RunPanel

    app = sim_app(folder, realtime=True, rig_file=quick_rig_file(folder))

    async def go() -> dict:
        async with app.run_test(size=SIZE) as pilot:
            await pilot.pause(0)
            await _home(app)
            app.open_screen("session")
            if not await _until(lambda: isinstance(app.screen, SessionScreen) and app.screen.is_mounted, 30):
                raise RuntimeError("no session screen")
            await pilot.pause(0)
            scr = app.screen
            assert isinstance(scr, SessionScreen)
            scr.query_one("#spec-name", Input).value = "bench"
            if not scr.start_session() or not await _until(lambda: scr.view == "plan", 30):
                raise RuntimeError("the session did not start")
            scr.action_run_trial()
            if not await _until(lambda: isinstance(app.screen, ConfirmScreen) and app.screen.is_mounted
                                and len(app.screen.children) > 0, 30):
                raise RuntimeError("no confirmation")
            await pilot.pause(0)
            confirm = app.screen
            assert isinstance(confirm, ConfirmScreen)
            confirm.action_answer(True)
            gauge = scr.query_one(RunPanel).query_one("#gauge-v", Gauge)
            samples: list[tuple[float, int, int]] = []   # (wall s, gauge updates, app polls)
            end = time.monotonic() + 120
            # the trial ends at its response question, or in the fault dialog (a real-time stall on
            # a loaded machine is a result of this benchmark, reported in ui.underruns)
            while time.monotonic() < end and not isinstance(app.screen, (ResponseScreen, FaultScreen)):
                if app.engine.telemetry.snapshot().state == State.RUNNING:
                    samples.append((time.perf_counter(), gauge.updates, app.polls))
                await asyncio.sleep(0.01)
            if not isinstance(app.screen, (ResponseScreen, FaultScreen)):
                raise RuntimeError("the trial did not end within 120 s")
            await _until(lambda: app.last_row is not None and app.screen.is_mounted, 10)
            await pilot.pause(0)
            return {"samples": samples, "row": dict(app.last_row or {}),
                    "stream": dict((app.last_report or {}).get("stream") or {}), "poll_hz": app.poll_hz}

    try:
        return asyncio.run(go())
    finally:
        app.release()


def run(quick: bool = False) -> list[BenchResult]:
    out: list[BenchResult] = []
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        for sub in ("first", "trial"):
            (d / sub).mkdir()
        ours, bare, rig = first_screen(1 if quick else 3, d / "first", camera=not quick)
        out.append(BenchResult("ui.first_screen", ours * 1e3, "ms", baseline="bare Textual App",
                               baseline_value=bare * 1e3, ratio=bare / ours,
                               note=f"the sim rig opened behind it in {rig:.2f} s "
                                    f"(camera {'off' if quick else 'on'}); "
                                    f"best of {1 if quick else 3}, {SIZE[0]}x{SIZE[1]} headless"))
        r = trial_in_real_time(d / "trial")
        out.append(_gauge_rate(r["samples"], r["poll_hz"]))
        s, row = r["stream"], r["row"]
        n = int(s.get("underruns", 0)) + int(s.get("late_chunks", 0))
        out.append(BenchResult("ui.underruns", float(n), "count", baseline="no underrun",
                               baseline_value=0.0,
                               note=f"driver underruns {s.get('underruns')}, "
                                    f"late refills {s.get('late_chunks')}, "
                                    f"min queued {1e3 * (s.get('min_queued_s') or 0.0):.0f} ms, "
                                    f"outcome {row.get('outcome')}"
                                    + (f" ({row.get('reason')})" if row.get("reason") else "")
                                    + ", console in the same process"))
    return out


def _gauge_rate(samples: list[tuple[float, int, int]], poll_hz: float) -> BenchResult:
    """Gauge updates per wall second while RUNNING, against the poll rate (0 when the trial was
    stopped before two samples)."""
    if len(samples) < 2 or samples[-1][0] <= samples[0][0]:
        return BenchResult("ui.gauge_rate", 0.0, "Hz", baseline="telemetry poll rate", baseline_value=poll_hz,
                           ratio=0.0, note="the trial stopped before the gauges could be timed")
    (ta, ua, pa), (tb, ub, pb) = samples[0], samples[-1]
    rate = (ub - ua) / (tb - ta)
    return BenchResult("ui.gauge_rate", rate, "Hz", baseline="telemetry poll rate", baseline_value=poll_hz,
                       ratio=rate / poll_hz, note=f"{tb - ta:.2f} s RUNNING in real time; the app polled at "
                                                   f"{(pb - pa) / (tb - ta):.1f} Hz")


if __name__ == "__main__":  # pragma: no cover
    for res in run(quick=True):
        print(res)
