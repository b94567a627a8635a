"""Home: rig status with live rates, the bed position along the travel, the main menu."""

from __future__ import annotations

from rich.table import Table
from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Grid, Vertical
from textual.widgets import Button, Static

from drivers.rigconfig import G
from shakebot_tui.engine.api import MOVING, TelemetrySnapshot
from shakebot_tui.ui.screens.base import ConsoleScreen
from shakebot_tui.ui.text import STATE_HINT
from shakebot_tui.ui.widgets.position import PositionBar

MENU = (
    ("home-bed", "Home bed (h)", "home"),
    ("calibrate", "Calibrate (c)", "open('calibrate')"),
    ("session", "PBR session (p)", "open('session')"),
    ("playback", "Play record (r)", "open('playback')"),
    ("profile", "Run profile (f)", "open('profile')"),
    ("classroom", "Classroom (l)", "open('classroom')"),
    ("results", "Results (s)", "open('results')"),
)


def status_table(snap: TelemetrySnapshot, rig) -> Table:
    """Devices and their live rates; one row each."""
    t = Table.grid(padding=(0, 2))
    t.add_column(style="bold", no_wrap=True)
    t.add_column(no_wrap=True)
    t.add_column(no_wrap=True)
    t.add_column(style="bold", no_wrap=True)
    t.add_column(no_wrap=True)

    def flag(name: str, on_text: str, off_text: str) -> Text:
        on = name in snap.inputs
        return Text(on_text, "bold white on red") if on else Text(off_text, "green")

    # the fast virtual clock stands still while nothing moves: no samples arrive, and that is no fault
    still = getattr(rig, "simulated", False) and not getattr(rig.clock, "realtime", True) and snap.state not in MOVING

    def rate(v: float, want: float, unit: str, present: bool) -> Text:
        if not present:
            return Text("not fitted", "dim")
        if v <= 0 and still:
            return Text(f"{'--':>6} {unit}", "dim")
        style = "green" if v >= 0.8 * want else "yellow" if v > 0 else "red"
        return Text(f"{v:6.1f} {unit}", style)

    cfg = rig.config
    acc_ok = rig.accel is not None and cfg.accelerometer.enabled
    cam_ok = rig.camera is not None and cfg.camera.enabled
    acc_hz = snap.accel_rate_hz or _health_rate(rig.accel if acc_ok else None)
    cam_fps = snap.camera_fps or _health_rate(rig.camera if cam_ok else None)
    idle = Text("fast clock idle", "dim") if still and not (acc_hz or cam_fps) else Text("")
    t.add_row("Accelerometer", rate(acc_hz, cfg.accelerometer.rate_hz, "Hz", acc_ok),
              idle, "Left switch", flag("left_limit", "TRIPPED", "open"))
    t.add_row("Camera", rate(cam_fps, cfg.camera.fps, "fps", cam_ok), Text(""),
              "Right switch", flag("right_limit", "TRIPPED", "open"))
    q = Text(f"{snap.queued_s * 1000:5.0f} ms", "")
    t.add_row("Step queue", q, Text(f"underruns {snap.underruns}", "red" if snap.underruns else "dim"),
              "E-stop", flag("estop", "PRESSED", "released"))
    t.add_row("Engine", Text(snap.state.value, "bold"), Text(STATE_HINT.get(snap.state, ""), "dim"),
              "Driver alarm", flag("alarm", "ALARM", "ok"))
    return t


def _health_rate(dev) -> float:
    """The device's own measured rate (the engine publishes rates only while it streams)."""
    if dev is None:
        return 0.0
    try:
        return float(dev.health().rate_hz)
    except Exception:  # noqa: BLE001 - a status line must never take the console down
        return 0.0


class HomeScreen(ConsoleScreen):
    TITLE_TEXT = "Home"
    BINDINGS = [
        Binding("escape", "back", "Back", show=False),
        Binding("h", "app.home", "Home bed"),
        Binding("c", "app.open('calibrate')", "Calibrate", show=False),
        Binding("p", "app.open('session')", "PBR session"),
        Binding("r", "app.open('playback')", "Record", show=False),
        Binding("f", "app.open('profile')", "Profile", show=False),
        Binding("l", "app.open('classroom')", "Classroom", show=False),
        Binding("s", "app.open('results')", "Results", show=False),
        Binding("left,comma", "app.jog(-5)", "Jog ←", show=False),
        Binding("right,full_stop", "app.jog(5)", "Jog →", show=False),
        Binding("a", "app.abort", "Abort", show=False),
    ]

    def body(self) -> ComposeResult:
        m = self.app.mechanics
        with Vertical(id="home-body"):
            yield Static(self._rig_line(), id="rig-line")
            yield Static("", id="rig-status")
            yield Static("Bed position (←/→ jog 5 mm)", classes="section-title")
            yield PositionBar(m.travel_between_switches_m, m.travel_margin_m, id="home-position")
            with Grid(id="menu"):
                for bid, label, _ in MENU:
                    yield Button(label, id=bid, compact=True)
            yield Static(
                "[b]Start here:[/b] [b]h[/b] homes the bed (x = 0 at the left switch); [b]c[/b] "
                "calibrates (or trials run on nominal values); [b]p[/b] starts a PBR session. "
                "[b]F1[/b] (or Esc Esc) is the emergency stop on every screen; [b]ctrl+p[/b] lists "
                "every action.", id="home-hint")

    def _rig_line(self) -> Text:
        cfg = self.app.config
        m = cfg.mechanics
        t = Text()
        t.append(cfg.name, "bold")
        t.append(" (simulated table)" if cfg.simulated else " (real table)", "dim")
        t.append(f"  travel {m.travel_between_switches_m * 1000:.0f} mm, {m.max_velocity_mps:g} m/s, "
                 f"{m.max_acceleration_mps2 / G:.2f} g")
        return t

    def on_button_pressed(self, event: Button.Pressed) -> None:
        for bid, _, action in MENU:
            if event.button.id == bid:
                event.stop()
                self._run(action)

    def _run(self, action: str) -> None:
        if action == "home":
            self.app.action_home()
        else:
            self.app.open_screen(action[len("open('"):-2])

    def on_telemetry(self, snap: TelemetrySnapshot) -> None:
        if self.app.rig is None:
            msg = self.app.connect_error
            self.query_one("#rig-status", Static).update(
                Text(f"✗ Cannot open the rig: {msg}", "bold red") if msg else
                Text("Opening the rig ...", "bold yellow"))
            return
        self.query_one("#rig-status", Static).update(status_table(snap, self.app.rig))
        self.query_one("#home-position", PositionBar).set_position(snap.position_m, homed=snap.homed)
