"""storage.session: atomic session.toml, fsynced appends, torn-line repair, resumed numbering."""

import csv
import math
import os
import tomllib

import numpy as np
import pytest

from shakebot_tui.storage import atomic
from shakebot_tui.storage.session import (
    TRIAL_COLUMNS, Session, read_timeseries, read_trials,
)


def _row(n, **kw):
    r = {"trial": n, "motion_kind": "pulse", "pga_g": 0.3, "pgv_pga_s": 0.1, "response": "unknown",
         "outcome": "completed", "nominal_calibration": True}
    r.update(kw)
    return r


def test_folder_name_and_session_toml(tmp_path):
    s = Session.create(tmp_path, "PBR run #1", rig={"name": "Sim", "skip": None}, specimen={"mass_kg": 0.5})
    assert s.path.parent == tmp_path / "sessions"
    stamp, _, rest = s.path.name.partition("-PBR")
    assert len(s.path.name.split("-")[0]) == 8 and s.path.name.split("-")[1].isdigit()
    assert rest.startswith("-run-1_") and len(rest) == len("-run-1_") + 6   # lossy: + the name's hash
    meta = tomllib.loads((s.path / "session.toml").read_text())
    assert meta["rig"] == {"name": "Sim"}          # None values are left out, not written as garbage
    assert meta["specimen"]["mass_kg"] == 0.5
    assert meta["session"]["name"] == "PBR run #1"
    header = (s.path / "trials.csv").read_text().splitlines()[0].split(",")
    assert tuple(header) == TRIAL_COLUMNS
    for col in ("trial", "started_at", "motion_kind", "pga_g", "pgv_pga_s", "amplitude_m", "frequency_hz",
                "record", "scale", "time_scale", "specimen", "yaw_deg", "response", "achieved_pga_g",
                "achieved_pgv_mps", "achieved_pgd_m", "calibration_id", "outcome", "reason"):
        assert col in header


