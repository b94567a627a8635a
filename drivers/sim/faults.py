"""Fault injection for the simulated rig: from tests (world.faults.press_estop() ...) or scheduled
in the rig TOML's `[sim.faults]` table (estop_at_s = 3.0 ...)."""

from __future__ import annotations

from typing import Any

from drivers.base import INPUT_NAMES
from drivers.sim.links import FaultSink

_LIMITS = {"left": "left_limit", "left_limit": "left_limit", "right": "right_limit",
           "right_limit": "right_limit"}


class SimFaults:
    """Every fault the simulated rig can suffer. Methods act at the current clock time."""

    def __init__(self, world: FaultSink, camera_faults: Any = None) -> None:
        self._world = world
        self.camera = camera_faults          # drivers.sim.camera.CameraFaults (or None)
        self.forced_limits: set[str] = set()
        self.estop = False
        self.alarm = False
        self.accel_unplugged = False
        self.accel_garbage = False

    # ---------------------------------------------------------- inputs
    def trip_limit(self, name: str) -> None:
        """Force a limit switch on (a stuck or spuriously hit switch) until release_limit(name)."""
        key = _limit(name)
        self._world.set_fault(lambda: self.forced_limits.add(key))

    def release_limit(self, name: str) -> None:
        key = _limit(name)
        self._world.set_fault(lambda: self.forced_limits.discard(key))

    def press_estop(self) -> None:
        self._world.set_fault(lambda: setattr(self, "estop", True))

    def release_estop(self) -> None:
        self._world.set_fault(lambda: setattr(self, "estop", False))

    def set_alarm(self, active: bool) -> None:
        """Raise or clear the motor driver's alarm output (clearing = power-cycling the driver)."""
        self._world.set_fault(lambda: setattr(self, "alarm", bool(active)))

    # --------------------------------------------------- accelerometer
    def unplug_accelerometer(self) -> None:
        """The HWT905 stops sending anything."""
        self._world.set_fault(lambda: setattr(self, "accel_unplugged", True))

    def plug_accelerometer(self) -> None:
        self._world.set_fault(lambda: setattr(self, "accel_unplugged", False))

    def accelerometer_garbage(self, on: bool) -> None:
        """The HWT905 line carries random bytes instead of frames (wrong baud, noise)."""
        self._world.set_fault(lambda: setattr(self, "accel_garbage", bool(on)))

    # ---------------------------------------------------------- camera
    def camera_lost(self, lost: bool) -> None:
        cam = self._need_camera()
        self._world.set_fault(lambda: setattr(cam, "lost", bool(lost)))

    def camera_drop_rate(self, p: float) -> None:
        if not 0.0 <= float(p) <= 1.0:
            raise ValueError(f"camera drop rate = {p!r}: must be a probability in [0, 1]")
        cam = self._need_camera()
        self._world.set_fault(lambda: setattr(cam, "drop_rate", float(p)))

    def occlude_tag(self, tag_id: int | None) -> None:
        """Hide one tag from the camera (None: show them all again)."""
        cam = self._need_camera()

        def apply() -> None:
            cam.occluded.clear()
            if tag_id is not None:
                cam.occluded.add(int(tag_id))
        self._world.set_fault(apply)

    def _need_camera(self) -> Any:
        if self.camera is None:
            raise RuntimeError("this simulated rig has no camera ([camera] enabled = false)")
        return self.camera


def _limit(name: str) -> str:
    try:
        return _LIMITS[name]
    except KeyError:
        raise ValueError(f"limit switch {name!r}: must be one of left, right, left_limit, right_limit") from None


assert set(_LIMITS.values()) <= set(INPUT_NAMES)
