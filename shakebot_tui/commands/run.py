"""`shakebot run PROFILE`: replay an experiment or lesson profile on the rig.

    shakebot run profiles/pbr-grid.toml --headless [--responses FILE] [--json]

Headless on the simulated rig the simulated specimen answers each trial (or --responses FILE gives
the answers in order); on a real rig headless needs --responses. Without --headless the console
opens on the profile and asks the operator after every trial.
Motions the engine would refuse (outside the envelope; predicted to miss the fidelity tolerance
without --accept-miss or the profile's accept_miss = true; anything predicted to miss with --strict)
are not played, and listed with why; an adaptive line goes on below (or above) a refused PGA.
Exit status: 0 the plan ran, 1 bad input (including an uncalibrated rig without --accept-nominal),
2 a fault stopped the run or every motion was refused.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any, Callable

from shakebot_tui.commands._args import add_clock_flags, add_fidelity_flags, check_data_dir, one_line_errors

NAME = "run"
HELP = "replay an experiment or lesson profile (TOML) on the rig"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    one_line_errors(parser)
    parser.add_argument("profile", metavar="PROFILE", help="experiment or lesson profile (.toml)")
    parser.add_argument("--rig", default=None, metavar="FILE", help="rig TOML (default: the simulated rig)")
    parser.add_argument("--data", default=None, metavar="DIR", help="data folder (default: the per-user folder)")
    parser.add_argument("--session", default=None, metavar="NAME",
                        help="session name (default: the profile's name; an existing one is resumed)")
    parser.add_argument("--headless", action="store_true", help="run without the console")
    parser.add_argument("--responses", default=None, metavar="FILE",
                        help="responses in trial order, one per line (toppled/balanced, 1/0, yes/no)")
    parser.add_argument("--accept-nominal", action="store_true",
                        help="run on nominal calibration values if the rig was never calibrated")
    add_fidelity_flags(parser)
    add_clock_flags(parser, console=False)
    parser.add_argument("--json", action="store_true", help="print the run summary as JSON")
    again = parser.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true",
                       help="the session already holds trials of this profile: play only the rest")
    again.add_argument("--new-session", action="store_true",
                       help="start a new session even if one of this name holds trials")


def _err(msg: str) -> int:
    print(f"shakebot run: error: {msg}", file=sys.stderr)
    return 1


def run(args: argparse.Namespace) -> int:
    from drivers.rigconfig import load_rig
    from drivers.validate import ConfigError
    from shakebot_tui.experiments.profile import load_profile

    try:
        profile = load_profile(args.profile)
        cfg = load_rig(args.rig)
    except ConfigError as exc:
        return _err(str(exc))
    if not args.headless:
        from shakebot_tui.commands import console

        # the console plays the profile screen by screen and asks the operator after every trial
        ns = argparse.Namespace(rig=args.rig, data=args.data, fast=bool(args.fast), profile=args.profile)
        return console.run(ns)
    if not cfg.simulated and not args.responses:
        return _err("a real rig cannot see the specimen: give --responses FILE or run without --headless")
    return _headless(args, profile, cfg)


def _calibration_kw(cal: Any) -> dict[str, Any]:
    """run_profile's calibration arguments (nominal values without a record)."""
    return {"gamma": getattr(cal, "gamma", 1.0), "dynamics": getattr(cal, "dynamics", None), "calibration": cal}


def _headless(args: argparse.Namespace, profile, cfg) -> int:
    from drivers.rig import build_rig
    from shakebot_tui.engine import signals
    from shakebot_tui.engine.api import Engine
    from shakebot_tui.experiments.resume import ResumeError
    from shakebot_tui.experiments.runner import RunError, file_responder, run_profile, simulated_responder
    from shakebot_tui.storage.paths import default_data_dir

    try:
        responder = file_responder(args.responses) if args.responses else simulated_responder
    except (OSError, ValueError) as exc:
        return _err(f"--responses: {exc}")
    try:
        data = check_data_dir(Path(args.data) if args.data else default_data_dir())
    except ValueError as exc:
        return _err(str(exc))
    try:
        rig = build_rig(cfg, realtime=bool(args.realtime) if cfg.simulated else None)
    except Exception as exc:  # noqa: BLE001 - a device that cannot start: one line, exit 1
        return _err(f"cannot build the rig: {exc}")
    say = (lambda s: print(s, file=sys.stderr, flush=True))
    try:
        cal, why = _calibration(data, cfg, args, say)
        if why:
            return _err(why)
        name = args.session or profile.name
        refusal = _session_in_use(data, name, args)
        if refusal:
            return _err(refusal)
        try:
            engine = Engine(rig, data_dir=data, session_name=name, calibration=cal, new_session=args.new_session,
                            profile={"name": profile.name, "source": profile.source, "kind": profile.kind})
        except (OSError, ValueError) as exc:   # the session cannot be created or opened
            return _err(f"cannot open the session: {exc}")
        restore = signals.install(engine)
        try:
            engine.start()
            say(f"session {engine.session.path}")
            pause = (lambda s: time.sleep(s)) if (args.realtime or not cfg.simulated) else None
            try:
                result = run_profile(engine, cfg, profile, responder=responder,
                                     accept_nominal=args.accept_nominal, accept_miss=args.accept_miss,
                                     strict=args.strict, log=say, pause=pause,
                                     resume=args.resume, **_calibration_kw(cal))
            except RunError as exc:  # homing failed, the engine stopped: a fault, not bad input
                _err(str(exc))
                return 2
            except ResumeError as exc:   # nothing moved: the session holds another experiment
                return _err(str(exc))
        finally:
            engine.shutdown()
            restore()
    finally:
        rig.close()
    return _report(args, responder, result, say)


