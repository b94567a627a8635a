"""`shakebot` / `shakebot console`: the operator console on the rig (the simulated table by default)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Callable

from shakebot_tui.commands import hangup
from shakebot_tui.commands._args import add_clock_flags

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
    add_clock_flags(parser, console=True)


def _load_calibration(data_dir: Path, cfg: Any):
    from shakebot_tui.calibration.record import load_latest, rescale_note

    try:
        rec = load_latest(data_dir, cfg.name, cfg)
    except Exception as exc:  # noqa: BLE001 - a bad record must not stop the console
        print(f"shakebot: ignoring the saved calibration: {exc}", file=sys.stderr)
        return None
    note = rescale_note(rec)
    if note:
        print(f"shakebot: warning: {note}", file=sys.stderr)
    return rec


class _SetupError(Exception):
    """The console cannot start: the message says why (printed as `shakebot: <message>`)."""


def _rig_and_data(args: argparse.Namespace) -> tuple[Any, Path]:
    """The rig config and the data folder (created if needed) the console runs with."""
    from drivers.rigconfig import load_rig
    from drivers.validate import ConfigError
    from shakebot_tui.storage.paths import default_data_dir

    try:
        cfg = load_rig(args.rig)
    except ConfigError as exc:
        raise _SetupError(str(exc)) from exc
    from shakebot_tui.storage.space import DataFolderError, check_data_folder, write_error_text

    data_dir = Path(args.data).expanduser() if args.data else default_data_dir()
    try:
        data_dir = check_data_folder(data_dir)
        data_dir.mkdir(parents=True, exist_ok=True)
    except DataFolderError as exc:
        raise _SetupError(str(exc)) from exc
    except OSError as exc:
        raise _SetupError(f"cannot use the data folder {data_dir}: {write_error_text(exc)}") from exc
    if args.fast and not cfg.simulated:
        raise _SetupError("--fast only applies to a simulated rig")
    return cfg, data_dir


def _start(args: argparse.Namespace) -> tuple[str, Path | None]:
    """The first screen and the profile it opens: home, or the --profile's profile / classroom."""
    if not getattr(args, "profile", None):
        return "home", None
    from drivers.validate import ConfigError
    from shakebot_tui.experiments.profile import load_profile

    try:
        prof = load_profile(args.profile)
    except ConfigError as exc:
        raise _SetupError(str(exc)) from exc
    return ("classroom" if prof.kind == "lesson" else "profile"), Path(args.profile).resolve()


def _connector(cfg: Any, fast: bool, data_dir: Path, calibration: Any) -> Callable[[], tuple[Any, Any]]:
    """The function that opens the rig and its engine (the app runs it on a worker thread while
    the first screen is up)."""
    from drivers.base import DriverError
    from drivers.rig import build_rig
    from drivers.validate import ConfigError
    from shakebot_tui.engine.api import Engine

    def connect() -> tuple[Any, Any]:
        try:
            rig = build_rig(cfg, realtime=(not fast) if cfg.simulated else None)
        except (DriverError, ConfigError, OSError) as exc:
            raise RuntimeError(f"cannot open the rig: {exc}") from exc
        try:
            engine = Engine(rig, data_dir=data_dir, session_name="console", calibration=calibration)
        except BaseException:
            rig.close()
            raise
        return rig, engine

    return connect


def run(args: argparse.Namespace) -> int:
    from shakebot_tui.engine.api import Engine

    try:
        cfg, data_dir = _rig_and_data(args)
        from shakebot_tui.ui import pollrate
        from shakebot_tui.ui.app import ShakebotApp

        start_screen, start_profile = _start(args)
    except _SetupError as exc:
        print(f"shakebot: {exc}", file=sys.stderr)
        return 1
    calibration = _load_calibration(data_dir, cfg)
    app = ShakebotApp(None, None, data_dir=data_dir, calibration=calibration, config=cfg,
                      connect=_connector(cfg, args.fast, data_dir, calibration), start_screen=start_screen,
                      start_profile=start_profile, make_engine=lambda **kw: Engine(app.rig, data_dir=data_dir, **kw))
    if not args.fast:   # real time: hand the interpreter lock over often (see pollrate)
        sys.setswitchinterval(pollrate.SWITCH_INTERVAL_S)
    guard = hangup.ExitGuard(app.release)
    got_signal = hangup.install(app, guard)
    try:
        app.run()
    finally:
        guard.release()
    if app.connect_error:
        print(f"shakebot: {app.connect_error}", file=sys.stderr)
        return 1
    return 128 + got_signal[0] if got_signal else 0  # the shell's convention, as run-motion does
