"""A small pigpiod on 127.0.0.1 for tests: it speaks the daemon's socket protocol (a 16-byte command
cmd, p1, p2, p3 followed by p3 bytes of extension; a 16-byte reply whose last word is the result,
negative for a pigpio error code) and applies the commands the step output uses to a backend (the
RecordingPi of test_pigpio_steps, which plays the waves on a test clock). The real `pigpio`
client library talks to it exactly as it would to the daemon on a Pi 4: the control socket, and the
notification socket its callback thread opens (BR1, NOIB; NC closes it).

Command numbers are those of pigpio's socket interface (pigpio.py `_PI_CMD_*`, pigpiod's command.h).
"""

from __future__ import annotations

import socket
import struct
import threading
from collections import namedtuple
from typing import Any, Callable

MODES, WRITE, BR1, NB, NC = 0, 4, 10, 19, 21
WVCLR, WVAG, WVBSY, WVHLT, WVSP, WVSC = 27, 28, 32, 33, 35, 36
WVCRE, WVDEL, WVNEW, NOIB, WVTXM, WVTAT, WVCAP = 49, 50, 53, 99, 100, 101, 118
PI_BAD_WAVE_ID, PI_UNKNOWN_COMMAND = -66, -88

Pulse = namedtuple("Pulse", "gpio_on gpio_off delay")


class PigpiodEmulator:
    """Serves pigpio clients on 127.0.0.1:`port` (an ephemeral port) until close(). `commands`
    lists every command number received on the control socket, in order; `errors` every backend
    assertion (answered as a pigpio error, as the daemon answers a bad request)."""

    def __init__(self, backend: Any) -> None:
        self.backend = backend
        self.commands: list[int] = []
        self.errors: list[str] = []
        self.fail: dict[int, int] = {}             # cmd -> error code to answer instead (fault injection)
        self._lock = threading.Lock()              # one command at a time, as the daemon runs them
        self._srv = socket.create_server(("127.0.0.1", 0))
        self.port = int(self._srv.getsockname()[1])
        self._conns: list[socket.socket] = []
        self._closed = threading.Event()
        threading.Thread(target=self._accept, name="pigpiod-emulator", daemon=True).start()

    def _accept(self) -> None:
        while not self._closed.is_set():
            try:
                conn, _ = self._srv.accept()
            except OSError:
                return
            self._conns.append(conn)
            threading.Thread(target=self._serve, args=(conn,), daemon=True).start()

    def _serve(self, conn: socket.socket) -> None:
        notify = False
        with conn:
            while True:
                head = _recv_exact(conn, 16)
                if head is None:
                    return
                cmd, p1, p2, p3 = struct.unpack("IIII", head)
                ext = _recv_exact(conn, p3) if p3 else b""
                if cmd == NC:                      # the notification thread is stopping: no reply
                    return
                if cmd == NOIB:
                    notify = True
                with self._lock:
                    if not notify:
                        self.commands.append(cmd)
                    res = self._run(cmd, p1, p2, ext or b"")
                conn.sendall(struct.pack("IIII", cmd, p1, p2, res & 0xFFFFFFFF))

    def _run(self, cmd: int, p1: int, p2: int, ext: bytes) -> int:
        if cmd in self.fail:
            return self.fail[cmd]
        op = self._ops().get(cmd)
        if op is None:
            return PI_UNKNOWN_COMMAND
        try:
            return int(op(p1, p2, ext) or 0)
        except (AssertionError, KeyError) as exc:
            self.errors.append(f"command {cmd}: {exc!r}")
            return PI_BAD_WAVE_ID

    def _ops(self) -> dict[int, Callable[[int, int, bytes], Any]]:
        b = self.backend
        return {
            MODES: lambda p1, p2, e: b.set_mode(p1, p2),
            WRITE: lambda p1, p2, e: b.write(p1, p2),
            BR1: lambda p1, p2, e: 0,
            NOIB: lambda p1, p2, e: 0,               # notification handle 0
            NB: lambda p1, p2, e: 0,
            WVCLR: lambda p1, p2, e: b.wave_clear(),
            WVNEW: lambda p1, p2, e: b.wave_add_new(),
            WVAG: lambda p1, p2, e: b.wave_add_generic([Pulse(*p) for p in struct.iter_unpack("III", e)]),
            WVCRE: lambda p1, p2, e: b.wave_create(),
            WVCAP: lambda p1, p2, e: b.wave_create_and_pad(p1),
            WVDEL: lambda p1, p2, e: b.wave_delete(p1),
            WVTXM: lambda p1, p2, e: b.wave_send_using_mode(p1, p2),
            WVTAT: lambda p1, p2, e: b.wave_tx_at(),
            WVBSY: lambda p1, p2, e: b.wave_tx_busy(),
            WVHLT: lambda p1, p2, e: b.wave_tx_stop(),
            WVSP: lambda p1, p2, e: b.wave_get_max_pulses(),
            WVSC: lambda p1, p2, e: b.wave_get_max_cbs(),
        }

    def close(self) -> None:
        self._closed.set()
        self._srv.close()
        for c in self._conns:
            try:
                c.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass


def _recv_exact(conn: socket.socket, n: int) -> bytes | None:
    buf = bytearray()
    while len(buf) < n:
        try:
            chunk = conn.recv(n - len(buf))
        except OSError:
            return None
        if not chunk:
            return None
        buf.extend(chunk)
    return bytes(buf)
