"""Results of homing and of the switch-to-switch step count, and the trip-point correction (pure).

A switch trips when the BED reaches its trip point, but the count read at that instant is the
MOTOR's: at a constant approach speed v the motor leads the bed by the response lag (driver
smoothing, belt, switch and callback latency: tau v in all) and, moving in direction d, by half the
belt's dead band (d b / 2). Both ends of a switch-to-switch count carry these leads in opposite
directions, so the raw count is high by (2 tau v + b) / step: about 0.5 step of lag at the 5 mm/s
final approach plus the backlash. Every switch is approached twice (fast, then slow), so tau follows
from the two trip counts: n_fast - n_slow = d tau (v_fast - v_slow) / step. The corrected trip point
is n_slow - d (tau v_slow + b / 2) / step (the count at zero speed, b from the identified dynamics
when known, else 0). Counts are fractional: the motor position at the edge time is interpolated
between its steps (the step train is a constant-velocity ramp sampled at half-step crossings).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from shakebot_tui.calibration.record import STEP_TOLERANCE_M, Fit


@dataclass(frozen=True)
class DriveResult:
    """One bounded constant-velocity drive."""

    triggered: bool
    edge_t: float | None          # clock time the awaited input change happened (mid-poll), s
    edge_steps: int | None        # position count at edge_t
    end_steps: int                # position count when the drive ended
    moved_steps: int              # steps emitted during the drive
    duration_s: float
    edge_pos: float | None = None  # motor position at edge_t interpolated between steps, steps
    speed_mps: float = 0.0


@dataclass(frozen=True)
class SwitchTrip:
    """A switch found by a fast and a slow approach: fractional motor counts at the two edges."""

    direction: int                # +1 approached moving right, -1 moving left
    fast_pos: float               # steps
    slow_pos: float               # steps
    fast_mps: float
    slow_mps: float

    def shifted(self, by_steps: float) -> "SwitchTrip":
        """The same trip in a counting frame shifted by -by_steps (after a re-zero)."""
        return SwitchTrip(self.direction, self.fast_pos - by_steps, self.slow_pos - by_steps,
                          self.fast_mps, self.slow_mps)

    def lag_s(self, step_m: float) -> float:
        """Response lag (s) from the two trip counts; 0 when both approaches had the same speed."""
        dv = self.fast_mps - self.slow_mps
        if dv <= 0:
            return 0.0
        return self.direction * (self.fast_pos - self.slow_pos) * step_m / dv

    def corrected(self, lag_s: float, backlash_m: float, step_m: float) -> float:
        """The motor count (steps) at which the bed is at the trip point, lead removed."""
        lead_m = lag_s * self.slow_mps + 0.5 * backlash_m
        return self.slow_pos - self.direction * lead_m / step_m


def corrected_counts(trips: list[SwitchTrip], step_m: float, backlash_m: float = 0.0) -> tuple[tuple[float, ...], float]:
    """(steps between consecutive corrected trip points, the mean lag used, s)."""
    lags = [t.lag_s(step_m) for t in trips]
    lag = float(np.mean(lags)) if lags else 0.0
    pos = [t.corrected(lag, backlash_m, step_m) for t in trips]
    return tuple(float(abs(b - a)) for a, b in zip(pos[:-1], pos[1:])), lag


CROSSCHECK_LIMIT = 0.002   # the camera's and the rig file's switch distance may differ this much (0.2 %)


@dataclass(frozen=True)
class TravelCheck:
    """The switch distance measured twice: the rig file's (hand-measured) and the camera's (calibrated
    intrinsics + the printed tag size, camera.tag_size_m), over the same step count."""

    file_m: float                 # travel_between_switches_m used for the step size, m
    camera_m: float               # the camera's: (tag displacement / steps between its two readings) x steps
    span_m: float                 # bed travel between the camera's two readings, m (tag-measured)
    tags: tuple[int, ...]         # tags the camera used
    limit: float = CROSSCHECK_LIMIT

    @property
    def deviation(self) -> float:
        """camera / file - 1."""
        return self.camera_m / self.file_m - 1.0

    @property
    def warning(self) -> str | None:
        """What the operator must measure when the two disagree beyond the limit, else None."""
        if abs(self.deviation) <= self.limit:
            return None
        return (f"switch distance: the camera measures {self.camera_m * 1e3:.2f} mm, the rig file says "
                f"travel_between_switches_m = {self.file_m * 1e3:.2f} mm ({self.deviation * 100:+.2f} %, "
                f"beyond {self.limit * 100:.1f} %): measure the distance between the two switch trip points "
                f"again (and the printed tag's black square, camera.tag_size_m), correct the rig file and "
                f"recalibrate; the step size, sigma and every distance follow the rig file's value")

    def inputs(self) -> dict[str, object]:
        return {"travel_camera_m": self.camera_m, "travel_camera_deviation": self.deviation,
                "travel_camera_span_m": self.span_m, "travel_camera_tags": list(self.tags)}


@dataclass(frozen=True)
class HomingResult:
    """Homing outcome. Positions are in steps of the rig's step output after zeroing (x = 0 at the
    left switch trip point of the slow approach)."""

    fast_trip_steps: int          # trip point of the fast approach relative to the slow one, steps
    overshoot_steps: int          # steps past the trip point before the motor stopped
    park_steps: int               # final position count (clear of the switch)
    park_m: float                 # final position, m (at the step size used)
    travelled_m: float            # total bed travel during homing, m
    duration_s: float             # clock time spent
    step_m: float                 # step size used to convert distances
    left_trip: SwitchTrip | None = None  # the left switch's trips in the zeroed frame


@dataclass(frozen=True)
class TravelResult:
    """Steps between the two switch trip points, measured over ``passes`` switch-to-switch drives."""

    counts: tuple[int, ...]       # raw whole steps of each pass (left->right, right->left, ...)
    travel_m: float               # the known distance between the switch trip points, m
    homing: HomingResult
    duration_s: float
    tolerance_m: float = STEP_TOLERANCE_M
    corrected: tuple[float, ...] = ()  # each pass's count between the corrected trip points, steps
    lag_s: float = 0.0            # response lag removed from the trip counts, s
    backlash_m: float = 0.0       # belt dead band removed from the trip counts, m
    camera: TravelCheck | None = field(default=None, compare=False)  # the camera's cross-check, when run

    @property
    def steps(self) -> float:
        """Mean steps between the switches (corrected when available, else raw)."""
        return float(np.mean(self.corrected if self.corrected else self.counts))

    @property
    def raw_steps(self) -> float:
        return float(np.mean(self.counts))

    @property
    def step_m(self) -> float:
        """Metres per step = travel between the switches / steps."""
        return self.travel_m / self.steps

    def fit(self) -> Fit:
        """As a record Fit: residuals are each pass's travel minus the mean, at the measured step size."""
        per = self.corrected if self.corrected else self.counts
        res = tuple(float((c - self.steps) * self.step_m) for c in per)
        inputs: dict[str, object] = {
            "travel_between_switches_m": self.travel_m, "counts": list(self.counts),
            "corrected_counts": [float(c) for c in self.corrected], "lag_s": self.lag_s,
            "backlash_m": self.backlash_m,
            "method": "switch-to-switch, double approach, trip leads (lag, backlash) removed"}
        if self.camera is not None:
            inputs.update(self.camera.inputs())
        return Fit(value=self.step_m, residuals=res, samples=len(per), tolerance_m=self.tolerance_m,
                   inputs=inputs)
