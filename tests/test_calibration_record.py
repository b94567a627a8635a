"""CalibrationRecord: nominal values, TOML round trip, refusal of out-of-tolerance records, latest."""

from __future__ import annotations

import math
import tomllib
from dataclasses import replace

import pytest

from drivers.rigconfig import load_rig
from drivers.validate import ConfigError
from shakebot_tui.calibration.errors import CalibrationError
from shakebot_tui.calibration.record import (
    CalibrationRecord, Fit, IntrinsicsFit, calibrations_dir, load, load_latest, load_or_nominal,
    record_paths, save,
)


@pytest.fixture
def cfg():
    return load_rig()


def _fit(value, residuals=(1e-5, -2e-5, 1e-5), tol=5e-4):
    return Fit(value=value, residuals=tuple(residuals), samples=len(residuals), tolerance_m=tol,
               inputs={"positions_m": [0.1, 0.2, 0.3]})


def test_nominal_values_come_from_the_pulley(cfg):
    rec = CalibrationRecord.nominal_for(cfg)
    # 2 pi r / pulses: 2 pi 0.02591 / 2000 = 81.4 um (architecture reference number)
    assert rec.step_m == pytest.approx(2 * math.pi * 0.02591 / 2000)
    assert rec.step_m == pytest.approx(81.4e-6, abs=0.05e-6)
    assert rec.sigma == 1.0 and rec.gamma == 1.0 and rec.nominal
    assert rec.measured == ()


def test_nominal_record_is_never_saved(cfg, tmp_path):
    with pytest.raises(CalibrationError, match="nominal"):
        save(CalibrationRecord.nominal_for(cfg), tmp_path)
    assert not (tmp_path / "calibrations").exists()


def test_round_trip(cfg, tmp_path):
    intr = IntrinsicsFit.from_arrays([[1000.0, 0, 640], [0, 1001.0, 512], [0, 0, 1]],
                                     [0.01, -0.02, 0.0, 0.0, 0.001], 0.2, 1280, 1024, 12)
    rec = CalibrationRecord.nominal_for(cfg).updated(
        step=_fit(81.0e-6), sigma=_fit(1.01), gamma=_fit(0.995), intrinsics=intr)
    saved = save(rec, tmp_path)
    assert saved.path.parent == tmp_path / "calibrations" / "simulated-shakebot"
    assert saved.path.name == saved.created_at.strftime("%Y%m%d-%H%M%S") + ".toml"
    back = load(saved.path)
    assert back == saved
    assert back.step_m == 81.0e-6 and back.sigma == 1.01 and back.gamma == 0.995
    assert back.sigma_fit.residuals == (1e-5, -2e-5, 1e-5)
    assert back.intrinsics.fx == 1000.0 and back.intrinsics.views == 12
    ci = back.intrinsics.to_camera_intrinsics()   # what the engine hands to perception
    assert ci.fx == 1000.0 and ci.fy == 1001.0 and ci.width == 1280 and ci.dist[0] == 0.01
    assert back.measured == ("step_m", "sigma", "gamma", "intrinsics")
    with open(saved.path, "rb") as fh:
        raw = tomllib.load(fh)
    assert raw["software_version"] and raw["rig_name"] == "Simulated Shakebot"
    assert raw["sigma_fit"]["rms_m"] == pytest.approx(math.sqrt((1e-10 + 4e-10 + 1e-10) / 3))
    assert list(saved.path.parent.glob(".tmp-*")) == []


def test_partial_record_carries_over_previous_values(cfg, tmp_path):
    first = save(CalibrationRecord.nominal_for(cfg).updated(step=_fit(80.5e-6)), tmp_path)
    second = save(first.updated(sigma=_fit(1.02)), tmp_path)
    assert second.step_m == 80.5e-6 and second.sigma == 1.02 and second.gamma == 1.0
    assert second.based_on == first.id
    assert second.measured == ("step_m", "sigma")
    # two records in the same second do not overwrite each other and the newest is latest
    assert len(record_paths(tmp_path, cfg.name)) == 2
    latest = load_latest(tmp_path, cfg.name)
    assert latest.sigma == 1.02 and latest.path == second.path



