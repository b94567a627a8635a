"""The projector (issue 14 item 17): the console publishes its board on a local, owner-only,
read-only feed; the viewer shows it and has no control; served to a browser, loopback by default
and behind a one-time token on the network."""

from __future__ import annotations

import asyncio
import math
import os
import shutil
import socket
import stat
import subprocess
import sys
import time

import pytest

from drivers.rigconfig import PROFILES_DIR
from shakebot_tui.ui.feed import FeedClient, FeedServer, decode_board, encode_board, feed_path
from shakebot_tui.ui.projector import ProjectorApp, diagram_data, status_line
from shakebot_tui.ui.screens.fault import FaultScreen
from shakebot_tui.ui.serve import OneTimeToken, is_loopback, make_server
from shakebot_tui.ui.testing import (close_sim_app, lesson_first_vote, on_screen, quick_rig_file, sim_app,
                                     vote_to_shake_dialog, wait_for)
from shakebot_tui.ui.widgets.bigboard import BigBoard, ResultBanner


def _wait(cond, timeout: float = 10.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.02)
    return False


def test_board_lines_round_trip_and_garbage_is_refused():
    line = encode_board({"state": "running", "big": "0.42", "acceleration_g": math.nan, "votes": (3, 4)})
    b = decode_board(line.rstrip(b"\n"))
    assert b["big"] == "0.42" and b["acceleration_g"] is None and b["votes"] == [3, 4] and b["v"] == 1
    for bad, why in ((b"\xff\xfe", "not JSON"), (b"[1, 2]", "not a version-1 board"),
                     (b'{"v": 2}', "not a version-1 board"), (b"x" * (1 << 21), "bytes")):
        with pytest.raises(ValueError, match=why):
            decode_board(bad)


def test_the_feed_is_owner_only_read_only_and_one_per_folder(tmp_path):
    path = feed_path(tmp_path)
    server = FeedServer(path, rate_hz=50).start()
    client = FeedClient(path).start()
    try:
        assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
        server.publish({"state": "ready", "big": "1"})
        assert _wait(lambda: client.latest is not None and client.latest.get("big") == "1")
        # a client that writes: the server shut its reading side, so the write is refused outright
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
            s.connect(str(path))
            assert _wait(lambda: server.clients == 2)
            with pytest.raises(OSError):
                for _ in range(100):
                    s.sendall(b'{"v": 1, "command": "estop"}\n' * 100)
                    time.sleep(0.01)
        server.publish({"state": "running", "big": "2"})
        assert _wait(lambda: client.latest is not None and client.latest.get("big") == "2")
        with pytest.raises(OSError, match="already publishes"):
            FeedServer(path).start()
    finally:
        client.close()
        server.close()
    assert not path.exists()
    path.write_bytes(b"")          # a stale file from a crashed console is replaced
    FeedServer(path).start().close()


def test_a_long_data_folder_publishes_under_the_temp_dir(tmp_path):
    deep = tmp_path / ("x" * 90)
    deep.mkdir()
    p = feed_path(deep)
    assert len(os.fsencode(p)) < 100 and p.parent.name == f"shakebot-{os.getuid()}"
    assert feed_path(deep) == p and feed_path(tmp_path) != p


class ScriptedFeed:
    """Stands in for FeedClient: the test sets latest / error."""

    def __init__(self) -> None:
        self.latest: dict | None = None
        self.error = "no console publishes at /x/projector.sock"


