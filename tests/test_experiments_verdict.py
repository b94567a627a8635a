"""A profile asks the engine's verdict before it proposes a motion (experiments.verdict): a grid
point or adaptive PGA the engine would refuse is never offered (no 'place the PBR' for it), is
noted with the engine's reason, and one refusal never ends the plan (issue 23)."""

from __future__ import annotations

import dataclasses

import pytest

from drivers.rigconfig import load_rig
from shakebot_tui.engine.api import MotionRequest, SpecimenInfo
from shakebot_tui.experiments.plan import ProfilePlan
from shakebot_tui.experiments.profile import parse_profile
from shakebot_tui.experiments.verdict import engine_check
from shakebot_tui.motion.dynamics import PlantModel

CFG = load_rig()
# rounded steps (a rig file's [fidelity] shaping = false): 0.05 g / 0.1 s is then predicted to miss
ROUNDED = dataclasses.replace(CFG, fidelity=dataclasses.replace(CFG.fidelity, shaping=False))
PLANT = PlantModel(30.0, 0.06, 0.004, backlash_m=3e-5)


def _check(**kw):
    kw.setdefault("dynamics", PLANT)
    return engine_check(ROUNDED, gamma=1.0, step_m=CFG.mechanics.step_m, specimen=SpecimenInfo("r", 0.3), **kw)


def test_the_verdict_is_the_engines_and_says_which_way_a_refusal_binds():
    check = _check()
    big = check(MotionRequest("pulse", pga_g=1.2, pgv_pga_s=0.1))       # 1.18 m/s: velocity
    assert not big.ok and big.above and "velocity" in big.refusal
    tiny = check(MotionRequest("pulse", pga_g=1.2, pgv_pga_s=0.001))    # 0.3 steps: resolution
    assert not tiny.ok and not tiny.above and "resolution" in tiny.refusal
    miss = check(MotionRequest("pulse", pga_g=0.05, pgv_pga_s=0.1))     # predicted to miss
    assert not miss.ok and not miss.above and "--accept-miss" in miss.refusal and miss.miss
    accepted = _check(accept_miss=True)(MotionRequest("pulse", pga_g=0.05, pgv_pga_s=0.1))
    assert accepted.ok and accepted.miss == miss.miss and accepted.predicted.startswith("predicted PGA")
    strict = _check(accept_miss=True, strict=True)(MotionRequest("pulse", pga_g=0.05, pgv_pga_s=0.1))
    assert not strict.ok and strict.refusal.startswith("strict fidelity")


def test_refused_grid_points_are_dropped_with_their_reason_before_any_is_offered():
    prof = parse_profile({"name": "g", "specimen": {"name": "r", "mass_kg": 0.3},
                          "grid": {"pga_g": [0.3, 0.8], "pgv_pga_s": [0.05, 0.1]}}, "g.toml")
    plan = ProfilePlan(prof, CFG.mechanics, dynamics=PLANT, check=_check(accept_miss=True))
    offered = []
    while (m := plan.next_motion()) is not None:
        offered.append((m.pga_g, m.pgv_pga_s))
        plan.observe(m, "balanced")
    # 0.8 g at 0.1 s needs 0.78 m/s: refused, and said; the other three are offered
    assert offered == [(0.3, 0.05), (0.8, 0.05), (0.3, 0.1)]
    assert [(r.pga_g, r.pgv_pga_s) for r, _ in plan.refusals] == [(0.8, 0.1)]
    assert "velocity" in plan.refusals[0][1]


def test_an_adaptive_line_goes_on_past_a_refused_proposal():
    prof = parse_profile({"name": "a", "specimen": {"name": "r", "mass_kg": 0.3, "half_width_m": 0.02,
                                                     "half_height_m": 0.08},
                          "adaptive": [{"pgv_pga_s": 0.1, "pga_min_g": 0.05, "pga_max_g": 1.2}]}, "a.toml")
    refuse_below = 0.3       # a check that refuses everything under 0.3 g (as if predicted to miss)

    def check(m):
        from shakebot_tui.experiments.verdict import Verdict

        return Verdict("predicted to miss", above=False) if m.pga_g < refuse_below else Verdict()

    plan = ProfilePlan(prof, CFG.mechanics, check=check)
    played = []
    while (m := plan.next_motion()) is not None and len(played) < 10:
        assert m.pga_g >= refuse_below
        played.append(m.pga_g)
        plan.observe(m, "toppled" if m.pga_g > 0.33 else "balanced")
    assert played and plan.lines()[0].boundary_g == pytest.approx(0.33, abs=0.03)
