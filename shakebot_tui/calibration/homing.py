"""Homing (x = 0 at the left limit switch) and the switch-to-switch step count (metres per step).

Both drive the bed with constant-velocity step trains queued in short chunks on ``rig.steps`` while
polling ``rig.inputs`` on ``rig.clock``. Each switch is found by a double approach: fast until it
trips, back off until it releases (+ a margin), approach again slowly. The trip point is the step
count at the edge time, computed from the queued step times: the time comes from the inputs' edge
callback when the driver reports edges (the callback also stops the output at once, like an
interrupt), else it is estimated mid-poll. Every drive is bounded in distance
and in time: a stuck or missing switch ends with a :class:`HomingError`, never an endless loop.
"""

from __future__ import annotations

import math
import threading
from typing import Callable

import numpy as np

from drivers.base import InputState
from drivers.rigtypes import Rig
from drivers.streamer import StepStreamer, StreamTick
from shakebot_tui.calibration.errors import CalibrationStopped, HomingError
from shakebot_tui.calibration.record import STEP_TOLERANCE_M
from shakebot_tui.calibration.switch_trips import (DriveResult, HomingResult, SwitchTrip, TravelResult,
                                                   corrected_counts)

__all__ = ["DriveResult", "HomingResult", "TravelResult", "home", "measure_travel"]

Progress = Callable[[float, str], None]

LEFT, RIGHT = "left_limit", "right_limit"


def _no_progress(fraction: float, message: str) -> None:
    pass


class _Watch:
    def __init__(self, name: str, active: bool) -> None:
        self.name, self.active = name, active
        self.t: float | None = None


class _EdgeHub:
    """The edge callback of one homing/travel procedure (registered for its duration): it records
    the awaited edge's time and stops the step output at once (as an interrupt handler would)."""

    def __init__(self, rig: Rig) -> None:
        self._lock = threading.Lock()
        self._watch: _Watch | None = None
        self._rig = rig
        rig.inputs.add_callback(self._on_edge)

    def close(self) -> None:
        self._rig.inputs.remove_callback(self._on_edge)

    def _on_edge(self, name: str, active: bool, t: float) -> None:
        with self._lock:
            w = self._watch
            if w is not None and w.t is None and name == w.name and bool(active) == w.active:
                w.t = float(t)
                self._rig.steps.stop()

    def watch(self, until: tuple[str, bool]) -> _Watch:
        w = _Watch(*until)
        with self._lock:
            self._watch = w
        return w

    def unwatch(self, w: _Watch) -> None:
        with self._lock:
            if self._watch is w:
                self._watch = None


CALLBACK_WAIT_S = 0.005  # how long a level seen by polling waits for its (later) edge callback, s


def _callback_time(rig: Rig, watch: _Watch, estimate: float) -> float:
    """The edge callback's time stamp when it arrives within CALLBACK_WAIT_S of the level being
    polled (a GPIO library's thread reports edges a little late); else the mid-poll estimate."""
    waited = 0.0
    while watch.t is None and waited < CALLBACK_WAIT_S:
        rig.clock.sleep(0.001)
        waited += 0.001
    return watch.t if watch.t is not None else estimate


