"""Widgets and the trial form's live validation, without the app: checked against closed-form
cosine-pulse physics and the rig's limits, and against where things must land on the screen."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drivers.rigconfig import G, load_rig
from shakebot_tui.ui.canvas import Axis, Canvas
from shakebot_tui.ui.preview import parse_number, pulse_preview
from shakebot_tui.ui.widgets.diagram import BOTH, DiagramPoint, diagram_lines
from shakebot_tui.ui.widgets.gauge import gauge_text
from shakebot_tui.ui.widgets.position import position_text
from shakebot_tui.ui.widgets.trace import _decimate

MECH = load_rig().mechanics


def _closed_form_max_pga_g(kappa: float, mass_kg: float) -> float:
    """Largest cosine-pulse PGA (g) at PGV/PGA = kappa: PGV = a kappa, peak displacement
    2A = 2 a kappa^2 (A = a / w^2, w = 1/kappa) within the usable travel, a within the payload's
    force limit."""
    usable = MECH.travel_between_switches_m - 2 * MECH.travel_margin_m
    by_v = MECH.max_velocity_mps / (G * kappa)
    by_d = usable / (2 * G * kappa ** 2)
    by_a = MECH.max_acceleration_for(mass_kg) / G
    return min(by_v, by_d, by_a)


@pytest.mark.parametrize("pga,kappa,mass", [(0.3, 0.1, 0.5), (0.05, 0.4, 0.0), (0.8, 0.03, 2.0),
                                            (1.0, 0.2, 1.0)])
def test_pulse_preview_matches_closed_form(pga, kappa, mass):
    p = pulse_preview(f"{pga}", f"{kappa}", MECH, gamma=1.0, mass_kg=mass)
    f = 1 / (2 * math.pi * kappa)
    amp = pga * G / (4 * math.pi ** 2 * f ** 2)
    assert p.frequency_hz == pytest.approx(f, rel=1e-9)
    assert p.amplitude_m == pytest.approx(amp, rel=1e-9)
    assert p.pgv_mps == pytest.approx(2 * math.pi * amp * f, rel=1e-9)
    assert p.peak_disp_m == pytest.approx(2 * amp, rel=1e-3)
    best = _closed_form_max_pga_g(kappa, mass)
    assert p.max_pga_g == pytest.approx(best, rel=2e-3)
    assert abs(pga - best) > 0.01 * best          # the cases are clear-cut on purpose
    assert p.ok == (pga < best)
    if not p.ok:
        assert p.violations and all(isinstance(v, str) and v for v in p.violations)


def test_pulse_preview_checks_gamma_x_the_motion():
    """The table plays gamma x the pulse: 0.5048 g at PGV/PGA 0.1 s is 0.495 m/s desired, but
    0.515 m/s commanded with a calibrated gamma of 1.04, which the engine refuses (the form said
    "envelope passes"). The largest PGA is the one whose commanded PGV is the rig's 0.5 m/s."""
    ok = pulse_preview("0.5048", "0.1", MECH, gamma=1.0)
    assert ok.ok and ok.max_pga_g == pytest.approx(MECH.max_velocity_mps / (G * 0.1), rel=1e-3)
    p = pulse_preview("0.5048", "0.1", MECH, gamma=1.04)
    assert not p.ok and len(p.violations) == 1 and p.violations[0].startswith("velocity: peak 0.515 m/s")
    assert p.max_pga_g == pytest.approx(MECH.max_velocity_mps / (1.04 * G * 0.1), rel=1e-3)
    lo, hi = p.span_m  # the bed's excursion is the commanded one: 2 A gamma
    assert hi - lo == pytest.approx(2 * 1.04 * 0.5048 * G * 0.1 ** 2, rel=1e-3)


def test_pulse_preview_names_bad_fields():
    p = pulse_preview("abc", "0.1", MECH, gamma=1.0)
    assert not p.ok and p.errors == ("PGA: 'abc' is not a number (g)",)
    p = pulse_preview("0.3", "-1", MECH, gamma=1.0)
    assert not p.ok and p.errors[0].startswith("PGV/PGA must be > 0")
    p = pulse_preview("", "", MECH, gamma=1.0)
    assert len(p.errors) == 2
    assert parse_number("1,5", "x", "m") == (1.5, None)   # a decimal comma is accepted


