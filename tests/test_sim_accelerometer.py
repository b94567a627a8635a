"""The simulated HWT905 through loop:// and the real parser: the samples are the plant's true
acceleration seen through the hidden mounting misalignment and bias, within the hidden noise;
the baud rate limits the frame rate as the line's bandwidth dictates; faults behave."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_sim_plant import cycloid_steps, make_rig  # noqa: E402

G = 9.80665


def collect(rig, t_end, dt=0.02):
    out = []
    while rig.clock.now() < t_end - 1e-12:
        rig.clock.sleep(dt)
        out += rig.accel.read()
    return np.array([[s.t, s.ax, s.ay, s.az] for s in out])


def truth_rotation(world):
    roll, pitch, yaw = world.config.accel.misalignment_deg
    # sensor axes = bed axes turned by yaw about z, pitch about y, roll about x (intrinsic)
    return Rotation.from_euler("ZYX", [yaw, pitch, roll], degrees=True).as_matrix().T


def test_samples_are_the_true_acceleration_through_misalignment_bias_and_noise():
    rig = make_rig(accel=True)
    w = rig.sim
    s = rig.config.mechanics.step_m
    t, d = cycloid_steps(0.12, 0.6, s, 0.3)
    rig.steps.queue(t, d)
    a = collect(rig, 1.5)
    assert len(a) == pytest.approx(200 * 1.5, abs=3)
    tr = w.config.accel
    f_bed = np.zeros((len(a), 3))
    f_bed[:, 0] = w.plant.acceleration(a[:, 0])     # true bed acceleration at the stamped times
    f_bed[:, 2] = G
    expected = f_bed @ truth_rotation(w).T + np.array(tr.bias_mps2)
    resid = a[:, 1:] - expected
    lsb = 16 * G / 32768
    # timestamps are good to ~1 ms (chip time resolution); the jerk of this move is small
    assert np.abs(resid.mean(axis=0)).max() < 0.2 * tr.noise_mps2 + lsb
    assert resid.std(axis=0) == pytest.approx([tr.noise_mps2] * 3, rel=0.25)
    # the motion is really in there: x reaches the analytic peak 2 pi D / T^2 (times belt factor)
    peak = 2 * np.pi * 0.12 / 0.6 ** 2 * w.config.truth.belt_factor
    x_motion = a[:, 1] - expected[:, 0] + f_bed[:, 0] * truth_rotation(w)[0, 0]
    assert np.max(x_motion) == pytest.approx(peak, rel=0.1)
    h = rig.accel.health()
    assert h.ok and h.errors == 0 and h.dropped == 0 and h.rate_hz == pytest.approx(200, rel=0.02)


def test_timestamps_are_the_sampling_instants():
    rig = make_rig(accel=True)
    a = collect(rig, 2.0)
    dev = rig.sim.accelerometer_device
    k = np.round((a[:, 0] - dev.phase_s) / dev.period_s)
    true_t = dev.phase_s + k * dev.period_s
    # chip clock: hidden offset and 20 ppm drift, 1 ms resolution -> within about a millisecond
    assert np.max(np.abs(a[:, 0] - true_t)) < 1.2e-3
    assert len(np.unique(k)) == len(k)


def test_usb_adapter_bursts_keep_chip_timed_samples_exact():
    """A USB-serial adapter hands bytes over in bursts (the FTDI latency timer, 16 ms): with the
    chip's time frames the samples still carry their true instants, in order, at the full rate;
    without time frames the driver can only stamp arrivals, so they come late by up to a burst."""
    for frames, bound in ((["time", "acc", "angle"], 1.2e-3), (["acc"], 0.0165)):
        rig = make_rig(accel=True, sim={"accel_frames": frames},
                       truth={"accelerometer": {"usb_flush_s": 0.016}})
        a = collect(rig, 2.0)
        dev = rig.sim.accelerometer_device
        # every cycle from the first is sent (115200 baud) and read in order: sample i is cycle i
        true_t = dev.phase_s + np.arange(len(a)) * dev.period_s
        late = a[:, 0] - true_t
        assert np.all(np.diff(a[:, 0]) > 0), frames
        assert len(a) == pytest.approx(400, abs=6), frames
        # (the chip offset starts from one late burst and settles within a few bursts)
        settled = a[:, 0] > a[0, 0] + 0.2
        assert np.max(np.abs(late[settled])) < bound, (frames, np.abs(late[settled]).max())
        assert np.max(np.abs(late)) < 0.0165, frames
        if len(frames) == 1:
            assert late.max() > 0.005  # arrival stamps really are late: the bursts are modelled
        rig.close()


def test_angle_frames_report_the_mounting_tilt():
    rig = make_rig(accel=True)
    collect(rig, 0.2)
    roll, pitch, yaw = rig.sim.config.accel.misalignment_deg
    assert rig.accel.angles == pytest.approx((roll, pitch, yaw), abs=0.01)


@pytest.mark.parametrize("frames,n_frames", [(["time", "acc", "angle"], 3),
                                             (["acc", "gyro", "angle", "mag"], 4)])
def test_9600_baud_limits_the_rate(frames, n_frames):
    # the rig config asks 200 Hz but the line carries 9600 bits/s = 960 bytes/s
    rig2 = _with_baud(frames, 9600)
    a = collect(rig2, 3.0, dt=0.05)
    rate = (len(a) - 1) / (a[-1, 0] - a[0, 0])
    bandwidth_limit = 9600 / (10 * 11 * n_frames)    # complete cycles per second the line carries
    assert rate <= bandwidth_limit + 1e-6
    assert 20 <= rate <= 30
    assert rig2.accel.health().rate_hz == pytest.approx(rate, rel=0.05)


def _with_baud(frames, baud):
    import copy
    import tomllib

    from drivers.rigconfig import DEFAULT_RIG, parse_rig
    from drivers.sim.build import build_sim_rig

    with open(DEFAULT_RIG, "rb") as fh:
        data = copy.deepcopy(tomllib.load(fh))
    data["camera"]["enabled"] = False
    data["accelerometer"]["baud"] = baud
    data["sim"]["accel_frames"] = frames
    return build_sim_rig(parse_rig(data, "t.toml"), realtime=False)


def test_unplugged_accelerometer_loses_health():
    rig = make_rig(accel=True)
    assert len(collect(rig, 0.5)) > 90
    rig.sim.faults.unplug_accelerometer()
    assert len(collect(rig, 1.5)) <= 1   # at most a frame still on the wire
    h = rig.accel.health()
    assert not h.ok and "no acceleration frame" in h.message


def test_garbage_is_counted_and_never_becomes_samples():
    rig = make_rig(accel=True)
    collect(rig, 0.3)
    rig.sim.faults.accelerometer_garbage(True)
    got = collect(rig, 1.3)
    h = rig.accel.health()
    dev = rig.sim.accelerometer_device
    # a random 11 bytes pass as a frame only with 0x55, a known type and a matching checksum
    assert len(got) <= 1
    assert dev.garbage_bytes == pytest.approx(6600, abs=33)    # 200 cycles x 3 frames x 11 bytes
    assert h.dropped >= dev.garbage_bytes - 11 * len(got) - 10  # all of it dropped (tail pending)
    assert not h.ok and h.rate_hz == 0.0
    rig.sim.faults.accelerometer_garbage(False)
    assert len(collect(rig, 2.3)) == pytest.approx(200, abs=3)   # resynchronised


def test_fast_clock_is_deterministic_with_the_seed():
    def run(seed):
        rig = make_rig(accel=True, sim={"seed": seed})
        s = rig.config.mechanics.step_m
        t, d = cycloid_steps(0.05, 0.4, s, 0.1)
        rig.steps.queue(t, d)
        a = collect(rig, 0.8, dt=0.013)
        return a, rig.sim.true_position(np.linspace(0, 0.8, 50))

    a1, x1 = run(7)
    a2, x2 = run(7)
    a3, _ = run(8)
    assert np.array_equal(a1, a2) and np.array_equal(x1, x2)
    assert not np.array_equal(a1[:, 1:], a3[:, 1:])


def test_pyserial_stock_loop_port_carries_the_same_samples():
    """accel_port = "loop" uses serial.serial_for_url("loop://") itself: same bytes, same samples."""
    import serial

    a_fast = collect(make_rig(accel=True), 0.5)
    rig = make_rig(accel=True, sim={"accel_port": "loop"})
    assert type(rig.sim.accelerometer_device.port) is type(serial.serial_for_url("loop://"))
    a_stock = collect(rig, 0.5)
    assert np.array_equal(a_fast, a_stock) and len(a_stock) == pytest.approx(100, abs=2)


def test_configure_reaches_the_simulated_sensor():
    """hwt905.configure() on the sim's port: the sensor obeys unlock + RSW/RRATE/BAUD."""
    from drivers import hwt905, hwt905_protocol

    rig = make_rig(accel=True)
    dev = rig.sim.accelerometer_device
    collect(rig, 0.5)
    hwt905.configure(dev.port, rate_hz=50.0, baud=115200, content=("acc",), delay_s=0)
    assert dev.commands[-1] == hwt905_protocol.SAVE and dev.ignored_commands == 0
    assert dev.frames == ("acc",)
    a = collect(rig, 2.5)
    rate = (len(a) - 1) / (a[-1, 0] - a[0, 0])
    assert rate == pytest.approx(50.0, rel=0.01)
    # without the unlock, writes are ignored (the real sensor locks after 10 s)
    rig.clock.sleep(11.0)
    rig.accel.read()
    dev.port.write(hwt905_protocol.write_register(hwt905_protocol.REG_RRATE, hwt905_protocol.rate_code(10)))
    assert dev.ignored_commands == 1 and dev.rate_hz == 50.0


def test_host_at_the_wrong_baud_sees_garbage():
    rig = make_rig(accel=True)
    dev = rig.sim.accelerometer_device
    collect(rig, 0.3)
    dev.port.baudrate = 9600          # the sensor still talks 115200
    got = collect(rig, 1.3)
    assert len(got) <= 1 and rig.accel.health().dropped > 3000
