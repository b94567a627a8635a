"""What `shakebot analyze` prints (text) and draws (PNG) from its result dict."""

from __future__ import annotations

import math

from drivers.rigconfig import G
from shakebot_tui.analysis.diagram import response_diagram


def _nan(v: float | None) -> float:
    return math.nan if v is None else v


def terms_line(result: dict) -> str:
    return (f"Terms: {result['terms']} (PGA {result['columns'][0]}, PGV/PGA {result['columns'][1]})"
            + (f"; {result['terms_note']}" if result["terms_note"] else ""))


def band_text(s: dict) -> str:
    """One line saying what the band is: level, pointwise / simultaneous, how it was resampled."""
    b = s.get("band")
    if not b:
        return "no confidence band (--bootstrap 0)"
    how = (f"of the {b['n_groups']} {b['group_column']} groups" if b["resample"] == "group"
           else "of single trials (no groups)")
    return (f"{100 * b['level']:.0f} % bootstrap bands ({b['n_boot']} resamples {how}): "
            "band = pointwise, simultaneous = the whole curve")


def score_lines(s: dict) -> list[str]:
    """Held-out accuracy, log-loss and Brier score lines (k-fold and leave-one-group-out)."""
    out = []
    sc = s.get("scores") or {}
    if "kfold" in sc:
        out.append(f"  accuracy ({s['folds']}-fold cross-validated): {sc['kfold']['accuracy']:.3f}"
                   f"   (on the fitted data: {s['train_accuracy']:.3f})")
    for key in ("kfold", "group"):
        if key not in sc:
            continue
        v = sc[key]
        name = (f"{v['folds']}-fold" if key == "kfold"
                else f"leave-one-{v['column']}-out ({v['folds']} groups)")
        out.append(f"  {name}: accuracy {v['accuracy']:.3f}, log-loss {v['log_loss']:.3f}, "
                   f"Brier {v['brier']:.3f}")
    if sc:
        v = next(iter(sc.values()))
        out.append(f"  (base rate alone: log-loss {v['base_log_loss']:.3f}, Brier {v['base_brier']:.3f})")
    return out


def boundary_lines(s: dict) -> list[str]:
    """The boundary table: PGA, both bands, the PGA tested there, extrapolated points marked."""
    lvl = f"{100 * s['band']['level']:.0f} % band g" if s.get("band") else "band g"
    out = [f"  boundary (p = 0.5):  PGV/PGA s    PGA g  {lvl:>13}   simultaneous g  tested PGA g"]
    for p in s["boundary"]:
        def rng(lo: float | None, hi: float | None) -> str:
            return f"{lo:.3f}-{hi:.3f}" if lo is not None and hi is not None else "-"
        pg = f"{p['pga_g']:.3f}" if p["pga_g"] is not None else "-"
        tested = f"{p['tested_pga_min_g']:.3g}-{p['tested_pga_max_g']:.3g}"
        out.append(f"  {'':19} {p['pgv_pga_s']:9.4f} {pg:>8} {rng(p['lower_g'], p['upper_g']):>13} "
                   f"{rng(p['simultaneous_lower_g'], p['simultaneous_upper_g']):>15}  {tested:>11}"
                   + ("  extrapolated" if p["extrapolated"] else ""))
    ex = s.get("extrapolated_pgv_pga_s") or []
    if ex:
        out.append(f"  extrapolated at {len(ex)} of {len(s['boundary'])} PGV/PGA: the boundary lies beyond "
                   "the PGA tested there")
        out.append("  (drawn '.', not '-'; the diagram is clipped to the trials)")
    return out


