"""The perception reader's CPU budget: which camera frames to track so the reader's CPU load stays
under a fraction of one core, instead of falling behind the camera (issue 16 item 5).

The reader measures its own CPU time (thread CPU seconds, not wall time) over windows of frame time
(``window_s`` of camera stamps): ``fixed_s`` spent on every frame (the stamp filter) and
``tracked_s`` on the frames it tracked. Its load is CPU seconds per second of frames (cores). With a
decimation n (track every n-th frame) the load of the next window is predicted as

    load(n) = fixed_s / span_s + per_frame_s * camera_fps / n,    per_frame_s = tracked_s / tracked

``decide`` is the pure state machine over those windows:

- degrade at once: a window over ``budget_cores`` jumps straight to the smallest n whose predicted
  load fits ``fill`` (0.85) of the budget (never less than n + 1);
- recover slowly: one step down (n - 1) only after ``recover_windows`` windows in a row in which
  load(n - 1) would be under ``recover_below`` (0.6) of the budget, so it does not oscillate;
- a floor: n never exceeds camera_fps / ``min_fps`` (the tracked rate stays >= min_fps, 20 fps:
  a 0.5 m/s bed moves 25 mm between tracked frames there); when even the floor is over budget the
  state says so (``short``) and stays at the floor (a late reader is better than no positions).

DEFAULT_BUDGET_CORES = 0.35 comes from the Pi 4 budget (benchmarks.cpu): the host pipeline's target
is 0.5 of one Pi 4 core; the accelerometer parser and the worker take ~0.04 of it (measured by
`shakebot bench --only cpu`: 0.009 core here x 4.5) and the console's Textual rendering, not
measured there, is allowed ~0.1; the reader gets the rest. The load is measured on the machine
it runs on, so on a Pi it is a fraction of a Pi core, on a desktop of a desktop core (where the
tracker's ~0.16 core at 100 fps fits and nothing is skipped).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

DEFAULT_BUDGET_CORES = 0.35   # of one core of the machine the reader runs on (see the module doc)


@dataclass(frozen=True)
class BudgetPolicy:
    """How the reader spends its CPU budget.

    budget_cores: the reader's CPU load limit, CPU s per s of frames (fraction of one core);
    min_fps: the least tracked frame rate (frames/s); window_s: frame time judged at once (s);
    fill: the fraction of the budget a degraded decimation aims at; recover_below: the fraction
    load(n - 1) must be under to count a window towards recovery; recover_windows: that many in a
    row before one step back."""

    budget_cores: float = DEFAULT_BUDGET_CORES
    min_fps: float = 20.0
    window_s: float = 1.0
    fill: float = 0.85
    recover_below: float = 0.6
    recover_windows: int = 3

    def __post_init__(self) -> None:
        if not 0.0 < self.budget_cores <= 64.0:
            raise ValueError(f"budget_cores = {self.budget_cores}: must be in (0, 64] cores")
        if not 0.0 < self.min_fps:
            raise ValueError(f"min_fps = {self.min_fps}: must be > 0 frames/s")
        if not 0.0 < self.window_s <= 60.0:
            raise ValueError(f"window_s = {self.window_s}: must be in (0, 60] s")
        if not 0.0 < self.recover_below < self.fill <= 1.0:
            raise ValueError(f"recover_below = {self.recover_below}, fill = {self.fill}: "
                             "need 0 < recover_below < fill <= 1 (the hysteresis band)")
        if self.recover_windows < 1:
            raise ValueError(f"recover_windows = {self.recover_windows}: must be at least 1")

    def max_decimation(self, camera_fps: float) -> int:
        """The largest n that keeps camera_fps / n >= min_fps (at least 1)."""
        return max(1, int(math.floor(camera_fps / self.min_fps + 1e-9)))


@dataclass(frozen=True)
class BudgetState:
    """The decision after the last window. decimation: track every n-th frame; camera_fps: frames/s
    arriving; per_frame_s: CPU s per tracked frame; load_cores: the last window's CPU load (cores);
    short: even the floor (min_fps) is over budget; calm: windows in a row towards recovery."""

    decimation: int = 1
    camera_fps: float = 0.0
    per_frame_s: float = 0.0
    load_cores: float = 0.0
    budget_cores: float = DEFAULT_BUDGET_CORES
    short: bool = False
    calm: int = 0

    @property
    def processed_fps(self) -> float:
        """The tracked frame rate, frames/s."""
        return self.camera_fps / self.decimation

    @property
    def degraded(self) -> bool:
        return self.decimation > 1 or self.short

    @property
    def reason(self) -> str:
        """One line for the operator ('' when every frame is tracked within the budget)."""
        if not self.degraded:
            return ""
        head = f"camera processed at {self.processed_fps:.0f} of {self.camera_fps:.0f} fps"
        cost = f"tracker {self.per_frame_s * 1e3:.1f} ms per frame"
        if self.short:
            return (f"{head} (the {self.processed_fps:.0f} fps floor): the CPU is short even so ({cost}, "
                    f"{self.load_cores:.2f} of {self.budget_cores:.2f} core)")
        return f"{head}: the CPU is short ({cost})"


def predicted_load(fixed_cores: float, per_frame_s: float, camera_fps: float, n: int) -> float:
    """CPU load (cores) at decimation n: the per-frame fixed part plus the tracked frames' part."""
    return fixed_cores + per_frame_s * camera_fps / n


