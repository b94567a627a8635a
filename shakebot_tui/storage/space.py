"""Is the data folder fit to hold a session? Checked before anything moves, so a bad folder (a
file, read-only, full) never costs a calibration or a shaken specimen."""

from __future__ import annotations

import errno
import os
import shutil
from pathlib import Path

TIMESERIES_ROW_BYTES = 90        # one trial-NNNN.csv line: 6 cells of 9 significant digits
TIMESERIES_RATE_HZ = 200.0       # its grid (engine.results.TIMESERIES_DT = 5 ms)
TRIAL_OVERHEAD_S = 15.0          # baseline, settle and return recorded beside the motion, s
MARGIN_BYTES = 2_000_000         # session.toml, trials.csv, calibration records, the OS


class DataFolderError(ValueError):
    """The data folder cannot take the session: the message names the folder and what to do."""


def trial_bytes(duration_s: float) -> int:
    """The disk a trial of `duration_s` seconds of motion takes (its time series and row), bytes."""
    rows = (max(duration_s, 0.0) + TRIAL_OVERHEAD_S) * TIMESERIES_RATE_HZ
    return int(rows * TIMESERIES_ROW_BYTES) + 1_000


def _existing(p: Path, option: str) -> Path:
    """`p` or its nearest existing ancestor (DataFolderError when one of them cannot be read)."""
    probe = p
    try:
        while not probe.exists() and probe.parent != probe:
            probe = probe.parent
    except OSError as exc:
        raise DataFolderError(f"{option} {p}: {probe} cannot be read ({exc.strerror}); give a folder you can "
                              f"read and write") from None
    return probe


def check_data_folder(path: str | Path, *, need_bytes: int = 0, option: str = "--data") -> Path:
    """`path` (expanded) if it is, or can be created as, a writable folder with `need_bytes` (plus
    a margin) free; DataFolderError naming it and the fix otherwise. Nothing is created here."""
    p = Path(path).expanduser()
    probe = _existing(p, option)
    if not probe.is_dir():
        what = "is a file" if probe == p else f"{probe} is a file"
        raise DataFolderError(f"{option} {p}: {what}; give a folder for the data")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise DataFolderError(f"{option} {p}: {probe} is not writable; give a folder you can write to")
    try:
        free = shutil.disk_usage(probe).free
    except OSError as exc:
        raise DataFolderError(f"{option} {p}: cannot read its free space ({exc.strerror})") from None
    need = need_bytes + MARGIN_BYTES
    if free < need:
        raise DataFolderError(f"{option} {p}: {_mb(free)} free, the planned trials need about {_mb(need)}; "
                              f"free some space or give another folder")
    return p


def write_error_text(exc: OSError) -> str:
    """An OSError from a write, in the operator's words ('the disk is full', ...)."""
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return "the disk is full"
    if exc.errno == errno.EFBIG:
        return "the file is larger than the system allows"
    if exc.errno in (errno.EROFS, errno.EACCES, errno.EPERM):
        return "the folder is not writable"
    return exc.strerror or str(exc)


def _mb(n: int) -> str:
    return f"{n / 1e6:.1f} MB"
