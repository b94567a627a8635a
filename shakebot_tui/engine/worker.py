"""The engine worker thread: command queue, state machine, trials, streaming and interlocks.

Only this thread moves the bed. Other threads talk to it through `submit()` (a queue), `estop()` /
`Interlocks.trip()` (stop now, from anywhere), and read it through `Telemetry` and `poll_events()`.

Streaming: a step schedule (absolute clock times) is handed to `rig.steps` in chunks so that at
most `stepper.lookahead_s` is ever queued; between chunks the worker checks every interlock and
samples the sensors. If the process dies, the motor stops when that short queue runs dry.
"""

from __future__ import annotations

import dataclasses

import collections
import queue
import threading
import traceback
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from shakebot_tui.engine.api import (
    ACCEPTS, JOG_UNHOMED_MAX_M, MOVING, Abort, Calibrate, CalibrationDone, CalibrationProgress, Acknowledge, Fault, Faulted, Home, HomingDone, InterlockPolicy,
    Jog, Message, MoveTo, Refused, RunTrial, SetResponse, Shutdown, State, StateChanged, TrialCompleted,
    TrialStarted, check_transition,
)
from shakebot_tui.engine.interlocks import Interlocks
from shakebot_tui.engine.telemetry import Telemetry
from drivers.streamer import StepStreamer, StreamStall, StreamStats, StreamTick
from shakebot_tui.engine.trial import PreflightError, TrialPlan, achieved_peaks, base_row, plan_trial

MOVE_SPEED_MPS = 0.1       # positioning moves (jog, move-to, to/from a trial's start)
MOVE_ACCEL_MPS2 = 1.0
TIMESERIES_DT = 0.005      # trial-NNNN.csv grid, s


class _Interrupted(Exception):
    """Raised inside a motion when a fault, an operator abort or a shutdown stops it."""

    def __init__(self, kind: str, reason: str) -> None:
        super().__init__(reason)
        self.kind = kind      # fault | abort | shutdown
        self.reason = reason


@dataclass(frozen=True)
class ChunkInfo:
    """What a chunk hook sees (called in the worker thread between chunks; for tests/benchmarks)."""

    t: float
    phase: str            # moving | baseline | motion | settle | returning
    trial: int            # 0 outside trials
    progress: float       # 0..1 through the motion phase
    steps_emitted: int
    position_steps: int


@dataclass
class _Recorder:
    """Sensor data of one trial (absolute clock times)."""

    t_begin: float
    acc_t: list = field(default_factory=list)
    acc_x: list = field(default_factory=list)
    acc_y: list = field(default_factory=list)
    acc_z: list = field(default_factory=list)
    cam_t: list = field(default_factory=list)
    cam_x: list = field(default_factory=list)
    cam_bad_since: float | None = None
    bias: np.ndarray | None = None       # accelerometer mean over the still baseline (gravity + bias)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        t = np.asarray(self.acc_t, dtype=float)
        ax = np.asarray(self.acc_x, dtype=float) - (self.bias[0] if self.bias is not None else 0.0)
        return t, ax, np.asarray(self.cam_t, dtype=float), np.asarray(self.cam_x, dtype=float)


class _HealthMonitor:
    """Polls a device's health() on its own thread and keeps the latest answer, so the worker never
    waits on a driver lock (the sim camera renders a batch of frames under its lock)."""

    def __init__(self, device: Any, period_s: float = 0.02) -> None:
        self.device = device
        self.period_s = period_s
        self._latest: Any = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="shakebot-health", daemon=True)

    def start(self) -> None:
        self._latest = self.device.health()
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(self.period_s):
            try:
                self._latest = self.device.health()
            except Exception as exc:  # noqa: BLE001 - a failing health() is an unhealthy device
                from drivers.base import SensorHealth

                self._latest = SensorHealth(ok=False, message=f"health() failed: {exc}")

    def latest(self) -> Any:
        return self._latest

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(1.0)


