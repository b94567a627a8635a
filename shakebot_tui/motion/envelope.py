"""The envelope check: can this rig play this trajectory from this start position?

Limits (all from drivers.rigconfig.Mechanics):
- travel: start + x(t) within [margin, travel_between_switches - margin] (bed coordinate, m);
- peak velocity <= max_velocity_mps;
- peak acceleration <= max_acceleration_for(specimen mass) = tau/(r (m_c + m_s))/margin, capped
  by the design maximum. For a compensated drive (`bed` given: the motion the bed then makes) the
  bed's peak is judged against that, and the drive's against the motor alone
  (torque_acceleration_for): the drive runs ahead of the belt's resonance, and near a pulse's
  end jumps it needs 1.3-1.6x the bed's peak, which the motor gives and the bed never sees;
- peak step rate |v|/step_m <= 1/min_step_interval_s;
- resolution: a peak displacement of at least MIN_PEAK_STEPS steps (a motion of fewer has no
  shape the steps can make; it is the only limit that binds from below);
- specimen mass <= max_specimen_mass_kg.
These are what the rig physically cannot do. How well it does the rest is predicted, not refused
(motion.achievable). Peaks scale linearly with amplitude, so the largest passing scale (and the
smallest, for the resolution) is found in closed form.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from drivers.rigconfig import Mechanics
from shakebot_tui.motion.trajectory import Trajectory

MIN_PEAK_STEPS = 2.0   # steps of peak displacement below which a motion is refused (resolution)


@dataclass(frozen=True)
class Violation:
    """One exceeded limit: `value` and `allowed` in the unit named in `message`."""

    limit: str  # travel_left | travel_right | velocity | acceleration | drive_acceleration | step_rate
    #             | resolution | specimen_mass
    value: float
    allowed: float
    message: str

    def as_dict(self) -> dict[str, float | str]:
        return {"limit": self.limit, "value": self.value, "allowed": self.allowed, "message": self.message}


@dataclass(frozen=True)
class EnvelopeResult:
    ok: bool
    violations: list[Violation] = field(default_factory=list)
    max_scale: float = 0.0  # largest amplitude scale of this trajectory that passes from start_m
    start_m: float = 0.0
    limits: dict[str, float] = field(default_factory=dict)  # scale_limits: largest scale per limit
    min_scale: float = 0.0  # smallest amplitude scale the resolution allows

    def as_dict(self) -> dict[str, object]:
        return {"ok": self.ok, "violations": [v.as_dict() for v in self.violations],
                "max_scale": self.max_scale}

    def summary(self) -> str:
        if self.ok:
            return f"within the envelope (max scale {self.max_scale:.3g}x)"
        return "; ".join(v.message for v in self.violations)


def usable_travel(mechanics: Mechanics) -> tuple[float, float]:
    """Bed coordinates (m) every motion must stay within: the switches less the margin."""
    m = mechanics.travel_margin_m
    return m, mechanics.travel_between_switches_m - m


def max_step_rate_hz(mechanics: Mechanics) -> float:
    return 1.0 / mechanics.min_step_interval_s


def _ratio(allowed: float, value: float) -> float:
    if value <= 0.0:
        return math.inf
    return max(0.0, allowed / value)


def scale_limits(traj: Trajectory, mechanics: Mechanics, *, start_m: float | None,
                 specimen_mass_kg: float = 0.0, bed: Trajectory | None = None) -> dict[str, float]:
    """Largest amplitude scale allowed by each limit (inf when the limit cannot bind).

    With start_m=None the start is assumed re-centred for each scale (start_position_for). bed:
    the bed's motion when traj is a compensated drive (module doc)."""
    lo, hi = usable_travel(mechanics)
    xmin, xmax = traj.x_min, traj.x_max
    out: dict[str, float] = {}
    if start_m is None:
        out["travel"] = _ratio(hi - lo, xmax - xmin)
    else:
        if not (lo <= start_m <= hi):
            out["travel"] = 0.0
        else:
            out["travel_right"] = _ratio(hi - start_m, xmax)
            out["travel_left"] = _ratio(start_m - lo, -xmin)
    out["velocity"] = _ratio(mechanics.max_velocity_mps, traj.peak_velocity_mps)
    if bed is None:
        out["acceleration"] = _ratio(mechanics.max_acceleration_for(specimen_mass_kg), traj.peak_acceleration_mps2)
    else:
        out["acceleration"] = _ratio(mechanics.max_acceleration_for(specimen_mass_kg), bed.peak_acceleration_mps2)
        out["drive_acceleration"] = _ratio(mechanics.torque_acceleration_for(specimen_mass_kg),
                                           traj.peak_acceleration_mps2)
    out["step_rate"] = _ratio(max_step_rate_hz(mechanics) * mechanics.step_m, traj.peak_velocity_mps)
    if specimen_mass_kg > mechanics.max_specimen_mass_kg:
        out["specimen_mass"] = 0.0
    return out


