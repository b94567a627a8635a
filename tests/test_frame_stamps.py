"""Issue 16 item 3 (stamps): the frame-stamp filter (perception.stamps) against the simulated camera's
true frame instants (phase_s + k/fps), with the hidden truths varied (stamp jitter 0.3-2 ms, USB
bursts of 1-4 frames, drop rates, an off-nominal rate, a camera restart, a drop the index cannot
show), and end to end: SimCamera + PerceptionReader meet displacement RMS <= 0.1 mm / max <= 0.3 mm
against the true bed under 1 ms jitter and under bursts. Every check is also run on the raw stamps
(or with the filter off), which must fail it. Virtual clock only (SimClock), no wall-clock asserts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from drivers.base import Frame
from drivers.rigconfig import CameraConfig
from drivers.sim.camera import CameraFaults, SimCamera
from drivers.sim.clock import SimClock
from shakebot_tui.perception.stamps import FrameStampFilter, filter_for, fit_grid

SETTLE = 300   # frames before the fit is held to the tolerance (3 s at 100 fps)


@dataclass
class Stamps:
    index: np.ndarray    # the camera's frame index (the true sequence number k)
    raw: np.ndarray      # host stamps, s
    true: np.ndarray     # true frame instants phase_s + k/fps, s


def _blank_camera(clock: SimClock, fps: float, seed: int, drop: float = 0.0, **render) -> SimCamera:
    """A SimCamera whose images are blank (only its timing is under test: quick)."""
    sim = {"seed": seed, "camera": {"noise_std": 0.0, "max_queue": 10_000, **render}}
    cam = SimCamera(clock, lambda t: np.full_like(np.asarray(t, float), 0.19), CameraConfig(fps=fps), sim,
                    CameraFaults(drop_rate=drop))
    blank = np.zeros((cam.height, cam.width), np.uint8)
    cam._render_at = lambda x, occl, pose=None: blank   # type: ignore[method-assign]
    return cam


def _frames(cam: SimCamera, clock: SimClock, until_s: float, seed: int) -> list[Frame]:
    """Read the camera at irregular host intervals (2-25 ms) until the clock reaches until_s."""
    rng = np.random.default_rng(seed)
    out: list[Frame] = []
    while clock.now() < until_s:
        clock.sleep(float(rng.uniform(0.002, 0.025)))
        out += cam.read()
    return out


def _sim_stamps(fps: float, jitter_s: float, burst: int, drop: float, *, seed: int, phase_s: float,
                duration_s: float = 20.0) -> Stamps:
    clock = SimClock()
    cam = _blank_camera(clock, fps, seed, drop, timestamp_jitter_s=jitter_s, usb_burst_frames=burst,
                        phase_s=phase_s)
    fr = _frames(cam, clock, duration_s, seed)
    k = np.array([f.index for f in fr])
    return Stamps(k, np.array([f.t for f in fr]), phase_s + k / fps)


@pytest.mark.parametrize("burst,jitter_s", [(2, 0.0), (4, 0.001)])
def test_sim_usb_bursts_stamp_each_frame_at_its_bursts_last_arrival(burst, jitter_s):
    """[sim.camera] usb_burst_frames: the index stays the true sequence; a frame is stamped (and
    becomes readable) with its burst's last frame, whose true instant plus one jitter draw is the
    stamp of the whole burst; the images are those of the frames' own instants."""
    s = _sim_stamps(100.0, jitter_s, burst, 0.0, seed=71, phase_s=0.0031, duration_s=1.0)
    assert np.array_equal(s.index, np.arange(s.index.size))
    last = s.index // burst * burst + burst - 1
    late = s.raw - (0.0031 + last / 100.0)
    assert np.all(np.abs(late) <= 3 * jitter_s + 1e-12) and (jitter_s == 0 or np.std(late) > 0.3 * jitter_s)
    for b in range(s.index.size // burst):
        assert np.ptp(s.raw[b * burst:(b + 1) * burst]) == 0     # one arrival, one stamp
    clock = SimClock()
    cam = _blank_camera(clock, 100.0, 72, usb_burst_frames=burst, phase_s=0.0031)
    clock.advance_to(0.0031 + (burst - 1.5) / 100.0)               # the burst's last frame not yet due
    assert cam.read() == []
    clock.advance_to(0.0031 + (burst - 1) / 100.0)
    assert [f.index for f in cam.read()] == list(range(burst))


def _filtered(s: Stamps, flt: FrameStampFilter, index: bool = True) -> np.ndarray:
    return np.array([flt.stamp(t, int(k) if index else None) for t, k in zip(s.raw, s.index)])


def _within(err: np.ndarray, rms: float, mx: float) -> bool:
    return float(np.sqrt(np.mean(err ** 2))) <= rms and float(np.max(np.abs(err))) <= mx


def _tolerance(jitter_s: float, burst: int) -> tuple[float, float]:
    """(RMS, max) tolerance, s, of the filtered stamps after SETTLE frames: a fifth of the jitter
    (x sqrt(burst): only one frame per burst is on time) RMS, two thirds of it max, 20 us floor."""
    e = jitter_s * np.sqrt(burst)
    return max(0.2 * e, 2e-5), max(0.67 * e, 6e-5)


@pytest.mark.parametrize("fps,jitter_s,burst,drop,seed", [
    (100.0, 0.0003, 1, 0.0, 1),
    (100.0, 0.001, 1, 0.0, 2),
    (100.0, 0.002, 1, 0.05, 3),
    (100.0, 0.001, 3, 0.0, 4),
    (100.0, 0.0005, 4, 0.1, 5),
    (100.0, 0.002, 2, 0.0, 6),
    (99.97, 0.001, 1, 0.02, 7),      # the camera's own clock 0.03 % slow against the rig file's 100 fps
    (99.97, 0.001, 3, 0.05, 8),
])
def test_filtered_stamps_land_on_the_true_frame_instants(fps, jitter_s, burst, drop, seed):
    s = _sim_stamps(fps, jitter_s, burst, drop, seed=seed, phase_s=0.0137 * seed)
    flt = FrameStampFilter(nominal_fps=100.0)
    out = _filtered(s, flt)
    rms, mx = _tolerance(jitter_s, burst)
    err = (out - s.true)[SETTLE:]
    assert _within(err, rms, mx), (np.sqrt(np.mean(err ** 2)), np.abs(err).max(), rms, mx)
    assert not _within((s.raw - s.true)[SETTLE:], rms, mx)        # the raw stamps do not
    assert np.all(np.diff(out) > 0) and flt.resets == 0 and flt.shifts == 0
    assert flt.period_s == pytest.approx(1.0 / fps, abs=1e-6)    # 0.01 %: the 0.03 % off-nominal rate found


def test_late_burst_stamps_do_not_pull_the_grid_the_way_a_plain_fit_does():
    """A least-squares line through every stamp of a bursty camera sits periods late; fit_grid's
    lower-envelope cluster does not."""
    s = _sim_stamps(100.0, 0.001, 4, 0.0, seed=11, phase_s=0.004, duration_s=3.0)
    g = fit_grid(s.index, s.raw, 0.01)
    plain = np.polyfit(s.index, s.raw, 1)
    k = int(s.index[-1])
    assert abs(g.at(k) - s.true[-1]) < 5e-4
    assert abs(np.polyval(plain, k) - s.true[-1]) > 0.01


def test_a_camera_restart_resets_the_grid():
    """The camera restarts 3 s in (index back to 0, a new phase): the filter resets, its output
    never goes backwards, and a second after the restart it is on the new camera's grid."""
    clock = SimClock()
    first = _blank_camera(clock, 100.0, 21, timestamp_jitter_s=0.001, phase_s=0.003)
    fa = _frames(first, clock, 3.0, 21)
    second = _blank_camera(clock, 100.0, 22, timestamp_jitter_s=0.001, phase_s=clock.now() + 0.0371)
    fb = _frames(second, clock, 7.0, 22)
    a = Stamps(np.array([f.index for f in fa]), np.array([f.t for f in fa]), 0.003 + np.array([f.index for f in fa]) / 100.0)
    kb = np.array([f.index for f in fb])
    b = Stamps(kb, np.array([f.t for f in fb]), second.render_cfg.phase_s + kb / 100.0)
    flt = FrameStampFilter(nominal_fps=100.0)
    out_a, out_b = _filtered(a, flt), _filtered(b, flt)
    assert flt.resets == 1 and kb[0] == 0
    assert np.all(np.diff(np.concatenate([out_a, out_b])) > 0)
    rms, mx = _tolerance(0.001, 1)
    assert _within((out_b - b.true)[SETTLE:], rms, mx)
    never_reset = FrameStampFilter(nominal_fps=100.0, max_gap_s=1e9)
    _filtered(a, never_reset)
    never_reset._restarted = lambda t, index: False   # type: ignore[method-assign]
    assert not _within((_filtered(b, never_reset) - b.true)[SETTLE:], rms, mx)


def test_without_an_index_the_frame_number_comes_from_the_grid():
    """index=None: drops (5 %) are found by rounding each stamp to the fitted grid."""
    s = _sim_stamps(100.0, 0.0005, 1, 0.05, seed=31, phase_s=0.021)
    out = _filtered(s, FrameStampFilter(nominal_fps=100.0), index=False)
    rms, mx = _tolerance(0.0005, 1)
    assert _within((out - s.true)[SETTLE:], rms, mx)
    blind = FrameStampFilter(nominal_fps=100.0, max_gap_s=1e9)   # every frame taken as the next one
    seq = Stamps(np.arange(s.index.size), s.raw, s.true)
    assert not _within((_filtered(seq, blind) - s.true)[SETTLE:], rms, mx)


@pytest.mark.parametrize("burst,lost,threshold", [(1, 450, 3), (3, 452, 5), (3, 451, 5)])
def test_a_drop_the_index_cannot_show_shifts_the_frame_numbers(burst, lost, threshold):
    """drivers.cv_camera counts host grabs: a frame lost in the device leaves no index gap. Every
    later frame then looks a period late; once the run of late frames is longer than any the bursts
    made (2 x the longest + 1: 3 frames without bursts, 5 with bursts of 3), the filter shifts k and is
    on the grid again: only the frames of that run are a period off."""
    s = _sim_stamps(100.0, 0.001, burst, 0.0, seed=41 + lost, phase_s=0.002, duration_s=8.0)
    keep = np.arange(s.index.size) != lost
    grabs = Stamps(np.arange(keep.sum()), s.raw[keep], s.true[keep])   # the index counts arrivals
    flt = FrameStampFilter(nominal_fps=100.0)
    err = _filtered(grabs, flt) - grabs.true
    rms, mx = _tolerance(0.001, burst)
    assert flt.shifts == 1 and flt.late_threshold == threshold
    off = np.abs(err + 0.01) < 1e-3                                  # a period early while unresolved
    assert 1 <= off.sum() < threshold and np.all(np.flatnonzero(off) >= lost)
    assert _within(err[SETTLE:][~off[SETTLE:]], rms, mx)
    late = FrameStampFilter(nominal_fps=100.0, learn_frames=10 ** 6)   # the fixed 25-frame run instead
    assert (np.abs(_filtered(grabs, late) - grabs.true + 0.01) < 1e-3).sum() >= threshold


def test_filter_for_and_the_first_frames():
    """Disabled -> None; an unknown rate is taken from the first frames; the first frame is its raw
    stamp and the output never goes backwards, even for a burst's equal stamps."""
    assert filter_for(100.0, enabled=False) is None
    flt = filter_for(None)
    assert flt is not None and flt.period_s is None
    s = _sim_stamps(100.0, 0.0, 3, 0.0, seed=51, phase_s=0.0)
    out = _filtered(s, flt)
    assert out[0] == s.raw[0] and np.all(np.diff(out) > 0)
    assert flt.period_s == pytest.approx(0.01, rel=1e-6)
    assert np.max(np.abs(out - s.true)[SETTLE:]) < 1e-6
    with pytest.raises(ValueError, match="window"):
        FrameStampFilter(window=1)


@pytest.mark.parametrize("render,seed", [
    ({"timestamp_jitter_s": 0.001}, 61),
    ({"usb_burst_frames": 4}, 62),
    ({"usb_burst_frames": 3, "timestamp_jitter_s": 0.001}, 63),
])
def test_reader_displacements_meet_the_targets_under_jitter_and_bursts(render, seed):
    """SimCamera (rendered tags) -> PerceptionReader -> displacement against the true bed at each
    displacement's stamp (benchmarks.realism.errors: sigma fitted on the held positions): RMS <= 0.1 mm
    and max <= 0.3 mm with the stamp filter; the same frames with the filter off miss."""
    from shakebot_tui.benchmarks import one_cv_thread
    from shakebot_tui.benchmarks.detection import _bed
    from shakebot_tui.benchmarks.realism import errors
    from shakebot_tui.perception.intrinsics import CameraIntrinsics
    from shakebot_tui.perception.reader import PerceptionReader

    clock, bed = SimClock(), _bed(2.0)
    sim = {"seed": seed, "camera": {"max_queue": 10_000, **render}, "truth": {"camera": {"latency_s": 0.0}}}
    cam = SimCamera(clock, bed, CameraConfig(fps=100.0), sim, CameraFaults())
    tr = cam.truth
    intr = CameraIntrinsics(K=tr.K, dist=tr.dist, width=tr.width, height=tr.height)
    clock.advance_to(2.4)
    with one_cv_thread():
        frames = cam.read()
        result = {}
        for on in (True, False):
            reader = PerceptionReader(cam, intr, cam.cfg.tag_size_m, cam.cfg.tag_ids, regularise_stamps=on)
            ds = reader.process(frames)
            t, d = np.array([x.t for x in ds]), np.array([x.x_m for x in ds])
            result[on] = errors(d, t, bed, 0.0)[:2]
    rms, mx = result[True]
    assert rms <= 1e-4 and mx <= 3e-4, (rms, mx)
    raw_rms, raw_max = result[False]
    assert raw_rms > 1e-4 or raw_max > 3e-4, (raw_rms, raw_max)


def test_a_host_stall_is_not_taken_for_a_lost_frame():
    """A camera without bursts whose host stalls 35 ms: the backlog arrives 30, 20, 10 ms late and
    then on time, a staircase, not the flat lateness of a lost frame: no shift, stamps on the grid."""
    s = _sim_stamps(100.0, 0.0005, 1, 0.0, seed=81, phase_s=0.001, duration_s=6.0)
    raw = s.raw.copy()
    stall = 400
    raw[stall:stall + 3] = s.true[stall + 3] + 0.0001              # grabbed together after the stall
    flt = FrameStampFilter(nominal_fps=100.0)
    out = _filtered(Stamps(s.index, raw, s.true), flt)
    assert flt.shifts == 0
    rms, mx = _tolerance(0.0005, 1)
    assert _within((out - s.true)[SETTLE:], rms, mx)
    assert not _within((raw - s.true)[SETTLE:], rms, mx)
