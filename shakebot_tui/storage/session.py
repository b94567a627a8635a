"""Session folders: ``<data>/sessions/<YYYYmmdd-HHMMSS>-<name>/`` holding

- ``session.toml``  rig, calibration snapshot, specimen, profile (rewritten atomically),
- ``trials.csv``    one row per trial, appended then flushed + fsynced before the next trial,
- ``trial-NNNN.csv`` the trial's time series (written atomically BEFORE its row is appended, so a
  row on disk always has its complete time series).

Reopening a session (after a crash or on purpose) keeps every complete row, moves a line that is
not a whole row (a write cut short by a power loss, ``kill -9`` or a full disk) to
``trials-damaged.txt`` and resumes numbering after the highest trial seen.
"""

from __future__ import annotations

import csv
import io
import math
import re
import shutil
import threading
import tomllib
from datetime import datetime
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import tomli_w

from shakebot_tui.storage.atomic import append_durable, atomic_write_text
from shakebot_tui.storage.inflight import InFlight, clear_in_flight, read_in_flight
from shakebot_tui.storage.paths import session_folder_name, slug
from shakebot_tui.storage.space import DataFolderError, write_error_text
from shakebot_tui.storage.trialcsv import header_line, parse_cell, read_trials_text, row_line, trial_of
from shakebot_tui.storage.trialrow import (  # noqa: F401 - TRIAL_COLUMNS etc. re-exported for readers
    BOOL_COLUMNS, FLOAT_COLUMNS, INT_COLUMNS, OUTCOMES, RESPONSES, TRIAL_COLUMNS, TrialRow,
)

SESSION_FILE = "session.toml"
TRIALS_FILE = "trials.csv"
DAMAGED_FILE = "trials-damaged.txt"   # lines of trials.csv that were not whole rows, kept verbatim
_STAMP = "%Y%m%d-%H%M%S"
_DIR_RE = re.compile(r"^(\d{8}-\d{6})-(.+)$")
_TS_RE = re.compile(r"^trial-(\d{4,})\.csv$")


def sessions_dir(data_dir: str | Path) -> Path:
    return Path(data_dir) / "sessions"


def timeseries_name(trial: int) -> str:
    return f"trial-{trial:04d}.csv"


def drive_name(trial: int) -> str:
    """The iterated drive a trial played (drive-NNNN.csv)."""
    return f"drive-{trial:04d}.csv"


def read_trials(path: str | Path) -> list[dict[str, Any]]:
    """The complete rows of a trials.csv (a torn last line is ignored)."""
    p = Path(path)
    if p.is_dir():
        p = p / TRIALS_FILE
    if not p.exists():
        return []
    return read_trials_text(p.read_text(encoding="utf-8"))[1]


def read_timeseries(path: str | Path) -> dict[str, np.ndarray]:
    """A trial-NNNN.csv -> {column: float array} (empty cells are NaN)."""
    with open(path, encoding="utf-8", newline="") as fh:
        lines = list(csv.reader(fh))
    header = lines[0]
    data = np.array([[float(c) if c != "" else np.nan for c in row] for row in lines[1:]], dtype=float)
    data = data.reshape(-1, len(header))
    return {c: data[:, i] for i, c in enumerate(header)}


def _toml_clean(v: Any) -> Any:
    """Drop None values, turn tuples/arrays/paths into TOML-able values."""
    if isinstance(v, Mapping):
        return {str(k): _toml_clean(x) for k, x in v.items() if x is not None}
    if isinstance(v, (list, tuple, np.ndarray)):
        return [_toml_clean(x) for x in (v.tolist() if isinstance(v, np.ndarray) else v) if x is not None]
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, Path):
        return str(v)
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    return v


def _named(folder: Path) -> str | None:
    """The name in a session folder's session.toml (None when it cannot be read)."""
    try:
        with open(folder / SESSION_FILE, "rb") as fh:
            name = tomllib.load(fh).get("session", {}).get("name")
    except (OSError, tomllib.TOMLDecodeError):
        return None
    return name if isinstance(name, str) else None


