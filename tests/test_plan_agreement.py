"""One verdict per motion: the console's preview, the engine's preflight and `shakebot plan` agree
exactly (ok / refused, largest PGA) on random pulses and record requests, for random calibrations
(gamma 0.95-1.05) and specimens (0-2.5 kg). Independently of the planner, a passing verdict is
checked against the rig's raw limits on gamma x the desired arrays, and pulses against closed-form
physics (the largest PGA, the fewest steps, and which side of them the verdict falls)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from drivers.rigconfig import G, load_rig
from shakebot_tui.cli import build_parser
from shakebot_tui.commands.plan import plan as cli_plan
from shakebot_tui.engine.api import MotionRequest, SpecimenInfo
from shakebot_tui.engine.trial import PreflightError, plan_trial
from shakebot_tui.motion.envelope import MIN_PEAK_STEPS
from shakebot_tui.motion.plan import FIT_MARGIN
from shakebot_tui.ui.preview import motion_preview, pulse_preview

CFG = load_rig()
MECH = CFG.mechanics
RECORDS = sorted(str(p) for p in (Path(__file__).parent / "data").glob("RSN*.AT2"))
GAMMA = st.floats(0.95, 1.05)
MASS = st.floats(0.0, 2.5)


def _a_max(mass_kg: float) -> float:
    """Payload acceleration limit from the rig's mechanics: F = tau / r over (m_c + m_s), / margin."""
    force = MECH.motor_torque_nm / MECH.pulley_radius_m
    return min(force / (MECH.carriage_mass_kg + mass_kg) / MECH.torque_margin, MECH.max_acceleration_mps2)


def _engine(req: MotionRequest, gamma: float, mass: float):
    """(ok, max PGA g or None, TrialPlan or None) from the engine's preflight planner."""
    try:
        tp = plan_trial(req, SpecimenInfo(mass_kg=mass), CFG, gamma=gamma)
    except PreflightError as exc:
        return False, exc.plan.max_pga_g if exc.plan is not None else None, None
    return True, tp.plan.max_pga_g, tp


def _cli(argv: list[str]):
    parser, _ = build_parser("plan")
    out, _, _ = cli_plan(parser.parse_args(["plan", *argv]))
    return out["ok"], out["max_pga_g"], out


def _check_raw_limits(tp, gamma: float, mass: float) -> None:
    """gamma x desired, played from the plan's start, within every limit of the rig (computed here
    from the arrays and the mechanics, not by the envelope module)."""
    d = tp.desired
    lo, hi = MECH.travel_margin_m, MECH.travel_between_switches_m - MECH.travel_margin_m
    assert mass <= MECH.max_specimen_mass_kg
    assert np.array_equal(tp.commanded.x, d.x * gamma)
    v, a = gamma * d.v, gamma * d.a
    assert np.max(np.abs(v)) <= MECH.max_velocity_mps
    assert np.max(np.abs(v)) / MECH.step_m <= 1.0 / MECH.min_step_interval_s
    assert np.max(np.abs(a)) <= _a_max(mass)
    fine = np.linspace(0.0, d.duration_s, 4 * d.n)  # the interpolant the steps follow, between samples
    x = tp.start_m + gamma * np.concatenate([d.x, d.position(fine)])
    assert lo <= x.min() and x.max() <= hi


def _utilisation(d, gamma: float, mass: float) -> float:
    """The largest fraction of a rig limit that gamma x the desired samples use (travel with the
    excursion centred in the usable travel): > 1 means something does not fit."""
    usable = MECH.travel_between_switches_m - 2 * MECH.travel_margin_m
    v_max = min(MECH.max_velocity_mps, MECH.step_m / MECH.min_step_interval_s)
    return max(gamma * np.max(np.abs(d.v)) / v_max, gamma * np.max(np.abs(d.a)) / _a_max(mass),
               gamma * (np.max(d.x) - np.min(d.x)) / usable)


