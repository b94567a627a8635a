"""SimInputs: limit switches from the plant's true position, e-stop and driver alarm from faults.

Edges are found while the world advances (on the plant's grid, so at most one plant sample late)
and the callbacks run right then, from whichever thread advanced the world, with the edge time.
"""

from __future__ import annotations

import logging

from drivers.base import InputCallback, Inputs, InputState
from drivers.sim.links import InputSource


class SimInputs(Inputs):
    def __init__(self, world: InputSource) -> None:
        self._world = world
        self._callbacks: list[InputCallback] = []

    def state(self) -> InputState:
        self._world.sync()
        return self._world.input_state()

    def add_callback(self, callback: InputCallback) -> None:
        self._callbacks.append(callback)

    def remove_callback(self, callback: InputCallback) -> None:
        if callback in self._callbacks:
            self._callbacks.remove(callback)

    def fire(self, name: str, active: bool, t: float) -> None:
        """World side: run the callbacks for one edge (name, active, t s)."""
        for cb in list(self._callbacks):
            try:
                cb(name, active, t)
            except Exception:  # noqa: BLE001 - a bad callback must not stop the world
                logging.getLogger(__name__).exception("input callback failed on %s", name)

    def close(self) -> None:
        self._world.close()
