"""Coverage (issue 23): does the table run every motion it can physically make, and how well?

On simulated tables whose plants the code does not know (resonance 15-50 Hz, damping 0.03-0.15,
driver lag 2-10 ms, a dead band up to 0.1 mm, a motor at 0.8-1.0 of its rated torque), the plant is
identified (calibration.identify, the accelerometer only), then every pulse of a grid spanning the
paper's envelope (PGA 0.05-1.2 g x PGV/PGA 0.01-0.5 s, kept where PGV <= 0.5 m/s and the peak
displacement is 2 mm (25 steps) to the usable travel) and two El Centro records (fitted, and fitted
at the Froude time scale of a 1:12.6 model) is planned as the engine plans it and played, steps
shaped against the identified plant (the shipped default) and, in the same run, rounded to the
nearest step (the baseline). Judged on the simulator's TRUE bed (rig.sim), like for like as the
fidelity bench does (benchmarks.fidelity.true_errors): PGA through the same 25 Hz zero-phase
low-pass, PGV and PGD raw. Reported: the share accepted (any refusal must name a physical limit),
the share within PGA 3 % / PGV 2 % / PGD 2 %, and how far the prediction shown before the shake
was from the truth after it.

`shakebot bench coverage` (or `--only coverage`); `python -m shakebot_tui.benchmarks.coverage`
prints the per-motion table.
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
from dataclasses import dataclass, field
from typing import Any

from drivers.rig import build_rig
from drivers.rigconfig import G
from shakebot_tui.benchmarks import BenchResult
from shakebot_tui.benchmarks.fidelity import (
    RECORD_DIR, SHARED_RECORDS, TOLERANCE, rig_config, true_errors,
)
from shakebot_tui.calibration.identify import identify_plant
from shakebot_tui.calibration.moves import move_to, run_schedule, settle
from shakebot_tui.motion.dynamics import PlantModel, ring_down_s
from shakebot_tui.motion.plan import Plan, PlanError, merge_window_s, plan_motion
from shakebot_tui.motion.request import MotionRequest

# hidden plants (fn Hz, damping, lag s, dead band m, torque capacity): none is the shipped 30 Hz one
PLANTS = ((17.0, 0.04, 0.006, 8e-5, 0.9), (26.0, 0.08, 0.003, 5e-5, 1.0),
          (35.0, 0.12, 0.009, 1e-4, 0.8), (48.0, 0.05, 0.002, 3e-5, 0.95))
PGAS = (0.05, 0.1, 0.2, 0.3, 0.5, 0.8, 1.2)
KAPPAS = (0.01, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5)
QUICK_PULSES = ((0.1, 0.1), (0.05, 0.3), (0.3, 0.05), (1.2, 0.02))
ELCENTRO = "RSN6_IMPVALL.I_I-ELC180-hor1.AT2"
FROUDE_1_12_6 = 1.0 / 12.6          # length scale of a 1:12.6 model (time x sqrt of it)
PHYSICAL = ("travel", "velocity", "acceleration", "drive_acceleration", "step_rate", "resolution",
            "specimen_mass")
MIN_PGD_M = 2e-3


@dataclass
class Played:
    """One motion on one plant: the refusal, or the true and predicted errors (achieved/target - 1)."""

    label: str
    refused: str | None = None
    true: dict[str, float] = field(default_factory=dict)
    rounded: dict[str, float] = field(default_factory=dict)
    predicted_pga: float = math.nan
    lost: int = 0                  # steps the simulated motor lost while it played (approach included)

    def within(self, errors: dict[str, float]) -> bool:
        return bool(errors) and all(abs(errors[k]) <= TOLERANCE[k] for k in TOLERANCE)


def feasible_pulses(quick: bool, usable_m: float) -> list[tuple[float, float]]:
    """The grid's pulses the table can physically make: PGV <= 0.5 m/s, 2 mm <= 2A <= the travel."""
    grid = QUICK_PULSES if quick else tuple((a, k) for a in PGAS for k in KAPPAS)
    out = []
    for a, k in grid:
        pgv, pgd = a * G * k, 2.0 * a * G * k * k
        if pgv <= 0.5 and MIN_PGD_M <= pgd <= usable_m:
            out.append((a, k))
    return out


def requests(quick: bool, usable_m: float) -> list[MotionRequest]:
    out = [MotionRequest("pulse", pga_g=a, pgv_pga_s=k) for a, k in feasible_pulses(quick, usable_m)]
    path = RECORD_DIR / ELCENTRO if (RECORD_DIR / ELCENTRO).is_file() else SHARED_RECORDS / ELCENTRO
    if path.is_file():
        scales = (FROUDE_1_12_6,) if quick else (1.0, FROUDE_1_12_6)
        out += [MotionRequest("record", record_path=str(path), fit=True, time_scale=lam) for lam in scales]
    return out


