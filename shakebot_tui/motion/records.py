"""Accelerogram readers: PEER NGA .AT2, two-column (time, acceleration) and one-column text/CSV.

Units: "g", "m/s2" or "cm/s2" (aliases m/s^2, mps2, cm/s^2, gal). PEER .AT2 files are in g (their
header says so); a text file's units come from the `units` argument, else from a header row
naming them (`a_g`, `acc_mps2`, `cm/s2` ...), else g. Every malformed file raises RecordError
naming the file and the line.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drivers.rigconfig import G

UNITS = {"g": G, "m/s2": 1.0, "cm/s2": 0.01}
_ALIASES = {
    "g": "g", "G": "g",
    "m/s2": "m/s2", "m/s^2": "m/s2", "mps2": "m/s2", "m/s/s": "m/s2", "m/s**2": "m/s2",
    "cm/s2": "cm/s2", "cm/s^2": "cm/s2", "cmps2": "cm/s2", "cm/s/s": "cm/s2", "gal": "cm/s2",
}
_NPTS_DT = re.compile(r"NPTS\s*=\s*(\d+)\s*,?\s*DT\s*=\s*([-+0-9.EeDd]+)", re.IGNORECASE)
_SPLIT = re.compile(r"[,\s;]+")
_DELIM = re.compile(r"\s*[,;\t]\s*")  # a header's cells may hold spaces ("time (s)") when delimited


class RecordError(ValueError):
    """A ground-motion file could not be read; the message names the file and the line."""

    def __init__(self, path: str | Path, line: int | None, problem: str) -> None:
        self.path = str(path)
        self.line = line
        where = f"{self.path}, line {line}" if line is not None else self.path
        super().__init__(f"{where}: {problem}")


@dataclass(frozen=True, eq=False)
class Accelerogram:
    """A uniformly sampled ground acceleration (m/s^2) with its origin."""

    dt: float
    acc_mps2: np.ndarray
    name: str
    path: str
    units: str  # the file's units (the data is always converted to m/s^2)

    @property
    def npts(self) -> int:
        return int(self.acc_mps2.size)

    @property
    def duration_s(self) -> float:
        return self.dt * (self.npts - 1)

    @property
    def t(self) -> np.ndarray:
        return np.arange(self.npts) * self.dt

    @property
    def pga_mps2(self) -> float:
        return float(np.max(np.abs(self.acc_mps2)))

    @property
    def pga_g(self) -> float:
        return self.pga_mps2 / G


def normalise_units(units: str) -> str:
    key = units.strip()
    u = _ALIASES.get(key) or _ALIASES.get(key.lower())
    if u is None:
        raise ValueError(f"units = {units!r}: must be one of g, m/s2, cm/s2")
    return u


def _float(tok: str) -> float:
    return float(tok.replace("D", "E").replace("d", "e"))


def _is_at2(lines: list[str]) -> bool:
    return any(_NPTS_DT.search(ln) for ln in lines[:10])


def _read_at2(path: Path, lines: list[str], units: str | None) -> Accelerogram:
    hdr, mt = -1, None
    for i, ln in enumerate(lines[:10]):
        mt = _NPTS_DT.search(ln)
        if mt:
            hdr = i
            break
    assert mt is not None  # the caller checked _is_at2(lines)
    npts = int(mt.group(1))
    try:
        dt = _float(mt.group(2))
    except ValueError:
        raise RecordError(path, hdr + 1, f"DT = {mt.group(2)!r} is not a number") from None
    if not (math.isfinite(dt) and dt > 0):
        raise RecordError(path, hdr + 1, f"DT = {dt!r} must be > 0 s")
    if npts < 2:
        raise RecordError(path, hdr + 1, f"NPTS = {npts} must be at least 2")
    file_units = "g"
    stated = None  # (units, line) when the header names them
    for i, ln in enumerate(lines[:hdr]):
        up = ln.upper()
        if "UNITS OF" in up:
            tail = up.split("UNITS OF", 1)[1].strip()
            for prefix, name in (("G", "g"), ("CM/S", "cm/s2"), ("M/S", "m/s2")):
                if tail.startswith(prefix):
                    file_units, stated = name, (name, i + 1)
                    break
    u = normalise_units(units) if units else file_units
    if stated is not None and u != stated[0]:
        raise RecordError(path, stated[1], f"units = {units!r} contradicts this header, which says "
                                           f"{stated[0]}; leave the units out for this file")
    values: list[float] = []
    last = hdr + 1
    for i in range(hdr + 1, len(lines)):
        ln = lines[i].strip()
        if not ln:
            continue
        last = i + 1
        for tok in ln.split():
            try:
                x = _float(tok)
            except ValueError:
                raise RecordError(path, i + 1, f"{tok!r} is not a number") from None
            if not math.isfinite(x):
                raise RecordError(path, i + 1, f"{tok!r} is not a finite number")
            values.append(x)
        if len(values) > npts:
            raise RecordError(path, i + 1, f"more values than the header's NPTS = {npts}")
    if len(values) < npts:
        raise RecordError(path, last, f"the file ends after {len(values)} values; the header "
                                      f"(line {hdr + 1}) says NPTS = {npts}")
    acc = np.asarray(values) * UNITS[u]
    return Accelerogram(dt, acc, path.stem, str(path), u)


def _units_from_header(cols: list[str]) -> str | None:
    text = " ".join(cols).lower()
    for key, u in (("cm/s", "cm/s2"), ("cmps2", "cm/s2"), ("gal", "cm/s2"), ("m/s", "m/s2"),
                   ("mps2", "m/s2")):
        if key in text:
            return u
    if re.search(r"(^|[_\s(\[])g($|[\s)\]])", text):
        return "g"
    return None


def _read_columns(path: Path, lines: list[str], units: str | None, dt: float | None) -> Accelerogram:
    rows: list[list[float]] = []
    rowline: list[int] = []
    header_units = None
    ncol = None
    for i, raw in enumerate(lines):
        ln = raw.strip()
        if not ln or ln.startswith("#"):
            continue
        toks = [t for t in _SPLIT.split(ln) if t]
        try:
            vals = [_float(t) for t in toks]
        except ValueError:
            if not rows and ncol is None:  # one header row naming the columns
                header_units = _units_from_header(toks)
                ncol = len(_DELIM.split(ln)) if _DELIM.search(ln) else len(toks)
                continue
            bad = next(t for t in toks if not _is_number(t))
            raise RecordError(path, i + 1, f"{bad!r} is not a number") from None
        if not all(math.isfinite(v) for v in vals):
            raise RecordError(path, i + 1, "holds a non-finite value")
        if ncol is None:
            ncol = len(vals)
            if ncol not in (1, 2):
                raise RecordError(path, i + 1, f"{ncol} columns: expected 1 (acceleration, with dt) "
                                               f"or 2 (time s, acceleration)")
        elif ncol not in (1, 2):
            raise RecordError(path, i + 1, f"the header names {ncol} columns: expected 1 or 2")
        if len(vals) != ncol:
            raise RecordError(path, i + 1, f"{len(vals)} columns where the file has {ncol}")
        rows.append(vals)
        rowline.append(i + 1)
    if len(rows) < 2:
        raise RecordError(path, None, f"needs at least 2 samples, found {len(rows)}")
    arr = np.asarray(rows)
    u = normalise_units(units) if units else (header_units or "g")
    if ncol == 1:
        if dt is None:
            raise RecordError(path, None, "a one-column file needs the sample interval (dt, s)")
        step = float(dt)
        if not (math.isfinite(step) and step > 0):
            raise ValueError(f"dt = {dt!r}: must be a number > 0 s")
        acc = arr[:, 0]
    else:
        t = arr[:, 0]
        d = np.diff(t)
        if np.any(d <= 0):
            j = int(np.nonzero(d <= 0)[0][0]) + 1
            raise RecordError(path, rowline[j], f"time {t[j]!r} s does not increase")
        step = float((t[-1] - t[0]) / (t.size - 1))
        dev = np.abs(d - step)
        if np.max(dev) > 0.01 * step:
            j = int(np.argmax(dev)) + 1
            raise RecordError(path, rowline[j], f"time step {d[j - 1]:.6g} s differs from the mean "
                                                f"{step:.6g} s: samples must be uniformly spaced")
        if dt is not None and abs(float(dt) - step) > 0.01 * step:
            raise RecordError(path, None, f"dt = {dt} s given but the time column has {step:.6g} s")
        acc = arr[:, 1]
    return Accelerogram(step, acc * UNITS[u], path.stem, str(path), u)


def _is_number(tok: str) -> bool:
    try:
        _float(tok)
        return True
    except ValueError:
        return False


def read_record(path: str | Path, *, units: str | None = None, dt: float | None = None) -> Accelerogram:
    """Read a PEER .AT2, two-column (t, a) or one-column (a, with dt) accelerogram."""
    p = Path(path)
    if units is not None:
        normalise_units(units)  # reject bad units before touching the file
    try:
        text = p.read_text(encoding="utf-8", errors="replace")
    except FileNotFoundError:
        raise RecordError(p, None, "file not found") from None
    except OSError as exc:
        raise RecordError(p, None, f"cannot be read ({exc.strerror or exc})") from None
    lines = text.splitlines()
    if not lines:
        raise RecordError(p, None, "is empty")
    if p.suffix.upper() == ".AT2" or _is_at2(lines):
        if not _is_at2(lines):
            raise RecordError(p, min(4, len(lines)), "no 'NPTS= ..., DT= ...' header line in the "
                                                     "first 10 lines of this PEER .AT2 file")
        return _read_at2(p, lines, units)
    return _read_columns(p, lines, units, dt)