def _pulse_best_pga_g(kappa: float, gamma: float, mass: float) -> float:
    """Closed form: the commanded pulse (gamma x A, A = PGA kappa^2) peaks at gamma PGA kappa m/s,
    gamma PGA m/s^2 and spans 2 gamma A of the usable travel."""
    usable = MECH.travel_between_switches_m - 2 * MECH.travel_margin_m
    v_max = min(MECH.max_velocity_mps, MECH.step_m / MECH.min_step_interval_s)
    return min(v_max / (gamma * G * kappa), usable / (2 * gamma * G * kappa ** 2), _a_max(mass) / (gamma * G))


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(pga=st.floats(0.01, 1.5), kappa=st.floats(0.005, 0.7), gamma=GAMMA, mass=MASS)
@example(pga=0.5048, kappa=0.1, gamma=1.04, mass=0.0)   # the form said "passes", the engine refused
@example(pga=0.5048, kappa=0.1, gamma=1.0, mass=0.0)
def test_pulse_verdicts_agree(pga, kappa, gamma, mass):
    req = MotionRequest("pulse", pga_g=pga, pgv_pga_s=kappa)
    pre = pulse_preview(repr(pga), repr(kappa), MECH, gamma=gamma, mass_kg=mass)
    assert not pre.errors
    eng_ok, eng_max, tp = _engine(req, gamma, mass)
    cli_ok, cli_max, out = _cli(["pulse", "--pga", repr(pga), "--pgv-pga", repr(kappa), "--gamma", repr(gamma),
                                 "--specimen-mass", repr(mass)])
    assert pre.ok == eng_ok == cli_ok
    assert pre.max_pga_g == eng_max == cli_max
    if mass > MECH.max_specimen_mass_kg:
        assert not eng_ok and out["refusal"].startswith("specimen mass")
        return
    best = _pulse_best_pga_g(kappa, gamma, mass)
    assert eng_max == pytest.approx(best, rel=2e-3)
    # resolution: the commanded peak 2 gamma A must be at least MIN_PEAK_STEPS steps
    steps = 2 * gamma * pga * G * kappa ** 2 / MECH.step_m
    if eng_ok:
        assert pga <= best * (1 + 2e-3) and steps >= MIN_PEAK_STEPS * (1 - 1e-6)
        t = tp.desired.t
        amp = pga * G * kappa ** 2
        assert np.max(np.abs(tp.desired.x - amp * (1 - np.cos(t / kappa)))) <= 1e-9 * max(amp, 1e-3)
        _check_raw_limits(tp, gamma, mass)
    else:
        assert pga >= best * (1 - 2e-3) or steps <= MIN_PEAK_STEPS * (1 + 1e-6)


@st.composite
def record_requests(draw):
    path = draw(st.sampled_from(RECORDS))
    time_scale = draw(st.sampled_from([1.0, 0.5, 0.25, 0.1]) | st.floats(0.05, 1.0))
    if draw(st.booleans()):
        return MotionRequest("record", record_path=path, fit=True, time_scale=time_scale)
    return MotionRequest("record", record_path=path, scale=draw(st.floats(0.05, 3.0)), time_scale=time_scale)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(req=record_requests(), gamma=GAMMA, mass=MASS)
@example(req=MotionRequest("record", record_path=RECORDS[0], fit=True), gamma=1.04, mass=0.0)
@example(req=MotionRequest("record", record_path=RECORDS[-1], scale=0.25, time_scale=0.1), gamma=1.0,
         mass=0.0)   # 1.9 steps of peak displacement: refused for resolution
def test_record_verdicts_agree(req, gamma, mass):
    pre = motion_preview(req, CFG, gamma=gamma, mass_kg=mass)
    assert not pre.errors
    eng_ok, eng_max, tp = _engine(req, gamma, mass)
    scale = ["--fit"] if req.fit else ["--scale", repr(req.scale)]
    cli_ok, cli_max, out = _cli(["record", req.record_path, *scale, "--time-scale", repr(req.time_scale),
                                 "--gamma", repr(gamma), "--specimen-mass", repr(mass)])
    assert pre.ok == eng_ok == cli_ok
    assert pre.max_pga_g == eng_max == cli_max
    assert pre.plan.scale == out["scale"] and (tp is None or tp.scale == out["scale"])
    # the playback shows the PGA the engine plays (it showed 1.2033 g for a 1.1558 g trial)
    assert pre.plan.desired_pga_g == out["pga_mps2"] / G
    if mass > MECH.max_specimen_mass_kg:
        assert not eng_ok and out["refusal"].startswith("specimen mass")
        return
    if req.fit:
        assert eng_ok
        # tight: gamma x desired uses FIT_MARGIN of the binding limit
        assert FIT_MARGIN * (1 - 2e-3) <= _utilisation(tp.desired, gamma, mass) <= FIT_MARGIN * (1 + 1e-9)
    else:
        assert pre.plan.scale == req.scale
    if not eng_ok:  # refused: some limit really is (about) reached by the samples, or too few steps
        d = pre.plan.desired
        steps = gamma * d.peak_displacement_m / MECH.step_m
        assert _utilisation(d, gamma, mass) >= 1 - 2e-3 or steps < MIN_PEAK_STEPS * (1 + 1e-6)
    else:
        _check_raw_limits(tp, gamma, mass)
        assert math.isfinite(eng_max) and eng_max >= pre.plan.desired_pga_g * (1 - 1e-9)
