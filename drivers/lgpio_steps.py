"""Step/dir output with lgpio waves (Raspberry Pi 5, /dev/gpiochipN, no daemon).

STEP and DIR are claimed as one output group (STEP is the group leader, bit 0; DIR is bit 1) and
each wave is queued with tx_wave(handle, step_pin, pulses), lgpio.pulse(group_bits, group_mask,
delay_us). lgpio plays queued waves back to back; tx_room() tells how many queue entries are free,
so the number still waiting (and hence the number finished) follows from the free room measured
when idle. lgpio times its waves with a thread rather than DMA: edges are placed to about 10 us on a
Pi 5, still without accumulating error because every edge is rounded from its absolute time.
"""

from __future__ import annotations

from typing import Any

from drivers.base import Clock, DriverError
from drivers.pulses import PulseTrain, dir_level
from drivers.wave_feeder import WaveStepOutput, SentWave

TX_WAVE = 1  # lgpio.TX_WAVE


def import_lgpio() -> Any:
    try:
        import lgpio  # noqa: PLC0415 - Pi-only library, imported lazily
    except ImportError:
        raise DriverError("lgpio step output: the lgpio Python library is not installed "
                          "(fix: pip install -e \".[pi]\" on the Raspberry Pi 5)") from None
    return lgpio


class LgpioStepOutput(WaveStepOutput):
    """StepOutput on lgpio waves. `lg` is the lgpio module (or a recording stand-in)."""

    def __init__(self, clock: Clock, lg: Any = None, *, chip: int = 0, step_pin: int = 18,
                 dir_pin: int = 20, pulse_width_s: float = 5e-6, dir_setup_s: float = 5e-6,
                 lookahead_s: float = 0.3, invert_dir: bool = False, max_outstanding: int = 4,
                 max_pulses: int = 4000, poll_s: float | None = None, start_thread: bool = True) -> None:
        self.lg = lg if lg is not None else import_lgpio()
        self.chip = chip
        try:
            self.handle = self.lg.gpiochip_open(chip)
        except Exception as exc:  # noqa: BLE001 - lgpio.error
            raise DriverError(f"lgpio step output: cannot open /dev/gpiochip{chip} ({exc}); fix: check "
                              "the chip number (Pi 5: 4 on old kernels, 0 on new) and that your user "
                              "is in the gpio group") from exc
        if isinstance(self.handle, int) and self.handle < 0:
            raise DriverError(f"lgpio step output: cannot open /dev/gpiochip{chip} (error {self.handle})")
        self._levels = [0, dir_level(1, invert_dir)]
        try:
            self.lg.group_claim_output(self.handle, [step_pin, dir_pin], list(self._levels))
            room = int(self.lg.tx_room(self.handle, step_pin, TX_WAVE))
        except Exception as exc:  # noqa: BLE001
            try:
                self.lg.gpiochip_close(self.handle)
            except Exception:  # noqa: BLE001
                pass
            raise DriverError(f"lgpio step output: cannot claim STEP GPIO{step_pin} / DIR GPIO{dir_pin} "
                              f"({exc}); fix: free the pins (another program or overlay uses them)") from exc
        if room < 2:
            self._release_chip(step_pin)
            raise DriverError(f"lgpio step output: the wave queue of GPIO{step_pin} has room for {room} "
                              "waves, need 2 (fix: stop the other program transmitting on it)")
        self._capacity = room
        self._step_mask, self._dir_mask = 1, 2  # group bits: leader = bit 0
        super().__init__(clock, step_pin=step_pin, dir_pin=dir_pin, pulse_width_s=pulse_width_s,
                         dir_setup_s=dir_setup_s, lookahead_s=lookahead_s, invert_dir=invert_dir,
                         max_outstanding=min(max_outstanding, room), max_pulses=max_pulses,
                         poll_s=poll_s, start_thread=start_thread)

    def _release_chip(self, step_pin: int) -> None:
        for call in (lambda: self.lg.group_free(self.handle, step_pin), lambda: self.lg.gpiochip_close(self.handle)):
            try:
                call()
            except Exception:  # noqa: BLE001 - releasing must not raise
                pass

    def _hw_submit(self, train: PulseTrain) -> Any:
        mk = self.lg.pulse
        pulses = [mk(int(on), int(on | off), int(dl))
                  for on, off, dl in zip(train.set_masks, train.clear_masks, train.delays_us)]
        if self._halt.is_set():  # a stop() may have come in while this wave was built
            return None
        r = self.lg.tx_wave(self.handle, self.step_pin, pulses)
        if isinstance(r, int) and r < 0:
            raise DriverError(f"lgpio step output: tx_wave failed ({r})")
        return None

    def _hw_finished(self, sent: list[SentWave]) -> int:
        if not self.lg.tx_busy(self.handle, self.step_pin, TX_WAVE):
            return len(sent)
        waiting = self._capacity - int(self.lg.tx_room(self.handle, self.step_pin, TX_WAVE))
        by_queue = len(sent) - max(0, waiting)
        # lgpio may free the entry of the wave it is playing: never retire a wave before its end
        now = self.clock.now()
        by_time = sum(1 for s in sent if s.end_s <= now)
        return max(0, min(by_queue, by_time))

    def _hw_release(self, handles: list[Any]) -> None:
        pass  # lgpio frees queue entries itself

    def _hw_halt(self) -> None:
        # freeing the group cancels its transmissions; claim it again with STEP low
        self.lg.group_free(self.handle, self.step_pin)
        self.lg.group_claim_output(self.handle, [self.step_pin, self.dir_pin], [0, self._levels[1]])

    def _hw_set_dir(self, level: int) -> None:
        self._levels[1] = level
        self.lg.gpio_write(self.handle, self.dir_pin, level)

    def _hw_close(self) -> None:
        try:
            self.lg.group_free(self.handle, self.step_pin)
            self.lg.gpiochip_close(self.handle)
        except Exception:  # noqa: BLE001 - closing must not raise
            pass
