"""What the console needs of an engine (EnginePort): the real engine.facade.Engine satisfies it,
and so do the scripted doubles the UI tests drive the console with."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

if TYPE_CHECKING:
    from shakebot_tui.engine.commands import Command
    from shakebot_tui.engine.events import Event
    from shakebot_tui.engine.states import State


@runtime_checkable
class EnginePort(Protocol):
    """The console's side of the engine: commands in, telemetry and events out."""

    telemetry: Any   # .snapshot() -> TelemetrySnapshot, .traces() -> dict of arrays

    @property
    def alive(self) -> bool: ...

    @property
    def state(self) -> State: ...

    @property
    def session(self) -> Any: ...   # storage.session.Session (its path, name and rows)

    def start(self) -> None: ...

    def shutdown(self, timeout: float = 5.0) -> None: ...

    def submit(self, cmd: Command) -> None: ...

    def estop(self, reason: str = "requested by the program") -> None: ...

    def poll_events(self) -> list[Event]: ...
