"""The real-rig wiring: rig-pi.toml, build_pi_rig's error reporting, and the accelerometer path
(pyserial loop:// port + the real HWT905 parser)."""

from __future__ import annotations

import errno
import time

import numpy as np
import pytest
import serial

from drivers import hwt905_protocol
from drivers.base import DriverError
from drivers.clock import MonotonicClock
from drivers.pi import build_pi_rig, open_accelerometer, open_serial, serial_fix
from drivers.rig import Rig, build_rig
from drivers.rigconfig import PROFILES_DIR, load_rig

PI_TOML = PROFILES_DIR / "rig-pi.toml"


def test_rig_pi_toml_has_the_original_build():
    cfg = load_rig(PI_TOML)
    assert cfg.kind == "pi"
    assert (cfg.stepper.backend, cfg.stepper.step_pin, cfg.stepper.dir_pin) == ("pigpio", 18, 20)
    assert (cfg.inputs.left_limit_pin, cfg.inputs.right_limit_pin) == (27, 17)
    assert (cfg.accelerometer.port, cfg.accelerometer.baud) == ("/dev/ttyUSB0", 115200)
    assert cfg.camera.source == "0"
    assert cfg.stepper.lookahead_s == 0.3


class _Closable:
    def __init__(self):
        self.closed = False

    def close(self):
        self.closed = True

    def stop(self):
        pass


def test_every_missing_device_reported_at_once_and_opened_ones_closed():
    cfg = load_rig(PI_TOML)
    good = _Closable()

    def missing(what, fix):
        def opener(cfg, clock):
            raise DriverError(f"{what}: missing (fix: {fix})")
        return opener

    with pytest.raises(DriverError) as ei:
        build_pi_rig(cfg, openers={"steps": missing("pigpio step output", "sudo systemctl start pigpiod"),
                                   "inputs": lambda c, k: good,
                                   "accel": missing("accelerometer", "dialout"),
                                   "camera": missing("camera", "plug it in")})
    msg = str(ei.value)
    assert "pigpiod" in msg and "dialout" in msg and "plug it in" in msg
    assert good.closed


def test_pi_rig_bundle_from_openers():
    cfg = load_rig(PI_TOML)
    devs = {k: _Closable() for k in ("steps", "inputs")}
    rig = build_pi_rig(cfg, openers={"steps": lambda c, k: devs["steps"], "inputs": lambda c, k: devs["inputs"],
                                     "accel": lambda c, k: None, "camera": lambda c, k: None})
    assert isinstance(rig, Rig) and not rig.simulated and isinstance(rig.clock, MonotonicClock)
    rig.close()
    assert devs["steps"].closed and devs["inputs"].closed


def test_on_this_machine_build_rig_fails_cleanly_naming_each_device():
    # no pigpio, no gpiozero, no /dev/ttyUSB0 (unless this is a Pi): one clear DriverError
    cfg = load_rig(PI_TOML)
    try:
        rig = build_rig(cfg)
    except DriverError as exc:
        msg = str(exc)
        assert "rig-pi.toml" in msg
        assert any(w in msg for w in ("pigpio", "pigpiod"))
        assert "accelerometer" in msg or "camera" in msg or "GPIO" in msg
    else:  # pragma: no cover - running on the real table
        rig.close()


def test_serial_failures_name_the_fix():
    assert "dialout" in serial_fix("/dev/ttyUSB0", PermissionError(errno.EACCES, "Permission denied"))
    assert "plug in" in serial_fix("/dev/ttyUSB0", FileNotFoundError(errno.ENOENT, "No such file"))
    e = serial.SerialException(errno.ENOENT, "could not open port /dev/ttyUSB9: [Errno 2] No such file or directory")
    with pytest.raises(DriverError, match="ttyUSB9"):
        open_serial("/dev/ttyUSB9-shakebot-missing", 115200)
    assert "ttyUSB9" in serial_fix("/dev/ttyUSB9", e)


class _LoopSerial:
    """serial module stand-in: Serial(port, baud) opens a pyserial loop:// port instead."""

    opened: list = []

    @classmethod
    def Serial(cls, port, baud, timeout=None):  # noqa: N802 - mirrors pyserial
        p = serial.serial_for_url("loop://", baudrate=baud, timeout=timeout)
        cls.opened.append((port, baud, p))
        return p


def test_accelerometer_opens_the_configured_port_and_parses_real_frames():
    cfg = load_rig(PI_TOML)
    clock = MonotonicClock()
    acc = open_accelerometer(cfg, clock, serial_module=_LoopSerial)
    port_name, baud, port = _LoopSerial.opened[-1]
    assert (port_name, baud) == ("/dev/ttyUSB0", 115200)
    g = hwt905_protocol.G
    for k in range(20):
        port.write(hwt905_protocol.encode_acceleration(0.0, 0.01 * k * g, g))
    deadline = time.monotonic() + 3.0
    samples = []
    while len(samples) < 20 and time.monotonic() < deadline:
        samples += acc.read()
        time.sleep(0.01)
    acc.close()
    assert not port.is_open  # the rig's accelerometer owns the port it opened: closing releases it
    assert len(samples) == 20
    ay = np.array([s.ay for s in samples])
    assert np.allclose(ay, 0.01 * np.arange(20) * g, atol=16 * g / 32768)
    assert np.allclose([s.az for s in samples], g, atol=16 * g / 32768)


def test_lgpio_chip_found_by_its_pinctrl_label():
    from drivers.pi import find_lgpio_chip

    class Lg:
        def __init__(self, labels):
            self.labels, self.closed = labels, []

        def gpiochip_open(self, n):
            if n not in self.labels:
                raise OSError("no such chip")
            return 100 + n

        def gpio_get_chip_info(self, h):
            return [0, 54, f"gpiochip{h - 100}", self.labels[h - 100]]

        def gpiochip_close(self, h):
            self.closed.append(h)

    assert find_lgpio_chip(Lg({0: "rp1-other", 4: "pinctrl-rp1"})) == 4   # older Pi 5 kernels
    lg = Lg({0: "pinctrl-rp1", 4: "x"})
    assert find_lgpio_chip(lg) == 0 and lg.closed == [100]                # newer kernels
