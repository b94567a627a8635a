"""`shakebot plan`: turn a ground motion into a trajectory, check it against the rig's envelope
and compute its exact step schedule, without moving anything.

Exit status: 0 the envelope passes, 2 it does not (the plan is still printed), 1 bad input.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from drivers.validate import finite_number
from shakebot_tui.commands._args import (add_excitation_parsers, add_fidelity_flags, excitation_fields, excitation_flags,
                                         one_line_errors)
from shakebot_tui.motion.plan import Plan, merge_window_s, plan_motion
from shakebot_tui.motion.request import EXCITATION_KINDS, MotionRequest

NAME = "plan"
HELP = "Plan a cosine pulse or a recorded ground motion: envelope check and exact step schedule."

UNIT_CHOICES = ("g", "m/s2", "cm/s2")
GAMMA_RANGE = (0.5, 2.0)  # a calibrated velocity factor is within a few % of 1


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--specimen-mass", type=float, default=0.0, metavar="KG",
                   help="specimen mass on the bed, kg (lowers the allowed acceleration)")
    p.add_argument("--start", type=float, default=None, metavar="M",
                   help="bed position where the motion starts, m from the left switch "
                        "(default: the position that centres the motion)")
    p.add_argument("--rig", default=None, metavar="FILE", help="rig TOML (default: profiles/rig-sim.toml)")
    p.add_argument("--gamma", type=float, default=None,
                   help="velocity factor from calibration: commanded = gamma x desired (default: the "
                        "--calibration record's, else 1)")
    p.add_argument("--calibration", default=None, metavar="FILE.toml",
                   help="a calibration record: its gamma and identified plant (the drive is then the "
                        "compensated command, which the envelope judges); default: uncompensated")
    add_fidelity_flags(p, plays=False)
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.add_argument("--steps-out", default=None, metavar="FILE.csv",
                   help="write the step schedule as CSV: t_s,dir (one row per step)")
    one_line_errors(p)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from shakebot_tui.commands.plan_map import add_map_parser

    one_line_errors(parser)
    sub = parser.add_subparsers(dest="motion", metavar="MOTION")
    sub.required = True
    add_map_parser(sub, _common)
    pp = sub.add_parser("pulse", help="single-pulse cosine from PGA and PGV/PGA",
                        description="Single-pulse cosine d(t) = A - A cos(2 pi f t), f = 1/(2 pi PGV/PGA).")
    pp.add_argument("--pga", type=float, required=True, metavar="G", help="peak ground acceleration, g")
    pp.add_argument("--pgv-pga", type=float, required=True, metavar="S", help="PGV/PGA ratio, s")
    _common(pp)
    pr = sub.add_parser("record", help="recorded accelerogram (PEER .AT2, 1- or 2-column text/CSV)",
                        description="Recorded accelerogram: filtered, integrated to a trajectory that "
                                    "ends at rest where it started.")
    pr.add_argument("file", metavar="FILE", help="PEER .AT2, two-column (t, a) or one-column file")
    pr.add_argument("--units", choices=UNIT_CHOICES, default=None,
                    help="acceleration units of a text file (.AT2 files are in g)")
    pr.add_argument("--dt", type=float, default=None, metavar="S", help="sample interval of a one-column file, s")
    g = pr.add_mutually_exclusive_group()
    g.add_argument("--scale", type=float, default=1.0, metavar="X", help="amplitude scale (default 1)")
    g.add_argument("--fit", action="store_true", help="scale to the largest that fits the envelope (x 0.999, as the engine plays it)")
    pr.add_argument("--time-scale", type=float, default=1.0, metavar="LAMBDA",
                    help="similitude length scale of the model (model = LAMBDA x prototype, e.g. 0.1 "
                         "for 1:10): time x sqrt(LAMBDA), acceleration x 1")
    pr.add_argument("--lowpass", type=float, default=None, metavar="HZ", help="low-pass corner of the source record, Hz (default 20; "
                         "x 1/sqrt(LAMBDA) in model time)")
    pr.add_argument("--highpass", type=float, default=None, metavar="HZ",
                    help="velocity high-pass corner of the source record, Hz (default 0.1; "
                         "x 1/sqrt(LAMBDA) in model time)")
    _common(pr)
    add_excitation_parsers(sub, _common)


def _finite(name: str, v: float, *, lo: float = -math.inf, open_lo: bool = False) -> None:
    if v is not None:  # an option not given
        finite_number(name, v, lo, lo_open=open_lo)


@dataclass(frozen=True)
class _BeyondEngine:
    """A motion outside the engine's absurdity bounds (MotionRequest refuses it, e.g. PGV/PGA
    100 s): `shakebot plan` still says how far outside the rig it is; the engine would refuse it."""

    kind: str
    pga_g: float | None = None
    pgv_pga_s: float | None = None
    record_path: str | None = None
    units: str | None = None
    dt: float | None = None
    scale: float = 1.0
    fit: bool = False
    time_scale: float = 1.0
    drive_path: str | None = None
    freq_hz: float | None = None
    freq_end_hz: float | None = None
    duration_s: float | None = None
    seed: int = 0

    def describe(self) -> str:
        # the same fields as a MotionRequest, so the same words
        return MotionRequest.describe(self)  # type: ignore[arg-type]


def _request(args) -> tuple[Any, str | None]:
    """(the motion request for the arguments, None) - or, for numbers the engine refuses as
    absurd but the maths can plan, (a _BeyondEngine, the engine's message). Messages name the flag."""
    from shakebot_tui.motion import processing

    if args.motion in EXCITATION_KINDS:   # no beyond-the-engine planning: the maths checks the same bounds
        fields: dict[str, Any] = excitation_fields(args.motion, args)
        try:
            return MotionRequest(**fields), None
        except ValueError as exc:
            raise ValueError(excitation_flags(str(exc))) from None
    elif args.motion == "pulse":
        _finite("--pga", args.pga, lo=0.0, open_lo=True)
        _finite("--pgv-pga", args.pgv_pga, lo=0.0, open_lo=True)
        fields = {"kind": "pulse", "pga_g": args.pga, "pgv_pga_s": args.pgv_pga}
    else:
        _finite("--dt", args.dt, lo=0.0, open_lo=True)
        _finite("--scale", args.scale)
        if abs(args.scale) > processing.SCALE_MAX:
            raise ValueError(f"--scale = {args.scale!r}: must be within +/-{processing.SCALE_MAX:g}")
        _finite("--time-scale", args.time_scale, lo=0.0, open_lo=True)
        _finite("--lowpass", args.lowpass, lo=0.0, open_lo=True)
        _finite("--highpass", args.highpass, lo=0.0, open_lo=True)
        fields = {"kind": "record", "record_path": str(args.file), "units": args.units, "dt": args.dt,
                  "scale": 1.0 if args.fit else args.scale, "fit": bool(args.fit), "time_scale": args.time_scale}
    try:
        return MotionRequest(**fields), None
    except ValueError as exc:
        return _BeyondEngine(**fields), str(exc)


def _steps(p: Plan) -> dict:
    """Step counts, peak step rate and the worst step error of the plan's schedule."""
    import numpy as np

    from shakebot_tui.motion.stepgen import max_step_error_m

    sched, step = p.schedule, p.mechanics.step_m
    if sched is None:
        return {"n_steps": int(round(p.steps_estimate or 0.0)), "net_steps": None,
                "max_step_rate_hz": p.gamma * p.desired.peak_velocity_mps / step, "max_step_error_m": None}
    same = np.nonzero(sched.dirs[1:] == sched.dirs[:-1])[0]
    gaps = np.diff(sched.times_s)
    rate = float(1.0 / np.min(gaps[same])) if same.size and np.min(gaps[same]) > 0 else 0.0
    return {"n_steps": len(sched), "net_steps": sched.net_steps, "max_step_rate_hz": rate,
            "max_step_error_m": max_step_error_m(sched, p.stepped, gamma=p.gamma)}


def _compensation(p) -> dict:
    """What is stepped and what the identified plant predicts the bed will do (peaks through the
    same zero-phase low-pass as the target's, so they compare like for like)."""
    import numpy as np

    from shakebot_tui.motion.dynamics import COMPARE_LOWPASS_HZ, predict, target_acceleration_on, zero_phase_lowpass

    c = p.commanded
    out: dict = {"identified": p.dynamics is not None, "lead_s": p.lead_s,
                 "model": p.dynamics.to_toml_dict() if p.dynamics is not None else None,
                 "commanded_pga_mps2": c.peak_acceleration_mps2, "commanded_pgv_mps": c.peak_velocity_mps,
                 "commanded_pgd_m": c.peak_displacement_m, "predicted": None,
                 "achievability": p.achievability.as_dict() if p.achievability is not None else None}
    if p.dynamics is not None:
        pm = predict(p.stepped, p.dynamics)
        pr = pm.peaks()
        fs = 1.0 / float(pm.t[1] - pm.t[0])
        tgt = zero_phase_lowpass(target_acceleration_on(pm.t, p.desired), fs, COMPARE_LOWPASS_HZ)
        out["predicted"] = {"pga_mps2": pr["pga_mps2"], "pgv_mps": pr["pgv_mps"], "pgd_m": pr["pgd_m"],
                            "target_pga_mps2": float(np.max(np.abs(tgt))), "lowpass_hz": COMPARE_LOWPASS_HZ}
    return out


def _record_fields(traj) -> dict:
    m = traj.meta
    return {"record": m["name"], "file": m["path"], "units": m["units"], "npts": m["source_npts"],
            "dt_s": m["source_dt_s"], "source_pga_mps2": m["source_pga_mps2"],
            "source_pgv_mps": m["source_pgv_mps"], "source_pgd_m": m["source_pgd_m"],
            "commanded_pga_mps2": traj.peak_acceleration_mps2, "commanded_pgv_mps": traj.peak_velocity_mps,
            "commanded_pgd_m": traj.peak_displacement_m, "scale": m.get("scale", 1.0),
            "time_scale": m["time_scale"], "lowpass_hz": m["lowpass_hz"], "highpass_hz": m["highpass_hz"]}


def _calibration(args) -> tuple[Any, float | None]:
    """(identified plant, calibrated step m) of the --calibration record (None, None without one);
    sets args.gamma from it when --gamma was not given."""
    cal = None
    if getattr(args, "calibration", None):
        from shakebot_tui.calibration.record import load as load_calibration

        cal = load_calibration(args.calibration)
    if args.gamma is None:
        args.gamma = cal.gamma if cal is not None else 1.0
    return (cal.dynamics, float(cal.step_m)) if cal is not None else (None, None)


def plan(args) -> tuple[dict, object, object]:
    """The plan (motion.plan.plan_motion, as the engine plans it) as a JSON-ready dict, plus
    (desired trajectory, step schedule or None)."""
    from drivers.rigconfig import load_rig

    _finite("--specimen-mass", args.specimen_mass, lo=0.0)
    _finite("--start", args.start)
    dynamics, cal_step = _calibration(args)
    if not (math.isfinite(args.gamma) and GAMMA_RANGE[0] <= args.gamma <= GAMMA_RANGE[1]):
        raise ValueError(f"--gamma = {args.gamma!r}: must be a velocity factor in "
                         f"[{GAMMA_RANGE[0]:g}, {GAMMA_RANGE[1]:g}]")
    rig = load_rig(args.rig)
    req, input_error = _request(args)
    p = plan_motion(req, rig, gamma=args.gamma, mass_kg=args.specimen_mass, start_m=args.start,
                    step_m=cal_step or rig.mechanics.step_m, merge_s=merge_window_s(rig),
                    lowpass_hz=getattr(args, "lowpass", None), highpass_hz=getattr(args, "highpass", None),
                    dynamics=dynamics, strict=bool(getattr(args, "strict", False)))
    refusal = p.refusal or (f"the engine refuses this request: {input_error}" if input_error else None)
    out = {
        "kind": p.desired.kind,
        "rig": rig.name,
        **_motion_fields(p, req, args),
        "start_m": p.start_m,
        "x_range_m": list(p.span_m),
        "specimen_mass_kg": args.specimen_mass,
        "gamma": args.gamma,
        "step_m": cal_step or rig.mechanics.step_m,
        **_steps(p),
        "steps_generated": p.schedule is not None,
        "envelope": {**p.envelope.as_dict(), "max_scale": p.max_scale if math.isfinite(p.max_scale) else None},
        "compensation": _compensation(p),
        "max_pga_g": p.max_pga_g,          # the largest desired PGA whose gamma x motion fits
        "ok": refusal is None,             # the engine would play it
        "refusal": refusal,                # else the engine's reason
        "needs_acceptance": p.needs_acceptance and refusal is None,   # played once the miss is accepted
        "miss": p.miss,                    # the predicted miss in words (None: within or not predicted)
        "remedies": _remedies(p, rig, cal_step or rig.mechanics.step_m),
    }
    return out, p.desired, p.schedule


def _remedies(p: Plan, rig: Any, step_m: float) -> list[str]:
    """What would do better than a predicted miss (motion.remedies), best first; [] without one."""
    from shakebot_tui.motion.remedies import remedies

    return remedies(p, rig, step_m=step_m) if p.miss is not None and p.ok else []


def _motion_fields(p: Plan, req: Any, args: Any) -> dict:
    """The motion's own figures: what was asked (per kind), amplitude, frequency, duration, peaks."""
    traj = p.desired
    m = traj.meta
    if traj.kind == "pulse":
        amp, freq = m["amplitude_m"], m["frequency_hz"]
        pga, pgv = m["pga_mps2"], m["pgv_mps"]
        extra: dict = {"pga_g": m["pga_g"], "pgv_pga_s": m["pgv_pga_s"]}
    elif traj.kind in EXCITATION_KINDS:
        pga, pgv = traj.peak_acceleration_mps2, traj.peak_velocity_mps
        amp, freq = 0.5 * (traj.x_max - traj.x_min), float(req.freq_hz or 0.0)
        extra = {"pga_g": req.pga_g, "freq_hz": req.freq_hz, "freq_end_hz": req.freq_end_hz,
                 "requested_duration_s": req.duration_s, **({"seed": req.seed} if traj.kind == "noise" else {})}
    else:
        pga, pgv = traj.peak_acceleration_mps2, traj.peak_velocity_mps
        amp = 0.5 * (traj.x_max - traj.x_min)
        freq = pga / (2 * math.pi * pgv) if pgv > 0 else 0.0  # equivalent pulse: f = 1/(2 pi PGV/PGA)
        extra = {**_record_fields(traj), "fit": bool(args.fit)}
    return {**extra, "amplitude_m": amp, "frequency_hz": freq, "duration_s": traj.duration_s, "pga_mps2": pga,
            "pgv_mps": pgv, "pgd_m": traj.peak_displacement_m, "peak_velocity_mps": traj.peak_velocity_mps,
            "peak_acceleration_mps2": traj.peak_acceleration_mps2}


def write_steps(path: str | Path, sched) -> None:
    """CSV `t_s,dir`, one row per step (times from the start of the motion), written atomically."""
    from shakebot_tui.storage.atomic import atomic_write_text

    p = Path(path)
    if p.is_dir():
        raise IsADirectoryError(21, "Is a directory")
    if not p.parent.is_dir():
        raise FileNotFoundError(2, "No such file or directory")
    text = "".join(f"{t:.9f},{int(d)}\n" for t, d in zip(sched.times_s.tolist(), sched.dirs.tolist()))
    atomic_write_text(p, "t_s,dir\n" + text)  # all or nothing: never half a schedule for a step driver


def _table(out: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    t = Table(title=f"shakebot plan: {out['kind']}" + (f" {out['record']}" if "record" in out else ""),
              show_header=False)
    t.add_column("quantity")
    t.add_column("value", justify="right")
    mm = 1e3
    if out["kind"] == "pulse":
        t.add_row("PGA / PGV/PGA", f"{out['pga_g']:.3g} g / {out['pgv_pga_s']:.3g} s")
    elif out["kind"] in EXCITATION_KINDS:
        band = f"{out['freq_hz']:g} Hz" + (f" - {out['freq_end_hz']:g} Hz" if out.get("freq_end_hz") else "")
        t.add_row("asked: amplitude / band", f"{out['pga_g']:.3g} g / {band}"
                  + (f" (seed {out['seed']})" if "seed" in out else ""))
    else:
        t.add_row("source PGA / PGV / PGD", f"{out['source_pga_mps2']:.3f} m/s^2 / "
                  f"{out['source_pgv_mps']:.3f} m/s / {out['source_pgd_m'] * mm:.1f} mm")
        t.add_row("scale / time scale", f"{out['scale']:.4g} / {out['time_scale']:.4g}"
                  + (" (fit)" if out.get("fit") else ""))
    t.add_row("amplitude / frequency", f"{out['amplitude_m'] * mm:.3f} mm / {out['frequency_hz']:.4g} Hz")
    t.add_row("duration", f"{out['duration_s']:.3f} s")
    t.add_row("PGA / PGV / PGD (commanded)", f"{out['pga_mps2']:.3f} m/s^2 / {out['pgv_mps']:.4f} m/s / "
              f"{out['pgd_m'] * mm:.2f} mm")
    t.add_row("start -> range", f"{out['start_m'] * mm:.1f} mm -> [{out['x_range_m'][0] * mm:.1f}, "
              f"{out['x_range_m'][1] * mm:.1f}] mm")
    t.add_row("steps (step size)", f"{out['n_steps']} ({out['step_m'] * 1e6:.2f} um)"
              + ("" if out["steps_generated"] else " (estimate; not generated)"))
    t.add_row("max step rate", f"{out['max_step_rate_hz']:.0f} steps/s")
    if out["max_step_error_m"] is not None:
        t.add_row("max step error", f"{out['max_step_error_m'] * 1e6:.2f} um")
    env = out["envelope"]
    ms = env["max_scale"]
    t.add_row("envelope", ("[green]OK[/]" if env["ok"] else "[red]FAILS[/]")
              + (f" (max scale {ms:.3g}x)" if ms is not None else ""))
    for v in env["violations"]:
        t.add_row("", f"[red]{v['message']}[/]")
    ach = out["compensation"]["achievability"]
    if ach is not None:
        tol = ach["tolerance"]
        t.add_row("predicted (25 Hz)", ("[green]" if ach["within"] else "[yellow]")
                  + f"PGA {ach['pga_error']:+.1%}, PGV {ach['pgv_error']:+.1%}, PGD {ach['pgd_error']:+.1%}, "
                  f"RMS {ach['rms_error']:.1%}[/] (tolerance {tol['pga']:.0%} / {tol['pgv']:.0%} / {tol['pgd']:.0%})")
    if env["ok"] and out["refusal"]:
        t.add_row("engine", f"[red]{out['refusal']}[/]")
    elif out["needs_acceptance"]:
        t.add_row("engine", f"[yellow]{out['miss']}: played once accepted (console confirmation, "
                  f"--accept-miss, a profile's accept_miss = true)[/]")
    for i, r in enumerate(out["remedies"]):
        t.add_row("to do better" if i == 0 else "", r)
    Console(file=sys.stdout).print(t)  # the terminal's width (80 columns over SSH)


def run(args) -> int:
    from drivers.validate import ConfigError
    from shakebot_tui.motion.records import RecordError

    if args.motion == "map":
        from shakebot_tui.commands.plan_map import run_map

        try:
            return run_map(args, _calibration(args))
        except (ConfigError, ValueError) as exc:
            print(f"shakebot plan map: error: {exc}", file=sys.stderr)
            return 1
        except OSError as exc:
            print(f"shakebot plan map: error: cannot write: {exc.strerror or exc}", file=sys.stderr)
            return 1
    try:
        out, traj, sched = plan(args)
        if args.steps_out and sched is None:
            print(f"shakebot plan: steps not written to {args.steps_out}: the motion is far outside "
                  f"the envelope ({out['n_steps']:.3g} steps)", file=sys.stderr)
        elif args.steps_out:
            write_steps(args.steps_out, sched)
    except (ConfigError, RecordError, ValueError) as exc:
        print(f"shakebot plan: error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        print(f"shakebot plan: error: cannot write {args.steps_out}: {exc.strerror or exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        _table(out)
    return 0 if out["ok"] else 2