def test_gauge_bar_fills_in_proportion_and_turns_red_beyond_the_limit():
    width = 60
    half = gauge_text("vel", 0.25, 0.5, "m/s", width)
    full = gauge_text("vel", -0.5, 0.5, "m/s", width)
    over = gauge_text("vel", 0.7, 0.5, "m/s", width)
    bar = lambda t: t.plain.split("▕")[1].split("▏")[0]  # noqa: E731
    b = bar(half)
    mid = len(b) // 2
    right = len(b) - mid - 1
    assert b.count("█") == round(0.5 * right) + 1 and b.index("█") == mid
    assert bar(full).count("█") == right + 1 and bar(full).rindex("█") == mid
    assert any("red" in str(span.style) for span in over.spans)
    assert "+0.700" in over.plain


def test_position_marker_lands_at_the_bed_position():
    width = 80
    for x in (0.0, 0.1, 0.1925, 0.385):
        t = position_text(x, MECH.travel_between_switches_m, MECH.travel_margin_m, width)
        bar = t.plain.split("┃")[1]
        col = bar.index("●")
        assert col == round(x / MECH.travel_between_switches_m * (len(bar) - 1))
        assert f"{x * 1000:.1f} mm" in t.plain


def test_canvas_line_and_marks():
    cv = Canvas(10, 5, Axis(0.0, 1.0), Axis(0.0, 1.0))
    cv.plot([0.0, 1.0], [0.0, 1.0])
    rows = [r.plain for r in cv.lines()]
    assert rows[-1][0] != " " and rows[0][-1] != " "      # from bottom-left to top-right
    assert rows[0][0] == " " and rows[-1][-1] == " "
    cv2 = Canvas(10, 5, Axis(0.0, 1.0), Axis(0.0, 1.0))
    assert cv2.mark(1.0, 0.0, "X") and not cv2.mark(2.0, 0.0, "X")
    assert [r.plain for r in cv2.lines()][-1][-1] == "X"


def test_diagram_marks_toppled_and_balanced_distinctly():
    pts = [DiagramPoint(0.1, 0.2, "balanced"), DiagramPoint(0.2, 0.6, "toppled")]
    lines = [line.plain for line in diagram_lines(pts, 40, 14)]
    body = "\n".join(lines[1:-1])
    assert body.count("●") == 1 and body.count("✕") == 1
    r_b = next(i for i, line in enumerate(lines) if "●" in line and i > 0)
    r_t = next(i for i, line in enumerate(lines) if "✕" in line and i > 0)
    assert r_t < r_b                                      # higher PGA is drawn higher
    assert lines[r_t].index("✕") > lines[r_b].index("●")  # longer PGV/PGA further right


def test_trace_decimation_keeps_the_peaks():
    t = np.linspace(0, 10, 100_001)
    y = np.sin(2 * np.pi * t) * np.exp(-t / 5)
    y[54_321] = 3.0
    ts, ys = _decimate(t, y, 50)
    assert len(ts) <= 100 and ys.max() == 3.0 and ys.min() == pytest.approx(y.min())


def test_diagram_shows_both_where_toppled_and_balanced_share_a_cell():
    # found in the Results screen: a toppled and a balanced trial at the same motion showed only
    # the one drawn last (the analyze CLI's diagram marks it '*' both)
    pts = [DiagramPoint(0.1, 0.3, "toppled"), DiagramPoint(0.1, 0.3, "balanced"),
           DiagramPoint(0.2, 0.6, "toppled")]
    lines = [line.plain for line in diagram_lines(pts, 40, 14)]
    body = "\n".join(lines[1:-1])
    assert body.count(BOTH[0]) == 1 and body.count("✕") == 1 and "●" not in body
    assert BOTH[0] in lines[0]   # and the legend says what it means


