"""The console while the tag tracker is short of CPU (perception.budget): a status line under the
header says the camera rate and why, and the telemetry poll (the gauges) slows to half its rate
until the engine says every frame is tracked again."""

from __future__ import annotations

import asyncio

from shakebot_tui.engine.api import TelemetrySnapshot
from shakebot_tui.ui.pollrate import SLOW_FACTOR, poll_rate_hz
from shakebot_tui.ui.testing import close_sim_app, quick_rig_file, screen_text, sim_app, wait_for
from shakebot_tui.ui.widgets.budgetline import budget_text
from shakebot_tui.ui.widgets.header import ShellHeader

NOTE = "camera processed at 50 of 100 fps: the CPU is short (tracker 1.9 ms per frame)"


def test_poll_rate_halves_only_while_degraded():
    assert poll_rate_hz(15.0, TelemetrySnapshot()) == 15.0
    assert poll_rate_hz(15.0, TelemetrySnapshot(perception_note=NOTE)) == 15.0 * SLOW_FACTOR == 7.5
    assert budget_text(TelemetrySnapshot()).plain == ""
    assert budget_text(TelemetrySnapshot(perception_note=NOTE), 7.5).plain.endswith(
        f"{NOTE}; gauges at 7.5 Hz meanwhile")


def test_console_shows_the_camera_rate_and_slows_its_polls_while_degraded(tmp_path):
    async def go():
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path), poll_hz=20.0)
        try:
            async with app.run_test(size=(120, 30)) as pilot:
                await pilot.pause()
                head = app.screen.query_one(ShellHeader)
                timer = app.poll_timer
                assert head.size.height == 1 and NOTE not in screen_text(app) and app.poll_now_hz == 20.0
                app.engine.telemetry.update(perception_note=NOTE, camera_decimation=2, camera_processed_fps=50.0)
                assert await wait_for(pilot, lambda: head.size.height == 2 and NOTE in screen_text(app), 10)
                assert app.poll_now_hz == 10.0 and app.poll_timer is not timer   # re-armed at half rate
                assert "gauges at 10 Hz meanwhile" in screen_text(app)
                assert "SHAKEBOT" in screen_text(app).splitlines()[0]   # under the header, not over it
                slow = app.poll_timer
                n0 = app.polls
                await pilot.pause(0.5)
                assert app.polls - n0 <= 8                # ~5 in 0.5 s at 10 Hz, not ~10 at 20 Hz
                app.engine.telemetry.update(perception_note="", camera_decimation=1, camera_processed_fps=100.0)
                assert await wait_for(pilot, lambda: head.size.height == 1, 10)
                assert app.poll_now_hz == 20.0 and app.poll_timer is not slow
                assert NOTE not in screen_text(app)
        finally:
            close_sim_app(app)

    asyncio.run(go())
