"""Big, room-readable figures for the classroom and the projector: a caption over Textual `Digits`
(countdown, live PGA, vote tally), and a result banner (TOPPLED / BALANCED) as a solid block."""

from __future__ import annotations

from rich.text import Text
from textual.app import ComposeResult
from textual.containers import Vertical
from textual.widgets import Digits, Label, Static

RESULT_STYLES = {"toppled": "bold white on dark_red", "balanced": "bold white on dark_green"}


class BigBoard(Vertical):
    """show(caption, value): value in 3-row digits (0-9 . : + - and A-F only), caption above."""

    DEFAULT_CSS = """
    BigBoard { height: auto; }
    BigBoard > Label { width: 100%; text-style: bold; }
    BigBoard > Digits { width: auto; }
    """

    def __init__(self, *, id: str | None = None, classes: str | None = None) -> None:
        super().__init__(id=id, classes=classes)
        self.caption = ""
        self.value = ""

    def compose(self) -> ComposeResult:
        yield Label("", classes="board-caption")
        yield Digits("")

    def show(self, caption: str, value: str) -> None:
        self.caption, self.value = caption, value
        self.query_one(Label).update(Text(caption))   # plain text, never markup (titles come from files)
        self.query_one(Digits).update(value)


def banner_text(result: str, width: int) -> Text:
    """The result word spaced out on a solid band (3 rows) a room can read; '' = blank."""
    if not result:
        return Text("")
    word = " ".join(result.upper())
    style = RESULT_STYLES.get(result, "bold black on yellow")
    w = max(len(word) + 4, width)
    pad = (w - len(word)) // 2
    row = " " * w
    return Text("\n").join([Text(row, style), Text(" " * pad + word + " " * (w - pad - len(word)), style),
                            Text(row, style)])


class ResultBanner(Static):
    """The block's result, big (set_result('toppled' | 'balanced' | 'skipped' | ''))."""

    DEFAULT_CSS = "ResultBanner { height: auto; width: 100%; }"

    def __init__(self, *, id: str | None = None, classes: str | None = None) -> None:
        super().__init__("", id=id, classes=classes)
        self.result = ""

    def set_result(self, result: str) -> None:
        self.result = result
        self.refresh(layout=True)

    def render(self) -> Text:
        return banner_text(self.result, self.size.width or 30)
