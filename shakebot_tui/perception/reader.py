"""PerceptionReader: a thread that reads camera frames, tracks the tags and hands timestamped bed
displacements to the engine through a thread-safe drain().

The first ``reference_frames`` frames in which tags are visible (the bed must be still) build the
reference pose; afterwards every frame with at least one known tag yields a Displacement.
``rereference()`` starts a new reference (call it with the bed still before each trial).
Times are on the rig clock: each frame's stamp put back on the camera's frame grid by
perception.stamps (host jitter averaged out, late USB-burst stamps rejected; ``regularise_stamps=
False`` keeps the raw stamps), minus the rig file's camera latency (``latency_s``). The stamp filter
is not reset by rereference(): the camera's frame grid does not change with the reference.

A CPU budget (perception.budget, ``budget``; None, the default: track every frame) keeps the
reader's own CPU load under a fraction of one core: it measures its CPU per frame with ``cpu_clock`` (thread CPU seconds,
time.thread_time: the reader's thread, or the worker's when the worker calls process()) and tracks
only every n-th frame when the tracker does not fit. A skipped frame still feeds the stamp filter
(the grid needs every frame) and is counted (stats.skipped); the tracked ones are stamped as
always, so the displacement stream is regular at camera_fps / n. stats.decimation,
stats.processed_fps and stats.budget_reason (one line, '' within budget) say what it does now;
worst_budget() the most degraded state since the last rereference(). While it skips frames the
tracker also retries a full-frame search for a missing tag n times less often (full_retry_s x n:
the same share of the tracked frames; a full-frame detection costs several ROI ones). The engine gives its reader
the default BudgetPolicy on a real-time clock only (a virtual clock has no deadline to miss: the
worker waits for the reader, and a test's outcome must not depend on the machine's speed).
"""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Callable

import numpy as np

from drivers.base import Camera, Frame
from shakebot_tui.perception.budget import BudgetMeter, BudgetPolicy, BudgetState
from shakebot_tui.perception.displacement import DisplacementEstimator
from shakebot_tui.perception.intrinsics import CameraIntrinsics
from shakebot_tui.perception.sharpness import Focus, focus_of
from shakebot_tui.perception.stamps import filter_for, regularised
from shakebot_tui.perception.tags import TagTracker


@dataclass(frozen=True)
class Displacement:
    """Bed position from the tags: x_m = x_ref_m + sigma * displacement since the reference, m."""

    t: float
    x_m: float
    n_tags: int


@dataclass
class ReaderStats:
    frames: int = 0
    measured: int = 0
    no_tags: int = 0
    errors: int = 0
    last_error: str = ""
    skipped: int = 0             # frames not tracked for the CPU budget (their stamps still filtered)
    decimation: int = 1          # tracking every n-th frame now
    processed_fps: float = 0.0   # the tracked frame rate, frames/s (0 until the first budget window)
    budget_reason: str = ""      # why frames are skipped ('' within budget)



