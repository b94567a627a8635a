"""HWT905 protocol: exact values on hand-made frames, resynchronisation, config commands, and the
driver's timestamping, all checked against numbers worked out by hand from the WIT protocol."""

from __future__ import annotations

from datetime import datetime

import numpy as np
import pytest
import serial
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from drivers import hwt905 as hw
from drivers import hwt905_protocol as wit
from drivers.clock import ManualClock

G = 9.80665

# Hand-made frames (checksums summed by hand: low byte of the sum of the first 10 bytes)
# acc: ax = +2048 (1 g), ay = -2048 (-1 g), az = +2048, T = 2500 (25.00 degC); sum 0x27B
ACC = bytes.fromhex("55 51 00 08 00 F8 00 08 C4 09 7B")
# angle: roll = 0x4000 (90 deg), pitch = 0xC000 (-90 deg), yaw = 0x2000 (45 deg); sum 0x1C8
ANGLE = bytes.fromhex("55 53 00 40 00 C0 00 20 00 00 C8")
# time: 2026-12-13 22:55:42.123 (YY=0x1A MM=0x0C DD=0x0D hh=0x16 mm=0x37 ss=0x2A ms=0x007B); sum 0x1CA
TIME = bytes.fromhex("55 50 1A 0C 0D 16 37 2A 7B 00 CA")


def test_hand_made_acceleration_frame():
    frames = wit.HWT905Parser().feed(ACC)
    assert len(frames) == 1 and frames[0].kind == 0x51
    ax, ay, az, temp = wit.decode_acceleration(frames[0].payload)
    assert ax == pytest.approx(G) and ay == pytest.approx(-G) and az == pytest.approx(G)
    assert temp == pytest.approx(25.0)


def test_hand_made_angle_and_time_frames():
    p = wit.HWT905Parser()
    frames = p.feed(ANGLE + TIME)
    assert [f.kind for f in frames] == [0x53, 0x50]
    assert wit.decode_angle(frames[0].payload) == pytest.approx((90.0, -90.0, 45.0))
    expected = (datetime(2026, 12, 13, 22, 55, 42) - datetime(2000, 1, 1)).total_seconds() + 0.123
    assert wit.decode_time(frames[1].payload) == pytest.approx(expected, abs=1e-9)


def test_full_scale_and_negative_extremes():
    # raw -32768 = -16 g exactly; raw 32767 = 16 g * 32767/32768
    f = wit.encode_frame(0x51, bytes.fromhex("00 80 FF 7F 00 00 00 00"))
    ax, ay, az, _ = wit.decode_acceleration(f[2:10])
    assert ax == pytest.approx(-16 * G)
    assert ay == pytest.approx(16 * G * 32767 / 32768)
    assert az == 0.0


def test_encoder_reproduces_the_hand_made_frames():
    assert wit.encode_acceleration(G, -G, G, 25.0) == ACC
    assert wit.encode_angle(90.0, -90.0, 45.0) == ANGLE
    chip = (datetime(2026, 12, 13, 22, 55, 42) - datetime(2000, 1, 1)).total_seconds() + 0.123
    assert wit.encode_time(chip) == TIME


def test_bad_checksum_is_never_accepted():
    bad = ACC[:10] + bytes(((ACC[10] + 1) & 0xFF,))
    p = wit.HWT905Parser()
    assert p.feed(bad) == []
    assert p.checksum_errors == 1 and p.dropped_bytes == 11
    # and the next good frame right after it is still found
    assert [f.kind for f in p.feed(ANGLE)] == [0x53]


def test_resync_after_garbage_with_false_headers():
    p = wit.HWT905Parser()
    garbage = bytes.fromhex("00 55 00 FF 55 13 AA")  # two 0x55 followed by non-type bytes
    frames = p.feed(garbage + ACC[:4])
    assert frames == []
    frames = p.feed(ACC[4:] + ANGLE)
    assert [f.kind for f in frames] == [0x51, 0x53]
    assert p.dropped_bytes == len(garbage) and p.checksum_errors == 0


def test_truncated_frame_waits_and_is_never_emitted_early():
    p = wit.HWT905Parser()
    for i in range(10):
        assert p.feed(ACC[i:i + 1]) == []
    assert len(p.feed(ACC[10:])) == 1


