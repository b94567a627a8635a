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
- ui.share_120x40, ui.share_200x60 (full run only): the same pulse with the camera on and the
  console governed as `shakebot` runs it, at those terminal sizes: the main thread's share of a
  core against pollrate.UI_BUDGET, with the trial's outcome, camera PGD, tracked frame rate and a
  Pi 4 estimate in the note.
Lives in ui/ (it drives Textual); commands/bench.py runs it with the other benchmarks.
"""

from __future__ import annotations

import asyncio
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

from textual.app import App, ComposeResult
from textual.widgets import Input, Static

from shakebot_tui.benchmarks import BenchResult
from shakebot_tui.benchmarks.cpu import PI4_CORE_FACTOR
from shakebot_tui.ui import pollrate

SIZE = (80, 24)
LARGE = (200, 60)   # the large-terminal trial (full run only): the console's heaviest drawing
MEDIUM = (120, 40)  # a common terminal, the same trial (full run only)
TRACE_REPEATS = 5   # redraws of the trial's trace timed after it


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


async def _start_pulse(app: Any, pilot: Any) -> Any:
    """Home, open the PBR session screen, start a session and confirm its first trial; returns
    the session screen (RuntimeError when a step does not come)."""
    from shakebot_tui.ui.screens.modals import ConfirmScreen
    from shakebot_tui.ui.screens.session import SessionScreen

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
    return scr


def trial_in_real_time(folder: Path, *, size: tuple[int, int] = SIZE, camera: bool = False,
                       governed: bool = False) -> dict:
    """One default PBR-session pulse on the real-time sim rig through the session screen: gauge
    updates, main-thread CPU and wall time while RUNNING, the app's poll rates, the trial's row and
    stream report. governed: as `shakebot` runs it (its CPU governor, pollrate.UiLoad, and its
    interpreter switch interval); otherwise the poll rate stays at the configured one."""
    from shakebot_tui.engine.api import State
    from shakebot_tui.ui.screens.fault import FaultScreen
    from shakebot_tui.ui.screens.modals import ResponseScreen
    from shakebot_tui.ui.testing import quick_rig_file, sim_app
    from shakebot_tui.ui.widgets.gauge import Gauge
    from shakebot_tui.ui.widgets.runpanel import RunPanel
    from shakebot_tui.ui.widgets.trace import TracePlot

    app = sim_app(folder, realtime=True, rig_file=quick_rig_file(folder, camera=camera),
                  ui_load=pollrate.UiLoad() if governed else None)

    async def go() -> dict:
        async with app.run_test(size=size) as pilot:
            scr = await _start_pulse(app, pilot)
            gauge = scr.query_one(RunPanel).query_one("#gauge-v", Gauge)
            plots = list(scr.query("RunPanel #run-trace").results(TracePlot))
            plot, plot_size = plots[0], (0, 0)   # the one on screen (a wide one may be hidden)
            samples: list[tuple[float, int, int, float, float]] = []
            # (wall s, gauge updates, app polls, main-thread CPU s, poll rate Hz)
            tracked: list[float] = []   # the tag tracker's frames/s while RUNNING (telemetry)
            end = time.monotonic() + 120
            # the trial ends at its response question, or in the fault dialog (a real-time stall on
            # a loaded machine is a result of this benchmark, reported in ui.underruns)
            while time.monotonic() < end and not isinstance(app.screen, (ResponseScreen, FaultScreen)):
                snap = app.engine.telemetry.snapshot()
                if snap.state == State.RUNNING:
                    if snap.camera_processed_fps > 0:   # 0 until the tracker's first budget window
                        tracked.append(snap.camera_processed_fps)
                    samples.append((time.perf_counter(), gauge.updates, app.polls, time.thread_time(),
                                    float(getattr(app, "poll_now_hz", app.poll_hz))))
                    plot = max(plots, key=lambda p: p.size.area)
                    plot_size = (plot.size.width, plot.size.height)
                await asyncio.sleep(0.01)
            if not isinstance(app.screen, (ResponseScreen, FaultScreen)):
                raise RuntimeError("the trial did not end within 120 s")
            await _until(lambda: app.last_row is not None and app.screen.is_mounted, 10)
            await pilot.pause(0)
            c0 = time.thread_time()
            for _ in range(TRACE_REPEATS):   # the trial's own trace, at its size while RUNNING
                plot.draw(*plot_size)
            perception = (app.last_report or {}).get("perception")   # AchievedReport or None
            return {"samples": samples, "row": dict(app.last_row or {}),
                    "n_camera": getattr(perception, "n_camera", None), "tracked_fps": tracked,
                    "trace_s": (time.thread_time() - c0) / TRACE_REPEATS,
                    "stream": dict((app.last_report or {}).get("stream") or {}), "poll_hz": app.poll_hz}

    interval = sys.getswitchinterval()
    if governed:
        sys.setswitchinterval(pollrate.SWITCH_INTERVAL_S)
    try:
        return asyncio.run(go())
    finally:
        sys.setswitchinterval(interval)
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
        if not quick:
            for size in (MEDIUM, LARGE):
                (d / f"{size[0]}x{size[1]}").mkdir()
                big = trial_in_real_time(d / f"{size[0]}x{size[1]}", size=size, camera=True, governed=True)
                out.append(_screen_share(big["samples"], big["row"], big["stream"], big["trace_s"],
                                         big["n_camera"], big["tracked_fps"], size=size))
    return out


def _gauge_rate(samples: list[tuple[float, int, int, float, float]], poll_hz: float) -> BenchResult:
    """Gauge updates per wall second while RUNNING, against the poll rate (0 when the trial was
    stopped before two samples)."""
    if len(samples) < 2 or samples[-1][0] <= samples[0][0]:
        return BenchResult("ui.gauge_rate", 0.0, "Hz", baseline="telemetry poll rate", baseline_value=poll_hz,
                           ratio=0.0, note="the trial stopped before the gauges could be timed")
    (ta, ua, pa, _, _), (tb, ub, pb, _, _) = samples[0], samples[-1]
    rate = (ub - ua) / (tb - ta)
    return BenchResult("ui.gauge_rate", rate, "Hz", baseline="telemetry poll rate", baseline_value=poll_hz,
                       ratio=rate / poll_hz, note=f"{tb - ta:.2f} s RUNNING in real time; the app polled at "
                                                   f"{(pb - pa) / (tb - ta):.1f} Hz")


def _screen_share(samples: list[tuple[float, int, int, float, float]], row: dict, stream: dict,
                  trace_s: float = 0.0, n_camera: int | None = None,
                  tracked_fps: list[float] | None = None, size: tuple[int, int] = LARGE) -> BenchResult:
    """The main thread's share of a core while RUNNING (the console's drawing and polling, with
    the benchmark's own 10 ms checks), against the governor's budget (ratio share / budget: <= 1
    means it held); the note gives the poll rates it ran at, what the trial achieved, and the CPU
    per poll plus a trace redraw (trace_s, CPU s) scaled to a Pi 4 at the governor's floor
    (benchmarks.cpu.PI4_CORE_FACTOR, stated), where every poll redraws the trace."""
    budget = pollrate.UI_BUDGET
    name = f"ui.share_{size[0]}x{size[1]}"
    if len(samples) < 2 or samples[-1][0] <= samples[0][0]:
        return BenchResult(name, 0.0, "core", baseline="UI budget", baseline_value=budget, ratio=0.0,
                           note="the trial stopped before the console could be timed")
    (ta, _, pa, ca, _), (tb, _, pb, cb, _) = samples[0], samples[-1]
    share = (cb - ca) / (tb - ta)
    per_poll = (cb - ca) / max(1, pb - pa)   # main-thread CPU s per poll, drawing included
    # at the floor every poll redraws the trace (above it, one in two to four): an upper bound
    pi4 = (per_poll + trace_s) * PI4_CORE_FACTOR * pollrate.MIN_HZ
    rates = sorted({s[4] for s in samples})
    pgd, want = row.get("achieved_pgd_m"), row.get("desired_pgd_m")
    pgd_txt = (f"camera PGD {1e3 * float(pgd):.1f} of {1e3 * float(want):.1f} mm"
               if pgd not in (None, "") and want not in (None, "") else "no camera PGD")
    pgd_txt += _camera_rate(n_camera, tracked_fps or [])
    return BenchResult(name, share, "core", baseline="UI budget", baseline_value=budget,
                       ratio=share / budget,
                       note=f"camera on, governed; polled at {rates[0]:g}-{rates[-1]:g} Hz over "
                            f"{tb - ta:.1f} s RUNNING; outcome {row.get('outcome')}"
                            + (f" ({row.get('reason')})" if row.get("reason") else "")
                            + f", {pgd_txt}, underruns {stream.get('underruns')}, min queued "
                              f"{1e3 * (stream.get('min_queued_s') or 0.0):.0f} ms; "
                              f"{1e3 * per_poll:.0f} ms per poll here, a trace redraw {1e3 * trace_s:.0f} "
                              f"ms: a Pi 4 (x{PI4_CORE_FACTOR}) at the {pollrate.MIN_HZ:g} Hz floor, "
                              f"a redraw every poll, <= {pi4:.2f} of a core")


def _camera_rate(n_camera: int | None, tracked_fps: list[float]) -> str:
    """' (N camera fixes, tracked at A-B fps)': the size of the tag track the trial's report was
    measured from (perception.report.AchievedReport.n_camera, baseline included) and the range of
    the tracker's frame rate while RUNNING (TelemetrySnapshot.camera_processed_fps, below the
    camera's rate when the CPU budget decimated); '' without either."""
    parts = [f"{n_camera} camera fixes"] if n_camera is not None else []
    if tracked_fps:
        parts.append(f"tracked at {min(tracked_fps):.0f}-{max(tracked_fps):.0f} fps")
    return f" ({', '.join(parts)})" if parts else ""


if __name__ == "__main__":  # pragma: no cover
    for res in run(quick=True):
        print(res)
