"""A camera that drops frames during the motion measures neither its PGV nor its PGD: found in the
console under CPU load (52 frames in 8 s, none during the pulse), where the Kalman velocity read
6.8e-5 m/s for a 0.294 m/s pulse and went into trials.csv (and PGV/PGA with it). The peaks now come
from the accelerometer then, and the report says why it is missing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drivers.physics.rocking import cosine_pulse_acceleration
from drivers.rigconfig import G
from shakebot_tui.engine.trial import achieved_peaks
from shakebot_tui.perception.report import MAX_CAMERA_GAP_S, achieved_report, camera_gap_s


def _pulse(pga_g: float, kappa: float, t0: float = 1.0, rate: float = 200.0):
    """Accelerometer samples (t, a) of a cosine pulse starting at t0, still 1 s before and after,
    and the true displacement x(t) (A - A cos w t during the pulse)."""
    w = 1.0 / kappa
    dur = 2 * math.pi * kappa
    t = np.arange(0.0, t0 + dur + 1.0, 1.0 / rate)
    tau = t - t0
    inside = (tau >= 0) & (tau <= dur)
    A = pga_g * G / w ** 2
    a = np.where(inside, pga_g * G * np.cos(w * tau), 0.0)
    x = np.where(inside, A - A * np.cos(w * tau), 0.0)
    return t, a, x, (t0, t0 + dur), A


@pytest.mark.parametrize("pga_g,kappa", [(0.3, 0.1), (0.5, 0.05), (0.2, 0.15)])
def test_without_frames_in_the_motion_pgv_comes_from_the_accelerometer(pga_g, kappa):
    t, a, x, (t0, t1), A = _pulse(pga_g, kappa)
    cam_t = np.concatenate([np.arange(0.0, t0 - 0.05, 0.01), np.arange(t1 + 0.3, t[-1], 0.01)])
    cam_x = np.zeros_like(cam_t)
    keep = t >= t0
    out = achieved_peaks(t[keep], a[keep], cam_t[cam_t >= t0], cam_x[cam_t >= t0], 0.0, (t0, t1))
    assert out["achieved_pgd_m"] is None
    assert out["achieved_pgv_mps"] == pytest.approx(pga_g * G * kappa, rel=0.02)   # PGV = PGA x kappa
    # with the frames, the camera measures both: PGD = 2 A for a cosine pulse
    full_t = np.arange(0.0, t[-1], 0.01)
    full_x = np.interp(full_t, t, x)
    out = achieved_peaks(t[keep], a[keep], full_t[full_t >= t0], full_x[full_t >= t0], 0.0, (t0, t1))
    assert out["achieved_pgd_m"] == pytest.approx(2 * A, rel=0.01)
    assert out["achieved_pgv_mps"] == pytest.approx(pga_g * G * kappa, rel=0.03)


def test_the_gap_is_the_longest_stretch_of_the_motion_without_a_frame():
    assert camera_gap_s(np.array([0.0, 0.5, 3.0]), 1.0, 2.0) == pytest.approx(1.0)
    assert camera_gap_s(np.arange(0.0, 3.0, 0.01), 1.0, 2.0) == pytest.approx(0.01, abs=1e-9)
    assert camera_gap_s(np.array([1.2, 1.25]), 1.0, 2.0) == pytest.approx(0.75)


def test_the_report_refuses_a_motion_the_camera_did_not_see():
    t, a, x, (t0, t1), _ = _pulse(0.3, 0.1)
    td, ad = cosine_pulse_acceleration(0.3, 0.1, dt=0.005)
    w = 10.0
    xd = 0.3 * G / w ** 2 * (1 - np.cos(w * td))
    vd = 0.3 * G / w * np.sin(w * td)
    cam_t = np.concatenate([np.arange(0.0, t0, 0.01), np.arange(t1 + 0.2, t[-1], 0.01)])
    with pytest.raises(ValueError, match=f"no frame for .* ms of the motion .at most {MAX_CAMERA_GAP_S * 1000:.0f}"):
        achieved_report(td, xd, vd, ad, camera=(cam_t, np.zeros_like(cam_t)), accel=(t, a), t0=t0)


def test_a_slow_camera_is_judged_by_its_own_frame_interval():
    """A 15 fps camera (67 ms apart) still measures PGD; the same camera missing 4 frames does not."""
    from shakebot_tui.perception.report import max_camera_gap_s

    t, a, x, (t0, t1), A = _pulse(0.3, 0.15)
    cam = np.arange(0.0, t[-1], 1 / 15)
    assert max_camera_gap_s(cam) == pytest.approx(4 / 15, rel=1e-6)
    keep = t >= t0
    out = achieved_peaks(t[keep], a[keep], cam[cam >= t0], np.interp(cam, t, x)[cam >= t0], 0.0, (t0, t1))
    assert out["achieved_pgd_m"] == pytest.approx(2 * A, rel=0.05)
    mid = 0.5 * (t0 + t1)
    holed = cam[(cam < mid - 0.2) | (cam > mid + 0.2)]
    out = achieved_peaks(t[keep], a[keep], holed[holed >= t0], np.interp(holed, t, x)[holed >= t0], 0.0, (t0, t1))
    assert out["achieved_pgd_m"] is None
    assert out["achieved_pgv_mps"] == pytest.approx(0.3 * G * 0.15, rel=0.02)
