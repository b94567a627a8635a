"""Step/dir output with pigpio DMA waves (Raspberry Pi 4, pigpiod daemon).

Waves are played back to back with wave_send_using_mode(WAVE_MODE_ONE_SHOT_SYNC): at most one
wave plays and one waits, each covering at most lookahead/2, so never more than the lookahead is
queued in the DMA engine. Finished waves are found with wave_tx_at() / wave_tx_busy() and deleted.
Each wave is created with wave_create_and_pad (pigpio >= 74) so a deleted wave's DMA control
blocks are reused by the next one; older daemons fall back to wave_create.
"""

from __future__ import annotations

from typing import Any

from drivers.base import Clock, DriverError
from drivers.pulses import PulseTrain, dir_level
from drivers.wave_feeder import WaveStepOutput, SentWave

WAVE_MODE_ONE_SHOT_SYNC = 2   # pigpio.WAVE_MODE_ONE_SHOT_SYNC
NO_TX_WAVE = 9999             # pigpio: wave_tx_at() when nothing is transmitting
WAVE_NOT_FOUND = 9998
OUTPUT = 1                    # pigpio.OUTPUT
CBS_PER_PULSE = 3             # worst case DMA control blocks per pulse (set, clear, delay)
PAD_PERCENT = 33              # each padded wave may use a third of the wave resources


def connect_pigpio(host: str | None = None, port: int | None = None) -> Any:
    """Open a pigpio.pi() client; DriverError naming the fix if the library or daemon is missing."""
    try:
        import pigpio  # noqa: PLC0415 - Pi-only library, imported lazily
    except ImportError:
        raise DriverError("pigpio step output: the pigpio Python library is not installed "
                          "(fix: pip install -e \".[pi]\" on the Raspberry Pi)") from None
    kwargs: dict[str, str | int] = {}
    if host is not None:
        kwargs["host"] = host
    if port is not None:
        kwargs["port"] = port
    pi = pigpio.pi(show_errors=False, **kwargs) if _accepts_show_errors(pigpio) else pigpio.pi(**kwargs)
    if not pi.connected:
        raise DriverError("pigpio step output: cannot reach the pigpio daemon "
                          "(fix: sudo systemctl enable --now pigpiod)")
    return pi


def _accepts_show_errors(mod: Any) -> bool:
    import inspect  # noqa: PLC0415

    try:
        return "show_errors" in inspect.signature(mod.pi).parameters
    except (TypeError, ValueError):
        return False


def _pulse_factory(pi: Any):
    """pigpio.pulse(gpio_on, gpio_off, delay); the stand-in may provide its own."""
    make = getattr(pi, "pulse", None)
    if make is not None:
        return make
    import pigpio  # noqa: PLC0415

    return pigpio.pulse


class PigpioStepOutput(WaveStepOutput):
    """StepOutput on pigpio waves. `pi` is a pigpio.pi() client (or a recording stand-in)."""

    def __init__(self, clock: Clock, pi: Any = None, *, step_pin: int = 18, dir_pin: int = 20,
                 pulse_width_s: float = 5e-6, dir_setup_s: float = 5e-6, lookahead_s: float = 0.3,
                 invert_dir: bool = False, enable_pin: int | None = None, poll_s: float | None = None,
                 start_thread: bool = True) -> None:
        self.pi = pi if pi is not None else connect_pigpio()
        self._pulse = _pulse_factory(self.pi)
        try:
            for pin in (step_pin, dir_pin) + ((enable_pin,) if enable_pin is not None else ()):
                self.pi.set_mode(pin, OUTPUT)
            self.pi.write(step_pin, 0)
            self.pi.write(dir_pin, dir_level(1, invert_dir))
            if enable_pin is not None:
                self.pi.write(enable_pin, 0)  # CL86T ENA wired so that low = enabled
            self.pi.wave_clear()
            max_pulses = int(self.pi.wave_get_max_pulses())
            max_cbs = int(self.pi.wave_get_max_cbs())
        except DriverError:
            raise
        except Exception as exc:  # noqa: BLE001 - pigpio.error and socket errors
            raise DriverError(f"pigpio step output: cannot claim STEP GPIO{step_pin} / DIR GPIO{dir_pin} "
                              f"({exc}); fix: check the pins in the rig TOML and that pigpiod runs") from exc
        self._padded = hasattr(self.pi, "wave_create_and_pad")
        share = PAD_PERCENT / 100 if self._padded else 1 / 3
        budget = min(int(max_pulses * share), int(max_cbs * share) // CBS_PER_PULSE)
        self.enable_pin = enable_pin
        self._step_mask = 1 << step_pin
        self._dir_mask = 1 << dir_pin
        self._wave_dir = 1
        super().__init__(clock, step_pin=step_pin, dir_pin=dir_pin, pulse_width_s=pulse_width_s,
                         dir_setup_s=dir_setup_s, lookahead_s=lookahead_s, invert_dir=invert_dir,
                         max_outstanding=2, max_pulses=max(4, budget), poll_s=poll_s,
                         start_thread=start_thread)

    def _hw_submit(self, train: PulseTrain) -> Any:
        mk = self._pulse
        pulses = [mk(int(on), int(off), int(dl))
                  for on, off, dl in zip(train.set_masks, train.clear_masks, train.delays_us)]
        try:
            self.pi.wave_add_new()
            self.pi.wave_add_generic(pulses)
            wid = self.pi.wave_create_and_pad(PAD_PERCENT) if self._padded else self.pi.wave_create()
        except Exception as exc:  # noqa: BLE001 - pigpio.error: the daemon's own error text
            raise DriverError(f"pigpio step output: pigpiod could not make a wave of {len(pulses)} pulses "
                              f"({type(exc).__name__}: {exc}); fix: check that pigpiod runs, restart it "
                              "(sudo systemctl restart pigpiod), or lower stepper.lookahead_s in the rig TOML") from exc
        if wid < 0:
            raise DriverError(f"pigpio step output: wave_create failed ({wid}); "
                              "fix: restart pigpiod (sudo systemctl restart pigpiod)")
        if not self._halt.is_set():  # a stop() may have come in while this wave was built
            self.pi.wave_send_using_mode(wid, WAVE_MODE_ONE_SHOT_SYNC)
        return wid

    def _hw_finished(self, sent: list[SentWave]) -> int:
        if not self.pi.wave_tx_busy():
            return len(sent)
        at = self.pi.wave_tx_at()
        if at in (NO_TX_WAVE, WAVE_NOT_FOUND):
            return 0
        for i, s in enumerate(sent):
            if s.handle == at:
                return i
        return 0

    def _hw_release(self, handles: list[Any]) -> None:
        for wid in handles:
            self.pi.wave_delete(wid)

    def _hw_halt(self) -> None:
        self.pi.wave_tx_stop()
        self.pi.wave_clear()
        self.pi.write(self.step_pin, 0)

    def _hw_set_dir(self, level: int) -> None:
        self.pi.write(self.dir_pin, level)

    def _hw_close(self) -> None:
        try:
            stop = getattr(self.pi, "stop", None)
            if stop is not None:
                stop()
        except Exception:  # noqa: BLE001 - closing must not raise
            pass
