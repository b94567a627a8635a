"""A full-width line of text that changes on every telemetry poll (a phase, a title)."""

from __future__ import annotations

from rich.text import Text
from textual.widgets import Label


class TextLine(Label):
    """A label that lays the screen out again only when its height (its wrapped rows) changes.

    Label.update lays the whole screen out again, and a layout redraws every widget on it: on a
    200 x 60 console that cost about 90 ms of the main thread per poll, for a phase line whose
    percentage changes each poll. Give it a fixed width (the run panel's CSS: width 100%)."""

    def __init__(self, text: str = "", *, id: str | None = None, classes: str | None = None) -> None:
        super().__init__(text, id=id, classes=classes)
        self.shown: str | Text = text

    def _rows(self, text: str | Text) -> int:
        """Rows `text` takes at this width, word-wrapped as the label wraps it."""
        t = text if isinstance(text, Text) else Text(text)
        return max(1, len(t.wrap(self.app.console, max(1, self.size.width))))

    def show(self, text: str | Text) -> None:
        """Show `text` (nothing to do when it is what is shown, styles included)."""
        if text == self.shown:
            return
        relayout = not self.size.width or self._rows(text) != self._rows(self.shown)
        self.update(text, layout=relayout)
        self.shown = text
