"""PerceptionReader under its CPU budget: a scripted CPU clock (no wall-clock numbers) makes the
tracker cost what a Pi 4 would; on SimCamera frames under the virtual clock the reader tracks every
n-th frame, still stamps them right, and the positions still match the sim's true bed."""

from __future__ import annotations

import numpy as np
import pytest

from drivers.clock import ManualClock
from drivers.rigconfig import CameraConfig
from drivers.sim.camera import CameraFaults, SimCamera
from shakebot_tui.perception.budget import BudgetPolicy
from shakebot_tui.perception.intrinsics import CameraIntrinsics
from shakebot_tui.perception.reader import PerceptionReader

STILL_S = 0.2


def bed(t):
    """Still, then a 20 mm, 1 Hz cosine swing (peak 0.13 m/s, 0.8 m/s^2)."""
    rel = np.clip(np.asarray(t, float) - STILL_S, 0.0, None)
    return 0.2 + 0.02 * (1.0 - np.cos(2 * np.pi * rel))


class ScriptedCpu:
    """The reader's cpu_clock: CPU seconds that advance only when the test says (per tracked frame)."""

    def __init__(self) -> None:
        self.now = 0.0
        self.per_frame_s = 0.0

    def __call__(self) -> float:
        return self.now


def rig(policy: BudgetPolicy | None):
    clock = ManualClock()
    cam = SimCamera(clock, bed, CameraConfig(), {"camera": {"max_queue": 10_000}}, CameraFaults())
    tr = cam.truth
    cpu = ScriptedCpu()
    reader = PerceptionReader(cam, CameraIntrinsics(tr.K, tr.dist, cam.width, cam.height), 0.05, (0, 1, 2, 3),
                              sigma=tr.tag_size_m / 0.05, reference_frames=5, x_ref_m=0.2,
                              budget=policy, cpu_clock=cpu)
    detect = reader.tracker.detect

    def costly(image, t):
        cpu.now += cpu.per_frame_s        # the tracker's CPU on the scripted clock
        return detect(image, t)

    reader.tracker.detect = costly
    return clock, cam, reader, cpu


def run(clock, cam, reader, seconds: float, log: list | None = None):
    got = []
    for _ in range(int(round(seconds / 0.05))):
        clock.sleep(0.05)
        got += reader.process(cam.read())
        if log is not None:
            log.append(reader.stats.decimation)
    return got


def test_short_cpu_tracks_every_third_frame_and_positions_stay_true():
    clock, cam, reader, cpu = rig(BudgetPolicy(budget_cores=0.35, window_s=0.5))
    cpu.per_frame_s = 0.007                        # a Pi 4's ~7 ms per frame: 0.7 core at 100 fps
    got = run(clock, cam, reader, 2.0)
    st = reader.stats
    assert st.errors == 0 and reader.referenced
    assert st.decimation == 3 and reader.budget_state().processed_fps == pytest.approx(100.0 / 3)
    assert st.budget_reason == "camera processed at 33 of 100 fps: the CPU is short (tracker 7.0 ms per frame)"
    assert st.frames == 201 and abs(st.skipped - 150 * 2 / 3) <= 2   # 2/3 of the frames after the first window
    t = np.array([d.t for d in got])
    x = np.array([d.x_m for d in got])
    late = t > 0.6                                  # after the first window: every third frame
    steps = np.diff(t[late])
    assert np.all(np.abs(steps - 0.03) < 1e-3), steps   # a regular 33 fps stream, no gaps
    truth = bed(t - cam.truth.latency_s)
    err = x - truth
    assert np.max(np.abs(err[late])) < 0.3e-3 and np.sqrt(np.mean(err[late] ** 2)) < 0.1e-3
    assert reader.worst_budget().decimation == 3
    assert reader.tracker.full_retry_s == pytest.approx(3 * 0.1)   # full-frame retries 3x rarer


def test_recovers_step_by_step_when_the_cpu_is_free_again():
    clock, cam, reader, cpu = rig(BudgetPolicy(budget_cores=0.35, window_s=0.5, recover_windows=3))
    cpu.per_frame_s = 0.007
    run(clock, cam, reader, 1.0)
    assert reader.stats.decimation == 3
    cpu.per_frame_s = 0.0015                       # this machine's cost: 0.15 core at 100 fps
    log: list[int] = []
    got = run(clock, cam, reader, 4.0, log)
    assert reader.stats.decimation == 1 and reader.stats.budget_reason == ""
    assert reader.tracker.full_retry_s == pytest.approx(0.1)
    steps = [n for i, n in enumerate(log) if i == 0 or n != log[i - 1]]
    assert steps == [3, 2, 1]                       # one step at a time, never back up
    assert log.index(2) >= 25                       # 3 calm windows of 0.5 s first (and the one judging)
    t = np.array([d.t for d in got])
    assert np.all(np.abs(np.diff(t[t > t[-1] - 0.5]) - 0.01) < 1e-3)   # every frame again
    reader.rereference()
    assert reader.worst_budget().decimation == 1


def test_without_a_budget_every_frame_is_tracked():
    clock, cam, reader, cpu = rig(None)
    cpu.per_frame_s = 0.007
    got = run(clock, cam, reader, 1.0)
    assert reader.stats.skipped == 0 and reader.stats.decimation == 1 and reader.budget_state() is None
    assert reader.stats.frames == 101 and len(got) == 101 - 5   # all but the reference frames
