"""Disk faults (issue 13 item 5): a full disk or a write cut short never leaves a torn line, never
glues one row onto another, never loses a file silently, and the session stays openable.

The full disk is real where it can be: a `run-motion` child process runs under RLIMIT_FSIZE, so
the kernel refuses (EFBIG) any write past the limit, exactly where a full card would stop it."""

from __future__ import annotations

import errno
import json
import os
import resource
import subprocess
import sys
from pathlib import Path

import pytest

from shakebot_tui.cli import main
from shakebot_tui.storage import atomic
from shakebot_tui.storage.session import DAMAGED_FILE, Session, read_trials
from shakebot_tui.storage.space import DataFolderError, check_data_folder, trial_bytes, write_error_text
from shakebot_tui.ui.testing import quick_rig_file

ROW = {"trial": 1, "outcome": "completed", "motion_kind": "pulse", "pga_g": 0.2, "pgv_pga_s": 0.1}


def _row(n: int, **kw) -> dict:
    return dict(ROW, trial=n, **kw)


def _cut_writes(monkeypatch, after: bytes) -> None:
    """os.write in storage.atomic writes only half of any buffer holding `after`, then fails with
    ENOSPC (the disk filled up in the middle of the line)."""
    real = os.write
    state = {"half_done": False}

    def write(fd: int, data) -> int:
        data = bytes(data)
        if after in data or state["half_done"]:
            if not state["half_done"]:
                state["half_done"] = True
                return real(fd, data[: len(data) // 2])
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(fd, data)

    monkeypatch.setattr(atomic.os, "write", write)


def test_a_cut_short_append_is_rolled_back_and_the_next_row_starts_clean(tmp_path, monkeypatch):
    s = Session.create(tmp_path, "disk")
    s.append_trial(_row(1))
    before = (s.path / "trials.csv").read_bytes()
    _cut_writes(monkeypatch, b"FULL")
    with pytest.raises(OSError) as info:
        s.append_trial(_row(2, specimen="FULL"))
    assert "trial 2's row could not be written" in str(info.value) and "the disk is full" in str(info.value)
    assert (s.path / "trials.csv").read_bytes() == before          # nothing half-written is left
    monkeypatch.undo()
    s.append_trial(_row(3))
    assert [r["trial"] for r in read_trials(s.path)] == [1, 3]
    assert not (s.path / DAMAGED_FILE).exists()


def test_a_fragment_left_at_the_end_is_kept_on_its_own_line_before_the_next_append(tmp_path):
    from shakebot_tui.storage.trialcsv import read_trials_text

    p = tmp_path / "t.csv"
    p.write_text("a,b,c\n1,2,3\n4,")                               # a crash mid-line
    atomic.append_durable(p, "5,6,7\n")
    assert p.read_text() == "a,b,c\n1,2,3\n4,\n5,6,7\n"           # not glued, not deleted
    header, rows, damaged = read_trials_text(p.read_text())
    assert [r["a"] for r in rows] == ["1", "5"] and damaged == ["4,"]


def test_a_session_glued_by_an_earlier_torn_append_still_opens(tmp_path):
    """What older versions left after a disk-full append: row 3's fragment with row 4 glued on.
    The complete rows are kept, the damaged line is moved aside verbatim, numbering never reuses 3
    or 4, and the operator is told."""
    s = Session.create(tmp_path, "glued")
    for n in (1, 2):
        s.append_trial(_row(n))
    tp = s.path / "trials.csv"
    full = tp.read_text().splitlines(keepends=True)
    line = full[-1].replace("2,", "3,", 1)
    glued = line[: len(line) // 2] + line.replace("3,", "4,", 1)
    tp.write_text("".join(full) + glued + full[-1].replace("2,", "5,", 1))
    assert [r["trial"] for r in read_trials(tp)] == [1, 2, 5]     # readers skip it (no traceback)
    again = Session.open(s.path)
    assert [r["trial"] for r in again.rows()] == [1, 2, 5]
    assert (s.path / DAMAGED_FILE).read_text() == glued
    assert again.next_trial == 6
    assert any("moved to trials-damaged.txt" in r for r in again.repairs)
    assert [r["trial"] for r in read_trials(s.path)] == [1, 2, 5]  # and the file was rewritten whole


def test_the_data_folder_is_checked_up_front(tmp_path, monkeypatch, capsys):
    afile = tmp_path / "not-a-folder"
    afile.write_text("x")
    rig = quick_rig_file(tmp_path)
    base = ["pulse", "--pga", "0.2", "--pgv-pga", "0.1", "--rig", str(rig), "--accept-nominal", "--no-camera"]
    assert main(["run-motion", *base, "--data", str(afile)]) == 1
    assert f"--data {afile}: is a file; give a folder" in capsys.readouterr().err
    assert main(["run-motion", *base, "--data", str(afile / "sub")]) == 1
    assert f"{afile} is a file" in capsys.readouterr().err

    from collections import namedtuple

    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr("shakebot_tui.storage.space.shutil.disk_usage", lambda p: usage(10**9, 10**9 - 500_000, 500_000))
    data = tmp_path / "data"
    assert main(["run-motion", *base, "--data", str(data)]) == 1
    err = capsys.readouterr().err
    assert "0.5 MB free, the planned trials need about" in err and "free some space" in err
    assert not data.exists()                                       # nothing was created


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write to a read-only folder")
def test_a_read_only_data_folder_is_refused(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(DataFolderError, match="is not writable"):
            check_data_folder(ro / "data")
    finally:
        ro.chmod(0o700)


def test_write_errors_are_said_in_words():
    assert write_error_text(OSError(errno.ENOSPC, "x")) == "the disk is full"
    assert write_error_text(OSError(errno.EFBIG, "x")) == "the file is larger than the system allows"
    assert write_error_text(OSError(errno.EROFS, "x")) == "the folder is not writable"
    # a 10 s motion's time series: (10 + 15) s x 200 rows/s x 90 B, about 0.45 MB
    assert 400_000 < trial_bytes(10.0) < 500_000
    readme = (Path(__file__).parents[1] / "README.md").read_text()
    per_s = trial_bytes(11.0) - trial_bytes(10.0)
    assert f"about {per_s // 1000} kB per second of motion" in readme


def _limited(limit_bytes: int):
    def preexec() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))
    return preexec


def test_a_full_disk_loses_the_time_series_loudly_and_keeps_the_row(tmp_path):
    """run-motion with every file limited to 8 kB: the trial's time series (about 16 kB)
    cannot be written. The row is still on disk, names the lost file and why, the run exits 2, no
    temporary file is left, and the session reopens with the row."""
    rig = quick_rig_file(tmp_path)
    data = tmp_path / "data"
    cmd = [sys.executable, "-m", "shakebot_tui", "run-motion", "pulse", "--pga", "0.2", "--pgv-pga", "0.1",
           "--rig", str(rig), "--data", str(data), "--session", "full", "--accept-nominal", "--no-camera", "--json"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, preexec_fn=_limited(8_000))
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "trial 1: data NOT saved: trial-0001.csv: the file is larger than the system allows" in proc.stderr
    row = json.loads(proc.stdout)
    folder = next((data / "sessions").iterdir())
    rows = read_trials(folder)
    assert rows == [row] and row["outcome"] == "completed" and row["timeseries"] is None
    assert row["lost"] == "trial-0001.csv: the file is larger than the system allows"
    assert sorted(f.name for f in folder.iterdir()) == ["session.toml", "trials.csv"]
    assert Session.open(folder).rows() == rows