class Session:
    """One session folder. Methods are thread-safe; the engine worker is the only writer."""

    def __init__(self, path: Path, meta: dict[str, Any], header: list[str], rows: list[dict[str, Any]],
                 next_trial: int) -> None:
        self.path = path
        self._meta = meta
        self._header = header
        self._rows = rows
        self._next = next_trial
        self._lock = threading.Lock()
        self.in_flight = InFlight(path)   # the running trial's trace until its row is written
        self.repairs: list[str] = []      # what open() found and mended, in the operator's words

    # ---- construction ---------------------------------------------------------------------------
    @classmethod
    def create(cls, data_dir: str | Path, name: str, *, now: datetime | None = None,
               **sections: Any) -> "Session":
        """A new folder ``<data>/sessions/<stamp>-<name>`` with session.toml and an empty trials.csv.
        `sections` (rig=..., calibration=..., specimen=..., profile=...) go into session.toml."""
        now = (now or datetime.now()).astimezone().replace(microsecond=0)
        base = sessions_dir(data_dir)
        meta = {"session": {"name": name, "created_at": now.isoformat()}}
        meta.update({k: v for k, v in sections.items() if v is not None})
        stem = f"{now.strftime(_STAMP)}-{session_folder_name(name)}"
        path = base / stem
        try:
            base.mkdir(parents=True, exist_ok=True)
            n = 1
            while path.exists():
                n += 1
                path = base / f"{stem}-{n}"
            path.mkdir()
        except OSError as exc:
            raise DataFolderError(f"cannot create the session folder {path}: {write_error_text(exc)}") from None
        try:
            atomic_write_text(path / SESSION_FILE, tomli_w.dumps(_toml_clean(meta)))
            atomic_write_text(path / TRIALS_FILE, header_line(TRIAL_COLUMNS))
        except OSError as exc:   # no half-made session is left behind
            shutil.rmtree(path, ignore_errors=True)
            raise DataFolderError(f"cannot write the session {path}: {write_error_text(exc)}") from None
        return cls(path, meta, list(TRIAL_COLUMNS), [], 1)

    @classmethod
    def open(cls, path: str | Path) -> "Session":
        """Reopen an existing session folder: damaged lines are moved aside (`repairs` says what was
        mended), an interrupted trial is recorded, numbering resumes after every trial seen."""
        p = Path(path)
        if not (p / SESSION_FILE).exists() and not (p / TRIALS_FILE).exists():
            raise FileNotFoundError(f"{p} is not a session folder (no {SESSION_FILE} or {TRIALS_FILE})")
        meta: dict[str, Any] = {}
        if (p / SESSION_FILE).exists():
            with open(p / SESSION_FILE, "rb") as fh:
                meta = tomllib.load(fh)
        tp = p / TRIALS_FILE
        text = tp.read_text(encoding="utf-8") if tp.exists() else ""
        header, rows, damaged = read_trials_text(text)
        repairs: list[str] = []
        if damaged:
            # kept, not lost: the lines go to trials-damaged.txt before trials.csv is rewritten
            append_durable(p / DAMAGED_FILE, "".join(line + "\n" for line in damaged))
            repairs.append(f"{len(damaged)} damaged line(s) of {TRIALS_FILE} (a write cut short) moved to "
                           f"{DAMAGED_FILE}; the {len(rows)} complete row(s) are kept")
        if damaged or not text:
            # Rewrite without the fragment so the next append starts on a fresh line.
            atomic_write_text(tp, header_line(header) + "".join(row_line(header, r) for r in rows))
        left = read_in_flight(p)          # a trial the process did not live to record
        if left is not None:
            if all(r.get("trial") != left["trial"] for r in rows):
                line = row_line(header, {k: v for k, v in left.items() if k in header})
                append_durable(tp, line)
                rows.append({c: parse_cell(c, v) for c, v in zip(header, next(csv.reader([line])))})
                repairs.append(f"trial {left['trial']} was interrupted: recorded as aborted")
            clear_in_flight(p)
        top = max([r["trial"] for r in rows if isinstance(r.get("trial"), int)] + [trial_of(d) for d in damaged] + [0])
        for f in p.glob("trial-*.csv"):
            m = _TS_RE.match(f.name)
            if m:
                top = max(top, int(m.group(1)))
        session = cls(p, meta, header, rows, top + 1)
        session.repairs = repairs
        return session

    @classmethod
    def find(cls, data_dir: str | Path, name: str) -> Path | None:
        """The newest existing session folder named `name` under data_dir, or None."""
        wants = {session_folder_name(name), slug(name, "session")}   # and as older versions named it
        base = sessions_dir(data_dir)
        if not base.is_dir():
            return None
        hits = []
        for d in base.iterdir():
            m = _DIR_RE.match(d.name)
            if not (d.is_dir() and m):
                continue
            rest = m.group(2)
            if any(rest == w or (rest.startswith(w + "-") and rest[len(w) + 1:].isdigit()) for w in wants):
                hits.append(d)
        hits = [d for d in hits if _named(d) in (name, None)]   # "rock-2" is a name too, not rock's second
        return sorted(hits)[-1] if hits else None

    @classmethod
    def open_or_create(cls, data_dir: str | Path, name: str | None, **sections: Any) -> "Session":
        """Resume the newest session called `name` if there is one, else create it. name=None
        always creates a new session named "session"."""
        if name:
            found = cls.find(data_dir, name)
            if found is not None:
                return cls.open(found)
        return cls.create(data_dir, name or "session", **sections)

    # ---- reading ---------------------------------------------------------------------------------
    @property
    def name(self) -> str:
        return str(self._meta.get("session", {}).get("name", self.path.name))

    @property
    def next_trial(self) -> int:
        with self._lock:
            return self._next

    @property
    def meta(self) -> dict[str, Any]:
        with self._lock:
            return dict(self._meta)

    def rows(self) -> list[dict[str, Any]]:
        """Copies of every trial row, in order."""
        with self._lock:
            return [dict(r) for r in self._rows]

    # ---- writing ---------------------------------------------------------------------------------
    def discard_if_empty(self) -> bool:
        """Remove the folder if no trial was ever started in it (only session.toml and a header-only
        trials.csv inside). Returns True if it was removed. Never touches a folder with data."""
        with self._lock:
            if self._rows or self._next != 1:
                return False
            try:
                names = {f.name for f in self.path.iterdir()}
                if not names <= {SESSION_FILE, TRIALS_FILE}:
                    return False
                tp = self.path / TRIALS_FILE
                if tp.exists() and read_trials_text(tp.read_text(encoding="utf-8"))[1]:
                    return False
                for n in names:
                    (self.path / n).unlink()
                self.path.rmdir()
            except OSError:
                return False
            return True

    def reserve_trial(self) -> int:
        """Take the next trial number (never reused, even if the trial is not recorded)."""
        with self._lock:
            n = self._next
            self._next += 1
            return n

    def update_meta(self, **sections: Any) -> None:
        """Replace top-level tables of session.toml (atomically)."""
        with self._lock:
            self._meta.update({k: v for k, v in sections.items() if v is not None})
            atomic_write_text(self.path / SESSION_FILE, tomli_w.dumps(_toml_clean(self._meta)))

    def write_timeseries(self, trial: int, columns: Mapping[str, np.ndarray], *, name: str | None = None) -> Path:
        """Write trial-NNNN.csv (or `name`) atomically from equal-length columns (NaN -> empty cell)."""
        names = list(columns)
        arrs = [np.asarray(columns[c], dtype=float) for c in names]
        n = len(arrs[0]) if arrs else 0
        if any(len(a) != n for a in arrs):
            raise ValueError("time-series columns must have equal lengths")
        buf = io.StringIO()
        buf.write(",".join(names) + "\n")
        if n:
            cells = [np.char.mod("%.9g", np.nan_to_num(a, nan=0.0)).astype(object) for a in arrs]
            for a, c in zip(arrs, cells):
                c[~np.isfinite(a)] = ""
            buf.writelines(",".join(r) + "\n" for r in zip(*cells))
        p = self.path / (name or timeseries_name(trial))
        atomic_write_text(p, buf.getvalue())
        return p

    def append_trial(self, row: Mapping[str, Any]) -> dict[str, Any]:
        """Append one row to trials.csv and fsync it before returning. Returns the row as stored
        (typed as read back)."""
        trial = row.get("trial")
        if isinstance(trial, bool) or not isinstance(trial, int) or trial < 1:
            raise ValueError(f"a trial row needs a trial number >= 1; got {trial!r}")
        if row.get("outcome") not in OUTCOMES:
            raise ValueError(f"outcome must be one of {', '.join(OUTCOMES)}; got {row.get('outcome')!r}")
        TrialRow.from_mapping(row)   # every key a column: a misspelt one would be lost silently
        with self._lock:
            if any(r.get("trial") == trial for r in self._rows):
                raise ValueError(f"trial {trial} is already recorded in {self.path / TRIALS_FILE}")
            line = row_line(self._header, row)
            try:
                append_durable(self.path / TRIALS_FILE, line)
            except OSError as exc:   # nothing half-written is left (append_durable rolls back)
                raise OSError(exc.errno, f"trial {trial}'s row could not be written to {self.path / TRIALS_FILE}: "
                                         f"{write_error_text(exc)}; the file holds the earlier rows unchanged") from exc
            stored = {c: parse_cell(c, v) for c, v in zip(self._header, next(csv.reader([line])))}
            self._rows.append(stored)
            self._next = max(self._next, trial + 1)
            return dict(stored)

    def set_response(self, trial: int, response: str) -> dict[str, Any]:
        """Set a recorded trial's response and rewrite trials.csv atomically. Returns the new row."""
        if response not in RESPONSES:
            raise ValueError(f"response must be one of {', '.join(RESPONSES)}; got {response!r}")
        with self._lock:
            for r in self._rows:
                if r.get("trial") == trial:
                    break
            else:
                raise ValueError(f"trial {trial} is not recorded in this session")
            new_rows = [dict(x, response=response) if x.get("trial") == trial else x for x in self._rows]
            atomic_write_text(self.path / TRIALS_FILE,
                              header_line(self._header) + "".join(row_line(self._header, x) for x in new_rows))
            self._rows = new_rows
            return dict(next(x for x in new_rows if x.get("trial") == trial))
