"""`shakebot calibrate [intrinsics|steps|sigma|gamma|identify|all]`: run calibration procedures
headless and save the rig's calibration record.

Exit status: 0 saved, 1 bad input or a refused result (nothing saved), 2 the rig faulted (a stuck
or missing limit switch, a homing timeout: nothing saved).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from shakebot_tui.commands._args import add_clock_flags, check_data_dir, one_line_errors

NAME = "calibrate"
HELP = ("Calibrate the rig: camera intrinsics, step size (homing, switch to switch), perception scale "
        "sigma, velocity factor gamma, the table's dynamics (identify: a sine sweep measured with the "
        "accelerometer, used to compensate every motion); saves a calibration record (TOML).")
MAX_SAMPLES = 500  # sigma positions / gamma moves (each takes about a second of table time)
MAX_VIEWS = 200   # rendered board views for the intrinsics


def add_arguments(p: argparse.ArgumentParser) -> None:
    one_line_errors(p)
    p.add_argument("what", nargs="?", default="all", choices=("intrinsics", "steps", "sigma", "gamma", "identify", "all"),
                   help="which calibration to run (default: all, in order)")
    p.add_argument("--rig", metavar="FILE", help="rig TOML (default: the simulated rig profiles/rig-sim.toml)")
    p.add_argument("--data", metavar="DIR", help="data folder (default: $SHAKEBOT_DATA or ~/.local/share/shakebot)")
    p.add_argument("--samples", type=int, default=10, metavar="N",
                   help="bed positions for sigma and moves for gamma (default 10, at least 6)")
    p.add_argument("--images", metavar="DIR", help="folder of chessboard/ChArUco images for the intrinsics")
    p.add_argument("--views", type=int, default=12, metavar="N",
                   help="simulated rig without --images: board views rendered for the intrinsics (default 12)")
    p.add_argument("--board", choices=("chessboard", "charuco"), default="chessboard",
                   help="board kind of --images (default chessboard)")
    p.add_argument("--pattern", default="9x6", metavar="COLSxROWS", help="inner corners of the board (default 9x6)")
    p.add_argument("--square-m", type=float, default=0.03, help="board square side, m (default 0.03)")
    p.add_argument("--travel-m", type=float, metavar="M",
                   help="measured distance between the switch trip points, m (default: from the rig file)")
    p.add_argument("--allow-nominal", action="store_true",
                   help="let sigma run on the nominal step size and gamma on the nominal sigma")
    p.add_argument("--seed", type=int, default=None, help="seed of the random positions and moves")
    add_clock_flags(p, console=False)
    p.add_argument("--json", action="store_true", help="print the result as JSON")


def _pattern(text: str) -> tuple[int, int]:
    try:
        c, r = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ValueError(f"--pattern {text!r}: must be COLSxROWS inner corners, e.g. 9x6") from None
    return c, r


def _summary(run) -> dict:
    rec = run.record
    out: dict = {"record": str(rec.path) if rec.path else None, "rig": rec.rig_name, "id": rec.id,
                 "measured": list(rec.measured)}
    if run.travel is not None:
        f = run.travel.fit()
        out["step_m"] = {"value": rec.step_m, "residuals_m": list(f.residuals), "rms_m": f.rms_m,
                         "samples": f.samples, "counts": list(run.travel.counts),
                         "travel_between_switches_m": run.travel.travel_m,
                         "corrected_counts": list(run.travel.corrected), "lag_s": run.travel.lag_s}
        cam = run.travel.camera
        out["step_m"]["travel_camera_m"] = None if cam is None else cam.camera_m
    else:
        out["step_m"] = {"value": rec.step_m, "measured": rec.step_fit is not None}
    out["warnings"] = list(run.warnings)
    for name, res, val, fit in (("sigma", run.sigma, rec.sigma, rec.sigma_fit),
                                ("gamma", run.gamma, rec.gamma, rec.gamma_fit)):
        if res is not None:
            f = res.fit()
            out[name] = {"value": val, "residuals_m": list(f.residuals), "rms_m": f.rms_m,
                         "samples": f.samples, "rejected": f.rejected}
            if name == "gamma":
                out[name]["gain"] = res.gain
        else:
            out[name] = {"value": val, "measured": fit is not None}
    dyn = rec.dynamics
    out["dynamics"] = None if dyn is None else {**dyn.to_toml_dict(), "measured": run.identify is not None}
    if run.intrinsics is not None:
        i = run.intrinsics
        out["intrinsics"] = {"K": [list(r) for r in i.fit.K], "dist": list(i.fit.dist), "rms_px": i.fit.rms_px,
                             "views": i.views_used, "views_given": i.views_given,
                             "per_view_rms_px": list(i.per_view_rms_px), "fx": i.fit.fx, "fy": i.fit.fy}
    elif rec.intrinsics is not None:
        out["intrinsics"] = {"fx": rec.intrinsics.fx, "fy": rec.intrinsics.fy, "rms_px": rec.intrinsics.rms_px,
                             "measured": True}
    else:
        out["intrinsics"] = None
    return out


def _print_text(result: Any) -> None:
    """The calibration's values in words (stdout)."""
    rec = result.record
    print(f"step_m  {rec.step_m * 1e6:.4f} um" + (f"   (RMS {result.travel.fit().rms_m * 1e6:.1f} um)"
                                                  if result.travel else "   (carried over)"))
    print(f"sigma   {rec.sigma:.5f}" + (f"   (RMS {result.sigma.rms_m * 1e6:.1f} um, {result.sigma.samples} "
                                         f"positions)" if result.sigma else "   (carried over)"))
    print(f"gamma   {rec.gamma:.5f}" + (f"   (RMS {result.gamma.rms_m * 1e6:.1f} um, {result.gamma.samples} "
                                         f"moves)" if result.gamma else "   (carried over)"))
    dyn = rec.dynamics
    print("plant   " + ("not identified (trials run uncompensated)" if dyn is None else
                        dyn.describe() + (f"; coherence {dyn.coherence:.3f} to {dyn.band_hz[1]:.0f} Hz, residual "
                                          f"{dyn.residual:.1%}" if result.identify else "   (carried over)")))
    if rec.intrinsics is not None:
        i = rec.intrinsics
        print(f"camera  fx {i.fx:.1f} px, fy {i.fy:.1f} px, RMS {i.rms_px:.3f} px over {i.views} views")
    cam = result.travel.camera if result.travel else None
    if cam is not None:
        print(f"travel  rig file {cam.file_m * 1e3:.2f} mm, camera {cam.camera_m * 1e3:.2f} mm "
              f"({cam.deviation * 100:+.3f} %)")
    print(f"saved   {rec.path}")


