"""`shakebot analyze SESSION_DIR|CSV`: response diagram, fitted overturning boundary, accuracy."""

from __future__ import annotations

import argparse
import json
import math
import sys
import tomllib
from pathlib import Path

import numpy as np

from shakebot_tui.analysis.boundary import log_grid
from shakebot_tui.analysis.outcomes import (
    DEFAULT_PGA_COLUMN,
    DEFAULT_PGV_PGA_COLUMN,
    DEFAULT_RESPONSE_COLUMN,
    OutcomeError,
    achieved_vs_desired,
    read_rows,
)
from shakebot_tui.analysis.scores import CV_SCHEMES
from shakebot_tui.commands._args import one_line_errors
from shakebot_tui.commands.analyze_export import check_csv_path, check_plot_path, write_exports
from shakebot_tui.commands.analyze_fit import f_or_none, fit_specimen, has_groups
from shakebot_tui.commands.analyze_load import load_sets, paths_of
from shakebot_tui.commands.analyze_report import png_report, text_report
from shakebot_tui.commands.analyze_trials import per_trial

NAME = "analyze"
HELP = ("Fit the overturning boundary of a session (or any outcome CSV) and show the response "
        "diagram, the boundary and its cross-validated accuracy.")
MAX_BOOTSTRAP = 10_000  # resamples (each is a logistic fit)
MAX_FOLDS = 100         # cross-validation folds (fewer are used when a class has fewer rows; the output says how many)
MAX_WIDTH, MAX_HEIGHT = 400, 200   # diagram size, characters x lines


def add_arguments(p: argparse.ArgumentParser) -> None:
    one_line_errors(p)
    p.add_argument("path", metavar="SESSION_DIR|CSV", nargs="+",
                   help="session folders (their trials.csv is read) or outcome CSVs; outcomes of "
                        "the same specimen merge into one fit, different specimens sit side by side")
    p.add_argument("--terms", choices=("achieved", "requested"), default="achieved",
                   help="fit the bed's measured PGA and PGV/PGA (achieved_pga_g, achieved_pgv_pga_s; "
                        "default, when every answered trial has them) or the requested ones")
    p.add_argument("--pga-column", default=None, metavar="NAME",
                   help=f"PGA column, g (default: by --terms; {DEFAULT_PGA_COLUMN} for other CSVs)")
    p.add_argument("--pgv-pga-column", default=None, metavar="NAME",
                   help=f"PGV/PGA column, s (default: by --terms; {DEFAULT_PGV_PGA_COLUMN} for other CSVs)")
    p.add_argument("--response-column", action="append", metavar="NAME",
                   help="response column (toppled/balanced, 1/0, yes/no, true/false); repeat or "
                        "comma-separate for several specimens, one fit each "
                        f"(default {DEFAULT_RESPONSE_COLUMN})")
    p.add_argument("--specimen-column", metavar="NAME",
                   help="split the rows by this column's value, one fit per specimen")
    p.add_argument("--folds", type=int, default=5, help="cross-validation folds (default 5)")
    p.add_argument("--cv", choices=(*CV_SCHEMES, "both"), default="both",
                   help="held-out scores (accuracy, log-loss, Brier): kfold (--folds stratified "
                        "folds), group (leave one ground motion / record out) or both (default; "
                        "group only when the trials come in groups)")
    p.add_argument("--group-column", metavar="NAME|none",
                   help="the column naming each trial's ground motion / record, for the group "
                        "bootstrap and --cv group (default: the first of ground_motion, record, "
                        "motion, record_name, group, session the file has; none = every trial alone)")
    p.add_argument("--bootstrap", type=int, default=200, metavar="N",
                   help="bootstrap resamples for the confidence bands (default 200; 0 = none)")
    p.add_argument("--level", type=float, default=0.9,
                   help="confidence level of the bands, in [0.5, 0.999] (default 0.9)")
    p.add_argument("--seed", type=int, default=0, help="seed for folds and bootstrap (default 0)")
    p.add_argument("--no-curvature", action="store_true",
                   help="fit without the (ln PGV/PGA)^2 term")
    p.add_argument("--half-width-m", type=float, metavar="B",
                   help="specimen half-width b, m: draw the Housner rocking prediction "
                        "(sessions: read from session.toml when present)")
    p.add_argument("--half-height-m", type=float, metavar="H", help="specimen half-height h, m")
    p.add_argument("--restitution", type=float, metavar="E",
                   help="restitution for the prediction (default Housner's)")
    p.add_argument("--per-trial", action="store_true",
                   help="sessions: integrate the rocking block under each trial's measured bed "
                        "acceleration (trial-NNNN.csv): predicted outcome, minimum toppling scale, "
                        "agreement with the specimen (needs the block's b and h)")
    p.add_argument("--width", type=int, default=60, help="diagram width, characters")
    p.add_argument("--height", type=int, default=18, help="diagram height, lines")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument("--png", metavar="FILE",
                   help="also save the diagram as a figure: FILE.png, FILE.svg or FILE.pdf "
                        "(needs matplotlib)")
    p.add_argument("--boundary-csv", metavar="FILE",
                   help="also save the boundary (pgv_pga_s, pga_g, lo, hi, simultaneous band, "
                        "tested PGA, extrapolated) as CSV")
    p.add_argument("--fragility-csv", metavar="FILE",
                   help="also save the per-PGV/PGA-line lognormal fragilities (median, beta and "
                        "their --level intervals) as CSV")


