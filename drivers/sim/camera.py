"""Simulated top-down camera: renders the bed with its tag36h11 markers (drivers.sim.bed_scene)
through a true pinhole model with lens distortion, blur, noise, frame rate and latency (the hidden
truths live in the rig TOML; drivers.sim.camera_model parses them and lists the keys), optionally
with lighting drift and MJPEG artefacts (drivers.sim.image_effects) and the bed's small
out-of-plane motion (drivers.sim.bed_pose).

Calibration-board photos for the intrinsics calibration are in drivers.sim.boards.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import cv2
import numpy as np

from drivers.base import Camera, Clock, Frame, SensorHealth
from drivers.rigconfig import CameraConfig
from drivers.sim.bed_pose import ACCEL_STEP_S, bed_pose, out_of_plane_truth
from drivers.sim.bed_scene import BedScene
from drivers.sim.camera_model import camera_render, camera_truth, sim_seed
from drivers.sim.image_effects import apply_light, jpeg_roundtrip, light_gain, light_ramp, motion_smear


ROW_SAMPLES = 33   # read-out instants sampled down the image (rows between them interpolated)


@dataclass
class CameraFaults:
    """Injected camera faults (mutable: the sim world flips them while a trial runs)."""

    lost: bool = False
    drop_rate: float = 0.0
    occluded: set[int] = field(default_factory=set)


def _pose(p: np.ndarray) -> tuple[float, float, float]:
    return float(p[0]), float(p[1]), float(p[2])


class SimCamera(Camera):
    """drivers.base.Camera rendering the simulated bed.

    bed_position(t_array) -> bed x (m, bed coordinate) at the given clock times.  Frame k's true
    instant is t_k = phase_s + k/fps; it shows the bed at t_k - latency_s and carries index k. It is
    stamped t_k (plus the stamp jitter, if set), available once clock.now() >= t_k; with USB bursts
    of N frames it arrives, and is stamped, with its burst's last frame (k rounded up to N*m + N-1).
    """

    def __init__(self, clock: Clock, bed_position: Callable[[np.ndarray], np.ndarray],
                 camera_cfg: CameraConfig, sim: Mapping[str, Any] | None = None,
                 faults: CameraFaults | None = None, *, source: str = "<rig>") -> None:
        self.clock = clock
        self.bed_position = bed_position
        self.cfg = camera_cfg
        self.width, self.height, self.fps = camera_cfg.width, camera_cfg.height, float(camera_cfg.fps)
        self.faults = faults if faults is not None else CameraFaults()
        self.truth = camera_truth(camera_cfg, sim, source)
        self.render_cfg = camera_render(sim, source)
        self.out_of_plane = out_of_plane_truth(sim, source)
        r = self.render_cfg
        self._ramp = light_ramp(self.width, self.height, r.light_gradient) if r.light_gradient > 0 else None
        self.scene = BedScene(self.truth, self.render_cfg, camera_cfg.tag_ids)
        self._px_per_m = _image_px_per_m(self.truth)
        self._rng = np.random.default_rng(sim_seed(sim) + 7919)
        self._lock = threading.Lock()
        self._next_k = max(0, math.ceil((clock.now() - self.render_cfg.phase_s) * self.fps - 1e-9))
        self._dropped = 0
        self._last_t: float | None = None
        self._closed = False
        self._noise: list[np.ndarray] = []
        if self.render_cfg.noise_std > 0:
            pad = 64
            for _ in range(2):
                z = self._rng.normal(0.0, self.render_cfg.noise_std, (self.height + pad, self.width + pad))
                self._noise.append(np.round(z).astype(np.int16))

    def _noise_pick(self) -> tuple[int, int, int] | None:
        """Which noise bank and offset the next frame gets (drawn under the lock: deterministic)."""
        if not self._noise:
            return None
        bank = int(self._rng.integers(len(self._noise)))
        dy, dx = (int(v) for v in self._rng.integers(0, 64, 2))
        return bank, dy, dx

    def _finish(self, img: np.ndarray, pick: tuple[int, int, int] | None, t: float,
                box: tuple[int, int, int, int] | None = None) -> np.ndarray:
        """The sensor and the link after the optics: lighting at the frame's instant t (s) over the
        bed's box (y0, y1, x0, x1; the plain background outside it is never measured), sensor
        noise, the MJPEG encoder."""
        r = self.render_cfg
        if r.gain_drift > 0 or self._ramp is not None:
            gain = light_gain(t, r.gain_drift, r.gain_period_s)
            if box is None:
                img = apply_light(img, gain, self._ramp)
            else:
                y0, y1, x0, x1 = box
                img[y0:y1, x0:x1] = apply_light(img[y0:y1, x0:x1], gain,
                                                None if self._ramp is None else self._ramp[y0:y1, x0:x1])
        if pick is not None:
            bank, dy, dx = pick
            img = cv2.add(img, self._noise[bank][dy:dy + self.height, dx:dx + self.width], dtype=cv2.CV_8U)
        return jpeg_roundtrip(img, r.jpeg_quality) if r.jpeg_quality > 0 else img

    def read(self) -> list[Frame]:
        """Frames due since the last call. Which frames (and their noise) is decided under the lock;
        the rendering happens outside it, so health() never waits for a batch being rendered."""
        with self._lock:
            if self._closed:
                return []
            now = self.clock.now()
            burst = self.render_cfg.usb_burst_frames
            k_last = math.floor((now - self.render_cfg.phase_s) * self.fps + 1e-9)
            k_last = (k_last + 1) // burst * burst - 1   # the last frame of the last burst that arrived
            if k_last < self._next_k:
                return []
            ks = np.arange(self._next_k, k_last + 1)
            self._next_k = k_last + 1
            if self.faults.lost:
                return []
            if self.faults.drop_rate > 0:
                keep = self._rng.random(ks.size) >= self.faults.drop_rate
                self._dropped += int(ks.size - keep.sum())
                ks = ks[keep]
            if ks.size > self.render_cfg.max_queue:
                # More are due than the queue keeps: the reader came late, or (in real time) this
                # simulator's own rendering fell behind. Keep an evenly spaced max_queue of them, so
                # the stream thins (which the tracker's budget and the gap check both understand)
                # instead of a hole a real camera, which renders nothing, would not have.
                self._dropped += int(ks.size - self.render_cfg.max_queue)
                ks = ks[np.unique(np.linspace(0, ks.size - 1, self.render_cfg.max_queue).round().astype(int))]
            if ks.size == 0:
                return []
            ts = self.render_cfg.phase_s + ks / self.fps
            picks = [self._noise_pick() for _ in ks]
            stamps = self._stamps(ks)
            occl = frozenset(self.faults.occluded)
            self._last_t = float(stamps[-1])
        xs = self._positions(ts - self.truth.latency_s)
        poses = self._poses(ts - self.truth.latency_s)
        smears = self._smears(ts - self.truth.latency_s)
        frames = []
        for i, (k, t, pick) in enumerate(zip(ks, stamps, picks)):
            imgs = [self._render_at(xs[i, j], occl, None if poses is None else _pose(poses[i, j]))
                    for j in range(xs.shape[1])]
            if len(imgs) == 1:
                img = imgs[0]
            else:
                img = ((np.sum([m.astype(np.uint16) for m in imgs], axis=0) + len(imgs) // 2) // len(imgs)).astype(np.uint8)
            pad = 4 + (int(math.ceil(smears[i])) if smears is not None else 0)
            box = self.scene.bed_box(float(np.mean(xs[i])), pad=pad) if len(imgs) == 1 and poses is None else None
            if smears is not None:
                if box is None:
                    img = motion_smear(img, float(smears[i]))
                else:     # only the bed's box: the background around it is flat
                    y0, y1, x0, x1 = box
                    img[y0:y1, x0:x1] = motion_smear(img[y0:y1, x0:x1], float(smears[i]))
            frames.append(Frame(t=float(t), index=int(k), image=self._finish(img, pick, float(ts[i]), box)))
        return frames

    def _stamps(self, ks: np.ndarray) -> np.ndarray:
        """Host stamps of frames ks (sorted; whole bursts): the arrival of each frame's burst (its last
        frame's true instant) plus that arrival's jitter (drawn per frame, the burst's last one used)."""
        burst = self.render_cfg.usb_burst_frames
        jit = self.render_cfg.timestamp_jitter_s
        j = np.clip(self._rng.normal(0.0, jit, ks.size), -3 * jit, 3 * jit) if jit > 0 else np.zeros(ks.size)
        if burst == 1:
            return self.render_cfg.phase_s + ks / self.fps + j
        group = ks // burst
        j = j[np.searchsorted(group, group, side="right") - 1]
        return self.render_cfg.phase_s + (group * burst + burst - 1) / self.fps + j

    def _positions(self, seen: np.ndarray) -> np.ndarray:
        """Bed offsets from the centre (m), shape (frames, exposure slices, read-out samples): the
        exposure's three slice mid-points (motion blur) and the rows' read-out instants (rolling
        shutter), around each frame's seen instant."""
        ro = self.render_cfg.rolling_shutter_s
        subs = self._slices()
        rows = np.linspace(-ro / 2, ro / 2, ROW_SAMPLES) if ro > 0 else np.zeros(1)
        times = seen[:, None, None] + subs[None, :, None] + rows[None, None, :]
        x = np.asarray(self.bed_position(times.ravel()), dtype=float).reshape(times.shape)
        return x - self.truth.centre_position_m

    def _slices(self) -> np.ndarray:
        """Offsets (s) of the exposure slices' mid-points from the seen instant."""
        exp = self.render_cfg.exposure_s
        return np.array([-exp / 3, 0.0, exp / 3]) if exp > 0 and self.render_cfg.exposure_slices == 3 else np.zeros(1)

    def _smears(self, seen: np.ndarray) -> np.ndarray | None:
        """Per frame, the bed's travel over the exposure in image pixels along the rows (None: no
        smear, i.e. no exposure or the three-render blur)."""
        exp = self.render_cfg.exposure_s
        if exp <= 0 or self.render_cfg.exposure_slices != 1:
            return None
        ends = np.concatenate([seen - exp / 2, seen + exp / 2])
        x = np.asarray(self.bed_position(ends), dtype=float).reshape(2, -1)
        return np.abs(x[1] - x[0]) * self._px_per_m

    def _poses(self, seen: np.ndarray) -> np.ndarray | None:
        """The bed's out-of-plane pose (heave m, pitch rad, roll rad), shape (frames, slices, 3), at
        each exposure slice's mid-point (None when the bed stays in its plane: the fast path)."""
        oop = self.out_of_plane
        if not oop.enabled:
            return None
        times = seen[:, None] + self._slices()[None, :]
        h = ACCEL_STEP_S
        # backward difference (the sim never asks the plant about times after its clock)
        around = np.stack([times, times - h, times - 2 * h]) if oop.needs_acceleration else times[None]
        x = np.asarray(self.bed_position(around.ravel()), dtype=float).reshape(around.shape)
        acc = (x[0] - 2 * x[1] + x[2]) / h ** 2 if oop.needs_acceleration else None
        return np.stack(bed_pose(oop, x[0] - self.truth.centre_position_m, acc), axis=-1)

    def _render_at(self, x: np.ndarray, occl: frozenset, pose: tuple[float, float, float] | None = None) -> np.ndarray:
        """One exposure slice: a global shutter's single offset, or the read-out's per-row offsets
        (pose: the slice's out-of-plane pose, None = in the plane)."""
        rows = None if x.size == 1 else np.interp(np.arange(self.height), np.linspace(0, self.height - 1, x.size), x)
        mid = float(x[0]) if x.size == 1 else float(x[x.size // 2])
        if pose is not None:
            return self.scene.render(mid, occl, rows_m=rows, pose=pose)
        return self.scene.render(mid, occl) if rows is None else self.scene.render(mid, occl, rows_m=rows)

    def health(self) -> SensorHealth:
        with self._lock:
            if self.faults.lost or self._closed:
                return SensorHealth(ok=False, rate_hz=0.0, last_t=self._last_t, dropped=self._dropped,
                                    message="camera lost: no frames arriving (check the cable / device)")
            rate = self.fps * (1.0 - self.faults.drop_rate)
            msg = f"dropping {self.faults.drop_rate:.0%} of frames" if self.faults.drop_rate > 0 else ""
            if self.faults.occluded:
                msg = (msg + "; " if msg else "") + f"tags occluded: {sorted(self.faults.occluded)}"
            return SensorHealth(ok=True, rate_hz=rate, last_t=self._last_t, dropped=self._dropped, message=msg)

    def close(self) -> None:
        with self._lock:
            self._closed = True


def _image_px_per_m(truth) -> float:
    """Image pixels per metre of bed travel along its axis, at the bed's centre."""
    obj = np.array([[-5e-4, 0.0, 0.0], [5e-4, 0.0, 0.0]])
    p, _ = cv2.projectPoints(obj, cv2.Rodrigues(truth.R)[0], truth.t, truth.K, truth.dist)
    return float(np.linalg.norm(p[1, 0] - p[0, 0])) / 1e-3