def fragility_lines(s: dict) -> list[str]:
    """The fragility table: per PGV/PGA line the lognormal median and beta with intervals, and the
    fit's 10 / 90 % P(topple) PGA at the boundary's PGV/PGA."""
    frag = s.get("fragility")
    if not frag:
        return []
    lvl = f"{100 * frag['level']:.0f} %"

    def g(v: float | None, fmt: str = ".3f") -> str:
        return "-" if v is None else format(v, fmt)

    def iv(lo: float | None, hi: float | None, fmt: str = ".3f") -> str:
        return "-" if lo is None or hi is None else f"{lo:{fmt}}-{hi:{fmt}}"

    out = [f"  fragility per PGV/PGA line (lognormal, {lvl} intervals):",
           f"  {'PGV/PGA s':>10} {'range s':>15} {'n':>4} {'median g':>9} {lvl + ' median g':>15} "
           f"{'beta':>6} {lvl + ' beta':>13}"]
    for ln in frag["lines"]:
        rng = f"{ln['pgv_pga_min_s']:.4f}-{ln['pgv_pga_max_s']:.4f}"
        out.append(f"  {ln['pgv_pga_s']:10.4f} {rng:>15} {ln['n']:4d} {g(ln['median_g']):>9} "
                   f"{iv(ln['median_lo_g'], ln['median_hi_g']):>15} {g(ln['beta'], '.2f'):>6} "
                   f"{iv(ln['beta_lo'], ln['beta_hi'], '.2f'):>13}"
                   + (f"  ({ln['note']})" if ln["note"] else ""))
    c = {q["p"]: q for q in frag["contours"]}
    if 0.1 in c and 0.9 in c:
        pairs = ", ".join(f"{k:.3g} s {g(lo)}-{g(hi)} g" for k, lo, hi in
                          zip(c[0.1]["pgv_pga_s"][::3], c[0.1]["pga_g"][::3], c[0.9]["pga_g"][::3]))
        out.append(f"  P(topple) 10 % - 90 % PGA of the fit: {pairs}")
    return out


def _diagram(s: dict, pred, width: int, height: int) -> list[str]:
    data = s["_data"]
    boundary = band = supported = None
    if s["boundary"]:
        k = [p["pgv_pga_s"] for p in s["boundary"]]
        boundary = (k, [_nan(p["pga_g"]) for p in s["boundary"]])
        supported = [not p["extrapolated"] for p in s["boundary"]]
        if any(p["lower_g"] is not None for p in s["boundary"]):
            band = (k, [_nan(p["lower_g"]) for p in s["boundary"]], [_nan(p["upper_g"]) for p in s["boundary"]])
    prediction = (pred.pgv_pga_s, pred.lower_g, pred.upper_g) if pred is not None else None
    label = f"{100 * s['band']['level']:.0f} % band" if s.get("band") else "confidence band"
    return response_diagram(data.pga_g, data.pgv_pga_s, data.toppled, boundary=boundary, band=band,
                            prediction=prediction, width=width, height=height, supported=supported,
                            clip_to_data=True, band_label=label)


def _specimen_lines(s: dict, pred, width: int, height: int) -> list[str]:
    lines = ["", f"== {s['name']}: {s['n']} trials, {s['n_toppled']} toppled"
             + (f", {s['dropped']} dropped (unknown response / aborted)" if s["dropped"] else "")]
    if s["_data"].n:
        lines.extend(_diagram(s, pred, width, height))
    if s["note"]:
        lines.append(f"  {s['note']}")
    if s["boundary"]:
        lines.append(f"  {band_text(s)}")
        lines.extend(boundary_lines(s))
    if "in_prediction_band" in s:
        lines.append(f"  {100 * s['in_prediction_band']:.0f} % of the boundary lies inside the "
                     "rocking theory band"
                     + (f"; its confidence band overlaps the theory at "
                        f"{100 * s['prediction_overlap']:.0f} %" if "prediction_overlap" in s else ""))
    if "theory_gap_g" in s:
        t = s["theory_gap_g"]
        lines.append(f"  fitted minus theory (nominal block): {t['median']:+.3f} g median, "
                     f"{t['min']:+.3f} to {t['max']:+.3f} g over {t['n']} PGV/PGA")
    lines.extend(fragility_lines(s))
    lines.extend(score_lines(s))
    return lines


