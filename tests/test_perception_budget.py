"""The reader's CPU-budget policy (perception.budget) on scripted CPU numbers: no clocks at all."""

from __future__ import annotations

import pytest

from shakebot_tui.perception.budget import BudgetMeter, BudgetPolicy, BudgetState, decide

FPS = 100.0


def window(policy: BudgetPolicy, state: BudgetState, per_frame_s: float, *, fixed_s: float = 0.01,
           span_s: float = 1.0) -> BudgetState:
    """One window of span_s at FPS with the state's decimation, each tracked frame costing per_frame_s."""
    frames = int(round(FPS * span_s))
    tracked = -(-frames // state.decimation)
    return decide(policy, state, fixed_s=fixed_s, tracked_s=per_frame_s * tracked, tracked=tracked,
                  frames=frames, span_s=span_s)


def test_within_budget_tracks_every_frame_and_says_nothing():
    p = BudgetPolicy(budget_cores=0.35)
    s = window(p, BudgetState(), 0.0016)        # this machine: 1.6 ms per frame = 0.17 core
    assert s.decimation == 1 and not s.short and not s.degraded and s.reason == ""
    assert s.processed_fps == pytest.approx(100.0) and s.load_cores == pytest.approx(0.17)


def test_over_budget_degrades_at_once_to_the_decimation_that_fits():
    p = BudgetPolicy(budget_cores=0.35)
    s = window(p, BudgetState(), 0.007)          # a Pi 4: ~7 ms per frame = 0.71 core at 100 fps
    # 0.01 + 0.7 / n <= 0.85 * 0.35 first at n = 3 (n = 2 would be 0.36: over)
    assert s.decimation == 3 and not s.short
    assert s.reason == "camera processed at 33 of 100 fps: the CPU is short (tracker 7.0 ms per frame)"
    s2 = window(p, s, 0.007)                      # at n = 3 it fits: it stays there
    assert s2.decimation == 3 and s2.load_cores < p.budget_cores


def test_recovers_one_step_only_after_several_calm_windows():
    p = BudgetPolicy(budget_cores=0.35, recover_windows=3)
    s = window(p, BudgetState(), 0.007)
    assert s.decimation == 3
    s = window(p, s, 0.003)                       # cheaper: load(2) = 0.16 <= 0.6 * 0.35
    s = window(p, s, 0.003)
    assert s.decimation == 3 and s.calm == 2      # not yet
    s = window(p, s, 0.003)
    assert s.decimation == 2 and s.calm == 0
    # load(1) = 0.31 would fit the budget but not the recovery band: no step back to 1
    for _ in range(10):
        s = window(p, s, 0.003)
        assert s.decimation == 2


def test_a_busy_window_breaks_the_calm_run_and_does_not_oscillate():
    p = BudgetPolicy(budget_cores=0.35, recover_windows=3)
    s = window(p, BudgetState(), 0.007)
    seen = []
    for per in (0.003, 0.003, 0.0045, 0.003, 0.003, 0.0045) * 3:   # a dearer window every third
        s = window(p, s, per)
        seen.append(s.decimation)
    assert seen == [3] * 18


def test_floor_holds_and_says_the_cpu_is_short_even_so():
    p = BudgetPolicy(budget_cores=0.35, min_fps=20.0)
    s = window(p, BudgetState(), 0.030)           # 30 ms per frame: 0.6 core even at 20 fps
    assert s.decimation == 5 and s.short and s.processed_fps == pytest.approx(20.0)
    assert "20 of 100 fps (the 20 fps floor): the CPU is short even so (tracker 30.0 ms per frame" in s.reason
    s = window(p, s, 0.030)
    assert s.decimation == 5 and s.short
    s = window(p, s, 0.010)                       # 0.21 core at the floor: fits again
    assert s.decimation == 5 and not s.short
    assert p.max_decimation(60.0) == 3 and p.max_decimation(30.0) == 1


def test_no_decision_without_a_window():
    p = BudgetPolicy()
    s = BudgetState()
    assert decide(p, s, fixed_s=1.0, tracked_s=1.0, tracked=1, frames=1, span_s=0.01) is s
    assert decide(p, s, fixed_s=1.0, tracked_s=1.0, tracked=5, frames=5, span_s=0.0) is s


@pytest.mark.parametrize("kw", [dict(budget_cores=0.0), dict(min_fps=0.0), dict(window_s=0.0),
                                dict(recover_below=0.9, fill=0.85), dict(recover_windows=0)])
def test_policy_refuses_nonsense(kw):
    with pytest.raises(ValueError):
        BudgetPolicy(**kw)


def test_meter_tracks_every_nth_frame_and_decides_per_window_of_frame_time():
    m = BudgetMeter(BudgetPolicy(budget_cores=0.35, window_s=0.5))
    taken = []
    for k in range(200):                          # 2 s at 100 fps, 7 ms per tracked frame
        t = k / FPS
        take = m.take()
        taken.append(take)
        m.add(t, 1e-4, 0.007 if take else None)
    assert all(taken[:51])                        # the first window (0.5 s) is tracked in full
    assert m.state.decimation == 3 and m.worst.decimation == 3
    tail = taken[60:]
    assert sum(tail) == pytest.approx(len(tail) / 3, abs=1) and not any(tail[i] and tail[i + 1] for i in range(len(tail) - 1))
    m.reset_worst()
    assert m.worst is m.state