class PerceptionReader:
    """Camera -> tags -> displacement, on its own thread (or synchronously via process())."""

    def __init__(self, camera: Camera, intrinsics: CameraIntrinsics, tag_size_m: float,
                 tag_ids: tuple[int, ...], *, sigma: float = 1.0, method: str = "plane",
                 reference_frames: int = 5, poll_s: float = 0.002, max_buffer: int = 200_000,
                 x_ref_m: float = 0.0, latency_s: float = 0.0, rolling_shutter_s: float = 0.0,
                 regularise_stamps: bool = True, budget: BudgetPolicy | None = None,
                 cpu_clock: Callable[[], float] = time.thread_time) -> None:
        if reference_frames < 1:
            raise ValueError(f"reference_frames = {reference_frames}: must be at least 1")
        self.camera = camera
        self.tracker = TagTracker(tag_ids, intrinsics=intrinsics)
        self.estimator = DisplacementEstimator(intrinsics, tag_size_m, sigma=sigma, method=method,
                                               rolling_shutter_s=rolling_shutter_s)
        self.reference_frames = int(reference_frames)
        self.latency_s = float(latency_s)   # displacements are stamped at the instant seen: stamp - latency
        self.poll_s = float(poll_s)
        self.stamps = filter_for(getattr(camera, "fps", None), enabled=regularise_stamps)   # None: raw stamps
        self.stats = ReaderStats()
        self.budget = BudgetMeter(budget) if budget is not None else None
        self.cpu_clock = cpu_clock   # CPU s of the calling thread (tests script it)
        self._full_retry_s = self.tracker.full_retry_s
        self._x_ref = float(x_ref_m)
        self._ref: list[dict] = []
        self._lock = threading.Lock()
        self._out: deque[Displacement] = deque(maxlen=max_buffer)
        self._latest: Displacement | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._focus: Focus | None = None
        self._focus_src: tuple[np.ndarray, dict] | None = None   # the last reference's image and tags

    @property
    def focus(self) -> Focus | None:
        """The edge blur at the last reference (sharpness.focus_of; None before one, or when no
        edge was fitted). Measured when first asked, after the motion: it is off the live path
        (~40 ms of CPU here, ~0.2 s on a Pi 4, once per reference)."""
        with self._lock:
            src, self._focus_src = self._focus_src, None
        if src is not None:
            self._focus = focus_of(*src)
        return self._focus

    @classmethod
    def for_rig(cls, rig, *, sigma: float = 1.0, intrinsics: CameraIntrinsics | None = None,
                **kw) -> "PerceptionReader":
        """A reader on rig.camera with the rig's tag ids, nominal tag size, camera latency
        (camera.latency_s) and read-out time (camera.rolling_shutter_s); intrinsics default to the
        nominal guess (pass the calibrated ones, e.g.
        IntrinsicsFit.to_camera_intrinsics())."""
        if rig.camera is None:
            raise ValueError("the rig has no camera (camera.enabled = false): perception needs one")
        cam = rig.config.camera
        intr = intrinsics or CameraIntrinsics.nominal(cam.width, cam.height)
        kw.setdefault("latency_s", cam.latency_s)
        kw.setdefault("rolling_shutter_s", cam.rolling_shutter_s)
        return cls(rig.camera, intr, cam.tag_size_m, cam.tag_ids, sigma=sigma, **kw)

    # -- control
    def start(self) -> None:
        if self._thread is not None and self._thread.is_alive():
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="perception-reader", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def rereference(self, x_ref_m: float | None = None) -> None:
        """Build a new reference from the next frames (the bed must be still); x_ref_m is its position."""
        with self._lock:
            self._ref = []
            self.estimator.model = None
            if x_ref_m is not None:
                self._x_ref = float(x_ref_m)
        if self.budget is not None:
            self.budget.reset_worst()

    def budget_state(self) -> BudgetState | None:
        """The CPU budget's current decision (None: no budget, every frame tracked)."""
        return self.budget.state if self.budget is not None else None

    def worst_budget(self) -> BudgetState | None:
        """The most degraded budget state since the last rereference() (None: no budget)."""
        return self.budget.worst if self.budget is not None else None

    @property
    def referenced(self) -> bool:
        return self.estimator.ready

    # -- output
    def drain(self) -> list[Displacement]:
        """Every displacement since the last drain, oldest first."""
        with self._lock:
            out = list(self._out)
            self._out.clear()
        return out

    def latest(self) -> Displacement | None:
        with self._lock:
            return self._latest

    # -- work
    def process(self, frames: list[Frame]) -> list[Displacement]:
        """Track and measure frames synchronously (the thread calls this); returns the new ones."""
        new: list[Displacement] = []
        cpu, meter = self.cpu_clock, self.budget
        for f in frames:
            self.stats.frames += 1
            c0 = cpu()
            t = regularised(self.stamps, f.t, f.index)    # every frame feeds the grid, tags or not
            if meter is not None and not meter.take():
                self.stats.skipped += 1
                meter.add(t, cpu() - c0, None)
                continue
            c1 = cpu()
            d = self._track(f, t)
            if meter is not None:
                meter.add(t, c1 - c0, cpu() - c1)
            if d is not None:
                new.append(d)
        if new:
            self.stats.measured += len(new)
            with self._lock:
                self._out.extend(new)
                self._latest = new[-1]
        if meter is not None:
            st = meter.state
            self.stats.decimation, self.stats.budget_reason = st.decimation, st.reason
            self.stats.processed_fps = st.processed_fps
            self.tracker.full_retry_s = self._full_retry_s * st.decimation   # ROI searches first
        return new

    def _track(self, f: Frame, t: float) -> Displacement | None:
        """One frame at its regularised stamp t (s): the tags -> the reference or a displacement."""
        tags = self.tracker.detect(f.image, t)   # regularised t: its motion prediction needs true intervals
        if not tags:
            self.stats.no_tags += 1
            return None
        with self._lock:
            if not self.estimator.ready:
                self._ref.append(tags)
                if len(self._ref) >= self.reference_frames:
                    self.estimator.set_reference(self._ref)
                    self._ref = []
                    self._focus_src = (f.image.copy(), tags)   # measured when asked (focus)
                return None
            x_ref = self._x_ref
            m = self.estimator.measure(tags, t)
        if m is None:
            self.stats.no_tags += 1
            return None
        return Displacement(t=t - self.latency_s, x_m=x_ref + m[0], n_tags=m[1])

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                frames = self.camera.read()
                if frames:
                    self.process(frames)
                    continue
            except Exception as exc:  # noqa: BLE001 - keep reading; the engine sees the count
                self.stats.errors += 1
                self.stats.last_error = f"{type(exc).__name__}: {exc}"
            time.sleep(self.poll_s)
