"""Issue 13 item 4: a worker exception before the trial row is written reaches the caller at
once with its cause (the CLI used to wait its whole --timeout and then say 'timeout')."""

import pytest

from shakebot_tui import cli
from shakebot_tui.engine.api import CommandFailed, Engine, Home, MotionRequest, RunTrial, State
from simrig import sim_rig


def _boom(*a, **k):
    raise RuntimeError("disk on fire")


def test_the_engine_reports_a_failed_command_with_its_cause(tmp_path, monkeypatch):
    import shakebot_tui.engine.trial_run as tr

    monkeypatch.setattr(tr, "base_row", _boom)
    rig = sim_rig(0.03)
    eng = Engine(rig, data_dir=tmp_path, session_name="f", use_camera=False)
    eng.start()
    try:
        eng.submit(Home())
        assert eng.wait_idle(60)
        eng.submit(RunTrial(MotionRequest("pulse", pga_g=0.3, pgv_pga_s=0.1), accept_nominal=True))
        assert eng.wait_idle(60)
        failed = [e for e in eng.poll_events() if isinstance(e, CommandFailed)]
        assert failed and isinstance(failed[0].command, RunTrial)
        assert "RuntimeError: disk on fire" in failed[0].reason
        assert eng.state == State.FAULTED
    finally:
        eng.shutdown()
        rig.close()


def test_run_motion_exits_at_once_naming_the_cause(tmp_path, monkeypatch, capsys):
    import shakebot_tui.engine.trial_run as tr

    monkeypatch.setattr(tr, "base_row", _boom)
    rc = cli.main(["run-motion", "pulse", "--pga", "0.3", "--pgv-pga", "0.1", "--accept-nominal",
                   "--no-camera", "--data", str(tmp_path), "--timeout", "120"])
    err = capsys.readouterr().err
    assert rc == 2
    assert "the engine failed during the trial: RuntimeError: disk on fire" in err
    assert "timeout" not in err
