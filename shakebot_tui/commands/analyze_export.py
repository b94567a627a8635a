"""`shakebot analyze` exports: the fragility table as CSV (one row per specimen and PGV/PGA line)."""

from __future__ import annotations

import csv
import io
from pathlib import Path

from shakebot_tui.storage.atomic import atomic_write_text

FRAGILITY_COLUMNS = ("specimen", "pgv_pga_s", "pgv_pga_min_s", "pgv_pga_max_s", "n", "n_toppled",
                     "median_g", "median_lo_g", "median_hi_g", "beta", "beta_lo", "beta_hi", "level",
                     "note")


def _cell(v: object) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def fragility_csv(result: dict) -> str:
    """The per-line lognormal fragilities of every specimen as CSV text (empty cell: none)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(FRAGILITY_COLUMNS)
    for s in result["specimens"]:
        frag = s.get("fragility")
        if not frag:
            continue
        for line in frag["lines"]:
            row = {"specimen": s["name"], "level": frag["level"], **line}
            w.writerow([_cell(row.get(c)) for c in FRAGILITY_COLUMNS])
    return buf.getvalue()


def check_csv_path(flag: str, path: str | None) -> None:
    """ValueError unless path ends in .csv and its folder exists."""
    if path is None:
        return
    p = Path(path)
    if p.suffix.lower() != ".csv":
        raise ValueError(f"{flag} {path}: the file name must end in .csv")
    if not p.parent.is_dir():
        raise ValueError(f"{flag} {path}: folder {p.parent} does not exist")


def write_exports(args, result: dict) -> None:
    """Write the files asked for (whole or not at all: atomic replace). OSError when one cannot be."""
    if getattr(args, "fragility_csv", None):
        atomic_write_text(args.fragility_csv, fragility_csv(result))
