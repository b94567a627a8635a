"""Classroom mode for a room of 25 (issue 14 item 16; Pilot, real Engine, fast sim clock): the class's
vote tally, a countdown an e-stop or abort cancels before anything moves, the live PGA and the
achieved PGA in big digits, the result banner, theory for the pulse that was played, the diagram
and the summary."""

from __future__ import annotations

import asyncio
import shutil

import pytest

from drivers.physics.rocking import topples_cosine
from drivers.rigconfig import PROFILES_DIR
from shakebot_tui.engine.api import State
from shakebot_tui.motion.request import MotionRequest
from shakebot_tui.storage.session import read_trials
from shakebot_tui.ui.lesson import StepResult, Votes, lesson_summary, parse_votes, pulse_theory
from shakebot_tui.ui.screens.classroom import ClassroomScreen
from shakebot_tui.ui.screens.fault import FaultScreen
from shakebot_tui.ui.screens.modals import ConfirmScreen, ResponseScreen
from shakebot_tui.ui.testing import (close_sim_app, lesson_first_vote, on_screen, quick_rig_file, screen_text,
                                     sim_app, vote_to_shake_dialog, wait_for)
from shakebot_tui.ui.widgets.bigboard import BigBoard, ResultBanner


def test_votes_parse_and_name_the_wrong_field():
    assert parse_votes("14", " 11 ") == Votes(14, 11)
    assert parse_votes("", "3").majority == "balanced" and parse_votes("2", "2").majority is None
    with pytest.raises(ValueError, match="toppled votes: '1a'.*0 to 1000"):
        parse_votes("1a", "2")
    with pytest.raises(ValueError, match="balanced votes: '5000'"):
        parse_votes("1", "5000")
    with pytest.raises(ValueError, match="no votes"):
        parse_votes("", "0")


@pytest.mark.parametrize("b,h", [(0.02, 0.08), (0.015, 0.1), (0.03, 0.09)])
def test_pulse_theory_matches_the_integrated_block_and_the_quasi_static_limit(b, h):
    # below g b/h nothing can lift (Housner); a very long pulse topples just above it (quasi-static)
    low = pulse_theory(MotionRequest("pulse", pga_g=0.9 * b / h, pgv_pga_s=0.1), b, h)
    assert low is not None and not low.topples and "cannot even rock" in low.sentence()
    assert low.uplift_g == pytest.approx(b / h, rel=1e-9)
    slow = pulse_theory(MotionRequest("pulse", pga_g=1.3 * b / h, pgv_pga_s=1.5), b, h)
    assert slow is not None and slow.boundary_g is not None
    assert b / h < slow.boundary_g < 1.15 * b / h and slow.topples
    for a, k in ((0.5, 0.03), (0.6, 0.05), (0.35, 0.08)):
        th = pulse_theory(MotionRequest("pulse", pga_g=a, pgv_pga_s=k), b, h)
        assert th is not None and th.topples == topples_cosine(a, k, b, h)
        assert ("toppled" if th.topples else "balanced") in th.sentence()
    assert pulse_theory(MotionRequest("record", record_path="x.AT2", scale=1.0), b, h) is None


def test_summary_counts_the_majority_and_the_votes_right():
    th = pulse_theory(MotionRequest("pulse", pga_g=0.6, pgv_pga_s=0.05), 0.02, 0.08)
    res = [StepResult("one", Votes(14, 11), "toppled", th), StepResult("two", Votes(3, 20), "toppled", th),
           StepResult("three", None, "balanced", None)]
    md = lesson_summary(res)
    assert "Predictions right: **1 of 2**" in md and "17 of 48 votes" in md
    assert "Theory right: **2 of 2**" in md and "14 toppled / 11 balanced" in md
    assert "at or below 0.60 g" in md and "agrees" in md


def _copy_lesson(tmp_path) -> None:
    (tmp_path / "profiles").mkdir()
    shutil.copy(PROFILES_DIR / "classroom-lesson.toml", tmp_path / "profiles" / "lesson.toml")


async def _type_votes(pilot, scr, t: str, b: str) -> None:
    scr.query_one("#votes-t").focus()
    await pilot.press(*t, "enter", *b, "enter")


