"""The engine writes rocking theory into every row of a known block (engine/theory.py): the Housner
block under the trial's measured bed acceleration, checked against the ideal cosine-pulse theory
(drivers.physics.rocking, an independent scan of the ideal pulse) where the table is faithful."""

import numpy as np
import pytest

from drivers.physics.rocking import cosine_pulse_acceleration, cosine_pulse_overturn_boundary, topples_cosine
from shakebot_tui.analysis.trial_theory import TheoryBudgetError, trial_theory
from shakebot_tui.engine.api import Engine, Home, MotionRequest, RunTrial, SpecimenInfo, TrialCompleted
from shakebot_tui.storage.session import read_trials
from simrig import sim_rig

THEORY = ("theory_outcome", "theory_min_scale", "theory_note")


@pytest.fixture
def engine(tmp_path):
    rig = sim_rig()
    eng = Engine(rig, data_dir=tmp_path, session_name="theory", use_camera=False)
    eng.start()
    eng.submit(Home())
    assert eng.wait_idle(60)
    eng.poll_events()
    yield eng
    eng.shutdown()
    rig.close()


def _trial(eng, pga, k, spec):
    eng.submit(RunTrial(MotionRequest("pulse", pga_g=pga, pgv_pga_s=k), spec, accept_nominal=True))
    assert eng.wait_idle(120)
    (done,) = [e for e in eng.poll_events() if isinstance(e, TrialCompleted)]
    assert done.row["outcome"] == "completed", done.row
    return done.row


@pytest.mark.parametrize("b,h,e,k", [(0.02, 0.08, None, 0.1), (0.015, 0.1, None, 0.07),
                                     (0.012, 0.06, 0.8, 0.08)])
def test_row_theory_of_a_played_pulse_is_the_ideal_pulse_theory(engine, b, h, e, k):
    """Away from the boundary (x0.75 and x1.3 of it) the row's theory_outcome is the ideal pulse's,
    and theory_min_scale is boundary / PGA within 5 % (the table plays the pulse within a few %)."""
    (bd,) = cosine_pulse_overturn_boundary(b, h, [k], e, pga_max_g=2.0)
    spec = SpecimenInfo("block", 0.3, 0.0, b, h, e)
    for f in (0.75, 1.3):
        pga = f * bd.pga_g
        row = _trial(engine, pga, k, spec)
        assert row["theory_outcome"] == ("toppled" if topples_cosine(pga, k, b, h, e) else "balanced")
        assert row["theory_outcome"] == row["sim_response"]      # the simulated block agrees
        assert row["theory_min_scale"] == pytest.approx(bd.pga_g / pga, rel=0.05)
        assert row["theory_note"] is None and row["restitution"] == e
    stored = read_trials(engine.session.path)[-1]
    assert stored["theory_min_scale"] == pytest.approx(row["theory_min_scale"], rel=1e-9)


def test_a_block_without_geometry_leaves_the_theory_empty(engine):
    row = _trial(engine, 0.3, 0.1, SpecimenInfo("rock", 0.3))
    assert all(row[c] is None for c in THEORY)
    assert all(read_trials(engine.session.path)[-1][c] is None for c in THEORY)


def test_a_failing_theory_never_loses_the_row(engine, monkeypatch):
    import shakebot_tui.engine.theory as theory

    def boom(*a, **kw):
        raise RuntimeError("integrator broke")

    monkeypatch.setattr(theory, "trial_theory", boom)
    row = _trial(engine, 0.3, 0.1, SpecimenInfo("block", 0.3, 0.0, 0.02, 0.08))
    assert row["theory_outcome"] is None and row["theory_min_scale"] is None
    assert "not computed: RuntimeError: integrator broke" in row["theory_note"]
    stored = read_trials(engine.session.path)[-1]
    assert stored["trial"] == row["trial"] and stored["theory_note"] == row["theory_note"]
    assert stored["achieved_pga_g"] == pytest.approx(row["achieved_pga_g"])


def test_nothing_toppling_up_to_the_scan_top_is_said():
    t, a = cosine_pulse_acceleration(0.05, 0.02, dt=0.005)    # far below a stocky block's boundary
    th = trial_theory(t, a, 0.05, 0.1)
    assert th == type(th)(False, None)