def run(args: argparse.Namespace) -> int:
    from drivers.rig import build_rig
    from drivers.rigconfig import load_rig
    from drivers.validate import ConfigError
    from shakebot_tui.calibration.errors import CalibrationError, HomingError
    from shakebot_tui.calibration.intrinsics import BoardSpec
    from shakebot_tui.calibration.procedures import CalibrationSettings, run_calibration
    from shakebot_tui.storage.paths import default_data_dir

    rig = None
    try:
        if not 1 <= args.samples <= MAX_SAMPLES:
            raise ValueError(f"--samples {args.samples}: must be a count in [1, {MAX_SAMPLES}]")
        if args.views is not None and not 1 <= args.views <= MAX_VIEWS:
            raise ValueError(f"--views {args.views}: must be a count in [1, {MAX_VIEWS}]")
        cfg = load_rig(args.rig)
        data = check_data_dir(Path(args.data) if args.data else default_data_dir())
        board = BoardSpec(kind=args.board, pattern_size=_pattern(args.pattern), square_m=args.square_m,
                          marker_m=0.7 * args.square_m)
        settings = CalibrationSettings(samples=args.samples, images=args.images, board=board if args.images else None,
                                       travel_m=args.travel_m, seed=args.seed, views=args.views,
                                       allow_nominal=args.allow_nominal)
        rig = build_rig(cfg, realtime=True if args.realtime else (False if cfg.simulated else None))

        def progress(frac: float, msg: str) -> None:
            if not args.json:
                print(f"[{frac * 100:5.1f} %] {msg}", file=sys.stderr)

        result = run_calibration(rig, args.what, data_dir=data, settings=settings, progress=progress)
    except (CalibrationError, ConfigError, ValueError, OSError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"shakebot calibrate: error: {msg}", file=sys.stderr)
        return 2 if isinstance(exc, HomingError) else 1
    except KeyboardInterrupt:
        print("shakebot calibrate: interrupted; motor stopped, nothing saved", file=sys.stderr)
        return 1
    finally:
        if rig is not None:
            rig.close()
    summary = _summary(result)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        _print_text(result)
    for w in result.warnings:
        print(f"shakebot calibrate: warning: {w}", file=sys.stderr)
    return 0