def decide(policy: BudgetPolicy, state: BudgetState, *, fixed_s: float, tracked_s: float,
           tracked: int, frames: int, span_s: float) -> BudgetState:
    """The next state from one window: fixed_s / tracked_s CPU s spent on all / on the tracked frames,
    tracked / frames their counts, span_s the frame time they covered (s). Pure."""
    if span_s <= 0.0 or frames < 2:
        return state
    fps = frames / span_s
    fixed = fixed_s / span_s
    per = tracked_s / tracked if tracked > 0 else state.per_frame_s
    load = fixed + tracked_s / span_s
    n, top = state.decimation, policy.max_decimation(fps)
    s = replace(state, camera_fps=fps, per_frame_s=per, load_cores=load, budget_cores=policy.budget_cores)
    if load > policy.budget_cores and n < top:
        want = next((k for k in range(n + 1, top + 1)
                     if predicted_load(fixed, per, fps, k) <= policy.fill * policy.budget_cores), top)
        n = want
        return replace(s, decimation=n, calm=0, short=predicted_load(fixed, per, fps, n) > policy.budget_cores)
    n = min(n, top)
    short = n == top and load > policy.budget_cores
    if n > 1 and predicted_load(fixed, per, fps, n - 1) <= policy.recover_below * policy.budget_cores:
        calm = s.calm + 1
        if calm >= policy.recover_windows:
            return replace(s, decimation=n - 1, calm=0, short=False)
        return replace(s, decimation=n, calm=calm, short=short)
    return replace(s, decimation=n, calm=0, short=short)


class BudgetMeter:
    """The reader's side of the budget: says which frames to track (take) and sums each window's
    CPU (add), asking decide() as each window of frame time closes. Not thread-safe (one reader)."""

    def __init__(self, policy: BudgetPolicy | None = None) -> None:
        self.policy = policy or BudgetPolicy()
        self.state = BudgetState(budget_cores=self.policy.budget_cores)
        self.worst = self.state      # the most degraded state since reset_worst()
        self._skip = 0
        self._t0: float | None = None
        self._sums = [0.0, 0.0, 0, 0]   # fixed_s, tracked_s, tracked, frames

    def take(self) -> bool:
        """Whether to track the next frame (every decimation-th one); call once per frame."""
        if self._skip > 0:
            self._skip -= 1
            return False
        self._skip = self.state.decimation - 1
        return True

    def add(self, t: float, fixed_s: float, tracked_s: float | None) -> None:
        """One frame at stamp t (s): fixed_s CPU s spent on it whatever; tracked_s CPU s tracking it
        (None: skipped)."""
        if self._t0 is None or t < self._t0:
            self._t0, self._sums = t, [0.0, 0.0, 0, 0]
        elif t - self._t0 >= self.policy.window_s:
            f, tr, n_tr, n = self._sums
            self.state = decide(self.policy, self.state, fixed_s=float(f), tracked_s=float(tr),
                                tracked=int(n_tr), frames=int(n), span_s=t - self._t0)
            self._skip = min(self._skip, self.state.decimation - 1)
            if (self.state.decimation, self.state.short) > (self.worst.decimation, self.worst.short):
                self.worst = self.state
            self._t0, self._sums = t, [0.0, 0.0, 0, 0]
        self._sums[0] += fixed_s
        self._sums[3] += 1
        if tracked_s is not None:
            self._sums[1] += tracked_s
            self._sums[2] += 1

    def reset_worst(self) -> None:
        """Start a new record of the worst state (a new trial) from the current one."""
        self.worst = self.state
