"""Adaptive lines start at the block's uplift when the profile gives b and h (issue 15 item 6)."""

import pytest

from drivers.physics.rocking import cosine_pulse_overturn_boundary, topples_cosine
from drivers.rigconfig import load_rig
from shakebot_tui.experiments.plan import UPLIFT_START, ProfilePlan
from shakebot_tui.experiments.profile import parse_profile

LINES = [0.05, 0.1]


def _search(b, h, with_geometry):
    spec = {"name": "block", "half_width_m": b, "half_height_m": h} if with_geometry else {"name": "block"}
    prof = parse_profile({"name": "a", "specimen": spec,
                          "adaptive": [{"pgv_pga_s": k, "pga_max_g": 0.9} for k in LINES]}, "a.toml")
    plan = ProfilePlan(prof, load_rig().mechanics)
    played = []
    m = plan.next_motion()
    while m is not None and len(played) < 40:
        top = topples_cosine(m.pga_g, m.pgv_pga_s, b, h)   # an ideal Housner block answers
        played.append((m.pgv_pga_s, m.pga_g, top))
        plan.observe(m, "toppled" if top else "balanced")
        m = plan.next_motion()
    return played, {lr.line.pgv_pga_s: lr.estimate_g for lr in plan._search.lines}


@pytest.mark.parametrize("b,h", [(0.02, 0.08), (0.03, 0.09)])
def test_no_trials_where_toppling_is_impossible_and_the_boundary_is_still_found(b, h):
    uplift = b / h  # g tan(alpha), in g
    played, est = _search(b, h, True)
    assert all(a >= UPLIFT_START * uplift - 1e-9 for _, a, _ in played)
    truth = {p.pgv_pga_s: p.pga_g for p in cosine_pulse_overturn_boundary(b, h, LINES, pga_max_g=0.9)}
    for k in LINES:
        assert est[k] == pytest.approx(truth[k], abs=0.02)
    blind, _ = _search(b, h, False)
    wasted = sum(a < uplift for _, a, _ in blind)
    assert wasted >= len(LINES)  # without b and h the search spends trials below the uplift
    assert sum(a < uplift for _, a, _ in played) < wasted
