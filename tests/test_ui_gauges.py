"""The live gauges show the motion's planned peak beside the peak so far (issue 14 item 14), as
numbers and as a tick on the bar; the planned peaks are the pulse's own (PGA, PGV = PGA x PGV/PGA)."""

from __future__ import annotations

import asyncio

import pytest

from drivers.rigconfig import G
from shakebot_tui.ui.screens.modals import ConfirmScreen, ResponseScreen
from shakebot_tui.ui.testing import close_sim_app, on_screen, quick_rig_file, sim_app, wait_for
from shakebot_tui.ui.widgets.gauge import Gauge, gauge_text
from test_ui_dialog_safety import _session_plan


def test_gauge_text_shows_peak_and_plan_with_room_and_the_bar_without():
    wide = gauge_text("acc", 1.0, 10.0, "g", 80, peak=2.0, planned=3.0, scale=0.5).plain
    assert "peak 1.000 / plan 1.500" in wide and "┆" in wide and len(wide) <= 80
    narrow = gauge_text("acc", 1.0, 10.0, "g", 50, peak=2.0, planned=3.0).plain
    assert "plan" not in narrow and "┆" in narrow


def test_a_trial_puts_its_planned_peaks_on_the_gauges(tmp_path):
    pga, kappa = 0.2, 0.1

    async def go():
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path))
        try:
            async with app.run_test(size=(100, 30)) as pilot:
                scr = await _session_plan(pilot, app, "gauges")
                scr.action_run_trial()
                await on_screen(pilot, ConfirmScreen)
                await pilot.press("y")
                acc = scr.query_one("#gauge-a", Gauge)
                vel = scr.query_one("#gauge-v", Gauge)
                assert await wait_for(pilot, lambda: acc.planned is not None, 30)
                planned = (acc.planned, vel.planned)
                line = gauge_text(acc.label, acc.value, acc.limit, acc.unit, 90, peak=acc.peak,
                                  scale=acc.scale, planned=acc.planned).plain
                assert await wait_for(pilot, lambda: isinstance(app.screen, ResponseScreen), 60)
                await pilot.press("b")
        finally:
            close_sim_app(app)
        assert planned[0] == pytest.approx(pga * G, rel=0.01)
        assert planned[1] == pytest.approx(pga * G * kappa, rel=0.01)
        assert f"plan {pga:5.3f}" in line

    asyncio.run(go())
