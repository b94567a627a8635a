"""The WitMotion WIT standard protocol as the HWT905-TTL speaks it: frame encoding, decoding, an
incremental parser and the configuration commands (pure bytes, no port).

Frames are 11 bytes: 0x55, a type byte, 8 data bytes (int16 little endian fields) and a checksum,
the low byte of the sum of the first 10 bytes. Types used here:
  0x50 time   YY MM DD hh mm ss msL msH (chip clock, year 20YY, 1 ms resolution)
  0x51 acc    Ax Ay Az T: a = raw / 32768 * 16 g, temperature = T / 100 degC
  0x52 gyro   Wx Wy Wz V: w = raw / 32768 * 2000 deg/s
  0x53 angle  Roll Pitch Yaw V: angle = raw / 32768 * 180 deg, V = version
  0x54 mag    Hx Hy Hz T
Configuration: unlock FF AA 69 88 B5 (valid 10 s), write register FF AA reg lo hi, save
FF AA 00 00 00. Registers: RSW 0x02 (output content bits), RRATE 0x03, BAUD 0x04.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import Iterable

from drivers.units import G

FRAME_LEN = 11
HEADER = 0x55
T_TIME, T_ACC, T_GYRO, T_ANGLE, T_MAG = 0x50, 0x51, 0x52, 0x53, 0x54
KNOWN_TYPES = frozenset(range(0x50, 0x5B))  # time .. GPS accuracy
ACC_FULL_SCALE_G = 16.0
ANGLE_FULL_SCALE_DEG = 180.0
BITS_PER_BYTE = 10  # 8N1: start + 8 data + stop
CHIP_EPOCH = datetime(2000, 1, 1)

# RSW (0x02) output content bits
RSW_BITS = {"time": 0x001, "acc": 0x002, "gyro": 0x004, "angle": 0x008, "mag": 0x010,
            "port": 0x020, "press": 0x040, "gps": 0x080, "velocity": 0x100, "quater": 0x200,
            "gsa": 0x400}
# RRATE (0x03) codes, Hz -> code (WIT standard protocol; 0x0A = 125 Hz exists only on the WT931,
# 0x0C = single output, 0x0D = no output)
RATE_CODES = {0.2: 0x01, 0.5: 0x02, 1.0: 0x03, 2.0: 0x04, 5.0: 0x05, 10.0: 0x06, 20.0: 0x07,
              50.0: 0x08, 100.0: 0x09, 200.0: 0x0B}
# BAUD (0x04) codes
BAUD_CODES = {4800: 0x01, 9600: 0x02, 19200: 0x03, 38400: 0x04, 57600: 0x05, 115200: 0x06,
              230400: 0x07, 460800: 0x08, 921600: 0x09}
REG_RSW, REG_RRATE, REG_BAUD = 0x02, 0x03, 0x04
UNLOCK = bytes((0xFF, 0xAA, 0x69, 0x88, 0xB5))
SAVE = bytes((0xFF, 0xAA, 0x00, 0x00, 0x00))


# ------------------------------------------------------------------------------------- encoding
def checksum(first10: bytes) -> int:
    """Low byte of the sum of a frame's first 10 bytes."""
    return sum(first10) & 0xFF


def _i16(v: float) -> int:
    return max(-32768, min(32767, int(round(v))))


def encode_frame(kind: int, payload: bytes) -> bytes:
    """An 11-byte frame of the given type around 8 payload bytes."""
    if len(payload) != 8:
        raise ValueError(f"HWT905 payload must be 8 bytes, got {len(payload)}")
    if not 0 <= kind <= 0xFF:
        raise ValueError(f"frame type {kind!r} must be a byte")
    head = bytes((HEADER, kind)) + bytes(payload)
    return head + bytes((checksum(head),))


def _pack(*values: int) -> bytes:
    return b"".join(int(v & 0xFFFF).to_bytes(2, "little") for v in values)


def encode_acceleration(ax: float, ay: float, az: float, temperature_c: float = 25.0) -> bytes:
    """0x51 frame from m/s^2 (clipped to +/-16 g) and degC."""
    k = 32768.0 / (ACC_FULL_SCALE_G * G)
    return encode_frame(T_ACC, _pack(_i16(ax * k), _i16(ay * k), _i16(az * k), _i16(temperature_c * 100)))





def encode_angle(roll: float, pitch: float, yaw: float, version: int = 0) -> bytes:
    """0x53 frame from degrees."""
    k = 32768.0 / ANGLE_FULL_SCALE_DEG
    return encode_frame(T_ANGLE, _pack(_i16(roll * k), _i16(pitch * k), _i16(yaw * k), version))





def encode_time(chip_s: float) -> bytes:
    """0x50 frame for a chip time given in seconds since 2000-01-01 00:00:00 (1 ms resolution)."""
    ms_total = int(chip_s * 1000.0 + 1e-6)
    d = CHIP_EPOCH + timedelta(milliseconds=ms_total)
    if not 2000 <= d.year <= 2255:
        raise ValueError(f"chip time {chip_s} s is outside years 2000-2255")
    ms = d.microsecond // 1000
    return encode_frame(T_TIME, bytes((d.year - 2000, d.month, d.day, d.hour, d.minute, d.second,
                                       ms & 0xFF, ms >> 8)))


