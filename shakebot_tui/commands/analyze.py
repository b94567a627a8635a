"""`shakebot analyze SESSION_DIR|CSV`: response diagram, fitted overturning boundary, accuracy."""

from __future__ import annotations

import argparse
import json
import math
import sys
import tomllib
from pathlib import Path

import numpy as np

from shakebot_tui.analysis.boundary import (
    bootstrap_band,
    cross_validated_accuracy,
    fit_boundary,
    log_grid,
)
from shakebot_tui.analysis.diagram import response_diagram
from shakebot_tui.analysis.outcomes import (
    DEFAULT_PGA_COLUMN,
    DEFAULT_PGV_PGA_COLUMN,
    DEFAULT_RESPONSE_COLUMN,
    OutcomeError,
    achieved_vs_desired,
    choose_terms,
    load_outcomes,
    read_rows,
)
from shakebot_tui.commands._args import one_line_errors

NAME = "analyze"
HELP = ("Fit the overturning boundary of a session (or any outcome CSV) and show the response "
        "diagram, the boundary and its cross-validated accuracy.")
MAX_BOOTSTRAP = 10_000  # resamples (each is a logistic fit)
MAX_FOLDS = 100         # cross-validation folds (fewer are used when a class has fewer rows; the output says how many)
MAX_WIDTH, MAX_HEIGHT = 400, 200   # diagram size, characters x lines


def add_arguments(p: argparse.ArgumentParser) -> None:
    one_line_errors(p)
    p.add_argument("path", metavar="SESSION_DIR|CSV",
                   help="a session folder (its trials.csv is read) or an outcome CSV")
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
    p.add_argument("--bootstrap", type=int, default=200, metavar="N",
                   help="bootstrap resamples for the confidence band (default 200; 0 = none)")
    p.add_argument("--seed", type=int, default=0, help="seed for folds and bootstrap (default 0)")
    p.add_argument("--no-curvature", action="store_true",
                   help="fit without the (ln PGV/PGA)^2 term")
    p.add_argument("--half-width-m", type=float, metavar="B",
                   help="specimen half-width b, m: draw the Housner rocking prediction "
                        "(sessions: read from session.toml when present)")
    p.add_argument("--half-height-m", type=float, metavar="H", help="specimen half-height h, m")
    p.add_argument("--restitution", type=float, metavar="E",
                   help="restitution for the prediction (default Housner's)")
    p.add_argument("--width", type=int, default=60, help="diagram width, characters")
    p.add_argument("--height", type=int, default=18, help="diagram height, lines")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument("--png", metavar="FILE", help="also save the diagram as PNG (needs matplotlib)")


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

        def num(key):
            v = spec.get(key)
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0
            return float(v) if ok else None

        b, h = num("half_width_m"), num("half_height_m")
        if b is not None and h is not None:
            return b, h, num("restitution")
    return None, None, None


