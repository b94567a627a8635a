"""The console's command palette entries (ctrl+p): every action with its key, so the palette
teaches the keys."""

from __future__ import annotations

from typing import Any, Iterable

from textual.app import SystemCommand

from shakebot_tui.engine import api


def console_commands(app: Any) -> Iterable[SystemCommand]:
    yield SystemCommand("E-stop  [F1 / F12 / Esc Esc]", "Emergency stop: stop the motor now",
                        app.action_estop)
    yield SystemCommand("Abort motion  [a]", "Bring the bed to rest along a ramp (no fault)", app.action_abort)
    yield SystemCommand("Home the bed  [h]", "Seek the left limit switch, x = 0 there", app.action_home)
    yield SystemCommand("Jog left 5 mm  [←, home screen]", "Move the bed 5 mm towards the left switch",
                        lambda: app.action_jog(-5.0))
    yield SystemCommand("Jog right 5 mm  [→, home screen]", "Move the bed 5 mm towards the right switch",
                        lambda: app.action_jog(5.0))
    yield SystemCommand("Home screen", "Rig status and the main menu", lambda: app.open_screen("home"))
    yield SystemCommand("Calibrate  [c]", "Step resolution, perception scale and velocity factor",
                        lambda: app.open_screen("calibrate"))
    yield SystemCommand("PBR session  [p]", "Specimen, trials, responses and the response diagram",
                        lambda: app.open_screen("session"))
    yield SystemCommand("Play record  [r]", "Play a recorded accelerogram (.AT2, .csv, .txt)",
                        lambda: app.open_screen("playback"))
    yield SystemCommand("Replay profile  [f]", "Replay an experiment profile (TOML)",
                        lambda: app.open_screen("profile"))
    yield SystemCommand("Classroom  [l]", "A lesson: predict, shake, compare",
                        lambda: app.open_screen("classroom"))
    yield SystemCommand("Results  [s]", "Browse saved sessions and their response diagrams",
                        lambda: app.open_screen("results"))
    yield SystemCommand("Last trial report  [m]", "Achieved vs desired motion of the last trial",
                        app.action_report)
    yield SystemCommand("Acknowledge fault", "Clear the current fault once its cause is gone",
                        lambda: app.submit(api.Acknowledge()))
