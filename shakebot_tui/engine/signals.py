"""SIGTERM / SIGHUP (an SSH drop, a service stop) and SIGINT (Ctrl-C on a headless run): stop the
motor first, then exit.

Call `install(engine)` once from the MAIN thread (Python delivers signals there). The handler trips
a "signal" fault (rig.steps.stop() at once), lets the worker record the interrupted trial's row,
joins the worker (bounded) and raises SystemExit(128 + signum) so the process ends with the
conventional status. `install` returns a function that restores the previous handlers.
"""

from __future__ import annotations

import signal
from types import FrameType
from typing import TYPE_CHECKING, Any, Callable, Iterable

if TYPE_CHECKING:
    from shakebot_tui.engine.facade import Engine

#: What signal.signal() returns: a handler, SIG_DFL / SIG_IGN (ints), or None (not set from Python).
_Handler = Callable[[int, FrameType | None], Any] | int | None

DEFAULT_SIGNALS = tuple(s for s in (getattr(signal, "SIGTERM", None), getattr(signal, "SIGHUP", None),
                                    getattr(signal, "SIGINT", None)) if s is not None)


def install(engine: Engine, signals: Iterable[int] = DEFAULT_SIGNALS, *, exit: bool = True,
            timeout_s: float = 5.0, on_signal: Callable[[int], None] | None = None) -> Callable[[], None]:
    """Install the stop-then-exit handler for `signals`; returns a restore() function."""
    previous: dict[int, _Handler] = {}

    def handler(signum: int, frame: FrameType | None) -> None:
        name = signal.Signals(signum).name
        engine.trip("signal", f"{name} received: motion stopped before exit")
        if on_signal is not None:
            on_signal(signum)
        engine.shutdown(timeout_s)
        if exit:
            raise SystemExit(128 + signum)

    for s in signals:
        previous[s] = signal.signal(s, handler)

    def restore() -> None:
        for s, h in previous.items():
            signal.signal(s, h)

    return restore
