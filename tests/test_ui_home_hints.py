"""Issue 14 item 13: the fast clock's idle rates are not shown as a red failure, the command palette
gives each action's key, and Esc closes the Keys panel (a second Esc is still the e-stop)."""

from __future__ import annotations

import asyncio
from types import SimpleNamespace

from shakebot_tui.engine.api import State, TelemetrySnapshot
from shakebot_tui.ui.screens.home import status_table
from shakebot_tui.ui.testing import close_sim_app, quick_rig_file, sim_app, wait_for


def _cells(table) -> list[str]:
    return [str(c) for col in table.columns for c in col._cells]


def _rig(realtime: bool):
    from drivers.rigconfig import load_rig

    cfg = load_rig()
    dev = SimpleNamespace(health=lambda: SimpleNamespace(rate_hz=0.0))
    return SimpleNamespace(config=cfg, accel=dev, camera=dev, simulated=True, clock=SimpleNamespace(realtime=realtime))


def test_idle_rates_on_the_fast_clock_are_not_a_failure():
    snap = TelemetrySnapshot(state=State.IDLE)
    fast = _cells(status_table(snap, _rig(False)))
    real = _cells(status_table(snap, _rig(True)))
    assert any("fast clock idle" in c for c in fast) and not any("0.0 Hz" in c for c in fast)
    assert any(c.strip() == "-- Hz" for c in fast)
    assert any("0.0 Hz" in c for c in real)            # in real time no samples is a real problem


def test_palette_keys_and_esc_closes_the_keys_panel(tmp_path):
    async def go():
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path))
        try:
            async with app.run_test(size=(100, 30)) as pilot:
                titles = [c.title for c in app.get_system_commands(app.screen)]
                for key in ("[h]", "[c]", "[p]", "[r]", "[f]", "[l]", "[s]", "[a]", "[F1 / F12 / Esc Esc]"):
                    assert any(key in t for t in titles), (key, titles)
                app.action_show_help_panel()
                assert await wait_for(pilot, lambda: bool(app.screen.query("HelpPanel")), 5)
                await pilot.press("escape")
                assert await wait_for(pilot, lambda: not app.screen.query("HelpPanel"), 5)
                await pilot.pause(0.5)                 # past the double-Esc window
                assert app.engine.state is not State.FAULTED
        finally:
            close_sim_app(app)

    asyncio.run(go())