def test_the_scan_is_bounded():
    """A scan that would integrate the block more than max_evals times stops with a clear error."""
    t, a = cosine_pulse_acceleration(0.3, 0.1, dt=0.005)
    a = np.concatenate([np.zeros(60), a, np.zeros(60)])
    t = np.arange(a.size) * 0.005
    with pytest.raises(TheoryBudgetError, match="more than 5 integrations"):
        trial_theory(t, a, 0.02, 0.08, max_evals=5)
    assert trial_theory(t, a, 0.02, 0.08).min_scale is not None   # the default budget suffices


def _recorded(a, rate=200.0, t0=10.0):
    """A Recorder whose accelerometer saw `a` (m/s^2) from t0 - 0.5 s, and a plan of that length."""
    from types import SimpleNamespace

    from shakebot_tui.engine.sensors import Recorder

    rec = Recorder(t_begin=t0 - 1.0)
    pad = np.zeros(int(0.5 * rate))
    x = np.concatenate([pad, a, pad])
    rec.acc_t.extend((t0 - 0.5 + np.arange(x.size) / rate).tolist())
    rec.acc_x.extend(x.tolist())
    rec.acc_y.extend([0.0] * x.size)      # the recorder projects all three axes onto the bed axis
    rec.acc_z.extend([0.0] * x.size)
    plan = SimpleNamespace(desired=SimpleNamespace(t=np.arange(a.size) / rate))
    return rec, plan, t0


def test_theory_into_row_from_a_recording_and_its_limits():
    """theory_into_row on a recorded pulse gives the ideal theory; an aborted trial, a long motion
    and a scan over its budget leave the cells empty and say why."""
    from shakebot_tui.engine import theory

    b, h, k = 0.02, 0.08, 0.1
    (bd,) = cosine_pulse_overturn_boundary(b, h, [k], pga_max_g=2.0)
    _, a = cosine_pulse_acceleration(1.3 * bd.pga_g, k, dt=0.005)
    rec, plan, t0 = _recorded(a)
    row = {"half_width_m": b, "half_height_m": h, "restitution": None, "outcome": "completed"}
    theory.theory_into_row(row, rec, plan, t0, settle_s=0.3)
    assert row["theory_outcome"] == "toppled" and row["theory_min_scale"] == pytest.approx(1 / 1.3, rel=0.03)
    aborted = dict(row, outcome="aborted", theory_outcome=None, theory_min_scale=None)
    theory.theory_into_row(aborted, rec, plan, t0, settle_s=0.3)
    assert aborted["theory_outcome"] is None and "did not complete" in aborted["theory_note"]
    long_rec, long_plan, t0 = _recorded(np.zeros(int(250 * 200)))
    long_row = {"half_width_m": b, "half_height_m": h, "outcome": "completed"}
    theory.theory_into_row(long_row, long_rec, long_plan, t0, settle_s=0.3)
    assert long_row.get("theory_outcome") is None and "longer than 240 s" in long_row["theory_note"]
    tight = {"half_width_m": b, "half_height_m": h, "outcome": "completed"}
    import unittest.mock as mock

    dur = float(theory.measured_bed_motion(rec, plan, t0, 0.3)[0][-1])
    with mock.patch.object(theory, "MOTION_BUDGET_S", 6.5 * dur):   # 6 integrations of this series
        theory.theory_into_row(tight, rec, plan, t0, settle_s=0.3)
    assert tight.get("theory_outcome") is None and "more than 6 integrations" in tight["theory_note"]


def test_a_trial_without_accelerometer_samples_says_so():
    from types import SimpleNamespace

    from shakebot_tui.engine import theory
    from shakebot_tui.engine.sensors import Recorder

    row = {"half_width_m": 0.02, "half_height_m": 0.08, "outcome": "completed"}
    plan = SimpleNamespace(desired=SimpleNamespace(t=np.arange(100) * 0.005))
    theory.theory_into_row(row, Recorder(t_begin=0.0), plan, 1.0, settle_s=0.3)
    assert row.get("theory_outcome") is None
    assert row["theory_note"] == "not computed: fewer than 32 accelerometer samples"