def _fail(msg: str) -> int:
    print(f"shakebot analyze: error: {msg}", file=sys.stderr)
    return 1


def _session_geometry(path: Path) -> tuple[float | None, float | None, float | None]:
    """Rocking geometry (b, h, e) of a session's specimen: the [specimen] table of session.toml,
    else of the profile.toml saved beside it; (None, None, None) when neither has it."""
    if not path.is_dir():
        return None, None, None
    for name in ("session.toml", "profile.toml"):
        f = path / name
        if not f.is_file():
            continue
        try:
            with open(f, "rb") as fh:
                meta = tomllib.load(fh)
        except (OSError, tomllib.TOMLDecodeError):
            continue
        spec = meta.get("specimen", {})
        if not isinstance(spec, dict):
            continue

        def num(key, lo=0.0):
            v = spec.get(key)
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > lo
            return float(v) if ok else None

        b, h = num("half_width_m"), num("half_height_m")
        if b is not None and h is not None:
            return b, h, num("restitution", -1e-12)  # e = 0 (a perfectly plastic impact) is allowed
    return None, None, None


def _curve(k, a, lo, hi) -> list[dict]:
    """Boundary points as JSON: PGV/PGA s, PGA g and its band, g (None where not finite)."""
    return [{"pgv_pga_s": float(x), "pga_g": f_or_none(y), "lower_g": f_or_none(l), "upper_g": f_or_none(u)}
            for x, y, l, u in zip(k, a, lo, hi)]


def _check_args(args: argparse.Namespace) -> list[str]:
    """The response columns asked for; ValueError for out-of-range folds, bootstrap or size."""
    responses: list[str] = []
    for item in args.response_column or [DEFAULT_RESPONSE_COLUMN]:
        responses.extend(c.strip() for c in item.split(",") if c.strip())
    for flag, v, lo, hi in (("--folds", args.folds, 2, MAX_FOLDS), ("--bootstrap", args.bootstrap, 0, MAX_BOOTSTRAP),
                            ("--width", args.width, 10, MAX_WIDTH), ("--height", args.height, 5, MAX_HEIGHT)):
        if not lo <= v <= hi:
            raise ValueError(f"{flag} {v}: must be a whole number in [{lo}, {hi}]")
    for flag, x, x_lo, x_hi, unit in (("--half-width-m", args.half_width_m, 1e-4, 10.0, "m"),
                                      ("--half-height-m", args.half_height_m, 1e-4, 10.0, "m"),
                                      ("--restitution", args.restitution, 0.0, 1.0, "")):
        if x is not None and not (math.isfinite(x) and x_lo <= x <= x_hi):
            raise ValueError(f"{flag} {x!r}: must be a number in [{x_lo:g}, {x_hi:g}]{' ' + unit if unit else ''}")
    level = getattr(args, "level", 0.9)
    if not (math.isfinite(level) and 0.5 <= level <= 0.999):
        raise ValueError(f"--level {level!r}: must be a number in [0.5, 0.999]")
    check_plot_path(args.png)
    check_csv_path("--boundary-csv", getattr(args, "boundary_csv", None))
    check_csv_path("--fragility-csv", getattr(args, "fragility_csv", None))
    return responses


