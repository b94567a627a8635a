"""The camera position-deviation check, with the camera's latency and the table's lag removed.

A frame stamped t shows the bed as it was at t - latency, and the bed itself trails its command by
the table's lag (driver smoothing, belt compliance): 40 ms at 0.5 m/s is 20 mm. So the measured
positions of the recent frames are compared with the expected bed position delayed by one common
lag tau, the tau in [0, max_lag_s] that fits them best; only what no such lag explains (a stuck or
slipping bed, lost steps) counts as a deviation."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

import numpy as np

if TYPE_CHECKING:
    from shakebot_tui.motion.dynamics import PlantModel
    from shakebot_tui.motion.trajectory import Trajectory

LAG_STEP_S = 0.002        # lag grid, s
FIT_WINDOW_S = 1.0        # the frames the common lag is fitted on (the most recent), s


@dataclass(frozen=True)
class Deviation:
    """The worst new frame: its time, measured and expected x (m), |error| (m), and the lag (s)."""

    t: float
    measured_m: float
    expected_m: float
    error_m: float
    lag_s: float


def worst_deviation(t: np.ndarray, x: np.ndarray, expect: Callable[[np.ndarray], np.ndarray], *,
                    new: int, max_lag_s: float) -> Deviation | None:
    """Frames (t s, x m; oldest first, the last `new` of them just arrived) against expect(t) (the
    bed x the motion asks for at t). The lag is fitted on the frames of the last FIT_WINDOW_S (least
    squares over the grid); the result is the new frame farthest from expect(t - lag). None when
    there is no new frame."""
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if new <= 0 or t.size == 0:
        return None
    keep = t >= t[-1] - FIT_WINDOW_S
    keep[-new:] = True
    tw, xw = t[keep], x[keep]
    lags = np.arange(0.0, max(max_lag_s, 0.0) + 1e-12, LAG_STEP_S)
    grid = tw[:, None] - lags[None, :]
    want = np.asarray(expect(grid.ravel()), dtype=float).reshape(grid.shape)
    err = xw[:, None] - want
    j = int(np.argmin(np.mean(err * err, axis=0)))
    last = np.abs(err[-new:, j])
    k = int(np.argmax(last))
    i = tw.size - new + k
    return Deviation(float(tw[i]), float(xw[i]), float(want[i, j]), float(last[k]), float(lags[j]))


def tracking_allowance(expected: Trajectory, drive: Trajectory, model: PlantModel | None, *,
                       gamma: float = 1.0, max_lag_s: float = 0.05) -> float:
    """How far the identified plant says the bed itself strays from `expected` (m) when `drive` is
    stepped, its best common lag removed as the check removes it: the peak of
    |model(drive)(t) - expected(t - lag)| over the motion. It widens the deviation tolerance by what
    the belt's own dynamics explain (a lightly damped uncompensated plant rings past the command);
    0 without a model."""
    if model is None:
        return 0.0
    from shakebot_tui.motion.dynamics import predict

    p = predict(drive, model)
    lags = np.arange(0.0, max_lag_s + 1e-12, LAG_STEP_S)
    grid = np.clip(p.t[:, None] - lags[None, :], 0.0, expected.duration_s)
    err = np.abs(p.x[:, None] - np.asarray(expected.position(grid.ravel())).reshape(grid.shape))
    return float(gamma * np.min(np.max(err, axis=0)))
