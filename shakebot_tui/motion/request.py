"""What to play: a ground motion request and the specimen on the bed (validated values, no I/O).

`MotionRequest` and `SpecimenInfo` are the engine's command values (re-exported by
shakebot_tui.engine.api) and the planner's input (shakebot_tui.motion.plan). Construction raises
ValueError naming the field and the allowed range.
"""

from __future__ import annotations

import math

from dataclasses import dataclass
from pathlib import Path

from drivers.validate import finite_number as finite_number  # the engine's commands check with it too


EXCITATION_KINDS = ("sine", "sweep", "noise")
MOTION_KINDS = ("pulse", "record", *EXCITATION_KINDS)
RECORD_UNITS = ("g", "m/s2", "cm/s2")  # aliases (m/s^2, gal, ...) accepted too

# Absurdity bounds (the rig's envelope check refuses much less; these catch typos and garbage).
MAX_PGA_G = 5.0
MAX_PGV_PGA_S = 5.0
MAX_SCALE = 100.0
MAX_TIME_SCALE = 1000.0
MAX_MASS_KG = 500.0
FREQ_RANGE_HZ = (0.1, 100.0)      # excitation frequencies
EXCITATION_S = (0.5, 120.0)       # excitation durations


@dataclass(frozen=True)
class MotionRequest:
    """One ground motion to play.

    kind "pulse": a single cosine pulse given `pga_g` (g, > 0) and `pgv_pga_s` (PGV/PGA, s, > 0).
    kind "record": an accelerogram file `record_path` (PEER .AT2, or one/two-column text/CSV with
    `units` in RECORD_UNITS and `dt` s for one-column files), amplitude `scale` (> 0) or `fit=True`
    (scale to the largest that fits the rig's envelope), and `time_scale` = the similitude factor
    lambda (time x sqrt(lambda), displacement x lambda) - 1.0 plays the record as is.
    kind "sine" / "sweep" / "noise" (the identification's excitations, for an operator to play):
    acceleration amplitude `pga_g` (g); a sine at `freq_hz` for `duration_s` (whole cycles, faded
    in and out over two); an exponential sweep from `freq_hz` to `freq_end_hz` over `duration_s`
    and band-limited noise between them (`seed` picks the realisation), both kept within the
    rig's velocity and travel at low frequency (motion.excitation).
    drive_path: an iterated drive (drive-NNNN.csv, motion.iteration.load_drive) to step as it was
    played instead of planning a new one (a replayed iteration).

    Construction raises ValueError naming the field and the allowed range for NaN, negative,
    absurd values, unknown kinds and contradictory fields.
    """

    kind: str
    pga_g: float | None = None
    pgv_pga_s: float | None = None
    record_path: str | None = None
    units: str | None = None
    dt: float | None = None
    scale: float = 1.0
    fit: bool = False
    time_scale: float = 1.0
    drive_path: str | None = None
    freq_hz: float | None = None
    freq_end_hz: float | None = None
    duration_s: float | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        if self.kind not in MOTION_KINDS:
            raise ValueError(f"motion kind must be one of {', '.join(MOTION_KINDS)}; got {self.kind!r}")
        if self.kind in EXCITATION_KINDS:
            self._check_excitation()
        elif any(v is not None for v in (self.freq_hz, self.freq_end_hz, self.duration_s)):
            raise ValueError(f"freq_hz / freq_end_hz / duration_s belong to sine, sweep and noise, not a {self.kind}")
        elif self.kind == "pulse":
            self._check_pulse()
        else:
            self._check_record()
        self._check_common()

    def _check_pulse(self) -> None:
        if self.pga_g is None or self.pgv_pga_s is None:
            raise ValueError("a pulse needs both pga_g (g) and pgv_pga_s (s)")
        object.__setattr__(self, "pga_g", finite_number("pga_g", self.pga_g, 0.0, MAX_PGA_G, lo_open=True, unit="g"))
        object.__setattr__(self, "pgv_pga_s",
                           finite_number("pgv_pga_s", self.pgv_pga_s, 0.0, MAX_PGV_PGA_S, lo_open=True, unit="s"))
        if self.record_path is not None:
            raise ValueError("a pulse takes no record_path (use kind='record')")
        if self.fit:
            raise ValueError("fit applies to records only; a pulse is given by pga_g and pgv_pga_s")

    def _check_record(self) -> None:
        if not isinstance(self.record_path, (str, Path)) or not str(self.record_path).strip():
            raise ValueError("a record needs record_path (an accelerogram file)")
        object.__setattr__(self, "record_path", str(self.record_path))
        if self.pga_g is not None or self.pgv_pga_s is not None:
            raise ValueError("a record takes no pga_g / pgv_pga_s (scale it with scale or fit)")
        if self.units is not None:
            from shakebot_tui.motion.records import normalise_units

            if not isinstance(self.units, str):
                raise ValueError(f"units must be one of {', '.join(RECORD_UNITS)}; got {self.units!r}")
            normalise_units(self.units)  # ValueError naming the allowed units
        if self.dt is not None:
            object.__setattr__(self, "dt", finite_number("dt", self.dt, 0.0, 1.0, lo_open=True, unit="s"))

    def _check_common(self) -> None:
        if not isinstance(self.fit, bool):
            raise ValueError(f"fit must be true or false; got {self.fit!r}")
        object.__setattr__(self, "scale", finite_number("scale", self.scale, 0.0, MAX_SCALE, lo_open=True))
        if self.fit and self.scale != 1.0:
            raise ValueError("give either scale or fit, not both")
        object.__setattr__(self, "time_scale",
                           finite_number("time_scale", self.time_scale, 0.0, MAX_TIME_SCALE, lo_open=True))
        if self.kind == "pulse" and self.time_scale != 1.0:
            raise ValueError("time_scale applies to records only")
        if self.drive_path is not None:
            if not isinstance(self.drive_path, (str, Path)) or not str(self.drive_path).strip():
                raise ValueError("drive_path must name a drive file (drive-NNNN.csv)")
            object.__setattr__(self, "drive_path", str(self.drive_path))

    def _check_excitation(self) -> None:
        k = self.kind
        if self.pga_g is None or self.freq_hz is None or self.duration_s is None:
            raise ValueError(f"a {k} needs pga_g (g), freq_hz (Hz) and duration_s (s)")
        object.__setattr__(self, "pga_g", finite_number("pga_g", self.pga_g, 0.0, MAX_PGA_G, lo_open=True, unit="g"))
        object.__setattr__(self, "freq_hz", finite_number("freq_hz", self.freq_hz, *FREQ_RANGE_HZ, unit="Hz"))
        object.__setattr__(self, "duration_s", finite_number("duration_s", self.duration_s, *EXCITATION_S, unit="s"))
        if k == "sine":
            if self.freq_end_hz is not None:
                raise ValueError("a sine has one frequency: freq_end_hz is for a sweep or noise")
        else:
            if self.freq_end_hz is None:
                raise ValueError(f"a {k} needs freq_end_hz (Hz), above freq_hz")
            object.__setattr__(self, "freq_end_hz", finite_number("freq_end_hz", self.freq_end_hz, self.freq_hz,
                                                                    FREQ_RANGE_HZ[1], lo_open=True, unit="Hz"))
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or not 0 <= self.seed < 2 ** 32:
            raise ValueError(f"seed must be a whole number in [0, 2^32); got {self.seed!r}")
        if (self.record_path is not None or self.pgv_pga_s is not None or self.fit or self.scale != 1.0
                or self.time_scale != 1.0):
            raise ValueError(f"a {k} is given by pga_g, freq_hz, freq_end_hz and duration_s only "
                             "(no record, pgv_pga_s, scale, fit or time_scale)")

    def describe(self) -> str:
        via = f" (drive {Path(self.drive_path).name})" if self.drive_path else ""
        if self.kind == "sine":
            return f"sine {self.freq_hz:g} Hz, {self.pga_g:g} g, {self.duration_s:g} s{via}"
        if self.kind in EXCITATION_KINDS:
            extra = f", seed {self.seed}" if self.kind == "noise" else ""
            return f"{self.kind} {self.freq_hz:g}-{self.freq_end_hz:g} Hz, {self.pga_g:g} g, {self.duration_s:g} s{extra}{via}"
        if self.kind == "pulse":
            return f"pulse PGA {self.pga_g:g} g, PGV/PGA {self.pgv_pga_s:g} s{via}"
        s = "fit" if self.fit else f"x{self.scale:g}"
        return f"record {Path(str(self.record_path)).name} {s}, time scale {self.time_scale:g}{via}"


