"""`shakebot analyze` exports: the boundary (one row per specimen and PGV/PGA point) and the
fragility table (one row per specimen and PGV/PGA line) as CSV."""

from __future__ import annotations

import csv
import io
from pathlib import Path

from shakebot_tui.storage.atomic import atomic_write_text

FRAGILITY_COLUMNS = ("specimen", "pgv_pga_s", "pgv_pga_min_s", "pgv_pga_max_s", "n", "n_toppled",
                     "median_g", "median_lo_g", "median_hi_g", "beta", "beta_lo", "beta_hi", "level",
                     "note")


BOUNDARY_COLUMNS = ("specimen", "pgv_pga_s", "pga_g", "lo", "hi", "simultaneous_lo", "simultaneous_hi",
                    "level", "resample", "tested_pga_min_g", "tested_pga_max_g", "extrapolated")
PLOT_EXTENSIONS = (".png", ".svg", ".pdf")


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


def boundary_csv(result: dict) -> str:
    """Every specimen's boundary as CSV text: PGA (g) of the p = 0.5 contour at each PGV/PGA (s),
    its pointwise (lo, hi) and simultaneous bands at `level`, and the PGA tested there."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(BOUNDARY_COLUMNS)
    for s in result["specimens"]:
        band = s.get("band") or {}
        for p in s["boundary"]:
            row = {"specimen": s["name"], "pgv_pga_s": p["pgv_pga_s"], "pga_g": p["pga_g"],
                   "lo": p["lower_g"], "hi": p["upper_g"], "simultaneous_lo": p["simultaneous_lower_g"],
                   "simultaneous_hi": p["simultaneous_upper_g"], "level": band.get("level"),
                   "resample": band.get("resample"), "tested_pga_min_g": p["tested_pga_min_g"],
                   "tested_pga_max_g": p["tested_pga_max_g"], "extrapolated": int(p["extrapolated"])}
            w.writerow([_cell(row.get(c)) for c in BOUNDARY_COLUMNS])
    return buf.getvalue()


def check_plot_path(path: str | None) -> None:
    """ValueError unless the diagram file ends in a format the plot can write."""
    if path is not None and Path(path).suffix.lower() not in PLOT_EXTENSIONS:
        raise ValueError(f"--png {path}: unknown extension {Path(path).suffix or '(none)'!r} "
                         f"(allowed: {', '.join(PLOT_EXTENSIONS)})")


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
    if getattr(args, "boundary_csv", None):
        atomic_write_text(args.boundary_csv, boundary_csv(result))
    if getattr(args, "fragility_csv", None):
        atomic_write_text(args.fragility_csv, fragility_csv(result))
