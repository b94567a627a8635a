"""Issue 16 item 5: the CPU budget row's structure (`shakebot bench --only cpu`). Its timings are
read off the bench, never asserted here."""

import json

import pytest

from shakebot_tui import cli
from shakebot_tui.benchmarks import MODULES
from shakebot_tui.benchmarks.cpu import PI4_CORE_FACTOR, TARGET_PI4_CORES


def test_cpu_budget_rows(capsys):
    assert "cpu" in MODULES
    assert cli.main(["bench", "--quick", "--json", "--only", "cpu"]) == 0
    rows = {r["name"]: r for r in json.loads(capsys.readouterr().out)["benchmarks"]}
    assert set(rows) == {"cpu.host_s_per_trial_s", "cpu.pi4_core_equivalent", "cpu.post_trial_s_per_trial_s",
                         "cpu.reader_ms_per_frame", "cpu.pi4_tracked_fps"}
    reader = rows["cpu.reader_ms_per_frame"]
    assert reader["value"] > 0 and reader["baseline_value"] > 0 and "cornerSubPix" in reader["baseline"]
    assert reader["ratio"] == pytest.approx(reader["baseline_value"] / reader["value"])
    host, pi4 = rows["cpu.host_s_per_trial_s"], rows["cpu.pi4_core_equivalent"]
    assert host["value"] > 0 and host["unit"] == "CPU s / trial s"
    assert "100 fps" in host["note"] and "200 Hz" in host["note"] and "rendering excluded" in host["note"]
    # the Pi 4 figure is this machine's CPU times the stated factor, against the 0.5-core target
    assert pi4["value"] == pytest.approx(host["value"] * PI4_CORE_FACTOR)
    assert pi4["baseline_value"] == TARGET_PI4_CORES == 0.5 and pi4["unit"] == "Pi 4 cores"
    assert pi4["ratio"] == pytest.approx(TARGET_PI4_CORES / pi4["value"])
    assert f"x {PI4_CORE_FACTOR}" in pi4["note"]
    assert rows["cpu.post_trial_s_per_trial_s"]["value"] > 0
    fps = rows["cpu.pi4_tracked_fps"]
    assert fps["unit"] == "fps" and fps["baseline_value"] == 100.0 and 20.0 <= fps["value"] <= 100.0
    assert "perception.budget" in fps["note"] and "holds up to" in fps["note"] and "1 frame in" in fps["note"]


def test_the_budget_row_is_what_the_reader_would_choose_on_a_pi4():
    """Scripted per-frame costs (no timing): 1.6 ms here = 7.2 ms on the Pi 4 = 0.72 core at 100 fps."""
    from shakebot_tui.benchmarks.cpu import pi4_choice

    fits, st = pi4_choice(0.0016)
    assert fits == pytest.approx(0.35 / (0.0016 * PI4_CORE_FACTOR))    # ~49 fps fit the 0.35-core budget
    assert st.decimation == 3 and st.processed_fps == pytest.approx(100 / 3) and not st.short
    fits, st = pi4_choice(0.0005)                                          # 2.25 ms on the Pi: fits at 100
    assert st.decimation == 1 and fits > 100
    fits, st = pi4_choice(0.010)                                           # 45 ms: not even 20 fps fit
    assert st.decimation == 5 and st.short and fits < 20


def test_every_stage_is_measured_and_the_trial_is_at_the_stated_rates():
    from shakebot_tui.benchmarks.cpu import measure

    m = measure(quick=True)
    assert {"tracker", "accelerometer", "worker", "post"} <= set(m)
    assert all(m[k] > 0 for k in ("tracker", "accelerometer", "worker", "post"))
    assert m["frames"] == pytest.approx(m["duration_s"] * 100.0, abs=2)


def test_the_readme_states_the_budgets_constants():
    """The README's CPU paragraph quotes the bench's stated factor and target and the reader's
    budget: they must be the code's."""
    from pathlib import Path

    from shakebot_tui.perception.budget import DEFAULT_BUDGET_CORES, BudgetPolicy

    text = " ".join((Path(__file__).resolve().parents[1] / "README.md").read_text().split())
    assert f"a stated per-core factor of {PI4_CORE_FACTOR:g}" in text
    assert f"against the {TARGET_PI4_CORES:g}-core target" in text
    assert f"over a budget of {DEFAULT_BUDGET_CORES:.2f} of a core" in text
    assert f"never below {BudgetPolicy().min_fps:g} fps" in text
