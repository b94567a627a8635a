"""The `Rig`: every driver of one table bundled with its configuration.

It lives beside the interfaces (drivers.base) and imports no implementation, so the real rig
(drivers.pi), the simulated one (drivers.sim.build) and everything that only uses a rig
(calibration, engine) depend on it without depending on each other. Building a rig from its TOML is
drivers.rig.build_rig.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from drivers.base import Accelerometer, Camera, Clock, Inputs, Specimen, StepOutput
from drivers.rigconfig import RigConfig


@dataclass
class Rig:
    config: RigConfig
    clock: Clock
    steps: StepOutput
    inputs: Inputs
    accel: Accelerometer | None
    camera: Camera | None
    specimen: Specimen | None = None
    sim: Any = None  # the simulated world (drivers.sim), None on a real rig

    @property
    def simulated(self) -> bool:
        return self.sim is not None

    def set_payload_mass(self, kg: float) -> None:
        """Tell the rig the mass on its bed, kg (the engine does before every trial). The simulated
        plant's torque limit (its lost-step model) then carries the payload; a real motor feels the
        mass without being told, so a real rig only checks the value."""
        if not 0.0 <= float(kg) <= 500.0:
            raise ValueError(f"payload mass = {kg!r} kg: must be in [0, 500]")
        if self.sim is not None:
            self.sim.set_payload_mass(float(kg))

    def close(self) -> None:
        """Stop the motor first, then release every device."""
        try:
            self.steps.stop()
        finally:
            for dev in (self.camera, self.accel, self.inputs, self.steps):
                if dev is not None:
                    try:
                        dev.close()
                    except Exception:  # noqa: BLE001 - closing must release the rest
                        pass
