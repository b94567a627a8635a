"""SimWorld: the simulated Shakebot, binding clock, plant, step output, inputs and fault injection;
the sensors (accelerometer, camera, specimen) attach to it (drivers.sim.build assembles the rig).

The world advances lazily: every driver query first brings it to clock.now() (sync()), and a
virtual clock's sleep() advances it too. Advancing executes the emitted steps in the plant, finds
limit-switch edges (stopping exactly at an edge so its callbacks run before anything later
happens: like a hardware interrupt, a callback that calls steps.stop() stops the steps after the
edge), applies scheduled faults and lets the sensors emit what they measured. Everything is
serialised by one re-entrant lock, so the engine, perception and UI threads may all query it.
"""

from __future__ import annotations

import logging
import threading
import weakref
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from drivers.base import INPUT_NAMES, InputState
from drivers.rigconfig import RigConfig
from drivers.sim.clock import SimClock
from drivers.sim.config import SimConfig
from drivers.sim.faults import SimFaults
from drivers.sim.inputs import SimInputs
from drivers.sim.plant import Plant, PlantLimits
from drivers.sim.steps import SimStepOutput
from drivers.validate import ConfigError

if TYPE_CHECKING:
    from drivers.sim.boards import BoardViews

MAX_CHUNK_S = 0.25  # longest stretch simulated in one piece, s

Event = tuple[str, bool, float]


def _latched(on: np.ndarray, off: np.ndarray, init: bool) -> np.ndarray:
    """State of a switch with hysteresis: set where `on`, cleared where `off`, else held."""
    n = len(on)
    ev = np.where(on, 1, np.where(off, 0, -1))
    idx = np.where(ev >= 0, np.arange(n), -1)
    np.maximum.accumulate(idx, out=idx)
    return np.where(idx >= 0, ev[np.maximum(idx, 0)] == 1, init)