def squat_block_problem(b: float | None, h: float | None, e: float | None) -> str | None:
    """Why a rocking block (b, h m) without a given restitution e cannot be simulated, or None:
    Housner's e = 1 - 1.5 sin^2(atan(b/h)) is negative for b/h > sqrt(2) (a squat block)."""
    if e is not None or not b or not h:
        return None
    housner = 1.0 - 1.5 * math.sin(math.atan2(b, h)) ** 2
    if housner >= 0.0:
        return None
    return (f"half_width_m / half_height_m = {b / h:.3g}: a block this squat has no Housner "
            f"restitution (1 - 1.5 sin^2 alpha = {housner:.3g} < 0; b/h must be <= 1.41), "
            f"give restitution in [0, 1]")


@dataclass(frozen=True)
class SpecimenInfo:
    """The specimen on the bed (a down-scaled rock). mass_kg counts in the envelope's force limit."""

    name: str = ""
    mass_kg: float = 0.0
    yaw_deg: float = 0.0
    half_width_m: float | None = None   # Housner b, m (for the rocking prediction / sim specimen)
    half_height_m: float | None = None  # Housner h, m
    restitution: float | None = None    # coefficient of restitution e in [0, 1]; None = Housner's

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise ValueError(f"specimen name must be text; got {self.name!r}")
        if any(c in self.name for c in "\n\r"):
            raise ValueError("specimen name must be one line")
        object.__setattr__(self, "mass_kg", finite_number("specimen mass_kg", self.mass_kg, 0.0, MAX_MASS_KG, unit="kg"))
        object.__setattr__(self, "yaw_deg", finite_number("specimen yaw_deg", self.yaw_deg, -360.0, 360.0, unit="deg"))
        for n in ("half_width_m", "half_height_m"):
            v = getattr(self, n)
            if v is not None:
                object.__setattr__(self, n, finite_number(f"specimen {n}", v, 0.0, 5.0, lo_open=True, unit="m"))
        if self.restitution is not None:
            object.__setattr__(self, "restitution", finite_number("specimen restitution", self.restitution, 0.0, 1.0))
        problem = squat_block_problem(self.half_width_m, self.half_height_m, self.restitution)
        if problem:
            raise ValueError(f"specimen {problem}")
