"""Camera on OpenCV VideoCapture: a V4L2/UVC device (index or /dev path) or a video file.

A reader thread grabs frames into a bounded deque (the oldest frame is dropped and counted when the
consumer falls behind). Frames are converted to grey and timestamped on the rig clock:
- devices: the driver's capture time stamp when it is usable (V4L2 stamps buffers on
  CLOCK_MONOTONIC, the clock of a real rig's MonotonicClock, read through CAP_PROP_POS_MSEC),
  else the clock time when grab() returned (later by the transfer, about one frame);
- files: the file's own timestamps (CAP_PROP_POS_MSEC) after the clock time the file was opened,
  played at that pace (`pace=True`) or as fast as the consumer reads (`pace=False`, no drops).
"""

from __future__ import annotations

import threading
import time
from collections import deque
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from drivers.base import Camera, Clock, DriverError, Frame, SensorHealth


def parse_source(source: str | int) -> tuple[str, int | str]:
    """('device', index) | ('device', '/dev/...') | ('file', path)."""
    if isinstance(source, int):
        return "device", source
    s = str(source).strip()
    if s.isdigit():
        return "device", int(s)
    if s.startswith("/dev/"):
        return "device", s
    return "file", s


def _open_quietly(kind: str, target: int | str) -> Any:
    """cv2.VideoCapture without OpenCV's own warnings (our DriverError says what to do)."""
    log = getattr(getattr(cv2, "utils", None), "logging", None)
    old = None
    if log is not None:
        try:
            old = log.getLogLevel()
            log.setLogLevel(log.LOG_LEVEL_ERROR)
        except Exception:  # noqa: BLE001 - logging control is optional
            old = None
    try:
        if kind == "device":
            api = getattr(cv2, "CAP_V4L2", cv2.CAP_ANY)
            return cv2.VideoCapture(target, api)
        return cv2.VideoCapture(target)
    finally:
        if log is not None and old is not None:
            log.setLogLevel(old)


