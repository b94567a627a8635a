"""Snapshot tests (pytest-textual-snapshot) of the home, session and fault screens at 80x24 and
120x40 (and the session at 160x48, where the live gauges sit beside the plan). Deterministic: the app is fed a fixed telemetry snapshot and fixed trial rows by a frozen
engine double defined here (no clock text on screen, no threads, no simulation)."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from drivers.rigconfig import load_rig
from shakebot_tui.engine.api import Fault, State, TelemetrySnapshot
from shakebot_tui.ui.app import ShakebotApp

SIZES = [(80, 24), (120, 40)]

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


def _app(snap: TelemetrySnapshot, rows=()) -> ShakebotApp:
    eng = FrozenEngine(snap, rows)
    return ShakebotApp(_rig(), eng, data_dir="/data", make_engine=lambda **kw: eng, projector_feed=False)


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_home(snap_compare, size):
    assert snap_compare(_app(READY), terminal_size=size, press=["_"])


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
        await pilot.pause(0.1)

    assert snap_compare(_app(READY, ROWS), terminal_size=size, run_before=start)


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_fault(snap_compare, size):
    assert snap_compare(_app(FAULTED), terminal_size=size, press=["_", "_"])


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
