"""`shakebot`: the argparse front door. With no subcommand it opens the console on the rig."""

from __future__ import annotations

import argparse
import importlib
import sys

from shakebot_tui import __version__

# CLI word -> module under shakebot_tui.commands, in help order. Only the chosen command's module
# is imported (so the console starts fast); --help imports them all.
COMMANDS = {"console": "console", "plan": "plan", "run-motion": "run_motion", "run": "run",
            "calibrate": "calibrate", "analyze": "analyze", "bench": "bench", "doctor": "doctor",
            "projector": "projector"}


def build_parser(only: str | None = None) -> tuple[argparse.ArgumentParser, dict]:
    parser = argparse.ArgumentParser(
        prog="shakebot",
        description="Console for the Shakebot robotic shake table. With no command, opens the console "
                    "on the rig (the simulated table by default).",
    )
    parser.add_argument("--version", action="version", version=f"shakebot {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    mods = {}
    for word, name in COMMANDS.items():
        if only is not None and word != only:
            continue
        mod = importlib.import_module(f"shakebot_tui.commands.{name}")
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        mods[mod.NAME] = mod
    _one_line_errors_everywhere(parser)
    return parser, mods


def _one_line_errors_everywhere(parser: argparse.ArgumentParser) -> None:
    """Bad arguments exit 1 with one line on every (sub)parser: status 2 means 'outside the
    envelope' or 'a fault stopped the run' in this CLI."""
    from shakebot_tui.commands._args import one_line_errors

    one_line_errors(parser)
    for action in parser._actions:  # noqa: SLF001 - argparse keeps subparsers only here
        if isinstance(action, argparse._SubParsersAction):  # noqa: SLF001
            for child in action.choices.values():
                _one_line_errors_everywhere(child)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    first = argv[0] if argv else None
    if first in COMMANDS:
        only = first
    elif (first is None or first.startswith("-")) and not {"-h", "--help", "--version"} & set(argv):
        only = "console"  # plain `shakebot [--rig FILE ...]` opens the console
        argv = ["console", *argv]
    else:
        only = None
    parser, mods = build_parser(only)
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    return int(mods[args.command].run(args) or 0)


if __name__ == "__main__":
    raise SystemExit(main())
