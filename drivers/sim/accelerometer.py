"""The simulated HWT905: genuine byte frames (drivers.hwt905_protocol's encoder) written into a pyserial
loop:// port, read back by the real HWT905Accelerometer parser.

What it measures: the specific force of the bed, f = (a_bed, 0, +g) in bed axes, rotated into the
sensor's axes by the hidden mounting misalignment, plus the hidden bias and white noise, quantised
to 16 g / 32768. When it measures: at its output rate on its own (offset, drifting) chip clock.
What gets through: each output cycle sends the configured frames back to back at the configured
baud (11 bytes x 10 bits each); a cycle that starts while the line is still busy is skipped, which is
the real bandwidth limit (9600 baud, time+acc+angle: at most 1/34 ms = 29 Hz). Faults: unplugged (no
bytes at all) and garbage (random bytes at line rate).
"""

from __future__ import annotations

import math
import threading
from collections import deque
from datetime import datetime, timedelta
from typing import TYPE_CHECKING

import numpy as np

from drivers import hwt905_protocol as wit
from drivers.hwt905 import HWT905Accelerometer

if TYPE_CHECKING:
    from drivers.sim.world import SimWorld

PORT_CHUNK = 4000        # bytes per pump: loop:// holds at most 4096
BACKLOG_MAX = 1 << 20    # bytes the (simulated) host side buffers before the oldest are lost


def misalignment_matrix(roll_deg: float, pitch_deg: float, yaw_deg: float) -> np.ndarray:
    """R with v_sensor = R @ v_bed: the sensor frame is the bed frame turned by yaw (z), then pitch
    (y), then roll (x); R = (Rz(yaw) Ry(pitch) Rx(roll))^T."""
    r, p, y = (math.radians(v) for v in (roll_deg, pitch_deg, yaw_deg))
    rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    return (rz @ ry @ rx).T


def _frames(kind: int, payload: np.ndarray) -> np.ndarray:
    """(N, 11) uint8 frames from (N, 8) uint8 payloads, checksums included."""
    n = len(payload)
    f = np.empty((n, 11), dtype=np.uint8)
    f[:, 0] = wit.HEADER
    f[:, 1] = kind
    f[:, 2:10] = payload
    f[:, 10] = (f[:, :10].astype(np.int64).sum(axis=1) & 0xFF).astype(np.uint8)
    return f


def _i16_bytes(v: np.ndarray) -> np.ndarray:
    """(N, k) numbers -> (N, 2k) little-endian int16 bytes (rounded, saturated)."""
    q = np.clip(np.round(v), -32768, 32767).astype("<i2")
    return q.view(np.uint8).reshape(len(v), -1)


