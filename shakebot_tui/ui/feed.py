"""The projector feed: the running console publishes what the room should see (a small JSON
"board": state, gauges, countdown, result, diagram) on a local Unix socket; the read-only
projector viewer reads it. No textual here; the server never reads from its clients.

Protocol: one JSON object per line (UTF-8), the newest board, sent on connect and whenever it
changes (at most `rate_hz` a second). The socket file is made owner-only (0600).
"""

from __future__ import annotations

import json
import math
import os
import socket
import tempfile
import threading
from pathlib import Path
from typing import Any

FEED_VERSION = 1
SOCKET_NAME = "projector.sock"
MAX_CLIENTS = 8
MAX_LINE = 1 << 20   # bytes: a board is a few kB; anything longer is garbage


def feed_path(data_dir: str | Path) -> Path:
    """Where a console on data_dir publishes: data_dir/projector.sock, or (when that path is too
    long for a Unix socket, ~100 bytes) a per-user folder under the temp dir named for it."""
    p = Path(data_dir).expanduser().resolve() / SOCKET_NAME
    if len(os.fsencode(p)) < 100:
        return p
    import hashlib

    tag = hashlib.sha1(os.fsencode(p)).hexdigest()[:12]
    return Path(tempfile.gettempdir()) / f"shakebot-{os.getuid()}" / f"{tag}.sock"


def _clean(v: Any) -> Any:
    """JSON-safe: NaN / inf become None (JSON has neither), tuples lists."""
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    return v


def encode_board(board: dict[str, Any]) -> bytes:
    return (json.dumps(_clean({"v": FEED_VERSION, **board}), separators=(",", ":")) + "\n").encode()


def decode_board(line: bytes) -> dict[str, Any]:
    """One feed line -> the board; ValueError on anything that is not a board of this version."""
    if len(line) > MAX_LINE:
        raise ValueError(f"feed line of {len(line)} bytes (at most {MAX_LINE})")
    try:
        board = json.loads(line.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"feed line is not JSON: {exc}") from None
    if not isinstance(board, dict) or board.get("v") != FEED_VERSION:
        raise ValueError(f"feed line is not a version-{FEED_VERSION} board")
    return board


class FeedServer:
    """publish(board) from the console's thread; a thread per client sends the newest board."""

    def __init__(self, path: str | Path, *, rate_hz: float = 10.0) -> None:
        self.path = Path(path)
        self.rate_hz = rate_hz
        self._cv = threading.Condition()
        self._line = encode_board({"state": "starting"})
        self._seq = 0
        self._closed = False
        self._clients = 0
        self._sock: socket.socket | None = None

    def start(self) -> "FeedServer":
        """Bind (replacing a stale socket file, refusing a live one) and accept in a thread."""
        if self.path.parent.parent == Path(tempfile.gettempdir()):   # feed_path's per-user folder
            self.path.parent.mkdir(exist_ok=True, mode=0o700)
            st = os.stat(self.path.parent)
            if st.st_uid != os.getuid() or st.st_mode & 0o077:
                raise OSError(f"{self.path.parent}: not this user's private folder (owner {st.st_uid}, "
                              f"mode {oct(st.st_mode & 0o777)}); remove it")
        if self.path.exists():
            if _alive(self.path):
                raise OSError(f"{self.path}: another console already publishes here")
            self.path.unlink()
        s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        s.bind(str(self.path))
        os.chmod(self.path, 0o600)        # this user only, before anyone may connect (listen)
        s.listen(MAX_CLIENTS)
        self._sock = s
        threading.Thread(target=self._accept, name="projector-feed", daemon=True).start()
        return self

    def publish(self, board: dict[str, Any]) -> None:
        line = encode_board(board)
        with self._cv:
            if line != self._line:
                self._line, self._seq = line, self._seq + 1
                self._cv.notify_all()

    @property
    def clients(self) -> int:
        return self._clients

    def close(self) -> None:
        with self._cv:
            self._closed = True
            self._cv.notify_all()
        if self._sock is not None:
            try:
                try:
                    self._sock.shutdown(socket.SHUT_RDWR)   # wakes the accept() (close alone does not)
                except OSError:
                    pass
                self._sock.close()
            finally:
                self._sock = None
                try:
                    self.path.unlink()
                except OSError:
                    pass

    def _accept(self) -> None:
        sock = self._sock
        while sock is not None and not self._closed:
            try:
                conn, _ = sock.accept()
            except OSError:
                return
            with self._cv:
                full = self._clients >= MAX_CLIENTS
                if not full:
                    self._clients += 1     # counted here, before the next accept (a burst cannot pass 8)
            if full:
                conn.close()
                continue
            threading.Thread(target=self._serve, args=(conn,), name="projector-client", daemon=True).start()

    def _serve(self, conn: socket.socket) -> None:
        try:
            conn.shutdown(socket.SHUT_RD)    # read-only: nothing a client sends is ever read
            conn.settimeout(2.0)
            seq = -1
            while True:
                with self._cv:
                    self._cv.wait_for(lambda: self._closed or self._seq != seq, timeout=1.0)
                    if self._closed:
                        return
                    line, seq_now = self._line, self._seq
                if seq_now != seq:
                    conn.sendall(line)
                    seq = seq_now
                threading.Event().wait(1.0 / self.rate_hz)
        except OSError:
            return                            # the viewer went away
        finally:
            with self._cv:
                self._clients -= 1
            conn.close()


def _alive(path: Path) -> bool:
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        s.settimeout(0.5)
        s.connect(str(path))
        return True
    except OSError:
        return False
    finally:
        s.close()


class FeedClient:
    """The viewer's side: a thread keeps `latest` (the newest board) and `error` (why there is
    none: no console yet, the feed ended, a bad line), reconnecting every second."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.latest: dict[str, Any] | None = None
        self.error = "connecting ..."
        self.boards = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="projector-reader", daemon=True)

    def start(self) -> "FeedClient":
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self._read_once()
            except OSError as exc:
                self.error = (f"no console publishes at {self.path}" if isinstance(
                    exc, (FileNotFoundError, ConnectionRefusedError)) else f"feed lost: {exc}")
            self.latest = None if self.error else self.latest
            self._stop.wait(1.0)

    def _read_once(self) -> None:
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
            s.settimeout(3.0)
            s.connect(str(self.path))
            buf = b""
            while not self._stop.is_set():
                try:
                    chunk = s.recv(65536)
                except socket.timeout:
                    continue
                if not chunk:
                    self.error = "the console closed the feed"
                    return
                buf += chunk
                *lines, buf = buf.split(b"\n")
                if len(buf) > MAX_LINE:
                    raise OSError("feed line too long")
                for ln in lines:
                    try:
                        self.latest = decode_board(ln)
                        self.error = ""
                        self.boards += 1
                    except ValueError as exc:
                        self.error = str(exc)


__all__ = ["FEED_VERSION", "FeedClient", "FeedServer", "decode_board", "encode_board", "feed_path"]
