"""The achieved-motion report of one trial: what the table really did against what was asked.

achieved_report(t, x, v, a, camera=(t_cam, x_cam), accel=(t_acc, acc), t0=...) compares the desired
trajectory (arrays on its own grid, t from 0) with the measurements (rig clock; the trajectory's
t = 0 is rig time t0): PGD from the tag displacement, PGA from the processed accelerometer, PGV from
the Kalman/RTS fusion (with its 1-sigma uncertainty; the paper's polynomial PGV alongside), and, for
records, the 5 %-damped pseudo-acceleration spectra of the achieved and commanded motion.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from drivers.base import AccelSample
from drivers.rigconfig import G
from shakebot_tui.perception.accel import lowpass, process_acceleration
from shakebot_tui.perception.fusion import kalman_velocity, paper_velocity
from shakebot_tui.perception.reader import Displacement
from shakebot_tui.perception.spectra import DEFAULT_PERIODS_S, response_spectrum


@dataclass(frozen=True)
class PeakComparison:
    desired: float
    achieved: float

    @property
    def error_pct(self) -> float:
        return 100.0 * (self.achieved - self.desired) / self.desired if self.desired else float("nan")


@dataclass(frozen=True)
class SpectraComparison:
    periods_s: np.ndarray = field(repr=False)
    desired_mps2: np.ndarray = field(repr=False)
    achieved_mps2: np.ndarray = field(repr=False)
    damping: float = 0.05

    @property
    def error_pct(self) -> np.ndarray:
        return 100.0 * (self.achieved_mps2 - self.desired_mps2) / self.desired_mps2

    @property
    def mean_abs_error_pct(self) -> float:
        return float(np.mean(np.abs(self.error_pct)))


@dataclass(frozen=True)
class AchievedReport:
    pga: PeakComparison           # m/s^2
    pgv: PeakComparison           # m/s
    pgd: PeakComparison           # m
    pgv_std_mps: float
    pgv_paper_mps: float          # the paper's 6th-order polynomial, for comparison
    latency_s: float
    n_camera: int
    n_accel: int
    spectra: SpectraComparison | None = None
    notes: tuple[str, ...] = ()

    def as_dict(self) -> dict:
        """Flat SI values (g only for pga_g) for trials.csv / TOML."""
        d = {
            "desired_pga_g": self.pga.desired / G, "achieved_pga_g": self.pga.achieved / G,
            "pga_error_pct": self.pga.error_pct,
            "desired_pgv_mps": self.pgv.desired, "achieved_pgv_mps": self.pgv.achieved,
            "pgv_error_pct": self.pgv.error_pct, "pgv_std_mps": self.pgv_std_mps,
            "pgv_paper_mps": self.pgv_paper_mps,
            "desired_pgd_m": self.pgd.desired, "achieved_pgd_m": self.pgd.achieved,
            "pgd_error_pct": self.pgd.error_pct,
            "camera_latency_s": self.latency_s, "n_camera": self.n_camera, "n_accel": self.n_accel,
            "notes": "; ".join(self.notes),
        }
        if self.spectra is not None:
            s = self.spectra
            d["spectra"] = {"damping": s.damping, "periods_s": s.periods_s.tolist(),
                            "desired_sa_g": (s.desired_mps2 / G).tolist(),
                            "achieved_sa_g": (s.achieved_mps2 / G).tolist(),
                            "mean_abs_error_pct": s.mean_abs_error_pct}
        return d


MAX_CAMERA_GAP_S = 0.05   # frames further apart than this during a motion cannot give its PGV/PGD
GAP_FRAMES = 4            # ... or than this many of the camera's own frame intervals (slow cameras)


def max_camera_gap_s(t_cam: np.ndarray, t0: float | None = None, t_end: float | None = None,
                     frame_interval_s: float | None = None) -> float:
    """The longest gap (s) a motion may have between frames: MAX_CAMERA_GAP_S, or GAP_FRAMES of
    the camera's median frame interval when it runs slower than 1 / (MAX_CAMERA_GAP_S / GAP_FRAMES).
    With the motion's [t0, t_end] (rig clock) the interval is the larger of the whole stream's and
    the motion's own (when it holds more than GAP_FRAMES frames): a reader short of CPU tracks every
    n-th frame (perception.budget), so a still baseline at 100 fps may precede a motion seen at 20.
    frame_interval_s: the longest interval the reader tracked frames at (s; n / camera fps), when
    it skipped frames: the rate may change in the middle of the motion."""
    t = np.sort(np.asarray(t_cam, float))
    t = t[np.isfinite(t)]
    dt = float(np.median(np.diff(t))) if t.size > 2 else 0.0
    if t0 is not None and t_end is not None:
        inside = t[(t >= t0) & (t <= t_end)]
        if inside.size > GAP_FRAMES:
            dt = max(dt, float(np.median(np.diff(inside))))
    if frame_interval_s is not None:
        dt = max(dt, float(frame_interval_s))
    return max(MAX_CAMERA_GAP_S, GAP_FRAMES * dt)


def camera_gap_s(t_cam: np.ndarray, t0: float, t_end: float) -> float:
    """The longest stretch (s) of the motion [t0, t_end] (rig clock) without a camera frame, the
    motion's ends counted as edges (no frame at all: the whole motion)."""
    t = np.sort(np.asarray(t_cam, float))
    inside = t[(t > t0) & (t < t_end)]
    edges = np.concatenate([[t0], inside, [t_end]])
    return float(np.max(np.diff(edges))) if edges.size > 1 else float(t_end - t0)