class _Driver:
    """Shared state of one homing/travel procedure: deadline, stop flag, progress, bookkeeping."""

    def __init__(self, rig: Rig, *, step_m: float, timeout_s: float, stop_event: threading.Event | None,
                 progress: Progress | None) -> None:
        self.rig = rig
        self.step_m = step_m
        self.stop_event = stop_event
        self.progress = progress or _no_progress
        self.streamer = StepStreamer.for_rig(rig)
        self.hub = _EdgeHub(rig)
        self.t_begin = rig.clock.now()
        self.deadline = self.t_begin + timeout_s
        self.timeout_s = timeout_s
        self.travelled_steps = 0

    def _check(self, st: InputState) -> None:
        if st.estop:
            self.rig.steps.stop()
            raise HomingError("e-stop pressed during homing: release it and home again")
        if st.alarm:
            self.rig.steps.stop()
            raise HomingError("motor driver alarm during homing (if the bed hit a hard end stop, a limit "
                              "switch did not trigger): check the switches, clear the alarm and home again")
        if self.stop_event is not None and self.stop_event.is_set():
            self.rig.steps.stop()
            raise CalibrationStopped("stopped by the operator; the rig is not homed")
        if self.rig.clock.now() > self.deadline:
            self.rig.steps.stop()
            raise HomingError(f"homing timed out after {self.timeout_s:.1f} s: a limit switch never "
                              f"changed state (check the switches and their wiring)")

    def close(self) -> None:
        self.hub.close()

    def wait_idle(self) -> None:
        """Let anything still queued run out (bounded), so the position count is settled."""
        self.streamer.wait_drained()

    def drive(self, direction: int, speed_mps: float, max_distance_m: float,
              until: tuple[str, bool] | None, *, precision_m: float) -> DriveResult:
        """Move at constant speed in ``direction`` (+1 right, -1 left) for at most ``max_distance_m``
        or until input ``until[0]`` reads ``until[1]``; then stop the output.

        The edge time comes from the inputs' edge callback when the driver reports one (the
        callback also stops the output at once, like an interrupt); otherwise it is estimated as
        the middle of the poll interval, which ``precision_m`` / speed bounds."""
        rig = self.rig
        self.wait_idle()
        dt = self.step_m / speed_mps
        n_total = max(1, int(math.ceil(max_distance_m / self.step_m)))
        poll_s = min(0.02, max(1e-3, precision_m / speed_mps))
        p0 = rig.steps.position_steps()
        t_start = rig.clock.now()
        rel = (np.arange(n_total) + 0.5) * dt
        watch = self.hub.watch(until) if until is not None else None
        edge: list[float] = []
        t_prev = [t_start]

        def on_chunk(tick: StreamTick) -> bool:
            if until is not None and bool(getattr(rig.inputs.state(), until[0])) == until[1]:
                rig.steps.stop()
                now = tick.now
                est = 0.5 * (t_prev[0] + now) if now > t_start else now
                edge.append(watch.t if watch is not None and watch.t is not None else est)
                return True
            t_prev[0] = tick.now
            return False

        try:
            st = self.streamer.stream(rel, np.full(n_total, direction, dtype=np.int8), chunk_s=poll_s,
                                      check=lambda: self._check(rig.inputs.state()), on_chunk=on_chunk)
            if edge and watch is not None:
                edge[0] = _callback_time(rig, watch, edge[0])
        finally:
            if watch is not None:
                self.hub.unwatch(watch)
        if edge:
            t0 = float(st.t_start if st.t_start is not None else t_start)
            n_edge = int(np.searchsorted(t0 + rel, edge[0], side="right"))
            pos = p0 + direction * (edge[0] - t0) / dt    # the ramp the steps sample, at the edge
            return self._done(True, edge[0], p0 + direction * n_edge, p0, t_start, pos, speed_mps)
        rig.steps.stop()
        return self._done(False, None, None, p0, t_start, None, speed_mps)

    def _done(self, triggered: bool, edge_t: float | None, edge_steps: int | None, p0: int,
              t_start: float, edge_pos: float | None, speed_mps: float) -> DriveResult:
        end = self.rig.steps.position_steps()
        moved = abs(end - p0)
        self.travelled_steps += moved
        return DriveResult(triggered, edge_t, edge_steps, end, moved, self.rig.clock.now() - t_start,
                           edge_pos, speed_mps)

    def find_switch(self, name: str, *, speed_mps: float, slow_mps: float, max_travel_m: float,
                    backoff_m: float, frac: tuple[float, float], label: str) -> tuple[int, int, SwitchTrip]:
        """Double approach to switch ``name``; returns (fast trip count, slow trip count, the trips)."""
        direction = -1 if name == LEFT else +1
        side = "left" if name == LEFT else "right"
        active = lambda s: bool(getattr(s, name))  # noqa: E731
        f0, f1 = frac
        if active(self.rig.inputs.state()):
            self.progress(f0, f"{label}: {side} switch already active, moving off it")
            r = self.drive(-direction, slow_mps, backoff_m * 4, (name, False), precision_m=1e-4)
            if not r.triggered:
                raise HomingError(f"the {side} limit switch stays active after moving {backoff_m * 4 * 1e3:.0f} mm "
                                  f"away from it: the switch is stuck or wired wrong")
        self.progress(f0, f"{label}: approaching the {side} switch at {speed_mps * 1e3:.0f} mm/s")
        fast = self.drive(direction, speed_mps, max_travel_m, (name, True), precision_m=1e-3)
        if not fast.triggered:
            raise HomingError(f"the {side} limit switch never triggered within {max_travel_m * 1e3:.0f} mm of "
                              f"travel: the switch is missing, broken or wired wrong (check it, then home again)")
        self.progress(f0 + 0.5 * (f1 - f0), f"{label}: backing off the {side} switch")
        rel = self.drive(-direction, slow_mps, backoff_m * 4, (name, False), precision_m=1e-4)
        if not rel.triggered:
            raise HomingError(f"the {side} limit switch did not release after backing off "
                              f"{backoff_m * 4 * 1e3:.0f} mm: the switch is stuck")
        self.drive(-direction, speed_mps, backoff_m, None, precision_m=1e-3)
        if active(self.rig.inputs.state()):
            raise HomingError(f"the {side} limit switch is active again while moving away from it: "
                              f"the switch is chattering or stuck")
        self.progress(f0 + 0.75 * (f1 - f0), f"{label}: approaching the {side} switch slowly "
                                             f"({slow_mps * 1e3:.1f} mm/s)")
        slow = self.drive(direction, slow_mps, backoff_m * 3, (name, True), precision_m=5e-5)
        if not slow.triggered:
            raise HomingError(f"the {side} limit switch did not trigger again within {backoff_m * 3 * 1e3:.0f} mm "
                              f"on the slow approach (it tripped on the fast one): intermittent switch")
        assert fast.edge_steps is not None and slow.edge_steps is not None  # both triggered
        assert fast.edge_pos is not None and slow.edge_pos is not None
        trip = SwitchTrip(direction, fast.edge_pos, slow.edge_pos, speed_mps, slow_mps)
        return int(fast.edge_steps), int(slow.edge_steps), trip

    def move_by(self, distance_m: float, speed_mps: float, label: str) -> None:
        """Move a fixed distance (no switch awaited), failing if a limit trips on the way."""
        direction = 1 if distance_m > 0 else -1
        r = self.drive(direction, speed_mps, abs(distance_m),
                       (RIGHT if direction > 0 else LEFT, True), precision_m=1e-3)
        if r.triggered:
            raise HomingError(f"{label}: a limit switch tripped unexpectedly while moving "
                              f"{distance_m * 1e3:+.1f} mm")


