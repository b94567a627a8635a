"""`shakebot bench`: run the benchmarks (shakebot_tui.benchmarks.MODULES) and print a table."""

from __future__ import annotations

import importlib
import json
import os
import platform
import sys
import time

from shakebot_tui.commands._args import one_line_errors

NAME = "bench"
HELP = "Run the performance benchmarks (ratios against baselines measured in the same run)."


def add_arguments(parser) -> None:
    one_line_errors(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    parser.add_argument("--quick", action="store_true", help="short run (smaller inputs, fewer repeats)")
    parser.add_argument("--only", metavar="NAME", action="append",
                        help="run only this benchmark module (repeatable)")
    parser.add_argument("names", metavar="NAME", nargs="*",
                        help="benchmark modules to run, as --only does (e.g. `shakebot bench coverage`)")
    parser.add_argument("--markdown", action="store_true",
                        help="print the results as a Markdown table (for docs: no figure typed by hand)")


def machine_info() -> dict:
    import numpy
    import scipy

    return {
        "platform": platform.platform(),
        "machine": platform.machine(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
        "time": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }


def _modules(only: list[str] | None):
    from shakebot_tui.benchmarks import MODULES, module_name

    names = list(MODULES)
    if only:
        unknown = [n for n in only if n not in names]
        if unknown:
            raise ValueError(f"unknown benchmark {unknown[0]!r}: choose from {', '.join(names)}")
        names = [n for n in names if n in only]
    for name in names:
        yield name, importlib.import_module(module_name(name))


def _num(v):
    if v is None:
        return None
    v = float(v)
    return v if v == v and abs(v) != float("inf") else None


def _fmt(v) -> str:
    if v is None:
        return "-"
    v = float(v)
    if v == 0 or 1e-3 <= abs(v) < 1e6:
        return f"{v:,.4g}" if abs(v) < 1e4 else f"{v:,.0f}"
    return f"{v:.3e}"


def _ratio(v: float | None) -> str:
    if v is None:
        return "-"
    return f"{v:,.1f}x" if v >= 1 else f"{v:.2g}x"


def run(args) -> int:
    try:
        mods = list(_modules((args.only or []) + list(getattr(args, "names", []) or []) or None))
    except ValueError as exc:
        print(f"shakebot bench: {exc}", file=sys.stderr)
        return 1
    results = []
    for name, mod in mods:
        for r in mod.run(quick=args.quick):
            results.append(r)
    if args.json:
        rows = []
        for r in results:
            d = r.as_dict()
            for k in ("value", "baseline_value", "ratio"):
                d[k] = _num(d[k])
            rows.append(d)
        print(json.dumps({"machine": machine_info(), "quick": bool(args.quick), "benchmarks": rows},
                         indent=2))
        return 0
    if getattr(args, "markdown", False):
        print(markdown_table(results))
        return 0
    from rich.console import Console, JustifyMethod
    from rich.table import Table

    table = Table(title="shakebot bench" + (" (quick)" if args.quick else ""))
    columns: tuple[tuple[str, JustifyMethod], ...] = (("benchmark", "left"), ("value", "right"), ("unit", "left"),
                      ("baseline", "left"), ("baseline value", "right"), ("ratio", "right"),
                      ("note", "left"))
    for col, just in columns:
        table.add_column(col, justify=just)
    for r in results:
        table.add_row(r.name, _fmt(r.value), r.unit, r.baseline, _fmt(r.baseline_value),
                      _ratio(r.ratio), r.note)
    Console(file=sys.stdout, width=160).print(table)
    return 0


def markdown_table(results: list) -> str:
    """The results as a Markdown table (name, value, unit, baseline, ratio, note)."""
    lines = ["| benchmark | value | unit | baseline | baseline value | note |", "|---|---|---|---|---|---|"]
    for r in results:
        cells = (r.name, _fmt(r.value), r.unit, r.baseline or "", _fmt(r.baseline_value), r.note)
        lines.append("| " + " | ".join(str(c).replace("|", "/") for c in cells) + " |")
    return "\n".join(lines)
