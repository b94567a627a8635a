"""Small modals: place-the-specimen confirmation, toppled/balanced/skip, achieved-motion report."""

from __future__ import annotations

from typing import Any, Callable

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.screen import ModalScreen, Screen
from textual.widgets import Button, Label, Static


class ConfirmScreen(ModalScreen[bool]):
    """A question with Go (Enter / y) and Cancel (n / Esc). default_go=False: no button has focus,
    so Enter does nothing and the operator must press y (or click)."""

    BINDINGS = [Binding("y", "answer(True)", "Go"), Binding("n,escape", "answer(False)", "Cancel")]

    def __init__(self, title: str, body: str, go: str = "Go", *, default_go: bool = True) -> None:
        super().__init__()
        self.title_text, self.body_text, self.go = title, body, go
        self.default_go = default_go

    def compose(self) -> ComposeResult:
        with Vertical(classes="modal-box"):
            yield Label(self.title_text, classes="modal-title")
            yield Static(self.body_text)
            with Horizontal(classes="modal-buttons"):
                yield Button(f"{self.go} (y)", id="go", variant="success")
                yield Button("Cancel (n)", id="cancel")

    def on_mount(self) -> None:
        if self.default_go:
            self.query_one("#go", Button).focus()

    def on_button_pressed(self, event: Button.Pressed) -> None:
        event.stop()
        self.dismiss(event.button.id == "go")

    def action_answer(self, yes: bool) -> None:
        self.dismiss(yes)


def ask(owner: Screen, dialog: ModalScreen[Any], callback: Callable[[Any], None]) -> bool:
    """Push `dialog` (callback gets its answer) over `owner`, unless `owner` is no longer the top
    screen: returns whether it was pushed.

    Keys typed ahead are queued to the screen that was on top when they came. A quick double Enter
    (or keys an SSH link delivers together) ran a screen's "shake" action twice, so a second "Place
    the PBR" dialog stood under the first: the first's y started the trial, the second then covered
    the live gauges for the whole motion, and its y would have shaken the same motion again."""
    if owner.app.screen is not owner:
        return False
    owner.app.push_screen(dialog, callback)
    return True


class ConfirmNoDefaultScreen(ConfirmScreen):
    """ConfirmScreen with no button focused: Enter does nothing, the operator presses y or n."""

    AUTO_FOCUS = ""       # not None: None inherits the app's "*" (the first button)

    def __init__(self, title: str, body: str, go: str = "Go") -> None:
        super().__init__(title, body, go, default_go=False)


class ResponseScreen(ModalScreen[str]):
    """Did the specimen topple? Returns 'toppled', 'balanced' or 'unknown' (skip). No button has
    focus: Enter records nothing, the operator presses t, b or s (or clicks)."""

    AUTO_FOCUS = ""

    BINDINGS = [Binding("t", "answer('toppled')", "Toppled"),
                Binding("b", "answer('balanced')", "Balanced"),
                Binding("s", "answer('unknown')", "Skip")]

    def __init__(self, trial: int, motion_text: str, hint: str = "") -> None:
        super().__init__()
        self.trial, self.motion_text, self.hint = trial, motion_text, hint

    def compose(self) -> ComposeResult:
        with Vertical(classes="modal-box", id="response-box"):
            yield Label(f"Trial {self.trial}: what did the specimen do?", classes="modal-title")
            yield Static(self.motion_text)
            if self.hint:
                yield Static(self.hint, classes="dim")
            with Horizontal(classes="modal-buttons"):
                yield Button("Toppled (t)", id="toppled", variant="error")
                yield Button("Balanced (b)", id="balanced", variant="success")
                yield Button("Skip (s)", id="unknown")

    def on_button_pressed(self, event: Button.Pressed) -> None:
        event.stop()
        self.dismiss(str(event.button.id))

    def action_answer(self, response: str) -> None:
        self.dismiss(response)
