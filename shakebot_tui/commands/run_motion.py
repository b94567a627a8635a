"""`shakebot run-motion`: run ONE ground motion on the rig headless and print its trial row.

    shakebot run-motion pulse --pga 0.3 --pgv-pga 0.1 [--specimen-mass 0.5] [--json]
    shakebot run-motion record FILE [--scale X | --fit] [--time-scale L] [--units g] [--dt S]
    ... --iterate N   play, measure, correct the drive through the identified plant, up to N passes

It builds the rig (the simulated table by default, on its fast clock unless --realtime), starts the
engine, homes, runs the trial (preflight, move, baseline, motion, settle, return), records the
simulated specimen's response when the rig has one, and prints the row that is in trials.csv.
Exit status: 0 completed, 1 bad input or refused (nothing moved; also a data folder that is a file,
read-only or too full), 2 the trial was aborted by a fault or a file of it could not be saved (the
row's `lost` says which), 3 (--iterate) every pass completed but none reached the tolerance.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from shakebot_tui.commands._args import (add_clock_flags, add_excitation_parsers, add_fidelity_flags,
                                         check_data_dir, excitation_fields, excitation_flags)

NAME = "run-motion"
HELP = "run one ground motion (cosine pulse, record, sine, sweep or noise) and print the trial row"


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--specimen", default="", metavar="NAME", help="specimen name for the row")
    p.add_argument("--specimen-mass", type=float, default=0.0, metavar="KG", help="specimen mass, kg (envelope)")
    p.add_argument("--yaw", type=float, default=0.0, metavar="DEG", help="specimen yaw on the bed, degrees")
    p.add_argument("--half-width", type=float, default=None, metavar="M", help="specimen half width b, m")
    p.add_argument("--half-height", type=float, default=None, metavar="M", help="specimen half height h, m")
    p.add_argument("--rig", default=None, metavar="FILE", help="rig TOML (default: the simulated rig)")
    p.add_argument("--data", default=None, metavar="DIR", help="data folder (default: the per-user folder)")
    p.add_argument("--session", default=None, metavar="NAME",
                   help="session name (an existing session of that name is resumed)")
    p.add_argument("--json", action="store_true", help="print the trial row as JSON")
    p.add_argument("--accept-nominal", action="store_true",
                   help="run on nominal calibration values if the rig was never calibrated")
    add_fidelity_flags(p)
    add_clock_flags(p, console=False)
    p.add_argument("--no-camera", action="store_true",
                   help="do not run the tag perception (no measured position / deviation interlock)")
    p.add_argument("--timeout", type=float, default=600.0, metavar="S", help="give up after S wall seconds")
    p.add_argument("--iterate", type=int, default=0, metavar="N",
                   help="drive iteration: up to N passes until PGA within 2 %% and RMS acceleration error "
                        "within 10 %% (each pass is a trial; use a glued or dummy specimen)")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="motion_kind", metavar="KIND", required=True)
    pp = sub.add_parser("pulse", help="single cosine pulse given PGA and PGV/PGA")
    pp.add_argument("--pga", type=float, required=True, metavar="G", help="peak ground acceleration, g")
    pp.add_argument("--pgv-pga", type=float, required=True, metavar="S", help="PGV/PGA, s")
    _common(pp)
    pr = sub.add_parser("record", help="an accelerogram file (PEER .AT2, one/two-column text/CSV)")
    pr.add_argument("file", metavar="FILE")
    pr.add_argument("--scale", type=float, default=1.0, metavar="X", help="amplitude scale (default 1)")
    pr.add_argument("--fit", action="store_true", help="scale to the largest that fits the rig "
                                                       "(instead of --scale)")
    pr.add_argument("--time-scale", type=float, default=1.0, metavar="L",
                    help="similitude factor lambda: time x sqrt(L), displacement x L (default 1)")
    pr.add_argument("--units", default=None, help="record units: g, m/s2, cm/s2 (columns files)")
    pr.add_argument("--dt", type=float, default=None, metavar="S", help="sample interval of a one-column file")
    _common(pr)
    add_excitation_parsers(sub, _common)


def _err(msg: str) -> int:
    print(f"shakebot run-motion: error: {msg}", file=sys.stderr)
    return 1


def _say(args: argparse.Namespace, msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


class _Failed(Exception):
    """The run cannot go on: the message is printed as the one-line error (exit status `code`:
    1 bad input / refused, 2 the engine faulted)."""

    def __init__(self, message: str, code: int = 1) -> None:
        super().__init__(message)
        self.code = code


def _requests(args: argparse.Namespace) -> tuple[Any, Any]:
    """The motion and specimen the flags ask for (ValueError naming the bad flag or file)."""
    from shakebot_tui.engine.api import MotionRequest, SpecimenInfo
    from shakebot_tui.motion.request import EXCITATION_KINDS

    if args.motion_kind in EXCITATION_KINDS:
        try:
            motion = MotionRequest(**excitation_fields(args.motion_kind, args))  # type: ignore[arg-type]
        except ValueError as exc:
            raise ValueError(excitation_flags(str(exc))) from None
    elif args.motion_kind == "pulse":
        motion = MotionRequest("pulse", pga_g=args.pga, pgv_pga_s=args.pgv_pga)
    else:
        motion = MotionRequest("record", record_path=args.file, units=args.units, dt=args.dt,
                               scale=args.scale, fit=args.fit, time_scale=args.time_scale)
        if not Path(args.file).is_file():
            raise ValueError(f"record file not found: {args.file}")
    return motion, SpecimenInfo(args.specimen, args.specimen_mass, args.yaw, args.half_width, args.half_height)


def _home(engine: Any, timeout_s: float) -> None:
    """Home the bed; _Failed with the engine's reason when homing fails or times out."""
    from shakebot_tui.engine.api import Home, HomingDone

    engine.submit(Home())
    events = _wait(engine, timeout_s)
    homed = [e for e in events if isinstance(e, HomingDone)]
    if not homed or not homed[-1].ok:
        why = homed[-1].message if homed else "the engine did not answer (timeout)"
        raise _Failed(f"homing failed: {why}")


