"""Binary overturning outcomes read from our sessions' trials.csv or from external CSVs.

Read with the csv module by column name (so any CSV works with a column mapping). Responses may
be toppled/balanced, 1/0, yes/no, true/false (also y/n, t/f, overturned/standing); unknown or empty
responses (and aborted trials) are dropped and counted.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from drivers.rigconfig import G

TRIALS_FILE = "trials.csv"
DEFAULT_PGA_COLUMN = "pga_g"
DEFAULT_PGV_PGA_COLUMN = "pgv_pga_s"
DEFAULT_RESPONSE_COLUMN = "response"
# columns that name the ground motion / record / group a trial belongs to, in order of preference:
# trials of one motion share its peculiarities, so resampling and cross-validation go by group
GROUP_COLUMNS = ("ground_motion", "record", "motion", "record_name", "group", "session")

_TRUE = frozenset({"toppled", "1", "yes", "y", "true", "t", "overturned", "1.0"})
_FALSE = frozenset({"balanced", "0", "no", "n", "false", "f", "standing", "0.0"})
_UNKNOWN = frozenset({"", "unknown", "na", "n/a", "nan", "none", "?", "-"})


class OutcomeError(ValueError):
    """The outcome file or one of its cells is not usable; the message names which and why."""


def parse_response(value: str) -> bool | None:
    """'toppled'/1/yes/true -> True, 'balanced'/0/no/false -> False, unknown/empty -> None."""
    v = str(value).strip().lower()
    if v in _TRUE:
        return True
    if v in _FALSE:
        return False
    if v in _UNKNOWN:
        return None
    raise ValueError(f"{value!r} is not a response (allowed: toppled/balanced, 1/0, yes/no, "
                     f"true/false, or unknown/empty to skip the row)")


@dataclass(frozen=True)
class Outcomes:
    """Outcomes of one specimen: PGA (g), PGV/PGA (s), toppled (bool), one entry per trial."""

    name: str
    pga_g: np.ndarray
    pgv_pga_s: np.ndarray
    toppled: np.ndarray
    source: str = ""
    dropped: int = 0          # rows skipped: unknown response, aborted trial
    rows: tuple[dict, ...] = field(default=(), repr=False, compare=False)
    groups: np.ndarray | None = field(default=None, repr=False, compare=False)  # group label per trial
    group_column: str | None = None

    @property
    def n_groups(self) -> int:
        return 0 if self.groups is None else int(np.unique(self.groups).size)

    @property
    def n(self) -> int:
        return int(self.pga_g.size)

    @property
    def n_toppled(self) -> int:
        return int(np.sum(self.toppled))


def resolve_csv(path: str | Path) -> Path:
    """A session folder (-> its trials.csv) or a CSV file; OutcomeError when neither exists."""
    p = Path(path)
    if p.is_dir():
        f = p / TRIALS_FILE
        if not f.is_file():
            raise OutcomeError(f"{p}: not a session folder (no {TRIALS_FILE} inside)")
        return f
    if not p.exists():
        raise OutcomeError(f"{p}: file not found")
    if not p.is_file():
        raise OutcomeError(f"{p}: not a file")
    return p


def read_rows(path: str | Path) -> tuple[Path, list[str], list[dict]]:
    """The CSV's header and rows (dicts by column name)."""
    f = resolve_csv(path)
    try:
        with open(f, newline="", encoding="utf-8-sig") as fh:
            reader = csv.DictReader(fh)
            header = list(reader.fieldnames or [])
            rows = [r for r in reader]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise OutcomeError(f"{f}: cannot read CSV ({exc})") from None
    if not header:
        raise OutcomeError(f"{f}: empty file (no header row)")
    return f, header, rows


MAX_VALUE = 100.0  # PGA (g) and PGV/PGA (s) above this are another unit (gal, cm/s ...) or garbage


def _number(row: dict, column: str, f: Path, line: int, unit: str) -> float:
    raw = (row.get(column) or "").strip()
    try:
        v = float(raw)
    except ValueError:
        raise OutcomeError(f"{f}: line {line}: {column} = {raw!r} is not a number") from None
    if not math.isfinite(v) or v <= 0:
        raise OutcomeError(f"{f}: line {line}: {column} = {raw!r} must be a positive number")
    if v > MAX_VALUE:
        raise OutcomeError(f"{f}: line {line}: {column} = {raw!r}: must be in (0, {MAX_VALUE:g}] {unit} "
                           f"(is the column in another unit?)")
    return v


