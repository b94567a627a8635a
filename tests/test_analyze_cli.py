"""`shakebot analyze` on the shared granite outcomes and on a session folder."""

import csv
import math
import sys
import json
from pathlib import Path

import numpy as np
import pytest

from drivers.physics.rocking import topples_cosine
from shakebot_tui.cli import main

GRANITE = Path(__file__).parent / "data" / "granite_shake_table_outcomes.csv"


def _run(capsys, *argv):
    rc = main(["analyze", *map(str, argv)])
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_granite_each_specimen_classified_at_least_88_percent_cross_validated(capsys):
    rc, out, err = _run(capsys, GRANITE, "--response-column", "specimen1_toppled,specimen2_toppled",
                        "--json", "--bootstrap", "20")
    assert rc == 0, err
    res = json.loads(out)
    specs = {s["name"]: s for s in res["specimens"]}
    assert set(specs) == {"specimen1_toppled", "specimen2_toppled"}
    for s in specs.values():
        assert s["n"] == 582 and s["folds"] == 5
        assert s["accuracy"] >= 0.88
        assert len(s["boundary"]) >= 5
        # the boundary falls with PGV/PGA (short pulses need more PGA), as in every PBR study
        pga = [p["pga_g"] for p in s["boundary"]]
        assert pga[0] > pga[-1]
    assert specs["specimen1_toppled"]["n_toppled"] == 243
    assert specs["specimen2_toppled"]["n_toppled"] == 193
    assert res["accuracy"] == min(s["accuracy"] for s in specs.values())


def test_granite_text_report_draws_the_diagram(capsys):
    rc, out, _ = _run(capsys, GRANITE, "--response-column", "specimen2_toppled",
                      "--bootstrap", "0", "--width", "50", "--height", "12")
    assert rc == 0
    assert "PGV/PGA s" in out and "fitted boundary" in out
    assert "accuracy (5-fold cross-validated)" in out
    assert out.count("|") >= 24