# ----------------------------------------------------------------------- hypothesis property
_NO_HEADER = st.integers(0, 255).filter(lambda b: b != 0x55)
_valid = st.tuples(st.sampled_from([0x50, 0x51, 0x52, 0x53, 0x54]),
                   st.binary(min_size=8, max_size=8)).map(lambda kp: ("ok", wit.encode_frame(*kp)))
_garbage = st.lists(_NO_HEADER, min_size=1, max_size=30).map(lambda b: ("garbage", bytes(b)))


def _corrupt(args):
    kind, payload, delta = args
    good = wit.encode_frame(kind, bytes(payload))
    bad_sum = (good[10] + delta) & 0xFF
    return ("corrupt", good[:10] + bytes((bad_sum,)))


_corrupted = st.tuples(st.sampled_from([0x50, 0x51, 0x53]), st.lists(_NO_HEADER, min_size=8, max_size=8),
                       st.integers(1, 255)).filter(
    lambda a: (wit.encode_frame(a[0], bytes(a[1]))[10] + a[2]) & 0xFF != 0x55).map(_corrupt)


@settings(max_examples=150, deadline=None)
@given(items=st.lists(st.one_of(_valid, _garbage, _corrupted), min_size=1, max_size=40),
       cuts=st.lists(st.integers(1, 23), min_size=1, max_size=50))
def test_every_valid_frame_recovered_none_invalid_accepted(items, cuts):
    stream = b"".join(b for _, b in items)
    p = wit.HWT905Parser()
    got = []
    i, c = 0, 0
    while i < len(stream):
        n = cuts[c % len(cuts)]
        got += p.feed(stream[i:i + n])
        i += n
        c += 1
    valid = [b for kind, b in items if kind == "ok"]
    assert [bytes((0x55, f.kind)) + f.payload for f in got] == [b[:10] for b in valid]
    assert p.checksum_errors == sum(1 for k, _ in items if k == "corrupt")
    # a frame that is last in the stream is complete, so everything is decided
    assert p.dropped_bytes == len(stream) - 11 * len(valid)
    assert p.frames == len(valid)


_any_byte = st.one_of(st.integers(0, 255), st.sampled_from([0x55, 0x50, 0x51, 0x53]))
_noise = st.lists(_any_byte, min_size=1, max_size=30).map(lambda b: ("garbage", bytes(b)))
# a frame cut short (the cable pulled mid-frame): a real header and type, then fewer than 9 bytes
_truncated = st.tuples(st.sampled_from([0x50, 0x51, 0x53]), st.binary(min_size=0, max_size=8)).map(
    lambda kp: ("garbage", bytes((0x55, kp[0])) + kp[1]))


@settings(max_examples=200, deadline=None)
@given(items=st.lists(st.one_of(_valid, _noise, _truncated), min_size=1, max_size=30),
       last=_valid, cuts=st.lists(st.integers(1, 23), min_size=1, max_size=50))
def test_false_headers_in_garbage_never_cost_a_valid_frame(items, last, cuts):
    """Garbage full of 0x55 and frame-type bytes (false headers, frames cut short) in front of valid
    frames: every valid frame still comes out, nothing else does, and each false header is counted.
    (A false header whose 11 bytes happen to sum right is a valid frame by the protocol's only test;
    such streams are excluded, 1 in 256 per false header.)"""
    items = items + [last]
    stream = b"".join(b for _, b in items)
    valid_spans, pos = [], 0
    for kind, b in items:
        if kind == "ok":
            valid_spans.append((pos, pos + 11))
        pos += len(b)
    inside = np.zeros(len(stream), bool)
    for a, b in valid_spans:
        inside[a:b] = True
    false_headers = [i for i in range(len(stream) - 1) if not inside[i] and stream[i] == 0x55
                     and stream[i + 1] in wit.KNOWN_TYPES]
    # windows of false headers reach at most into the last (valid) frame: all complete
    assume(all(wit.checksum(stream[i:i + 10]) != stream[i + 10] for i in false_headers))
    p = wit.HWT905Parser()
    got, i, c = [], 0, 0
    while i < len(stream):
        n = cuts[c % len(cuts)]
        got += p.feed(stream[i:i + n])
        i += n
        c += 1
    assert [bytes((0x55, f.kind)) + f.payload for f in got] == [b[:10] for k, b in items if k == "ok"]
    assert [f.end for f in got] == [b for _, b in valid_spans]
    assert p.checksum_errors == len(false_headers)
    assert p.dropped_bytes == len(stream) - 11 * len(valid_spans)


