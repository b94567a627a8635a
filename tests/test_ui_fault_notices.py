"""Issue 14 item 11: no toast covers the fault dialog's Acknowledge button: the toasts up when the
fault comes are cleared, and a notice that arrives while it is up goes into the dialog."""

from __future__ import annotations

import asyncio

from shakebot_tui.ui.screens.fault import FaultScreen
from shakebot_tui.ui.testing import close_sim_app, on_screen, quick_rig_file, sim_app, wait_for


def test_notices_never_cover_the_fault_dialog(tmp_path):
    async def go():
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path))
        try:
            async with app.run_test(size=(80, 24)) as pilot:
                app.notify("a toast from before the fault", timeout=30)
                await pilot.pause(0.2)
                assert len(app._notifications) == 1
                await pilot.press("f1")
                fault = await on_screen(pilot, FaultScreen, 10)
                assert fault is not None
                assert await wait_for(pilot, lambda: len(app._notifications) == 0, 5)
                app.notify("The bed is moving: stop it first", severity="warning")
                await pilot.pause(0.2)
                assert len(app._notifications) == 0
                assert "The bed is moving" in str(fault.query_one("#fault-notice").render())
        finally:
            close_sim_app(app)

    asyncio.run(go())
