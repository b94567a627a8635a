"""The bed's small out-of-plane motion, a hidden truth of the simulated rig: the carriage does not
slide in a perfect plane. Two couplings, both off by default:

* a rail that is not straight: along the travel the bed heaves (moves along the plane normal,
  away from the camera positive) and pitches/rolls with the rail's profile, a sine of the bed's
  position with wavelength ``wavelength_m``;
* a carriage that rocks on its bearings: pitch and roll proportional to the bed's acceleration.

``[sim.truth.out_of_plane]`` keys (all optional, defaults 0 = a perfect plane):
    heave_m              rail straightness: heave = heave_m sin(2 pi x / wavelength_m), m
    pitch_deg            rail pitch (about the across axis): pitch_deg cos(2 pi x / wavelength_m), deg
    roll_deg             rail twist (about the bed axis): roll_deg sin(2 pi x / wavelength_m + 1), deg
    wavelength_m         the rail profile's wavelength along the travel, m (default 0.3)
    pitch_per_g_deg      carriage rocking: pitch per g of bed acceleration, deg/g
    roll_per_g_deg       carriage rocking: roll per g of bed acceleration, deg/g
x is the bed's offset from its centre position (m); the acceleration is the bed position's backward
second difference over 2 x 4 ms (the carriage rocks ~4 ms after the acceleration), clipped at 5 g. The pose rotates the bed about its centre on
the tag plane, so the true displacement along the axis stays the plant's bed position.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from drivers.validate import Section

G = 9.80665
ACCEL_STEP_S = 0.004    # difference step for the bed acceleration, s (smooths the step quantisation)
ACCEL_CLIP = 5.0 * G    # a test bed that jumps between positions is not a carriage: rocking saturates here


@dataclass(frozen=True)
class OutOfPlane:
    """The hidden out-of-plane truths (SI; angles in radians, couplings in rad per m/s^2)."""

    heave_m: float = 0.0
    pitch: float = 0.0
    roll: float = 0.0
    wavelength_m: float = 0.3
    pitch_per_acc: float = 0.0
    roll_per_acc: float = 0.0

    @property
    def enabled(self) -> bool:
        return any(v != 0.0 for v in (self.heave_m, self.pitch, self.roll, self.pitch_per_acc, self.roll_per_acc))

    @property
    def needs_acceleration(self) -> bool:
        return self.pitch_per_acc != 0.0 or self.roll_per_acc != 0.0


def out_of_plane_truth(sim: Mapping[str, Any] | None, source: str = "<rig>") -> OutOfPlane:
    """Parse and validate ``[sim.truth.out_of_plane]``."""
    truth = (sim or {}).get("truth") or {}
    s = Section(source, truth.get("out_of_plane") or {}, "sim.truth.out_of_plane")
    per_g = math.radians(1.0) / G
    r = OutOfPlane(
        heave_m=s.number("heave_m", -0.005, 0.005, 0.0, unit="m"),
        pitch=math.radians(s.number("pitch_deg", -2.0, 2.0, 0.0, unit="deg")),
        roll=math.radians(s.number("roll_deg", -2.0, 2.0, 0.0, unit="deg")),
        wavelength_m=s.number("wavelength_m", 0.01, 100.0, 0.3, unit="m"),
        pitch_per_acc=s.number("pitch_per_g_deg", -2.0, 2.0, 0.0, unit="deg/g") * per_g,
        roll_per_acc=s.number("roll_per_g_deg", -2.0, 2.0, 0.0, unit="deg/g") * per_g,
    )
    s.finish()
    return r


def bed_pose(truth: OutOfPlane, x_m: np.ndarray, acc_m_s2: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(heave m, pitch rad, roll rad) of the bed at offsets x_m (m) and accelerations acc_m_s2 (m/s^2)."""
    x = np.asarray(x_m, float)
    ph = 2.0 * np.pi * x / truth.wavelength_m
    heave = truth.heave_m * np.sin(ph)
    pitch = truth.pitch * np.cos(ph)
    roll = truth.roll * np.sin(ph + 1.0)
    if acc_m_s2 is not None:
        a = np.clip(np.asarray(acc_m_s2, float), -ACCEL_CLIP, ACCEL_CLIP)
        pitch = pitch + truth.pitch_per_acc * a
        roll = roll + truth.roll_per_acc * a
    return heave, pitch, roll
