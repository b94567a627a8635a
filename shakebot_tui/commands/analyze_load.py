"""`shakebot analyze A B ...`: the outcomes of one or several sessions / CSVs, merged by specimen.

Each path is read in its own terms and with its own group column; outcomes with the same name
(the response column, or the specimen: with several session folders each is split by its
`specimen` column) are merged into one fit, different ones are fitted side by side. Paths in
different terms (achieved vs requested) are refused rather than mixed."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from shakebot_tui.analysis.outcomes import (
    DEFAULT_RESPONSE_COLUMN,
    Outcomes,
    Terms,
    choose_terms,
    detect_group_column,
    load_outcomes,
    read_rows,
)


def paths_of(args: argparse.Namespace) -> list[str]:
    p = args.path
    return [str(x) for x in p] if isinstance(p, (list, tuple)) else [str(p)]


def group_column(args: argparse.Namespace, path: str) -> str | None:
    """--group-column, else the file's ground-motion / record column (none: no groups)."""
    given = getattr(args, "group_column", None)
    if given is not None:
        return None if given.strip().lower() in ("none", "") else given.strip()
    _, header, _ = read_rows(path)
    return detect_group_column(header)


def _specimen_column(args: argparse.Namespace, path: str, several: bool) -> str | None:
    if args.specimen_column or not several or not Path(path).is_dir():
        return args.specimen_column
    _, header, _ = read_rows(path)
    return "specimen" if "specimen" in header else None


def _labels(s: Outcomes) -> np.ndarray:
    """Group labels made unique to their file where a trial stands alone."""
    if s.groups is None:
        return np.array([f"{s.source}#{i}" for i in range(s.n)], dtype=str)
    return np.array([f"{s.source}#{g}" if g.startswith("(line ") else g for g in s.groups], dtype=str)


def merge(parts: list[Outcomes]) -> Outcomes:
    """One Outcomes from several of the same specimen (arrays, rows and groups concatenated)."""
    if len(parts) == 1:
        return parts[0]
    grouped = any(p.groups is not None for p in parts)
    return Outcomes(name=parts[0].name, pga_g=np.concatenate([p.pga_g for p in parts]),
                    pgv_pga_s=np.concatenate([p.pgv_pga_s for p in parts]),
                    toppled=np.concatenate([p.toppled for p in parts]),
                    source="; ".join(dict.fromkeys(p.source for p in parts)),
                    dropped=sum(p.dropped for p in parts), rows=tuple(r for p in parts for r in p.rows),
                    groups=np.concatenate([_labels(p) for p in parts]) if grouped else None,
                    group_column=next((p.group_column for p in parts if p.group_column), None))


def load_sets(args: argparse.Namespace, responses: list[str]) -> tuple[list[Outcomes], Terms]:
    """Every path's outcomes, merged by name in the order first seen; the terms they share."""
    paths = paths_of(args)
    by_name: dict[str, list[Outcomes]] = {}
    terms_of: list[tuple[str, Terms]] = []
    for p in paths:
        terms = choose_terms(p, getattr(args, "terms", "achieved"), args.pga_column, args.pgv_pga_column,
                             responses[0] if responses else DEFAULT_RESPONSE_COLUMN)
        terms_of.append((p, terms))
        for s in load_outcomes(p, pga_column=terms.pga_column, pgv_pga_column=terms.pgv_pga_column,
                               response_columns=responses,
                               specimen_column=_specimen_column(args, p, len(paths) > 1),
                               group_column=group_column(args, p)):
            by_name.setdefault(s.name, []).append(s)
    kinds = {t.name for _, t in terms_of}
    if len(kinds) > 1:
        raise ValueError("cannot merge outcomes in different terms: "
                         + ", ".join(f"{p} ({t.name})" for p, t in terms_of)
                         + "; use --terms requested or give --pga-column / --pgv-pga-column")
    return [merge(parts) for parts in by_name.values()], terms_of[0][1]