def _motion_point(row: dict, pga_column: str, pgv_pga_column: str, f: Path, line: int) -> tuple[float, float]:
    """(PGA g, PGV/PGA s) of a row. Our own record trials leave pga_g / pgv_pga_s (pulse inputs)
    empty: their point is the planned motion's, desired_pga_g and desired_pgv_mps / desired PGA."""
    if not (row.get(pga_column) or "").strip() and not (row.get(pgv_pga_column) or "").strip() \
            and (row.get("desired_pga_g") or "").strip() and (row.get("desired_pgv_mps") or "").strip():
        a = _number(row, "desired_pga_g", f, line, "g")
        v = _number(row, "desired_pgv_mps", f, line, "m/s")
        return a, v / (a * G)
    return _number(row, pga_column, f, line, "g"), _number(row, pgv_pga_column, f, line, "s")


def _require(header: Sequence[str], columns: Iterable[str], f: Path) -> None:
    for c in columns:
        if c not in header:
            raise OutcomeError(f"{f}: no column {c!r} (columns: {', '.join(header)})")


def load_outcomes(path: str | Path, *, pga_column: str = DEFAULT_PGA_COLUMN,
                  pgv_pga_column: str = DEFAULT_PGV_PGA_COLUMN,
                  response_columns: Sequence[str] = (DEFAULT_RESPONSE_COLUMN,),
                  specimen_column: str | None = None,
                  group_column: str | None = None) -> list[Outcomes]:
    """One Outcomes per response column (e.g. specimen1_toppled, specimen2_toppled), or per value
    of specimen_column when given (one response column then). Rows whose response is unknown, or
    whose `outcome` column says aborted, are dropped. group_column labels each trial's group
    (ground motion, record); a row with an empty group cell is a group of its own."""
    f, header, rows = read_rows(path)
    if isinstance(response_columns, str):
        response_columns = [response_columns]
    response_columns = [c for c in response_columns if c]
    if not response_columns:
        raise OutcomeError("at least one response column is needed")
    if specimen_column and len(response_columns) != 1:
        raise OutcomeError("--specimen-column splits one response column; several were given")
    _require(header, [pga_column, pgv_pga_column, *response_columns], f)
    if specimen_column:
        _require(header, [specimen_column], f)
    if group_column:
        _require(header, [group_column], f)
    groups: dict[str, dict] = {}
    for i, row in enumerate(rows, start=2):
        if None in row:  # more cells than header columns
            raise OutcomeError(f"{f}: line {i}: more cells than columns in the header")
        if (row.get("outcome") or "").strip().lower() == "aborted":
            for c in response_columns:
                key = _group_key(row, c, specimen_column)
                groups.setdefault(key, _new_group())["dropped"] += 1
            continue
        for c in response_columns:
            key = _group_key(row, c, specimen_column)
            g = groups.setdefault(key, _new_group())
            try:
                r = parse_response(row.get(c) or "")
            except ValueError as exc:
                raise OutcomeError(f"{f}: line {i}: {c} = {exc}") from None
            if r is None:
                g["dropped"] += 1
                continue
            a, k = _motion_point(row, pga_column, pgv_pga_column, f, i)
            g["a"].append(a)
            g["k"].append(k)
            g["y"].append(r)
            g["rows"].append(row)
            label = (row.get(group_column) or "").strip() if group_column else ""
            g["g"].append(label or f"(line {i})")
    out = []
    for key, g in groups.items():
        out.append(Outcomes(name=key, pga_g=np.asarray(g["a"], dtype=float),
                            pgv_pga_s=np.asarray(g["k"], dtype=float),
                            toppled=np.asarray(g["y"], dtype=bool), source=str(f),
                            dropped=g["dropped"], rows=tuple(g["rows"]),
                            groups=np.asarray(g["g"], dtype=str) if group_column else None,
                            group_column=group_column))
    if not out:
        out = [Outcomes(name=response_columns[0], pga_g=np.zeros(0), pgv_pga_s=np.zeros(0),
                        toppled=np.zeros(0, dtype=bool), source=str(f))]
    return out


