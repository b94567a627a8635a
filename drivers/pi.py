"""The real rig on a Raspberry Pi: build_pi_rig(cfg) wires pigpio/lgpio steps, gpiozero inputs,
the HWT905 accelerometer over pyserial and the OpenCV camera. Every missing device is reported
(all of them at once) as a DriverError naming the device and the fix."""

from __future__ import annotations

import errno
from typing import Any, Callable

from drivers.base import Accelerometer, Camera, Clock, DriverError, Inputs, StepOutput
from drivers.clock import MonotonicClock
from drivers.hwt905 import HWT905Accelerometer
from drivers.rigconfig import RigConfig
from drivers.rigtypes import Rig

LGPIO_CHIPS = (0, 4)  # Pi 5: the RP1 header GPIOs are gpiochip0 on new kernels, gpiochip4 on old


def open_steps(cfg: RigConfig, clock: Clock) -> StepOutput:
    st, mech = cfg.stepper, cfg.mechanics
    if st.backend == "lgpio":
        from drivers.lgpio_steps import LgpioStepOutput, import_lgpio

        lg = import_lgpio()
        return LgpioStepOutput(clock, lg, chip=find_lgpio_chip(lg), step_pin=st.step_pin, dir_pin=st.dir_pin,
                               pulse_width_s=st.pulse_width_s, dir_setup_s=mech.dir_setup_s,
                               lookahead_s=st.lookahead_s, invert_dir=st.invert_dir)
    from drivers.pigpio_steps import PigpioStepOutput

    return PigpioStepOutput(clock, None, enable_pin=st.enable_pin, step_pin=st.step_pin, dir_pin=st.dir_pin,
                            pulse_width_s=st.pulse_width_s, dir_setup_s=mech.dir_setup_s,
                            lookahead_s=st.lookahead_s, invert_dir=st.invert_dir)


def find_lgpio_chip(lg: Any) -> int:
    """The gpiochip carrying the 40-pin header GPIOs (label pinctrl-*), 0 if unsure."""
    for n in LGPIO_CHIPS:
        try:
            h = lg.gpiochip_open(n)
        except Exception:  # noqa: BLE001 - chip absent
            continue
        try:
            label = str(lg.gpio_get_chip_info(h)[3])
        except Exception:  # noqa: BLE001
            label = ""
        finally:
            try:
                lg.gpiochip_close(h)
            except Exception:  # noqa: BLE001
                pass
        if label.startswith("pinctrl"):
            return n
    return 0


def open_inputs(cfg: RigConfig, clock: Clock) -> Inputs:
    from drivers.gpio_inputs import GpioInputs

    return GpioInputs(clock, cfg.inputs)


def open_serial(port: str, baud: int, *, timeout_s: float = 0.05, serial_module: Any = None) -> Any:
    """serial.Serial(port, baud) with the usual failures turned into DriverErrors with the fix."""
    if serial_module is None:
        import serial as serial_module  # noqa: PLC0415 - pyserial
    try:
        return serial_module.Serial(port, baud, timeout=timeout_s)
    except Exception as exc:  # noqa: BLE001 - serial.SerialException wraps OSError
        raise DriverError(serial_fix(port, exc)) from exc


def serial_fix(port: str, exc: BaseException) -> str:
    """A one-line diagnosis of a failed serial open."""
    code = getattr(exc, "errno", None)
    text = str(exc)
    if code == errno.EACCES or "Permission denied" in text:
        return (f"accelerometer: permission denied on {port} (fix: sudo usermod -aG dialout $USER, "
                "then log out and back in)")
    if code == errno.ENOENT or "No such file" in text:
        return (f"accelerometer: {port} not found (fix: plug in the HWT905's USB-serial adapter and "
                "check accelerometer.port in the rig TOML; `ls /dev/ttyUSB*` lists adapters)")
    if code == errno.EBUSY or "busy" in text.lower():
        return f"accelerometer: {port} is busy (fix: close the other program using it, e.g. a serial console)"
    return f"accelerometer: cannot open {port} ({text})"


def open_accelerometer(cfg: RigConfig, clock: Clock, *, serial_module: Any = None) -> Accelerometer | None:
    acc = cfg.accelerometer
    if not acc.enabled:
        return None
    port = open_serial(acc.port, acc.baud, serial_module=serial_module)
    return HWT905Accelerometer(port, clock, baud=acc.baud, close_port=True)  # the rig owns the port


def open_camera(cfg: RigConfig, clock: Clock) -> Camera | None:
    cam = cfg.camera
    if not cam.enabled:
        return None
    from drivers.cv_camera import CvCamera

    return CvCamera(clock, cam.source, width=cam.width, height=cam.height, fps=cam.fps,
                    allow_stream=cam.allow_stream)


def build_pi_rig(cfg: RigConfig, *, clock: Clock | None = None,
                 openers: dict[str, Callable[[RigConfig, Clock], Any]] | None = None) -> Rig:
    """Open every device of a real rig. Raises one DriverError listing every device that failed."""
    if cfg.kind != "pi":
        raise DriverError(f"build_pi_rig: rig {cfg.name!r} is kind = {cfg.kind!r}, not \"pi\"")
    clock = clock or MonotonicClock()
    use: dict[str, Callable[[RigConfig, Clock], Any]] = {
        "steps": open_steps, "inputs": open_inputs, "accel": open_accelerometer, "camera": open_camera}
    use.update(openers or {})
    opened: dict[str, Any] = {}
    errors: list[str] = []
    for name in ("steps", "inputs", "accel", "camera"):
        try:
            opened[name] = use[name](cfg, clock)
        except DriverError as exc:
            errors.append(str(exc))
        except Exception as exc:  # noqa: BLE001 - anything else is still a device problem
            errors.append(f"{name}: {type(exc).__name__}: {exc}")
    if errors:
        for dev in opened.values():
            if dev is not None:
                try:
                    dev.close()
                except Exception:  # noqa: BLE001
                    pass
        raise DriverError(f"rig {cfg.name!r} ({cfg.source}): " + "; ".join(errors))
    return Rig(config=cfg, clock=clock, steps=opened["steps"], inputs=opened["inputs"],
               accel=opened["accel"], camera=opened["camera"])
