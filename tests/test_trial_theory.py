"""Rocking theory under each trial's measured motion (analysis/trial_theory.py, analyze --per-trial)."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from drivers.physics.rocking import cosine_pulse_acceleration, cosine_pulse_overturn_boundary, topples_cosine
from shakebot_tui.analysis.trial_theory import trial_theory
from shakebot_tui.cli import main
from shakebot_tui.analysis.outcomes import read_rows
from shakebot_tui.commands.analyze_report import per_trial_lines
from shakebot_tui.commands.analyze_trials import measured_motion

ROOT = Path(__file__).resolve().parent.parent


def _played(pga, k, rng, rate=200.0, noise=0.02):
    """A faithful table's record of a cosine pulse: sampled at the accelerometer's rate with rest
    around it and a little noise (m/s^2)."""
    t, a = cosine_pulse_acceleration(pga, k, dt=1.0 / rate)
    pad = np.zeros(int(0.3 * rate))
    a = np.concatenate([pad, a, pad])
    return np.arange(a.size) / rate, a + noise * rng.standard_normal(a.size)


@pytest.mark.parametrize("b,h,k", [(0.02, 0.08, 0.05), (0.015, 0.09, 0.1), (0.03, 0.1, 0.07)])
def test_theory_on_a_faithfully_played_pulse_agrees_with_the_ideal_pulse_theory(b, h, k):
    """Where the table is faithful the per-trial theory is the ideal-pulse theory: same outcome
    away from the boundary, and min scale x PGA = the cosine-pulse boundary (within 3 %)."""
    rng = np.random.default_rng(int(1000 * b + k * 100))
    (bd,) = cosine_pulse_overturn_boundary(b, h, [k], pga_max_g=2.0)
    for pga in (0.8 * bd.pga_g, 1.25 * bd.pga_g):
        th = trial_theory(*_played(pga, k, rng), b, h)
        assert th.toppled == topples_cosine(pga, k, b, h) == (pga > bd.pga_g)
        assert th.min_scale * pga == pytest.approx(bd.pga_g, rel=0.03)


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    """A grid session on the simulated rig (camera off): 2 lines x 4 PGAs of a b 0.02, h 0.08 block."""
    import tomllib

    import tomli_w

    tmp = tmp_path_factory.mktemp("pertrial")
    with open(ROOT / "profiles" / "rig-sim.toml", "rb") as fh:
        cfg = tomllib.load(fh)
    cfg["camera"]["enabled"] = False
    (tmp / "rig.toml").write_text(tomli_w.dumps(cfg))
    (tmp / "p.toml").write_text('name = "per trial"\n[specimen]\nname = "block"\nmass_kg = 0.3\n'
                                'half_width_m = 0.02\nhalf_height_m = 0.08\n[grid]\n'
                                'pga_g = [0.2, 0.3, 0.4, 0.5]\npgv_pga_s = [0.05, 0.1]\n')
    rc = main(["run", str(tmp / "p.toml"), "--headless", "--accept-nominal", "--data", str(tmp / "data"),
               "--rig", str(tmp / "rig.toml")])
    assert rc == 0
    (folder,) = (tmp / "data" / "sessions").iterdir()
    return folder


def test_per_trial_theory_on_a_simulated_session_agrees_with_the_specimen(session, capsys):
    """The simulated block feels the plant's true motion, the theory the accelerometer's record of
    it: they agree except within a few per cent of toppling."""
    capsys.readouterr()
    rc = main(["analyze", str(session), "--per-trial", "--json", "--bootstrap", "0"])
    out = capsys.readouterr().out
    assert rc == 0
    pt = json.loads(out)["per_trial"]
    assert pt["n"] == 8 and pt["agreement"] >= 0.8
    assert all(x["source"] == "row" for x in pt["trials"])     # the engine stored it in each row
    rows = {int(r["trial"]): r for r in read_rows(session)[2]}
    for x in pt["trials"]:
        assert x["theory"] == ("toppled" if x["min_topple_scale"] <= 1.0 else "balanced")
        # recomputed from the saved trial-NNNN.csv, the stored theory is found again
        again = trial_theory(*measured_motion(session / rows[x["trial"]]["timeseries"]), 0.02, 0.08)
        assert again.min_scale == pytest.approx(x["min_topple_scale"], rel=0.02)
        if not x["agrees"]:
            assert abs(x["min_topple_scale"] - 1.0) < 0.06, x
    text = "\n".join(per_trial_lines(pt | {"half_width_m": 0.02, "half_height_m": 0.08}))
    assert f"agrees with the specimen in {sum(x['agrees'] for x in pt['trials'])} of 8 trials" in text


def test_per_trial_needs_a_session_and_a_block(capsys):
    rc = main(["analyze", str(ROOT / "tests" / "data" / "granite_shake_table_outcomes.csv"),
               "--response-column", "specimen1_toppled", "--per-trial"])
    err = capsys.readouterr().err
    assert rc == 1 and "--per-trial needs one session folder" in err and len(err.strip().splitlines()) == 1
