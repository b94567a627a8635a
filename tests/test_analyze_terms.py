"""`analyze` fits in achieved terms by default (the bed's measured PGA and PGV/PGA), says which,
and falls back to requested terms only with the reason."""

import json

import numpy as np

from shakebot_tui import cli


def _csv(path, achieved=True, missing=0):
    rng = np.random.default_rng(1)
    lines = ["trial,pga_g,pgv_pga_s,achieved_pga_g,achieved_pgv_pga_s,outcome,response"]
    for i in range(40):
        k = float(rng.choice([0.05, 0.1, 0.2]))
        a = float(rng.uniform(0.1, 0.6))
        ach = 1.2 * a                                  # the bed overshot by 20 %
        resp = "toppled" if ach > 0.3 * (0.1 / k) ** 0.3 else "balanced"
        cells = [str(i + 1), f"{a:.4f}", f"{k}", f"{ach:.4f}" if achieved and i >= missing else "",
                 f"{k * 0.95}" if achieved and i >= missing else "", "completed", resp]
        lines.append(",".join(cells))
    path.write_text("\n".join(lines) + "\n")
    return path


def _run(capsys, *argv):
    assert cli.main(["analyze", *argv, "--json", "--bootstrap", "0"]) == 0
    return json.loads(capsys.readouterr().out)


def test_achieved_terms_by_default_and_the_boundary_moves_with_them(tmp_path, capsys):
    f = _csv(tmp_path / "t.csv")
    ach = _run(capsys, str(f))
    assert ach["terms"] == "achieved" and ach["columns"] == ["achieved_pga_g", "achieved_pgv_pga_s"]
    req = _run(capsys, str(f), "--terms", "requested")
    assert req["terms"] == "requested" and req["columns"] == ["pga_g", "pgv_pga_s"]
    # the outcomes follow the achieved PGA (1.2 x requested): the requested boundary sits ~1/1.2 lower
    def at(out, k):
        pts = [(p["pgv_pga_s"], p["pga_g"]) for p in out["specimens"][0]["boundary"] if p["pga_g"]]
        ks, gs = zip(*pts)
        return float(np.exp(np.interp(np.log(k), np.log(ks), np.log(gs))))

    assert 1.1 < at(ach, 0.1 * 0.95) / at(req, 0.1) < 1.3


def test_missing_achieved_values_fall_back_with_the_reason(tmp_path, capsys):
    out = _run(capsys, str(_csv(tmp_path / "t.csv", missing=3)))
    assert out["terms"] == "requested" and "missing for 3 of 40" in out["terms_note"]
    out = _run(capsys, str(_csv(tmp_path / "u.csv", achieved=False)))
    assert out["terms"] == "requested" and "missing for 40 of 40" in out["terms_note"]


def test_explicit_columns_win_and_text_says_which_terms(tmp_path, capsys):
    f = _csv(tmp_path / "t.csv")
    out = _run(capsys, str(f), "--pga-column", "pga_g", "--pgv-pga-column", "pgv_pga_s")
    assert out["terms"] == "columns given"
    assert cli.main(["analyze", str(f), "--bootstrap", "0"]) == 0
    assert "Terms: achieved (PGA achieved_pga_g, PGV/PGA achieved_pgv_pga_s)" in capsys.readouterr().out