# ------------------------------------------------------------------------ config commands
def test_configuration_commands_bytes():
    cmds = wit.configuration_commands(200.0, 115200, ("time", "acc", "angle"))
    assert cmds == [bytes.fromhex("FF AA 69 88 B5"),   # unlock
                    bytes.fromhex("FF AA 02 0B 00"),   # RSW: TIME|ACC|ANGLE = bits 0,1,3
                    bytes.fromhex("FF AA 03 0B 00"),   # RRATE 200 Hz
                    bytes.fromhex("FF AA 04 06 00"),   # BAUD 115200
                    bytes.fromhex("FF AA 00 00 00")]   # save
    assert wit.rate_code(10) == 0x06 and wit.baud_code(9600) == 0x02


def test_rate_codes_follow_the_wit_register_table():
    # WIT standard protocol, RRATE (0x03): 01 = 0.2 Hz, 02 = 0.5, 03 = 1, 04 = 2, 05 = 5, 06 = 10,
    # 07 = 20, 08 = 50, 09 = 100, 0B = 200 Hz (0A = 125 Hz on the WT931 only, 0C once, 0D off)
    table = {0.2: 0x01, 0.5: 0x02, 1: 0x03, 2: 0x04, 5: 0x05, 10: 0x06, 20: 0x07, 50: 0x08,
             100: 0x09, 200: 0x0B}
    assert {hz: wit.rate_code(hz) for hz in table} == table
    for unsupported in (0.1, 125):
        with pytest.raises(ValueError, match="must be one of 0.2, 0.5"):
            wit.rate_code(unsupported)
    # the baud register: 01 = 4800 ... 06 = 115200 ... 09 = 921600
    assert [wit.baud_code(b) for b in (4800, 9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600)] \
        == list(range(1, 10))


def test_bad_rate_and_baud_are_refused_with_the_allowed_values():
    with pytest.raises(ValueError, match="200"):
        wit.rate_code(150)
    with pytest.raises(ValueError, match="115200"):
        wit.baud_code(12345)


def test_configure_writes_the_commands_to_the_port_and_switches_baud():
    port = serial.serial_for_url("loop://", baudrate=9600, timeout=0)
    sent = hw.configure(port, 200.0, 115200, delay_s=0)
    written = port.read(4096)
    # the save is preceded by a fresh unlock at the new baud
    assert written == b"".join(sent[:-1]) + wit.UNLOCK + wit.SAVE
    assert port.baudrate == 115200


# ---------------------------------------------------------------------- driver timestamps
def test_arrival_timestamps_subtract_the_frame_transmission_time():
    clock = ManualClock()
    port = serial.serial_for_url("loop://", timeout=0)
    acc = hw.HWT905Accelerometer(port, clock, baud=9600, reader_thread=False)
    # two frames arriving back to back in one chunk whose last byte arrived at t = 1.0
    acc.ingest(ACC + ACC, [(1.0, 22)])
    s = acc.read()
    frame_t = 11 * 10 / 9600
    assert [x.t for x in s] == pytest.approx([1.0 - 2 * frame_t, 1.0 - frame_t])
    assert s[0].ax == pytest.approx(G)
    acc.close()


def test_chip_time_frames_give_the_sampling_instant():
    clock = ManualClock()
    port = serial.serial_for_url("loop://", timeout=0)
    acc = hw.HWT905Accelerometer(port, clock, baud=115200, reader_thread=False)
    ft = 110 / 115200
    offset = 5.0  # rig time = chip time + 5 s
    for k, lat in enumerate([0.004, 0.0, 0.002]):  # extra delivery latency of each cycle
        chip = 1000.0 + 0.01 * k
        t_sample = chip + offset
        acc.ingest(wit.encode_time(chip), [(t_sample + ft + lat, 11)])
        acc.ingest(wit.encode_acceleration(0, 0, G), [(t_sample + 2 * ft + lat, 11)])
    ts = [x.t for x in acc.read()]
    # after the zero-latency cycle the offset is exact; the first sample carries the 4 ms latency
    assert ts[1:] == pytest.approx([1005.01, 1005.02], abs=5e-6)  # + 100 ppm allowed creep
    assert ts[0] == pytest.approx(1005.004, abs=1e-6)


