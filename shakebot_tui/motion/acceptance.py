"""The acceptance map: where in the (PGV/PGA, PGA) plane this rig, calibration and specimen plays
cosine pulses, and how well (pure; each cell planned as the engine plans it, motion.plan).

A cell is refused for the envelope limit that binds (travel, velocity, acceleration / torque, step
rate, resolution: the physical limits), or accepted with the fidelity the identified plant
predicts through the schedule the engine would stream (shaped or rounded as the rig is set): within
the tolerance, or a predicted miss (shown, never refused). Without an identified plant nothing is
predicted (the cells say so). The same map at another pulses-per-revolution setting shows what a
finer microstep setting buys.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from drivers.rigconfig import RigConfig
from shakebot_tui.motion.dynamics import PlantModel
from shakebot_tui.motion.plan import PlanError, merge_window_s, plan_motion
from shakebot_tui.motion.request import MotionRequest

LIMIT_CODES = {"travel": "T", "travel_left": "T", "travel_right": "T", "velocity": "V", "acceleration": "A",
               "drive_acceleration": "A", "step_rate": "S", "resolution": "R", "specimen_mass": "M"}


@dataclass(frozen=True)
class Cell:
    """One pulse of the map: status 'within' | 'miss' | 'refused' | 'unpredicted' (no plant), the
    binding limit when refused, the predicted errors (achieved / target - 1) when predicted."""

    pgv_pga_s: float
    pga_g: float
    status: str
    limit: str = ""
    pga_error: float = math.nan
    pgv_error: float = math.nan
    pgd_error: float = math.nan

    def code(self) -> str:
        """One character: '.' within, '~' a small miss (< 2x tolerance), '!' a larger one, '?' not
        predicted, else the binding limit's letter (T V A S R M)."""
        if self.status == "refused":
            return LIMIT_CODES.get(self.limit, "x")
        if self.status == "unpredicted":
            return "?"
        if self.status == "within":
            return "."
        return "~" if abs(self.pga_error) < 0.06 and abs(self.pgv_error) < 0.04 and abs(self.pgd_error) < 0.04 else "!"

    def row(self) -> dict[str, Any]:
        return {"pgv_pga_s": self.pgv_pga_s, "pga_g": self.pga_g, "status": self.status, "limit": self.limit,
                "predicted_pga_error": self.pga_error, "predicted_pgv_error": self.pgv_error,
                "predicted_pgd_error": self.pgd_error}


@dataclass(frozen=True)
class AcceptanceMap:
    kappas: tuple[float, ...]
    pgas: tuple[float, ...]
    cells: tuple[Cell, ...]          # kappa-major: cells[i * len(pgas) + j] is (kappas[i], pgas[j])
    pulses_per_rev: int

    def at(self, i: int, j: int) -> Cell:
        return self.cells[i * len(self.pgas) + j]

    def counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for c in self.cells:
            out[c.status] = out.get(c.status, 0) + 1
        return out


def default_axes(n_kappa: int = 12, n_pga: int = 12) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The paper's envelope: PGV/PGA 0.01-0.5 s and PGA 0.05-1.2 g, log-spaced."""
    k = tuple(float(round(v, 4)) for v in np.geomspace(0.01, 0.5, n_kappa))
    a = tuple(float(round(v, 4)) for v in np.geomspace(0.05, 1.2, n_pga))
    return k, a


def _binding(plan: Any) -> str:
    v = plan.envelope.violations
    return v[0].limit if v else ("specimen_mass" if plan.mass_kg > plan.mechanics.max_specimen_mass_kg else "")


def cell(cfg: RigConfig, kappa: float, pga: float, *, gamma: float, dynamics: PlantModel | None, step_m: float,
         mass_kg: float) -> Cell:
    """One pulse planned as the engine plans it (refusal, or the predicted fidelity)."""
    try:
        p = plan_motion(MotionRequest("pulse", pga_g=pga, pgv_pga_s=kappa), cfg, gamma=gamma, mass_kg=mass_kg,
                        step_m=step_m, merge_s=merge_window_s(cfg), dynamics=dynamics)
    except PlanError as exc:
        return Cell(kappa, pga, "refused", limit=str(exc).split(":")[0])
    if not p.envelope.ok or p.mass_kg > p.mechanics.max_specimen_mass_kg:
        return Cell(kappa, pga, "refused", limit=_binding(p))
    a = p.achievability
    if a is None:
        return Cell(kappa, pga, "unpredicted")
    return Cell(kappa, pga, "within" if a.within else "miss", "", a.pga_error, a.pgv_error, a.pgd_error)


def acceptance_map(cfg: RigConfig, *, gamma: float = 1.0, dynamics: PlantModel | None = None,
                   step_m: float | None = None, mass_kg: float = 0.0, kappas: tuple[float, ...] | None = None,
                   pgas: tuple[float, ...] | None = None, pulses_per_rev: int | None = None) -> AcceptanceMap:
    """The map for this rig (pulses_per_rev: at another microstep setting; step_m, the calibrated
    step at the rig's own setting, is scaled to it)."""
    k_def, a_def = default_axes()
    kappas, pgas = kappas or k_def, pgas or a_def
    now = cfg.mechanics.pulses_per_rev
    step = step_m if step_m is not None else cfg.mechanics.step_m
    if pulses_per_rev is not None and pulses_per_rev != now:
        cfg = dataclasses.replace(cfg, mechanics=dataclasses.replace(cfg.mechanics, pulses_per_rev=pulses_per_rev))
        step = step * now / pulses_per_rev
    cells = tuple(cell(cfg, k, a, gamma=gamma, dynamics=dynamics, step_m=step, mass_kg=mass_kg)
                  for k in kappas for a in pgas)
    return AcceptanceMap(tuple(kappas), tuple(pgas), cells, cfg.mechanics.pulses_per_rev)


def text_rows(m: AcceptanceMap) -> list[str]:
    """The map as text, PGA rows (largest on top) by PGV/PGA columns, one character a cell."""
    out = []
    for j in range(len(m.pgas) - 1, -1, -1):
        out.append(f"{m.pgas[j]:6.3f} g " + " ".join(m.at(i, j).code() for i in range(len(m.kappas))))
    out.append(" " * 9 + " ".join("|" for _ in m.kappas))
    out.append("PGV/PGA " + ", ".join(f"{k:g}" for k in m.kappas) + " s")
    return out
