"""trials.csv as text: one cell, one row line, the whole file read back (complete rows kept,
damaged lines set aside). The columns and their types come from storage.trialrow."""

from __future__ import annotations

import csv
import io
import math
from typing import Any, Iterable, Mapping

import numpy as np

from shakebot_tui.storage.trialrow import BOOL_COLUMNS, FLOAT_COLUMNS, INT_COLUMNS, TRIAL_COLUMNS

FORMULA_STARTS = frozenset("=+-@\t")


def format_cell(v: Any) -> str:
    """A row value -> CSV text: None/NaN -> '', bools -> true/false, floats -> 10 significant digits."""
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (float, np.floating)):
        f = float(v)
        return "" if not math.isfinite(f) else f"{f:.10g}"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    text = str(v).replace("\r", " ").replace("\n", " ")
    # a text cell a spreadsheet would run as a formula (=, +, -, @, tab) is quoted with a leading '
    # (OWASP's CSV-injection rule); parse_cell takes it off again
    return "'" + text if text[:1] in FORMULA_STARTS or text[:1] == "'" and text[1:2] in FORMULA_STARTS else text


def parse_cell(column: str, text: str) -> Any:
    """CSV text -> the typed value for `column` (empty -> None)."""
    if text == "":
        return None
    if column in INT_COLUMNS:
        return int(text)
    if column in FLOAT_COLUMNS:
        return float(text)
    if column in BOOL_COLUMNS:
        return text.strip().lower() == "true"
    if text[:1] == "'" and text[1:2] in FORMULA_STARTS | {"'"}:
        return text[1:]
    return text


def row_line(header: Iterable[str], row: Mapping[str, Any]) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow([format_cell(row.get(c)) for c in header])
    return buf.getvalue()


def read_trials_text(text: str) -> tuple[list[str], list[dict[str, Any]], list[str]]:
    """Parse trials.csv content -> (header, rows, damaged). A line that is not a whole row (a
    last line without its newline, a write cut short, a line with the wrong number of fields or a
    cell of the wrong type) is left out of `rows` and returned in `damaged`, so the complete rows
    stay readable whatever happened to one line. (Cells never hold a newline: format_cell.)"""
    lines = text.split("\n")
    damaged = [lines.pop()] if lines[-1] else []      # text after the last newline: a torn write
    lines = [ln for ln in lines if ln]
    if not lines:
        return list(TRIAL_COLUMNS), [], damaged
    header = next(csv.reader([lines[0]]))
    rows: list[dict[str, Any]] = []
    for line in lines[1:]:
        try:
            cells = next(csv.reader([line]))
            if len(cells) != len(header):
                raise ValueError(f"{len(cells)} fields, the header has {len(header)}")
            rows.append({c: parse_cell(c, v) for c, v in zip(header, cells)})
        except (ValueError, StopIteration, csv.Error):
            damaged.append(line)
    return header, rows, damaged



def trial_of(line: str) -> int:
    """The trial number a damaged line starts with (0 when it has none): never reused."""
    head = line.split(",", 1)[0]
    return int(head) if head.isdigit() else 0


def header_line(header: Iterable[str]) -> str:
    return ",".join(header) + "\n"
