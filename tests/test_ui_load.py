"""The console's own CPU governor (ui.pollrate.UiLoad) and what makes a poll cheap: only the
visible screens redraw, the run panel's phase line does not lay the screen out again, the trace
redraws at most every TRACE_PERIOD_S, the braille canvas draws whole polylines at once
(asserted pixel for pixel against a cell-by-cell reference) and the trace plot makes its own
strips (asserted cell for cell against Rich's rendering of the same rows)."""

from __future__ import annotations

import asyncio
import math
from types import SimpleNamespace

import numpy as np
import pytest
from textual.app import App, ComposeResult

from shakebot_tui.engine.api import TelemetrySnapshot
from shakebot_tui.ui import pollrate
from shakebot_tui.ui.canvas import Axis, Canvas, append_runs
from shakebot_tui.ui.pollrate import MIN_HZ, UiLoad, poll_rate_hz, visible_screens
from shakebot_tui.ui.widgets.gauge import gauge_text
from shakebot_tui.ui.widgets.textline import TextLine
from shakebot_tui.ui.widgets.trace import _decimate

from rich.text import Text


class Script:
    """Scripted wall and CPU clocks: the main thread used `share` of a core over each step."""

    def __init__(self) -> None:
        self.wall_s = 0.0
        self.cpu_s = 0.0

    def run(self, seconds: float, share: float) -> None:
        self.wall_s += seconds
        self.cpu_s += seconds * share


def _load(script: Script, **kw) -> UiLoad:
    return UiLoad(cpu=lambda: script.cpu_s, wall=lambda: script.wall_s, **kw)


def test_over_budget_halves_at_once_and_calm_windows_step_back():
    s = Script()
    load = _load(s, budget=0.3, window_s=1.0)
    assert load.sample() == 0                      # the first call only starts a window
    s.run(0.5, 0.9)
    assert load.sample() == 0                      # half a window: no verdict yet
    s.run(0.5, 0.9)
    assert load.sample() == 1 and load.share == pytest.approx(0.9)
    s.run(1.0, 0.9)
    assert load.sample() == 2
    levels = []
    for _ in range(6):                             # calm: under half the budget
        s.run(1.0, 0.1)
        levels.append(load.sample())
    assert levels == [2, 2, 1, 1, 1, 0]
    s.run(1.0, 0.2)                                # between half and the whole budget: stay
    assert load.sample() == 0
    for _ in range(10):
        s.run(1.0, 1.0)
        load.sample()
    assert load.level == pollrate.MAX_LEVEL


def test_poll_rate_combines_the_ui_load_and_the_tracker_note_and_keeps_a_floor():
    calm, short = TelemetrySnapshot(), TelemetrySnapshot(perception_note="camera processed at 33 of 100 fps")
    assert poll_rate_hz(15.0, calm) == 15.0
    assert poll_rate_hz(15.0, calm, 1) == 7.5
    assert poll_rate_hz(15.0, short, 1) == 3.75
    assert poll_rate_hz(15.0, short, 4) == MIN_HZ
    assert poll_rate_hz(1.0, calm, 3) == 1.0       # a configured rate below the floor is kept


def test_only_the_top_screen_and_what_its_dialogs_cover_are_redrawn():
    home, playback = SimpleNamespace(is_modal=False), SimpleNamespace(is_modal=False)
    confirm, fault = SimpleNamespace(is_modal=True), SimpleNamespace(is_modal=True)
    assert visible_screens([home, playback]) == [playback]
    assert visible_screens([home, playback, confirm, fault]) == [fault, confirm, playback]


def test_the_console_slows_its_polls_when_its_own_drawing_is_over_budget(tmp_path):
    from shakebot_tui.ui.testing import close_sim_app, quick_rig_file, sim_app

    s = Script()

    async def go():
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path), poll_hz=20.0,
                      ui_load=_load(s, budget=0.3, window_s=1.0))
        try:
            async with app.run_test(size=(100, 30)) as pilot:
                await pilot.pause(0.2)
                assert app.poll_now_hz == 20.0
                s.run(1.0, 0.8)                    # the scripted main thread: 0.8 of a core
                assert await _until(pilot, lambda: app.poll_now_hz == 10.0)
                s.run(1.0, 0.8)
                assert await _until(pilot, lambda: app.poll_now_hz == 5.0)
                for _ in range(2 * pollrate.CALM_WINDOWS):
                    s.run(1.0, 0.05)
                    polls = app.polls                  # each scripted window needs a poll of its own
                    assert await _until(pilot, lambda: app.polls > polls)
                assert await _until(pilot, lambda: app.poll_now_hz == 20.0)
        finally:
            close_sim_app(app)

    asyncio.run(go())


