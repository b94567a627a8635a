"""A reader short of CPU tracks every n-th frame (perception.budget): a still baseline at 100 fps,
then the motion at 33 or 20 fps. That regular stream is not a gap: the peaks and the fused velocity
are still measured from it; the same stream with frames really missing during the motion is not."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drivers.physics.rocking import cosine_pulse_acceleration
from drivers.rigconfig import G
from shakebot_tui.engine.trial import achieved_peaks
from shakebot_tui.perception.report import achieved_report, camera_gap_s, max_camera_gap_s

PGA_G, KAPPA, T0 = 0.3, 0.1, 1.0


def _truth():
    """Accelerometer (t, a) at 200 Hz and the true x(t) of a cosine pulse from T0, still around it."""
    w = 1.0 / KAPPA
    dur = 2 * math.pi * KAPPA
    t = np.arange(0.0, T0 + dur + 1.0, 1 / 200)
    tau = t - T0
    inside = (tau >= 0) & (tau <= dur)
    A = PGA_G * G / w ** 2
    return t, np.where(inside, PGA_G * G * np.cos(w * tau), 0.0), np.where(inside, A - A * np.cos(w * tau), 0.0), \
        (T0, T0 + dur), A


def _stream(n: int, drop: tuple[float, float] | None = None) -> np.ndarray:
    """Frame times: every frame at 100 fps before the motion, every n-th from T0 on (minus drop)."""
    k = np.arange(0, 300)
    t = k / 100.0
    keep = (t < T0) | (k % n == 0)
    if drop is not None:
        keep &= ~((t > drop[0]) & (t < drop[1]))
    return t[keep]


@pytest.mark.parametrize("n", [3, 5])
def test_a_decimated_stream_is_no_gap_and_measures_the_peaks(n):
    t, a, x, (t0, t1), A = _truth()
    cam = _stream(n)
    assert camera_gap_s(cam, t0, t1) == pytest.approx(n / 100)    # 30-50 ms apart in the motion
    assert max_camera_gap_s(cam) == pytest.approx(0.05)           # the whole stream's median: 10 ms
    assert max_camera_gap_s(cam, t0, t1) == pytest.approx(4 * n / 100)   # the motion's own frames
    keep = t >= t0
    xc = np.interp(cam, t, x)
    out = achieved_peaks(t[keep], a[keep], cam[cam >= t0], xc[cam >= t0], 0.0, (t0, t1))
    assert out["achieved_pgd_m"] == pytest.approx(2 * A, rel=0.01)
    assert out["achieved_pgv_mps"] == pytest.approx(PGA_G * G * KAPPA, rel=0.05)
    # frames really missing on top (120 ms in the middle of the pulse at 20 fps: 200 ms apart) are
    holed = _stream(n, drop=(T0 + 0.2, T0 + 0.2 + 0.04 * n + 0.05))
    xh = np.interp(holed, t, x)
    out = achieved_peaks(t[keep], a[keep], holed[holed >= t0], xh[holed >= t0], 0.0, (t0, t1))
    assert out["achieved_pgd_m"] is None


@pytest.mark.parametrize("n", [1, 5])
def test_fusion_copes_with_the_lower_rate(n):
    """The report's fused (Kalman) PGV from a 20 fps motion stream is as good as from 100 fps."""
    t, a, x, (t0, t1), A = _truth()
    td, ad = cosine_pulse_acceleration(PGA_G, KAPPA, dt=0.005)
    w = 1.0 / KAPPA
    xd = A * (1 - np.cos(w * td))
    vd = PGA_G * G / w * np.sin(w * td)
    rng = np.random.default_rng(3)
    cam = _stream(n)
    xc = np.interp(cam, t, x) + rng.normal(0.0, 5e-5, cam.size)   # 0.05 mm of tag noise
    rep = achieved_report(td, xd, vd, ad, camera=(cam, xc), accel=(t, a), t0=t0, spectra=False)
    assert rep.pgv.achieved == pytest.approx(PGA_G * G * KAPPA, rel=0.02)
    assert rep.pgd.achieved == pytest.approx(2 * A, rel=0.01)


def test_a_rate_change_in_the_middle_of_the_motion_is_judged_by_the_tracked_interval():
    """The budget degrades mid-motion: 100 fps for its first half, every 5th frame after. The
    motion's median interval is still 10 ms, so its 50 ms steps would read as gaps; the reader's
    tracked interval (5 / 100 fps) says they are its rate."""
    t, a, x, (t0, t1), A = _truth()
    k = np.arange(0, 300)
    tk = k / 100.0
    cam = tk[(tk < 0.5 * (t0 + t1)) | (k % 5 == 0)]
    assert max_camera_gap_s(cam, t0, t1) == pytest.approx(0.05)        # judged at 100 fps
    assert max_camera_gap_s(cam, t0, t1, 0.05) == pytest.approx(0.2)   # judged at the tracked 20 fps
    keep = t >= t0
    xc = np.interp(cam, t, x)
    out = achieved_peaks(t[keep], a[keep], cam[cam >= t0], xc[cam >= t0], 0.0, (t0, t1 + 0.02), 0.05)
    assert out["achieved_pgd_m"] == pytest.approx(2 * A, rel=0.01)