def _switch_states(x: np.ndarray, lim: PlantLimits, left: bool, right: bool
                   ) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Latched left/right switch states along x (None: constant at the given state)."""
    lo, hi = float(x.min()), float(x.max())
    ls = rs = None
    # fast path: nowhere near a trip or release point, the state cannot change
    if not ((not left and lo <= lim.left_trip_m) or (left and hi > lim.left_trip_m + lim.hysteresis_m)):
        pass
    else:
        ls = _latched(x <= lim.left_trip_m, x > lim.left_trip_m + lim.hysteresis_m, left)
    if not ((not right and hi >= lim.right_trip_m) or (right and lo < lim.right_trip_m - lim.hysteresis_m)):
        pass
    else:
        rs = _latched(x >= lim.right_trip_m, x < lim.right_trip_m - lim.hysteresis_m, right)
    return ls, rs


class SimWorld:
    """The digital twin. `clock`, `steps`, `inputs`, `faults`, `plant`, `config` (SimConfig with
    the hidden truths), `true_position(t)`, `true_acceleration(t0, t1)`."""

    def __init__(self, cfg: RigConfig, sim: SimConfig, camera_faults: Any = None) -> None:
        self.rig_config = cfg
        self.config = sim
        self.truth = sim.truth
        self.lock = threading.RLock()
        self.clock = SimClock(realtime=sim.realtime)
        self.rng = np.random.default_rng(sim.seed)
        self.t = 0.0
        mech = cfg.mechanics
        _check_start(cfg, sim)
        self.plant = Plant(sim.truth, step_m=mech.step_m, travel_m=mech.travel_between_switches_m,
                           start_m=sim.start_position_m, rate_hz=sim.plant_rate_hz,
                           history_s=sim.history_s, torque_force_n=mech.motor_torque_nm / mech.pulley_radius_m,
                           carriage_mass_kg=mech.carriage_mass_kg)
        self.steps = SimStepOutput(self, pulse_width_s=cfg.stepper.pulse_width_s,
                                   dir_setup_s=mech.dir_setup_s)
        self.inputs = SimInputs(self)
        self.faults = SimFaults(self, camera_faults)
        lim = self.plant.limits
        x0 = sim.start_position_m
        self._switch = {"left_limit": x0 <= lim.left_trip_m, "right_limit": x0 >= lim.right_trip_m}
        self._reported = self._compose()
        self._delayed: list[Event] = []         # input edges on their way to the callbacks
        self._emitters: list[Callable[[float, float], None]] = []
        self.accelerometer_device: Any = None   # drivers.sim.accelerometer.SimHWT905 when attached
        self._schedule = self._build_schedule(sim)
        self._tls = threading.local()
        self._closed = threading.Event()
        self.clock.bind(self.advance_to)
        self._ticker: threading.Thread | None = None
        if sim.realtime:
            self._ticker = threading.Thread(target=_tick, args=(weakref.ref(self), 1.0 / sim.tick_hz,
                                                                self._closed),
                                            name="sim-world", daemon=True)
            self._ticker.start()

    # ---------------------------------------------------------------- truth
    @property
    def true_step_m(self) -> float:
        """Hidden truth: bed travel per motor step, m."""
        return self.plant.step_true_m

    @property
    def true_travel_m(self) -> float:
        """Hidden truth: distance between the two switch trip points, m."""
        return self.plant.limits.right_trip_m

    def true_position(self, t: np.ndarray | float) -> np.ndarray:
        """True bed x (m, bed coordinate) at clock times t (clamped to the simulated span)."""
        self.sync()
        with self.lock:
            return self.plant.position(np.asarray(t, dtype=float))

    def true_velocity(self, t: np.ndarray | float) -> np.ndarray:
        self.sync()
        with self.lock:
            return self.plant.velocity(np.asarray(t, dtype=float))

    def true_acceleration(self, t0: float, t1: float) -> tuple[np.ndarray, np.ndarray]:
        """True bed acceleration samples (t, a) with t0 <= t <= t1 at the plant rate (>= 1 kHz)."""
        self.sync()
        with self.lock:
            dt = self.plant.dt
            k, rows = self.plant.series.window(int(np.ceil(t0 / dt - 1e-9)), int(np.floor(t1 / dt + 1e-9)))
            return k * dt, rows[2].copy()

    def board_views(self, n: int, *, seed: int = 0) -> BoardViews:
        """n views of a calibration board rendered through the hidden TRUE camera of this rig (what
        the operator's photos would be), for the intrinsics calibration on the simulated rig."""
        from drivers.sim.boards import render_board_views

        cfg = self.rig_config
        return render_board_views(n, seed=seed, camera_cfg=cfg.camera, sim=cfg.sim, source=cfg.source)

    def set_payload_mass(self, kg: float) -> None:
        """Mass on the bed (kg): lowers the acceleration the motor can really give."""
        if not 0.0 <= float(kg) <= 500.0:
            raise ValueError(f"payload mass = {kg!r} kg: must be in [0, 500]")
        with self.lock:
            self.plant.payload_kg = float(kg)

    # --------------------------------------------------------------- inputs
    def _compose(self) -> InputState:
        f = self.faults
        return InputState(
            left_limit=self._switch["left_limit"] or "left_limit" in f.forced_limits,
            right_limit=self._switch["right_limit"] or "right_limit" in f.forced_limits,
            estop=f.estop, alarm=f.alarm)

    def input_state(self) -> InputState:
        with self.lock:
            return self._reported

    def _edges(self, t: float) -> list[Event]:
        """Compare the inputs with what was last reported; returns the edges due for the callbacks
        now (locked). The levels (state(), the motor's enable) change at once; with a hidden
        input latency the callbacks hear of an edge that much later, stamped with that later time
        (as gpiozero's callbacks are)."""
        new = self._compose()
        old = self._reported
        self._reported = new
        self.plant.motor_enabled = not (new.estop or new.alarm)
        edges = [(n, getattr(new, n), t) for n in INPUT_NAMES if getattr(new, n) != getattr(old, n)]
        lat = self.truth.input_latency_s
        if lat <= 0:
            return edges
        self._delayed.extend((name, active, t_edge + lat) for name, active, t_edge in edges)
        due = [e for e in self._delayed if e[2] <= t + 1e-12]
        self._delayed = [e for e in self._delayed if e[2] > t + 1e-12]
        return due

    def set_fault(self, apply: Callable[[], None]) -> None:
        """Bring the world to now, change a fault, report any input edge at once."""
        self.sync()
        with self.lock:
            apply()
            events = self._edges(max(self.t, self.clock.now()))
        self._fire(events)

    def schedule_fault(self, t_s: float, apply: Callable[[], None]) -> None:
        """Run apply() when the world reaches clock time t_s (at once if it is past)."""
        with self.lock:
            self._schedule.append((float(t_s), apply))
            self._schedule.sort(key=lambda it: it[0])

    def _fire(self, events: list[Event]) -> None:
        for name, active, t in events:
            self.inputs.fire(name, active, t)

    # -------------------------------------------------------------- advance
    def add_emitter(self, emit: Callable[[float, float], None]) -> None:
        """emit(t0, t1) runs (locked) after every advance from t0 to t1 (sensors)."""
        self._emitters.append(emit)

    def sync(self) -> None:
        """Advance the world to the clock's now."""
        self.advance_to(self.clock.now())

    def advance_to(self, t_target: float) -> None:
        if getattr(self._tls, "busy", False):
            return  # a callback running inside an advance: the world is already current
        self._tls.busy = True
        try:
            while True:
                with self.lock:
                    if self.t >= t_target:
                        return
                    events = self._advance_piece(t_target)
                self._fire(events)
        finally:
            self._tls.busy = False

    def _advance_piece(self, t_target: float) -> list[Event]:
        """Simulate one piece: up to t_target, the next scheduled fault, MAX_CHUNK_S, or the
        first limit-switch edge, whichever comes first (locked)."""
        t0 = self.t
        t1 = min(t_target, t0 + MAX_CHUNK_S)
        if self._schedule and self._schedule[0][0] < t1:
            t1 = max(self._schedule[0][0], t0)
        if self._delayed:  # stop where a delayed input edge reaches the callbacks
            t1 = max(min(t1, min(e[2] for e in self._delayed)), t0)
        st, sd = self.steps.peek(t1)
        adv = self.plant.simulate(t1, st, sd)
        cut = self._first_switch_edge(adv.x)
        if cut is not None:
            t1 = float(adv.k[cut]) * self.plant.dt
            st, sd = self.steps.peek(t1)
            adv = self.plant.simulate(t1, st, sd)
        self.steps.take(t1)
        self.plant.commit(adv)
        if len(adv.x):
            ls, rs = _switch_states(adv.x, self.plant.limits, self._switch["left_limit"],
                                    self._switch["right_limit"])
            if ls is not None:
                self._switch["left_limit"] = bool(ls[-1])
            if rs is not None:
                self._switch["right_limit"] = bool(rs[-1])
        self.t = t1
        if self.plant.end_stop_hits > self._hits_seen:
            self._hits_seen = self.plant.end_stop_hits
            self.faults.alarm = True   # the closed-loop driver alarms on a following error
        while self._schedule and self._schedule[0][0] <= t1:
            self._schedule.pop(0)[1]()
        for emit in self._emitters:
            emit(t0, t1)
        return self._edges(t1)

    _hits_seen = 0

    def _first_switch_edge(self, x: np.ndarray) -> int | None:
        if len(x) == 0:
            return None
        first = None
        states = _switch_states(x, self.plant.limits, self._switch["left_limit"], self._switch["right_limit"])
        for name, s in zip(("left_limit", "right_limit"), states):
            if s is None:
                continue
            ch = np.nonzero(s != self._switch[name])[0]
            if len(ch) and (first is None or ch[0] < first):
                first = int(ch[0])
        return first

    def _build_schedule(self, sim: SimConfig) -> list[tuple[float, Callable[[], None]]]:
        f, F = sim.faults, self.faults

        def lose_camera() -> None:
            if F.camera is not None:
                F.camera.lost = True

        items: list[tuple[float | None, Callable[[], None]]] = [
            (f.estop_at_s, lambda: setattr(F, "estop", True)),
            (f.estop_release_at_s, lambda: setattr(F, "estop", False)),
            (f.alarm_at_s, lambda: setattr(F, "alarm", True)),
            (f.left_limit_at_s, lambda: F.forced_limits.add("left_limit")),
            (f.right_limit_at_s, lambda: F.forced_limits.add("right_limit")),
            (f.accel_unplug_at_s, lambda: setattr(F, "accel_unplugged", True)),
            (f.accel_garbage_at_s, lambda: setattr(F, "accel_garbage", True)),
            (f.camera_lost_at_s, lose_camera),
        ]
        return sorted(((t, fn) for t, fn in items if t is not None), key=lambda it: it[0])

    # ------------------------------------------------------------- realtime
    def close(self) -> None:
        self._closed.set()
        if self._ticker is not None and self._ticker is not threading.current_thread():
            self._ticker.join(timeout=1.0)


def _check_start(cfg: RigConfig, sim: SimConfig) -> None:
    """The bed's power-on position must lie between the hard end stops (a ConfigError otherwise)."""
    tr = sim.truth
    lo = -tr.end_stop_overtravel_m
    hi = cfg.mechanics.travel_between_switches_m + tr.right_switch_offset_m + tr.end_stop_overtravel_m
    if not lo <= sim.start_position_m <= hi:
        raise ConfigError(cfg.source, "sim.start_position_m", sim.start_position_m,
                          f"must be between the hard end stops, in [{lo:.4f}, {hi:.4f}] m (the switches are at 0 "
                          f"and travel_between_switches_m, the stops sim.truth.end_stop_overtravel_m beyond)")


def _tick(ref: "weakref.ref[SimWorld]", dt: float, closed: threading.Event) -> None:
    """Real-time mode: advance the world every dt so edges fire and sensor bytes flow even when
    nobody queries. Holds the world only weakly: a world nobody closed stops ticking once it is
    garbage (so forgotten rigs do not eat the CPU)."""
    while not closed.wait(dt):
        world = ref()
        if world is None:
            return
        try:
            world.sync()
        except Exception:  # noqa: BLE001 - a failing tick must not kill the world silently forever
            logging.getLogger(__name__).exception("sim world tick failed")
        del world
