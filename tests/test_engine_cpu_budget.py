"""The engine when the tag tracker is short of CPU (perception.budget): the reader's CPU clock is
scripted so each tracked frame costs what it would on a Pi 4 (7 ms: 0.7 core at 100 fps, over the
0.35-core budget). The trial still completes and measures its motion from every third frame; the
live telemetry carries the status line while it runs, the event log says it after the trial. The
engine budgets the tracker on a real-time clock only; this test turns it on for the fast clock."""

from __future__ import annotations

import re

import pytest

from shakebot_tui.engine.api import Engine, Home, Message, MotionRequest, RunTrial, TrialCompleted
from shakebot_tui.perception.budget import BudgetPolicy
from shakebot_tui.perception.reader import PerceptionReader
from simrig import sim_rig

# the rates are measured over windows of frame stamps (USB bursts of 2 in the shipped sim): +/- 1 fps
NOTE = re.compile(r"camera processed at 3[34] of (99|100|101) fps: the CPU is short \(tracker 7\.0 ms per frame\)")


def scripted(monkeypatch, per_frame_s: float) -> list[PerceptionReader]:
    """Every reader the engine builds charges per_frame_s CPU s per tracked frame on its cpu_clock."""
    made: list[PerceptionReader] = []
    build = PerceptionReader.for_rig.__func__

    def for_rig(cls, rig, **kw):
        r = build(cls, rig, **kw)
        cpu = [0.0]
        r.cpu_clock = lambda: cpu[0]
        detect = r.tracker.detect

        def costly(image, t):
            cpu[0] += per_frame_s
            return detect(image, t)

        r.tracker.detect = costly
        made.append(r)
        return r

    monkeypatch.setattr(PerceptionReader, "for_rig", classmethod(for_rig))
    return made


def test_a_trial_short_of_cpu_tracks_fewer_frames_and_says_so(monkeypatch, tmp_path):
    made = scripted(monkeypatch, 0.007)
    rig = sim_rig()
    eng = Engine(rig, data_dir=tmp_path, session_name="cpu", use_camera=True)
    assert eng._worker.sensors.budget is None          # the fast clock: no deadline, every frame
    eng._worker.sensors.budget = BudgetPolicy()          # the real-time default (0.35 core)
    notes: list[tuple[str, int, float]] = []
    eng.add_chunk_hook(lambda info: notes.append((eng.telemetry.snapshot().perception_note,
                                                  eng.telemetry.snapshot().camera_decimation,
                                                  eng.telemetry.snapshot().camera_processed_fps)))
    eng.start()
    try:
        eng.submit(Home())
        assert eng.wait_idle(60)
        eng.submit(RunTrial(MotionRequest("pulse", pga_g=0.2, pgv_pga_s=0.15), accept_nominal=True))
        assert eng.wait_idle(240)
        evs = eng.poll_events()
        after = eng.telemetry.snapshot()
    finally:
        eng.shutdown()
        rig.close()
    done = [e for e in evs if isinstance(e, TrialCompleted)]
    assert done and done[0].row["outcome"] == "completed", evs
    row = done[0].row
    assert made and made[0].stats.skipped > 0 and made[0].stats.decimation == 3
    # measured from every third frame, the camera's PGD still matches the plan (as at 100 fps)
    assert row["achieved_pgd_m"] == pytest.approx(row["desired_pgd_m"], rel=0.05)
    assert any(NOTE.fullmatch(n) and d == 3 and fps == pytest.approx(100 / 3, rel=0.02) for n, d, fps in notes), notes
    warns = [e.text for e in evs if isinstance(e, Message) and "CPU is short" in e.text]
    assert len(warns) == 1 and warns[0].startswith(f"trial {row['trial']}: ") and NOTE.fullmatch(warns[0].split(": ", 1)[1])
    assert not [e.text for e in evs if isinstance(e, Message) and "not computed" in e.text]   # no gap
    assert after.perception_note == "" and after.camera_decimation == 1   # the tracker has stopped


def test_the_real_time_engine_budgets_its_tracker(tmp_path):
    rig = sim_rig(realtime=True)
    try:
        eng = Engine(rig, data_dir=tmp_path, session_name="rt", use_camera=True)
        assert eng._worker.sensors.budget == BudgetPolicy() and eng._worker.sensors.budget.budget_cores == 0.35
    finally:
        rig.close()
