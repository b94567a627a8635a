"""80x24 (issue 14 item 11): on every screen the footer shows the e-stop key whole."""

from __future__ import annotations

import asyncio

import pytest

from shakebot_tui.ui.testing import close_sim_app, quick_rig_file, screen_text, sim_app, wait_for

WHOLE = "F1/F12 E-STOP"
SCREENS = ["home", "session", "playback", "profile", "classroom", "results", "calibrate"]


def _footer(app) -> str:
    lines = screen_text(app).rstrip("\n").splitlines()
    return lines[-1] if lines else ""


async def _visit(app, pilot, look) -> None:
    """Open each screen of SCREENS in turn, `await look(name)` on it, and go back home."""
    for name in SCREENS:
        app.open_screen(name)
        assert await wait_for(pilot, lambda: name == "home" or type(app.screen).__name__ != "HomeScreen", 10)
        await look(name)
        if name != "home":
            app.pop_screen()
            await pilot.pause(0.1)


@pytest.mark.parametrize("size", [(80, 24), (160, 48)])
def test_the_estop_key_is_whole_in_every_footer(size, tmp_path):
    async def go() -> dict[str, str]:
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path))
        seen: dict[str, str] = {}
        try:
            async with app.run_test(size=size) as pilot:
                async def look(name: str) -> None:
                    await wait_for(pilot, lambda: WHOLE in _footer(app), 15)   # rendered (or truncated)
                    seen[name] = _footer(app)
                    if name == "session":                # the plan view has the most keys
                        scr = app.screen
                        scr.query_one("#spec-name").value = "narrow"
                        assert scr.start_session()
                        assert await wait_for(pilot, lambda: scr.view == "plan", 10)
                        await wait_for(pilot, lambda: WHOLE in _footer(app) and "Finish" in _footer(app), 5)
                        seen["session plan"] = _footer(app)

                await _visit(app, pilot, look)
        finally:
            close_sim_app(app)
        return seen

    footers = asyncio.run(go())
    bad = {k: v for k, v in footers.items() if WHOLE not in v}
    assert not bad, bad


def test_every_field_and_button_is_within_80_columns(tmp_path):
    """The Play record pane's specimen-mass field (the rig's lost-step model reads it) and its
    iteration passes were cut off the right edge at 80 columns. On every screen's first view each
    input, checkbox and button lies inside the 80 columns (below the bottom is a scroll away)."""
    from textual.widgets import Button, Checkbox, Input

    async def go() -> list[str]:
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path))
        cut: list[str] = []
        try:
            async with app.run_test(size=(80, 24)) as pilot:
                async def look(name: str) -> None:
                    await pilot.pause(0.2)
                    widgets = [w for kind in (Input, Checkbox, Button) for w in app.screen.query(kind)]
                    if name == "playback":
                        assert {w.id for w in widgets} >= {"rec-scale", "rec-lambda", "rec-mass", "rec-passes"}
                    cut.extend(f"{name}: {w.id} at {w.region}" for w in widgets
                               if w.region.width > 0 and w.region.right > 80)

                await _visit(app, pilot, look)
        finally:
            close_sim_app(app)
        return cut

    cut = asyncio.run(go())
    assert not cut, f"past the 80th column: {cut}"
