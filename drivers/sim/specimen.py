"""The simulated specimen: a Housner rocking block standing on the simulated bed.

It feels the bed's true acceleration (the plant's, not the accelerometer's) since the last reset()
and answers 'toppled' or 'balanced' through drivers.physics.rocking (the same physics the analysis
uses for its rocking prediction).

Rig TOML (read only here):

    [sim.specimen]
    half_width_m = 0.02     # b, m (0, 1]
    half_height_m = 0.08    # h, m (0, 2]
    restitution = 0.91      # optional, [0, 1]; default Housner's 1 - 1.5 sin^2(atan(b/h))
"""

from __future__ import annotations

import math
import threading
from typing import Any, Callable, Mapping

import numpy as np

from drivers.base import Clock, Specimen
from drivers.physics.rocking import (
    BlockGeometry,
    RockingResult,
    block_geometry,
    housner_restitution,
    rocking_response,
)
from drivers.validate import ConfigError, Section

BedAcceleration = Callable[[float, float], "tuple[np.ndarray, np.ndarray]"]

DEFAULT_HALF_WIDTH_M = 0.02   # tan(alpha) = 0.25: uplifts at 0.25 g, topples inside the envelope
DEFAULT_HALF_HEIGHT_M = 0.08


def parse_specimen(sim: Mapping[str, Any], source: str = "rig TOML") -> BlockGeometry:
    """Validate `[sim.specimen]` of the sim table into a BlockGeometry (ConfigError on bad input)."""
    root = Section(source, sim if sim is not None else {}, "sim")
    sec = root.sub("specimen")
    b = sec.number("half_width_m", 0.0, 1.0, DEFAULT_HALF_WIDTH_M, lo_open=True, unit="m")
    h = sec.number("half_height_m", 0.0, 2.0, DEFAULT_HALF_HEIGHT_M, lo_open=True, unit="m")
    e = sec.raw("restitution", None)
    if e is not None:
        e = sec.number("restitution", 0.0, 1.0)
    sec.finish()
    if e is None and housner_restitution(math.atan2(b, h)) < 0:
        raise ConfigError(source, sec.key("half_width_m"), b,
                          f"b/h = {b / h:.3g}: a block this squat has no Housner restitution "
                          f"(1 - 1.5 sin^2 alpha < 0; b/h must be <= 1.41), give restitution in [0, 1]")
    return block_geometry(b, h, e)


class SimSpecimen(Specimen):
    """A rigid rocking block driven by bed_acceleration(t0, t1) -> (t s, a m/s^2)."""

    def __init__(self, clock: Clock, bed_acceleration: BedAcceleration,
                 sim: Mapping[str, Any] | None = None, *, source: str = "rig TOML") -> None:
        self._clock = clock
        self._bed_acceleration = bed_acceleration
        self._lock = threading.Lock()
        self._geometry = parse_specimen(sim or {}, source)
        self._t0 = clock.now()
        self.last_result: RockingResult | None = None

    # --- geometry -----------------------------------------------------------------------------
    @property
    def geometry(self) -> BlockGeometry:
        return self._geometry

    def set_geometry(self, half_width_m: float, half_height_m: float,
                     restitution: float | None = None) -> None:
        """Swap the block (m; restitution None = Housner's). Raises ValueError on bad numbers."""
        geo = block_geometry(half_width_m, half_height_m, restitution)
        with self._lock:
            self._geometry = geo
            self.last_result = None

    # --- Specimen interface ---------------------------------------------------------------------
    def reset(self) -> None:
        """Stand the block upright at rest; the response integrates from now."""
        with self._lock:
            self._t0 = self._clock.now()
            self.last_result = None

    def response(self) -> str:
        """'toppled' or 'balanced' for the bed motion between the last reset() and now."""
        with self._lock:
            t0, geo = self._t0, self._geometry
        t1 = self._clock.now()
        if t1 - t0 <= 0.0:
            return "balanced"
        t, a = self._bed_acceleration(t0, t1)
        t = np.asarray(t, dtype=float)
        a = np.asarray(a, dtype=float)
        if t.size < 2:
            return "balanced"
        if t.shape != a.shape:
            raise ValueError(f"bed_acceleration returned t{t.shape} and a{a.shape}: shapes differ")
        keep = np.concatenate([[True], np.diff(t) > 0])  # tolerate repeated sample times
        res = rocking_response(t[keep], a[keep], geo.half_width_m, geo.half_height_m,
                               geo.restitution, record=False)
        with self._lock:
            self.last_result = res
        return "toppled" if res.toppled else "balanced"

    def __repr__(self) -> str:
        g = self._geometry
        return (f"SimSpecimen(b={g.half_width_m} m, h={g.half_height_m} m, e={g.restitution:.3f}, "
                f"uplift {g.uplift_g:.3f} g, alpha {math.degrees(g.alpha):.2f} deg)")


__all__ = ["SimSpecimen", "parse_specimen", "ConfigError", "DEFAULT_HALF_WIDTH_M",
           "DEFAULT_HALF_HEIGHT_M"]
