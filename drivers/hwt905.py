"""WitMotion HWT905-TTL accelerometer/inclinometer over a serial port (the frames, parser and
configuration bytes are in drivers.hwt905_protocol; this module holds the port I/O).

configure() writes the configuration commands to a port. HWT905Accelerometer reads a pyserial
port (a reader thread for a real device, or a synchronous
`pump` hook that the simulator uses so its fast clock drives the very same parser) and timestamps
samples at the source: from the chip's time frames mapped to the rig clock (minimum-latency offset
tracking), or else from the arrival time minus the frame's transmission time at the baud rate.
Sample times handed out always increase: while the sensor sends time frames, an acceleration frame
whose time frame was lost is dropped (counted in `untimed_dropped`) rather than stamped on arrival.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from typing import Any, Callable, Iterable

from drivers.base import AccelSample, Accelerometer, Clock, DriverError, SensorHealth
from drivers.hwt905_protocol import (BITS_PER_BYTE, FRAME_LEN, SAVE, T_ACC, T_ANGLE, T_TIME, UNLOCK,
                                     HWT905Parser, configuration_commands, decode_acceleration,
                                     decode_angle, decode_time)


def configure(port: Any, rate_hz: float = 200.0, baud: int = 115200, *,
              content: Iterable[str] = ("time", "acc", "angle"), current_baud: int | None = None,
              delay_s: float = 0.1) -> list[bytes]:
    """Set the HWT905's output content, rate and baud (saved in the sensor) and return the commands
    sent. `port` is an open pyserial port or a device path (opened at current_baud, default 9600,
    the factory setting). After the baud command the port is switched to the new baud for SAVE."""
    cmds = configuration_commands(rate_hz, baud, content)
    own = isinstance(port, str)
    if own:
        try:
            import serial  # pyserial
        except ImportError as exc:  # pragma: no cover - pyserial is a dependency
            raise DriverError("pyserial is not installed: pip install pyserial") from exc
        try:
            port = serial.Serial(port, current_baud or 9600, timeout=0.1)
        except Exception as exc:  # noqa: BLE001 - serial.SerialException and OSError
            raise DriverError(f"cannot open accelerometer port {port!r}: {exc} "
                              "(is it plugged in, and are you in the dialout group?)") from exc
    try:
        for c in cmds:
            if c is SAVE and hasattr(port, "baudrate"):
                try:
                    if hasattr(port, "flush"):
                        port.flush()
                    port.baudrate = int(baud)
                except Exception:  # noqa: BLE001 - a port without baud control (loop://) is fine
                    pass
                if delay_s:
                    time.sleep(delay_s)
                port.write(UNLOCK)
            port.write(c)
            if delay_s:
                time.sleep(delay_s)
        if hasattr(port, "flush"):
            port.flush()
    finally:
        if own:
            port.close()
    return cmds


# ------------------------------------------------------------------------------- accelerometer
Arrival = tuple[float, int]  # (clock time at which the last byte arrived, number of bytes)


class HWT905Accelerometer(Accelerometer):
    """drivers.base.Accelerometer for an HWT905 on a pyserial port.

    port: an open pyserial port (e.g. serial.serial_for_url("loop://")) or a device path.
    baud: the line's baud (set on the port); default the port's own.
    pump: poll mode hook, called by read()/health()/poll(); it must make the bytes available in the
          port and return their arrival records [(t_last_byte, n_bytes), ...] (the simulator's
          world advance). Without pump a reader thread reads the port and stamps arrivals with
          clock.now().
    timeout_s: health is lost when no acceleration frame arrived for this long.
    close_port: whether close() closes the port (default: only a port it opened from a path).
    """

    OFFSET_CREEP = 100e-6  # how fast the chip-to-rig offset may grow, s per s (clock drift)
    TIME_FRAME_GAP_S = 1.0  # time frames seen this recently: an acc frame without one is dropped
    CHIP_JUMP_S = 1.0       # a chip time this far behind the offset's prediction: its clock was reset

    def __init__(self, port: Any, clock: Clock, *, baud: int | None = None, timeout_s: float = 0.5,
                 pump: Callable[[], list[Arrival]] | None = None, reader_thread: bool | None = None,
                 max_samples: int = 100_000, rate_window_s: float = 2.0,
                 close_port: bool | None = None) -> None:
        self._own_port = isinstance(port, str)
        # close() closes the port it opened itself, or a given one handed over with close_port=True
        self._close_port = self._own_port if close_port is None else bool(close_port)
        if self._own_port:
            try:
                import serial  # pyserial
            except ImportError as exc:  # pragma: no cover
                raise DriverError("pyserial is not installed: pip install pyserial") from exc
            try:
                port = serial.Serial(port, baud or 115200, timeout=0.05)
            except Exception as exc:  # noqa: BLE001
                raise DriverError(f"cannot open accelerometer port {port!r}: {exc} "
                                  "(check the cable, the path, and that you are in the dialout group)") from exc
        self._port = port
        self.clock = clock
        if baud and not self._own_port and getattr(port, "baudrate", baud) != baud:
            port.baudrate = int(baud)   # the caller says what the line runs at
        self._baud = float(baud or getattr(port, "baudrate", None) or 115200)
        self.timeout_s = float(timeout_s)
        self.rate_window_s = float(rate_window_s)
        self.parser = HWT905Parser()
        self._pump = pump
        # re-entrant: a pump may advance a simulated world whose edge callbacks read us again
        self._lock = threading.RLock()
        self._samples: deque[AccelSample] = deque(maxlen=max_samples)
        self._recent: deque[float] = deque()
        self._arrivals: deque[tuple[int, float]] = deque()  # (stream end offset, t of that byte)
        self._offset_in = 0
        self._chip_offset: float | None = None
        self._chip_offset_t = 0.0
        self._pending_chip: float | None = None
        self._last_sample_t: float | None = None
        self.angles: tuple[float, float, float] | None = None
        self.temperature_c: float | None = None
        self.bad_time_frames = 0
        self.untimed_dropped = 0   # acc samples dropped: their time frame was lost, or out of order
        self.overflowed = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        if reader_thread is None:
            reader_thread = pump is None
        if reader_thread:
            self._thread = threading.Thread(target=self._reader, name="hwt905-reader", daemon=True)
            self._thread.start()

    @property
    def byte_time_s(self) -> float:
        """Time one byte takes on the line (10 bits), at the port's current baud."""
        b = getattr(self._port, "baudrate", None) or self._baud
        return BITS_PER_BYTE / float(b)

    @property
    def frame_time_s(self) -> float:
        return FRAME_LEN * self.byte_time_s

    # ------------------------------------------------------------------ ingest
    def _reader(self) -> None:
        port = self._port
        while not self._stop.is_set():
            try:
                n = getattr(port, "in_waiting", 0) or 1
                data = port.read(n)
            except Exception:  # noqa: BLE001 - unplugged: stop reading, health() reports it
                self._stop.wait(0.1)
                continue
            if data:
                self.ingest(data, [(self.clock.now(), len(data))])

    def poll(self) -> None:
        """Poll mode: pump the source, read what it made available, parse it."""
        if self._pump is None:
            return
        with self._lock:
            while True:  # the pump hands over at most a port buffer's worth each time
                arrivals = self._pump()
                n = sum(k for _, k in arrivals)
                if not n:
                    return
                data = self._port.read(n)
                if len(data) < n:   # keep the records consistent with what was read
                    arrivals = [(arrivals[-1][0], len(data))] if data else []
                self._ingest(data, arrivals)

    def ingest(self, data: bytes, arrivals: list[Arrival]) -> None:
        """Parse bytes whose arrival records are given (thread-safe)."""
        with self._lock:
            self._ingest(data, arrivals)

    def _arrival_of(self, end: int) -> float:
        """Clock time at which the byte just before stream offset `end` arrived (records hold
        (offset just past their last byte, that byte's arrival); bytes of one record are assumed
        back to back at the baud rate)."""
        arr = self._arrivals
        while len(arr) > 1 and arr[0][0] < end:
            arr.popleft()  # entirely before this frame's last byte: no later frame needs it
        if not arr:
            return self.clock.now()
        rec_end, t_rec = arr[0]
        return t_rec - max(rec_end - end, 0) * self.byte_time_s

    def _ingest(self, data: bytes, arrivals: list[Arrival]) -> None:
        for t_rec, n in arrivals:
            self._offset_in += n
            self._arrivals.append((self._offset_in, t_rec))
        for fr in self.parser.feed(data):
            t_arr = self._arrival_of(fr.end)
            t_start = t_arr - self.frame_time_s
            if fr.kind == T_TIME:
                try:
                    chip = decode_time(fr.payload)
                except ValueError:
                    self.bad_time_frames += 1
                    self._pending_chip = None
                    continue
                cand = t_start - chip
                if self._chip_offset is None:
                    self._chip_offset = cand
                else:
                    grown = self._chip_offset + self.OFFSET_CREEP * max(0.0, t_arr - self._chip_offset_t)
                    if cand > grown + self.CHIP_JUMP_S:
                        grown = cand  # the chip clock was set back (no delivery is that late): re-anchor
                    self._chip_offset = min(cand, grown)
                self._chip_offset_t = t_arr
                self._pending_chip = chip
            elif fr.kind == T_ACC:
                ax, ay, az, temp = decode_acceleration(fr.payload)
                if self._pending_chip is not None and self._chip_offset is not None:
                    t = self._pending_chip + self._chip_offset
                elif self._chip_offset is not None and t_arr - self._chip_offset_t < self.TIME_FRAME_GAP_S:
                    # the sensor sends time frames but this cycle's was lost: an arrival stamp
                    # (late by the adapter's latency) could land after the next samples' instants
                    self._pending_chip = None
                    self.untimed_dropped += 1
                    continue
                else:
                    t = t_start
                self._pending_chip = None
                self.temperature_c = temp
                if self._last_sample_t is not None and t <= self._last_sample_t:
                    self.untimed_dropped += 1  # never hand out a sample out of order
                    continue
                if len(self._samples) == self._samples.maxlen:
                    self.overflowed += 1
                self._samples.append(AccelSample(t, ax, ay, az))
                self._recent.append(t)
                self._last_sample_t = t
            elif fr.kind == T_ANGLE:
                self.angles = decode_angle(fr.payload)
        # forget arrival records of bytes the parser has decided
        while self._arrivals and self._arrivals[0][0] <= self.parser.consumed:
            self._arrivals.popleft()

    # -------------------------------------------------------------- interface
    def read(self) -> list[AccelSample]:
        self.poll()
        with self._lock:
            out = list(self._samples)
            self._samples.clear()
        return out

    def health(self) -> SensorHealth:
        self.poll()
        now = self.clock.now()
        with self._lock:
            while self._recent and self._recent[0] < now - self.rate_window_s:
                self._recent.popleft()
            rate = (len(self._recent) - 1) / (self._recent[-1] - self._recent[0]) \
                if len(self._recent) > 2 and self._recent[-1] > self._recent[0] else 0.0
            last = self._last_sample_t
            errors, dropped = self.parser.checksum_errors, self.parser.dropped_bytes
        ok = last is not None and now - last <= self.timeout_s
        if not ok:
            rate = 0.0
        if last is None:
            msg = "no acceleration frame received yet (check cable, port and baud)"
        elif not ok:
            msg = f"no acceleration frame for {now - last:.2f} s (unplugged or wrong baud?)"
        else:
            msg = f"{rate:.0f} Hz"
        return SensorHealth(ok=ok, rate_hz=rate, last_t=last, errors=errors, dropped=dropped, message=msg)

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=1.0)
        if self._close_port:
            try:
                self._port.close()
            except Exception:  # noqa: BLE001
                pass
