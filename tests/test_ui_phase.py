"""The run panel says what the bed is doing at every moment, with the phase's progress (issue 14
item 9): homing, moving to the start, the baseline, the shake, the settle - not a bare 'RUNNING 0%'."""

from __future__ import annotations

import asyncio

from shakebot_tui.engine.api import Home, MotionRequest, RunTrial, State
from shakebot_tui.ui.screens.session import SessionScreen
from shakebot_tui.ui.testing import close_sim_app, on_screen, quick_rig_file, run_virtual_until, sim_app, wait_for
from shakebot_tui.ui.text import phase_text
from shakebot_tui.ui.widgets.runpanel import RunPanel


def test_phase_words():
    assert phase_text(State.RUNNING, "moving to start", 0.4) == "moving to the start position - 40 %"
    assert phase_text(State.RUNNING, "motion", 1.2) == "SHAKING - 100 %"
    assert phase_text(State.RUNNING, "", 0.0) == "preparing the trial - 0 %"
    assert phase_text(State.HOMING, "homing: fast approach", 0.25) == "homing: fast approach - 25 %"
    assert phase_text(State.STOPPING, "x", 0.5).startswith("stopping")
    assert phase_text(State.READY, "", 0.0) == "ready"


def test_every_phase_of_a_trial_is_named_on_the_run_panel(tmp_path):
    async def go() -> set[str]:
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path), paced=True)
        seen: set[str] = set()
        try:
            async with app.run_test(size=(100, 30)) as pilot:
                app.open_screen("session")
                scr = await on_screen(pilot, SessionScreen)
                scr.show("run")
                panel = scr.query(RunPanel).first()
                app.submit(Home())
                assert await wait_for(pilot, lambda: app.engine.wait_idle(0) and app.snapshot.homed, 30)
                app.rig.clock.hold()                 # virtual time moves only as the test lets it
                app.submit(RunTrial(MotionRequest("pulse", pga_g=0.05, pgv_pga_s=0.6), accept_nominal=True))

                def look() -> bool:
                    panel.update(app.snapshot, None)
                    seen.add(str(panel.query_one(".run-phase").render()).split(" - ")[0])
                    return app.engine.wait_idle(0) and "SHAKING" in seen
                assert await run_virtual_until(pilot, look, 60)
                app.rig.clock.free()
        finally:
            close_sim_app(app)
        return seen

    seen = asyncio.run(go())
    for words in ("moving to the start position", "recording the still bed (baseline)", "SHAKING"):
        assert words in seen, seen
