"""Build a rig from its TOML (`kind = "sim"` or `"pi"`): the one place that picks the real or the
simulated drivers. The `Rig` bundle itself is drivers.rigtypes.Rig (re-exported here)."""

from __future__ import annotations

from pathlib import Path

from drivers.rigconfig import RigConfig, load_rig
from drivers.rigtypes import Rig

__all__ = ["Rig", "build_rig"]


def build_rig(config: RigConfig | str | Path | None = None, *, realtime: bool | None = None) -> Rig:
    """Build the drivers a rig TOML describes. `realtime` overrides the sim clock mode."""
    cfg = config if isinstance(config, RigConfig) else load_rig(config)
    if cfg.kind == "sim":
        from drivers.sim.build import build_sim_rig

        return build_sim_rig(cfg, realtime=realtime)
    from drivers.pi import build_pi_rig

    return build_pi_rig(cfg)
