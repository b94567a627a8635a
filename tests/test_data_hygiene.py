"""Data hygiene (issue 13 item 11): files honour the umask (not the temp file's private 0600), and
a text cell a spreadsheet would run as a formula is neutralised in trials.csv and read back as
typed."""

import csv
import io
import os

import pytest

from shakebot_tui.storage.atomic import atomic_write_text
from shakebot_tui.storage.session import Session, read_trials


@pytest.mark.parametrize("mask, mode", [(0o022, 0o644), (0o002, 0o664), (0o077, 0o600)])
def test_written_files_honour_the_umask(tmp_path, mask, mode):
    old = os.umask(mask)
    try:
        atomic_write_text(tmp_path / "f.toml", "x = 1\n")
        s = Session.create(tmp_path, "hygiene")
    finally:
        os.umask(old)
    assert (tmp_path / "f.toml").stat().st_mode & 0o777 == mode
    assert (s.path / "session.toml").stat().st_mode & 0o777 == mode


@pytest.mark.parametrize("name", ['=HYPERLINK("http://x","y")', "+1", "@SUM(A1)", "-2+3", "\tx", "'=x", "rock 1"])
def test_formula_like_specimen_names_are_neutralised_and_read_back(tmp_path, name):
    s = Session.create(tmp_path, "csv")
    s.append_trial({"trial": 1, "specimen": name, "outcome": "completed", "pga_g": -0.5})
    cells = list(csv.reader(io.StringIO((s.path / "trials.csv").read_text())))[1]   # as a spreadsheet sees them
    assert not any(c and c[0] in "=+@\t" for c in cells)      # nothing it would run
    assert not any(c and c[0] == "-" and not c[1:2].isdigit() and c[1:2] != "." for c in cells)
    row = read_trials(s.path)[0]
    assert row["specimen"] == name and row["pga_g"] == -0.5  # numbers stay numbers