def test_the_viewer_shows_the_board_and_has_no_control():
    feed = ScriptedFeed()

    async def go():
        app = ProjectorApp(feed, refresh_hz=50)
        async with app.run_test(size=(100, 30)) as pilot:
            await pilot.pause(0.1)
            assert "no console publishes" in str(app.query_one("#proj-status").render())
            feed.latest = {"v": 1, "state": "running", "phase": "SHAKING - 40 %", "title": "Step 2",
                           "caption": "Peak ground acceleration, g", "big": "0.31", "result": "",
                           "votes": [14, 11], "velocity_mps": 0.2, "velocity_limit_mps": 1.0,
                           "acceleration_g": 0.3, "acceleration_limit_g": 1.2, "fault": None,
                           "theory": "", "status": "Shaking",
                           "diagram": {"points": [[0.05, 0.6, "toppled"], ["bad"]],
                                       "theory": [[0.02, 0.1], [0.5, 0.3]]}}
            await pilot.pause(0.2)
            assert app.query_one("#proj-board", BigBoard).value == "0.31"
            assert "14 toppled / 11 balanced" in str(app.query_one("#proj-votes").render())
            assert "SHAKING - 40 %" in str(app.query_one("#proj-status").render())
            for key in ("f1", "escape", "escape", "y", "a", "enter", "t"):
                await pilot.press(key)
            assert app.is_running      # nothing to press: only ctrl+q quits
            feed.latest = dict(feed.latest, result="toppled", fault="estop: pressed in the console")
            await pilot.pause(0.2)
            assert app.query_one("#proj-banner", ResultBanner).result == "toppled"
            assert "estop" in str(app.query_one("#proj-status").render())
        assert {b.key for b in ProjectorApp.BINDINGS} == {"ctrl+q"}

    asyncio.run(go())


def test_diagram_data_skips_bad_entries():
    pts, line = diagram_data({"diagram": {"points": [[0.1, 0.3, "balanced"], [None, 1, "x"], "z"],
                                          "theory": [["a"], [1]]}})
    assert [(p.pgv_pga_s, p.pga_g) for p in pts] == [(0.1, 0.3)] and line is None
    assert "waiting" in status_line(None, "").plain


def test_the_running_console_publishes_the_classroom_countdown_and_the_estop(tmp_path):
    (tmp_path / "profiles").mkdir()
    shutil.copy(PROFILES_DIR / "classroom-lesson.toml", tmp_path / "profiles" / "lesson.toml")

    async def go():
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path))
        app.countdown_tick_s = 600.0
        client = FeedClient(feed_path(tmp_path)).start()
        try:
            async with app.run_test(size=(80, 24)) as pilot:
                scr = await lesson_first_vote(pilot)
                await vote_to_shake_dialog(pilot, scr, "2", "1")
                await pilot.press("y")
                assert await wait_for(pilot, lambda: (client.latest or {}).get("big") == "3", 10)
                b = client.latest
                assert b["caption"] == "Shaking in" and b["votes"] == [2, 1] and b["screen"] == "classroom"
                assert "A gentle, slow push" in b["title"] and b["fault"] is None
                await pilot.press("f1")
                assert await on_screen(pilot, FaultScreen, 10)
                assert await wait_for(pilot, lambda: (client.latest or {}).get("fault") is not None, 10)
                assert client.latest["state"] == "faulted"
        finally:
            client.close()
            close_sim_app(app)

    asyncio.run(go())