def _defaults(rig: Rig, step_m: float | None, max_travel_m: float | None) -> tuple[float, float]:
    mech = rig.config.mechanics
    step = step_m if step_m is not None else mech.step_m
    travel = max_travel_m if max_travel_m is not None else 1.25 * mech.travel_between_switches_m + 0.02
    if not (step > 0 and travel > 0):
        raise ValueError(f"step_m ({step!r}) and max_travel_m ({travel!r}) must be positive")
    return step, travel


def _validate_speeds(speed_mps: float, slow_mps: float, backoff_m: float, rig: Rig) -> None:
    vmax = rig.config.mechanics.max_velocity_mps
    if not (0 < slow_mps <= speed_mps <= min(vmax, 0.2)):
        raise ValueError(f"homing speeds must satisfy 0 < slow_mps ({slow_mps}) <= speed_mps ({speed_mps}) "
                         f"<= {min(vmax, 0.2)} m/s")
    if not (0.0005 <= backoff_m <= 0.05):
        raise ValueError(f"backoff_m = {backoff_m} m: allowed 0.0005..0.05 m")


def _home(d: _Driver, *, speed_mps: float, slow_mps: float, max_travel_m: float, backoff_m: float,
          park_m: float, frac: tuple[float, float]) -> HomingResult:
    rig = d.rig
    t0 = rig.clock.now()
    f0, f1 = frac
    fast, slow, trip = d.find_switch(LEFT, speed_mps=speed_mps, slow_mps=slow_mps, max_travel_m=max_travel_m,
                               backoff_m=backoff_m, frac=(f0, f0 + 0.85 * (f1 - f0)), label="homing")
    d.wait_idle()
    now_steps = rig.steps.position_steps()
    overshoot = slow - now_steps                   # moving left: count went below the trip count
    rig.steps.zero(now_steps - slow)               # x = 0 at the slow trip point
    if park_m > 0:
        d.progress(f0 + 0.9 * (f1 - f0), f"homing: parking at {park_m * 1e3:.1f} mm")
        d.move_by(park_m - rig.steps.position_steps() * d.step_m, speed_mps, "homing")
        d.wait_idle()
    park_steps = rig.steps.position_steps()
    if park_m > 0 and rig.inputs.state().left_limit:
        raise HomingError(f"the left limit switch is still active at the park position "
                          f"{park_steps * d.step_m * 1e3:.1f} mm: increase park_m or check the switch")
    d.progress(f1, "homing: done")
    return HomingResult(fast_trip_steps=fast - slow, overshoot_steps=overshoot, park_steps=park_steps,
                        park_m=park_steps * d.step_m, travelled_m=d.travelled_steps * d.step_m,
                        duration_s=rig.clock.now() - t0, step_m=d.step_m, left_trip=trip.shifted(slow))


