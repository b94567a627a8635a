"""The record picker: a folder tree of accelerogram files and the folders it offers."""

from __future__ import annotations

from pathlib import Path
from typing import Iterable

from textual.widgets import DirectoryTree

RECORD_SUFFIXES = (".at2", ".csv", ".txt")


class RecordTree(DirectoryTree):
    """A DirectoryTree that shows folders and record files only (no hidden entries)."""

    def filter_paths(self, paths: Iterable[Path]) -> Iterable[Path]:
        return [p for p in paths if not p.name.startswith(".")
                and (p.is_dir() or p.suffix.lower() in RECORD_SUFFIXES)]


def record_places(data_dir: Path) -> list[Path]:
    """Folders the picker offers (the first that exists opens): the data folder's records, the
    working folder's, the shipped PEER records (profiles/records), the working folder."""
    from drivers.rigconfig import PROFILES_DIR

    out: list[Path] = []
    for cand in (data_dir / "records", Path.cwd() / "records", PROFILES_DIR / "records", Path.cwd()):
        if cand.is_dir() and cand.resolve() not in [p.resolve() for p in out]:
            out.append(cand)
    return out or [Path.cwd()]


def default_record_dir(data_dir: Path) -> Path:
    return record_places(data_dir)[0]
