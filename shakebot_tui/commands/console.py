"""`shakebot` / `shakebot console`: the operator console on the rig (the simulated table by default)."""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

NAME = "console"
HELP = "open the operator console (default when no command is given)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--rig", metavar="FILE", default=None,
                        help="rig TOML (default: profiles/rig-sim.toml, the simulated table)")
    parser.add_argument("--data", metavar="DIR", default=None,
                        help="data folder for sessions and calibrations (default: $SHAKEBOT_DATA or "
                             "~/.local/share/shakebot)")
    parser.add_argument("--profile", metavar="FILE", default=None,
                        help="open on this experiment profile (replay) or lesson (classroom)")
    parser.add_argument("--fast", action="store_true",
                        help="simulated rig only: run the simulation faster than real time")


def _load_calibration(data_dir: Path, rig_name: str):
    from shakebot_tui.calibration.record import load_latest

    try:
        return load_latest(data_dir, rig_name)
    except Exception as exc:  # noqa: BLE001 - a bad record must not stop the console
        print(f"shakebot: ignoring the saved calibration: {exc}", file=sys.stderr)
        return None


def run(args: argparse.Namespace) -> int:
    from drivers.base import DriverError
    from drivers.rig import build_rig
    from drivers.rigconfig import load_rig
    from drivers.validate import ConfigError
    from shakebot_tui.engine.api import Engine
    from shakebot_tui.storage.paths import default_data_dir

    try:
        cfg = load_rig(args.rig)
    except ConfigError as exc:
        print(f"shakebot: {exc}", file=sys.stderr)
        return 1
    data_dir = Path(args.data).expanduser() if args.data else default_data_dir()
    try:
        data_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f"shakebot: cannot use the data folder {data_dir}: {exc}", file=sys.stderr)
        return 1
    if args.fast and not cfg.simulated:
        print("shakebot: --fast only applies to a simulated rig", file=sys.stderr)
        return 1

    from shakebot_tui.ui.app import ShakebotApp

    def connect():
        """Open the rig and its engine (runs on a worker thread while the first screen is up)."""
        try:
            rig = build_rig(cfg, realtime=(not args.fast) if cfg.simulated else None)
        except (DriverError, ConfigError, OSError) as exc:
            raise RuntimeError(f"cannot open the rig: {exc}") from exc
        try:
            engine = Engine(rig, data_dir=data_dir, session_name="console", calibration=calibration)
        except BaseException:
            rig.close()
            raise
        return rig, engine

    start_screen, start_profile = "home", None
    if getattr(args, "profile", None):
        from shakebot_tui.experiments.profile import load_profile

        try:
            prof = load_profile(args.profile)
        except ConfigError as exc:
            print(f"shakebot: {exc}", file=sys.stderr)
            return 1
        start_screen = "classroom" if prof.kind == "lesson" else "profile"
        start_profile = Path(args.profile).resolve()
    calibration = _load_calibration(data_dir, cfg.name)
    app = ShakebotApp(None, None, data_dir=data_dir, calibration=calibration, config=cfg,
                      connect=connect, start_screen=start_screen, start_profile=start_profile,
                      make_engine=lambda **kw: Engine(app.rig, data_dir=data_dir, **kw))

    got_signal: list[int] = []

    def stop(signum, _frame) -> None:  # SSH drop / kill: stop the motor before anything else
        got_signal.append(signum)
        try:
            app.stop_motion(f"signal {signal.Signals(signum).name}")
        finally:
            app.exit()

    for sig in (signal.SIGHUP, signal.SIGTERM):
        try:
            signal.signal(sig, stop)
        except (ValueError, OSError):
            pass
    try:
        app.run()
    finally:
        app.release()
    if app.connect_error:
        print(f"shakebot: {app.connect_error}", file=sys.stderr)
        return 1
    return 128 + got_signal[0] if got_signal else 0  # the shell's convention, as run-motion does
