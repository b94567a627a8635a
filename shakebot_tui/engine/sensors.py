"""The engine's sensor side: read the accelerometer and the camera between streamed chunks, record
a trial's samples, run the tag perception, trip the sensor interlocks (accelerometer or camera
lost, position deviation) and publish the live telemetry. Runs in the worker thread."""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable, Protocol

import numpy as np

from drivers.base import SensorHealth
from shakebot_tui.engine.deviation import worst_deviation
from shakebot_tui.engine.faults import InterlockPolicy
from shakebot_tui.engine.interlocks import Interlocks
from shakebot_tui.engine.telemetry import Telemetry
from shakebot_tui.motion.trajectory import Trajectory
from shakebot_tui.perception.budget import BudgetPolicy

if TYPE_CHECKING:
    from drivers.base import Clock
    from drivers.rigtypes import Rig
    from shakebot_tui.calibration.record import CalibrationRecord
    from shakebot_tui.perception.reader import PerceptionReader

SENSOR_X = np.array([1.0, 0.0, 0.0])   # the bed axis assumed in the sensor frame until identified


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
class Recorder:
    """Sensor data of one trial (absolute clock times, s; accelerations m/s^2; positions m)."""

    t_begin: float
    acc_t: list[float] = field(default_factory=list)
    acc_x: list[float] = field(default_factory=list)
    acc_y: list[float] = field(default_factory=list)
    acc_z: list[float] = field(default_factory=list)
    cam_t: list[float] = field(default_factory=list)
    cam_x: list[float] = field(default_factory=list)
    cam_bad_since: float | None = None
    cam_interval_s: float | None = None   # the tracked frame interval when the reader skipped frames, s
    bias: np.ndarray | None = None       # accelerometer mean over the still baseline (gravity + bias)
    axis: np.ndarray = field(default_factory=lambda: SENSOR_X.copy())  # bed axis, sensor frame

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(accelerometer t, bias-free acceleration along the bed axis, camera t, camera x)."""
        t = np.asarray(self.acc_t, dtype=float)
        xyz = np.column_stack([np.asarray(v, dtype=float) for v in (self.acc_x, self.acc_y, self.acc_z)])
        bias = self.bias if self.bias is not None else np.zeros(3)
        ax = (xyz - bias) @ self.axis if t.size else np.zeros(0)
        return t, ax, np.asarray(self.cam_t, dtype=float), np.asarray(self.cam_x, dtype=float)

    def take_bias(self) -> None:
        """The baseline's mean (gravity + sensor bias), removed from every later reading."""
        if self.acc_t:
            self.bias = np.array([np.mean(self.acc_x), np.mean(self.acc_y), np.mean(self.acc_z)])


def accel_axis(calibration: CalibrationRecord | None) -> np.ndarray:
    """The accelerometer's bed axis (unit, sensor frame) as identified at calibration (the record's
    dynamics.extra.accel_axis); the sensor's x when the table was never identified."""
    dyn = calibration.dynamics if calibration is not None else None
    v = dyn.extra.get("accel_axis") if dyn is not None else None
    if not isinstance(v, (list, tuple)) or len(v) != 3:
        return SENSOR_X.copy()
    a = np.asarray(v, dtype=float)
    n = float(np.linalg.norm(a))
    return a / n if np.all(np.isfinite(a)) and n > 0.5 else SENSOR_X.copy()


_DEVIATION_FRAMES = 400   # the most recent frames the deviation check looks at (4 s at 100 fps)


class Monitored(Protocol):
    """A device that reports its health (drivers.base.Camera, Accelerometer)."""

    def health(self) -> SensorHealth: ...


class HealthMonitor:
    """Polls a device's health() on its own thread and keeps the latest answer, so the worker never
    waits on a driver lock (the sim camera renders a batch of frames under its lock)."""

    def __init__(self, device: Monitored, period_s: float = 0.02) -> None:
        self.device = device
        self.period_s = period_s
        self._latest: SensorHealth | None = None   # set by start()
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
                self._latest = SensorHealth(ok=False, message=f"health() failed: {exc}")

    def latest(self) -> SensorHealth | None:
        """The last answer; None only before start()."""
        return self._latest

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(1.0)