async def _until(pilot, cond, timeout: float = 10.0) -> bool:
    from shakebot_tui.ui.testing import wait_for

    return await wait_for(pilot, cond, timeout)


# ------------------------------------------------------------------------- the phase line
class LineApp(App):
    CSS = "TextLine { width: 100%; height: auto; }"

    def compose(self) -> ComposeResult:
        yield TextLine(id="line")


def test_the_phase_line_lays_out_only_when_its_height_changes():
    async def go():
        app = LineApp()
        async with app.run_test(size=(40, 10)) as pilot:
            line = app.query_one(TextLine)
            layouts: list[bool] = []
            real = line.refresh

            def spy(*a, layout: bool = False, **kw):
                layouts.append(layout)
                return real(*a, layout=layout, **kw)

            line.refresh = spy                     # type: ignore[method-assign]
            await pilot.pause()
            line.show("SHAKING - 10 %")
            await pilot.pause()
            line.show("SHAKING - 11 %")            # same height: no layout
            line.show("SHAKING - 11 %")            # same text: nothing at all
            n_before = len(layouts)
            line.show("x" * 60)                    # wraps to two rows: layout
            await pilot.pause()
            assert layouts[:2] == [False, False] or layouts[0] is False
            assert layouts[n_before] is True and line.size.height == 2
            assert line.shown == "x" * 60
            # word wrap, not cells / width: 39 cells in one word, then 38 in three words, at width 22
            await pilot.resize_terminal(22, 10)
            await pilot.pause()
            line.show("y" * 39)
            await pilot.pause()
            rows_before = line.size.height
            line.show("aaaaaaaaaaaaaa bbbbbbbbbbbbbb cccccccc")   # 38 cells that wrap to 3 rows
            await pilot.pause()
            assert (rows_before, line.size.height) == (2, 3)
            n = len(layouts)
            line.show(Text("aaaaaaaaaaaaaa bbbbbbbbbbbbbb cccccccc", "bold"))   # a style change is drawn
            assert len(layouts) == n + 1 and layouts[-1] is False

    asyncio.run(go())