def test_loopback_by_default_and_a_network_host_needs_public():
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.5")
    for argv, msg in ((["--serve", "--host", "192.168.1.5"], "add --public"),
                      (["--serve", "--port", "70000"], "--port 70000"),
                      (["--public"], "belong to --serve")):
        r = subprocess.run([sys.executable, "-m", "shakebot_tui", "projector", *argv],
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 1 and msg in r.stderr and r.stderr.count("\n") == 1


async def _reaches_ws(client, **headers) -> bool:
    """True when GET /ws got past the guards to textual-serve's websocket handler (which drops a
    request that is not a websocket upgrade), False on the guards' 403."""
    from aiohttp import ServerDisconnectedError

    try:
        return (await client.get("/ws", headers=headers)).status != 403
    except ServerDisconnectedError:
        return True


def test_the_one_time_token_opens_one_browser_and_nothing_else():
    from aiohttp.test_utils import TestClient, TestServer

    guard = OneTimeToken()
    token = guard.token

    async def go():
        web_app = await make_server("true", host="127.0.0.1", port=1, guard=guard)._make_app()
        async with TestServer(web_app) as srv:
            async with TestClient(srv) as first, TestClient(TestServer(web_app)) as other:
                assert (await first.get("/")).status == 403
                assert (await first.get("/?token=wrong")).status == 403
                ok = await first.get(f"/?token={token}")
                assert ok.status == 200 and "ws://" in await ok.text()
                assert (await first.get("/")).status == 200          # a reload: its cookie
                assert await _reaches_ws(first)                      # its websocket (not upgraded here)
                assert (await other.get(f"/?token={token}")).status == 403   # spent
                assert not await _reaches_ws(other)
                assert (await other.get("/static/js/textual.js")).status != 403
                assert (await other.get("/some/new/route")).status == 403     # guarded by default
                assert (await other.get("/static/../ws")).status in (403, 404)

    asyncio.run(go())
    assert guard.token is None and len(guard.sessions) == 1


def test_without_a_guard_the_page_builds_its_websocket_from_the_browsers_address():
    from aiohttp.test_utils import TestClient, TestServer

    async def go():
        web_app = await make_server("true", host="127.0.0.1", port=1, guard=None)._make_app()
        async with TestClient(TestServer(web_app)) as c:
            r = await c.get("/", headers={"Host": "10.1.2.3:8123"})
            assert r.status == 200 and "ws://10.1.2.3:8123/ws" in await r.text()
            # a page from elsewhere may not open viewers (each websocket starts a process)
            assert not await _reaches_ws(c, Origin="http://evil.example", Host="127.0.0.1:8000")
            assert await _reaches_ws(c, Origin="http://127.0.0.1:8000", Host="127.0.0.1:8000")

    asyncio.run(go())


def test_board_state_from_a_snapshot():
    from drivers.rigconfig import G, load_rig
    from shakebot_tui.engine.api import Fault, State, TelemetrySnapshot
    from shakebot_tui.ui.board import board_state

    m = load_rig().mechanics
    snap = TelemetrySnapshot(state=State.FAULTED, acceleration_mps2=2 * G, velocity_mps=0.1,
                             fault=Fault("estop", "pressed", 1.0))  # type: ignore[arg-type]
    b = board_state(snap, m, {"screen": "classroom", "big": "3", "nonsense": 1})
    assert b["acceleration_g"] == pytest.approx(2.0) and b["fault"] == Fault("estop", "pressed").describe()
    assert b["big"] == "3" and "nonsense" not in b and b["state"] == "faulted"
    assert b["acceleration_limit_g"] == pytest.approx(m.max_acceleration_for(0.0) / G)


def test_a_head_request_does_not_spend_the_token_and_a_burst_stays_within_the_client_limit(tmp_path):
    from aiohttp.test_utils import TestClient, TestServer

    from shakebot_tui.ui.feed import MAX_CLIENTS

    guard = OneTimeToken()
    token = guard.token

    async def go():
        web_app = await make_server("true", host="127.0.0.1", port=1, guard=guard)._make_app()
        async with TestClient(TestServer(web_app)) as c:
            assert (await c.head(f"/?token={token}")).status != 403      # a link preview's probe
            assert guard.token == token                                   # ... spends nothing
            assert (await c.get(f"/?token={token}")).status == 200

    asyncio.run(go())
    assert guard.token is None

    path = feed_path(tmp_path)
    server = FeedServer(path).start()
    socks = []
    try:
        for _ in range(MAX_CLIENTS + 4):
            s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            s.connect(str(path))
            socks.append(s)
        assert _wait(lambda: server.clients == MAX_CLIENTS)
        time.sleep(0.2)
        assert server.clients == MAX_CLIENTS
    finally:
        for s in socks:
            s.close()
        server.close()