def _run_trial(engine: Any, motion: Any, specimen: Any, args: argparse.Namespace,
               drive: Any = None) -> tuple[dict, Any]:
    """Submit the trial (with `drive` instead of the planner's, when given) and follow its events
    (reported on stderr) until it completes; returns its row and report. _Failed when it is
    refused, or does not finish within args.timeout wall s."""
    from shakebot_tui.engine.api import CommandFailed, Faulted, Refused, RunTrial, TrialCompleted, TrialStarted

    engine.submit(RunTrial(motion, specimen, accept_nominal=args.accept_nominal, drive=drive,
                           accept_miss=args.accept_miss or bool(args.iterate), strict=args.strict))
    deadline = time.monotonic() + args.timeout
    done: tuple[dict, Any] | None = None
    while done is None:
        for ev in engine.poll_events():
            if isinstance(ev, Refused):
                raise _Failed(f"trial refused: {ev.reason}")
            if isinstance(ev, CommandFailed):
                raise _Failed(f"the engine failed during the trial: {ev.reason}", code=2)
            if isinstance(ev, TrialStarted):
                _say(args, f"trial {ev.trial} started: {motion.describe()}")
            if isinstance(ev, Faulted):
                _say(args, f"FAULT {ev.fault.describe()}")
            if isinstance(ev, TrialCompleted):
                done = dict(ev.row), ev.report
        if done is None:
            if time.monotonic() > deadline or not engine.alive:
                raise _Failed("the trial did not finish (timeout)")
            time.sleep(0.01)
    return done


def _record_sim_response(engine: Any, row: dict, report: Any) -> None:
    """On a rig with a simulated specimen, record its toppled/balanced response in the row."""
    from shakebot_tui.engine.api import SetResponse

    sim_resp = (report or {}).get("specimen_response")
    if sim_resp in ("toppled", "balanced") and row["outcome"] == "completed":
        engine.submit(SetResponse(row["trial"], sim_resp))
        engine.wait_idle(10.0)
        row["response"] = sim_resp