def test_a_record_updated_twice_before_saving_names_the_saved_one(cfg, tmp_path, monkeypatch):
    """The wizard accepts step after step before Save: based_on names the record on disk, not the
    unsaved intermediate (each update one minute later, so the ids differ)."""
    import datetime as dt

    from shakebot_tui.calibration import record as rec_mod

    ticks = iter(range(100))

    class Clock(dt.datetime):
        @classmethod
        def now(cls, tz=None):
            return dt.datetime(2026, 12, 21, 12, next(ticks), 0, tzinfo=dt.timezone.utc)

    monkeypatch.setattr(rec_mod, "datetime", Clock)
    first = save(CalibrationRecord.nominal_for(cfg).updated(step=_fit(80.5e-6)), tmp_path)
    middle = first.updated(step=_fit(80.6e-6))                 # accepted, never saved
    third = save(middle.updated(gamma=_fit(1.01)), tmp_path)
    assert len({first.id, middle.id, third.id}) == 3
    assert third.based_on == first.id != middle.id


@pytest.mark.parametrize("which", ["step", "sigma", "gamma"])
def test_out_of_tolerance_refused_and_nothing_written(cfg, tmp_path, which):
    bad = _fit(1.0 if which != "step" else 81e-6, residuals=(1e-3, -1e-3, 1e-3), tol=5e-4)
    rec = CalibrationRecord.nominal_for(cfg).updated(**{which: bad})
    with pytest.raises(CalibrationError, match="exceeds the tolerance"):
        save(rec, tmp_path)
    assert not calibrations_dir(tmp_path, cfg.name).exists()


def test_loose_tolerance_and_implausible_values_refused(cfg, tmp_path):
    base = CalibrationRecord.nominal_for(cfg)
    with pytest.raises(CalibrationError, match="tolerance"):
        save(base.updated(sigma=_fit(1.0, tol=1.0)), tmp_path)
    with pytest.raises(CalibrationError, match="implausible"):
        save(base.updated(gamma=_fit(5.0)), tmp_path)
    with pytest.raises(CalibrationError, match="reprojection"):
        save(base.updated(intrinsics=IntrinsicsFit.from_arrays(
            [[1000.0, 0, 640], [0, 1000.0, 512], [0, 0, 1]], [0, 0, 0, 0, 0], 5.0, 1280, 1024, 10)), tmp_path)
    assert record_paths(tmp_path, cfg.name) == []


def test_load_validates_every_field(cfg, tmp_path):
    saved = save(CalibrationRecord.nominal_for(cfg).updated(sigma=_fit(1.01)), tmp_path)
    text = saved.path.read_text()
    saved.path.write_text(text.replace("sigma = 1.01", "sigma = 7.0", 1))
    with pytest.raises(ConfigError, match=r"sigma = 7.0: must be a number in \[0.5, 2\]"):
        load(saved.path)
    saved.path.write_text("bogus = 1\n" + text)
    with pytest.raises(ConfigError, match="bogus"):
        load(saved.path)
    # residuals edited to exceed the tolerance: the file is not a usable calibration
    saved.path.write_text(text.replace("1e-05", "0.01"))
    with pytest.raises(ConfigError, match="not a usable calibration"):
        load(saved.path)
    saved.path.write_text("not = [toml")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_latest(tmp_path, cfg.name)


def test_load_latest_none_and_nominal_fallback(cfg, tmp_path):
    assert load_latest(tmp_path, cfg.name) is None
    rec = load_or_nominal(tmp_path, cfg)
    assert rec.nominal and rec.step_m == cfg.mechanics.step_m


def test_calibration_folder_is_the_folded_rig_name(tmp_path):
    assert calibrations_dir(tmp_path, "Simulated Shakebot") == tmp_path / "calibrations" / "simulated-shakebot"
    assert calibrations_dir(tmp_path, "  Lab #2 / Pi  ").name == "lab-2-pi"
    assert calibrations_dir(tmp_path, "pi_rig v1.2").name == "pi-rig-v1-2"
    assert calibrations_dir(tmp_path, "***").name == "rig"


def test_record_ordering_by_name(cfg, tmp_path):
    folder = calibrations_dir(tmp_path, cfg.name)
    rec = CalibrationRecord.nominal_for(cfg).updated(gamma=_fit(1.001))
    a = save(replace(rec, created_at=rec.created_at.replace(year=2025)), tmp_path)
    b = save(rec, tmp_path)
    (folder / "notes.txt").write_text("ignored")
    assert record_paths(tmp_path, cfg.name) == [a.path, b.path]
