"""The engine worker thread: command queue, state machine and the commands (home, jog, move,
calibrate, trial). The jobs live beside it: `mover` (streaming through the rig's one
StepStreamer), `sensors` (sampling, perception, sensor interlocks, telemetry), `trial_run` (one
trial), `phases` (homing, calibration), `results` (row, report and time series).

Only this thread moves the bed. Other threads talk to it through `submit()` (a queue), `estop()` /
`Interlocks.trip()` (stop now, from anywhere), and read it through `Telemetry` and `poll_events()`.
If the process dies, the motor stops when the short step queue runs dry.
"""

from __future__ import annotations

import collections
import queue
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

from drivers.streamer import StepStreamer, StreamStats
from shakebot_tui.engine import phases, trial_run
from shakebot_tui.engine.commands import (
    JOG_UNHOMED_MAX_M, Abort, Acknowledge, Calibrate, Command, Home, Jog, MoveTo, RunTrial, SetResponse,
    Shutdown,
)
from shakebot_tui.engine.events import CommandFailed, Event, Faulted, Message, Refused, StateChanged
from shakebot_tui.engine.faults import Fault, InterlockPolicy
from shakebot_tui.engine.interlocks import Interlocks
from shakebot_tui.engine.mover import Interrupted, Mover, jog_steps
from shakebot_tui.engine.results import exc_text, open_session
from shakebot_tui.engine.sensors import ChunkInfo, Sensors
from shakebot_tui.engine.states import ACCEPTS, MOVING, State, check_transition
from shakebot_tui.engine.telemetry import Telemetry
from shakebot_tui.motion.envelope import usable_travel

if TYPE_CHECKING:
    from drivers.base import Clock
    from drivers.rigtypes import Rig
    from shakebot_tui.calibration.record import CalibrationRecord
    from shakebot_tui.storage.session import Session


