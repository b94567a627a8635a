"""Argument-parsing helpers shared by the subcommands (not a command: cli.py lists its commands)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Callable


def one_line_errors(parser: argparse.ArgumentParser) -> None:
    """Bad arguments exit 1 with one line: argparse's own status 2 means 'outside the envelope'
    (plan) or 'a fault stopped the run' (run) in this CLI."""

    def error(message: str):  # noqa: ANN202 - argparse's hook
        print(f"{parser.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(1)

    parser.error = error  # type: ignore[method-assign]


CLOCK_RULE = ("the simulated rig runs in real time in the console (someone watches the bed) and on the fast "
              "virtual clock in headless commands (nobody does)")


def add_clock_flags(parser: argparse.ArgumentParser, *, console: bool) -> None:
    """--fast / --realtime on every command that opens a rig: one rule (CLOCK_RULE), the flag that
    is the command's default accepted too, so the same words work everywhere."""
    g = parser.add_mutually_exclusive_group()
    g.add_argument("--fast", action="store_true",
                   help=f"simulated rig: the fast virtual clock{'' if console else ' (the default here)'}; {CLOCK_RULE}")
    g.add_argument("--realtime", action="store_true",
                   help=f"simulated rig: real time{' (the default here)' if console else ''}")


def add_fidelity_flags(parser: argparse.ArgumentParser, *, plays: bool = True) -> None:
    """--accept-miss (commands that shake: play what the identified table is predicted to miss the
    tolerance by) and --strict (refuse it instead, as the rig's [fidelity] strict = true does)."""
    if plays:
        parser.add_argument("--accept-miss", action="store_true",
                            help="play a motion the identified table is predicted to miss the fidelity tolerance "
                                 "by (the prediction is printed and recorded in the row); without it such a "
                                 "motion is refused before anything moves")
    parser.add_argument("--strict", action="store_true",
                        help="refuse a motion predicted to miss the fidelity tolerance, even with --accept-miss "
                             "(as a rig file's [fidelity] strict = true does)")


def check_data_dir(path: Path, option: str = "--data", *, need_bytes: int = 0) -> Path:
    """`path` if it is (or can be created as) a writable folder with room for `need_bytes`, else
    ValueError naming it (storage.space). Checked before a command does any work."""
    from shakebot_tui.storage.space import check_data_folder

    return check_data_folder(path, need_bytes=need_bytes, option=option)


def add_excitation_parsers(sub: "argparse._SubParsersAction[argparse.ArgumentParser]",
                           common: Callable[[argparse.ArgumentParser], None]) -> None:
    """The `sine`, `sweep` and `noise` motions (motion.request), with `common` adding the
    command's own options to each."""
    specs = (("sine", "a sine at one frequency (whole cycles, faded in and out over two)"),
             ("sweep", "an exponential sine sweep (kept within the rig's velocity and travel at low frequency)"),
             ("noise", "band-limited random motion (kept within the rig's velocity and travel)"))
    for name, text in specs:
        p = sub.add_parser(name, help=text, description=text)
        p.add_argument("--pga", type=float, required=True, metavar="G", help="acceleration amplitude, g")
        if name == "sine":
            p.add_argument("--freq", type=float, required=True, metavar="HZ", help="frequency, Hz")
        else:
            p.add_argument("--f0", type=float, required=True, metavar="HZ", help="lowest frequency, Hz")
            p.add_argument("--f1", type=float, required=True, metavar="HZ", help="highest frequency, Hz")
        p.add_argument("--duration", type=float, required=True, metavar="S", help="length of the motion, s")
        if name == "noise":
            p.add_argument("--seed", type=int, default=0, help="which random realisation (default 0)")
        common(p)


def excitation_fields(kind: str, args: argparse.Namespace) -> dict[str, object]:
    """MotionRequest fields of a sine / sweep / noise from its arguments."""
    f0 = args.freq if kind == "sine" else args.f0
    out: dict[str, object] = {"kind": kind, "pga_g": args.pga, "freq_hz": f0, "duration_s": args.duration}
    if kind != "sine":
        out["freq_end_hz"] = args.f1
    if kind == "noise":
        out["seed"] = args.seed
    return out


def excitation_flags(message: str) -> str:
    """A MotionRequest message about an excitation in the command line's words (freq_hz -> --freq/--f0, ...)."""
    for field, flag in (("freq_end_hz", "--f1"), ("freq_hz", "--freq/--f0"), ("duration_s", "--duration"),
                        ("pga_g", "--pga"), ("seed", "--seed")):
        message = message.replace(field, flag)
    return message