def home(rig: Rig, *, speed_mps: float = 0.02, slow_mps: float = 0.005, timeout_s: float | None = None,
         max_travel_m: float | None = None, backoff_m: float = 0.005, park_m: float | None = None,
         step_m: float | None = None, progress: Progress | None = None,
         stop_event: threading.Event | None = None) -> HomingResult:
    """Find the left limit switch and define x = 0 at its trip point (slow approach).

    speed_mps / slow_mps: fast and slow approach speeds (m/s); max_travel_m: the most the bed may move
    towards the switch before homing fails (default 1.25 x the travel between switches + 20 mm);
    timeout_s: clock-time bound on the whole procedure (default from the distances and speeds);
    park_m: where the bed is left, clear of the switch (default mechanics.travel_margin_m);
    step_m: step size used to convert distances (default the nominal one). Raises HomingError on a
    stuck or missing switch, an e-stop or alarm, or the timeout; CalibrationStopped on stop_event.
    """
    step, travel = _defaults(rig, step_m, max_travel_m)
    _validate_speeds(speed_mps, slow_mps, backoff_m, rig)
    park = rig.config.mechanics.travel_margin_m if park_m is None else park_m
    if timeout_s is None:
        timeout_s = 1.5 * (travel / speed_mps + 12 * backoff_m / slow_mps + park / speed_mps) + 5.0
    d = _Driver(rig, step_m=step, timeout_s=timeout_s, stop_event=stop_event, progress=progress)
    try:
        return _home(d, speed_mps=speed_mps, slow_mps=slow_mps, max_travel_m=travel, backoff_m=backoff_m,
                     park_m=park, frac=(0.0, 1.0))
    except BaseException:
        rig.steps.stop()
        raise
    finally:
        d.close()