def test_a_cycle_whose_time_frame_is_lost_never_puts_a_sample_out_of_order():
    """USB-serial adapters hand bytes over late (an FTDI's latency timer: up to 16 ms). With the
    chip's time frames the samples are stamped at their true instants anyway; when one cycle's time
    frame is corrupted, its acceleration sample must not fall back to an arrival stamp 16 ms late,
    which lands after the next samples' true instants (a 200 Hz stream out of order breaks every
    consumer that needs increasing times)."""
    clock = ManualClock()
    port = serial.serial_for_url("loop://", timeout=0)
    acc = hw.HWT905Accelerometer(port, clock, baud=115200, reader_thread=False)
    ft = 110 / 115200
    offset, lat, period = 5.0, 0.016, 0.005
    truth = []
    for k in range(40):
        chip = 1000.0 + period * k
        t_sample = chip + offset
        tf = wit.encode_time(chip)
        if k == 20:  # this cycle's time frame arrives with a bad checksum
            tf = tf[:10] + bytes(((tf[10] + 1) & 0xFF,))
        acc.ingest(tf, [(t_sample + ft + lat * (k != 0), 11)])
        acc.ingest(wit.encode_acceleration(0, 0, G), [(t_sample + 2 * ft + lat * (k != 0), 11)])
        truth.append(t_sample)
    got = acc.read()
    ts = np.array([x.t for x in got])
    assert np.all(np.diff(ts) > 0)
    assert len(ts) >= 39
    # every sample that is delivered carries its true instant (to the offset creep allowed)
    assert all(np.min(np.abs(np.array(truth) - t)) < 1e-4 for t in ts)


def test_chip_clock_set_back_re_anchors_instead_of_losing_every_sample():
    """Someone sets the sensor's RTC back an hour mid-stream: the samples keep coming, in order, at
    their true instants (the offset re-anchors), rather than all landing an hour in the past."""
    clock = ManualClock()
    port = serial.serial_for_url("loop://", timeout=0)
    acc = hw.HWT905Accelerometer(port, clock, baud=115200, reader_thread=False)
    ft = 110 / 115200
    truth = []
    for k in range(40):
        t_sample = 5000.0 + 0.005 * k
        chip = t_sample - 5.0 - (3600.0 if k >= 20 else 0.0)
        acc.ingest(wit.encode_time(chip), [(t_sample + ft, 11)])
        acc.ingest(wit.encode_acceleration(0, 0, G), [(t_sample + 2 * ft, 11)])
        truth.append(t_sample)
    ts = np.array([x.t for x in acc.read()])
    assert len(ts) == 40 and np.all(np.diff(ts) > 0)
    assert np.max(np.abs(ts - np.array(truth))) < 1e-4


def test_health_counts_errors_and_loses_ok_after_timeout():
    clock = ManualClock()
    port = serial.serial_for_url("loop://", timeout=0)
    acc = hw.HWT905Accelerometer(port, clock, baud=115200, timeout_s=0.5, reader_thread=False)
    h = acc.health()
    assert not h.ok and "no acceleration" in h.message
    clock.t = 1.0
    bad = ACC[:10] + b"\x00"
    acc.ingest(bad + b"\x01\x02" + ACC, [(1.0, 24)])
    h = acc.health()
    assert h.ok and h.errors == 1 and h.dropped == 13
    clock.t = 1.6
    assert not acc.health().ok


def test_reader_thread_reads_a_real_pyserial_port():
    import time as _time

    from drivers.clock import MonotonicClock  # the real rig clock (drivers engineer)

    port = serial.serial_for_url("loop://", timeout=0.01)
    acc = hw.HWT905Accelerometer(port, MonotonicClock(), baud=115200)
    port.write(ACC * 5)
    deadline = _time.monotonic() + 2.0
    got = []
    while len(got) < 5 and _time.monotonic() < deadline:
        got += acc.read()
        _time.sleep(0.01)
    acc.close()
    assert len(got) == 5 and all(s.az == pytest.approx(G) for s in got)
