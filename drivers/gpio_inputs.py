"""Limit switches, e-stop and driver alarm on GPIO inputs with gpiozero (debounced edge callbacks).

Each configured input is a gpiozero DigitalInputDevice (pull-up and active-low when
`inputs.active_low`, the usual switch-to-ground wiring) with bounce_time = inputs.debounce_s.
Its when_activated / when_deactivated handlers call every registered callback with
(name, active, clock time). gpiozero is imported lazily; tests inject a device factory or a
gpiozero pin factory (MockFactory).
"""

from __future__ import annotations

import logging
import contextlib
import sys
import threading
from typing import Any, Callable

from drivers.base import INPUT_NAMES, Clock, DriverError, InputCallback, InputState, Inputs
from drivers.rigconfig import InputsConfig


def _gpiozero_device_factory() -> Callable[..., Any]:
    try:
        from gpiozero import DigitalInputDevice  # noqa: PLC0415 - Pi-only library, imported lazily
    except ImportError:
        raise DriverError("GPIO inputs: the gpiozero library is not installed "
                          "(fix: pip install -e \".[pi]\" on the Raspberry Pi)") from None
    return DigitalInputDevice


def input_pins(cfg: InputsConfig) -> dict[str, int]:
    """name -> BCM pin for every configured input (e-stop and alarm are optional)."""
    pins = {"left_limit": cfg.left_limit_pin, "right_limit": cfg.right_limit_pin,
            "estop": cfg.estop_pin, "alarm": cfg.alarm_pin}
    return {n: p for n, p in pins.items() if p is not None}


class GpioInputs(Inputs):
    """drivers.base.Inputs on gpiozero input devices."""

    def __init__(self, clock: Clock, cfg: InputsConfig, *, pin_factory: Any = None,
                 device_factory: Callable[..., Any] | None = None) -> None:
        self.clock = clock
        self.cfg = cfg
        make = device_factory if device_factory is not None else _gpiozero_device_factory()
        self._callbacks: list[InputCallback] = []
        self._lock = threading.Lock()
        self.devices: dict[str, Any] = {}
        self.edges = 0
        bounce = cfg.debounce_s if cfg.debounce_s > 0 else None
        try:
            for name, pin in input_pins(cfg).items():
                kwargs: dict[str, Any] = {"pull_up": cfg.active_low, "bounce_time": bounce}
                if pin_factory is not None:
                    kwargs["pin_factory"] = pin_factory
                try:
                    # gpiozero's pin-factory fallback lets pigpio print a banner when pigpiod is not
                    # running: keep stdout for the command's own output (doctor --json)
                    with contextlib.redirect_stdout(sys.stderr):
                        dev = make(pin, **kwargs)
                except DriverError:
                    raise
                except Exception as exc:  # noqa: BLE001 - gpiozero raises many kinds
                    raise DriverError(f"GPIO inputs: cannot claim {name} on GPIO{pin} ({exc}); fix: check "
                                      f"inputs.{name}_pin in the rig TOML and that no other program "
                                      "uses the pin") from exc
                nc = name in cfg.normally_closed  # contact open = tripped: swap the device's sense
                dev.when_activated = self._handler(name, not nc)
                dev.when_deactivated = self._handler(name, nc)
                self.devices[name] = dev
        except BaseException:
            self.close()
            raise

    def _handler(self, name: str, active: bool) -> Callable[[], None]:
        def on_edge() -> None:
            t = self.clock.now()
            with self._lock:
                self.edges += 1
                callbacks = list(self._callbacks)
            for cb in callbacks:
                try:
                    cb(name, active, t)
                except Exception:  # noqa: BLE001 - one failing callback must not hide an edge from the rest
                    logging.getLogger(__name__).exception("input callback failed on %s", name)
        return on_edge

    def state(self) -> InputState:
        nc = self.cfg.normally_closed
        values = {n: (bool(self.devices[n].is_active) != (n in nc)) if n in self.devices else False
                  for n in INPUT_NAMES}
        return InputState(**values)

    def add_callback(self, callback: InputCallback) -> None:
        with self._lock:
            self._callbacks.append(callback)

    def remove_callback(self, callback: InputCallback) -> None:
        with self._lock:
            if callback in self._callbacks:
                self._callbacks.remove(callback)

    def close(self) -> None:
        for dev in self.devices.values():
            try:
                dev.close()
            except Exception:  # noqa: BLE001 - release the rest
                pass
        self.devices = {}
