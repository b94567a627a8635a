"""The largest cosine pulse a table can play on one PGV/PGA line (pure; the adaptive search caps
its lines with it)."""

from __future__ import annotations

from typing import Any


def cosine_pulse_pga_limit_g(pgv_pga_s: float, *, max_velocity_mps: float,
                             max_acceleration_mps2: float, max_displacement_m: float) -> float:
    """Largest PGA (g) of the single cosine pulse on this PGV/PGA line the table can play:
    PGA <= a_max, PGV = k PGA <= v_max, peak displacement 2 A = 2 PGA k^2 <= max_displacement_m
    (the usable travel). See drivers.rigconfig.Mechanics for the numbers."""
    from drivers.rigconfig import G

    k = float(pgv_pga_s)
    a = min(max_acceleration_mps2, max_velocity_mps / k, max_displacement_m / (2.0 * k * k))
    return a / G


def pga_limit_for(mechanics: Any, pgv_pga_s: float, specimen_mass_kg: float = 0.0) -> float:
    """cosine_pulse_pga_limit_g from a drivers.rigconfig.Mechanics (travel minus both margins)."""
    usable = mechanics.travel_between_switches_m - 2.0 * mechanics.travel_margin_m
    return cosine_pulse_pga_limit_g(
        pgv_pga_s, max_velocity_mps=mechanics.max_velocity_mps,
        max_acceleration_mps2=mechanics.max_acceleration_for(specimen_mass_kg),
        max_displacement_m=usable)