def _prediction_lines(p: dict) -> list[str]:
    lines = ["", f"Rocking theory (Housner, b = {p['half_width_m']:g} m, h = {p['half_height_m']:g} m, "
             f"e = {p['restitution']:.3f}; uplift at {p['uplift_g']:.3f} g), cosine pulses:"]
    for q in p["boundary"]:
        if q["lower_g"] is None:
            lines.append(f"  PGV/PGA {q['pgv_pga_s']:.4f} s: no toppling up to {p['pga_max_g']:.3g} g")
            continue
        hi = "?" if q["upper_g"] is None else f"{q['upper_g']:.3f}"
        lines.append(f"  PGV/PGA {q['pgv_pga_s']:.4f} s: topples from {q['lower_g']:.3f}-{hi} g "
                     f"(nominal {'?' if q['pga_g'] is None else format(q['pga_g'], '.3f')} g)")
    return lines


def per_trial_lines(pt: dict) -> list[str]:
    """Theory under each trial's measured motion: agreement, then each trial's line."""
    out = ["", f"Rocking theory under each trial's measured bed acceleration (b = {pt['half_width_m']:g} m, "
           f"h = {pt['half_height_m']:g} m): agrees with the specimen in "
           f"{sum(x['agrees'] for x in pt['trials'])} of {pt['n']} trials "
           f"({sum(x.get('source') == 'row' for x in pt['trials'])} stored with the trial, the rest "
           "recomputed from its time series)"]
    for x in pt["trials"]:
        sc = x["min_topple_scale"]
        need = "no toppling up to x3" if sc is None else f"topples from x{sc:.3f} of the measured motion"
        out.append(f"  trial {x['trial']:4d}: specimen {x['response']:8}  theory {x['theory']:8}  {need}"
                   + ("" if x["agrees"] else "  <- differ"))
    return out


def text_report(result: dict, width: int, height: int) -> list[str]:
    """The text report: per specimen the diagram, the boundary table and the scores."""
    lines = [f"Outcomes: {result['source']}", terms_line(result)]
    pred = result.get("_pred")
    for s in result["specimens"]:
        lines.extend(_specimen_lines(s, pred, width, height))
    if "prediction" in result:
        lines.extend(_prediction_lines(result["prediction"]))
    if "per_trial" in result:
        lines.extend(per_trial_lines(result["per_trial"]))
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


def _png_panel(ax, s: dict, pred) -> None:
    d = s["_data"]
    ax.scatter(d.pgv_pga_s[~d.toppled], d.pga_g[~d.toppled], marker="o", facecolors="none",
               edgecolors="tab:blue", label="balanced")
    ax.scatter(d.pgv_pga_s[d.toppled], d.pga_g[d.toppled], marker="x", color="tab:red", label="toppled")
    pts = s["boundary"]
    if pts:
        k = [p["pgv_pga_s"] for p in pts]
        a = [_nan(p["pga_g"]) for p in pts]
        ok = [not p["extrapolated"] for p in pts]
        ax.plot(k, a, "k:", label="boundary, extrapolated" if not all(ok) else None)
        ax.plot(k, [a[j] if ok[j] else math.nan for j in range(len(a))], "k-",
                label="fitted boundary (p = 0.5)")
        if s.get("band") and all(p["lower_g"] is not None for p in pts):
            lvl = f"{100 * s['band']['level']:.0f} %"
            ax.fill_between(k, [p["lower_g"] for p in pts], [p["upper_g"] for p in pts], color="k",
                            alpha=0.15, label=f"{lvl} pointwise band ({s['band']['resample']} bootstrap)")
            if all(p["simultaneous_lower_g"] is not None for p in pts):
                ax.plot(k, [p["simultaneous_lower_g"] for p in pts], "k--", lw=0.8,
                        label=f"{lvl} simultaneous band")
                ax.plot(k, [p["simultaneous_upper_g"] for p in pts], "k--", lw=0.8)
    _png_fragility(ax, s)
    if pred is not None:
        ax.fill_between(pred.pgv_pga_s, pred.lower_g, pred.upper_g, color="tab:green", alpha=0.25,
                        label="rocking theory")
    ax.set_xscale("log")
    ax.set_yscale("log")
    lo, hi = float(d.pga_g.min()), float(d.pga_g.max())
    ax.set_ylim(lo / 1.15, hi * 1.15)  # clipped to the trials: no stretching to extrapolations
    ax.set_xlim(float(d.pgv_pga_s.min()) / 1.1, float(d.pgv_pga_s.max()) * 1.1)
    ax.set_xlabel("PGV/PGA (s)")
    ax.set_ylabel("PGA (g)")
    ax.set_title(f"{s['name']}: {s['n']} trials, {s['n_toppled']} toppled")
    ax.legend(fontsize=7)