def _camera_pgd(t_cam: np.ndarray, x_cam: np.ndarray, t0: float, t_stop: float,
                notes: list[str]) -> float:
    """Peak |displacement| (m) the tags saw in [t0, t_stop] (s) from the still position before t0
    (or the first frame, noted)."""
    before = t_cam < t0
    x_ref = float(np.mean(x_cam[before][-5:])) if before.any() else float(x_cam[0])
    if not before.any():
        notes.append("no camera frame before the motion: PGD measured from the first frame")
    win = (t_cam >= t0) & (t_cam <= t_stop)
    return float(np.max(np.abs(x_cam[win] - x_ref))) if win.any() else float("nan")


def _bed_acceleration(t_acc: np.ndarray, acc: np.ndarray, t0: float, rotation: np.ndarray | None,
                      camera: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """Signed, unfiltered acceleration along the bed axis (m/s^2) with the still bias before t0
    removed: raw (n, 3) samples go through process_acceleration, (n,) ones are already signed."""
    if acc.ndim == 2:
        ba = process_acceleration(t_acc, acc, still_until=t0, rotation=rotation, camera=camera, cutoff_hz=0)
        result: np.ndarray = ba.a
        return result
    still = t_acc < t0
    if still.sum() < 3:
        raise ValueError("accelerometer: need still samples before the motion to remove the bias")
    return acc.reshape(-1) - acc.reshape(-1)[still].mean()


def _paper_pgv(t_cam: np.ndarray, x_cam: np.ndarray, t_acc: np.ndarray, a_bed: np.ndarray,
               window: tuple[float, float], order: int, notes: list[str]) -> float:
    """The paper's polynomial PGV (m/s), NaN (noted) when it cannot be fitted."""
    try:
        return paper_velocity(t_cam, x_cam, t_acc, a_bed, order=order, window=window).pgv
    except ValueError as exc:
        notes.append(f"paper polynomial not fitted: {exc}")
        return float("nan")


def _spectra(t: np.ndarray, a: np.ndarray, t0: float, t_acc: np.ndarray, a_lp: np.ndarray,
             periods_s: np.ndarray | None, damping: float) -> SpectraComparison:
    """Response spectra of the desired (t, a) and the achieved (low-passed, on the rig clock)
    accelerations at the given periods (s)."""
    dt = float(t[1] - t[0])
    T = DEFAULT_PERIODS_S if periods_s is None else np.asarray(periods_s, float)
    a_ach = np.interp(t0 + t, t_acc, a_lp)
    _, sd = response_spectrum(a, dt, T, damping)
    _, sa = response_spectrum(a_ach, dt, T, damping)
    return SpectraComparison(T, sd, sa, damping)


def achieved_report(t: np.ndarray, x: np.ndarray, v: np.ndarray, a: np.ndarray, *,
                    camera: tuple[np.ndarray, np.ndarray] | Sequence[Displacement],
                    accel: tuple[np.ndarray, np.ndarray] | Sequence[AccelSample],
                    t0: float = 0.0, kind: str = "pulse", rotation: np.ndarray | None = None,
                    latency_s: float | None = None, cam_noise_m: float = 5e-5, damping: float = 0.05,
                    periods_s: np.ndarray | None = None, spectra: bool | None = None,
                    poly_order: int = 6, settle_s: float = 0.3,
                    frame_interval_s: float | None = None) -> AchievedReport:
    """Compare the desired motion (t, x, v, a) with the camera and accelerometer measurements.

    camera: (t_cam, x_cam) bed positions from the tags (m, rig clock; any constant offset), or a
    list of perception.reader.Displacement.
    accel: (t_acc, acc) with acc (n, 3) raw sensor samples (gravity included) or (n,) signed along
    the bed axis, or a list of drivers.base.AccelSample. Both streams must include still samples
    before t0. frame_interval_s: the reader's tracked frame interval when it skipped frames (s;
    max_camera_gap_s).
    """
    t = np.asarray(t, float)
    x, v, a = (np.asarray(q, float) for q in (x, v, a))
    t_cam, x_cam = _camera_arrays(camera)
    t_acc, acc = _accel_arrays(accel)
    notes: list[str] = []
    if t_cam.size < 5:
        raise ValueError(f"camera: only {t_cam.size} displacements; the report needs the tag track of the trial")
    if t_acc.size < 8:
        raise ValueError(f"accelerometer: only {t_acc.size} samples; the report needs the trial's acceleration")
    t_end = t0 + float(t[-1])
    gap, allowed = camera_gap_s(t_cam, t0, t_end), max_camera_gap_s(t_cam, t0, t_end, frame_interval_s)
    if gap > allowed:
        raise ValueError(f"camera: no frame for {gap * 1000:.0f} ms of the motion (at most "
                         f"{allowed * 1000:.0f} ms): its PGV and PGD are not measured")
    pgd = _camera_pgd(t_cam, x_cam, t0, t_end + settle_s, notes)

    # The fusion gets the unfiltered signed acceleration (the Kalman smoother is the filter); PGA
    # and the spectra use the zero-phase low-passed one.
    a_bed = _bed_acceleration(t_acc, acc, t0, rotation, (t_cam, x_cam))
    rate = 1.0 / float(np.median(np.diff(t_acc)))
    a_lp = lowpass(a_bed, rate, min(25.0, 0.3 * rate))
    awin = (t_acc >= t0) & (t_acc <= t_end + settle_s)
    pga = float(np.max(np.abs(a_lp[awin]))) if awin.any() else float("nan")
    if rate < 4.0 * _dominant_hz(t, a):
        notes.append(f"accelerometer at {rate:.0f} Hz is too slow to catch the acceleration peak reliably")

    kf = kalman_velocity(t_cam, x_cam, t_acc, a_bed, latency_s=latency_s, cam_noise_m=cam_noise_m)
    kwin = (kf.t >= t0) & (kf.t <= t_end + settle_s)
    i_pk = int(np.argmax(np.abs(np.where(kwin, kf.v, 0.0))))
    assert kf.v_std is not None  # the Kalman smoother always gives its sigma
    pgv, pgv_std = float(abs(kf.v[i_pk])), float(kf.v_std[i_pk])
    pgv_paper = _paper_pgv(t_cam, x_cam, t_acc, a_bed, (t0, t_end), poly_order, notes)
    sc = None
    if spectra if spectra is not None else kind == "record":
        sc = _spectra(t, a, t0, t_acc, a_lp, periods_s, damping)
    return AchievedReport(
        pga=PeakComparison(float(np.max(np.abs(a))), pga),
        pgv=PeakComparison(float(np.max(np.abs(v))), pgv),
        pgd=PeakComparison(float(np.max(np.abs(x - x[0]))), pgd),
        pgv_std_mps=pgv_std, pgv_paper_mps=pgv_paper, latency_s=kf.latency_s,
        n_camera=int(t_cam.size), n_accel=int(t_acc.size), spectra=sc, notes=tuple(notes))


def _dominant_hz(t: np.ndarray, a: np.ndarray) -> float:
    """Frequency (Hz) of the largest spectral peak of the desired acceleration."""
    if a.size < 8:
        return 0.0
    dt = float(t[1] - t[0])
    spec = np.abs(np.fft.rfft(a - a.mean()))
    f = np.fft.rfftfreq(a.size, dt)
    return float(f[int(np.argmax(spec[1:])) + 1])


def _camera_arrays(camera) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(camera, tuple) and len(camera) == 2:
        return (np.asarray(camera[0], float).reshape(-1), np.asarray(camera[1], float).reshape(-1))
    items = list(camera)
    return np.array([d.t for d in items], float), np.array([d.x_m for d in items], float)


def _accel_arrays(accel) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(accel, tuple) and len(accel) == 2:
        return np.asarray(accel[0], float).reshape(-1), np.asarray(accel[1], float)
    items = list(accel)
    return (np.array([s.t for s in items], float),
            np.array([[s.ax, s.ay, s.az] for s in items], float).reshape(-1, 3))


def trial_report(traj, displacements, samples, *, t0: float, **kw) -> AchievedReport:
    """achieved_report for a motion.trajectory.Trajectory played from rig time t0, with the
    reader's Displacement list and the accelerometer's AccelSample list."""
    kind = kw.pop("kind", getattr(traj, "kind", "pulse"))
    return achieved_report(traj.t, traj.x, traj.v, traj.a, camera=list(displacements), accel=list(samples),
                           t0=t0, kind=kind, **kw)
