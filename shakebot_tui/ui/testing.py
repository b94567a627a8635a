"""Helpers for driving the console headless (tests, benchmarks): build it on a simulated rig, read
what is on the screen as plain text, and pace the rig's virtual clock from the test (PacedClock,
run_virtual) so a trial lasts exactly as long as the test lets it, however busy the machine is."""

from __future__ import annotations

import asyncio
import dataclasses
import math
import threading
import time
from pathlib import Path
from typing import Any, Callable

from textual.screen import Screen

from drivers.base import Clock
from shakebot_tui.ui import pollrate
from shakebot_tui.ui.app import ShakebotApp


class PacedClock(Clock):
    """A virtual rig clock that runs only as far as the test lets it.

    Wraps the sim's virtual SimClock (which advances the simulated world on every sleep). A sleep()
    that would end past `limit` (virtual s) blocks until the test raises the limit (run_for) or
    frees the clock (free: no limit, the plain fast clock). While it blocks the trial stays where it
    is (RUNNING, mid-motion) and the process is idle, so Pilot key presses return at once.
    Only the engine's worker should sleep on it (see drivers.sim.clock)."""

    realtime = False

    def __init__(self, inner: Clock) -> None:
        self.inner = inner
        self._cv = threading.Condition()
        self._limit = math.inf
        self._blocked_at: float | None = None   # the limit a sleeper is waiting past, or None

    def now(self) -> float:
        return self.inner.now()

    def sleep(self, dt: float) -> None:
        target = self.inner.now() + max(0.0, float(dt))
        with self._cv:
            while target > self._limit:
                self._blocked_at = self._limit
                self._cv.notify_all()
                self._cv.wait()
            self._blocked_at = None
        self.inner.sleep(target - self.inner.now())

    @property
    def limit(self) -> float:
        return self._limit

    def hold(self) -> None:
        """Stop virtual time here: the next sleep blocks until run_for() or free()."""
        with self._cv:
            self._limit = self.inner.now()

    def run_for(self, dt: float) -> None:
        """Let virtual time run dt s further than the current limit (or than now, if free)."""
        with self._cv:
            base = self.inner.now() if math.isinf(self._limit) else self._limit
            self._limit = base + max(0.0, float(dt))
            self._cv.notify_all()

    def free(self) -> None:
        """No limit any more: every sleep returns at once (the plain fast clock)."""
        with self._cv:
            self._limit = math.inf
            self._cv.notify_all()

    def waiting(self) -> bool:
        """True when a sleeper has used up the time granted and waits past the current limit."""
        with self._cv:
            return self._blocked_at is not None and self._blocked_at == self._limit

    def wait_used(self, timeout: float) -> bool:
        """Block until waiting() (True) or timeout wall s have passed (False)."""
        with self._cv:
            return self._cv.wait_for(lambda: self._blocked_at is not None and self._blocked_at == self._limit,
                                     timeout)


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
            session_name: str = "console", lazy: bool = False, paced: bool = False,
            before_open: Callable[[], None] | None = None, ui_load: Any = None,
            **app_kw: Any) -> ShakebotApp:
    """The console on a fresh simulated rig (fast virtual clock unless realtime) with a real Engine.
    lazy: open the rig after the first screen, on a worker thread (as `shakebot` does), calling
    before_open() first on that thread (a test blocks it there to see the console wait for the rig).
    paced: the rig's clock is a PacedClock (app.rig.clock), free until the test holds it.
    ui_load: the app's pollrate.UiLoad; by default one without a budget, so the test machine's own
    load never changes the poll rate (a test of that scripts its clocks)."""
    from drivers.rig import build_rig
    from shakebot_tui.engine.api import Engine

    if paced and realtime:
        raise ValueError("a paced clock is virtual: realtime=False")

    def make_rig(cfg: Any):
        rig = build_rig(cfg, realtime=realtime)
        return dataclasses.replace(rig, clock=PacedClock(rig.clock)) if paced else rig

    if lazy:  # as the console does: the first screen first, the rig opened on a worker thread
        from drivers.rigconfig import load_rig

        cfg = load_rig(rig_file)

        def connect():
            if before_open is not None:
                before_open()
            rig = make_rig(cfg)
            return rig, Engine(rig, data_dir=data_dir, session_name=session_name)

        app = ShakebotApp(None, None, data_dir=data_dir, config=cfg, connect=connect,
                          make_engine=lambda **kw: Engine(app.rig, data_dir=data_dir, **kw), **app_kw)
    else:
        rig = make_rig(rig_file)
        engine = Engine(rig, data_dir=data_dir, session_name=session_name)
        app = ShakebotApp(rig, engine, data_dir=data_dir,
                          make_engine=lambda **kw: Engine(rig, data_dir=data_dir, **kw), **app_kw)
    app.ui_load = ui_load if ui_load is not None else pollrate.UiLoad(budget=math.inf)
    return app