def _play(rig: Any, p: Plan, step_m: float) -> dict[str, float]:
    """Play the plan's schedule from its start (the dead band taken up, and the approach's ringing
    waited out, as the engine does) and return the true errors."""
    up = p.take_up_m
    here = rig.steps.position_steps() * step_m
    if up and ((p.start_m - here) * up < 0 or abs(p.start_m - here) < abs(up)):
        move_to(rig, p.start_m - up, step_m, what="coverage")
    move_to(rig, p.start_m, step_m, what="coverage")
    settle(rig, max(0.5, ring_down_s(p.dynamics)))
    t0: list[float] = []
    assert p.schedule is not None
    run_schedule(rig, p.schedule, what="coverage", on_chunk=lambda t: t0.append(t.t0) if not t0 else None)
    settle(rig, 0.7)
    pga, pgv, pgd = true_errors(rig, p, t0[0])
    return {"pga": pga, "pgv": pgv, "pgd": pgd}


def run_plant(truth: tuple[float, ...], reqs: list[MotionRequest]) -> tuple[PlantModel | None, list[Played]]:
    fn, zeta, lag, backlash, torque = truth
    cfg = rig_config(fn, zeta, lag, backlash_m=backlash, torque_capacity=torque)
    rig = build_rig(cfg, realtime=False)
    out: list[Played] = []
    try:
        step = rig.config.mechanics.step_m
        model = identify_plant(rig, step_m=step, gamma=1.0).model
        for req in reqs:
            out.append(_one(rig, cfg, req, model, step))
    finally:
        rig.close()
    return model, out


def _one(rig: Any, cfg: Any, req: MotionRequest, model: PlantModel, step: float) -> Played:
    label = req.describe()
    merge = merge_window_s(cfg)
    try:
        p = plan_motion(req, cfg, gamma=1.0, step_m=step, merge_s=merge, dynamics=model)
        p_round = plan_motion(req, cfg, gamma=1.0, step_m=step, merge_s=merge, dynamics=model, shaping=False)
    except PlanError as exc:
        return Played(label, refused=f"plan: {exc}")
    if not p.ok or p.schedule is None:
        return Played(label, refused=p.refusal or "no schedule")
    got = Played(label, predicted_pga=p.achievability.pga_error if p.achievability is not None else math.nan)
    lost0 = rig.sim.plant.lost_steps
    got.true = _play(rig, p, step)
    got.lost = rig.sim.plant.lost_steps - lost0
    if p_round.ok and p_round.schedule is not None:
        got.rounded = _play(rig, p_round, step)
    return got


ADAPTIVE_PROFILE = "pbr-adaptive.toml"
BOUNDARY_TOLERANCE_G = 0.02


def theory_boundary_g(pgv_pga_s: float, b: float, h: float, lo: float = 0.05, hi: float = 1.2) -> float | None:
    """The lowest PGA (g, on a 0.0025 g scan) whose ideal cosine pulse topples the Housner block."""
    from drivers.physics.rocking import topples_cosine

    x = lo
    while x <= hi + 1e-9:
        if topples_cosine(float(x), pgv_pga_s, b, h):
            return x
        x += 0.0025
    return None


def adaptive_on(truth: tuple[float, ...], model: PlantModel, data_dir: Any) -> list[tuple[float, float | None, float | None]]:
    """The shipped adaptive profile played headless through the engine on the hidden plant, with
    the identified model (the simulated block answers): (PGV/PGA, boundary found, theory) per line."""
    from drivers.rigconfig import PROFILES_DIR
    from shakebot_tui.calibration.record import CalibrationRecord
    from shakebot_tui.engine.api import Engine
    from shakebot_tui.experiments.profile import load_profile
    from shakebot_tui.experiments.runner import run_profile, simulated_responder

    fn, zeta, lag, backlash, torque = truth
    cfg = rig_config(fn, zeta, lag, backlash_m=backlash, torque_capacity=torque)
    profile = load_profile(PROFILES_DIR / ADAPTIVE_PROFILE)
    cal = dataclasses.replace(CalibrationRecord.nominal_for(cfg), dynamics=model)
    rig = build_rig(cfg, realtime=False)
    engine = Engine(rig, data_dir=data_dir, session_name=f"adaptive-{fn:g}", calibration=cal, use_camera=False)
    try:
        engine.start()
        res = run_profile(engine, cfg, profile, responder=simulated_responder, accept_nominal=True, gamma=1.0,
                          dynamics=model, calibration=cal)
    finally:
        engine.shutdown()
        rig.close()
    b, h = profile.specimen.half_width_m or 0.0, profile.specimen.half_height_m or 0.0
    return [(ln.pgv_pga_s, ln.boundary_g, theory_boundary_g(ln.pgv_pga_s, b, h)) for ln in res.lines]


def _physical(reason: str) -> bool:
    """A refusal that names a limit the rig physically has (motion.envelope's words)."""
    head = reason.split("the motion does not fit the rig: ", 1)[-1]
    return any(head.startswith(k) for k in PHYSICAL) or head.startswith("specimen mass")