def test_append_is_on_disk_and_typed(tmp_path):
    s = Session.create(tmp_path, "a")
    stored = s.append_trial(_row(1, amplitude_m=0.0294199, reason=None, scale=1.0))
    # read with the plain csv module (independent of our parser)
    with open(s.path / "trials.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert rows[0]["trial"] == "1" and rows[0]["pga_g"] == "0.3" and rows[0]["reason"] == ""
    assert rows[0]["nominal_calibration"] == "true"
    assert stored["trial"] == 1 and stored["amplitude_m"] == pytest.approx(0.0294199)
    assert stored["reason"] is None and stored["nominal_calibration"] is True
    with pytest.raises(ValueError, match="already recorded"):
        s.append_trial(_row(1))
    with pytest.raises(ValueError, match="outcome"):
        s.append_trial(_row(2, outcome="maybe"))
    before = (s.path / "trials.csv").read_bytes()
    with pytest.raises(ValueError, match="not trials.csv columns: achieved_pga"):   # a misspelt key
        s.append_trial(_row(2, achieved_pga=0.31))
    assert (s.path / "trials.csv").read_bytes() == before                           # nothing written


def test_the_columns_are_the_trial_row_fields():
    from dataclasses import fields

    from shakebot_tui.storage.trialrow import FLOAT_COLUMNS, INT_COLUMNS, TrialRow

    assert TRIAL_COLUMNS == tuple(f.name for f in fields(TrialRow))
    assert TRIAL_COLUMNS[:3] == ("trial", "started_at", "motion_kind")
    assert {"trial", "steps_emitted", "underruns"} == INT_COLUMNS
    assert {"pga_g", "achieved_pga_g", "min_queued_s"} <= FLOAT_COLUMNS and "record" not in FLOAT_COLUMNS


def test_append_fsyncs_before_returning(tmp_path, monkeypatch):
    s = Session.create(tmp_path, "a")
    synced = []
    real = os.fsync
    monkeypatch.setattr(atomic.os, "fsync", lambda fd: (synced.append(fd), real(fd)))
    s.append_trial(_row(1))
    assert synced, "the trial row must be fsynced"


def test_torn_last_line_is_dropped_and_numbering_resumes(tmp_path):
    s = Session.create(tmp_path, "crash")
    for n in (1, 2):
        s.write_timeseries(n, {"t_s": np.arange(4) * 0.1, "x_m": np.arange(4.0)})
        s.append_trial(_row(n))
    good = s.rows()
    with open(s.path / "trials.csv", "a") as fh:   # a row cut short by kill -9 / power loss
        fh.write("3,2026-12-13T22:00:00+00:00,pul")
    s.write_timeseries(3, {"t_s": np.arange(2) * 0.1})   # its time series made it, its row did not
    r = Session.open_or_create(tmp_path, "crash")
    assert r.path == s.path
    assert r.rows() == good
    assert r.next_trial == 4                          # never reuse a number that has files
    assert (s.path / "trials.csv").read_text().endswith("\n")
    r.append_trial(_row(4))
    assert [x["trial"] for x in read_trials(s.path)] == [1, 2, 4]


def test_set_response_rewrites_atomically(tmp_path, monkeypatch):
    s = Session.create(tmp_path, "r")
    for n in (1, 2, 3):
        s.append_trial(_row(n))
    before = (s.path / "trials.csv").read_text()

    def boom(src, dst):
        raise OSError("disk full")
    monkeypatch.setattr(atomic.os, "replace", boom)
    with pytest.raises(OSError):
        s.set_response(2, "toppled")
    assert (s.path / "trials.csv").read_text() == before      # nothing half-written
    assert not [p for p in s.path.iterdir() if p.name.endswith(".tmp")]
    monkeypatch.undo()
    new = s.set_response(2, "toppled")
    assert new["response"] == "toppled"
    assert [r["response"] for r in read_trials(s.path)] == ["unknown", "toppled", "unknown"]
    with pytest.raises(ValueError, match="toppled, balanced, unknown"):
        s.set_response(1, "fell")
    with pytest.raises(ValueError, match="not recorded"):
        s.set_response(9, "balanced")


def test_timeseries_roundtrip_with_gaps(tmp_path):
    s = Session.create(tmp_path, "ts")
    t = np.linspace(-0.5, 1.0, 301)
    meas = np.sin(t)
    meas[:10] = np.nan
    p = s.write_timeseries(1, {"t_s": t, "measured_m": meas})
    back = read_timeseries(p)
    assert np.allclose(back["t_s"], t, rtol=0, atol=1e-9)
    assert np.isnan(back["measured_m"][:10]).all()
    assert np.allclose(back["measured_m"][10:], meas[10:], atol=1e-9)


def test_new_session_with_same_second_does_not_collide(tmp_path):
    from datetime import datetime
    now = datetime(2026, 1, 2, 3, 4, 5)
    a = Session.create(tmp_path, "x", now=now)
    b = Session.create(tmp_path, "x", now=now)
    assert a.path != b.path and b.path.exists()
    assert Session.find(tmp_path, "x") in (a.path, b.path)
    assert Session.find(tmp_path, "nope") is None


def test_session_folder_names_keep_case_dots_and_underscores(tmp_path):
    from datetime import datetime
    now = datetime(2026, 1, 2, 3, 4, 5)
    for name, part in (("  ", "session_"), ("v1.2_Test run", "v1.2_Test-run_"), ("..a//b..", "a-b_"),
                       ("v1.2_Test-run", "v1.2_Test-run")):
        s = Session.create(tmp_path, name, now=now)
        assert s.path.name.startswith(f"20260102-030405-{part}")
        assert Session.find(tmp_path, name) == s.path
    # a folder made by an older version (same naming) is found by its session name
    old = tmp_path / "sessions" / "20250101-000000-PBR-run-1"
    old.mkdir()
    (old / "trials.csv").write_text("trial\n")
    assert Session.find(tmp_path, "PBR run #1") == old


def test_non_finite_cells_are_empty(tmp_path):
    s = Session.create(tmp_path, "nf")
    stored = s.append_trial(_row(1, achieved_pga_g=math.nan))
    assert stored["achieved_pga_g"] is None


def test_an_unused_session_folder_is_discarded_but_never_one_with_data(tmp_path):
    s = Session.create(tmp_path, "idle")
    assert s.path.is_dir()
    assert s.discard_if_empty() is True
    assert not s.path.exists()
    s2 = Session.create(tmp_path, "used")
    n = s2.reserve_trial()
    assert s2.discard_if_empty() is False  # a trial was started: keep it even without a row yet
    s2.write_timeseries(n, {"t_s": [0.0, 1.0]})
    assert s2.path.is_dir() and (s2.path / "trial-0001.csv").exists()
    again = Session.open(s2.path)
    assert again.discard_if_empty() is False  # reopened: trial files present


def test_slug_forms():
    from shakebot_tui.storage.paths import slug
    assert slug("PBR run #1", "session") == "PBR-run-1"
    assert slug("a--b", "session") == "a--b"
    assert slug("***", "session") == "session"
    assert slug("Lab 2.1_Pi", "rig", fold=True) == "lab-2-1-pi"
    assert slug("a--b", "rig", fold=True) == "a-b"
    assert slug("***", "rig", fold=True) == "rig"