class Worker:
    def __init__(self, rig: Any, *, data_dir: Path, session_name: str | None, calibration: Any, clock: Any,
                 policy: InterlockPolicy, session_dir: str | Path | None, profile: dict,
                 use_camera: bool | None = None, homed: bool = False) -> None:
        from shakebot_tui.storage.session import Session

        self.rig = rig
        self.clock = clock
        self.policy = policy
        self.data_dir = Path(data_dir)
        self.calibration = calibration
        if calibration is None:
            from shakebot_tui.calibration.record import CalibrationRecord

            self._cal = CalibrationRecord.nominal_for(rig.config)
        else:
            self._cal = calibration
        self.step_m = float(self._cal.step_m)
        self.gamma = float(getattr(self._cal, "gamma", 1.0))
        self.telemetry = Telemetry()
        self.streamer = StepStreamer.for_rig(rig, chunk_s=policy.chunk_s)
        self.interlocks = Interlocks(rig, clock, on_trip=self._on_trip)
        self.estop_event = self.interlocks.event
        self._halt = threading.Event()       # any reason to stop the current motion (homing's stop_event)
        self._abort = threading.Event()
        self._shutdown = threading.Event()
        self._q: queue.Queue = queue.Queue()
        self._events: collections.deque = collections.deque(maxlen=10_000)
        self._ev_lock = threading.Lock()
        self._cond = threading.Condition()
        self._pending = 0
        self._busy = False
        # homed=True: a previous engine homed this rig and shut down at rest without a fault, so the
        # step count is still the bed coordinate (x = 0 at the left switch) - no need to home again.
        self._homed = bool(homed)
        self._state = State.READY if self._homed else State.IDLE
        self.homed_at_rest = False  # set by shutdown(): may the next engine trust the position?
        self._motion_underruns = 0  # driver underruns while streaming trial motions (telemetry)
        self._stream_u0: int | None = None
        self._thread: threading.Thread | None = None
        self._started = False
        self._trial_no = 0
        self._ignore_limits: frozenset[str] = frozenset()
        self.chunk_hooks: list[Callable[[ChunkInfo], None]] = []
        self.last_stream: StreamStats | None = None
        self._motion_stats: StreamStats | None = None
        self._n_samples = 0
        self.use_camera = (rig.camera is not None) if use_camera is None else (bool(use_camera) and
                                                                             rig.camera is not None)
        self._reader: Any = None
        self._reader_ok = False
        self._cam_expect: Callable[[np.ndarray], np.ndarray] | None = None
        self._cam_monitor: _HealthMonitor | None = None
        self._accel_health: Any = None
        sections = dict(rig=_rig_section(rig), calibration=_cal_section(self._cal), profile=profile or None)
        if session_dir is not None:
            self.session = Session.open(session_dir)
        else:
            self.session = Session.open_or_create(self.data_dir, session_name, **sections)
        self.telemetry.update(session_dir=str(self.session.path), calibration_id=getattr(self._cal, "id", None),
                              calibration_nominal=bool(getattr(self._cal, "nominal", True)),
                              trial_number=self.session.next_trial - 1, state=self._state,
                              homed=self._homed, position_m=self._position_m())

    # ================================================================ public (any thread)
    @property
    def state(self) -> State:
        return self._state

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self) -> None:
        if self._started:
            raise RuntimeError("the engine worker is already started (start it once, from the app)")
        self._started = True
        self.rig.inputs.add_callback(self.interlocks.on_input)
        if self.rig.camera is not None and getattr(self.clock, "realtime", True):
            self._cam_monitor = _HealthMonitor(self.rig.camera)
            self._cam_monitor.start()
        self._thread = threading.Thread(target=self._run, name="shakebot-engine", daemon=True)
        self._thread.start()

    def submit(self, cmd: Any) -> None:
        if isinstance(cmd, Abort):
            self._abort.set()
            self._halt.set()
            if self._state in MOVING:
                self.rig.steps.stop()
        if isinstance(cmd, Shutdown):
            self._shutdown.set()
            self._halt.set()
        with self._cond:
            self._pending += 1
        self._q.put(cmd)

    def estop(self, reason: str = "operator") -> None:
        self.interlocks.trip("estop", f"software e-stop ({reason})")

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
        self._stop_perception()
        if self._cam_monitor is not None:
            self._cam_monitor.stop()
        if not self._thread.is_alive():
            self.homed_at_rest = (self._homed and self.interlocks.fault is None
                                  and self._state in (State.READY, State.IDLE))
            self.session.discard_if_empty()  # opening the console and leaving leaves no clutter

    def poll_events(self) -> list:
        with self._ev_lock:
            out = list(self._events)
            self._events.clear()
        return out

    def wait_idle(self, timeout: float = 30.0) -> bool:
        import time

        end = time.monotonic() + timeout
        with self._cond:
            while self._pending > 0 or self._busy:
                left = end - time.monotonic()
                if left <= 0 or not self.alive:
                    return self._pending == 0 and not self._busy
                self._cond.wait(min(left, 0.05))
        return True

    # ================================================================ worker thread
    def _emit(self, ev: Any) -> None:
        with self._ev_lock:
            self._events.append(ev)

    def _on_trip(self, fault: Fault) -> None:
        self._halt.set()
        self.telemetry.update(fault=fault, message=f"FAULT {fault.describe()}")

    def _set_state(self, new: State) -> None:
        old = self._state
        if new == old:
            return
        check_transition(old, new)
        self._state = new
        self.telemetry.update(state=new, homed=self._homed)
        self._emit(StateChanged(old, new, self.clock.now()))

    def _run(self) -> None:
        try:
            while True:
                try:
                    cmd = self._q.get(timeout=0.02)
                except queue.Empty:
                    cmd = None
                if self.interlocks.fault is not None and self._state != State.FAULTED:
                    self._enter_fault(moving=False)
                if cmd is None:
                    self._idle_tick()
                    continue
                with self._cond:
                    self._busy = True
                try:
                    if isinstance(cmd, Shutdown):
                        break
                    self._dispatch(cmd)
                except Exception as exc:  # noqa: BLE001 - any bug: stop, fault, keep serving
                    self.interlocks.trip("worker_exception", _exc_text(exc))
                    self._enter_fault(moving=True)
                finally:
                    with self._cond:
                        self._pending -= 1
                        self._busy = False
                        self._cond.notify_all()
        finally:
            self.rig.steps.stop()
            with self._cond:
                self._pending = 0
                self._busy = False
                self._cond.notify_all()

    def _idle_tick(self) -> None:
        try:
            active = self.rig.inputs.state().active()
            if self._state != State.FAULTED and self.interlocks.fault is None:
                # at rest a switch may legitimately be active (parked on it after a fault); the
                # e-stop and the driver alarm never are (their edges also arrive by callback)
                for name, reason in (("estop", "estop"), ("alarm", "driver_alarm")):
                    if name in active:
                        self.interlocks.trip(reason, f"{name} active")
                        break
            if self.rig.accel is not None:
                samples = self.rig.accel.read()
                if samples:
                    s = samples[-1]
                    self.telemetry.update(acceleration_mps2=float(s.ax))
            self.telemetry.update(t=self.clock.now(), inputs=tuple(active), position_m=self._position_m(),
                                  homed=self._homed, underruns=self._underruns(),
                                  calibration_age_s=self._calibration_age_s())
        except Exception as exc:  # noqa: BLE001
            self.interlocks.trip("worker_exception", _exc_text(exc))

    def _calibration_age_s(self) -> float | None:
        created = getattr(self._cal, "created_at", None)
        if created is None or getattr(self._cal, "nominal", False):
            return None
        try:
            from datetime import datetime

            return max(0.0, (datetime.now(created.tzinfo) - created).total_seconds())
        except (TypeError, ValueError):
            return None

    def _enter_fault(self, *, moving: bool) -> None:
        f = self.interlocks.fault
        self.rig.steps.stop()
        if moving:
            self._homed = False  # an abrupt stop may have lost steps: home again after acknowledging
        self.telemetry.update(fault=f, homed=self._homed)
        if self._state != State.FAULTED:
            self._set_state(State.FAULTED)
            self._emit(Faulted(f))

    def _position_m(self) -> float | None:
        return self.rig.steps.position_steps() * self.step_m if self._homed else None

    def _refuse(self, cmd: Any, reason: str) -> None:
        self.telemetry.update(message=f"refused: {reason}")
        self._emit(Refused(cmd, reason))

    # ---------------------------------------------------------------- dispatch
    def _dispatch(self, cmd: Any) -> None:
        if isinstance(cmd, SetResponse):
            try:
                self.session.set_response(cmd.trial, cmd.response)
            except ValueError as exc:
                self._refuse(cmd, str(exc))
            else:
                self._emit(Message(f"trial {cmd.trial}: {cmd.response}"))
            return
        if isinstance(cmd, Acknowledge):
            self._acknowledge(cmd)
            return
        if isinstance(cmd, Abort):
            self._abort.clear()
            if self.interlocks.fault is None:
                self._halt.clear()
            return
        name = type(cmd).__name__
        if name not in ACCEPTS[self._state]:
            self._refuse(cmd, f"{name} is not possible while the engine is {self._state.value}"
                         + (" (acknowledge the fault first)" if self._state == State.FAULTED else ""))
            return
        # a fresh motion command: forget an old abort request
        self._abort.clear()
        if self.interlocks.fault is None:
            self._halt.clear()
        if isinstance(cmd, Home):
            self._home()
        elif isinstance(cmd, Jog):
            self._jog(cmd)
        elif isinstance(cmd, MoveTo):
            self._move_cmd(cmd, cmd.x_m)
        elif isinstance(cmd, RunTrial):
            self._run_trial(cmd)
        elif isinstance(cmd, Calibrate):
            self._calibrate(cmd)

    def _acknowledge(self, cmd: Acknowledge) -> None:
        if self._state != State.FAULTED:
            self._refuse(cmd, "there is no fault to acknowledge")
            return
        st = self.rig.inputs.state()
        still = [n for n in ("estop", "alarm") if getattr(st, n)]
        if still:
            self._refuse(cmd, f"cannot acknowledge: {', '.join(still)} still active (release/clear it first)")
            return
        f = self.interlocks.fault
        self.interlocks.clear()
        self._halt.clear()
        self._abort.clear()
        self.telemetry.update(fault=None, message=f"acknowledged {f.describe() if f else 'fault'}")
        self._set_state(State.READY if self._homed else State.IDLE)

    # ---------------------------------------------------------------- checks & sampling
    def _merge_s(self) -> float:
        return merge_window_s(self.rig.config)

    def _check(self) -> None:
        if self.interlocks.fault is None:
            self._poll_inputs()
        f = self.interlocks.fault
        if f is not None:
            raise _Interrupted("fault", f.describe())
        if self._shutdown.is_set():
            raise _Interrupted("shutdown", "engine shutdown")
        if self._abort.is_set():
            raise _Interrupted("abort", "operator abort")

    def _poll_inputs(self) -> None:
        st = self.rig.inputs.state()
        for name in st.active():
            if name in self._ignore_limits:
                continue
            if name in ("left_limit", "right_limit") and self.interlocks.expect_limits:
                continue
            reason = {"estop": "estop", "alarm": "driver_alarm"}.get(name, "limit_switch")
            self.interlocks.trip(reason, f"{name.replace('_', ' ')} active")
            return

    def _sample(self, *, phase: str, rec: _Recorder | None, traj: Any = None, t0: float = 0.0,
                x0: float | None = None, gamma: float = 1.0, progress: float = 0.0,
                queued_s: float = 0.0, min_queued: float | None = None) -> None:
        now = self.clock.now()
        acc = self.rig.accel.read() if self.rig.accel is not None else []
        if acc:
            ts = np.fromiter((s.t for s in acc), float, len(acc))
            ax = np.fromiter((s.ax for s in acc), float, len(acc))
        else:
            ts = np.zeros(0)
            ax = np.zeros(0)
        if rec is not None and acc:
            rec.acc_t.extend(ts.tolist())
            rec.acc_x.extend(ax.tolist())
            rec.acc_y.extend(s.ay for s in acc)
            rec.acc_z.extend(s.az for s in acc)
        meas = self._camera_sample(rec, traj=traj, t0=t0, x0=x0, gamma=gamma) if rec is not None else None
        if rec is not None:
            self._check_sensors(now, rec)
        bias = rec.bias[0] if rec is not None and rec.bias is not None else 0.0
        # traces: at the accelerometer's sample times, else at this instant
        tt = ts if ts.size else np.array([now])
        if traj is not None and x0 is not None:
            cmd = x0 + gamma * traj.position(tt - t0)
            vel = gamma * traj.velocity(tt - t0)
        else:
            pos = self._position_m()
            cmd = np.full(tt.size, np.nan if pos is None else pos)
            vel = np.zeros(tt.size)
        accel = ax - bias if ts.size else np.full(tt.size, np.nan)
        if meas is not None and meas[0].size:
            measured = np.interp(tt, meas[0], meas[1], left=np.nan, right=meas[1][-1])
        else:
            measured = np.full(tt.size, np.nan)
        self.telemetry.push(t=tt, commanded=cmd, measured=measured, velocity=vel, acceleration=accel)
        self._n_samples += 1
        if self.rig.accel is not None and (self._accel_health is None or self._n_samples % 10 == 0):
            self._accel_health = self.rig.accel.health()   # rate for the UI: not every chunk
        health = self._accel_health
        self.telemetry.update(
            t=now, position_m=self._position_m(), commanded_m=float(cmd[-1]) if np.isfinite(cmd[-1]) else None,
            velocity_mps=float(vel[-1]), acceleration_mps2=float(accel[-1]) if np.isfinite(accel[-1]) else 0.0,
            measured_m=float(meas[1][-1]) if meas is not None and meas[0].size else None,
            camera_fps=self._camera_fps(),
            accel_rate_hz=float(health.rate_hz) if health is not None else 0.0,
            trial_progress=float(min(max(progress, 0.0), 1.0)), queued_s=float(queued_s),
            min_queued_s=min_queued, underruns=self._underruns(), homed=self._homed,
            inputs=tuple(self.rig.inputs.state().active()), message=phase)
        if self.chunk_hooks:
            info = ChunkInfo(now, phase, self._trial_no, progress, self.rig.steps.steps_emitted(),
                             self.rig.steps.position_steps())
            for hook in list(self.chunk_hooks):
                hook(info)

    # ---------------------------------------------------------------- camera / perception
    def _start_perception(self, x_ref_m: float) -> None:
        """Build (once) the perception reader and take a fresh reference with the bed still at
        x_ref_m. Real-time clock: the reader runs on its own thread; virtual clock: the worker feeds
        it synchronously every chunk (deterministic, no frame lost to a racing thread)."""
        if not self.use_camera:
            return
        if self._reader is None:
            try:
                from shakebot_tui.perception.reader import PerceptionReader
            except ImportError:
                self.use_camera = False
                return
            intr = None
            fit = getattr(self._cal, "intrinsics", None)
            if fit is not None and hasattr(fit, "to_camera_intrinsics"):
                intr = fit.to_camera_intrinsics()
            self._reader = PerceptionReader.for_rig(self.rig, sigma=float(getattr(self._cal, "sigma", 1.0)),
                                                    intrinsics=intr)
        self.rig.camera.read()  # frames of the move are not part of this trial
        self._reader.rereference(x_ref_m)
        self._reader.drain()
        if self.clock.realtime:
            self._reader.start()

    def _await_perception(self, rec: _Recorder, until_t: float, max_wait_s: float = 1.5) -> None:
        """Real time: let a lagging reader thread catch up with the trial's frames (bed still)."""
        r = self._reader
        if r is None or not r.running:
            return
        end = self.clock.now() + max_wait_s
        while (not rec.cam_t or rec.cam_t[-1] < until_t) and self.clock.now() < end:
            self._check()
            self._sample(phase="settle", rec=rec)
            self.clock.sleep(0.02)

    def _stop_perception(self) -> None:
        if self._reader is not None and self._reader.running:
            self._reader.stop()

    def _camera_health(self) -> Any:
        """The camera's health: the monitor's latest in real time (never blocks), else asked now."""
        if self._cam_monitor is not None:
            return self._cam_monitor.latest()
        return self.rig.camera.health()

    def _camera_fps(self) -> float:
        if self.rig.camera is None:
            return 0.0
        try:
            return float(self._camera_health().rate_hz)
        except Exception:  # noqa: BLE001
            return 0.0

    def _camera_sample(self, rec: _Recorder, *, traj: Any, t0: float, x0: float | None,
                       gamma: float) -> tuple[np.ndarray, np.ndarray] | None:
        """New tag displacements -> recorder; the position-deviation interlock."""
        r = self._reader
        if r is None:
            return None
        if not r.running:
            r.process(self.rig.camera.read())
        ds = r.drain()
        if not ds:
            return None
        tm = np.fromiter((d.t for d in ds), float, len(ds))
        xm = np.fromiter((d.x_m for d in ds), float, len(ds))
        rec.cam_t.extend(tm.tolist())
        rec.cam_x.extend(xm.tolist())
        # compare each frame with what was commanded AT ITS TIMESTAMP (the reader may lag behind)
        expect = self._cam_expect
        if expect is None:
            return tm, xm
        want = expect(tm)
        dev = np.abs(xm - want)
        k = int(np.argmax(dev))
        tol = self.policy.position_tolerance_m
        if dev[k] > tol:
            self.interlocks.trip("position_deviation",
                                 f"camera measured x = {xm[k] * 1e3:.1f} mm, commanded {want[k] * 1e3:.1f} mm at "
                                 f"t = {tm[k]:.3f} s (|error| {dev[k] * 1e3:.1f} mm > {tol * 1e3:.1f} mm)")
        return tm, xm

    def _check_sensors(self, now: float, rec: _Recorder) -> None:
        lost = self.policy.sensor_lost_s
        if self.rig.accel is not None and self.policy.require_accelerometer:
            last = rec.acc_t[-1] if rec.acc_t else rec.t_begin
            if now - last > lost:
                self.interlocks.trip("accelerometer_lost",
                                     f"no accelerometer samples for {now - last:.2f} s (allowed {lost:g} s)")
        cam = self.rig.camera
        if cam is not None and self.policy.require_camera:
            # Frames are pulled by the perception reader (when running); the driver's health says
            # whether frames arrive at all. Lost for longer than the policy allows = fault.
            h = self._camera_health()
            if h.ok:
                rec.cam_bad_since = None
            else:
                if rec.cam_bad_since is None:
                    rec.cam_bad_since = now
                if now - rec.cam_bad_since >= lost:
                    self.interlocks.trip("camera_lost", f"camera unhealthy for {now - rec.cam_bad_since:.2f} s "
                                                        f"(allowed {lost:g} s): {h.message or 'no frames'}")

    # ---------------------------------------------------------------- motion primitives
    def _stream(self, schedule: Any, traj: Any, *, x0: float | None, phase: str, rec: _Recorder | None = None,
                gamma: float = 1.0) -> StreamStats:
        """Stream `schedule` (times relative to the trajectory start) through the rig's one
        StepStreamer: interlocks checked before every refill, sensors sampled after it. A stall
        (steps already due) is a fault; the output is stopped before anything late plays."""
        motion = phase == "motion"
        t0 = self.streamer.earliest_start()
        if motion:
            self._stream_u0 = self.rig.steps.underruns()
            if x0 is not None:
                self._cam_expect = lambda t: x0 + gamma * traj.position(np.asarray(t) - t0)
        dur = max(traj.duration_s, 1e-9)

        def on_chunk(tick: StreamTick) -> bool:
            self._sample(phase=phase, rec=rec, traj=traj, t0=t0, x0=x0, gamma=gamma,
                         progress=tick.elapsed_s / dur, queued_s=tick.queued_s, min_queued=tick.min_queued_s)
            return False

        try:
            return self.streamer.stream(schedule.times_s, schedule.dirs, duration_s=traj.duration_s, t0=t0,
                                        check=self._check, on_chunk=on_chunk,
                                        tripped=self.interlocks.event.is_set)
        except StreamStall as exc:
            self.interlocks.trip("step_stall", f"{phase}: {exc}")
            raise _Interrupted("fault", self.interlocks.fault.describe() if self.interlocks.fault else str(exc))
        finally:
            self.last_stream = self.streamer.last
            if motion:
                self._motion_stats = self.streamer.last
                self._motion_underruns += self.streamer.last.underruns if self.streamer.last else 0
                self._stream_u0 = None

    def _underruns(self) -> int:
        """Underruns while streaming trial motions (what matters for the motion's timing); the late
        first steps of homing/positioning moves are not counted."""
        live = self.rig.steps.underruns() - self._stream_u0 if self._stream_u0 is not None else 0
        return self._motion_underruns + live

    def _still(self, duration: float, *, phase: str, rec: _Recorder | None) -> None:
        chunk = min(self.policy.chunk_s, float(self.rig.config.stepper.lookahead_s) / 3.0)
        end = self.clock.now() + duration
        while True:
            self._check()
            self._sample(phase=phase, rec=rec)
            now = self.clock.now()
            if now >= end:
                break
            self.clock.sleep(min(chunk, end - now))

    def _move(self, distance_m: float, *, phase: str, rec: _Recorder | None = None) -> None:
        from shakebot_tui.motion.pulses import point_to_point
        from shakebot_tui.motion.stepgen import generate_steps

        if abs(distance_m) < 0.5 * self.step_m:
            return
        traj = point_to_point(distance_m, MOVE_SPEED_MPS, MOVE_ACCEL_MPS2)
        sched = generate_steps(traj, self.step_m, gamma=1.0, merge_s=self._merge_s())
        x0 = self._position_m()
        self._stream(sched, traj, x0=x0, phase=phase, rec=rec)

    # ---------------------------------------------------------------- commands
    def _travel_limits(self) -> tuple[float, float]:
        m = self.rig.config.mechanics
        return m.travel_margin_m, m.travel_between_switches_m - m.travel_margin_m

    def _home(self) -> None:
        from shakebot_tui.calibration.errors import CalibrationStopped, HomingError
        from shakebot_tui.calibration.homing import home

        self._set_state(State.HOMING)
        self.interlocks.expect_limits = True
        self._homed = False
        try:
            res = home(self.rig, step_m=self.step_m, stop_event=self._halt,
                       progress=lambda frac, msg: self.telemetry.update(message=msg, trial_progress=frac))
        except (HomingError, CalibrationStopped) as exc:
            self.rig.steps.stop()
            self.interlocks.expect_limits = False
            if self.interlocks.fault is None and self._shutdown.is_set():
                return
            if self.interlocks.fault is None and self._abort.is_set():
                self._emit(HomingDone(False, "homing aborted by the operator"))
                self._set_state(State.STOPPING)
                self._set_state(State.IDLE)
                return
            if self.interlocks.fault is None:
                self.interlocks.trip("homing_failed", str(exc))
            self._emit(HomingDone(False, str(exc)))
            self._enter_fault(moving=True)
            return
        finally:
            self.interlocks.expect_limits = False
        self._homed = True
        msg = f"homed: x = 0 at the left switch, parked at {res.park_m * 1e3:.1f} mm"
        self.telemetry.update(message=msg, position_m=self._position_m(), homed=True)
        self._emit(HomingDone(True, msg, res))
        self._set_state(State.READY)

    def _calibrate(self, cmd: Calibrate) -> None:
        """Run the procedure on this thread with the interlocks armed (limit switches are the goal
        of homing and the travel count, so they are the procedure's to judge). An e-stop, alarm,
        signal or stall faults the engine; a stuck switch is a homing fault; a measurement out of
        tolerance is only a failed step (the bed stopped normally)."""
        from shakebot_tui.calibration.errors import CalibrationStopped, HomingError, RigStopped
        from shakebot_tui.calibration.procedures import run_calibration

        homed_before = self._homed
        moves = cmd.what != "intrinsics"
        self._set_state(State.CALIBRATING)
        self.interlocks.expect_limits = moves
        if moves:
            self._homed = False   # the procedures home (x = 0 again at the left switch)

        def progress(fraction: float, message: str) -> None:
            self.telemetry.update(message=message, trial_progress=fraction, t=self.clock.now(),
                                  position_m=self.rig.steps.position_steps() * self.step_m)
            self._emit(CalibrationProgress(cmd.what, float(fraction), str(message)))

        try:
            run = run_calibration(self.rig, cmd.what, data_dir=self.data_dir, settings=cmd.settings,
                                  base=cmd.base if cmd.base is not None else self._cal, save_record=False,
                                  progress=progress, stop_event=self._halt)
        except StreamStall as exc:
            self.interlocks.trip("step_stall", f"calibration {cmd.what}: {exc}")
            self._calibration_failed(cmd, exc)
        except (HomingError, RigStopped) as exc:
            if self.interlocks.fault is None:
                self.interlocks.trip("homing_failed" if isinstance(exc, HomingError) else "calibration_failed",
                                     str(exc))
            self._calibration_failed(cmd, exc)
        except Exception as exc:  # noqa: BLE001 - a refused measurement (or a bug): the step failed
            self._homed = homed_before and not isinstance(exc, CalibrationStopped)
            self._calibration_failed(cmd, exc)
        else:
            self._homed = homed_before or moves
            self._end_calibration()
            self._set_state(State.READY if self._homed else State.IDLE)
            self._emit(CalibrationDone(cmd.what, True, run))
        finally:
            self._end_calibration()

    def _end_calibration(self) -> None:
        self.interlocks.expect_limits = False
        self.telemetry.update(position_m=self._position_m(), homed=self._homed)

    def _calibration_failed(self, cmd: Calibrate, exc: BaseException) -> None:
        """The state the failure leaves (FAULTED for a fault), then CalibrationDone(ok=False)."""
        self.rig.steps.stop()
        self._end_calibration()
        if self.interlocks.fault is not None:   # e-stop, alarm, signal, stall: the fault dialog
            self._enter_fault(moving=True)
        elif self._shutdown.is_set():
            pass
        elif self._abort.is_set():
            self._set_state(State.STOPPING)
            self._set_state(State.READY if self._homed else State.IDLE)
        else:
            self._set_state(State.READY if self._homed else State.IDLE)
        self._emit(CalibrationDone(cmd.what, False, error=str(exc)))

    def _jog(self, cmd: Jog) -> None:
        if not self._homed:
            if abs(cmd.delta_m) > JOG_UNHOMED_MAX_M:
                self._refuse(cmd, f"not homed: jogs are limited to {JOG_UNHOMED_MAX_M * 1e3:.0f} mm until the "
                                  f"rig is homed")
                return
            st = self.rig.inputs.state()
            toward = "right_limit" if cmd.delta_m > 0 else "left_limit"
            if getattr(st, toward):
                self._refuse(cmd, f"the {toward.replace('_', ' ')} is active: jog the other way")
                return
            away = "left_limit" if cmd.delta_m > 0 else "right_limit"
            self._positioning(cmd, cmd.delta_m, ignore=frozenset({away}) if getattr(st, away) else frozenset())
            return
        self._move_cmd(cmd, self._position_m() + cmd.delta_m)

    def _move_cmd(self, cmd: Any, target: float) -> None:
        lo, hi = self._travel_limits()
        if not lo <= target <= hi:
            self._refuse(cmd, f"target x = {target * 1e3:.1f} mm is outside the usable travel "
                              f"[{lo * 1e3:.1f}, {hi * 1e3:.1f}] mm")
            return
        self._positioning(cmd, target - self._position_m())

    def _positioning(self, cmd: Any, distance: float, ignore: frozenset = frozenset()) -> None:
        self._set_state(State.POSITIONING)
        self._ignore_limits = ignore
        try:
            self._move(distance, phase="moving")
        except _Interrupted as it:
            self._finish_interrupted(it, moving=True)
            return
        finally:
            self._ignore_limits = frozenset()
        self._set_state(State.READY if self._homed else State.IDLE)

    def _finish_interrupted(self, it: _Interrupted, *, moving: bool) -> None:
        self.rig.steps.stop()
        if it.kind == "fault":
            self._enter_fault(moving=moving)
        elif it.kind == "abort":
            self._set_state(State.STOPPING)
            self._set_state(State.READY if self._homed else State.IDLE)
        # shutdown: leave the state; the loop ends

    def _preflight(self, cmd: RunTrial) -> TrialPlan:
        if getattr(self._cal, "nominal", False) and not cmd.accept_nominal:
            raise PreflightError("the rig has no calibration: calibrate it (shakebot calibrate) or accept the "
                                 "nominal values for this trial (accept_nominal / --accept-nominal)")
        if not self._homed:
            raise PreflightError("the rig is not homed: home it first")
        st = self.rig.inputs.state()
        if st.active():
            raise PreflightError(f"inputs active: {', '.join(st.active())} (clear them before a trial)")
        if self.rig.accel is not None and self.policy.require_accelerometer:
            h = self.rig.accel.health()
            if not h.ok:
                raise PreflightError(f"accelerometer not healthy: {h.message or 'no data'}")
        if self.rig.camera is not None and self.policy.require_camera:
            h = self._camera_health()
            if not h.ok:
                raise PreflightError(f"camera not healthy: {h.message or 'no frames'}")
        cfg = self.rig.config
        if cmd.caps is not None:  # a stricter envelope for this trial (classroom): never looser
            cfg = dataclasses.replace(cfg, mechanics=cmd.caps.apply(cfg.mechanics))
        return plan_trial(cmd.motion, cmd.specimen, cfg, gamma=self.gamma)

    def _run_trial(self, cmd: RunTrial) -> None:
        try:
            plan = self._preflight(cmd)
        except PreflightError as exc:
            self._refuse(cmd, str(exc))
            return
        from shakebot_tui.motion.stepgen import generate_steps

        spec = {k: v for k, v in asdict(cmd.specimen).items() if v is not None}
        if self.session.meta.get("specimen") != spec:
            self.session.update_meta(specimen=spec)   # session.toml (atomic) names the specimen
        n = self.session.reserve_trial()
        self._trial_no = n
        row = base_row(n, plan, cmd.specimen, self._cal)
        self.telemetry.update(trial_number=n, trial_progress=0.0, min_queued_s=None)
        self.telemetry.clear_traces()
        self._set_state(State.RUNNING)
        self._emit(TrialStarted(n, cmd.motion, cmd.specimen))
        steps0 = self.rig.steps.steps_emitted()
        self._motion_stats = None
        rec: _Recorder | None = None
        stats: StreamStats | None = None
        sched = None
        t0 = None
        interrupted: _Interrupted | None = None
        specimen_response = None
        try:
            self._move(plan.start_m - self._position_m(), phase="moving to start")
            if self.rig.specimen is not None:
                sp = cmd.specimen
                if sp.half_width_m and sp.half_height_m and hasattr(self.rig.specimen, "set_geometry"):
                    self.rig.specimen.set_geometry(sp.half_width_m, sp.half_height_m)
                self.rig.specimen.reset()
            rec = _Recorder(t_begin=self.clock.now())
            self._cam_expect = lambda t: np.full(np.shape(t), plan.start_m)
            self._start_perception(plan.start_m)
            self._still(self.policy.baseline_s, phase="baseline", rec=rec)
            if rec.acc_t:
                rec.bias = np.array([np.mean(rec.acc_x), np.mean(rec.acc_y), np.mean(rec.acc_z)])
            sched = generate_steps(plan.desired, self.step_m, gamma=self.gamma, merge_s=self._merge_s())
            stats = self._stream(sched, plan.desired, x0=plan.start_m, phase="motion", rec=rec, gamma=self.gamma)
            self._still(self.policy.settle_s, phase="settle", rec=rec)
            self._await_perception(rec, self.clock.now() - 0.05)
            if self.rig.specimen is not None:
                specimen_response = self.rig.specimen.response()
            self._move(plan.start_m - self._position_m(), phase="returning")
        except _Interrupted as it:
            interrupted = it
            self.rig.steps.stop()
        except Exception as exc:  # noqa: BLE001
            self.interlocks.trip("worker_exception", _exc_text(exc))
            interrupted = _Interrupted("fault", self.interlocks.fault.describe())
        self._stop_perception()
        self._cam_expect = None
        stats = self._motion_stats
        t0 = stats.t_start if stats is not None else None   # the motion's t = 0 on the rig clock
        row.update(outcome="completed" if interrupted is None else "aborted",
                   reason=None if interrupted is None else interrupted.reason,
                   steps_emitted=self.rig.steps.steps_emitted() - steps0,
                   underruns=stats.underruns if stats else 0,
                   min_queued_s=stats.min_queued_s if stats else None)
        # the table shook: the row is recorded whatever fails from here on (a full disk, a bad sample)
        report = None
        if rec is not None:
            try:
                report = self._achieved(row, rec, plan, stats, t0, interrupted, specimen_response)
            except Exception as exc:  # noqa: BLE001
                self._emit(Message(f"trial {n}: achieved motion not computed: {_exc_text(exc)}", "error"))
            try:
                ts = self._timeseries(rec, plan, sched, t0, stats)
                row["timeseries"] = self.session.write_timeseries(n, ts).name
            except Exception as exc:  # noqa: BLE001
                self._emit(Message(f"trial {n}: time series not saved: {_exc_text(exc)}", "error"))
        stored = self.session.append_trial(row)
        self._emit(TrialCompleted(stored, report))
        if interrupted is None:
            self._set_state(State.READY)
        else:
            self._finish_interrupted(interrupted, moving=True)

    def _achieved(self, row: dict, rec: _Recorder, plan: TrialPlan, stats: StreamStats | None,
                  t0: float | None, interrupted: _Interrupted | None, specimen_response: Any) -> dict:
        """Achieved peaks and the perception report into `row`; returns the trial's report."""
        ta, ax, tc, xc = rec.arrays()
        achieved = None
        if t0 is not None:
            row.update(achieved_peaks(ta[ta >= t0], ax[ta >= t0], tc[tc >= t0], xc[tc >= t0], plan.start_m))
            if interrupted is None and tc.size >= 5 and ta.size >= 8:
                achieved = self._perception_report(plan, rec, t0)
                if achieved is not None:
                    d = achieved.as_dict()
                    row.update({k: d[k] for k in ("achieved_pga_g", "achieved_pgv_mps", "achieved_pgd_m")})
        return {"desired": {"pga_g": row.get("desired_pga_g"), "pgv_mps": row.get("desired_pgv_mps"),
                            "pgd_m": row.get("desired_pgd_m")},
                "achieved": {"pga_g": row.get("achieved_pga_g"), "pgv_mps": row.get("achieved_pgv_mps"),
                             "pgd_m": row.get("achieved_pgd_m")},
                "specimen_response": specimen_response,
                "perception": achieved,
                "stream": asdict(stats) if stats else None}

    def _perception_report(self, plan: TrialPlan, rec: _Recorder, t0: float) -> Any:
        """perception.report.trial_report on the trial's tags + accelerometer (None if unavailable)."""
        try:
            from shakebot_tui.perception.report import achieved_report
        except ImportError:
            return None
        d = plan.desired
        acc = np.column_stack([rec.acc_x, rec.acc_y, rec.acc_z])
        try:
            return achieved_report(d.t, self.gamma * d.x, self.gamma * d.v, self.gamma * d.a,
                                   camera=(np.asarray(rec.cam_t) - 0.0, np.asarray(rec.cam_x)),
                                   accel=(np.asarray(rec.acc_t), acc), t0=t0, kind=d.kind,
                                   settle_s=self.policy.settle_s)
        except (ValueError, np.linalg.LinAlgError) as exc:
            self._emit(Message(f"achieved-motion report not computed: {exc}", "warning"))
            return None

    def _timeseries(self, rec: _Recorder, plan: TrialPlan, sched: Any, t0: float | None,
                    stats: StreamStats | None) -> dict[str, np.ndarray]:
        from shakebot_tui.motion.stepgen import stepped_position

        t_end = self.clock.now()
        ref = t0 if t0 is not None else rec.t_begin
        grid = np.arange(rec.t_begin, t_end + 1e-12, TIMESERIES_DT)
        rel = grid - ref
        desired = np.where(rel >= 0, plan.start_m + plan.desired.position(np.maximum(rel, 0.0)), plan.start_m)
        commanded = np.where(rel >= 0, plan.start_m + self.gamma * plan.desired.position(np.maximum(rel, 0.0)),
                             plan.start_m)
        if sched is not None and t0 is not None:
            t_stop = stats.t_stop if stats is not None and stats.t_stop is not None else np.inf
            stepped = plan.start_m + stepped_position(sched, np.minimum(rel, t_stop - ref))
        else:
            stepped = np.full(grid.size, plan.start_m)
        ta, ax, tc, xc = rec.arrays()
        acc = _interp_or_nan(grid, ta, ax)
        meas = _interp_or_nan(grid, tc, xc)
        return {"t_s": rel, "desired_m": desired, "commanded_m": commanded, "stepped_m": stepped,
                "measured_m": meas, "accel_mps2": acc}