def run(args: argparse.Namespace) -> int:
    from drivers.rig import build_rig
    from drivers.validate import ConfigError
    from shakebot_tui.engine import signals
    from shakebot_tui.engine.api import Engine
    from shakebot_tui.storage.paths import default_data_dir
    from shakebot_tui.storage.space import trial_bytes

    try:
        motion, specimen = _requests(args)
    except ValueError as exc:
        return _err(str(exc))
    if not (args.timeout > 0):
        return _err("--timeout must be > 0 s")
    try:   # the trial's own need is checked again once it is planned (engine preflight)
        data = check_data_dir(Path(args.data) if args.data else default_data_dir(),
                              need_bytes=trial_bytes(0.0) * max(1, args.iterate))
    except ValueError as exc:
        return _err(str(exc))
    try:
        rig = build_rig(args.rig, realtime=True if args.realtime else False)
    except (ConfigError, OSError) as exc:
        return _err(str(exc))
    except Exception as exc:  # noqa: BLE001 - a driver that cannot start: one line, exit 1
        return _err(f"cannot build the rig: {exc}")
    try:
        from shakebot_tui.calibration.record import load_latest

        try:
            cal = load_latest(data, rig.config.name, rig.config)
        except (ConfigError, ValueError) as exc:
            return _err(f"the rig's calibration cannot be read: {exc}")
        from shakebot_tui.calibration.record import rescale_note

        if rescale_note(cal):
            _say(args, f"warning: {rescale_note(cal)}")
        try:
            engine = Engine(rig, data_dir=data, session_name=args.session, calibration=cal,
                            use_camera=False if args.no_camera else None)
        except (OSError, ValueError) as exc:   # the session cannot be created or opened
            return _err(f"cannot open the session: {exc}")
        restore = signals.install(engine)
        try:
            engine.start()
            _say(args, f"session {engine.session.path}")
            _say(args, "homing ...")
            _home(engine, args.timeout)
            if args.iterate:
                return _iterate(engine, rig, cal, motion, specimen, args)
            row, report = _run_trial(engine, motion, specimen, args)
            _record_sim_response(engine, row, report)
        except _Failed as exc:
            _err(str(exc))
            return exc.code
        finally:
            engine.shutdown()
            restore()
    finally:
        rig.close()
    return _report(args, row)


def _report(args: argparse.Namespace, row: dict) -> int:
    """Print the row (JSON or a table); the exit status."""
    if args.json:
        print(json.dumps(row))
    else:
        _print_row(row)
    if row.get("lost"):
        _err(f"trial {row['trial']}: data NOT saved: {row['lost']}")
        return 2
    return 0 if row.get("outcome") == "completed" else 2


def _iterate(engine: Any, rig: Any, cal: Any, motion: Any, specimen: Any, args: argparse.Namespace) -> int:
    """--iterate N: the passes, a summary line each, and the last row (JSON: passes + verdict)."""
    from shakebot_tui.experiments.iterate import IterationError, iterate

    _say(args, "drive iteration: every pass shakes the bed; use a glued or dummy specimen")

    def one(drive: Any) -> dict | None:
        try:
            row, report = _run_trial(engine, motion, specimen, args, drive)
        except _Failed as exc:
            if drive is None or "refused" not in str(exc):
                raise
            _say(args, str(exc))
            return None                 # a corrected drive the rig refuses: the iteration backs off
        _record_sim_response(engine, row, report)
        return row

    try:
        res = iterate(one, motion, rig.config, cal, Path(engine.session.path), passes=args.iterate,
                      mass_kg=specimen.mass_kg, log=lambda s: _say(args, s))
    except IterationError as exc:
        return _err(str(exc))
    if args.json:
        print(json.dumps({"converged": res.converged, "reason": res.reason, "passes": res.summary(),
                          "row": res.rows[-1] if res.rows else None}))
    else:
        _say(args, res.reason)
        if res.rows:
            _print_row(res.rows[-1])
    last = res.rows[-1] if res.rows else {}
    return 0 if res.converged else (2 if last.get("outcome") != "completed" else 3)


def _wait(engine, timeout: float) -> list:
    engine.wait_idle(timeout)
    return engine.poll_events()


def _print_row(row: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    t = Table(title=f"trial {row.get('trial')}", show_header=False)
    t.add_column("field", style="bold")
    t.add_column("value")
    for k, v in row.items():
        t.add_row(k, "" if v is None else (f"{v:.6g}" if isinstance(v, float) else str(v)))
    Console().print(t)