def check_envelope(traj: Trajectory, mechanics: Mechanics, *, start_m: float,
                   specimen_mass_kg: float = 0.0, bed: Trajectory | None = None) -> EnvelopeResult:
    """Every violated limit in words and numbers, and the largest scale that would pass (bed:
    the bed's motion when traj is a compensated drive, module doc)."""
    if not math.isfinite(start_m):
        raise ValueError(f"start_m = {start_m!r}: must be a finite bed position in m")
    if not math.isfinite(specimen_mass_kg) or specimen_mass_kg < 0:
        raise ValueError(f"specimen_mass_kg = {specimen_mass_kg!r}: must be a number >= 0 kg")
    lo, hi = usable_travel(mechanics)
    viol: list[Violation] = []
    left = start_m + traj.x_min
    right = start_m + traj.x_max
    if left < lo:
        viol.append(Violation(
            "travel_left", left, lo,
            f"travel: the bed would reach x = {left * 1e3:.1f} mm, beyond the left limit "
            f"{lo * 1e3:.1f} mm (left switch + {mechanics.travel_margin_m * 1e3:.0f} mm margin) "
            f"from start {start_m * 1e3:.1f} mm"))
    if right > hi:
        viol.append(Violation(
            "travel_right", right, hi,
            f"travel: the bed would reach x = {right * 1e3:.1f} mm, beyond the right limit "
            f"{hi * 1e3:.1f} mm (right switch - {mechanics.travel_margin_m * 1e3:.0f} mm margin) "
            f"from start {start_m * 1e3:.1f} mm"))
    pv = traj.peak_velocity_mps
    if pv > mechanics.max_velocity_mps:
        viol.append(Violation(
            "velocity", pv, mechanics.max_velocity_mps,
            f"velocity: peak {pv:.3f} m/s exceeds the rig's {mechanics.max_velocity_mps:.3f} m/s"))
    viol.extend(_acceleration(traj, mechanics, specimen_mass_kg, bed))
    rate = pv / mechanics.step_m
    rmax = max_step_rate_hz(mechanics)
    if rate > rmax:
        viol.append(Violation(
            "step_rate", rate, rmax,
            f"step rate: peak {rate:.0f} steps/s exceeds the driver's {rmax:.0f} steps/s "
            f"(min step interval {mechanics.min_step_interval_s * 1e6:g} us)"))
    steps = traj.peak_displacement_m / mechanics.step_m
    if steps < MIN_PEAK_STEPS:
        viol.append(Violation(
            "resolution", steps, MIN_PEAK_STEPS,
            f"resolution: the peak displacement {traj.peak_displacement_m * 1e6:.0f} um is {steps:.2f} steps of "
            f"{mechanics.step_m * 1e6:.1f} um; the rig cannot make a motion of fewer than "
            f"{MIN_PEAK_STEPS:g} steps (a larger PGA or PGV/PGA, or a finer microstep setting)"))
    if specimen_mass_kg > mechanics.max_specimen_mass_kg:
        viol.append(Violation(
            "specimen_mass", specimen_mass_kg, mechanics.max_specimen_mass_kg,
            f"specimen mass: {specimen_mass_kg:g} kg exceeds the rig's "
            f"{mechanics.max_specimen_mass_kg:g} kg"))
    limits = scale_limits(traj, mechanics, start_m=start_m, specimen_mass_kg=specimen_mass_kg, bed=bed)
    ms = min(limits.values())
    return EnvelopeResult(ok=not viol, violations=viol, max_scale=ms, start_m=start_m, limits=limits,
                          min_scale=min_scale(traj, mechanics))