def _session(tmp_path, b=0.02, h=0.08):
    """A session folder whose outcomes come from the Housner block on a PGA x PGV/PGA grid."""
    d = tmp_path / "20260101-120000-demo"
    d.mkdir()
    (d / "session.toml").write_text(
        f'[session]\nname = "demo"\n\n[specimen]\nname = "block"\nhalf_width_m = {b}\n'
        f'half_height_m = {h}\n')
    header = ["trial", "motion_kind", "pga_g", "pgv_pga_s", "specimen", "response",
              "desired_pga_g", "achieved_pga_g", "outcome"]
    rows = []
    n = 0
    for kappa in (0.04, 0.06, 0.09, 0.13):
        for pga in np.arange(0.2, 0.56, 0.025):
            n += 1
            top = topples_cosine(float(pga), kappa, b, h)
            rows.append([n, "pulse", f"{pga:.4f}", kappa, "block", "toppled" if top else "balanced",
                         f"{pga:.4f}", f"{pga * 0.97:.4f}", "completed"])
    rows.append([n + 1, "pulse", "0.3", 0.06, "block", "unknown", "0.3", "", "completed"])
    with open(d / "trials.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)
    return d


def test_session_folder_boundary_lies_in_the_rocking_prediction_band(tmp_path, capsys):
    d = _session(tmp_path)
    rc, out, err = _run(capsys, d, "--json", "--bootstrap", "30")
    assert rc == 0, err
    res = json.loads(out)
    (s,) = res["specimens"]
    assert s["n"] == 60 and s["dropped"] == 1
    assert s["accuracy"] >= 0.9
    pred = res["prediction"]  # geometry read from session.toml
    assert pred["half_width_m"] == 0.02 and pred["uplift_g"] == pytest.approx(0.25)
    pk = np.array([p["pgv_pga_s"] for p in pred["boundary"]])
    lo = np.array([p["lower_g"] for p in pred["boundary"]])
    hi = np.array([p["upper_g"] for p in pred["boundary"]])
    for p in s["boundary"]:
        k = p["pgv_pga_s"]
        l, u = np.interp(np.log(k), np.log(pk), lo), np.interp(np.log(k), np.log(pk), hi)
        assert l - 0.02 <= p["pga_g"] <= u + 0.02, (k, p["pga_g"], l, u)
    assert s["in_prediction_band"] == 1.0 and s["prediction_overlap"] == 1.0
    # the signed gap fitted - theory is small: the outcomes are the nominal block's (grid 0.025 g)
    assert abs(s["theory_gap_g"]["median"]) < 0.02 and s["theory_gap_g"]["n"] >= 5
    (pga_ratio,) = [a for a in res["achieved_vs_desired"] if a["quantity"] == "PGA"]
    assert pga_ratio["median_ratio"] == pytest.approx(0.97, abs=1e-3)


def test_session_geometry_from_the_saved_profile_and_a_far_off_block(tmp_path, capsys):
    """No [specimen] in session.toml: the profile.toml saved in the folder gives the geometry.
    A much stouter block's theory (b = 0.04 m: uplift at 0.5 g) does not contain the boundary."""
    d = _session(tmp_path)
    (d / "session.toml").write_text('[session]\nname = "demo"\n')
    (d / "profile.toml").write_text('kind = "experiment"\nname = "demo"\n\n[specimen]\n'
                                    'name = "block"\nhalf_width_m = 0.04\nhalf_height_m = 0.08\n')
    rc, out, err = _run(capsys, d, "--json", "--bootstrap", "30")
    assert rc == 0, err
    res = json.loads(out)
    assert res["prediction"]["half_width_m"] == 0.04
    assert res["specimens"][0]["in_prediction_band"] == 0.0
    assert res["specimens"][0]["prediction_overlap"] == 0.0
    gap = res["specimens"][0]["theory_gap_g"]  # the data's block (uplift 0.25 g) sits far below
    assert gap["max"] < -0.15 and gap["median"] < -0.2


@pytest.mark.parametrize("argv,needle", [
    (["/no/such/file.csv"], "file not found"),
    ([str(GRANITE)], "no column 'response'"),
    ([str(GRANITE), "--pga-column", "PGA", "--response-column", "specimen1_toppled"], "no column 'PGA'"),
    ([str(GRANITE), "--response-column", "specimen1_toppled", "--half-width-m", "0.02"],
     "give both --half-width-m and --half-height-m"),
    ([str(GRANITE), "--response-column", "ground_motion"], "is not a response"),
    ([str(GRANITE), "--folds", "x"], "invalid int value"),  # argparse: was exit 2 + usage
    # was an OverflowError traceback drawing the diagram's log axis
    (["huge.csv"], "pga_g = '1e300': must be in (0, 100] g"),
    ([str(GRANITE), "--response-column", "specimen1_toppled", "--bootstrap", "100000000"],
     "[0, 10000]"),  # ran for ever
    # b/h = 2: Housner's e = 1 - 1.5 sin^2(atan 2) = 1 - 1.5 x 0.8 = -0.2 (was: "restitution e = -0.2")
    ([str(GRANITE), "--response-column", "specimen1_toppled", "--half-width-m", "0.02", "--half-height-m",
      "0.01"], "b/h must be <= 1.41"),
    # issue 13 item 10: sizes bounded, numbers validated, the allowed range named
    ([str(GRANITE), "--response-column", "specimen1_toppled", "--height", "999999999"], "--height 999999999: must be"),
    ([str(GRANITE), "--response-column", "specimen1_toppled", "--width", "100000000000000000000000000000000000"],
     "[10, 400]"),
    ([str(GRANITE), "--response-column", "specimen1_toppled", "--folds", "999999999"], "--folds 999999999: must be"),
    ([str(GRANITE), "--response-column", "specimen1_toppled", "--half-width-m", "1e-320", "--half-height-m", "0.1"],
     "--half-width-m 1e-320: must be a number in [0.0001, 10] m"),
    ([str(GRANITE), "--response-column", "specimen1_toppled", "--png", "out.xyz"], "--png out.xyz: unknown extension '.xyz' (allowed: .png, .svg, .pdf)"),
])
def test_bad_input_exits_1_with_one_line(capsys, tmp_path, argv, needle):
    (tmp_path / "huge.csv").write_text("pga_g,pgv_pga_s,response\n0.1,0.1,balanced\n1e300,0.1,toppled\n")
    argv = [str(tmp_path / a) if a == "huge.csv" else a for a in argv]
    try:
        rc, out, err = _run(capsys, *argv)
    except SystemExit as exc:  # argparse errors
        (rc, (out, err)) = exc.code, capsys.readouterr()
    assert rc == 1
    assert needle in err and len(err.strip().splitlines()) == 1
    assert out == ""


def test_png_without_matplotlib_says_so(capsys, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # as on a machine without the plot extra
    rc, _, err = _run(capsys, GRANITE, "--response-column", "specimen1_toppled", "--png",
                      tmp_path / "d.png")
    assert rc == 1 and "matplotlib" in err and not (tmp_path / "d.png").exists()


def test_png_draws_one_panel_per_specimen(capsys, tmp_path):
    import matplotlib  # noqa: F401 - the test extra installs it (the plot extra, for users)
    out = tmp_path / "granite.png"
    rc, _, _ = _run(capsys, GRANITE, "--response-column", "specimen1_toppled,specimen2_toppled", "--png", out)
    assert rc == 0
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    assert width > 1.8 * height  # two panels side by side


def _granite_json(capsys, *extra):
    rc, out, err = _run(capsys, GRANITE, "--response-column", "specimen1_toppled", "--json", *extra)
    assert rc == 0, err
    (s,) = json.loads(out)["specimens"]
    return s


def _motions():
    with open(GRANITE, newline="") as fh:
        return {r["ground_motion"].strip() for r in csv.DictReader(fh)}


def test_granite_scores_and_band_are_by_ground_motion(capsys):
    """The granite table's ground_motion column is found: the band resamples whole motions, and
    leave-one-motion-out scores sit beside the 5-fold ones, with log-loss and Brier."""
    s = _granite_json(capsys, "--bootstrap", "60")
    assert s["groups"] == {"column": "ground_motion", "n": len(_motions())}
    kf, gr = s["scores"]["kfold"], s["scores"]["group"]
    assert s["accuracy"] == kf["accuracy"] and kf["folds"] == 5
    assert gr["column"] == "ground_motion" and gr["folds"] == len(_motions())
    for sc in (kf, gr):
        assert 0.85 < sc["accuracy"] < 0.95
        assert sc["log_loss"] < 0.5 * sc["base_log_loss"] and sc["brier"] < 0.5 * sc["base_brier"]
    assert s["band"]["level"] == 0.9 and s["band"]["resample"] == "group"
    assert s["band"]["n_groups"] == len(_motions()) and s["band"]["n_boot"] > 50
    for p in s["boundary"]:
        assert p["simultaneous_lower_g"] <= p["lower_g"] <= p["pga_g"] <= p["upper_g"] <= p["simultaneous_upper_g"]


def test_group_band_is_wider_than_the_row_band_and_the_level_narrows_it(capsys):
    def widths(s):
        return np.array([math.log(p["upper_g"] / p["lower_g"]) for p in s["boundary"]])

    group = _granite_json(capsys, "--bootstrap", "150")
    rows = _granite_json(capsys, "--bootstrap", "150", "--group-column", "none")
    narrow = _granite_json(capsys, "--bootstrap", "150", "--level", "0.5")
    assert rows["band"]["resample"] == "row" and rows["groups"] is None and "group" not in rows["scores"]
    assert np.mean(widths(group)) > 1.1 * np.mean(widths(rows))
    assert narrow["band"]["level"] == 0.5 and np.all(widths(narrow) < widths(group))


def test_text_states_the_band_level_and_the_group_scores(capsys):
    rc, out, _ = _run(capsys, GRANITE, "--response-column", "specimen2_toppled", "--bootstrap", "30",
                      "--level", "0.8")
    assert rc == 0
    assert "80 % bootstrap bands (30 resamples of the" in out and "ground_motion groups" in out
    assert "80 % band g" in out and ": 80 % band" in out
    assert "leave-one-ground_motion-out (" in out and "log-loss" in out and "Brier" in out


def test_boundary_beyond_the_tested_pga_is_marked_and_the_diagram_clipped(capsys):
    s = _granite_json(capsys, "--bootstrap", "0")
    a_max = max(float(r["pga_g"]) for r in csv.DictReader(open(GRANITE, newline="")))
    first = s["boundary"][0]  # PGV/PGA 0.0101 s: the fit says ~4.4 g, nobody shook it that hard
    assert first["pga_g"] > first["tested_pga_max_g"] and first["extrapolated"]
    assert first["pgv_pga_s"] in s["extrapolated_pgv_pga_s"]
    for p in s["boundary"]:
        inside = p["tested_pga_min_g"] <= p["pga_g"] <= p["tested_pga_max_g"]
        assert p["extrapolated"] == (not inside)
    assert not all(p["extrapolated"] for p in s["boundary"])
    rc, out, _ = _run(capsys, GRANITE, "--response-column", "specimen1_toppled", "--bootstrap", "0")
    top = float(out.split("PGA g\n", 1)[1].split("|", 1)[0])
    assert top < 1.3 * a_max < first["pga_g"]   # the axis follows the trials, not the 4.4 g
    assert ". extrapolated" in out and "extrapolated at" in out


def test_cv_group_without_groups_is_refused(capsys, tmp_path):
    d = _session(tmp_path)
    rc, out, err = _run(capsys, d, "--cv", "group")
    assert rc == 1 and "--cv group: the trials come in no groups" in err and out == ""
    rc, out, err = _run(capsys, GRANITE, "--response-column", "specimen1_toppled", "--level", "1.5")
    assert rc == 1 and "--level 1.5: must be a number in [0.5, 0.999]" in err


def test_fragility_is_in_the_json_the_text_and_the_csv(capsys, tmp_path):
    """Per-line lognormal medians sit on the fitted boundary's neighbourhood and the contours
    order 10 % < 50 % < 90 %; the CSV holds one row per line with the JSON's numbers."""
    out_csv = tmp_path / "fragility.csv"
    s = _granite_json(capsys, "--bootstrap", "0", "--fragility-csv", out_csv)
    frag = s["fragility"]
    assert frag["level"] == 0.9 and [c["p"] for c in frag["contours"]] == [0.1, 0.5, 0.9]
    c10, c50, c90 = (np.array(c["pga_g"]) for c in frag["contours"])
    assert np.all(c10 < c50) and np.all(c50 < c90)
    np.testing.assert_allclose(c50, [p["pga_g"] for p in s["boundary"]])
    lines = frag["lines"]
    assert sum(ln["n"] for ln in lines) == 582 and len(lines) >= 5
    fitted = [ln for ln in lines if ln["beta"] is not None]
    assert len(fitted) >= 5
    lk = np.log([p["pgv_pga_s"] for p in s["boundary"]])
    for ln in fitted:  # each line's own median within a factor 1.5 of the 2-D fit's boundary there
        b = math.exp(np.interp(math.log(ln["pgv_pga_s"]), lk, np.log(c50)))
        assert 1 / 1.5 < ln["median_g"] / b < 1.5
        assert ln["median_lo_g"] < ln["median_g"] < ln["median_hi_g"] and ln["beta_lo"] < ln["beta"] < ln["beta_hi"]
    rows = list(csv.DictReader(open(out_csv, newline="")))
    assert len(rows) == len(lines) and rows[0]["specimen"] == "specimen1_toppled"
    for r, ln in zip(rows, lines):
        assert float(r["median_g"]) == pytest.approx(ln["median_g"], rel=1e-5) and int(r["n"]) == ln["n"]
    rc, out, _ = _run(capsys, GRANITE, "--response-column", "specimen1_toppled", "--bootstrap", "0")
    assert "fragility per PGV/PGA line (lognormal, 90 % intervals)" in out and "P(topple) 10 % - 90 %" in out


@pytest.mark.parametrize("argv,needle", [
    (["--fragility-csv", "out.txt"], "--fragility-csv out.txt: the file name must end in .csv"),
    (["--fragility-csv", "/no/such/dir/f.csv"], "folder /no/such/dir does not exist"),
])
def test_bad_export_paths_are_refused_in_one_line(capsys, argv, needle):
    rc, out, err = _run(capsys, GRANITE, "--response-column", "specimen1_toppled", *argv)
    assert rc == 1 and needle in err and len(err.strip().splitlines()) == 1 and out == ""


def test_boundary_csv_holds_the_jsons_boundary(capsys, tmp_path):
    f = tmp_path / "boundary.csv"
    rc, out, err = _run(capsys, GRANITE, "--response-column", "specimen1_toppled,specimen2_toppled",
                        "--bootstrap", "40", "--boundary-csv", f, "--json")
    assert rc == 0, err
    res = json.loads(out)
    rows = list(csv.DictReader(open(f, newline="")))
    assert list(rows[0])[:5] == ["specimen", "pgv_pga_s", "pga_g", "lo", "hi"]
    expected = [(s["name"], p) for s in res["specimens"] for p in s["boundary"]]
    assert len(rows) == len(expected) == 24
    for r, (name, p) in zip(rows, expected):
        assert r["specimen"] == name and r["level"] == "0.9" and r["resample"] == "group"
        for col, key in (("pgv_pga_s", "pgv_pga_s"), ("pga_g", "pga_g"), ("lo", "lower_g"), ("hi", "upper_g"),
                         ("simultaneous_lo", "simultaneous_lower_g"), ("tested_pga_max_g", "tested_pga_max_g")):
            assert float(r[col]) == pytest.approx(p[key], rel=1e-5)
        assert r["extrapolated"] == str(int(p["extrapolated"]))


@pytest.mark.parametrize("ext,magic", [(".svg", b"<?xml"), (".pdf", b"%PDF")])
def test_the_diagram_can_be_svg_or_pdf(capsys, tmp_path, ext, magic):
    out = tmp_path / f"granite{ext}"
    rc, _, err = _run(capsys, GRANITE, "--response-column", "specimen1_toppled", "--bootstrap", "0", "--png", out)
    assert rc == 0, err
    assert out.read_bytes()[:len(magic)] == magic


def _named_session(tmp_path, name, b, sub):
    d = _session(tmp_path / sub, b=b)
    f = d / "trials.csv"
    f.write_text(f.read_text().replace(",block,", f",{name},"))
    return d


def test_several_sessions_of_one_specimen_merge_and_of_two_sit_side_by_side(tmp_path, capsys):
    for sub in ("a", "b", "c"):
        (tmp_path / sub).mkdir()
    a = _named_session(tmp_path, "slim", 0.02, "a")
    b = _named_session(tmp_path, "slim", 0.02, "b")
    c = _named_session(tmp_path, "stout", 0.03, "c")
    rc, out, err = _run(capsys, a, b, "--json", "--bootstrap", "20")
    assert rc == 0, err
    (s,) = json.loads(out)["specimens"]
    assert s["name"] == "slim" and s["n"] == 120 and s["dropped"] == 2
    rc, out, err = _run(capsys, a, b, c, "--json", "--bootstrap", "20", "--png", tmp_path / "both.png")
    assert rc == 0, err
    specs = {x["name"]: x for x in json.loads(out)["specimens"]}
    assert set(specs) == {"slim", "stout"} and specs["slim"]["n"] == 120 and specs["stout"]["n"] == 60
    # the stouter block (uplift 0.375 g instead of 0.25 g) needs more PGA on every line
    for p, q in zip(specs["slim"]["boundary"], specs["stout"]["boundary"]):
        if p["pgv_pga_s"] == q["pgv_pga_s"]:
            assert q["pga_g"] > p["pga_g"]
    data = (tmp_path / "both.png").read_bytes()
    assert int.from_bytes(data[16:20], "big") > 1.8 * int.from_bytes(data[20:24], "big")


def test_outcomes_in_different_terms_are_not_mixed(tmp_path, capsys):
    d = _session(tmp_path)   # no achieved PGV/PGA column: fitted in the file's columns
    other = tmp_path / "achieved.csv"  # every trial measured: fitted in achieved terms
    other.write_text("pga_g,pgv_pga_s,response,achieved_pga_g,achieved_pgv_pga_s\n"
                     "0.2,0.05,balanced,0.21,0.05\n0.5,0.05,toppled,0.52,0.05\n")
    rc, out, err = _run(capsys, d, other)
    assert rc == 1 and "cannot merge outcomes in different terms" in err and out == ""