class Owner(Protocol):
    """What the sensors read of the worker they serve."""

    homed: bool
    trial_no: int
    calibration_record: CalibrationRecord
    chunk_hooks: list[Callable[[ChunkInfo], None]]

    def position_m(self) -> float | None: ...

    def underruns(self) -> int: ...


@dataclass(frozen=True)
class MotionCommand:
    """The motion being streamed, to compare sensors with: bed x = x0 + gamma * traj(t - t0)."""

    traj: Trajectory
    t0: float
    x0: float
    gamma: float = 1.0

    def position(self, t: np.ndarray) -> np.ndarray:
        return self.x0 + self.gamma * self.traj.position(np.asarray(t) - self.t0)

    def velocity(self, t: np.ndarray) -> np.ndarray:
        return self.gamma * self.traj.velocity(np.asarray(t) - self.t0)


class Sensors:
    """Accelerometer + camera sampling, perception and the sensor interlocks for one engine."""

    def __init__(self, rig: Rig, clock: Clock, policy: InterlockPolicy, telemetry: Telemetry,
                 interlocks: Interlocks, owner: Owner, *, use_camera: bool) -> None:
        self.rig, self.clock, self.policy = rig, clock, policy
        self.telemetry, self.interlocks, self.owner = telemetry, interlocks, owner
        self.use_camera = use_camera
        self.reader: PerceptionReader | None = None   # on rig.camera, built by start_perception()
        self.expect: Callable[[np.ndarray], np.ndarray] | None = None   # commanded x at frame times
        self.tracking_allowance_m = 0.0   # what the identified plant explains (deviation.tracking_allowance)
        # the tracker's CPU budget (perception.budget) on a real-time clock only: a virtual clock has
        # no deadline to miss (the worker waits for the reader); set before the first trial to change
        self.budget: BudgetPolicy | None = BudgetPolicy() if getattr(clock, "realtime", True) else None
        self._monitor: HealthMonitor | None = None
        self._accel_health: SensorHealth | None = None
        self._n = 0

    def start(self) -> None:
        if self.rig.camera is not None and getattr(self.clock, "realtime", True):
            self._monitor = HealthMonitor(self.rig.camera)
            self._monitor.start()

    def stop(self) -> None:
        self.stop_perception()
        if self._monitor is not None:
            self._monitor.stop()

    # ---------------------------------------------------------------- health
    def camera_health(self) -> SensorHealth:
        """The camera's health: the monitor's latest in real time (never blocks), else asked now.
        Only for a rig with a camera."""
        if self._monitor is not None:
            latest = self._monitor.latest()
            if latest is not None:   # always, once started
                return latest
        if self.rig.camera is None:
            raise RuntimeError("camera_health(): the rig has no camera")
        return self.rig.camera.health()

    def camera_fps(self) -> float:
        if self.rig.camera is None:
            return 0.0
        try:
            return float(self.camera_health().rate_hz)
        except Exception:  # noqa: BLE001
            return 0.0

    # ---------------------------------------------------------------- perception
    def start_perception(self, x_ref_m: float, calibration: CalibrationRecord) -> None:
        """Build (once) the perception reader and take a fresh reference with the bed still at
        x_ref_m. Real-time clock: the reader runs on its own thread; virtual clock: the worker feeds
        it synchronously every chunk (deterministic, no frame lost to a racing thread)."""
        if not self.use_camera:
            return
        if self.reader is None:
            from shakebot_tui.perception.reader import PerceptionReader

            fit = getattr(calibration, "intrinsics", None)
            intr = fit.to_camera_intrinsics() if fit is not None else None
            self.reader = PerceptionReader.for_rig(self.rig, sigma=float(calibration.sigma), intrinsics=intr,
                                                   budget=self.budget)
        r = self.reader
        r.camera.read()  # rig.camera: frames of the move are not part of this trial
        r.rereference(x_ref_m)
        r.drain()
        if self.clock.realtime:
            r.start()

    def await_perception(self, rec: Recorder, until_t: float, check: Callable[[], None],
                         max_wait_s: float = 1.5) -> None:
        """Real time: let a lagging reader thread catch up with the trial's frames (bed still)."""
        r = self.reader
        if r is None or not r.running:
            return
        end = self.clock.now() + max_wait_s
        while (not rec.cam_t or rec.cam_t[-1] < until_t) and self.clock.now() < end:
            check()
            self.sample(phase="settle", rec=rec)
            self.clock.sleep(0.02)

    def stop_perception(self) -> None:
        if self.reader is not None and self.reader.running:
            self.reader.stop()
        self.telemetry.update(**self.perception_status(active=False))

    def perception_status(self, *, active: bool) -> dict[str, int | float | str]:
        """The tracker's CPU-budget state for the telemetry (perception.budget): decimation, tracked
        frames/s and the reason it skips frames; the neutral values when it is not active."""
        r = self.reader
        if r is None or not active:
            return {"camera_decimation": 1, "camera_processed_fps": 0.0, "perception_note": ""}
        st = r.stats
        return {"camera_decimation": st.decimation, "camera_processed_fps": st.processed_fps,
                "perception_note": st.budget_reason}

    def tracked_interval_s(self) -> float | None:
        """The longest interval (s) the reader tracked frames at since the trial's reference, when
        it skipped frames (n / camera fps); None when it tracked every frame."""
        worst = self.reader.worst_budget() if self.reader is not None else None
        if worst is None or worst.decimation <= 1 or worst.camera_fps <= 0:
            return None
        return worst.decimation / worst.camera_fps

    def budget_note(self) -> str | None:
        """The most degraded CPU-budget state since the trial's reference, as one line (None: every
        frame was tracked)."""
        worst = self.reader.worst_budget() if self.reader is not None else None
        return worst.reason if worst is not None and worst.degraded else None

    def _camera(self, rec: Recorder) -> tuple[np.ndarray, np.ndarray] | None:
        """New tag displacements -> recorder; the position-deviation interlock."""
        r = self.reader
        if r is None:
            return None
        if not r.running:
            r.process(r.camera.read())   # r.camera is rig.camera
        ds = r.drain()
        if not ds:
            return None
        tm = np.fromiter((d.t for d in ds), float, len(ds))
        xm = np.fromiter((d.x_m for d in ds), float, len(ds))
        rec.cam_t.extend(tm.tolist())
        rec.cam_x.extend(xm.tolist())
        # each new frame against the expected bed position, the camera's latency and the table's
        # lag removed (engine.deviation): only what no common lag explains is a deviation
        if self.expect is not None:
            d = worst_deviation(np.asarray(rec.cam_t[-_DEVIATION_FRAMES:]), np.asarray(rec.cam_x[-_DEVIATION_FRAMES:]),
                                self.expect, new=min(len(ds), _DEVIATION_FRAMES), max_lag_s=self.policy.camera_lag_max_s)
            tol = self.policy.position_tolerance_m + self.tracking_allowance_m
            if d is not None and d.error_m > tol:
                self.interlocks.trip("position_deviation",
                                     f"camera measured x = {d.measured_m * 1e3:.1f} mm, expected {d.expected_m * 1e3:.1f} mm "
                                     f"at t = {d.t:.3f} s with the best lag {d.lag_s * 1e3:.0f} ms "
                                     f"(|error| {d.error_m * 1e3:.1f} mm > {tol * 1e3:.1f} mm)")
        return tm, xm

    def _check_lost(self, now: float, rec: Recorder) -> None:
        lost = self.policy.sensor_lost_s
        if self.rig.accel is not None and self.policy.require_accelerometer:
            last = rec.acc_t[-1] if rec.acc_t else rec.t_begin
            if now - last > lost:
                self.interlocks.trip("accelerometer_lost",
                                     f"no accelerometer samples for {now - last:.2f} s (allowed {lost:g} s)")
        if self.rig.camera is not None and self.policy.require_camera:
            # Frames are pulled by the perception reader (when running); the driver's health says
            # whether frames arrive at all. Lost for longer than the policy allows = fault.
            h = self.camera_health()
            if h.ok:
                rec.cam_bad_since = None
                return
            if rec.cam_bad_since is None:
                rec.cam_bad_since = now
            if now - rec.cam_bad_since >= lost:
                self.interlocks.trip("camera_lost", f"camera unhealthy for {now - rec.cam_bad_since:.2f} s "
                                                    f"(allowed {lost:g} s): {h.message or 'no frames'}")

    # ---------------------------------------------------------------- sampling
    def _accelerometer(self, rec: Recorder | None) -> tuple[np.ndarray, np.ndarray]:
        acc = self.rig.accel.read() if self.rig.accel is not None else []
        if not acc:
            return np.zeros(0), np.zeros(0)
        ts = np.fromiter((s.t for s in acc), float, len(acc))
        xyz = np.array([(s.ax, s.ay, s.az) for s in acc], dtype=float)
        if rec is not None:
            rec.acc_t.extend(ts.tolist())
            rec.acc_x.extend(xyz[:, 0].tolist())
            rec.acc_y.extend(xyz[:, 1].tolist())
            rec.acc_z.extend(xyz[:, 2].tolist())
        bias = rec.bias if rec is not None and rec.bias is not None else None
        axis = rec.axis if rec is not None else accel_axis(self.owner.calibration_record)
        # outside a trial there is no still baseline: the live gauge shows the raw projection
        return ts, (xyz - bias) @ axis if bias is not None else xyz @ axis

    def sample(self, *, phase: str, rec: Recorder | None, command: MotionCommand | None = None,
               progress: float = 0.0, queued_s: float = 0.0, min_queued: float | None = None) -> None:
        """Read both sensors (into rec during a trial), check them, publish traces and telemetry,
        then call the chunk hooks."""
        now = self.clock.now()
        ts, ax = self._accelerometer(rec)
        meas = self._camera(rec) if rec is not None else None
        if rec is not None:
            self._check_lost(now, rec)
        tt = ts if ts.size else np.array([now])   # traces: at the accelerometer's sample times
        if command is not None:
            cmd, vel = command.position(tt), command.velocity(tt)
        else:
            pos = self.owner.position_m()
            cmd, vel = np.full(tt.size, np.nan if pos is None else pos), np.zeros(tt.size)
        accel = ax if ts.size else np.full(tt.size, np.nan)
        measured_m: float | None = None   # the latest camera x
        if meas is not None and meas[0].size > 0:
            measured = np.interp(tt, meas[0], meas[1], left=np.nan, right=meas[1][-1])
            measured_m = float(meas[1][-1])
        else:
            measured = np.full(tt.size, np.nan)
        self.telemetry.push(t=tt, commanded=cmd, measured=measured, velocity=vel, acceleration=accel)
        self._n += 1
        if self.rig.accel is not None and (self._accel_health is None or self._n % 10 == 0):
            self._accel_health = self.rig.accel.health()   # rate for the UI: not every chunk
        health = self._accel_health
        o = self.owner
        self.telemetry.update(
            t=now, position_m=o.position_m(), commanded_m=float(cmd[-1]) if np.isfinite(cmd[-1]) else None,
            velocity_mps=float(vel[-1]), acceleration_mps2=float(accel[-1]) if np.isfinite(accel[-1]) else 0.0,
            measured_m=measured_m, camera_fps=self.camera_fps(),
            accel_rate_hz=float(health.rate_hz) if health is not None else 0.0,
            trial_progress=float(min(max(progress, 0.0), 1.0)), queued_s=float(queued_s),
            min_queued_s=min_queued, underruns=o.underruns(), homed=o.homed,
            inputs=tuple(self.rig.inputs.state().active()), message=phase,
            **self.perception_status(active=rec is not None or (self.reader is not None and self.reader.running)))
        if o.chunk_hooks:
            info = ChunkInfo(now, phase, o.trial_no, progress, self.rig.steps.steps_emitted(),
                             self.rig.steps.position_steps())
            for hook in list(o.chunk_hooks):
                hook(info)
