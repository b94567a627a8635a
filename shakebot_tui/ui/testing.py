"""Helpers for driving the console headless (tests, benchmarks): build it on a simulated rig and
read what is on the screen as plain text."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Callable

from textual.screen import Screen

from shakebot_tui.ui.app import ShakebotApp


def screen_text(app: ShakebotApp) -> str:
    """The current screen as plain text, one line per row."""
    strips = app.screen._compositor.render_strips()
    return "\n".join("".join(seg.text for seg in strip) for strip in strips)


def quick_rig_file(folder: str | Path, *, start_position_m: float = 0.02, camera: bool = False) -> Path:
    """A copy of the shipped sim rig TOML with the bed starting near the left switch (short homing)
    and, unless camera=True, no camera (the fast clock then spends nothing rendering frames)."""
    import re

    from drivers.rigconfig import DEFAULT_RIG

    text = DEFAULT_RIG.read_text()
    text = re.sub(r"(?m)^start_position_m\s*=\s*[0-9.eE+-]+", f"start_position_m = {start_position_m!r}", text)
    if not camera:
        text = re.sub(r"(?ms)^(\[camera\]\s*\nenabled\s*=\s*)true", r"\1false", text)
    out = Path(folder) / "rig-test.toml"
    out.write_text(text)
    return out


def sim_app(data_dir: str | Path, *, realtime: bool = False, rig_file: str | Path | None = None,
            session_name: str = "console", lazy: bool = False, **app_kw: Any) -> ShakebotApp:
    """The console on a fresh simulated rig (fast virtual clock unless realtime) with a real Engine.
    lazy: open the rig after the first screen, on a worker thread (as `shakebot` does)."""
    from drivers.rig import build_rig
    from shakebot_tui.engine.api import Engine

    if lazy:  # as the console does: the first screen first, the rig opened on a worker thread
        from drivers.rigconfig import load_rig

        cfg = load_rig(rig_file)

        def connect():
            rig = build_rig(cfg, realtime=realtime)
            return rig, Engine(rig, data_dir=data_dir, session_name=session_name)

        app = ShakebotApp(None, None, data_dir=data_dir, config=cfg, connect=connect,
                          make_engine=lambda **kw: Engine(app.rig, data_dir=data_dir, **kw), **app_kw)
        return app
    rig = build_rig(rig_file, realtime=realtime)
    engine = Engine(rig, data_dir=data_dir, session_name=session_name)
    return ShakebotApp(rig, engine, data_dir=data_dir,
                       make_engine=lambda **kw: Engine(rig, data_dir=data_dir, **kw), **app_kw)


def close_sim_app(app: ShakebotApp) -> None:
    app.release()


async def wait_for(pilot: Any, cond: Callable[[], bool], timeout: float = 20.0, step: float = 0.05) -> bool:
    """Let the app run until cond() is true (True) or timeout wall seconds pass (False)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        await pilot.pause(step)
    return cond()


async def on_screen(pilot: Any, cls: type[Screen], timeout: float = 20.0) -> Any:
    """Wait until the active screen is a cls with its widgets mounted; return it (None on timeout)."""
    app = pilot.app
    ok = await wait_for(pilot, lambda: isinstance(app.screen, cls) and app.screen.is_mounted
                        and len(app.screen.children) > 0, timeout)
    if not ok:
        return None
    await pilot.pause()
    return app.screen


__all__ = ["screen_text", "sim_app", "close_sim_app", "wait_for", "on_screen"]
