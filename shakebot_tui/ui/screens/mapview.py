"""The acceptance map in the console (motion.acceptance): where in the (PGV/PGA, PGA) plane this
rig, calibration and specimen plays cosine pulses, and how well, as terminal cells. Planned on a
worker thread (a cell is the engine's full plan: 64 of them take a few seconds here)."""

from __future__ import annotations

from typing import Any

from rich.text import Text
from textual import work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, VerticalScroll
from textual.screen import ModalScreen
from textual.widgets import Button, Label, Static

GRID = 8
STYLES = {".": "green", "~": "yellow", "!": "bold red", "?": "dim"}
LEGEND = (". within  ~ predicted miss (< 2x)  ! larger miss  ? no prediction\n"
          "refused: T travel V velocity A torque S step rate R resolution")


def map_text(m: Any) -> Text:
    """The map's rows with each cell coloured by what it is (motion.acceptance.text_rows)."""
    from shakebot_tui.motion.acceptance import text_rows

    t = Text()
    for line in text_rows(m):
        head, _, cells = line.partition(" g ")
        if cells and not line.startswith("PGV/PGA"):
            t.append(head + " g ")
            for ch in cells:
                t.append(ch, STYLES.get(ch, "cyan" if ch.isalpha() else ""))
        else:
            t.append(line)
        t.append("\n")
    return t


class MapScreen(ModalScreen[None]):
    """The acceptance map for the app's rig, calibration and the session's specimen mass."""

    BINDINGS = [Binding("escape,enter,g,q", "close", "Close")]

    def __init__(self, mass_kg: float) -> None:
        super().__init__()
        self.mass_kg = float(mass_kg)
        self.map: Any = None

    def compose(self) -> ComposeResult:
        with VerticalScroll(classes="modal-box", id="map-box"):
            yield Label(f"Acceptance map: cosine pulses with a {self.mass_kg:g} kg specimen", classes="modal-title")
            yield Static("planning every cell as the engine would ...", id="map-cells")
            yield Static(LEGEND, classes="dim")
            with Horizontal(classes="modal-buttons"):
                yield Button("Close (Enter)", id="close")

    def on_mount(self) -> None:
        app: Any = self.app     # the console's ShakebotApp: its rig config and calibration
        self._plan(app.config, app.gamma, app.dynamics, app.step_m)

    @work(thread=True, exclusive=True, group="map")
    def _plan(self, cfg: Any, gamma: float, dynamics: Any, step_m: float) -> None:
        from shakebot_tui.motion.acceptance import acceptance_map, default_axes

        k, a = default_axes(GRID, GRID)
        m = acceptance_map(cfg, gamma=gamma, dynamics=dynamics, step_m=step_m, mass_kg=self.mass_kg, kappas=k, pgas=a)
        self.app.call_from_thread(self._show, m)

    def _show(self, m: Any) -> None:
        self.map = m
        n = m.counts()
        summary = ", ".join(f"{v} {k}" for k, v in sorted(n.items()))
        app: Any = self.app
        note = "" if app.dynamics is not None else "\n(no identified plant: calibrate identify to see the fidelity)"
        self.query_one("#map-cells", Static).update(map_text(m) + Text(f"{m.pulses_per_rev} pulses/rev: {summary}{note}"))

    def on_button_pressed(self, event: Button.Pressed) -> None:
        event.stop()
        self.dismiss(None)

    def action_close(self) -> None:
        self.dismiss(None)
