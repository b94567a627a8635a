"""The `Engine` facade: the one object the UI, the CLI and the tests hold (see engine.api for the
threading model)."""

from __future__ import annotations

import threading
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Mapping

from shakebot_tui.engine.commands import COMMAND_TYPES, Command
from shakebot_tui.engine.events import Event
from shakebot_tui.engine.faults import Fault, InterlockPolicy
from shakebot_tui.engine.states import State

if TYPE_CHECKING:  # the worker's stack (numpy, calibration, storage) loads with the first Engine
    from drivers.base import Clock
    from drivers.rigtypes import Rig
    from shakebot_tui.calibration.record import CalibrationRecord
    from shakebot_tui.engine.sensors import ChunkInfo
    from shakebot_tui.storage.session import Session


class Engine:
    """The background worker that owns the rig while the console runs.

    Engine(rig, data_dir=..., session_name="pbr-1") creates (or, when a session folder with that
    name already exists under data_dir/sessions, reopens and resumes) a session. `calibration` is a
    shakebot_tui.calibration.record.CalibrationRecord (None: the nominal calibration, which trials
    accept only with RunTrial(accept_nominal=True)). `clock` defaults to rig.clock. `policy`
    sets interlock thresholds. `use_camera` (default: when the rig has a camera) runs the tag
    perception during trials: measured position in telemetry and the time series, the
    position-deviation interlock, and the achieved-motion report (perception.report).
    `homed=True` starts READY without homing: only for a rig whose previous engine reported
    `homed_at_rest` (homed, shut down at rest, no fault), so the step count is still x.
    """

    def __init__(self, rig: Rig, *, data_dir: str | Path, session_name: str | None = None,
                 calibration: CalibrationRecord | None = None, clock: Clock | None = None,
                 policy: InterlockPolicy | None = None, session_dir: str | Path | None = None,
                 profile: Mapping[str, Any] | None = None,  # Any: session.toml [profile] values
                 use_camera: bool | None = None, homed: bool = False, new_session: bool = False) -> None:
        # imported here, not at the top: the console imports engine.api at start-up for the value
        # types, and the worker's numpy / perception stack should load with the first Engine
        from shakebot_tui.engine.worker import Worker

        self._worker = Worker(rig, data_dir=Path(data_dir), session_name=session_name,
                              calibration=calibration, clock=clock or rig.clock,
                              policy=policy or InterlockPolicy(), session_dir=session_dir,
                              profile=dict(profile or {}), use_camera=use_camera, homed=homed,
                              new_session=new_session)
        self.telemetry = self._worker.telemetry  # .snapshot() -> TelemetrySnapshot, .traces() -> dict

    # lifecycle -----------------------------------------------------------------------------------
    def start(self) -> None:
        """Start the worker thread (once). Registers the input callbacks."""
        self._worker.start()

    def shutdown(self, timeout: float = 5.0) -> None:
        """Stop the motor, end the worker and join it (at most `timeout` s), release nothing else:
        the caller closes the rig."""
        self._worker.shutdown(timeout)

    # commands ------------------------------------------------------------------------------------
    def submit(self, cmd: Command) -> None:
        """Queue a command for the worker (thread-safe, non-blocking). Raises ValueError for a value
        that is not a command or not valid; state refusals arrive as Refused events."""
        if not isinstance(cmd, COMMAND_TYPES):
            raise ValueError(f"not an engine command: {cmd!r} (allowed: "
                             f"{', '.join(c.__name__ for c in COMMAND_TYPES)})")
        self._worker.submit(cmd)

    def estop(self, reason: str = "requested by the program") -> None:
        """Emergency stop from any thread: stops the step output now and faults the engine."""
        self._worker.estop(reason)

    def trip(self, reason: str, detail: str = "") -> Fault:
        """Raise a fault (one of FAULT_REASONS) from any thread: stops the step output now; the
        engine ends FAULTED until Acknowledge(). Used by engine.signals; estop() is trip("estop")."""
        return self._worker.trip(reason, detail)

    def add_chunk_hook(self, hook: Callable[[ChunkInfo], None]) -> None:
        """Call hook(ChunkInfo) in the worker thread between streamed chunks (tests, benchmarks).
        An exception raised by a hook is a worker exception (fault)."""
        self._worker.chunk_hooks.append(hook)

    # observation ---------------------------------------------------------------------------------
    def poll_events(self) -> list[Event]:
        """Every event since the last call, oldest first (never blocks)."""
        return self._worker.poll_events()

    @property
    def state(self) -> State:
        return self._worker.state

    @property
    def session(self) -> Session:
        """The storage.session.Session being written (folder, trial rows)."""
        return self._worker.session

    @property
    def alive(self) -> bool:
        return self._worker.alive

    @property
    def homed_at_rest(self) -> bool:
        """After shutdown(): True if the rig was homed and stopped at rest without a fault, so a new
        Engine on the same rig may start with homed=True."""
        return self._worker.homed_at_rest

    @property
    def stop_event(self) -> threading.Event:
        """Set by estop() and by every fault; cleared by Acknowledge."""
        return self._worker.estop_event

    def wait_idle(self, timeout: float = 30.0) -> bool:
        """Block (not on the UI thread!) until the command queue is drained and the engine is not
        moving; True if that happened within timeout (wall seconds). For tests and the CLI."""
        return self._worker.wait_idle(timeout)
