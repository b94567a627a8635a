"""A trial whose motion has been played is recorded in trials.csv even when what comes after the
motion fails (writing its time series: a full disk; computing the achieved peaks): the operator
never loses the row of a trial the table really shook."""


import pytest

from shakebot_tui.engine.api import (
    Engine, Home, Message, MotionRequest, RunTrial, SpecimenInfo, State, TrialCompleted,
)
from shakebot_tui.storage.session import read_trials
from simrig import sim_rig

PULSE = RunTrial(MotionRequest("pulse", pga_g=0.2, pgv_pga_s=0.05), SpecimenInfo("rock-1", 0.5),
                 accept_nominal=True)


@pytest.fixture
def engine(tmp_path):
    rig = sim_rig(0.03)
    eng = Engine(rig, data_dir=tmp_path, session_name="t", use_camera=False)
    eng.start()
    eng.submit(Home())
    assert eng.wait_idle(60) and eng.state is State.READY
    eng.poll_events()
    yield eng
    eng.shutdown()
    rig.close()


def _disk_full(*_a, **_k):
    raise OSError(28, "No space left on device")


def test_trial_row_is_kept_when_the_time_series_cannot_be_written(engine, monkeypatch):
    monkeypatch.setattr(engine._worker.session, "write_timeseries", _disk_full)
    engine.submit(PULSE)
    assert engine.wait_idle(60)
    evs = engine.poll_events()
    done = [e for e in evs if isinstance(e, TrialCompleted)]
    assert len(done) == 1
    rows = read_trials(engine._worker.session.path)
    assert [r["trial"] for r in rows] == [1]
    assert rows[0]["outcome"] == "completed" and rows[0]["pga_g"] == 0.2
    assert not rows[0]["timeseries"] and rows[0]["lost"] == "trial-0001.csv: the disk is full"
    # the operator is told what was not saved
    assert any(isinstance(e, Message) and "trial-0001.csv NOT saved: the disk is full" in e.text for e in evs)
    assert done[0].report is not None and done[0].report["achieved"]["pga_g"] > 0.1
    # the motion itself was fine: the next trial can run
    assert engine.state is State.READY
    monkeypatch.undo()
    engine.submit(PULSE)
    assert engine.wait_idle(60)
    assert [r["trial"] for r in read_trials(engine._worker.session.path)] == [1, 2]