def _calibration(data: Path, cfg: Any, args: argparse.Namespace, say: Callable[[str], None]) -> tuple[Any, str | None]:
    """(the rig's calibration or None, why the run may not start): a record that cannot be read,
    or none without --accept-nominal; a step scaled to a new microstep setting is said."""
    from shakebot_tui.calibration.record import load_latest, rescale_note

    try:
        cal = load_latest(data, cfg.name, cfg)
    except ValueError as exc:
        return None, f"the rig's calibration cannot be read: {exc}"
    if rescale_note(cal):
        say(f"warning: {rescale_note(cal)}")
    if (cal is None or cal.nominal) and not args.accept_nominal:
        return None, (f"the rig {cfg.name!r} has no calibration in {data}: run `shakebot calibrate` first, or "
                      f"pass --accept-nominal to run on nominal values (recorded in every trial row)")
    return cal, None


def _session_in_use(data: Path, name: str, args: argparse.Namespace) -> str | None:
    """Why the run may not go into the session called `name` (None: it may): one that already
    holds trials is resumed only with --resume, or left alone with --new-session."""
    from shakebot_tui.storage.session import Session, read_trials

    found = Session.find(data, name)
    if found is None or args.resume or args.new_session:
        return None
    n = len(read_trials(found))
    if not n:
        return None
    return (f"the session {name!r} ({found}) already holds {n} trial(s): pass --resume to play only the "
            f"profile's motions it does not hold yet, or --new-session to start again in a new session")


def _report(args: argparse.Namespace, responder: Any, result: Any, say: Callable[[str], None]) -> int:
    """Print the run's summary (JSON or a table); the exit status."""
    given = getattr(responder, "count", None)
    if given is not None and given != len(result.rows):
        say(f"warning: --responses {args.responses} holds {given} answers for {len(result.rows)} trials played "
            f"(refused motions take no answer); check that each trial got its own")
    if args.json:
        print(json.dumps(result.as_dict()))
    else:
        _print(result)
    if result.fault is None and not result.rows and result.refused:
        say("nothing was played: every motion was refused")
        return 2
    return 0 if result.fault is None else 2


def _cell(v) -> str:
    """A number with 3 decimals; '-' when the row has none (never a made-up 0.000)."""
    return "-" if v is None or v == "" else f"{float(v):.3f}"


def _print(result) -> None:
    from rich.console import Console
    from rich.table import Table

    con = Console()
    t = Table(title=f"session {result.session_dir.name}")
    for c in ("trial", "motion", "pga_g", "pgv_pga_s", "achieved_pga_g", "response", "outcome"):
        t.add_column(c)
    for r in result.rows:
        motion = r.get("record") or "pulse"
        pga = r.get("pga_g") if r.get("pga_g") is not None else r.get("desired_pga_g")  # records: as planned
        t.add_row(str(r.get("trial")), str(motion), _cell(pga), _cell(r.get("pgv_pga_s")),
                  _cell(r.get("achieved_pga_g")), str(r.get("response")), str(r.get("outcome")))
    con.print(t)
    for line in result.lines:
        b = "none in range" if line.boundary_g is None else f"{line.boundary_g:.3f} g"
        con.print(f"PGV/PGA {line.pgv_pga_s:g} s: boundary {b} after {line.trials} trials ({line.reason})")
    for m, why in result.refused:
        con.print(f"[yellow]refused[/] {m}: {why}")
    if result.fault:
        con.print(f"[red]stopped:[/] {result.fault}")
    if result.saved_profile:
        con.print(f"replay profile saved: {result.saved_profile}")