def min_scale(traj: Trajectory, mechanics: Mechanics) -> float:
    """The smallest amplitude scale of traj that the resolution allows (0: it does not move)."""
    peak = traj.peak_displacement_m
    return MIN_PEAK_STEPS * mechanics.step_m / peak if peak > 0 else math.inf


def _acceleration(traj: Trajectory, mechanics: Mechanics, mass_kg: float, bed: Trajectory | None) -> list[Violation]:
    """The acceleration violations: of traj, or of the bed and of the drive traj (module doc)."""
    out = []
    amax = mechanics.max_acceleration_for(mass_kg)
    pa = (traj if bed is None else bed).peak_acceleration_mps2
    if pa > amax:
        whose = "peak" if bed is None else "the bed's peak"
        out.append(Violation("acceleration", pa, amax, f"acceleration: {whose} {pa:.2f} m/s^2 exceeds {amax:.2f} "
                             f"m/s^2 allowed with a {mass_kg:g} kg specimen"))
    if bed is not None:
        pd, dmax = traj.peak_acceleration_mps2, mechanics.torque_acceleration_for(mass_kg)
        if pd > dmax:
            out.append(Violation("drive_acceleration", pd, dmax, f"acceleration: the compensated drive's peak "
                                 f"{pd:.2f} m/s^2 exceeds the {dmax:.2f} m/s^2 the motor can give with a "
                                 f"{mass_kg:g} kg specimen"))
    return out


def start_position_for(traj: Trajectory, mechanics: Mechanics) -> float:
    """The start (bed x, m) that centres the motion's excursion in the usable travel."""
    lo, hi = usable_travel(mechanics)
    s = 0.5 * (lo + hi) - 0.5 * (traj.x_min + traj.x_max)
    return min(max(s, lo), hi)


def fit_scale(traj: Trajectory, mechanics: Mechanics, *, start_m: float | None = None,
              specimen_mass_kg: float = 0.0, bed: Trajectory | None = None) -> float:
    """Largest amplitude scale that passes (start re-centred when start_m is None), verified.

    Raises ValueError if no positive scale can pass (e.g. the specimen is too heavy)."""
    limits = scale_limits(traj, mechanics, start_m=start_m, specimen_mass_kg=specimen_mass_kg, bed=bed)
    k = min(limits.values())
    if not math.isfinite(k):
        raise ValueError("the trajectory does not move: any scale fits")
    k *= 1.0 - 1e-9  # peaks scale linearly; stay a hair inside every limit
    if k <= 0.0:
        binding = [n for n, v in limits.items() if v <= 0.0]
        raise ValueError(f"no amplitude scale fits: limited by {', '.join(binding)}")
    scaled = traj.scaled(k)
    start = start_position_for(scaled, mechanics) if start_m is None else start_m
    res = check_envelope(scaled, mechanics, start_m=start, specimen_mass_kg=specimen_mass_kg,
                         bed=None if bed is None else bed.scaled(k))
    if any(v.limit == "resolution" for v in res.violations):
        raise ValueError(f"no amplitude scale fits: at the largest that the limits allow ({k:.3g}) "
                         + next(v.message for v in res.violations if v.limit == "resolution"))
    if not res.ok:  # pragma: no cover - would mean the closed form is wrong
        raise AssertionError(f"fit scale {k} does not pass: {res.summary()}")
    return k