def merge_window_s(cfg: Any) -> float:
    """Opposite steps closer than this (s) are cancelled by step generation: the step drivers need
    pulse width + DIR setup (+2 us rounding) around a reversal, so a reversal grazing a half-step
    boundary that closely would be refused mid-motion. Cancelling the pair costs under a nanometre."""
    return cfg.stepper.pulse_width_s + cfg.mechanics.dir_setup_s + 3e-6


def _interp_or_nan(grid: np.ndarray, t: np.ndarray, y: np.ndarray) -> np.ndarray:
    if t.size < 2:
        return np.full(grid.size, np.nan)
    order = np.argsort(t, kind="stable")
    t, y = t[order], y[order]
    out = np.interp(grid, t, y)
    out[(grid < t[0]) | (grid > t[-1])] = np.nan
    return out


def _exc_text(exc: BaseException) -> str:
    tb = traceback.extract_tb(exc.__traceback__)
    where = f" at {Path(tb[-1].filename).name}:{tb[-1].lineno}" if tb else ""
    return f"{type(exc).__name__}: {exc}{where}"


def _rig_section(rig: Any) -> dict:
    cfg = rig.config
    return {"name": cfg.name, "kind": cfg.kind, "source": cfg.source, "mechanics": asdict(cfg.mechanics),
            "lookahead_s": cfg.stepper.lookahead_s}


def _cal_section(cal: Any) -> dict:
    if hasattr(cal, "to_toml_dict") and not getattr(cal, "nominal", False):
        try:
            return cal.to_toml_dict()
        except Exception:  # noqa: BLE001
            pass
    return {"id": getattr(cal, "id", None), "nominal": bool(getattr(cal, "nominal", True)),
            "step_m": float(getattr(cal, "step_m", 0.0)), "sigma": float(getattr(cal, "sigma", 1.0)),
            "gamma": float(getattr(cal, "gamma", 1.0))}
