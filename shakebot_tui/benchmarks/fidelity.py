"""Motion fidelity against the simulator's truth: on simulated tables whose plant the code under
test does not know, identify it (calibration.identify, the accelerometer only), then play pulses
across the envelope and two records with the compensated drive and, in the same run, with the
uncompensated command (the baseline), and compare the TRUE bed motion (rig.sim) with the target.

PGA is compared like for like: true and target acceleration through the same zero-phase 25 Hz
low-pass (motion.dynamics.zero_phase_lowpass; a cosine pulse's acceleration jumps at both ends and
the filter's overshoot there is the measure's, not the table's). PGV and PGD are compared raw, PGD
from where the bed rested before the motion (the step grid and the belt's dead band put that up
to a step or so from the planned start). A
motion the planner refuses (the envelope), or predicts to miss the tolerance (which the console
plays only once the operator accepts it), is counted with its reason, not played.
The step size is the true one (belt factor 1 on these plants): the bench isolates the dynamics.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from drivers.rig import build_rig
from drivers.rigconfig import DEFAULT_RIG, RigConfig, parse_rig
from drivers.rigtypes import Rig
from shakebot_tui.benchmarks import BenchResult
from shakebot_tui.calibration.identify import identify_plant
from shakebot_tui.calibration.moves import move_to, run_schedule, settle
from shakebot_tui.motion.dynamics import (
    COMPARE_LOWPASS_HZ, PlantModel, ring_down_s, target_acceleration_on, zero_phase_lowpass,
)
from shakebot_tui.motion.plan import Plan, PlanError, merge_window_s, plan_motion
from shakebot_tui.motion.request import MotionRequest

# hidden plants: resonance 20-40 Hz, damping 0.05-0.7, driver lag 2-8 ms
PLANTS = ((22.0, 0.05, 0.006), (30.0, 0.08, 0.004), (38.0, 0.2, 0.002), (27.0, 0.7, 0.008))
PGAS = (0.05, 0.1, 0.3, 0.6, 1.2)
KAPPAS = (0.01, 0.03, 0.1, 0.3, 0.6)
RECORDS = (("RSN6_IMPVALL.I_I-ELC180-hor1.AT2", 0.25), ("RSN8883_14383980_13849090.AT2", 0.5))
RECORD_DIR = Path(__file__).resolve().parents[2] / "profiles" / "records"
SHARED_RECORDS = Path(__file__).resolve().parents[3] / "shared" / "records"
TOLERANCE = {"pga": 0.03, "pgv": 0.02, "pgd": 0.02}


@dataclass
class Outcome:
    """Errors (achieved / target - 1) of one played motion, or its refusal."""

    label: str
    pga: float = math.nan
    pgv: float = math.nan
    pgd: float = math.nan
    refused: str | None = None

    def worst(self) -> float:
        return max(abs(self.pga), abs(self.pgv), abs(self.pgd))

    def within(self) -> bool:
        return (abs(self.pga) <= TOLERANCE["pga"] and abs(self.pgv) <= TOLERANCE["pgv"]
                and abs(self.pgd) <= TOLERANCE["pgd"])


@dataclass
class PlantRun:
    truth: tuple[float, float, float]
    model: PlantModel | None = None
    compensated: list[Outcome] = field(default_factory=list)
    baseline: list[Outcome] = field(default_factory=list)


def rig_config(fn: float, zeta: float, lag: float, *, backlash_m: float | None = None,
               torque_capacity: float | None = None) -> RigConfig:
    """The shipped sim rig on a hidden plant (belt factor 1, camera off, the bed near the left)."""
    with open(DEFAULT_RIG, "rb") as fh:
        data = tomllib.load(fh)
    data["sim"]["start_position_m"] = 0.03
    data["sim"]["truth"].update(natural_freq_hz=fn, damping_ratio=zeta, driver_lag_s=lag, belt_factor=1.0)
    if backlash_m is not None:
        data["sim"]["truth"]["backlash_m"] = backlash_m
    if torque_capacity is not None:
        data["sim"]["truth"]["torque_capacity"] = torque_capacity
    data["camera"]["enabled"] = False
    return parse_rig(data, DEFAULT_RIG)


QUICK_PULSES = ((0.3, 0.1), (0.6, 0.03), (0.1, 0.1))


def requests(quick: bool) -> list[MotionRequest]:
    pairs = QUICK_PULSES if quick else tuple((a, k) for a in PGAS for k in KAPPAS)
    out = [MotionRequest("pulse", pga_g=a, pgv_pga_s=k) for a, k in pairs]
    for name, ts in RECORDS[:1] if quick else RECORDS:
        path = RECORD_DIR / name if (RECORD_DIR / name).is_file() else SHARED_RECORDS / name
        if path.is_file():
            out.append(MotionRequest("record", record_path=str(path), fit=True, time_scale=ts))
    return out


def true_errors(rig: Rig, p: Plan, t0: float) -> tuple[float, float, float]:
    """(PGA, PGV, PGD) errors of the true bed motion against the target (see the module doc)."""
    lead = p.lead_s
    ts, a = rig.sim.true_acceleration(t0 - 0.1, t0 + p.stepped.duration_s + 0.6)
    rel = ts - (t0 + lead)
    fs = 1.0 / float(ts[1] - ts[0])
    want = float(np.max(np.abs(zero_phase_lowpass(target_acceleration_on(rel, p.desired), fs, COMPARE_LOWPASS_HZ))))
    got = float(np.max(np.abs(zero_phase_lowpass(a, fs, COMPARE_LOWPASS_HZ))))
    x = rig.sim.true_position(ts) - float(rig.sim.true_position(np.array([t0 - 0.05]))[0])  # from rest
    v = rig.sim.true_velocity(ts)
    d = p.desired
    return (got / want - 1.0, float(np.max(np.abs(v))) / d.peak_velocity_mps - 1.0,
            float(np.max(np.abs(x))) / d.peak_displacement_m - 1.0)


def play(rig: Rig, req: MotionRequest, dynamics: PlantModel | None, step_m: float) -> Outcome:
    label = req.describe()
    try:
        p = plan_motion(req, rig.config, gamma=1.0, step_m=step_m, merge_s=merge_window_s(rig.config),
                        dynamics=dynamics)
    except PlanError as exc:
        return Outcome(label, refused=str(exc))
    if not p.ok or p.schedule is None:
        return Outcome(label, refused=p.refusal or "no schedule")
    if p.needs_acceptance:      # this bench plays what the console plays unasked (coverage: all of it)
        return Outcome(label, refused=p.miss)
    here = rig.steps.position_steps() * step_m
    up = p.take_up_m            # as the engine approaches a start: the dead band taken up
    if up and (np.sign(p.start_m - here) != np.sign(up) or abs(p.start_m - here) < abs(up)):
        move_to(rig, p.start_m - up, step_m, what="fidelity")
    move_to(rig, p.start_m, step_m, what="fidelity")
    settle(rig, max(0.4, ring_down_s(dynamics)))     # the approach's ringing waited out, as the engine does
    t0: list[float] = []
    run_schedule(rig, p.schedule, what="fidelity", on_chunk=lambda t: t0.append(t.t0) if not t0 else None)
    settle(rig, 0.7)
    pga, pgv, pgd = true_errors(rig, p, t0[0])
    return Outcome(label, pga, pgv, pgd)


def run_plant(truth: tuple[float, float, float], reqs: list[MotionRequest]) -> PlantRun:
    out = PlantRun(truth)
    rig = build_rig(rig_config(*truth), realtime=False)
    try:
        step = rig.config.mechanics.step_m
        out.model = identify_plant(rig, step_m=step, gamma=1.0).model
        for req in reqs:
            out.compensated.append(play(rig, req, out.model, step))
            out.baseline.append(play(rig, req, None, step))
    finally:
        rig.close()
    return out


def summary(runs: list[PlantRun]) -> dict[str, Any]:
    """Worst errors over every accepted motion, compensated and baseline (same motions)."""
    played = [(c, b) for r in runs for c, b in zip(r.compensated, r.baseline) if c.refused is None]
    refused = [c for r in runs for c in r.compensated if c.refused is not None]

    def worst(key: str, which: int) -> float:
        vals = [abs(getattr(pair[which], key)) for pair in played if pair[which].refused is None]
        return max(vals) if vals else math.nan

    return {"played": len(played), "refused": len(refused),
            "within": sum(1 for c, _ in played if c.within()),
            **{f"{k}_worst": worst(k, 0) for k in ("pga", "pgv", "pgd")},
            **{f"{k}_worst_baseline": worst(k, 1) for k in ("pga", "pgv", "pgd")},
            "refusals": sorted({(c.refused or "").split(":")[0] for c in refused})}


def run(quick: bool = False) -> list[BenchResult]:
    reqs = requests(quick)
    runs = [run_plant(t, reqs) for t in (PLANTS[1:2] if quick else PLANTS)]
    s = summary(runs)
    models = "; ".join(f"{t[0]:g} Hz/{t[1]:g}/{t[2] * 1e3:g} ms -> {r.model.natural_freq_hz:.1f} Hz/"
                       f"{r.model.damping_ratio:.3f}/{r.model.lag_s * 1e3:.1f} ms"
                       for r in runs for t in [r.truth] if r.model is not None)
    out = []
    for key, tol in (("pga", "3 %"), ("pgv", "2 %"), ("pgd", "2 %")):
        v, b = 100 * s[f"{key}_worst"], 100 * s[f"{key}_worst_baseline"]
        out.append(BenchResult(f"fidelity.{key}_error_worst", v, "% (true vs target)",
                               baseline="uncompensated command", baseline_value=b,
                               ratio=b / v if v > 0 else None,
                               note=f"target {tol}; {s['within']}/{s['played']} played motions within all three"
                                    + (f", {s['refused']} refused" if s["refused"] else "")))
    out.append(BenchResult("fidelity.identified", float(len(runs)), "plants", note=models))
    return out


def report(runs: list[PlantRun]) -> str:
    """The per-plant, per-motion table (`python -m shakebot_tui.benchmarks.fidelity`)."""
    lines = []
    for r in runs:
        fn, z, lag = r.truth
        ident = r.model.describe() if r.model is not None else "not identified"
        lines.append(f"hidden {fn:g} Hz / damping {z:g} / lag {lag * 1e3:g} ms -> identified {ident}")
        for c, b in zip(r.compensated, r.baseline):
            if c.refused is not None:
                lines.append(f"  {c.label:<44} refused: {c.refused.split(':')[0] + ': ' + c.refused.split(':')[1].strip()}")
            else:
                mark = "ok" if c.within() else "MISS"
                lines.append(f"  {c.label:<44} PGA {c.pga:+6.1%} PGV {c.pgv:+6.1%} PGD {c.pgd:+6.1%} {mark:<4}"
                             f" | uncompensated PGA {b.pga:+6.1%} PGV {b.pgv:+6.1%} PGD {b.pgd:+6.1%}")
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover - a documented command
    import sys

    quick = "--quick" in sys.argv
    reqs = requests(quick)
    print(report([run_plant(t, reqs) for t in (PLANTS[1:2] if quick else PLANTS)]))
