"""Snapshot tests (pytest-textual-snapshot) of the home, session, results, classroom and fault
screens at 80x24, 120x40 and 200x60 (and the session at 160x48, where the live gauges sit beside
the plan); each also checks that no footer key label is cut. Deterministic: the app is fed a fixed
telemetry snapshot and fixed trial rows by a frozen engine double defined here (no clock text on
screen, no simulation; the classroom's theory line is waited for)."""

from __future__ import annotations

import csv
import io
import math
import os
import tempfile
from pathlib import Path
from types import SimpleNamespace

import pytest

from drivers.rigconfig import load_rig
from shakebot_tui.engine.api import Fault, State, TelemetrySnapshot
from shakebot_tui.ui.app import ShakebotApp
from shakebot_tui.ui.pollrate import UiLoad

SIZES = [(80, 24), (120, 40), (200, 60)]
RESULTS_DATA = Path(tempfile.gettempdir()) / "shakebot-snapshot-data"   # a fixed path: it is on screen

ROWS = [
    dict(trial=1, outcome="completed", motion_kind="pulse", pga_g=0.20, pgv_pga_s=0.10, response="balanced"),
    dict(trial=2, outcome="completed", motion_kind="pulse", pga_g=0.45, pgv_pga_s=0.10, response="toppled"),
    dict(trial=3, outcome="completed", motion_kind="pulse", pga_g=0.30, pgv_pga_s=0.10, response="balanced"),
    dict(trial=4, outcome="completed", motion_kind="pulse", pga_g=0.38, pgv_pga_s=0.10, response="toppled"),
    dict(trial=5, outcome="completed", motion_kind="pulse", pga_g=0.25, pgv_pga_s=0.15, response="toppled"),
    dict(trial=6, outcome="completed", motion_kind="pulse", pga_g=0.15, pgv_pga_s=0.15, response="balanced"),
]

READY = TelemetrySnapshot(state=State.READY, homed=True, position_m=0.1925, accel_rate_hz=200.0,
                          camera_fps=99.8, queued_s=0.0, calibration_age_s=3 * 3600.0,
                          calibration_nominal=False, calibration_id="20261213-120000")
FAULTED = TelemetrySnapshot(state=State.FAULTED, homed=False, position_m=None, accel_rate_hz=200.0,
                            camera_fps=99.8, inputs=("right_limit",), calibration_age_s=3 * 3600.0,
                            calibration_nominal=False,
                            fault=Fault("limit_switch", "right limit active at t = 12.345 s", 12.345))


class FrozenEngine:
    """Stands in for the Engine: always the same snapshot, no events, records commands."""

    alive = True

    def __init__(self, snap: TelemetrySnapshot, rows=()) -> None:
        self.snap = snap
        self.commands: list = []
        self.session = SimpleNamespace(path="/data/sessions/20261213-120000-granite-A",
                                       rows=lambda: [dict(r) for r in rows])
        self.telemetry = SimpleNamespace(snapshot=lambda: self.snap, traces=lambda: {})

    @property
    def state(self) -> State:
        return self.snap.state

    def start(self) -> None: ...
    def shutdown(self, timeout: float = 5.0) -> None: ...
    def submit(self, cmd) -> None: self.commands.append(cmd)
    def estop(self, reason: str = "") -> None: self.commands.append(("estop", reason))
    def poll_events(self) -> list: return []


def _rig():
    return SimpleNamespace(config=load_rig(), accel=object(), camera=object(),
                           steps=SimpleNamespace(stop=lambda: None))


def _app(snap: TelemetrySnapshot, rows=(), data_dir: str | Path = "/data") -> ShakebotApp:
    eng = FrozenEngine(snap, rows)
    app = ShakebotApp(_rig(), eng, data_dir=data_dir, make_engine=lambda **kw: eng, projector_feed=False)
    app.ui_load = UiLoad(budget=math.inf)   # the machine's own load must not change a snapshot
    return app


KEY_LABELS = ("F1/F12 E-STOP", "^p palette")