def _geometry(args: argparse.Namespace, path: Path) -> tuple[float | None, float | None, float | None]:
    """Rocking geometry (b, h m, e) for the prediction: the flags, else the session's specimen."""
    b, h, e = args.half_width_m, args.half_height_m, args.restitution
    if (b is None) != (h is None):
        raise ValueError("give both --half-width-m and --half-height-m for the rocking prediction")
    if b is None:
        b, h, e2 = _session_geometry(path)
        e = e if e is not None else e2
    return b, h, e


def _prediction(sets, b: float, h: float, e: float | None) -> tuple[dict, object]:
    """The Housner prediction over the sessions' PGV/PGA span, as JSON and as the band object."""
    from shakebot_tui.analysis.prediction import rocking_prediction

    ks = np.unique(np.concatenate([s.pgv_pga_s for s in sets if s.n]))
    grid = log_grid(ks.min(), ks.max(), 8) if ks.max() > ks.min() else ks[:1]
    top = max(float(np.max(s.pga_g)) for s in sets if s.n)
    pga_max = max(1.5, 1.5 * top)
    pred = rocking_prediction(b, h, grid, restitution=e, pga_max_g=pga_max)
    return {"half_width_m": b, "half_height_m": h, "restitution": pred.restitution,
            "uplift_g": pred.uplift_g, "pga_max_g": pga_max,
            "boundary": _curve(pred.pgv_pga_s, pred.pga_g, pred.lower_g, pred.upper_g)}, pred


def _theory_gap(entry: dict, pred) -> None:
    """Signed gap fitted minus theory (nominal block), g, at each boundary PGV/PGA inside the
    theory's span where both are finite; and its median and range over those points."""
    ok = np.isfinite(pred.pga_g)
    if ok.sum() < 1:
        return
    lk, nominal = np.log(pred.pgv_pga_s[ok]), pred.pga_g[ok]
    gaps = []
    for q in entry["boundary"]:
        x = math.log(q["pgv_pga_s"])
        inside = lk.size > 1 and lk[0] - 1e-9 <= x <= lk[-1] + 1e-9
        q["theory_gap_g"] = (q["pga_g"] - float(np.interp(x, lk, nominal))
                             if inside and q["pga_g"] is not None else None)
        if q["theory_gap_g"] is not None:
            gaps.append(q["theory_gap_g"])
    if gaps:
        entry["theory_gap_g"] = {"median": float(np.median(gaps)), "min": float(min(gaps)),
                                 "max": float(max(gaps)), "n": len(gaps)}


def _compare_with_prediction(entry: dict, pred) -> None:
    """Add to a specimen's entry how much of its fitted boundary lies in the theory band, and how
    often its confidence interval overlaps the band."""
    pts = [q for q in entry["boundary"] if q["pga_g"] is not None]
    if not pts:
        return
    inside = pred.contains([q["pgv_pga_s"] for q in pts], [q["pga_g"] for q in pts])
    entry["in_prediction_band"] = float(np.mean(inside))
    _theory_gap(entry, pred)
    banded = [q for q in pts if q["lower_g"] is not None and q["upper_g"] is not None]
    if banded:
        # the fit's confidence interval and the theory band share some PGA
        lk = np.log(pred.pgv_pga_s)
        k = np.log([q["pgv_pga_s"] for q in banded])
        t_lo = np.interp(k, lk, pred.lower_g)
        t_hi = np.interp(k, lk, pred.upper_g)
        f_lo = np.array([q["lower_g"] for q in banded])
        f_hi = np.array([q["upper_g"] for q in banded])
        entry["prediction_overlap"] = float(np.mean((f_lo <= t_hi) & (f_hi >= t_lo)))


