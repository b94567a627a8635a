"""The session's Housner theory line takes seconds of physics: until it is drawn the status line
says it is computing (issue 14 item 13), and it then lies above the uplift PGA g b / h."""

from __future__ import annotations

import asyncio

from shakebot_tui.ui.screens.session import SessionScreen
from shakebot_tui.ui.testing import close_sim_app, on_screen, quick_rig_file, sim_app, wait_for


def test_the_theory_line_is_announced_while_it_computes(tmp_path):
    async def go():
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path))
        try:
            async with app.run_test(size=(100, 30)) as pilot:
                app.open_screen("session")
                scr = await on_screen(pilot, SessionScreen)
                for fid, v in (("spec-name", "block"), ("spec-b", "20"), ("spec-h", "80")):
                    scr.query_one(f"#{fid}").value = v
                assert scr.start_session()
                status = lambda: str(scr.query_one("#session-status").render())  # noqa: E731
                assert "theory line: computing" in status()
                assert await wait_for(pilot, lambda: scr.prediction is not None, 60)
                await pilot.pause(0.1)
                assert "computing" not in status()
                pred = scr.prediction
        finally:
            close_sim_app(app)
        assert min(pred[1]) > 0.02 / 0.08

    asyncio.run(go())
