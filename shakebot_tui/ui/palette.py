"""The console's command palette entries (ctrl+p): every action with its key, so the palette
teaches the keys."""

from __future__ import annotations

from typing import Any, Iterable

from textual.app import SystemCommand

from shakebot_tui.engine import api


SCREENS = (   # (palette title with its key, what it is for, screen name)
    ("Home screen", "Rig status and the main menu", "home"),
    ("Calibrate  [c]", "Step resolution, perception scale and velocity factor", "calibrate"),
    ("PBR session  [p]", "Specimen, trials, responses and the response diagram", "session"),
    ("Play record  [r]", "Play a recorded accelerogram (.AT2, .csv, .txt)", "playback"),
    ("Replay profile  [f]", "Replay an experiment profile (TOML)", "profile"),
    ("Classroom  [l]", "A lesson: predict, shake, compare", "classroom"),
    ("Results  [s]", "Browse saved sessions and their response diagrams", "results"),
)


def console_commands(app: Any) -> Iterable[SystemCommand]:
    yield SystemCommand("E-stop  [F1 / F12 / Esc Esc]", "Emergency stop: stop the motor now",
                        app.action_estop)
    yield SystemCommand("Abort motion  [a]", "Bring the bed to rest along a ramp (no fault)", app.action_abort)
    yield SystemCommand("Home the bed  [h]", "Seek the left limit switch, x = 0 there", app.action_home)
    yield SystemCommand("Jog left 5 mm  [←, home screen]", "Move the bed 5 mm towards the left switch",
                        lambda: app.action_jog(-5.0))
    yield SystemCommand("Jog right 5 mm  [→, home screen]", "Move the bed 5 mm towards the right switch",
                        lambda: app.action_jog(5.0))
    for title, help_text, screen in SCREENS:
        yield SystemCommand(title, help_text, lambda screen=screen: app.open_screen(screen))
    yield SystemCommand("Last trial report  [m]", "Achieved vs desired motion of the last trial",
                        app.action_report)
    yield SystemCommand("Acknowledge fault", "Clear the current fault once its cause is gone",
                        lambda: app.submit(api.Acknowledge()))
