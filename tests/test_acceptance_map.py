"""The acceptance map (issue 23 item 6): every cell planned as the engine plans it. Refused cells
name the physical limit the closed-form pulse peaks say binds; accepted ones carry the prediction;
a finer microstep setting shrinks what rounded steps miss; `shakebot plan map` prints it, writes
every cell as CSV and draws a figure."""

from __future__ import annotations

import csv
import dataclasses


from drivers.rigconfig import G, load_rig
from shakebot_tui import cli
from shakebot_tui.motion.acceptance import acceptance_map, text_rows
from shakebot_tui.motion.dynamics import PlantModel

CFG = load_rig()
PLANT = PlantModel(30.0, 0.06, 0.004, backlash_m=3e-5)
KAPPAS, PGAS = (0.01, 0.05, 0.2, 0.5), (0.05, 0.2, 0.6, 1.2)


def test_refused_cells_name_the_limit_the_pulse_physics_says_binds():
    m = acceptance_map(CFG, dynamics=PLANT, kappas=KAPPAS, pgas=PGAS)
    usable = CFG.mechanics.travel_between_switches_m - 2 * CFG.mechanics.travel_margin_m
    for c in m.cells:
        pgv, pgd = c.pga_g * G * c.pgv_pga_s, 2 * c.pga_g * G * c.pgv_pga_s ** 2
        steps = pgd / CFG.mechanics.step_m
        if pgv > 0.5 or pgd > usable or steps < 2:
            assert c.status == "refused" and c.code() in "VTR", c
        elif pgv < 0.49 and pgd < 0.99 * usable and steps > 2.1:
            assert c.status in ("within", "miss") and abs(c.pga_error) < 1.0, c
    assert len(text_rows(m)) == len(PGAS) + 2


def test_a_finer_microstep_setting_shrinks_what_rounded_steps_miss():
    rounded = dataclasses.replace(CFG, fidelity=dataclasses.replace(CFG.fidelity, shaping=False))
    coarse = acceptance_map(rounded, dynamics=PLANT, kappas=(0.05, 0.1, 0.2), pgas=(0.05, 0.1, 0.2))
    fine = acceptance_map(rounded, dynamics=PLANT, kappas=(0.05, 0.1, 0.2), pgas=(0.05, 0.1, 0.2), pulses_per_rev=8000)
    assert fine.pulses_per_rev == 8000
    assert coarse.counts().get("miss", 0) > fine.counts().get("miss", 0)
    shaped = acceptance_map(CFG, dynamics=PLANT, kappas=(0.05, 0.1, 0.2), pgas=(0.05, 0.1, 0.2))
    assert shaped.counts().get("miss", 0) == 0             # shaped steps at the shipped setting


def test_plan_map_prints_writes_csv_and_a_figure(tmp_path, capsys):
    out_csv, fig = tmp_path / "map.csv", tmp_path / "map.png"
    assert cli.main(["plan", "map", "--grid", "4", "--csv", str(out_csv), "--figure", str(fig)]) == 0
    text = capsys.readouterr().out
    assert "acceptance map" in text and "not predicted" in text and "refused: T travel" in text
    rows = list(csv.DictReader(out_csv.open()))
    assert len(rows) == 16 and {r["status"] for r in rows} <= {"refused", "unpredicted"}
    assert fig.stat().st_size > 1000
    assert cli.main(["plan", "map", "--grid", "2"]) == 1