# ------------------------------------------------------------------------------------- decoding
def _s16(b: bytes, i: int) -> int:
    return int.from_bytes(b[i:i + 2], "little", signed=True)


@dataclass(frozen=True)
class RawFrame:
    """One frame that passed its checksum. `end` = stream offset just past its last byte."""

    kind: int
    payload: bytes
    end: int


def decode_acceleration(payload: bytes) -> tuple[float, float, float, float]:
    """(ax, ay, az) in m/s^2 and temperature in degC."""
    k = ACC_FULL_SCALE_G * G / 32768.0
    return (_s16(payload, 0) * k, _s16(payload, 2) * k, _s16(payload, 4) * k, _s16(payload, 6) / 100.0)


def decode_angle(payload: bytes) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in degrees."""
    k = ANGLE_FULL_SCALE_DEG / 32768.0
    return (_s16(payload, 0) * k, _s16(payload, 2) * k, _s16(payload, 4) * k)





def decode_time(payload: bytes) -> float:
    """Chip time in seconds since 2000-01-01 00:00:00. ValueError if the date is impossible."""
    yy, mo, dd, hh, mi, ss, lo, hi = payload
    ms = lo | (hi << 8)
    if ms > 999:
        raise ValueError(f"time frame millisecond field {ms} > 999")
    d = datetime(2000 + yy, mo, dd, hh, mi, ss)
    return (d - CHIP_EPOCH).total_seconds() + ms / 1000.0


class HWT905Parser:
    """Incremental frame parser: feed() any byte chunks, get back the frames that passed their
    checksum. Resynchronises on the next 0x55 after garbage; a bad checksum is never accepted.

    Counters: frames, checksum_errors (known type, bad sum), dropped_bytes (bytes that belong to
    no accepted frame), bytes_in."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self._base = 0          # stream offset of _buf[0]
        self.frames = 0
        self.checksum_errors = 0
        self.dropped_bytes = 0
        self.bytes_in = 0

    @property
    def consumed(self) -> int:
        """Stream offset up to which bytes are decided (accepted or dropped)."""
        return self._base

    def feed(self, data: bytes) -> list[RawFrame]:
        self._buf += data
        self.bytes_in += len(data)
        buf = self._buf
        out: list[RawFrame] = []
        i = 0
        n = len(buf)
        while True:
            j = buf.find(HEADER, i)
            if j < 0:
                self.dropped_bytes += n - i
                i = n
                break
            self.dropped_bytes += j - i
            i = j
            if n - i < 2:
                break
            if buf[i + 1] not in KNOWN_TYPES:
                self.dropped_bytes += 1
                i += 1
                continue
            if n - i < FRAME_LEN:
                break
            if (sum(buf[i:i + 10]) & 0xFF) == buf[i + 10]:
                out.append(RawFrame(buf[i + 1], bytes(buf[i + 2:i + 10]), self._base + i + FRAME_LEN))
                self.frames += 1
                i += FRAME_LEN
            else:
                self.checksum_errors += 1
                self.dropped_bytes += 1
                i += 1
        del buf[:i]
        self._base += i
        return out


# ------------------------------------------------------------------------------ configuration
def write_register(reg: int, value: int) -> bytes:
    """FF AA reg lo hi."""
    if not 0 <= reg <= 0xFF or not 0 <= value <= 0xFFFF:
        raise ValueError(f"register {reg!r} / value {value!r} out of range")
    return bytes((0xFF, 0xAA, reg, value & 0xFF, value >> 8))


def rate_code(rate_hz: float) -> int:
    for hz, code in RATE_CODES.items():
        if abs(hz - rate_hz) < 1e-9:
            return code
    raise ValueError(f"HWT905 output rate {rate_hz!r} Hz: must be one of "
                     f"{', '.join(f'{h:g}' for h in RATE_CODES)}")


def baud_code(baud: int) -> int:
    try:
        return BAUD_CODES[int(baud)]
    except (KeyError, ValueError):
        raise ValueError(f"HWT905 baud {baud!r}: must be one of {', '.join(map(str, BAUD_CODES))}") from None


def content_bits(frames: Iterable[str]) -> int:
    bits = 0
    for f in frames:
        if f not in RSW_BITS:
            raise ValueError(f"HWT905 output content {f!r}: must be among {', '.join(RSW_BITS)}")
        bits |= RSW_BITS[f]
    return bits


def configuration_commands(rate_hz: float, baud: int,
                           content: Iterable[str] = ("time", "acc", "angle")) -> list[bytes]:
    """The byte commands that set output content, rate and baud and save them."""
    return [UNLOCK, write_register(REG_RSW, content_bits(content)),
            write_register(REG_RRATE, rate_code(rate_hz)), write_register(REG_BAUD, baud_code(baud)),
            SAVE]