class SimHWT905:
    """The device side. emit() runs under the world lock after every advance."""

    def __init__(self, world: "SimWorld", port, *, rate_hz: float, baud: int) -> None:
        cfg = world.config
        t = cfg.accel
        self.world = world
        self.port = port
        self.rate_hz = float(rate_hz)
        self.baud = int(baud)
        self.frames = cfg.accel_frames
        self.rotation = misalignment_matrix(*t.misalignment_deg)
        self.bias = np.array(t.bias_mps2)
        self.noise = t.noise_mps2
        self.temperature_c = t.temperature_c
        self.chip_offset_s = t.chip_clock_offset_s
        self.chip_rate = 1.0 + t.chip_clock_ppm * 1e-6
        self.rng = np.random.default_rng([cfg.seed, 905])
        self.usb_flush_s = float(t.usb_flush_s)
        self._flush_phase = float(self.rng.uniform(0.0, self.usb_flush_s)) if self.usb_flush_s > 0 else 0.0
        self.frame_time_s = wit.FRAME_LEN * wit.BITS_PER_BYTE / self.baud
        self.cycle_time_s = len(self.frames) * self.frame_time_s
        self.period_s = 1.0 / (self.rate_hz * self.chip_rate)   # in rig time
        self.phase_s = float(self.rng.uniform(0.0, self.period_s))
        self._next_k = 0
        self._wire_free = -np.inf
        self._pending: deque[tuple[float, bytes]] = deque()       # (t complete, frame bytes)
        self._backlog: deque[tuple[float, bytes]] = deque()       # complete, not yet in the port
        self._backlog_bytes = 0
        self.garbage_bytes = 0
        g = self.rotation @ np.array([0.0, 0.0, wit.G])
        roll = math.degrees(math.atan2(g[1], g[2]))
        pitch = math.degrees(math.atan2(-g[0], math.hypot(g[1], g[2])))
        yaw = t.misalignment_deg[2]
        self._angle = wit.encode_angle(roll, pitch, yaw, version=0x0905)
        self._cmd = bytearray()
        self._unlocked_until = -np.inf
        self.commands: list[bytes] = []
        self.ignored_commands = 0

    # -------------------------------------------------------------- commands
    def command(self, data: bytes) -> None:
        """Bytes the host wrote to the sensor: WIT commands FF AA reg lo hi. Writes count only
        within 10 s of an unlock (FF AA 69 88 B5); RSW, RRATE and BAUD take effect at once."""
        self._cmd += data
        now = self.world.t
        while True:
            i = self._cmd.find(b"\xff\xaa")
            if i < 0:
                del self._cmd[:max(0, len(self._cmd) - 1)]
                return
            if len(self._cmd) - i < 5:
                del self._cmd[:i]
                return
            cmd = bytes(self._cmd[i:i + 5])
            del self._cmd[:i + 5]
            self.commands.append(cmd)
            if cmd == wit.UNLOCK:
                self._unlocked_until = now + 10.0
                continue
            if now > self._unlocked_until:
                self.ignored_commands += 1
                continue
            reg, value = cmd[2], cmd[3] | (cmd[4] << 8)
            if reg == wit.REG_RSW:
                names = [n for n in ("time", "acc", "gyro", "angle", "mag") if value & wit.RSW_BITS[n]]
                self.frames = tuple(names)
            elif reg == wit.REG_RRATE:
                rates = {c: r for r, c in wit.RATE_CODES.items()}
                if value in rates:
                    self._set_rate(rates[value], now)
            elif reg == wit.REG_BAUD:
                bauds = {c: b for b, c in wit.BAUD_CODES.items()}
                if value in bauds:
                    self.baud = bauds[value]
            self._retime()

    def _set_rate(self, rate_hz: float, now: float) -> None:
        self.rate_hz = float(rate_hz)
        self.period_s = 1.0 / (self.rate_hz * self.chip_rate)
        self.phase_s = now + self.period_s
        self._next_k = 0

    def _retime(self) -> None:
        self.frame_time_s = wit.FRAME_LEN * wit.BITS_PER_BYTE / self.baud
        self.cycle_time_s = len(self.frames) * self.frame_time_s

    # ----------------------------------------------------------------- truth
    def expected(self, a_bed: np.ndarray) -> np.ndarray:
        """Noise-free reading (N, 3) in m/s^2 for bed accelerations a_bed (the hidden truth)."""
        f = np.zeros((len(a_bed), 3))
        f[:, 0] = a_bed
        f[:, 2] = wit.G
        return f @ self.rotation.T + self.bias

    def chip_time(self, t: np.ndarray) -> np.ndarray:
        """The chip's clock (s since 2000-01-01) at rig times t."""
        return 8.0e8 + self.chip_offset_s + np.asarray(t) * self.chip_rate

    # ------------------------------------------------------------------ emit
    def emit(self, t0: float, t1: float) -> None:
        faults = self.world.faults
        k_end = int(math.floor((t1 - self.phase_s) / self.period_s))
        if k_end >= self._next_k:
            ks = np.arange(self._next_k, k_end + 1)
            self._next_k = k_end + 1
            ts = self.phase_s + ks * self.period_s
            if not faults.accel_unplugged:
                host_baud = getattr(self.port, "baudrate", self.baud)
                # a host listening at another baud sees only noise
                self._cycles(ts, garbage=faults.accel_garbage or host_baud != self.baud)
        while self._pending and self._delivery(self._pending[0][0]) <= t1:
            t_done, b = self._pending.popleft()
            self._backlog.append((self._delivery(t_done), b))
            self._backlog_bytes += len(b)
        while self._backlog_bytes > BACKLOG_MAX:
            _, b = self._backlog.popleft()
            self._backlog_bytes -= len(b)

    def _cycles(self, ts: np.ndarray, garbage: bool) -> None:
        # the line is busy for cycle_time after a cycle starts: later instants until then are skipped
        step = max(1, math.ceil(self.cycle_time_s / self.period_s - 1e-9))
        first = int(np.searchsorted(ts, self._wire_free - 1e-12))
        sel = ts[first::step]
        if len(sel) == 0:
            return
        self._wire_free = float(sel[-1]) + self.cycle_time_s
        n = len(sel)
        per_cycle: list[np.ndarray] = []
        for name in self.frames:
            if garbage:
                per_cycle.append(self.rng.integers(0, 256, size=(n, 11), dtype=np.uint8))
                self.garbage_bytes += 11 * n
            elif name == "acc":
                a = self.world.plant.acceleration(sel)
                f = self.expected(a)
                if self.noise > 0:
                    f = f + self.rng.normal(0.0, self.noise, size=f.shape)
                k = 32768.0 / (wit.ACC_FULL_SCALE_G * wit.G)
                vals = np.column_stack([f * k, np.full(n, self.temperature_c * 100.0)])
                per_cycle.append(_frames(wit.T_ACC, _i16_bytes(vals)))
            elif name == "time":
                per_cycle.append(_frames(wit.T_TIME, _time_payloads(self.chip_time(sel))))
            elif name == "angle":
                per_cycle.append(np.tile(np.frombuffer(self._angle, dtype=np.uint8), (n, 1)))
            elif name == "gyro":
                per_cycle.append(_frames(wit.T_GYRO, _i16_bytes(np.zeros((n, 4)))))
            elif name == "mag":
                vals = np.column_stack([np.zeros((n, 3)), np.full(n, self.temperature_c * 100.0)])
                per_cycle.append(_frames(wit.T_MAG, _i16_bytes(vals)))
        ft = self.frame_time_s
        for c in range(n):
            t_s = float(sel[c])
            for i, fr in enumerate(per_cycle):
                self._pending.append((t_s + (i + 1) * ft, fr[c].tobytes()))

    def _delivery(self, t_done: float) -> float:
        """When bytes complete on the wire at t_done reach the host: at once, or at the adapter's
        next latency-timer flush (bursts every usb_flush_s)."""
        T = self.usb_flush_s
        if T <= 0:
            return t_done
        return self._flush_phase + math.ceil((t_done - self._flush_phase) / T - 1e-12) * T

    # ------------------------------------------------------------------ pump
    def take(self) -> list[tuple[float, int]]:
        """Write up to PORT_CHUNK complete bytes into the port; their arrival records (locked).
        Frames delivered in one burst share one record (the host reads them in one go)."""
        out: list[tuple[float, int]] = []
        chunk: list[bytes] = []
        size = 0
        while self._backlog and size + len(self._backlog[0][1]) <= PORT_CHUNK:
            t, b = self._backlog.popleft()
            self._backlog_bytes -= len(b)
            chunk.append(b)
            if out and self.usb_flush_s > 0 and out[-1][0] == t:
                out[-1] = (t, out[-1][1] + len(b))
            else:
                out.append((t, len(b)))
            size += len(b)
        if chunk:
            write = getattr(self.port, "device_write", None) or self.port.write
            write(b"".join(chunk))
        return out


