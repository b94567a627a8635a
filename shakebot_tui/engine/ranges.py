"""Range checks for engine values: a finite number inside bounds, or a ValueError naming the field,
the allowed range and the unit."""

from __future__ import annotations

import math
from typing import Any


def finite(name: str, v: Any, lo: float, hi: float, *, lo_open: bool = False, unit: str = "") -> float:
    """v as a float when it is a finite number in [lo, hi] ((lo, hi] with lo_open), else ValueError."""
    u = f" {unit}" if unit else ""
    left = "(" if lo_open else "["
    allowed = f"{name} must be a finite number in {left}{lo:g}, {hi:g}]{u}"
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ValueError(f"{allowed}; got {v!r}")
    fv = float(v)
    if not math.isfinite(fv) or fv < lo or fv > hi or (lo_open and fv == lo):
        raise ValueError(f"{allowed}; got {v!r}")
    return fv