class CvCamera(Camera):
    """drivers.base.Camera on cv2.VideoCapture."""

    def __init__(self, clock: Clock, source: str | int = "0", *, width: int | None = None,
                 height: int | None = None, fps: float | None = None, buffer_frames: int = 64,
                 pace: bool = True, capture: Any = None, start: bool = True, allow_stream: bool = False) -> None:
        self.clock = clock
        self.kind, self.target = parse_source(source)
        self.source = str(source)
        self.pace = pace
        if capture is None:
            if (self.kind == "file" and isinstance(self.target, str) and not Path(self.target).exists()
                    and not allow_stream):
                raise DriverError(f"camera: video file {self.target!r} not found "
                                  "(fix: set camera.source to a device index, a /dev/video path or a file)")
            if self.kind == "device" and isinstance(self.target, str) and not Path(self.target).exists():
                raise DriverError(f"camera: {self.target} does not exist (fix: plug the camera in; "
                                  "list devices with `v4l2-ctl --list-devices`)")
            capture = _open_quietly(self.kind, self.target)
        self.cap = capture
        if not self.cap.isOpened():
            self.cap.release()
            if self.kind == "device":
                raise DriverError(f"camera: cannot open video device {self.target!r} (fix: check the cable, "
                                  "that your user is in the video group, and camera.source in the rig TOML; "
                                  "`v4l2-ctl --list-devices` lists cameras)")
            raise DriverError(f"camera: OpenCV cannot decode video file {self.target!r}")
        if self.kind == "device":
            if width:
                self.cap.set(cv2.CAP_PROP_FRAME_WIDTH, float(width))
            if height:
                self.cap.set(cv2.CAP_PROP_FRAME_HEIGHT, float(height))
            if fps:
                self.cap.set(cv2.CAP_PROP_FPS, float(fps))
        self.width = int(self.cap.get(cv2.CAP_PROP_FRAME_WIDTH)) or int(width or 0)
        self.height = int(self.cap.get(cv2.CAP_PROP_FRAME_HEIGHT)) or int(height or 0)
        self.fps = float(self.cap.get(cv2.CAP_PROP_FPS) or 0.0) or float(fps or 0.0)
        self._frames: deque[Frame] = deque()
        self._maxlen = max(1, int(buffer_frames))
        self._lock = threading.Lock()
        self._space = threading.Condition(self._lock)
        self._recent: deque[float] = deque(maxlen=256)
        self._index = 0
        self.failed = 0
        self.dropped = 0
        self.ended = False
        self._stop = threading.Event()
        self._t_open = clock.now()
        self._thread: threading.Thread | None = None
        if start:
            self._thread = threading.Thread(target=self._run, name="cv-camera", daemon=True)
            self._thread.start()

    # -- reader thread
    MAX_DEVICE_AGE_S = 0.5  # a device stamp older than this (or in the future) is not trusted

    def _timestamp(self, last: float | None) -> float:
        if self.kind == "device":
            now = self.clock.now()
            if self.clock.realtime:
                t = float(self.cap.get(cv2.CAP_PROP_POS_MSEC) or 0.0) / 1000.0
                if 0.0 <= now - t < self.MAX_DEVICE_AGE_S and (last is None or t > last):
                    return t  # the driver's own stamp, on the same monotonic clock
            return now
        ms = float(self.cap.get(cv2.CAP_PROP_POS_MSEC))
        t = self._t_open + ms / 1000.0
        if last is not None and t <= last and self.fps > 0:  # backend without usable timestamps
            t = self._t_open + self._index / self.fps
        return t

    def grab_one(self) -> bool:
        """Grab, timestamp and buffer one frame; False when a file ends or a grab fails."""
        if not self.cap.grab():
            if self.kind == "file":
                self.ended = True
            else:
                self.failed += 1
            return False
        last = self._recent[-1] if self._recent else None
        t = self._timestamp(last)
        ok, img = self.cap.retrieve()
        if not ok or img is None:
            self.failed += 1
            return False
        if img.ndim == 3:
            img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        if self.kind == "file" and self.pace:
            self.clock.sleep_until(t)
        frame = Frame(t=t, index=self._index, image=np.ascontiguousarray(img))
        self._index += 1
        with self._lock:
            if self.kind == "file" and not self.pace:
                while len(self._frames) >= self._maxlen and not self._stop.is_set():
                    self._space.wait(0.05)
            if len(self._frames) >= self._maxlen:
                self._frames.popleft()
                self.dropped += 1
            self._frames.append(frame)
            self._recent.append(t)
        return True

    def _run(self) -> None:
        fails = 0
        while not self._stop.is_set():
            if self.grab_one():
                fails = 0
                continue
            if self.ended:
                return
            fails += 1
            time.sleep(min(0.5, 0.01 * fails))

    # -- Camera
    def read(self) -> list[Frame]:
        with self._lock:
            out = list(self._frames)
            self._frames.clear()
            self._space.notify_all()
        return out

    def measured_fps(self) -> float:
        with self._lock:
            ts = list(self._recent)
        if len(ts) < 2:
            return 0.0
        ts = ts[-min(len(ts), max(2, int(self.fps) or 30)):]
        return (len(ts) - 1) / (ts[-1] - ts[0]) if ts[-1] > ts[0] else 0.0

    def health(self) -> SensorHealth:
        rate = self.measured_fps()
        with self._lock:
            last = self._recent[-1] if self._recent else None
        now = self.clock.now()
        if self.ended:
            return SensorHealth(ok=False, rate_hz=rate, last_t=last, errors=self.failed,
                                dropped=self.dropped, message="end of video file")
        stale = last is None or now - last > max(1.0, 5.0 / self.fps if self.fps else 1.0)
        msg = "no frames" if last is None else ("frames stopped" if stale else "")
        return SensorHealth(ok=not stale, rate_hz=rate, last_t=last, errors=self.failed,
                            dropped=self.dropped, message=msg)

    def close(self) -> None:
        self._stop.set()
        with self._lock:
            self._space.notify_all()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        self.cap.release()