def close_sim_app(app: ShakebotApp) -> None:
    """Free a paced clock (the worker must not wait for a test that has ended), then release."""
    clock = getattr(app.rig, "clock", None)
    if isinstance(clock, PacedClock):
        clock.free()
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


async def run_virtual(pilot: Any, seconds: float, *, timeout: float = 60.0) -> bool:
    """Let a paced rig clock (app.rig.clock) run `seconds` of virtual time, wait until the worker
    has used them up (blocked at the new limit) or the engine is idle, then poll the app once (as
    its telemetry timer does) and give the event loop a turn (it renders when its frame is due).
    False if neither happened within timeout wall s. The wait blocks the event loop on purpose: it
    is short (one chunk of worker time), and a frame rendered per tick would cost more than the tick."""
    app = pilot.app
    clock: PacedClock = app.rig.clock
    engine = app.engine
    clock.run_for(seconds)
    end = time.monotonic() + timeout
    ok = False
    while time.monotonic() < end:
        if clock.wait_used(0.01) or engine.wait_idle(0):
            ok = True
            break
    app.poll()
    await asyncio.sleep(0)
    return ok


async def run_virtual_until(pilot: Any, cond: Callable[[], bool], max_s: float) -> bool:
    """run_virtual() one telemetry poll (1/poll_hz virtual s) at a time until cond() is true
    (True) or max_s virtual seconds have run (False)."""
    tick = 1.0 / pilot.app.poll_hz
    for _ in range(int(max_s / tick) + 1):
        if cond():
            return True
        if not await run_virtual(pilot, tick):
            return cond()
    return cond()


__all__ = ["screen_text", "sim_app", "close_sim_app", "wait_for", "on_screen", "PacedClock", "run_virtual",
           "run_virtual_until"]


async def pick_record(pilot: Any, screen: Any, folder: str | Path, name: str, timeout: float = 20.0) -> None:
    """On the playback screen: point the picker at `folder`, select the record file `name` and wait
    until it is read and planned (Pilot tests)."""
    inp = screen.query_one("#record-dir")
    inp.focus()
    inp.value = str(folder)
    await pilot.press("enter")
    tree = screen.query_one("#record-tree")
    assert await wait_for(pilot, lambda: any(str(n.label) == name for n in tree.root.children), timeout)
    tree.focus()
    tree.move_cursor(next(n for n in tree.root.children if str(n.label) == name))
    await pilot.press("enter")
    assert await wait_for(pilot, lambda: screen.acc is not None and screen.plans >= 1, timeout)


def key_burst(app: ShakebotApp, keys: str | list[str]) -> None:
    """Post key presses to the app all at once, without waiting between them (as a burst over SSH
    or a fast typist arrives; Pilot.press waits for each key to be handled, which hides races).
    Single characters are typed as themselves; names like "enter" and "tab" are keys."""
    from textual import events

    for k in (list(keys) if isinstance(keys, str) else keys):
        char = k if len(k) == 1 else {"enter": "\r", "tab": "\t"}.get(k)
        app.post_message(events.Key(k, char))


async def lesson_first_vote(pilot: Any) -> Any:
    """Classroom open on its first lesson, at the first step that asks for the class's votes."""
    from shakebot_tui.ui.screens.classroom import ClassroomScreen

    pilot.app.open_screen("classroom")
    scr = await on_screen(pilot, ClassroomScreen)
    scr.open_lesson(scr.files[0])
    await pilot.press("n")
    assert await wait_for(pilot, lambda: scr.stage == "predict", 5)
    return scr


async def vote_to_shake_dialog(pilot: Any, scr: Any, toppled: str, balanced: str) -> None:
    """Type the tally into the vote fields (Enter after each) and wait for the Shake dialog."""
    from shakebot_tui.ui.screens.modals import ConfirmScreen

    scr.query_one("#votes-t").focus()
    await pilot.press(*toppled, "enter", *balanced, "enter")
    assert await on_screen(pilot, ConfirmScreen, 10)
