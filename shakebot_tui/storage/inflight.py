"""The trial in flight (issue 13 item 6): a small `in-flight.toml` in the session folder says which
trial is running, from before the bed moves until its row is on disk, and how far it got (phase
and seconds into it, rewritten at most every PROGRESS_S of rig time). A crash or kill -9 leaves it
behind; reopening the session turns it into that trial's row (outcome aborted, the reason says the
process ended and where), so the folder shows that the specimen was shaken, and how far.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any, Mapping

import tomli_w

from shakebot_tui.storage.atomic import atomic_write_text

IN_FLIGHT_FILE = "in-flight.toml"
PROGRESS_S = 0.5


def _clean(row: Mapping[str, Any]) -> dict[str, Any]:
    """The row's TOML-safe values (None and non-finite floats left out)."""
    out: dict[str, Any] = {}
    for k, v in row.items():
        if v is None or (isinstance(v, float) and not math.isfinite(v)):
            continue
        if isinstance(v, (bool, int, float, str)):
            out[k] = v
    return out


class InFlight:
    """Writes and clears one session folder's in-flight record (engine worker thread only)."""

    def __init__(self, folder: str | Path) -> None:
        self.path = Path(folder) / IN_FLIGHT_FILE
        self._row: dict[str, Any] = {}
        self._phase = ""
        self._written_at = -math.inf

    def start(self, row: Mapping[str, Any]) -> None:
        """Trial `row['trial']` is about to move the bed (row: its row so far)."""
        self._row = _clean(row)
        self._phase, self._written_at = "", -math.inf
        self.progress("moving to start", 0.0, 0.0)

    def progress(self, phase: str, elapsed_s: float, t: float) -> None:
        """The trial is `elapsed_s` into `phase` at rig time t (written on a new phase, or every
        PROGRESS_S)."""
        if not self._row or (phase == self._phase and t - self._written_at < PROGRESS_S):
            return
        self._phase, self._written_at = phase, t
        doc = {"in_flight": {"phase": phase, "elapsed_s": float(elapsed_s)}, "row": self._row}
        try:
            atomic_write_text(self.path, tomli_w.dumps(doc))
        except OSError:
            pass   # a full disk must not stop the trial; the row itself reports what was lost

    def clear(self) -> None:
        """The trial's row is on disk."""
        self._row = {}
        try:
            self.path.unlink()
        except FileNotFoundError:
            pass


def read_in_flight(folder: str | Path) -> dict[str, Any] | None:
    """The row a crashed trial left (outcome aborted, the reason saying where it stopped), or None."""
    p = Path(folder) / IN_FLIGHT_FILE
    try:
        with open(p, "rb") as fh:
            doc = tomllib.load(fh)
    except (OSError, tomllib.TOMLDecodeError):
        return None
    row, info = doc.get("row"), doc.get("in_flight", {})
    if not isinstance(row, dict) or not isinstance(row.get("trial"), int):
        return None
    phase, elapsed = info.get("phase", "?"), info.get("elapsed_s", 0.0)
    duration = row.get("duration_s")
    how_far = (f"{elapsed:.2f} s into the motion of {duration:.2f} s" if phase == "motion" and isinstance(duration, float)
               else f"while {phase}")
    out = dict(row)
    out.update(outcome="aborted",
               reason=f"interrupted: the process ended during the trial ({how_far}); the bed may have moved")
    return out


def clear_in_flight(folder: str | Path) -> None:
    try:
        (Path(folder) / IN_FLIGHT_FILE).unlink()
    except FileNotFoundError:
        pass