async def _labels_whole(pilot) -> None:
    """Every footer key label in one piece (the last row of the screen)."""
    from shakebot_tui.ui.testing import screen_text, wait_for

    await wait_for(pilot, lambda: screen_text(pilot.app).rstrip("\n ").count("\n") > 2
                   and screen_text(pilot.app).splitlines()[-1].strip() != "", 10)
    footer = screen_text(pilot.app).splitlines()[-1]
    for label in KEY_LABELS:
        assert label in footer, f"{label!r} cut or missing in the footer: {footer!r}"


def _results_data() -> Path:
    """A data folder with one session of fixed rows (written atomically: xdist workers share it)."""
    folder = RESULTS_DATA / "sessions" / "20261213-120000-granite-A"
    folder.mkdir(parents=True, exist_ok=True)
    cols = ["trial", "outcome", "motion_kind", "pga_g", "pgv_pga_s", "achieved_pga_g", "response"]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for r in ROWS:
        w.writerow({**{c: r.get(c, "") for c in cols}, "achieved_pga_g": round(r["pga_g"] * 1.02, 4)})
    for name, text in (("trials.csv", buf.getvalue()), ("session.toml", 'name = "granite-A"\n')):
        tmp = folder / f"{name}.{os.getpid()}"
        tmp.write_text(text)
        os.replace(tmp, folder / name)
    return RESULTS_DATA


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_home(snap_compare, size):
    assert snap_compare(_app(READY), terminal_size=size, run_before=_labels_whole)


@pytest.mark.parametrize("size", SIZES + [(160, 48)], ids=lambda s: f"{s[0]}x{s[1]}")
def test_session(snap_compare, size):
    async def start(pilot) -> None:
        await pilot.press("p")
        await pilot.pause(0.2)
        for ch in "granite-A":
            await pilot.press(ch)
        await pilot.press("enter")
        await pilot.pause(0.3)
        for inp in pilot.app.screen.query("Input"):
            inp.cursor_blink = False  # a blinking cursor is the only moving thing on screen
        await _labels_whole(pilot)

    assert snap_compare(_app(READY, ROWS), terminal_size=size, run_before=start)


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_results(snap_compare, size):
    async def start(pilot) -> None:
        await pilot.press("s")
        await pilot.pause(0.3)
        await _labels_whole(pilot)

    assert snap_compare(_app(READY, data_dir=_results_data()), terminal_size=size, run_before=start)


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_classroom(snap_compare, size):
    """The shipped lesson at its first vote, with the theory line drawn."""
    async def start(pilot) -> None:
        from shakebot_tui.ui.screens.classroom import ClassroomScreen
        from shakebot_tui.ui.testing import wait_for

        await pilot.press("l")
        await pilot.pause(0.3)
        scr = pilot.app.screen
        assert isinstance(scr, ClassroomScreen)
        scr.open_lesson(next(f for f in scr.files if f.name == "classroom-lesson.toml"))
        await pilot.pause(0.1)
        await pilot.press("n")
        assert await wait_for(pilot, lambda: scr.theory_line is not None, 60)
        for inp in scr.query("Input"):
            inp.cursor_blink = False
        await _labels_whole(pilot)

    assert snap_compare(_app(READY), terminal_size=size, run_before=start)


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_fault(snap_compare, size):
    async def start(pilot) -> None:
        await pilot.pause(0.3)
        await pilot.press("_", "_")

    assert snap_compare(_app(FAULTED), terminal_size=size, run_before=start)


def test_the_frozen_engine_and_the_real_one_are_engine_ports(tmp_path):
    """The console talks to an EnginePort: the scripted double above and the real Engine both are."""
    from shakebot_tui.engine.api import Engine, EnginePort
    from simrig import sim_rig

    assert isinstance(FrozenEngine(READY), EnginePort)
    rig = sim_rig(0.02)
    try:
        assert isinstance(Engine(rig, data_dir=tmp_path), EnginePort)
    finally:
        rig.close()
    assert not isinstance(object(), EnginePort)