def test_a_lesson_with_votes_countdown_big_digits_theory_and_summary(tmp_path):
    _copy_lesson(tmp_path)

    async def go():
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path))
        app.countdown_tick_s = 0.05
        seen_countdown, boards = [], []
        try:
            async with app.run_test(size=(80, 24)) as pilot:
                await pilot.press("l")
                scr = await on_screen(pilot, ClassroomScreen)
                scr.open_lesson(scr.files[0])
                await pilot.pause(0.2)
                tallies = [("14", "11"), ("3", "22"), ("20", "5")]
                while scr.stage != "done":
                    if scr.stage in ("explain", "after"):
                        await pilot.press("n")
                    elif scr.stage == "predict":
                        t, b = tallies[len(scr.results)]
                        await _type_votes(pilot, scr, t, b)
                        assert await wait_for(pilot, lambda: scr.query_one("#lesson-board", BigBoard).value
                                              == f"{t}:{b}", 10)
                        assert await on_screen(pilot, ConfirmScreen, 10)
                        await pilot.press("y")
                        assert await wait_for(pilot, lambda: scr.stage != "predict", 5)
                        seen_countdown.append(scr.query_one("#live-board", BigBoard).caption)
                        assert await wait_for(pilot, lambda: isinstance(app.screen, ResponseScreen), 30)
                        sim = "toppled" if "block toppled" in screen_text(app) else "balanced"
                        await pilot.press(sim[0])
                        assert await wait_for(pilot, lambda: scr.stage == "after", 10)
                        boards.append((scr.query_one("#lesson-board", BigBoard).value,
                                       scr.query_one("#lesson-banner", ResultBanner).result))
                    await pilot.pause(0.05)
                text = screen_text(app)
                folder = app.engine.session.path
        finally:
            close_sim_app(app)
        rows = read_trials(folder)
        assert len(rows) == len(scr.results) == 3
        assert all(c.startswith(("Shaking in", "Getting ready", "Peak ground")) for c in seen_countdown)
        for row, res, (digits, banner) in zip(rows, scr.results, boards):
            assert row["response"] == res.observed == banner
            assert digits == f"{row['achieved_pga_g']:.2f}"          # the result in big digits
            assert res.theory is not None and res.theory.pga_g == pytest.approx(row["achieved_pga_g"])
        right = sum(r.votes.majority == r.observed for r in scr.results)
        assert f"Predictions right: {right} of 3" in text.replace("*", "")

    asyncio.run(go())


@pytest.mark.parametrize("stop", ["f1", "a"])
def test_an_estop_or_abort_in_the_countdown_cancels_the_shake_before_anything_moves(tmp_path, stop):
    _copy_lesson(tmp_path)

    async def go():
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path))
        app.countdown_tick_s = 600.0       # the countdown stays at 3 until the test stops it
        try:
            async with app.run_test(size=(80, 24)) as pilot:
                scr = await lesson_first_vote(pilot)
                await vote_to_shake_dialog(pilot, scr, "2", "1")
                emitted = app.rig.steps.steps_emitted()
                await pilot.press("y")
                assert await wait_for(pilot, lambda: scr.stage == "countdown", 5)
                assert scr.query_one("#live-board", BigBoard).value == "3"
                await pilot.press(stop)
                if stop == "f1":
                    assert await on_screen(pilot, FaultScreen, 10)
                assert await wait_for(pilot, lambda: scr.stage == "predict", 5)
                await pilot.pause(0.3)
                assert app.snapshot.state in (State.FAULTED, State.IDLE, State.READY)
                assert read_trials(app.engine.session.path) == []
                assert scr._countdown is None
                assert app.rig.steps.steps_emitted() == emitted     # the sim's own count: nothing moved
        finally:
            close_sim_app(app)

    asyncio.run(go())


@pytest.mark.parametrize("interrupt", ["f1", "palette", "escape"])
def test_a_running_countdown_never_shakes_after_an_estop_a_palette_or_esc(tmp_path, interrupt):
    """The countdown runs (short ticks) and is interrupted; after acknowledging / closing and
    waiting well past its end, the sim's own step count says nothing moved, and no row exists."""
    _copy_lesson(tmp_path)

    async def go():
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path))
        app.countdown_tick_s = 1.0               # 3 s: time to interrupt it even on a busy machine
        try:
            async with app.run_test(size=(80, 24)) as pilot:
                scr = await lesson_first_vote(pilot)
                await vote_to_shake_dialog(pilot, scr, "3", "4")
                emitted = app.rig.steps.steps_emitted()
                await pilot.press("y")
                assert await wait_for(pilot, lambda: scr.stage == "countdown", 5)
                if interrupt == "f1":
                    await pilot.press("f1")
                    assert await on_screen(pilot, FaultScreen, 10)
                    app.screen.query_one("#ack").press()
                elif interrupt == "palette":
                    await pilot.press("ctrl+p")
                    await pilot.pause(0.3)
                    await pilot.press("escape")
                else:
                    await pilot.press("escape")
                assert await wait_for(pilot, lambda: scr.stage == "predict", 5)
                await pilot.pause(3.5)                     # past the countdown's three ticks
                assert scr.stage == "predict" and app.rig.steps.steps_emitted() == emitted
                assert read_trials(app.engine.session.path) == []
        finally:
            close_sim_app(app)

    asyncio.run(go())


def test_an_estop_with_the_palette_over_the_shake_dialog_answers_it_no(tmp_path):
    _copy_lesson(tmp_path)

    async def go():
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path))
        app.countdown_tick_s = 0.05
        try:
            async with app.run_test(size=(80, 24)) as pilot:
                scr = await lesson_first_vote(pilot)
                await vote_to_shake_dialog(pilot, scr, "3", "4")
                await pilot.press("ctrl+p")
                await pilot.pause(0.3)
                await pilot.press("f1")
                assert await on_screen(pilot, FaultScreen, 10)
                assert not any(isinstance(s, ConfirmScreen) for s in app.screen_stack)
                assert type(app.screen_stack[-2]).__name__ != "CommandPalette"
                app.screen.query_one("#ack").press()
                await pilot.pause(0.5)
                await pilot.press("y")
                await pilot.pause(1.0)
                assert scr.stage == "predict" and read_trials(app.engine.session.path) == []
        finally:
            close_sim_app(app)

    asyncio.run(go())