def _png_fragility(ax, s: dict) -> None:
    """The 10 / 90 % P(topple) contours and each line's lognormal median with its interval."""
    frag = s.get("fragility")
    if not frag:
        return
    for q, style in ((0.1, "-."), (0.9, "-.")):
        c = next((x for x in frag["contours"] if x["p"] == q), None)
        if c:
            ax.plot(c["pgv_pga_s"], [_nan(v) for v in c["pga_g"]], style, color="tab:purple", lw=0.8,
                    label="P(topple) 10 % / 90 %" if q == 0.1 else None)
    pts = [ln for ln in frag["lines"] if ln["median_g"] is not None]
    if pts:
        k = [ln["pgv_pga_s"] for ln in pts]
        m = [ln["median_g"] for ln in pts]
        lo = [m[i] - _nan(ln["median_lo_g"]) if ln["median_lo_g"] is not None else 0.0 for i, ln in enumerate(pts)]
        hi = [_nan(ln["median_hi_g"]) - m[i] if ln["median_hi_g"] is not None else 0.0 for i, ln in enumerate(pts)]
        ax.errorbar(k, m, yerr=[lo, hi], fmt="D", ms=4, color="tab:purple", capsize=2,
                    label=f"lognormal median per line ({100 * frag['level']:.0f} %)")


def _png_pgv_panel(ax, s: dict) -> None:
    """PGA against PGV (m/s = PGA g x 9.80665 x PGV/PGA s): the same trials and boundary."""
    d = s["_data"]
    pgv = d.pga_g * G * d.pgv_pga_s
    ax.scatter(pgv[~d.toppled], d.pga_g[~d.toppled], marker="o", facecolors="none", edgecolors="tab:blue",
               label="balanced")
    ax.scatter(pgv[d.toppled], d.pga_g[d.toppled], marker="x", color="tab:red", label="toppled")
    pts = [p for p in s["boundary"] if p["pga_g"] is not None]
    if pts:
        ok = [not p["extrapolated"] for p in pts]
        v = [p["pga_g"] * G * p["pgv_pga_s"] for p in pts]
        a = [p["pga_g"] for p in pts]
        ax.plot(v, a, "k:")
        ax.plot(v, [a[j] if ok[j] else math.nan for j in range(len(a))], "k-", label="fitted boundary (p = 0.5)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(float(pgv.min()) / 1.15, float(pgv.max()) * 1.15)
    ax.set_ylim(float(d.pga_g.min()) / 1.15, float(d.pga_g.max()) * 1.15)
    ax.set_xlabel("PGV (m/s)")
    ax.set_ylabel("PGA (g)")
    ax.set_title(f"{s['name']}: PGA against PGV")
    ax.legend(fontsize=7)


def png_report(result: dict, file: str) -> None:
    """The response diagrams as a figure (.png/.svg/.pdf): per specimen PGA against PGV/PGA with
    the boundary, bands, fragility and theory, and beside it PGA against PGV."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    specs = result["specimens"]
    fig, axes = plt.subplots(1, 2 * len(specs), figsize=(10 * len(specs), 4.5), squeeze=False,
                             gridspec_kw={"width_ratios": [3, 2] * len(specs)})
    for j, s in enumerate(specs):
        _png_panel(axes[0][2 * j], s, result.get("_pred"))
        _png_pgv_panel(axes[0][2 * j + 1], s)
    fig.tight_layout()
    fig.savefig(file, dpi=120)
    plt.close(fig)
