"""The acceptance map in the PBR session (issue 23 item 6): g opens it for the session's specimen,
planned on a worker thread as the engine plans (Pilot, real Engine, fast sim clock), with the
identified plant's predictions; Escape closes it."""

from __future__ import annotations

import asyncio
import dataclasses

from shakebot_tui.calibration.record import CalibrationRecord, Fit
from shakebot_tui.motion.dynamics import PlantModel
from shakebot_tui.ui.screens.mapview import MapScreen
from shakebot_tui.ui.testing import close_sim_app, quick_rig_file, sim_app, wait_for
from test_ui_session import start_session


def test_g_shows_where_the_rig_plays_pulses_and_how_well(tmp_path):
    from drivers.rigconfig import load_rig

    rig_file = quick_rig_file(tmp_path)
    cfg = load_rig(rig_file)
    step = Fit(value=cfg.mechanics.step_m, residuals=(0.0,) * 3, samples=3, tolerance_m=5e-4)
    cal = dataclasses.replace(CalibrationRecord.nominal_for(cfg).updated(step=step),
                              dynamics=PlantModel(30.0, 0.06, 0.004, backlash_m=3e-5))

    async def go() -> None:
        app = sim_app(tmp_path, rig_file=rig_file, calibration=cal)
        try:
            async with app.run_test(size=(80, 24)) as pilot:
                app.replace_engine()
                scr = await start_session(pilot, "granite A", "0.3")
                await pilot.press("g")
                assert await wait_for(pilot, lambda: isinstance(app.screen, MapScreen), 10)
                m = app.screen
                assert await wait_for(pilot, lambda: m.map is not None, 60)
                n = m.map.counts()
                assert n.get("within", 0) > 30 and n.get("refused", 0) > 5 and "unpredicted" not in n
                text = str(m.query_one("#map-cells").render())
                assert "2000 pulses/rev" in text and "1.200 g" in text
                await pilot.press("escape")
                assert await wait_for(pilot, lambda: app.screen is scr, 10)
        finally:
            close_sim_app(app)

    asyncio.run(go())
