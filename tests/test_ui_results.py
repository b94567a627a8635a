"""Results (issue 14 item 15, in part): every trial is counted (aborted and unanswered too), the
result column is one whole word at 80 columns, and Enter on a trial opens its report."""

from __future__ import annotations

import asyncio

from shakebot_tui.storage.session import Session
from shakebot_tui.ui.screens.report import ReportScreen
from shakebot_tui.ui.screens.results import ResultsScreen, counts_text, result_of
from shakebot_tui.ui.testing import close_sim_app, on_screen, quick_rig_file, screen_text, sim_app, wait_for

ROWS = [dict(trial=1, outcome="completed", response="toppled", motion_kind="pulse", pga_g=0.3, pgv_pga_s=0.1,
             desired_pga_g=0.3, achieved_pga_g=0.31),
        dict(trial=2, outcome="completed", response="balanced", motion_kind="pulse", pga_g=0.2, pgv_pga_s=0.1),
        dict(trial=3, outcome="aborted", response="unknown", motion_kind="pulse", pga_g=0.25, pgv_pga_s=0.1,
             reason="estop: pressed in the console (F1 / Esc Esc)"),
        dict(trial=4, outcome="completed", response="unknown", motion_kind="pulse", pga_g=0.22, pgv_pga_s=0.1)]


async def _open_results(pilot, path):
    """Results (s), then the session at path opened afresh (the console's own session is newer)."""
    await pilot.press("s")
    res = await on_screen(pilot, ResultsScreen)
    assert await wait_for(pilot, lambda: res.opened is not None, 10)
    res.opened = None
    res.open_session(path)
    return res


def _info(res) -> str:
    return str(res.query_one("#results-info").render()).replace("\n", " ")


def test_counts_and_result_words():
    assert [result_of(r) for r in ROWS] == ["toppled", "balanced", "aborted", "unknown"]
    assert counts_text(ROWS) == "4 trial(s): 1 toppled, 1 balanced, 1 aborted, 1 unanswered"
    assert counts_text([]) == "0 trial(s)"


def test_results_count_every_trial_and_open_a_trials_report(tmp_path):
    s = Session.create(tmp_path, "results test")
    for r in ROWS:
        s.append_trial(r)

    async def go():
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path))
        try:
            async with app.run_test(size=(80, 24)) as pilot:
                res = await _open_results(pilot, s.path)
                await pilot.pause(0.2)
                info = _info(res)
                assert "4 trial(s): 1 toppled, 1 balanced, 1 aborted, 1 unanswered" in info
                text = screen_text(app)
                assert "toppled" in text and "aborted" in text and "toppl " not in text
                table = res.query_one("#results-table")
                table.focus()
                table.move_cursor(row=2)
                await pilot.press("enter")
                report = await on_screen(pilot, ReportScreen, 10)
                assert report is not None and report.row["trial"] == 3
                assert "estop" in screen_text(app)
        finally:
            close_sim_app(app)

    asyncio.run(go())


def test_results_show_the_fit_accuracy_and_housners_theory_for_the_block(tmp_path):
    """Issue 14 item 15: the fit's accuracy and the theory line (with how many trials theory gets
    right), for a block of known b, h; a 0.15 g trial cannot even rock it (below g b / h = 0.25 g)."""
    from drivers.physics.rocking import topples_cosine

    b, h = 0.02, 0.08
    trials = [(0.15, 0.1, "balanced"), (0.2, 0.05, "balanced"), (0.6, 0.1, "toppled"),
              (0.7, 0.06, "toppled"), (0.22, 0.15, "balanced"), (0.9, 0.15, "toppled"), (0.3, 0.03, "toppled")]
    s = Session.create(tmp_path, "theory test")
    for i, (a, k, resp) in enumerate(trials, 1):
        s.append_trial(dict(trial=i, outcome="completed", response=resp, motion_kind="pulse", pga_g=a,
                            pgv_pga_s=k, half_width_m=b, half_height_m=h))
    agree = sum(topples_cosine(a, k, b, h) == (resp == "toppled") for a, k, resp in trials)
    assert agree < len(trials)          # the 0.3 g / 0.03 s "toppled" answer is one theory disputes

    async def go():
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path))
        try:
            async with app.run_test(size=(120, 40)) as pilot:
                res = await _open_results(pilot, s.path)
                info = lambda: _info(res)  # noqa: E731
                assert "theory (Housner): computing" in info()
                assert await wait_for(pilot, lambda: "agrees with" in info(), 30)
                text, line = info(), res.query_one("#results-diagram").prediction
        finally:
            close_sim_app(app)
        assert f"agrees with {agree} of {len(trials)} answered trials (under each trial's cosine pulse)" in text
        assert "fit: " in text and f"of {len(trials)} answered trials on their side" in text
        assert line is not None and min(line[1]) > b / h and all(0.025 < k < 0.2 for k in line[0])

    asyncio.run(go())