class Worker:
    """See the module docstring; engine.api.Engine is its public face."""

    def __init__(self, rig: Rig, *, data_dir: Path, session_name: str | None,
                 calibration: CalibrationRecord | None, clock: Clock, policy: InterlockPolicy,
                 session_dir: str | Path | None, profile: dict[str, Any],  # Any: session.toml [profile]
                 use_camera: bool | None = None, homed: bool = False, new_session: bool = False) -> None:
        from shakebot_tui.calibration.record import CalibrationRecord, for_rig

        self.rig, self.clock, self.policy = rig, clock, policy
        self.data_dir = Path(data_dir)
        self.calibration_record = for_rig(calibration, rig.config) if calibration is not None else \
            CalibrationRecord.nominal_for(rig.config)
        self.step_m = float(self.calibration_record.step_m)
        self.gamma = float(self.calibration_record.gamma)
        self.telemetry = Telemetry()
        self.interlocks = Interlocks(rig, clock, on_trip=self._on_trip)
        self.estop_event = self.interlocks.event
        self.halt = threading.Event()          # any reason to stop the current motion
        self.abort = threading.Event()         # the operator's Abort
        self.shutting_down = threading.Event()
        self._q: queue.Queue[Command] = queue.Queue()
        self._events: collections.deque[Event] = collections.deque(maxlen=10_000)
        self._ev_lock = threading.Lock()
        self._cond = threading.Condition()
        self._pending = 0
        self._busy = False
        # homed=True: a previous engine homed this rig and shut down at rest without a fault, so the
        # step count is still the bed coordinate (x = 0 at the left switch) - no need to home again.
        self.homed = bool(homed)
        self._state = State.READY if self.homed else State.IDLE
        self.homed_at_rest = False  # set by shutdown(): may the next engine trust the position?
        self._thread: threading.Thread | None = None
        self.trial_no = 0
        self._ignore_limits: frozenset[str] = frozenset()
        self.chunk_hooks: list[Callable[[ChunkInfo], None]] = []
        cam = rig.camera is not None and (use_camera is None or bool(use_camera))
        self.sensors = Sensors(rig, clock, policy, self.telemetry, self.interlocks, self, use_camera=cam)
        self.mover = Mover(rig, StepStreamer.for_rig(rig, chunk_s=policy.chunk_s), self.sensors, self.interlocks,
                           self._check, step_m=self.step_m, chunk_s=policy.chunk_s)
        self.session = self._open_session(session_name, session_dir, profile, new_session)
        self.telemetry.update(session_dir=str(self.session.path), calibration_id=self.calibration_record.id,
                              calibration_nominal=bool(self.calibration_record.nominal),
                              trial_number=self.session.next_trial - 1, state=self._state,
                              homed=self.homed, position_m=self.position_m())

    def _open_session(self, name: str | None, folder: str | Path | None, profile: dict[str, Any],
                      new: bool) -> Session:
        s = open_session(self.data_dir, self.rig, self.calibration_record, name, folder, profile, new=new)
        for text in s.repairs:   # what reopening mended (a torn line, an interrupted trial)
            self.emit(Message(f"session {s.path.name}: {text}", "warning"))
        return s

    # ================================================================ public (any thread)
    @property
    def state(self) -> State:
        return self._state

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    @property
    def last_stream(self) -> StreamStats | None:
        return self.mover.last_stream

    def start(self) -> None:
        if self._thread is not None:
            raise RuntimeError("the engine worker is already started (start it once, from the app)")
        self.rig.inputs.add_callback(self.interlocks.on_input)
        self.sensors.start()
        self._thread = threading.Thread(target=self._run, name="shakebot-engine", daemon=True)
        self._thread.start()

    def submit(self, cmd: Command) -> None:
        if isinstance(cmd, Abort):
            self.abort.set()
            self.halt.set()   # a streamed motion ramps to rest at its next check (Mover._soft_stop)
            if self._state in MOVING and self._state not in (State.RUNNING, State.POSITIONING):
                self.rig.steps.stop()
        if isinstance(cmd, Shutdown):
            self.shutting_down.set()
            self.halt.set()
        with self._cond:
            self._pending += 1
        self._q.put(cmd)

    def estop(self, reason: str = "requested by the program") -> None:
        """Fault as an e-stop; `reason` says who pressed it, in words (the dialog's and the row's)."""
        self.interlocks.trip("estop", reason)

    def trip(self, reason: str, detail: str = "") -> Fault:
        """Raise a fault from any thread (stops the motor at once)."""
        return self.interlocks.trip(reason, detail)

    def shutdown(self, timeout: float = 5.0) -> None:
        if self._thread is None:
            self.rig.steps.stop()
            self.session.discard_if_empty()
            return
        self.submit(Shutdown())
        self._thread.join(timeout)
        if self._thread.is_alive():  # stuck in a driver call: at least the motor must stop
            self.rig.steps.stop()
        self.rig.inputs.remove_callback(self.interlocks.on_input)  # a shut-down engine trips nothing
        self.sensors.stop()
        if not self._thread.is_alive():
            self.homed_at_rest = (self.homed and self.interlocks.fault is None
                                  and self._state in (State.READY, State.IDLE))
            self.session.discard_if_empty()  # opening the console and leaving leaves no clutter

    def poll_events(self) -> list[Event]:
        with self._ev_lock:
            out = list(self._events)
            self._events.clear()
        return out

    def wait_idle(self, timeout: float = 30.0) -> bool:
        end = time.monotonic() + timeout
        with self._cond:
            while self._pending > 0 or self._busy:
                left = end - time.monotonic()
                if left <= 0 or not self.alive:
                    return self._pending == 0 and not self._busy
                self._cond.wait(min(left, 0.05))
        return True

    # ================================================================ worker thread: bookkeeping
    def emit(self, ev: Event) -> None:
        with self._ev_lock:
            self._events.append(ev)

    def _on_trip(self, fault: Fault) -> None:
        self.halt.set()
        self.telemetry.update(fault=fault, message=f"FAULT {fault.describe()}")

    def set_state(self, new: State) -> None:
        old = self._state
        if new == old:
            return
        check_transition(old, new)
        self._state = new
        self.telemetry.update(state=new, homed=self.homed)
        self.emit(StateChanged(old, new, self.clock.now()))

    def position_m(self) -> float | None:
        return self.rig.steps.position_steps() * self.step_m if self.homed else None

    def underruns(self) -> int:
        return self.mover.underruns()

    def refuse(self, cmd: Command, reason: str, *, rig: bool = False) -> None:
        self.telemetry.update(message=f"refused: {reason}")
        self.emit(Refused(cmd, reason, rig))

    def enter_fault(self, *, moving: bool) -> None:
        f = self.interlocks.fault
        if f is None:  # every caller records one first; never FAULTED without the Fault that says why
            f = self.interlocks.trip("worker_exception", "entered the fault state without a recorded fault")
        self.rig.steps.stop()
        if moving:
            self.homed = False  # an abrupt stop may have lost steps: home again after acknowledging
        self.telemetry.update(fault=f, homed=self.homed)
        if self._state != State.FAULTED:
            self.set_state(State.FAULTED)
            self.emit(Faulted(f))

    def finish_interrupted(self, it: Interrupted, *, moving: bool) -> None:
        self.rig.steps.stop()
        if it.kind == "fault":
            self.enter_fault(moving=moving)
        elif it.kind == "abort":
            self.set_state(State.STOPPING)
            self.set_state(State.READY if self.homed else State.IDLE)
        # shutdown: leave the state; the loop ends

    # ================================================================ worker thread: the loop
    def _run(self) -> None:
        try:
            while True:
                try:
                    cmd = self._q.get(timeout=0.02)
                except queue.Empty:
                    cmd = None
                if self.interlocks.fault is not None and self._state != State.FAULTED:
                    self.enter_fault(moving=False)
                if cmd is None:
                    self._idle_tick()
                    continue
                if not self._serve(cmd):
                    break
        finally:
            self.rig.steps.stop()
            with self._cond:
                self._pending = 0
                self._busy = False
                self._cond.notify_all()

    def _serve(self, cmd: Command) -> bool:
        """Carry out one command; False for Shutdown (the loop ends)."""
        with self._cond:
            self._busy = True
        try:
            if isinstance(cmd, Shutdown):
                return False
            self._dispatch(cmd)
        except Exception as exc:  # noqa: BLE001 - any bug: stop, fault, keep serving
            why = exc_text(exc)
            self.interlocks.trip("worker_exception", why)
            self.enter_fault(moving=True)
            self.emit(CommandFailed(cmd, why))   # whoever waits for this command's result stops now
        finally:
            with self._cond:
                self._pending -= 1
                self._busy = False
                self._cond.notify_all()
        return True

    def _idle_tick(self) -> None:
        try:
            active = self.rig.inputs.state().active()
            if self._state != State.FAULTED and self.interlocks.fault is None:
                self.interlocks.trip_at_rest(active)   # their edges also arrive by callback
            if self.rig.accel is not None:
                samples = self.rig.accel.read()
                if samples:
                    self.telemetry.update(acceleration_mps2=float(samples[-1].ax))
            self.telemetry.update(t=self.clock.now(), inputs=tuple(active), position_m=self.position_m(),
                                  homed=self.homed, underruns=self.underruns(),
                                  calibration_age_s=self._calibration_age_s())
        except Exception as exc:  # noqa: BLE001
            self.interlocks.trip("worker_exception", exc_text(exc))

    def _calibration_age_s(self) -> float | None:
        cal = self.calibration_record
        if cal.nominal or cal.created_at is None:
            return None
        from datetime import datetime

        return max(0.0, (datetime.now(cal.created_at.tzinfo) - cal.created_at).total_seconds())

    def _dispatch(self, cmd: Command) -> None:
        if isinstance(cmd, SetResponse):
            try:
                self.session.set_response(cmd.trial, cmd.response)
            except ValueError as exc:
                self.refuse(cmd, str(exc))
            else:
                self.emit(Message(f"trial {cmd.trial}: {cmd.response}"))
            return
        if isinstance(cmd, Acknowledge):
            self._acknowledge(cmd)
            return
        if isinstance(cmd, Abort):
            self.abort.clear()
            if self.interlocks.fault is None:
                self.halt.clear()
            return
        name = type(cmd).__name__
        if name not in ACCEPTS[self._state]:
            self.refuse(cmd, f"{name} is not possible while the engine is {self._state.value}"
                        + (" (acknowledge the fault first)" if self._state == State.FAULTED else ""),
                        rig=self._state == State.FAULTED)
            return
        self.abort.clear()          # a fresh motion command: forget an old abort request
        if self.interlocks.fault is None:
            self.halt.clear()
        if isinstance(cmd, Home):
            phases.home(self)
        elif isinstance(cmd, Jog):
            self._jog(cmd)
        elif isinstance(cmd, MoveTo):
            self._move_to(cmd, cmd.x_m)
        elif isinstance(cmd, RunTrial):
            trial_run.run_trial(self, cmd)
        elif isinstance(cmd, Calibrate):
            phases.calibrate(self, cmd)

    def _acknowledge(self, cmd: Acknowledge) -> None:
        if self._state != State.FAULTED:
            self.refuse(cmd, "there is no fault to acknowledge")
            return
        st = self.rig.inputs.state()
        still = [n for n in ("estop", "alarm") if getattr(st, n)]
        if still:
            self.refuse(cmd, f"cannot acknowledge: {', '.join(still)} still active (release/clear it first)")
            return
        f = self.interlocks.fault
        self.interlocks.clear()
        self.halt.clear()
        self.abort.clear()
        self.telemetry.update(fault=None, message=f"acknowledged {f.describe() if f else 'fault'}")
        self.set_state(State.READY if self.homed else State.IDLE)

    # ================================================================ worker thread: checks
    def _check(self) -> None:
        """Between chunks: the inputs (a missed edge), then any fault, shutdown or abort."""
        if self.interlocks.fault is None:
            self.interlocks.poll_inputs(ignore=self._ignore_limits)
        f = self.interlocks.fault
        if f is not None:
            raise Interrupted("fault", f.describe())
        if self.shutting_down.is_set():
            raise Interrupted("shutdown", "engine shutdown")
        if self.abort.is_set():
            raise Interrupted("abort", "operator abort")

    # ================================================================ worker thread: positioning
    def _travel_limits(self) -> tuple[float, float]:
        return usable_travel(self.rig.config.mechanics)

    def _jog(self, cmd: Jog) -> None:
        here = self.position_m()
        if here is not None:   # whole steps, stopped at the travel's end (mover.jog_steps)
            lo, hi = self._travel_limits()
            n = jog_steps(here, cmd.delta_m, lo, hi, self.mover.step_m)
            if n:
                self._positioning(n * self.mover.step_m)
            else:
                self.refuse(cmd, f"the bed is at the {'right' if cmd.delta_m > 0 else 'left'} end of the usable "
                                 f"travel (x = {here * 1e3:.2f} mm, [{lo * 1e3:.1f}, {hi * 1e3:.1f}] mm): jog the other way")
            return
        if abs(cmd.delta_m) > JOG_UNHOMED_MAX_M:
            self.refuse(cmd, f"not homed: jogs are limited to {JOG_UNHOMED_MAX_M * 1e3:.0f} mm until the "
                             f"rig is homed")
            return
        st = self.rig.inputs.state()
        toward = "right_limit" if cmd.delta_m > 0 else "left_limit"
        if getattr(st, toward):
            self.refuse(cmd, f"the {toward.replace('_', ' ')} is active: jog the other way")
            return
        away = "left_limit" if cmd.delta_m > 0 else "right_limit"
        self._positioning(cmd.delta_m, ignore=frozenset({away}) if getattr(st, away) else frozenset())

    def _move_to(self, cmd: Jog | MoveTo, target: float) -> None:
        lo, hi = self._travel_limits()
        here = self.position_m()
        if here is None or not lo <= target <= hi:
            self.refuse(cmd, f"target x = {target * 1e3:.2f} mm is outside the usable travel "
                             f"[{lo * 1e3:.2f}, {hi * 1e3:.2f}] mm")
            return
        self._positioning(target - here)

    def _positioning(self, distance: float, ignore: frozenset[str] = frozenset()) -> None:
        self.set_state(State.POSITIONING)
        self._ignore_limits = ignore
        try:
            self.mover.move(distance, phase="moving", x0=self.position_m())
        except Interrupted as it:
            self.finish_interrupted(it, moving=True)
            return
        finally:
            self._ignore_limits = frozenset()
        self.set_state(State.READY if self.homed else State.IDLE)
