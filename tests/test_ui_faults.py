"""Faults in the console: a hardware e-stop on the simulated rig raises the fault modal, which names
the cause and what to do, refuses to close while the button is still pressed, and clears once it is
released and acknowledged. Also: every action is in the command palette, and the console command
fails with a one-line error on bad input."""

from __future__ import annotations

import asyncio
import subprocess
import sys

from shakebot_tui.engine.api import State
from shakebot_tui.ui.app import ShakebotApp
from shakebot_tui.ui.screens.fault import FaultScreen
from shakebot_tui.ui.screens.home import HomeScreen
from shakebot_tui.ui.testing import close_sim_app, on_screen, quick_rig_file, screen_text, sim_app, wait_for


def test_hardware_estop_fault_must_be_cleared_and_acknowledged(tmp_path):
    async def go():
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path))
        try:
            async with app.run_test(size=(80, 24)) as pilot:
                assert await on_screen(pilot, HomeScreen)
                app.rig.sim.faults.press_estop()
                scr = await on_screen(pilot, FaultScreen, 10)
                assert scr is not None
                assert await wait_for(pilot, lambda: "Release the" in screen_text(app), 10)
                assert "Emergency stop" in screen_text(app)                  # cause and what to do
                await pilot.press("enter")                                   # still pressed: refused
                assert await wait_for(pilot, lambda: "Not cleared" in screen_text(app), 10)
                assert isinstance(app.screen, FaultScreen) and app.engine.state == State.FAULTED
                app.rig.sim.faults.release_estop()
                assert await wait_for(pilot, lambda: "estop" not in app.snapshot.inputs, 10)
                # Textual's Button ignores a press during its 0.2 s "-active" effect: wait it out
                assert await wait_for(pilot, lambda: not scr.query_one("#ack").has_class("-active"), 5)
                await pilot.press("enter")
                assert await wait_for(pilot, lambda: not isinstance(app.screen, FaultScreen), 10)
                assert app.engine.state in (State.IDLE, State.READY)
        finally:
            close_sim_app(app)

    asyncio.run(go())


def test_every_action_is_in_the_command_palette(tmp_path):
    async def go():
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path))
        try:
            async with app.run_test(size=(80, 24)) as pilot:
                assert await on_screen(pilot, HomeScreen)
                return {c.title for c in app.get_system_commands(app.screen)}
        finally:
            close_sim_app(app)

    titles = asyncio.run(go())
    wanted = {"E-stop", "Abort motion", "Home the bed", "Jog left 5 mm", "Jog right 5 mm", "Home screen",
              "Calibrate", "PBR session", "Play record", "Replay profile", "Classroom", "Results",
              "Last trial report", "Acknowledge fault", "Quit"}
    names = {t.split("  [")[0] for t in titles}    # a title is the action, then its key: "Calibrate  [c]"
    assert wanted <= names
    for name in ("calibrate", "session", "playback", "profile", "classroom", "results"):
        assert name in ShakebotApp.SCREENS_BY_NAME


def _console(*args: str, tmp_path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "shakebot_tui", "console", *args],
                          capture_output=True, text=True, timeout=60,
                          env={"PATH": "/usr/bin:/bin", "SHAKEBOT_DATA": str(tmp_path)})


def test_console_rejects_bad_input_with_one_line(tmp_path):
    r = _console("--rig", str(tmp_path / "missing.toml"), tmp_path=tmp_path)
    assert r.returncode == 1 and r.stderr.count("\n") == 1 and "missing.toml" in r.stderr
    pi = tmp_path / "rig-pi.toml"
    pi.write_text('kind = "pi"\nname = "Pi"\n')
    r = _console("--rig", str(pi), "--fast", tmp_path=tmp_path)
    assert r.returncode == 1 and "--fast only applies to a simulated rig" in r.stderr


def test_a_stale_refusal_does_not_keep_the_fault_dialog_up_after_the_engine_cleared(tmp_path):
    """Two acknowledges in flight (a double Enter while the e-stop is still held): the first is
    refused, the second succeeds. Whatever order their events reach the console in, the dialog
    closes once the engine has left FAULTED."""
    from shakebot_tui.engine.api import Acknowledge, Refused

    async def go():
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path))
        try:
            async with app.run_test(size=(80, 24)) as pilot:
                app.rig.sim.faults.press_estop()
                scr = await on_screen(pilot, FaultScreen, 10)
                assert scr is not None
                scr.action_acknowledge()                       # refused: still pressed
                assert await wait_for(pilot, lambda: "Not cleared" in screen_text(app), 10)
                app.rig.sim.faults.release_estop()
                # no await from here: the console does not poll until both events are queued
                scr.action_acknowledge()                       # this one clears the fault ...
                assert app.engine.wait_idle(10) and app.engine.state != State.FAULTED
                app.engine._worker.emit(Refused(Acknowledge(), "cannot acknowledge: estop still active"))
                assert await wait_for(pilot, lambda: not isinstance(app.screen, FaultScreen), 10)
        finally:
            close_sim_app(app)

    asyncio.run(go())