def summary(runs: list[tuple[Any, list[Played]]]) -> dict[str, Any]:
    motions = [m for _, ms in runs for m in ms]
    played = [m for m in motions if m.refused is None]
    refused = [m for m in motions if m.refused is not None]
    pred = [abs(m.predicted_pga - m.true["pga"]) for m in played if math.isfinite(m.predicted_pga)]
    return {"motions": len(motions), "accepted": len(played), "refused": len(refused),
            "refused_unphysical": [m.label + ": " + str(m.refused) for m in refused if not _physical(str(m.refused))],
            "within": sum(m.within(m.true) for m in played),
            "within_rounded": sum(m.within(m.rounded) for m in played),
            "rounded_played": sum(bool(m.rounded) for m in played),
            "prediction_worst_pp": 100 * max(pred) if pred else math.nan,
            "prediction_within_1pp": sum(d <= 0.01 for d in pred), "predicted": len(pred)}


def run(quick: bool = False) -> list[BenchResult]:
    usable = _usable()
    reqs = requests(quick, usable)
    plants = PLANTS[:1] if quick else PLANTS
    runs = [run_plant(t, reqs) for t in plants]
    s = summary(runs)
    lines: list[tuple[float, float, float | None, float | None]] = []
    with tempfile.TemporaryDirectory() as tmp:
        for t, (m, _) in zip(plants, runs):
            if m is not None:
                lines += [(t[0], k, found, want) for k, found, want in adaptive_on(t, m, tmp)]
    off = [abs(f - w) for _, _, f, w in lines if f is not None and w is not None]
    missing = sum(1 for _, _, f, w in lines if f is None or w is None)
    n, acc = s["motions"], s["accepted"]
    models = "; ".join(f"{t[0]:g} Hz/{t[1]:g}/{t[2] * 1e3:g} ms/{t[3] * 1e6:g} um -> "
                       + (f"{m.natural_freq_hz:.1f}/{m.damping_ratio:.3f}/{m.lag_s * 1e3:.1f}/{m.backlash_m * 1e6:.0f}"
                          if m is not None else "not identified") for t, (m, _) in zip(plants, runs))
    return [
        BenchResult("coverage.accepted", 100.0 * acc / n if n else math.nan, "% of feasible motions",
                    note=f"{acc}/{n} on {len(plants)} hidden plants; refused for a non-physical reason: "
                         f"{len(s['refused_unphysical'])}"),
        BenchResult("coverage.within_shaped", 100.0 * s["within"] / acc if acc else math.nan,
                    "% of accepted within PGA 3 / PGV 2 / PGD 2 % (true bed)",
                    baseline="rounded steps, same motions", baseline_value=100.0 * s["within_rounded"] / max(1, s["rounded_played"]),
                    note=f"{s['within']}/{acc} shaped, {s['within_rounded']}/{s['rounded_played']} rounded"),
        BenchResult("coverage.prediction_error_worst", s["prediction_worst_pp"], "pp (predicted - true PGA error)",
                    note=f"{s['prediction_within_1pp']}/{s['predicted']} within 1 pp"),
        BenchResult("coverage.identified", float(sum(m is not None for m, _ in runs)), "plants", note=models),
        BenchResult("coverage.adaptive_boundary_error_worst", max(off) if off and not missing else math.nan,
                    "g (found - rocking theory)",
                    note=f"{ADAPTIVE_PROFILE} on {len(plants)} plant(s): {len(off)}/{len(lines)} lines found, "
                         f"{sum(d <= BOUNDARY_TOLERANCE_G for d in off)} within {BOUNDARY_TOLERANCE_G:g} g; "
                         + ", ".join(f"{fn:g} Hz {k:g} s {f if f is not None else float('nan'):.3f}/{w if w is not None else float('nan'):.3f}"
                                     for fn, k, f, w in lines)),
    ]


def _usable() -> float:
    from drivers.rigconfig import DEFAULT_RIG, load_rig

    m = load_rig(DEFAULT_RIG).mechanics
    return m.travel_between_switches_m - 2.0 * m.travel_margin_m


def report(runs: list[tuple[Any, list[Played]]], plants: tuple[tuple[float, ...], ...]) -> str:
    lines = []
    for truth, (model, ms) in zip(plants, runs):
        lines.append(f"hidden {truth} -> identified {model.describe() if model is not None else 'not identified'}")
        for m in ms:
            if m.refused is not None:
                lines.append(f"  {m.label:<46} refused: {m.refused[:90]}")
                continue
            e, r = m.true, m.rounded
            lines.append(f"  {m.label:<46} PGA {e['pga']:+6.1%} PGV {e['pgv']:+6.1%} PGD {e['pgd']:+6.1%} "
                         f"{'ok  ' if m.within(e) else 'MISS'} pred {m.predicted_pga:+6.1%}"
                         + (f" LOST {m.lost}" if m.lost else "")
                         + (f" | rounded PGA {r['pga']:+6.1%} PGV {r['pgv']:+6.1%} PGD {r['pgd']:+6.1%}" if r else ""))
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover - a documented command
    import sys

    q = "--quick" in sys.argv
    reqs_ = requests(q, _usable())
    plants_ = PLANTS[:1] if q else PLANTS
    runs_ = [run_plant(t, reqs_) for t in plants_]
    print(report(runs_, plants_))
    print(summary(runs_))