def _new_group() -> dict:
    return {"a": [], "k": [], "y": [], "g": [], "rows": [], "dropped": 0}


def detect_group_column(header: Sequence[str]) -> str | None:
    """The first of GROUP_COLUMNS the file has (None: every trial is its own group)."""
    return next((c for c in GROUP_COLUMNS if c in header), None)


def _group_key(row: dict, column: str, specimen_column: str | None) -> str:
    if specimen_column:
        return (row.get(specimen_column) or "").strip() or "(unnamed)"
    return column


@dataclass(frozen=True)
class AchievedSummary:
    """Achieved / desired peak ratios over a session's completed trials (median, min, max)."""

    quantity: str
    n: int
    median: float
    lo: float
    hi: float


_ACHIEVED = (("PGA", "desired_pga_g", "achieved_pga_g"),
             ("PGV", "desired_pgv_mps", "achieved_pgv_mps"),
             ("PGD", "desired_pgd_m", "achieved_pgd_m"))


def achieved_vs_desired(rows: Iterable[dict]) -> list[AchievedSummary]:
    """Ratios achieved/desired for PGA, PGV, PGD from trials.csv rows (rows lacking either skipped)."""
    rows = list(rows)
    out = []
    for name, d_col, a_col in _ACHIEVED:
        ratios = []
        for r in rows:
            try:
                d = float(r.get(d_col) or "nan")
                a = float(r.get(a_col) or "nan")
            except ValueError:
                continue
            if math.isfinite(d) and math.isfinite(a) and d > 0:
                ratios.append(a / d)
        if ratios:
            arr = np.asarray(ratios)
            out.append(AchievedSummary(name, arr.size, float(np.median(arr)), float(arr.min()),
                                       float(arr.max())))
    return out


ACHIEVED_PGA_COLUMN = "achieved_pga_g"
ACHIEVED_PGV_PGA_COLUMN = "achieved_pgv_pga_s"


@dataclass(frozen=True)
class Terms:
    """Which columns a fit uses and why: 'achieved' (the bed's measured PGA and PGV/PGA),
    'requested' (what was asked for), 'columns given' (--pga-column / --pgv-pga-column) or 'file
    columns' (a CSV without achieved columns: pga_g, pgv_pga_s as the file defines them)."""

    name: str
    pga_column: str
    pgv_pga_column: str
    note: str = ""


def choose_terms(path: str | Path, want: str = "achieved", pga_column: str | None = None,
                 pgv_pga_column: str | None = None, response_column: str = DEFAULT_RESPONSE_COLUMN) -> Terms:
    """Achieved terms when the file has them for every answered, completed trial; else the
    requested ones, saying why. Explicit columns always win."""
    if pga_column or pgv_pga_column:
        return Terms("columns given", pga_column or DEFAULT_PGA_COLUMN, pgv_pga_column or DEFAULT_PGV_PGA_COLUMN)
    requested = Terms("requested", DEFAULT_PGA_COLUMN, DEFAULT_PGV_PGA_COLUMN)
    if want == "requested":
        return requested
    _, header, rows = read_rows(path)
    if ACHIEVED_PGA_COLUMN not in header or ACHIEVED_PGV_PGA_COLUMN not in header:
        # not one of our sessions (e.g. a published outcome table): its columns are what it measured
        return Terms("file columns", DEFAULT_PGA_COLUMN, DEFAULT_PGV_PGA_COLUMN)
    used = [r for r in rows if (r.get("outcome") or "").strip().lower() != "aborted"
            and parse_response(r.get(response_column) or "") is not None]

    def has(r: dict) -> bool:
        try:
            return all(math.isfinite(float(r.get(c) or "nan")) and float(r[c]) > 0
                       for c in (ACHIEVED_PGA_COLUMN, ACHIEVED_PGV_PGA_COLUMN))
        except (TypeError, ValueError):
            return False

    missing = sum(1 for r in used if not has(r))
    if missing:
        return Terms("requested", DEFAULT_PGA_COLUMN, DEFAULT_PGV_PGA_COLUMN,
                     f"achieved values are missing for {missing} of {len(used)} answered trials "
                     f"(no accelerometer data): analysed in requested terms")
    return Terms("achieved", ACHIEVED_PGA_COLUMN, ACHIEVED_PGV_PGA_COLUMN)
