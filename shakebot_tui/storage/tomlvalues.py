"""Plain TOML values from what numpy and mappings hand over (pure)."""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np


def plain(v: Any) -> Any:
    """Mapping/sequence/numpy values -> TOML-serialisable plain Python (anything else: its str)."""
    if isinstance(v, Mapping):
        return {str(k): plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple, np.ndarray)):
        return [plain(x) for x in v]
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.floating):
        return float(v)
    if isinstance(v, (bool, int, float, str)):
        return v
    return str(v)
