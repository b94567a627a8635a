"""`shakebot plan map`: the acceptance map of the rig (motion.acceptance) in the terminal, as CSV
or as a PNG / SVG figure for a paper."""

from __future__ import annotations

import argparse
import csv
import io
import sys
from pathlib import Path
from typing import Any

LEGEND = (". within the tolerance  ~ predicted to miss it (< 2x)  ! by more  ? not predicted (no plant)\n"
          "refused: T travel  V velocity  A acceleration/torque  S step rate  R resolution  M specimen mass")


def add_map_parser(sub: Any, common: Any) -> None:
    pm = sub.add_parser("map", help="the acceptance map: which cosine pulses the rig plays, and how well",
                        description="Every cosine pulse of a (PGV/PGA, PGA) grid planned as the engine plans it: "
                                    "refused for the limit that binds, or the fidelity the identified plant "
                                    "predicts (with --calibration).")
    pm.add_argument("--grid", type=int, default=12, metavar="N", help="cells per axis (default 12, 4-40)")
    pm.add_argument("--pulses-per-rev", type=int, default=None, metavar="N",
                    help="the map at another microstep setting of the driver (the step scaled)")
    pm.add_argument("--csv", default=None, metavar="FILE", help="write the cells as CSV")
    pm.add_argument("--figure", default=None, metavar="FILE.png|FILE.svg",
                    help="draw the map for a paper (needs matplotlib: the plot extra)")
    common(pm)


def _figure(m: Any, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    k, a = np.array(m.kappas), np.array(m.pgas)
    err = np.full((a.size, k.size), np.nan)
    for i in range(k.size):
        for j in range(a.size):
            c = m.at(i, j)
            if c.status in ("within", "miss"):
                err[j, i] = 100 * max(abs(c.pga_error), abs(c.pgv_error) * 1.5, abs(c.pgd_error) * 1.5)
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    mesh = ax.pcolormesh(k, a, err, shading="nearest", cmap="viridis_r", vmin=0, vmax=6)
    fig.colorbar(mesh, label="predicted error, % of the PGA tolerance scale")
    for i in range(k.size):
        for j in range(a.size):
            c = m.at(i, j)
            if c.status == "refused":
                ax.text(k[i], a[j], c.code(), ha="center", va="center", fontsize=7, color="0.4")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("PGV/PGA (s)")
    ax.set_ylabel("PGA (g)")
    ax.set_title(f"acceptance map, {m.pulses_per_rev} pulses/rev")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def run_map(args: argparse.Namespace, calibration: Any) -> int:
    """calibration: commands.plan's (identified plant, calibrated step) of --calibration."""
    from drivers.rigconfig import load_rig
    from shakebot_tui.motion.acceptance import acceptance_map, default_axes, text_rows

    if not 4 <= args.grid <= 40:
        print("shakebot plan map: error: --grid must be 4-40 cells", file=sys.stderr)
        return 1
    rig = load_rig(args.rig)
    dynamics, step = calibration
    kappas, pgas = default_axes(args.grid, args.grid)
    m = acceptance_map(rig, gamma=args.gamma, dynamics=dynamics, step_m=step, mass_kg=args.specimen_mass,
                       kappas=kappas, pgas=pgas, pulses_per_rev=args.pulses_per_rev)
    if args.csv:
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=list(m.cells[0].row()))
        w.writeheader()
        for c in m.cells:
            w.writerow(c.row())
        from shakebot_tui.storage.atomic import atomic_write_text

        atomic_write_text(Path(args.csv), buf.getvalue())
    if args.figure:
        try:
            _figure(m, Path(args.figure))
        except ImportError:
            print("shakebot plan map: error: --figure needs matplotlib (pip install -e \".[plot]\")", file=sys.stderr)
            return 1
    n = m.counts()
    print(f"acceptance map: {rig.name}, {m.pulses_per_rev} pulses/rev, specimen {args.specimen_mass:g} kg"
          + ("" if dynamics is not None else " (no identified plant: fidelity not predicted; --calibration FILE)"))
    for line in text_rows(m):
        print(line)
    print(LEGEND)
    print(", ".join(f"{v} {k}" for k, v in sorted(n.items())))
    return 0
