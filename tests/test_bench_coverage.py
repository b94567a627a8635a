"""`shakebot bench coverage --quick` (issue 23's Done-when, quick form; `shakebot bench coverage`
runs four hidden plants): on a hidden 17 Hz / 0.04 / 6 ms table with an 80 um dead band and a weak
motor, every feasible motion is accepted, the TRUE bed (rig.sim) is within PGA 3 % / PGV 2 % /
PGD 2 % with shaped steps on at least 90 % of them (rounded steps on fewer), the prediction shown
before the shake is within 1 percentage point of the truth after it, and the shipped adaptive
profile finds every boundary within 0.02 g of the rocking theory (virtual clock: simulator truth,
no timing)."""

import json

from shakebot_tui import cli


def test_the_quick_coverage_bench_holds_the_issue_claims(capsys):
    assert cli.main(["bench", "coverage", "--quick", "--json"]) == 0
    rows = {r["name"]: r for r in json.loads(capsys.readouterr().out)["benchmarks"]}
    acc, shaped = rows["coverage.accepted"], rows["coverage.within_shaped"]
    assert acc["value"] == 100.0 and "refused for a non-physical reason: 0" in acc["note"]
    assert shaped["value"] >= 90.0 and shaped["baseline_value"] < shaped["value"]
    assert rows["coverage.prediction_error_worst"]["value"] <= 1.0
    assert rows["coverage.identified"]["value"] == 1.0
    adaptive = rows["coverage.adaptive_boundary_error_worst"]
    assert adaptive["value"] is not None and adaptive["value"] <= 0.02 and "4/4 lines found" in adaptive["note"]