def _travel_setup(rig: Rig, passes: int, travel_m: float | None, max_travel_m: float | None
                  ) -> tuple[float, float, float]:
    """(travel between the switches, step size, max travel), m, of measure_travel's arguments."""
    if passes < 1 or passes > 10:
        raise ValueError(f"passes = {passes}: allowed 1..10")
    travel = rig.config.mechanics.travel_between_switches_m if travel_m is None else float(travel_m)
    if not (0.01 <= travel <= 5.0):
        raise ValueError(f"travel_m = {travel!r} m: allowed 0.01..5 m")
    step, max_travel = _defaults(rig, None, max_travel_m)
    return travel, step, max_travel


def measure_travel(rig: Rig, *, travel_m: float | None = None, passes: int = 2, speed_mps: float = 0.02,
                   slow_mps: float = 0.005, timeout_s: float | None = None, max_travel_m: float | None = None,
                   backoff_m: float = 0.005, park_m: float | None = None,
                   tolerance_m: float = STEP_TOLERANCE_M, backlash_m: float = 0.0,
                   progress: Progress | None = None, stop_event: threading.Event | None = None) -> TravelResult:
    """Home, then drive switch to switch ``passes`` times counting steps between the trip points.

    travel_m: the distance between the switch trip points measured by hand (default the rig file's
    mechanics.travel_between_switches_m). Metres per step = travel_m / mean steps (``.step_m``).
    The rig ends homed at the last left trip point (x = 0) and parked clear of it. The counts are
    corrected for the trip leads (switch_trips): the lag from the fast/slow approaches, backlash_m
    (the belt's dead band, m: from the identified dynamics when known) as given.
    """
    travel, step, max_travel = _travel_setup(rig, passes, travel_m, max_travel_m)
    _validate_speeds(speed_mps, slow_mps, backoff_m, rig)
    park = rig.config.mechanics.travel_margin_m if park_m is None else park_m
    if timeout_s is None:
        per = max_travel / speed_mps + 12 * backoff_m / slow_mps
        timeout_s = 1.5 * (passes + 1) * per + 10.0
    d = _Driver(rig, step_m=step, timeout_s=timeout_s, stop_event=stop_event, progress=progress)
    n_phases = passes + 1
    t0 = rig.clock.now()
    try:
        homing = _home(d, speed_mps=speed_mps, slow_mps=slow_mps, max_travel_m=max_travel, backoff_m=backoff_m,
                       park_m=0.0, frac=(0.0, 1.0 / n_phases))
        edges = [0]                                  # left trip at x = 0
        assert homing.left_trip is not None
        trips = [homing.left_trip]
        for k in range(passes):
            name = RIGHT if k % 2 == 0 else LEFT
            f = ((k + 1) / n_phases, (k + 2) / n_phases)
            _, slow_edge, trip = d.find_switch(name, speed_mps=speed_mps, slow_mps=slow_mps,
                                               max_travel_m=max_travel, backoff_m=backoff_m, frac=f,
                                               label=f"pass {k + 1}/{passes}")
            edges.append(slow_edge)
            trips.append(trip)
        counts = tuple(int(abs(b - a)) for a, b in zip(edges[:-1], edges[1:]))
        d.wait_idle()
        if passes % 2 == 0:                          # ended at the left switch: re-zero there
            now_steps = rig.steps.position_steps()
            rig.steps.zero(now_steps - edges[-1])
        to_park = park - rig.steps.position_steps() * step
        if abs(to_park) >= step:
            d.move_by(to_park, speed_mps, "travel measurement")
            d.wait_idle()
    except BaseException:
        rig.steps.stop()
        raise
    finally:
        d.close()
    if min(counts) <= 0:
        raise HomingError("the two switches tripped at the same step count: are both wired to the same input?")
    corr, lag = corrected_counts(trips, step, backlash_m)
    res = TravelResult(counts=counts, travel_m=travel, homing=homing, duration_s=rig.clock.now() - t0,
                       tolerance_m=tolerance_m, corrected=corr, lag_s=lag, backlash_m=backlash_m)
    d.progress(1.0, f"travel: {res.steps:.2f} steps over {travel * 1e3:.1f} mm = {res.step_m * 1e6:.4f} um/step")
    return res