def test_theory_agreement_takes_each_rows_theory_under_the_measured_motion():
    """A trial's stored theory_outcome (the engine's rocking integration under the bed motion it
    measured) is what theory is judged by, not a recomputation under the planned cosine pulse;
    a row without one falls back to its pulse, and the results line says which was used."""
    from drivers.physics.rocking import topples_cosine
    from shakebot_tui.ui.boundary import diagram_points, theory_agreement, theory_basis

    b, h = 0.02, 0.08
    # planned 0.6 g / 0.1 s topples this block in theory; the bed made less, the engine's theory under
    # what it made says balanced, and the rock stayed up
    assert topples_cosine(0.6, 0.1, b, h)
    rows = [dict(trial=1, outcome="completed", response="balanced", motion_kind="pulse", pga_g=0.6,
                 pgv_pga_s=0.1, theory_outcome="balanced"),
            dict(trial=2, outcome="completed", response="toppled", motion_kind="pulse", pga_g=0.7,
                 pgv_pga_s=0.06, theory_outcome=""),
            dict(trial=3, outcome="completed", response="unknown", motion_kind="pulse", pga_g=0.3,
                 pgv_pga_s=0.1, theory_outcome="toppled")]
    pts = diagram_points(rows, "requested")
    assert [p.theory for p in pts] == ["balanced", "", "toppled"]
    assert theory_agreement(b, h, pts) == (1 + int(topples_cosine(0.7, 0.06, b, h)), 2, 1)
    assert theory_basis(1, 2) == " (1 under the measured bed motion, 1 under their cosine pulse)"
    assert theory_basis(2, 2) == " (under the measured bed motion)"
    assert theory_basis(0, 2) == " (under each trial's cosine pulse)" and theory_basis(0, 0) == ""


def test_results_show_each_lines_lognormal_fragility(tmp_path):
    """Issue 15 item 3 in the console: a line of trials drawn from a known lognormal fragility
    (median 0.35 g, beta 0.15) shows a median whose interval holds the true one."""
    import re

    import numpy as np
    from scipy import stats

    rng = np.random.default_rng(7)
    pga = np.exp(rng.uniform(np.log(0.2), np.log(0.6), 60))
    toppled = rng.random(60) < stats.norm.cdf(np.log(pga / 0.35) / 0.15)
    s = Session.create(tmp_path, "fragility test")
    for i, (a, t) in enumerate(zip(pga, toppled), 1):
        s.append_trial(dict(trial=i, outcome="completed", response="toppled" if t else "balanced",
                            motion_kind="pulse", pga_g=float(a), pgv_pga_s=0.1))

    async def go():
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path))
        try:
            async with app.run_test(size=(120, 40)) as pilot:
                res = await _open_results(pilot, s.path)
                await pilot.pause(0.2)
                return _info(res)
        finally:
            close_sim_app(app)

    info = asyncio.run(go())
    m = re.search(r"PGV/PGA 0.1 s \(60 trials\): median ([\d.]+) g \[([\d.]+), ([\d.]+)\], beta ([\d.]+)", info)
    assert m, info
    median, lo, hi, beta = map(float, m.groups())
    assert lo <= 0.35 <= hi and lo <= median <= hi and 0.05 < beta < 0.4
