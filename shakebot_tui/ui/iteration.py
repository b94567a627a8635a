"""Drive iteration from the console: experiments.iterate.Iteration driven by engine events.

Each pass is a RunTrial with a "dummy (iteration)" specimen; when its row arrives the model is
refitted on a worker thread (a fraction of a second of least squares) and the next pass is
submitted, until the pass is within tolerance, the passes run out, or a pass is refused or does
not complete (an abort, an e-stop or a fault ends the iteration: nothing is submitted after it).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from shakebot_tui.engine import api
from shakebot_tui.experiments.iterate import ITERATION_SPECIMEN, Iteration, IterationResult

DEFAULT_PASSES = 4


def _pct(v: Any) -> str:
    return f"{v:.1%}" if isinstance(v, float) else "-"


def pass_line(k: int, row: dict[str, Any]) -> str:
    """'pass 2: PGA ratio 1.004, RMS error 4.1 %' for the console."""
    a = row.get("run_pga_ratio")
    return (f"pass {k}: PGA ratio {a:.3f}" if isinstance(a, float) else f"pass {k}: no PGA ratio") + \
        f", RMS error {_pct(row.get('run_rms_error'))}"


def summary(res: IterationResult) -> str:
    """What the iteration ended with, for a notification."""
    if not res.rows:
        return f"Drive iteration: {res.reason}"
    best = res.rows[-1]
    drive = best.get("drive")
    return (f"Drive iteration: {res.reason}. Best pass: trial {best.get('trial')}, "
            f"{pass_line(0, best).split(': ', 1)[1]}"
            + (f"; its drive is kept as {drive} (a profile's [[trials]] drive = \"{drive}\" replays it)"
               if drive else "; the identified compensation was best"))


@dataclass
class ConsoleIteration:
    """One running iteration: `submit(cmd)` hands a RunTrial to the engine; `report(text)` shows
    progress; `done(result)` is called once at the end."""

    it: Iteration
    motion: api.MotionRequest
    accept_nominal: bool
    submit: Callable[[Any], None]
    report: Callable[[str], None]
    done: Callable[[IterationResult], None]
    pending: bool = False            # a pass was submitted and its row is awaited
    last: str = ""                   # the previous pass's figures (shown with the next pass)

    @classmethod
    def create(cls, app: Any, motion: api.MotionRequest, passes: int, **callbacks: Any) -> "ConsoleIteration":
        """For the app's rig, calibration and current session (IterationError when it cannot run)."""
        it = Iteration(motion, app.config, app.calibration, Path(app.engine.session.path), passes=passes)
        return cls(it, motion, bool(app.snapshot.calibration_nominal), **callbacks)

    def start(self) -> None:
        self._play()

    def _play(self) -> None:
        drive = self.it.next_drive()
        self.pending = True
        self.report(f"Drive iteration: pass {self.it.k + 1} of up to {self.it.passes}"
                    + (" (the identified compensation)" if drive is None else " (refitted drive)")
                    + (f"; {self.last}" if self.last else ""))
        # iterating is the remedy for a predicted miss: its passes (a dummy specimen) accept it
        self.submit(api.RunTrial(self.motion, api.SpecimenInfo(ITERATION_SPECIMEN), accept_nominal=self.accept_nominal,
                                 drive=drive, accept_miss=True))

    def on_event(self, ev: Any) -> dict[str, Any] | None | bool:
        """The row of the awaited pass (None: refused) when `ev` ends it, else False."""
        if not self.pending:
            return False
        if isinstance(ev, api.TrialCompleted):
            self.pending = False
            return dict(ev.row)
        if isinstance(ev, api.Refused) and isinstance(ev.command, api.RunTrial):
            self.pending = False
            return None
        return False

    def after(self, row: dict[str, Any] | None) -> bool:
        """Take a pass's row (on a worker thread: the refit); True when the next pass should play."""
        more = self.it.record(row)
        if row is not None:
            self.last = pass_line(self.it.k, row)
            self.report(f"Drive iteration: {self.last}" + ("; refitting the model" if more else ""))
        return more

    def next_or_done(self, more: bool) -> None:
        """On the UI thread after after(): play the next pass or finish."""
        if more:
            self._play()
        else:
            self.done(self.it.finish())
