"""Belt backlash compensation (pure, SI units).

A belt and pulley with a dead band b make the bed lag the motor by b/2 in the direction of
travel: at every reversal the motor must take up b before the bed follows. The stepped position
is therefore the drive plus (b/2) sigma(t), sigma the direction of travel, switching at each
turning point of the drive (one it comes back from by more than b: a smaller wiggle stays inside
the gap) over a short raised-cosine ramp, and measured from the first
direction (the engine's approach to the start takes the gap up in that direction, so the
correction starts at 0). The envelope judges the drive itself: the extra b is travelled while the
belt is slack, not against the payload.
"""

from __future__ import annotations

import numpy as np

from shakebot_tui.motion.trajectory import Trajectory

RAMP_S = 3e-3          # how long the motor takes to cross the dead band at a reversal, s


def reversals(x: np.ndarray, threshold_m: float) -> tuple[int, list[int]]:
    """(first direction +1 / -1, sample indices of the turning points): a turn counts once the
    position has come back more than threshold_m from its extreme (a wiggle inside the dead band
    is no reversal: the belt never engages it)."""
    first = 0
    ext_i = 0
    turns: list[int] = []
    d = 0
    for i in range(1, x.size):
        if d == 0:
            if abs(x[i] - x[0]) > threshold_m:
                d = first = 1 if x[i] > x[0] else -1
                ext_i = i
            continue
        if (x[i] - x[ext_i]) * d > 0:
            ext_i = i
        elif (x[ext_i] - x[i]) * d > threshold_m:
            turns.append(ext_i)
            d = -d
            ext_i = i
    return (first or 1), turns


def first_direction(traj: Trajectory, threshold_m: float = 1e-5) -> int:
    """+1 / -1: the direction the motion first moves in by more than threshold_m (+1 if never)."""
    return reversals(traj.x, threshold_m)[0]


def _direction(traj: Trajectory, ramp_s: float, threshold_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """sigma(t) on the trajectory's grid and its first two time derivatives."""
    t = traj.t
    s0, turns = reversals(traj.x, threshold_m)
    sig = np.full(t.size, float(s0))
    d1 = np.zeros(t.size)
    d2 = np.zeros(t.size)
    cur = float(s0)
    for i in turns:
        step = -2.0 * cur
        u = np.clip((t - (t[i] - 0.5 * ramp_s)) / ramp_s, 0.0, 1.0)
        inside = (u > 0.0) & (u < 1.0)
        sig = np.where(u >= 1.0, sig + step, sig)
        sig[inside] += step * 0.5 * (1.0 - np.cos(np.pi * u[inside]))
        d1[inside] += step * 0.5 * np.pi / ramp_s * np.sin(np.pi * u[inside])
        d2[inside] += step * 0.5 * (np.pi / ramp_s) ** 2 * np.cos(np.pi * u[inside])
        cur = -cur
    return sig, d1, d2


def backlash_corrected(drive: Trajectory, backlash_m: float, *, ramp_s: float | None = None) -> Trajectory:
    """What to step so that the bed, behind a dead band of backlash_m (m, total), follows `drive`
    (see the module doc). The drive itself when backlash_m is 0."""
    b = float(backlash_m)
    if not b > 0:
        return drive
    sig, d1, d2 = _direction(drive, RAMP_S if ramp_s is None else ramp_s, b)
    h = 0.5 * b
    x = drive.x + h * (sig - sig[0])
    meta = dict(drive.meta)
    meta.update(backlash_m=b, first_direction=int(sig[0]))
    return Trajectory(drive.t, x - x[0], drive.v + h * d1, drive.a + h * d2, drive.kind, meta)
