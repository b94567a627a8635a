"""The `[dynamics]` table of a calibration record: the identified plant model (motion.dynamics.
PlantModel) with its fit quality, validated on load like every other table."""

from __future__ import annotations

import math
from typing import Any

from drivers.validate import ConfigError, Section
from shakebot_tui.calibration.errors import CalibrationError
from shakebot_tui.motion.dynamics import PlantModel

RESONANCE_RANGE_HZ = (5.0, 150.0)
DAMPING_RANGE = (0.005, 2.0)
LAG_RANGE_S = (0.0, 0.05)
DELAY_RANGE_S = (-0.02, 0.05)
GAIN_RANGE = (0.2, 5.0)
BACKLASH_RANGE_M = (0.0, 0.005)


def check_dynamics(m: PlantModel) -> None:
    """CalibrationError when an identified model is implausible."""
    for name, v, (lo, hi) in (("natural_freq_hz", m.natural_freq_hz, RESONANCE_RANGE_HZ),
                              ("damping_ratio", m.damping_ratio, DAMPING_RANGE),
                              ("lag_s", m.lag_s, LAG_RANGE_S), ("delay_s", m.delay_s, DELAY_RANGE_S),
                              ("gain", m.gain, GAIN_RANGE), ("backlash_m", m.backlash_m, BACKLASH_RANGE_M)):
        if not (math.isfinite(v) and lo <= v <= hi):
            raise CalibrationError(f"dynamics.{name} = {v!r} is implausible (allowed {lo:g}..{hi:g})")


def dynamics_to_toml(m: PlantModel) -> dict[str, Any]:
    return m.to_toml_dict()


def _optional(s: Section, name: str, lo: float, hi: float) -> float:
    return s.number(name, lo, hi) if name in s.data else math.nan


def load_dynamics(s: Section) -> PlantModel:
    """Parse and validate a record's [dynamics] table."""
    band = s.raw("band_hz", [2.0, 80.0])
    if not (isinstance(band, list) and len(band) == 2 and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in band)
            and 0 <= band[0] < band[1]):
        raise ConfigError(s.source, s.key("band_hz"), band, "must be [low, high] Hz with 0 <= low < high")
    extra = s.raw("extra", {})
    if not isinstance(extra, dict):
        raise ConfigError(s.source, s.key("extra"), extra, "must be a table")
    m = PlantModel(
        natural_freq_hz=s.number("natural_freq_hz", *RESONANCE_RANGE_HZ, unit="Hz"),
        damping_ratio=s.number("damping_ratio", *DAMPING_RANGE),
        lag_s=s.number("lag_s", *LAG_RANGE_S, unit="s"),
        delay_s=s.number("delay_s", *DELAY_RANGE_S, 0.0, unit="s"),
        gain=s.number("gain", *GAIN_RANGE, 1.0),
        backlash_m=s.number("backlash_m", *BACKLASH_RANGE_M, 0.0, unit="m"),
        band_hz=(float(band[0]), float(band[1])),
        coherence=_optional(s, "coherence", 0.0, 1.0),
        coherence_min=_optional(s, "coherence_min", 0.0, 1.0),
        residual=_optional(s, "residual", 0.0, 10.0),
        samples=s.integer("samples", 0, 10_000_000, 0),
        method=s.string("method", ""),
        extra=dict(extra))
    s.finish()
    return m