def _f(v) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def _curve(k, a, lo, hi) -> list[dict]:
    """Boundary points as JSON: PGV/PGA s, PGA g and its band, g (None where not finite)."""
    return [{"pgv_pga_s": float(x), "pga_g": _f(y), "lower_g": _f(l), "upper_g": _f(u)}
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
    if args.png and Path(args.png).suffix.lower() != ".png":
        raise ValueError(f"--png {args.png}: the file name must end in .png")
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


def _fit_specimen(s, args: argparse.Namespace) -> dict:
    """One specimen's entry: the boundary fit, its cross-validated accuracy, coefficients and the
    boundary with its bootstrap band (or a note saying why there is none)."""
    entry: dict = {"name": s.name, "n": s.n, "n_toppled": s.n_toppled, "dropped": s.dropped,
                   "accuracy": None, "train_accuracy": None, "folds": args.folds,
                   "boundary": [], "coef": None, "note": ""}
    entry["_data"] = s
    if s.n < 4 or s.n_toppled == 0 or s.n_toppled == s.n:
        entry["note"] = ("cannot fit a boundary: needs both toppled and balanced outcomes "
                         f"({s.n_toppled} toppled of {s.n})")
        return entry
    curv = not args.no_curvature and len(np.unique(np.round(s.pgv_pga_s, 9))) >= 3
    fit = fit_boundary(s.pga_g, s.pgv_pga_s, s.toppled, curvature=curv)
    folds = min(args.folds, s.n_toppled, s.n - s.n_toppled)
    if folds >= 2:
        entry["accuracy"] = cross_validated_accuracy(s.pga_g, s.pgv_pga_s, s.toppled,
                                                     folds=folds, seed=args.seed,
                                                     curvature=curv)
    entry["folds"] = folds
    entry["train_accuracy"] = fit.train_accuracy
    names = ["intercept", "ln_pga", "ln_pgv_pga"] + (["ln_pgv_pga_sq"] if curv else [])
    entry["coef"] = dict(zip(names, [float(c) for c in fit.coef]))
    if not fit.increasing:
        entry["note"] = "the fit does not topple more with PGA: no boundary"
        return entry
    grid = log_grid(*fit.pgv_pga_range, 12) if fit.pgv_pga_range[1] > fit.pgv_pga_range[0] \
        else np.array([fit.pgv_pga_range[0]])
    pga = fit.boundary_pga(grid)
    if args.bootstrap > 0:
        band = bootstrap_band(s.pga_g, s.pgv_pga_s, s.toppled, grid, n_boot=args.bootstrap,
                              seed=args.seed, curvature=curv)
        lo, hi = band.lower_g, band.upper_g
        entry["band_level"] = band.level
    else:
        lo = hi = np.full(grid.shape, np.nan)
    entry["boundary"] = _curve(grid, pga, lo, hi)
    entry["_fit"] = fit
    return entry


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


def _compare_with_prediction(entry: dict, pred) -> None:
    """Add to a specimen's entry how much of its fitted boundary lies in the theory band, and how
    often its confidence interval overlaps the band."""
    pts = [q for q in entry["boundary"] if q["pga_g"] is not None]
    if not pts:
        return
    inside = pred.contains([q["pgv_pga_s"] for q in pts], [q["pga_g"] for q in pts])
    entry["in_prediction_band"] = float(np.mean(inside))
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
    terms = choose_terms(args.path, getattr(args, "terms", "achieved"), args.pga_column, args.pgv_pga_column,
                         responses[0] if responses else DEFAULT_RESPONSE_COLUMN)
    sets = load_outcomes(args.path, pga_column=terms.pga_column, pgv_pga_column=terms.pgv_pga_column,
                         response_columns=responses, specimen_column=args.specimen_column)
    if all(s.n == 0 for s in sets):
        raise OutcomeError(f"{sets[0].source}: no rows with a known response "
                           f"(column {', '.join(responses)})")
    path = Path(args.path)
    b, h, e = _geometry(args, path)
    result: dict = {"source": sets[0].source, "terms": terms.name, "terms_note": terms.note,
                    "columns": [terms.pga_column, terms.pgv_pga_column],
                    "specimens": [_fit_specimen(s, args) for s in sets]}
    if b is not None:
        assert h is not None  # _geometry gives both or neither
        result["prediction"], result["_pred"] = _prediction(sets, b, h, e)
        for entry in result["specimens"]:
            _compare_with_prediction(entry, result["_pred"])
    accs = [x["accuracy"] for x in result["specimens"] if x["accuracy"] is not None]
    result["accuracy"] = min(accs) if accs else None
    if path.is_dir():
        _, _, rows = read_rows(path)
        result["achieved_vs_desired"] = [
            {"quantity": a.quantity, "n": a.n, "median_ratio": a.median, "min_ratio": a.lo,
             "max_ratio": a.hi} for a in achieved_vs_desired(rows)]
    return result


def _public(result: dict) -> dict:
    out = {k: v for k, v in result.items() if not k.startswith("_")}
    out["specimens"] = [{k: v for k, v in s.items() if not k.startswith("_")}
                        for s in result["specimens"]]
    return out


def _terms_line(result: dict) -> str:
    return (f"Terms: {result['terms']} (PGA {result['columns'][0]}, PGV/PGA {result['columns'][1]})"
            + (f"; {result['terms_note']}" if result["terms_note"] else ""))


def _text(result: dict, width: int, height: int) -> list[str]:
    lines = [f"Outcomes: {result['source']}", _terms_line(result)]
    pred = result.get("_pred")
    for s in result["specimens"]:
        data = s["_data"]
        lines.append("")
        lines.append(f"== {s['name']}: {s['n']} trials, {s['n_toppled']} toppled"
                     + (f", {s['dropped']} dropped (unknown response / aborted)" if s["dropped"] else ""))
        boundary = band = None
        if s["boundary"]:
            k = [p["pgv_pga_s"] for p in s["boundary"]]
            boundary = (k, [p["pga_g"] if p["pga_g"] is not None else math.nan for p in s["boundary"]])
            if any(p["lower_g"] is not None for p in s["boundary"]):
                band = (k, [p["lower_g"] if p["lower_g"] is not None else math.nan for p in s["boundary"]],
                        [p["upper_g"] if p["upper_g"] is not None else math.nan for p in s["boundary"]])
        prediction = (pred.pgv_pga_s, pred.lower_g, pred.upper_g) if pred is not None else None
        if data.n:
            lines.extend(response_diagram(data.pga_g, data.pgv_pga_s, data.toppled, boundary=boundary,
                                          band=band, prediction=prediction, width=width,
                                          height=height))
        if s["note"]:
            lines.append(f"  {s['note']}")
        if s["boundary"]:
            lines.append("  boundary (p = 0.5):  PGV/PGA s    PGA g    band g")
            for p in s["boundary"]:
                bd = (f"{p['lower_g']:.3f}-{p['upper_g']:.3f}" if p["lower_g"] is not None
                      and p["upper_g"] is not None else "-")
                pg = f"{p['pga_g']:.3f}" if p["pga_g"] is not None else "-"
                lines.append(f"  {'':19} {p['pgv_pga_s']:9.4f} {pg:>8} {bd:>13}")
        if "in_prediction_band" in s:
            lines.append(f"  {100 * s['in_prediction_band']:.0f} % of the boundary lies inside the "
                         "rocking theory band"
                         + (f"; its confidence band overlaps the theory at "
                            f"{100 * s['prediction_overlap']:.0f} %" if "prediction_overlap" in s else ""))
        if s["accuracy"] is not None:
            lines.append(f"  accuracy ({s['folds']}-fold cross-validated): {s['accuracy']:.3f}"
                         f"   (on the fitted data: {s['train_accuracy']:.3f})")
    if "prediction" in result:
        p = result["prediction"]
        lines.append("")
        lines.append(f"Rocking theory (Housner, b = {p['half_width_m']:g} m, h = {p['half_height_m']:g} m, "
                     f"e = {p['restitution']:.3f}; uplift at {p['uplift_g']:.3f} g), cosine pulses:")
        for q in p["boundary"]:
            if q["lower_g"] is None:
                lines.append(f"  PGV/PGA {q['pgv_pga_s']:.4f} s: no toppling up to {p['pga_max_g']:.3g} g")
                continue
            hi = "?" if q["upper_g"] is None else f"{q['upper_g']:.3f}"
            lines.append(f"  PGV/PGA {q['pgv_pga_s']:.4f} s: topples from {q['lower_g']:.3f}-{hi} g "
                         f"(nominal {'?' if q['pga_g'] is None else format(q['pga_g'], '.3f')} g)")
    if result.get("achieved_vs_desired"):
        lines.append("")
        lines.append("Achieved / desired (median, range):")
        for a in result["achieved_vs_desired"]:
            lines.append(f"  {a['quantity']}: {a['median_ratio']:.3f} "
                         f"({a['min_ratio']:.3f}-{a['max_ratio']:.3f}) over {a['n']} trials")
    if result["accuracy"] is not None:
        lines.append("")
        lines.append(f"accuracy: {result['accuracy']:.3f}")
    return lines


def _png(result: dict, file: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    specs = result["specimens"]
    fig, axes = plt.subplots(1, len(specs), figsize=(6 * len(specs), 4.5), squeeze=False)
    pred = result.get("_pred")
    for ax, s in zip(axes[0], specs):
        d = s["_data"]
        ax.scatter(d.pgv_pga_s[~d.toppled], d.pga_g[~d.toppled], marker="o", facecolors="none",
                   edgecolors="tab:blue", label="balanced")
        ax.scatter(d.pgv_pga_s[d.toppled], d.pga_g[d.toppled], marker="x", color="tab:red",
                   label="toppled")
        if s["boundary"]:
            k = [p["pgv_pga_s"] for p in s["boundary"]]
            ax.plot(k, [p["pga_g"] for p in s["boundary"]], "k-", label="fitted boundary")
            lo = [p["lower_g"] for p in s["boundary"]]
            if all(v is not None for v in lo):
                ax.fill_between(k, lo, [p["upper_g"] for p in s["boundary"]], color="k", alpha=0.15)
        if pred is not None:
            ax.fill_between(pred.pgv_pga_s, pred.lower_g, pred.upper_g, color="tab:green",
                            alpha=0.25, label="rocking theory")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("PGV/PGA (s)")
        ax.set_ylabel("PGA (g)")
        ax.set_title(s["name"])
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(file, dpi=120)
    plt.close(fig)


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
        print("\n".join(_text(result, args.width, args.height)))
    if args.png:
        try:
            _png(result, args.png)
        except OSError as exc:
            return _fail(f"cannot write {args.png}: {exc}")
        if not args.json:
            print(f"diagram saved to {args.png}")
    return 0