def analyze(args: argparse.Namespace) -> dict:
    """Everything `analyze` reports, as a JSON-ready dict (raises OutcomeError / ValueError)."""
    responses = _check_args(args)
    sets, terms = load_sets(args, responses)
    if all(s.n == 0 for s in sets):
        raise OutcomeError(f"{sets[0].source}: no rows with a known response "
                           f"(column {', '.join(responses)})")
    if getattr(args, "cv", "both") == "group" and not any(has_groups(s) for s in sets):
        raise ValueError("--cv group: the trials come in no groups (no ground_motion / record column "
                         "with repeats); name one with --group-column, or use --cv kfold")
    paths = [Path(p) for p in paths_of(args)]
    path = next((p for p in paths if p.is_dir()), paths[0])  # the specimen's geometry: first session
    b, h, e = _geometry(args, path)
    result: dict = {"source": "; ".join(dict.fromkeys(s.source for s in sets)), "terms": terms.name, "terms_note": terms.note,
                    "columns": [terms.pga_column, terms.pgv_pga_column],
                    "specimens": [fit_specimen(s, args) for s in sets]}
    if b is not None:
        assert h is not None  # _geometry gives both or neither
        result["prediction"], result["_pred"] = _prediction(sets, b, h, e)
        for entry in result["specimens"]:
            _compare_with_prediction(entry, result["_pred"])
    if getattr(args, "per_trial", False):
        if len(paths) != 1 or not path.is_dir() or b is None or h is None:
            raise ValueError("--per-trial needs one session folder (its trial-NNNN.csv time series) and "
                             "the block's geometry (session specimen or --half-width-m/--half-height-m)")
        _, _, rows = read_rows(path)
        result["per_trial"] = per_trial(path, rows, b, h, e) | {"half_width_m": b, "half_height_m": h}
    accs = [x["accuracy"] for x in result["specimens"] if x["accuracy"] is not None]
    result["accuracy"] = min(accs) if accs else None
    if any(p.is_dir() for p in paths):
        rows = [r for p in paths if p.is_dir() for r in read_rows(p)[2]]
        result["achieved_vs_desired"] = [
            {"quantity": a.quantity, "n": a.n, "median_ratio": a.median, "min_ratio": a.lo,
             "max_ratio": a.hi} for a in achieved_vs_desired(rows)]
    return result


def _public(result: dict) -> dict:
    out = {k: v for k, v in result.items() if not k.startswith("_")}
    out["specimens"] = [{k: v for k, v in s.items() if not k.startswith("_")}
                        for s in result["specimens"]]
    return out


def run(args: argparse.Namespace) -> int:
    if args.png:
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            return _fail("--png needs matplotlib, which is not installed "
                         "(install it, e.g. pip install matplotlib, or drop --png)")
    try:
        result = analyze(args)
    except (OutcomeError, ValueError) as exc:
        return _fail(str(exc))
    if args.json:
        print(json.dumps(_public(result), indent=2))
    else:
        print("\n".join(text_report(result, args.width, args.height)))
    try:
        write_exports(args, result)
    except OSError as exc:
        return _fail(f"cannot write {exc.filename or 'an export'}: {exc.strerror or exc}")
    if args.png:
        try:
            png_report(result, args.png)
        except OSError as exc:
            return _fail(f"cannot write {args.png}: {exc}")
        if not args.json:
            print(f"diagram saved to {args.png}")
    return 0