def test_the_live_trace_is_scaled_to_the_motion_and_tells_command_from_measurement_by_shape():
    """Issue 14 item 10: a 58.8 mm pulse fills the plot (labels near +-60 mm, not the +-194 mm of the
    travel); the axes carry their units; the measurement is dots, the command a line."""
    import numpy as np

    from shakebot_tui.ui.widgets.runpanel import trace_series
    from shakebot_tui.ui.widgets.trace import trace_lines

    t = np.arange(0.0, 0.63, 0.001)
    x = 0.0294 * (1 - np.cos(2 * np.pi * t / 0.628))             # 58.8 mm peak to peak
    traces = {"t": 10.0 + t, "commanded": 0.1 + x, "measured": np.where(np.arange(t.size) % 10 == 0, 0.1 + x, np.nan)}
    series = trace_series(traces)
    lines = [ln.plain for ln in trace_lines(series, 70, 12, unit="mm", title="displacement")]
    top = float(lines[1].split("▕")[0])
    assert 58.8 <= top <= 80.0                                    # scaled to the motion
    assert lines[0].startswith("displacement (mm):") and "── commanded" in lines[0] and "·· measured" in lines[0]
    assert "time (s)" in lines[-1] and lines[-1].rstrip().endswith("s")
    meas_only = [ln.plain for ln in trace_lines(series[1:], 70, 12)]
    cmd_only = [ln.plain for ln in trace_lines(series[:1], 70, 12)]
    def pixels(rows):   # braille dots set in the plot area
        return sum(bin(ord(ch) - 0x2800).count("1") for ln in rows[1:-1] for ch in ln.split("▕", 1)[1]
                   if 0x2800 <= ord(ch) <= 0x28FF)
    assert pixels(meas_only) < 0.7 * pixels(cmd_only)            # sparse dots against a joined line


def test_the_trial_report_is_a_readable_card_not_a_key_dump():
    """Issue 14 item 14: target vs achieved with the ratio, the run quality in words, the step
    stream, the specimen; no raw keys (pgv_paper_mps, steps_queued) at its end."""
    from rich.console import Console

    from shakebot_tui.ui.screens.report import report_extra, report_table

    row = {"trial": 4, "motion_kind": "pulse", "outcome": "completed", "desired_pga_g": 0.3, "achieved_pga_g": 0.33,
           "desired_pgv_mps": 0.294, "achieved_pgv_mps": 0.29, "desired_pgd_m": 0.0588, "achieved_pgd_m": 0.0591,
           "run_quality": "flagged: PGA ratio 1.100 (allowed 1 +/- 0.10)", "run_pga_ratio": 1.1, "run_rms_error": 0.08,
           "steps_emitted": 2965, "underruns": 0, "min_queued_s": 0.25, "compensation": "none (no identified plant)",
           "calibration_id": "20261221-120000", "nominal_calibration": False, "response": "balanced",
           "sim_response": "balanced"}

    class Perc:
        def as_dict(self):
            return {"n_camera": 180, "n_accel": 400, "camera_latency_s": 0.006, "pgv_paper_mps": 0.3,
                    "steps_queued": 1, "notes": ""}

    console = Console(width=80, record=True)
    console.print(report_table(row))
    table = console.export_text()
    assert "ratio" in table and "1.100" in table and "+10.0 %" in table
    text = report_extra(row, {"perception": Perc(), "stream": {"steps_queued": 2965}})
    assert "Run quality (accelerometer): flagged: PGA ratio 1.100" in text and "RMS error 8.0%" in text
    assert "Steps: 2965 emitted, 0 underrun(s)" in text and "the simulated specimen balanced" in text
    assert "180 camera frames, 400 accelerometer samples" in text
    assert "pgv_paper_mps" not in text and "steps_queued" not in text


def test_diagram_y_axis_labels_round_numbers_with_the_unit():
    """Issue 14 item 11: the y axis had two odd labels (0.324, 0.569); now round ticks (1, 2 or 5 x
    10^k apart) at their rows, at least three, spanning every point, and the unit on top."""
    import math

    from shakebot_tui.ui.widgets.diagram import DiagramPoint, diagram_lines

    pts = [DiagramPoint(0.1, 0.324, "toppled"), DiagramPoint(0.2, 0.569, "balanced")]
    for height in (12, 20, 40):
        lines = [t.plain for t in diagram_lines(pts, 60, height)]
        labels = [ln[:6].replace("g", "").strip() for ln in lines[1:-1] if "┤" in ln[:7]]
        vals = [float(v) for v in labels]
        assert len(vals) >= 3 and vals == sorted(vals, reverse=True)
        step = vals[0] - vals[1]
        mant = step / 10 ** math.floor(math.log10(step))
        assert any(math.isclose(mant, m, rel_tol=1e-6) for m in (1, 2, 5))
        assert all(math.isclose(a - b, step, rel_tol=1e-6) for a, b in zip(vals, vals[1:]))
        assert vals[-1] <= 0.324 and vals[0] >= 0.569 and lines[1][:7].rstrip("┤▕").endswith("g")
