"""Iterated drives (pure, SI units): a drive the drive iteration (experiments.iterate) played,
kept in the session as drive-NNNN.csv, read back to be replayed as played.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from shakebot_tui.motion.trajectory import Trajectory


def load_drive(path: str | Path) -> Trajectory:
    """A drive kept by the engine (drive-NNNN.csv: t_s from the target's start, x_m, v_mps,
    a_mps2). ValueError naming the file and what is wrong."""
    p = Path(path)
    try:
        with open(p, encoding="utf-8") as fh:
            header = fh.readline().strip().split(",")
            data = np.loadtxt(fh, delimiter=",", ndmin=2)
    except (OSError, ValueError) as exc:
        raise ValueError(f"drive {p}: cannot be read ({exc})") from None
    want = ["t_s", "x_m", "v_mps", "a_mps2"]
    if header != want or data.shape[1] != 4 or data.shape[0] < 2:
        raise ValueError(f"drive {p}: needs the columns {','.join(want)} and at least 2 rows")
    t, x, v, a = data.T
    if not (np.all(np.isfinite(data)) and t[0] <= 0.0 and abs(x[0]) < 1e-12):
        raise ValueError(f"drive {p}: must start at rest at x = 0 no later than the target (t_s <= 0)")
    dt = float(np.median(np.diff(t)))
    if not dt > 0 or np.max(np.abs(np.diff(t) - dt)) > 1e-6:
        raise ValueError(f"drive {p}: t_s must be uniformly spaced and increasing")
    grid = np.arange(t.size) * dt
    return Trajectory(grid, x, v, a, "move", {"lead_s": -float(t[0]), "iterated": 1, "drive_file": str(p)})
