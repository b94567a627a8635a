"""The console driven headless (Textual Pilot) on the simulated rig with the fast clock and a real
Engine: a full PBR session of several trials with responses, read back from the session files."""

from __future__ import annotations

import asyncio
import math
import tomllib
from pathlib import Path

import pytest

from drivers.rigconfig import G
from shakebot_tui.storage.session import read_trials
from shakebot_tui.ui.screens.modals import ConfirmScreen, ResponseScreen
from shakebot_tui.ui.screens.results import ResultsScreen
from shakebot_tui.ui.screens.session import SessionScreen
from shakebot_tui.ui.widgets.sessionforms import parse_specimen
from shakebot_tui.ui.testing import close_sim_app, on_screen, quick_rig_file, screen_text, sim_app, wait_for
from shakebot_tui.ui.widgets.diagram import ResponseDiagram



async def _type(pilot, widget_id: str, text: str) -> None:
    """Clear an input and type text into it key by key (as an operator would)."""
    inp = pilot.app.screen.query_one(f"#{widget_id}")
    inp.focus()
    inp.value = ""
    await pilot.pause()
    await pilot.press(*text)


async def start_session(pilot, name: str, mass: str | None = None) -> SessionScreen:
    """From Home: p, the specimen's name (and mass), Enter; the session screen at its trial form."""
    await pilot.press("p")
    scr = await on_screen(pilot, SessionScreen)
    await _type(pilot, "spec-name", name)
    if mass is not None:
        await _type(pilot, "spec-mass", mass)
    await pilot.press("enter")
    assert await wait_for(pilot, lambda: scr.view == "plan")
    return scr


def test_full_pbr_session_writes_the_session_files(tmp_path):
    trials = [(0.2, 0.1, "b", "balanced"), (0.45, 0.1, "t", "toppled"), (0.3, 0.12, "s", "unknown")]

    async def go() -> None:
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path))
        try:
            async with app.run_test(size=(80, 24)) as pilot:
                await pilot.press("p")
                scr = await on_screen(pilot, SessionScreen)
                await _type(pilot, "spec-name", "granite A")
                await _type(pilot, "spec-mass", "0.4")
                await pilot.press("enter")
                assert await wait_for(pilot, lambda: scr.view == "plan")
                for n, (pga, kappa, key, resp) in enumerate(trials, start=1):
                    await _type(pilot, "pga", f"{pga:g}")
                    await _type(pilot, "kappa", f"{kappa:g}")
                    # the live preview shows the cosine pulse's A and f (independent formulas)
                    f = 1 / (2 * math.pi * kappa)
                    amp = pga * G / (4 * math.pi ** 2 * f ** 2)
                    text = screen_text(app)
                    assert f"A {amp * 1000:.2f} mm" in text and f"f {f:.3f} Hz" in text
                    assert "envelope passes" in text
                    await pilot.press("enter")
                    assert await wait_for(pilot, lambda: isinstance(app.screen, ConfirmScreen))
                    # (pushed is not yet painted on a loaded machine: wait for its text)
                    assert await wait_for(pilot, lambda: "Place the PBR" in screen_text(app), 10), screen_text(app)
                    await pilot.press("y")
                    assert await wait_for(pilot, lambda: isinstance(app.screen, ResponseScreen), 30)
                    await pilot.press(key)
                    assert await wait_for(pilot, lambda: app.screen is scr)
                    assert await wait_for(pilot, lambda: len(scr.query_one(ResponseDiagram).points) == n)
                # the diagram holds every answered trial with its response, in achieved terms
                # (the bed's measured PGA and PGV/PGA, as `analyze` fits by default)
                pts = scr.query_one(ResponseDiagram).points
                assert [p.response for p in pts] == [r for _, _, _, r in trials]
                rows = {r["trial"]: r for r in scr.rows}
                assert [(p.pga_g, p.pgv_pga_s) for p in pts] == \
                    [(rows[i + 1]["achieved_pga_g"], rows[i + 1]["achieved_pgv_pga_s"]) for i in range(len(trials))]
                for p, (a, k, _, _) in zip(pts, trials):    # near the requested ones
                    assert p.pga_g == pytest.approx(a, rel=0.6) and p.pgv_pga_s == pytest.approx(k, rel=0.6)
                assert "plotted at achieved PGA" in " ".join(screen_text(app).split())
                folder = Path(scr._session_dir())
                await pilot.press("ctrl+f")
                assert await wait_for(pilot, lambda: isinstance(app.screen, ConfirmScreen))
                await pilot.press("y")
                assert await wait_for(pilot, lambda: type(app.screen).__name__ == "HomeScreen")
                assert await wait_for(pilot, lambda: app.engine.wait_idle(0.01))
                # Results lists the session (newest first) with its trials and diagram
                await pilot.press("s")
                res = await on_screen(pilot, ResultsScreen)
                assert await wait_for(pilot, lambda: res.opened is not None)
                assert res.opened == folder and len(res.rows) == 3
                assert len(res.query_one(ResponseDiagram).points) == 3
                assert f"{folder.name}: 3 trial(s)" in screen_text(app)
        finally:
            close_sim_app(app)
        # read the files back (the engine's storage wrote them; responses via SetResponse)
        assert folder.parent == tmp_path / "sessions" and "-granite-A_" in folder.name   # "granite A": its slug + hash
        rows = read_trials(folder)
        assert [r["trial"] for r in rows] == [1, 2, 3]
        assert [(r["pga_g"], r["pgv_pga_s"]) for r in rows] == [(a, k) for a, k, _, _ in trials]
        assert [r["response"] for r in rows] == [r for *_, r in trials]
        assert all(r["outcome"] == "completed" for r in rows)
        assert all(r["specimen"] == "granite A" and r["specimen_mass_kg"] == 0.4 for r in rows)
        for r in rows:
            assert (folder / r["timeseries"]).exists()
        meta = tomllib.loads((folder / "session.toml").read_text())
        assert meta  # written atomically by storage

    asyncio.run(go())


def test_specimen_form_names_every_bad_field():
    spec, errors = parse_specimen({"spec-name": "", "spec-mass": "heavy", "spec-yaw": "0",
                                   "spec-b": "50", "spec-h": ""})
    assert spec is None
    assert any(e.startswith("Name") for e in errors)
    assert any(e.startswith("Mass") for e in errors)
    spec, errors = parse_specimen({"spec-name": "r", "spec-mass": "1", "spec-yaw": "10",
                                   "spec-b": "40", "spec-h": ""})
    assert spec is None and errors == ["give both b and h (or neither) for the rocking prediction"]
    spec, errors = parse_specimen({"spec-name": "r", "spec-mass": "1", "spec-yaw": "10",
                                   "spec-b": "40", "spec-h": "120"})
    assert errors == [] and spec.half_width_m == pytest.approx(0.04) and spec.half_height_m == pytest.approx(0.12)