_DATE_CACHE: dict[int, tuple[int, int, int]] = {}


def _time_payloads(chip_s: np.ndarray) -> np.ndarray:
    """(N, 8) time-frame payloads (YY MM DD hh mm ss msL msH) for chip seconds since 2000-01-01."""
    ms_total = np.floor(chip_s * 1000.0 + 1e-6).astype(np.int64)
    days = ms_total // 86_400_000
    rem = ms_total - days * 86_400_000
    out = np.empty((len(chip_s), 8), dtype=np.uint8)
    for d in np.unique(days):
        if int(d) not in _DATE_CACHE:
            dt = datetime(2000, 1, 1) + timedelta(days=int(d))
            _DATE_CACHE[int(d)] = (dt.year - 2000, dt.month, dt.day)
        out[days == d, 0:3] = _DATE_CACHE[int(d)]
    out[:, 3] = rem // 3_600_000
    out[:, 4] = (rem // 60_000) % 60
    out[:, 5] = (rem // 1000) % 60
    ms = rem % 1000
    out[:, 6] = ms & 0xFF
    out[:, 7] = ms >> 8
    return out


def _chunked_loop_class():
    from serial.urlhandler import protocol_loop

    class ChunkedLoop(protocol_loop.Serial):
        """pyserial's loop:// port with a byte buffer instead of a queue of single bytes (the
        stock one costs ~10 us per byte, most of a fast-clock run). Same class, same API."""

        def open(self):
            self._chunks = bytearray()
            self._chunk_lock = threading.Lock()
            super().open()

        @property
        def in_waiting(self):
            return len(self._chunks)

        def read(self, size=1):
            with self._chunk_lock:
                data = bytes(self._chunks[:size])
                del self._chunks[:size]
            return data

        def write(self, data):
            """Host -> device: handed to the simulated sensor (commands), not looped back."""
            sink = getattr(self, "device_sink", None)
            if sink is not None:
                sink(bytes(data))
                return len(data)
            return self.device_write(data)

        def device_write(self, data):
            """Device -> host: bytes the host will read."""
            with self._chunk_lock:
                self._chunks += bytes(data)
            return len(data)

        def reset_input_buffer(self):
            if getattr(self, "_chunk_lock", None) is not None:
                with self._chunk_lock:
                    self._chunks.clear()

    return ChunkedLoop


def open_loop_port(kind: str, baud: int):
    """A loop:// pyserial port: "loop" = pyserial's own (serial_for_url), "chunked-loop" = the
    same handler class with a byte buffer."""
    import serial  # pyserial

    if kind == "loop":
        return serial.serial_for_url("loop://", baudrate=baud, timeout=0)
    return _chunked_loop_class()("loop://", baudrate=baud, timeout=0)


def attach_accelerometer(world: "SimWorld") -> HWT905Accelerometer:
    """Create the simulated device on a loop:// port and the real driver reading it (poll mode:
    every read()/health() advances the world to now and parses what arrived)."""
    cfg = world.rig_config.accelerometer
    port = open_loop_port(world.config.accel_port, cfg.baud)
    dev = SimHWT905(world, port, rate_hz=cfg.rate_hz, baud=cfg.baud)
    world.accelerometer_device = dev
    world.add_emitter(dev.emit)
    if hasattr(port, "device_write"):
        def sink(data: bytes) -> None:
            with world.lock:
                dev.command(data)
        port.device_sink = sink

    def pump() -> list[tuple[float, int]]:
        world.sync()
        with world.lock:
            return dev.take()

    return HWT905Accelerometer(port, world.clock, baud=cfg.baud, pump=pump,
                               timeout_s=max(0.5, 5.0 / cfg.rate_hz))
