"""`shakebot bench --quick`: JSON shape, and the step generation rows against their baselines."""

import json

import pytest

from drivers.rigconfig import Mechanics
from shakebot_tui import cli


def test_bench_json_quick(capsys):
    rc = cli.main(["bench", "--quick", "--json", "--only", "stepgen"])
    out = capsys.readouterr().out
    assert rc == 0
    d = json.loads(out)
    assert {"machine", "benchmarks"} <= set(d)
    assert d["machine"]["cpu_count"] >= 1
    rows = {r["name"]: r for r in d["benchmarks"]}
    for r in rows.values():
        assert {"name", "value", "unit", "baseline", "baseline_value", "ratio"} <= set(r)
    # speeds depend on the machine's load: the targets (>= 500x, >= 20x) are read off `shakebot bench`
    assert rows["stepgen.real_time_factor"]["value"] > 0 and rows["stepgen.steps_per_s"]["ratio"] > 0
    half = Mechanics().step_m / 2 * 1e6
    for name in ("stepgen.max_error_record", "stepgen.max_error_pulse"):
        r = rows[name]
        assert r["value"] <= half + 1e-3  # ours: half a step (um)
        assert r["baseline_value"] > 5 * half  # the 5 ms velocity hold: millimetres
        assert r["ratio"] == pytest.approx(r["baseline_value"] / r["value"])


def test_hold_method_drifts_and_ours_does_not():
    import numpy as np

    from shakebot_tui.benchmarks.stepgen import hold_method_steps, synthetic_record
    from shakebot_tui.motion.stepgen import generate_steps

    step = Mechanics().step_m
    rec = synthetic_record(10.0, 0.5)
    hold = hold_method_steps(rec, step)
    ours = generate_steps(rec, step)
    # the hold method emits |v|/step pulses per second: same order of step count, wrong positions
    assert abs(len(hold) - len(ours)) < 0.05 * len(ours)
    t = np.linspace(0, rec.duration_s, 20_001)
    cum = lambda s: np.concatenate([[0], np.cumsum(s.dirs.astype(np.int64))])[
        np.searchsorted(s.times_s, t, side="right")] * step
    assert np.max(np.abs(cum(ours) - rec.position(t))) <= step / 2 + 1e-9 + 0.5 * 1e-6
    assert np.max(np.abs(cum(hold) - rec.position(t))) > 5 * step


def test_bench_table_and_unknown_module(capsys):
    assert cli.main(["bench", "--quick", "--only", "stepgen"]) == 0
    assert "stepgen.real_time_factor" in capsys.readouterr().out
    assert cli.main(["bench", "--only", "nope"]) == 1
    assert "nope" in capsys.readouterr().err


def test_bad_arguments_exit_1_with_one_line(capsys):
    """Was argparse's exit 2 + usage, which the CLI uses for envelope failures / faults."""
    with pytest.raises(SystemExit) as exc:
        cli.main(["bench", "--only"])
    assert exc.value.code == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--only" in err[0]


def test_ui_bench_reports_ratios_against_its_baselines(capsys):
    """`bench --only ui`: the console's real-time figures as ratios (shape and arithmetic only: the
    values depend on the machine's load, which is why they are a benchmark and not a test)."""
    assert cli.main(["bench", "--quick", "--json", "--only", "ui"]) == 0
    rows = {r["name"]: r for r in json.loads(capsys.readouterr().out)["benchmarks"]}
    assert set(rows) == {"ui.first_screen", "ui.gauge_rate", "ui.underruns"}
    fs, gr, un = rows["ui.first_screen"], rows["ui.gauge_rate"], rows["ui.underruns"]
    assert fs["unit"] == "ms" and fs["value"] > 0 and fs["baseline_value"] > 0
    assert fs["ratio"] == pytest.approx(fs["baseline_value"] / fs["value"])
    assert gr["unit"] == "Hz" and gr["baseline_value"] == 15.0 and gr["value"] >= 0
    assert gr["ratio"] == pytest.approx(gr["value"] / gr["baseline_value"])
    # a loaded machine may stall the real-time trial: the bench reports it, it does not crash
    assert un["unit"] == "count" and un["value"] >= 0
    assert "outcome completed" in un["note"] or "outcome aborted (step_stall" in un["note"], un["note"]


def test_fidelity_bench_holds_the_readme_claims(capsys):
    """`bench --quick --only fidelity`: on a hidden 30 Hz / 0.08 / 4 ms plant with backlash, the
    identified, compensated drive puts the TRUE bed within 3 % PGA (like for like) and 2 % PGV/PGD
    of the target for every motion the planner accepts, and the uncompensated command does not
    (virtual clock: the figures are the simulator's truth, not timings)."""
    assert cli.main(["bench", "--quick", "--json", "--only", "fidelity"]) == 0
    rows = {r["name"]: r for r in json.loads(capsys.readouterr().out)["benchmarks"]}
    assert rows["fidelity.identified"]["value"] == 1.0
    assert "30 Hz/0.08/4 ms -> 30." in rows["fidelity.identified"]["note"]
    pga, pgv, pgd = (rows[f"fidelity.{k}_error_worst"] for k in ("pga", "pgv", "pgd"))
    assert pga["value"] <= 3.0 and pgv["value"] <= 2.0 and pgd["value"] <= 2.0
    assert pga["baseline_value"] > 10.0                   # uncompensated, the same motions miss
    assert pga["ratio"] == pytest.approx(pga["baseline_value"] / pga["value"])
    played = int(pga["note"].split("/")[1].split()[0])
    assert played >= 3 and pga["note"].startswith(f"target 3 %; {played}/{played} played")