# ------------------------------------------------------------------------------ the canvas
def _reference(width, height, x_axis, y_axis, polylines):
    """The canvas's cell-by-cell algorithm (before it was vectorised), as independent truth."""
    bits = [[0] * width for _ in range(height)]
    braille = ((0x01, 0x08), (0x02, 0x10), (0x04, 0x20), (0x40, 0x80))

    def fraction(axis, v):    # the scalar mapping the canvas had, written out
        if axis.log:
            if v <= 0 or axis.lo <= 0:
                return math.nan
            lo, hi, v = math.log10(axis.lo), math.log10(axis.hi), math.log10(v)
        else:
            lo, hi = axis.lo, axis.hi
        return 0.5 if hi == lo else (v - lo) / (hi - lo)

    def pixel(xv, yv):
        fx, fy = fraction(x_axis, xv), fraction(y_axis, yv)
        if not (math.isfinite(fx) and math.isfinite(fy)) or not (-1e-9 <= fx <= 1 + 1e-9 and -1e-9 <= fy <= 1 + 1e-9):
            return None
        return (min(2 * width - 1, max(0, int(round(fx * (2 * width - 1))))),
                min(4 * height - 1, max(0, int(round((1 - fy) * (4 * height - 1))))))

    def put(px, py):
        bits[py // 4][px // 2] |= braille[py % 4][px % 2]

    for xs, ys in polylines:
        prev = None
        for xv, yv in zip(xs, ys):
            p = pixel(float(xv), float(yv))
            if p is None:
                prev = None
                continue
            if prev is None:
                put(*p)
            else:
                n = max(abs(p[0] - prev[0]), abs(p[1] - prev[1]), 1)
                for i in range(n + 1):
                    put(round(prev[0] + (p[0] - prev[0]) * i / n), round(prev[1] + (p[1] - prev[1]) * i / n))
            prev = p
    return ["".join(chr(0x2800 + b) if b else " " for b in row) for row in bits]


@pytest.mark.parametrize("seed", range(4))
def test_the_vectorised_canvas_draws_the_reference_pixels(seed):
    rng = np.random.default_rng(seed)
    w, h = int(rng.integers(10, 120)), int(rng.integers(3, 40))
    xa, ya = Axis(0.0, 10.0), Axis(-1.0, 1.0)
    lines = []
    for _ in range(3):
        n = int(rng.integers(2, 400))
        xs = np.sort(rng.uniform(-1.0, 11.0, n))     # some points outside the axes break the line
        ys = rng.normal(0.0, 0.6, n)
        ys[rng.integers(0, n)] = np.nan
        lines.append((xs, ys))
    cv = Canvas(w, h, xa, ya)
    for xs, ys in lines:
        cv.plot(xs, ys, "cyan")
    assert [t.plain for t in cv.lines()] == _reference(w, h, xa, ya, lines)


def test_a_canvas_row_is_one_span_per_run_of_a_style():
    cv = Canvas(100, 4, Axis(0.0, 1.0), Axis(-1.0, 1.0))
    cv.hline(0.0, "grey30")
    t = np.linspace(0, 1, 500)
    cv.plot(t, 0.9 * np.sin(2 * np.pi * 3 * t), "cyan")
    rows = cv.lines()
    for row in rows:
        for a, b in zip(row.spans, row.spans[1:]):   # touching spans differ: runs are merged
            assert a.end < b.start or a.style != b.style
        assert len(row.spans) < 40
    text = append_runs(Text(), list("aabbb"), ["x", "x", "", "", "y"])
    assert [(text.plain[s.start:s.end], s.style) for s in text.spans] == [("aa", "x"), ("b", "y")]
    g = gauge_text("vel", 0.3, 0.5, "m/s", 200, peak=0.4, planned=0.35)
    assert len(g.spans) < 20 and g.cell_len <= 200


def test_decimation_is_the_bucket_min_and_max_in_time_order():
    rng = np.random.default_rng(3)
    t = np.arange(10_000.0)
    y = rng.normal(size=t.size)
    y[1234] = np.nan
    ts, ys = _decimate(t, y, 100)
    assert ts.size == 200 and np.all(np.diff(ts) >= 0)
    edges = np.unique(np.linspace(0, t.size, 101).astype(int))
    for k, (a, b) in enumerate(zip(edges[:-1], edges[1:])):
        seg = y[a:b]
        if np.isnan(seg).any():
            continue
        assert set(ys[2 * k: 2 * k + 2]) == {seg.min(), seg.max()}


def test_the_large_screen_bench_row_is_the_main_threads_share_against_the_budget():
    from shakebot_tui.ui.benchmark import _screen_share

    # 4 s RUNNING, 1.0 CPU s on the main thread: 0.25 of a core against the 0.30 budget
    samples = [(10.0, 0, 0, 2.0, 15.0), (12.0, 20, 20, 2.6, 7.5), (14.0, 40, 40, 3.0, 3.75)]
    row = {"outcome": "completed", "achieved_pgd_m": "0.0832", "desired_pgd_m": "0.0837"}
    r = _screen_share(samples, row, {"underruns": 0, "min_queued_s": 0.112}, trace_s=0.010)
    assert r.value == pytest.approx(0.25) and r.baseline_value == pollrate.UI_BUDGET
    assert r.ratio == pytest.approx(0.25 / pollrate.UI_BUDGET)
    assert "3.75-15 Hz" in r.note and "camera PGD 83.2 of 83.7 mm" in r.note and "112 ms" in r.note
    # 1.0 CPU s over 40 polls: 25 ms per poll, + 10 ms trace; x 4.5 at the 2 Hz floor: 0.315
    assert ("25 ms per poll here, a trace redraw 10 ms: a Pi 4 (x4.5) at the 2 Hz floor, a redraw "
            "every poll, <= 0.32 of a core") in r.note
    fixes = _screen_share(samples, row, {}, n_camera=380, tracked_fps=[50.0, 100.4, 33.3])
    assert "camera PGD 83.2 of 83.7 mm (380 camera fixes, tracked at 33-100 fps)" in fixes.note
    stopped = _screen_share(samples[:1], {"outcome": "aborted"}, {})
    assert stopped.value == 0.0 and "stopped" in stopped.note


def test_the_readme_states_the_governors_constants():
    from pathlib import Path

    text = " ".join((Path(__file__).resolve().parents[1] / "README.md").read_text().split())
    assert f"exceeds {pollrate.UI_BUDGET:.2f} (never below {pollrate.MIN_HZ:g} Hz;" in text
    assert pollrate.CALM_WINDOWS == 3 and pollrate.WINDOW_S == 1.0 and "three calm seconds" in text
    assert f"every {1e3 * pollrate.SWITCH_INTERVAL_S:g} ms instead of 5" in text
    assert f"against the {pollrate.UI_BUDGET:.2f} budget" in text


def _cells(strips, region) -> list[list[tuple[str, str]]]:
    rows = []
    for strip in strips[region.y: region.y + region.height]:
        row = [(ch, str(seg.style)) for seg in strip for ch in seg.text]
        rows.append(row[region.x: region.x + region.width])
    return rows


def test_the_trace_plot_draws_the_cells_richs_own_rendering_of_its_rows_draws():
    """TracePlot turns its rows into strips itself (line API); the reference is the same rows
    drawn by Textual through Rich (a Static holding them), on a plain and on a panel background."""
    from rich.console import Group
    from textual.containers import Horizontal
    from textual.widgets import Static

    from shakebot_tui.ui.widgets.trace import Series, TracePlot, trace_lines

    t = np.linspace(0.0, 40.0, 4000)
    y = 60.0 * np.sin(1.3 * t) * np.exp(-t / 25.0)
    series = [Series("commanded", t, y, "cyan"), Series("measured", t[::3], y[::3] + 2.0, "yellow", dots=True)]
    kw = dict(unit="mm", title="displacement")

    class Pair(App):
        CSS = """Horizontal { height: 1fr; } TracePlot, Static { width: 1fr; height: 1fr; }
                 #panel TracePlot, #panel Static { background: $panel; color: $text-muted; }"""

        def compose(self) -> ComposeResult:
            for ident in ("plain", "panel"):
                with Horizontal(id=ident):
                    yield TracePlot(**kw)
                    yield Static()

    async def go() -> None:
        app = Pair()
        async with app.run_test(size=(150, 41)) as pilot:
            for plot, ref in zip(app.query(TracePlot), app.query(Static)):
                plot.set_series(series)
                w, h = plot.size
                ref.update(Group(*trace_lines(series, w, h, **kw)))
            await pilot.pause(0.1)
            strips = app.screen._compositor.render_strips()
            for plot, ref in zip(app.query(TracePlot), app.query(Static)):
                mine, theirs = _cells(strips, plot.region), _cells(strips, ref.region)
                assert sum(ch != " " for row in mine for ch, _ in row) > 200
                assert mine == theirs

    asyncio.run(go())


def test_the_run_trace_redraws_every_trace_period_and_once_more_when_the_motion_ends():
    from drivers.rigconfig import load_rig
    from shakebot_tui.engine.api import State
    from shakebot_tui.ui.widgets.runpanel import TRACE_PERIOD_S, RunPanel
    from shakebot_tui.ui.widgets.trace import TracePlot

    class PanelApp(App):
        def compose(self) -> ComposeResult:
            yield RunPanel(load_rig().mechanics)

    def traces(t_end: float) -> dict:
        t = np.arange(0.0, t_end, 0.01)
        return {"t": t, "commanded": 0.1 + 0.01 * np.sin(t), "measured": 0.1 + 0.01 * np.sin(t)}

    async def go() -> tuple[int, float]:
        app = PanelApp()
        async with app.run_test(size=(100, 30)) as pilot:
            panel, plot = app.query_one(RunPanel), app.query_one(TracePlot)
            panel.reset(since=0.0)
            dt = 0.4 * TRACE_PERIOD_S        # polls 0.1 rig-s apart: a redraw every third poll
            for k in range(1, 31):
                panel.update(TelemetrySnapshot(state=State.RUNNING, t=k * dt), traces(k * dt))
            drawn = plot.updates
            assert drawn == 10                                # polls 1, 4, ..., 28
            assert plot.series[0].t[-1] == pytest.approx(28 * dt - 0.01)
            panel.update(TelemetrySnapshot(state=State.READY, t=30 * dt + 0.01), None)
            await pilot.pause(0)
            return plot.updates - drawn, float(plot.series[0].t[-1])

    extra, last = asyncio.run(go())
    assert extra == 1 and last == pytest.approx(30 * 0.4 * 0.25 - 0.01)   # poll 30's traces, drawn


@pytest.mark.parametrize("base,levels", [(15.0, 3), (20.0, 4), (10.0, 3), (4.0, 1), (2.0, 0), (1.0, 0)])
def test_the_governor_halves_no_further_than_the_floor(base, levels):
    """At 15 Hz three halvings reach 2 Hz; a fourth changed nothing but cost a calm window more on
    the way back up."""
    assert pollrate.floor_level(base) == levels
    snap = TelemetrySnapshot()
    rates = [poll_rate_hz(base, snap, k) for k in range(levels + 1)]
    assert rates[-1] == min(MIN_HZ, base) and (levels == 0 or rates[-2] > rates[-1])


def test_a_row_with_overlapping_spans_is_drawn_as_rich_draws_it():
    """_strip's fallback: Rich resolves spans that overlap (the rows made today have none)."""
    from rich.console import Console
    from rich.segment import Segment
    from rich.style import Style

    from shakebot_tui.ui.widgets.trace import _strip

    console = Console(width=40, color_system="truecolor")
    t = Text("  12.5▕⠉⠉⣀⣀⠤⠤", "dim")
    t.stylize("cyan", 7, 11)
    t.stylize("bold", 9, 13)            # overlaps the cyan run
    base = Style.parse("#e0e0e0 on #121212")
    mine = [(ch, seg.style) for seg in _strip(t, console, base, Style(bgcolor=base.bgcolor), 16)
            for ch in seg.text]
    rich = [(ch, base + (seg.style or Style())) for seg in console.render(t, console.options.update_width(16))
            if seg.text != "\n" for ch in seg.text]
    assert mine[:len(rich)] == rich[:len(mine)] and len(mine) == 16
    assert not mine[8][1].bold and mine[9][1].bold and mine[9][1].color.name == "cyan" and mine[12][1].bold


def test_the_focused_field_stops_blinking_while_the_bed_moves(tmp_path):
    """Each cursor blink redraws the screen; while the bed moves (homing here, the rig clock held
    by the test) the focused field does not blink, and once it has stopped it blinks again. The
    other fields are left alone (turning their blink on again would start their timers)."""
    from textual.widgets import Input

    from shakebot_tui.engine.api import Home, State
    from shakebot_tui.ui.screens.session import SessionScreen
    from shakebot_tui.ui.testing import close_sim_app, on_screen, quick_rig_file, run_virtual_until, sim_app

    async def go():
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path), paced=True)
        try:
            async with app.run_test(size=(100, 30)) as pilot:
                app.open_screen("session")
                scr = await on_screen(pilot, SessionScreen)
                focused = scr.query_one("#spec-name", Input)
                focused.focus()
                others = [f for f in scr.query(Input) if f is not focused]
                assert others and focused.cursor_blink and all(f.cursor_blink for f in others)
                changed: list[Input] = []
                for f in others:   # record any write to the other fields' blink
                    f.watch(f, "cursor_blink", lambda _v, f=f: changed.append(f), init=False)
                app.rig.clock.hold()
                app.submit(Home())
                assert await run_virtual_until(pilot, lambda: app.snapshot.state == State.HOMING, 20)
                polls = app.polls
                assert await _until(pilot, lambda: app.polls > polls)
                assert not focused.cursor_blink
                app.rig.clock.free()
                assert await _until(pilot, lambda: app.engine.wait_idle(0) and app.snapshot.homed, 30)
                assert await _until(pilot, lambda: focused.cursor_blink)
                assert changed == [] and all(f.cursor_blink for f in others)
        finally:
            close_sim_app(app)

    asyncio.run(go())
