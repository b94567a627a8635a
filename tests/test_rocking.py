"""Housner rocking block (drivers/physics/rocking.py) against closed-form theory."""

import math

import numpy as np
import pytest

from drivers.physics.rocking import (
    G,
    block_geometry,
    cosine_pulse_acceleration,
    cosine_pulse_overturn_boundary,
    free_rocking_period,
    housner_restitution,
    rectangular_pulse_threshold,
    rocking_response,
    topples_cosine,
)


def test_geometry_parameters_match_definitions():
    b, h = 0.02, 0.08
    geo = block_geometry(b, h)
    R = math.sqrt(b * b + h * h)
    assert geo.R == pytest.approx(R)
    assert geo.alpha == pytest.approx(math.atan(0.25))
    assert geo.p == pytest.approx(math.sqrt(3 * 9.80665 / (4 * R)))
    assert geo.restitution == pytest.approx(1 - 1.5 * math.sin(math.atan(0.25)) ** 2)
    assert housner_restitution(0.0) == 1.0
    with pytest.raises(ValueError, match="half-width"):
        block_geometry(-1.0, 0.1)
    with pytest.raises(ValueError, match="restitution"):
        block_geometry(0.02, 0.08, 1.5)


@pytest.mark.parametrize("b,h", [(0.02, 0.08), (0.01, 0.2), (0.05, 0.1)])
def test_rocking_starts_only_above_g_tan_alpha(b, h):
    """A constant ground acceleration just below g tan(alpha) leaves the block at rest; just above,
    it uplifts (and, held long enough, overturns)."""
    tan_a = b / h
    t = np.linspace(0.0, 2.0, 2001)
    below = rocking_response(t, np.full_like(t, 0.99 * tan_a * G), b, h)
    above = rocking_response(t, np.full_like(t, 1.01 * tan_a * G), b, h)
    assert not below.rocked and below.max_theta_ratio == 0.0 and not below.toppled
    assert above.rocked and above.max_theta_ratio > 0.0
    # it rocks away from the acceleration: positive ground acceleration -> negative theta
    assert above.theta[np.argmax(np.abs(above.theta))] < 0


@pytest.mark.parametrize("b,h", [(0.01, 0.1), (0.02, 0.08)])
@pytest.mark.parametrize("ratio", [0.1, 0.4, 0.8])
def test_free_rocking_period_matches_housner(b, h, ratio):
    geo = block_geometry(b, h)
    theta0 = ratio * geo.alpha
    t = np.linspace(0.0, 6.0, 6001)
    res = rocking_response(t, np.zeros_like(t), b, h, e=1.0, theta0=theta0, tail_s=0.0)
    imp = np.asarray(res.impact_times)
    assert len(imp) >= 3
    # released from rest at theta0: impacts at T/4, 3T/4, 5T/4 ...
    period_measured = float(np.mean(2.0 * np.diff(imp)))
    theory = (4 / geo.p) * math.acosh(1 / (1 - theta0 / geo.alpha))
    assert free_rocking_period(theta0, geo.alpha, geo.p) == pytest.approx(theory)
    assert period_measured == pytest.approx(theory, rel=0.02)
    assert 4 * imp[0] == pytest.approx(theory, rel=0.02)
    assert not res.toppled


@pytest.mark.parametrize("t1", [0.05, 0.1, 0.3, 1.0])
def test_rectangular_pulse_overturning_threshold(t1):
    """Bisection on the simulated block reproduces a = g alpha / (1 - exp(-p t1)) (small alpha)."""
    b, h = 0.01, 0.2  # alpha = 0.05 rad
    geo = block_geometry(b, h)

    def topples(amp):
        t = np.concatenate([np.linspace(0.0, t1, int(t1 / 1e-3) + 1), t1 + 1e-9 + np.array([0, 0.01])])
        a = np.where(t <= t1, -amp, 0.0)
        return rocking_response(t, a, b, h, record=False).toppled

    lo, hi = G * math.tan(geo.alpha), 30 * G
    assert not topples(lo) and topples(hi)
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if topples(mid) else (mid, hi)
    theory = G * geo.alpha / (1 - math.exp(-geo.p * t1))
    assert rectangular_pulse_threshold(geo.alpha, geo.p, t1) == pytest.approx(theory)
    assert hi == pytest.approx(theory, rel=0.03)


def test_impact_removes_energy_by_restitution():
    """Free rocking with e < 1: the next peak follows from energy conservation between impacts and
    theta' -> e theta' at the impact (E = w^2/2 + p^2 cos(alpha - |theta|))."""
    b, h = 0.02, 0.08
    geo = block_geometry(b, h)
    al, p, e = geo.alpha, geo.p, geo.restitution
    theta0 = 0.6 * al
    t = np.linspace(0.0, 1.0, 1001)
    res = rocking_response(t, np.zeros_like(t), b, h, theta0=theta0, tail_s=0.0)
    w2 = 2 * p * p * (math.cos(al - theta0) - math.cos(al))
    peak2 = al - math.acos(math.cos(al) + 0.5 * e * e * w2 / (p * p))
    t1, t2 = res.impact_times[:2]
    seg = (res.t > t1) & (res.t < t2)
    assert np.max(np.abs(res.theta[seg])) == pytest.approx(peak2, rel=0.01)
    assert res.theta[seg].max() <= 0  # the second swing is on the other side


def test_overturns_exactly_when_energy_suffices():
    b, h = 0.02, 0.08
    geo = block_geometry(b, h)
    al, p = geo.alpha, geo.p
    # from theta = 0 the block reaches theta = alpha iff w^2/2 >= p^2 (1 - cos alpha)
    w_crit = math.sqrt(2 * p * p * (1 - math.cos(al)))
    t = np.linspace(0.0, 0.5, 501)
    z = np.zeros_like(t)
    assert rocking_response(t, z, b, h, theta0=1e-9, omega0=1.01 * w_crit).toppled
    r = rocking_response(t, z, b, h, theta0=1e-9, omega0=0.99 * w_crit)
    assert not r.toppled and 0.5 < r.max_theta_ratio < 1.0


def test_outcome_after_the_record_ends_is_decided():
    """A block launched near the end of the record still topples during the free motion after it."""
    b, h = 0.02, 0.08
    geo = block_geometry(b, h)
    w_crit = math.sqrt(2 * geo.p ** 2 * (1 - math.cos(geo.alpha)))
    t = np.linspace(0.0, 0.01, 11)
    res = rocking_response(t, np.zeros_like(t), b, h, theta0=1e-9, omega0=1.05 * w_crit, tail_s=0.0)
    assert res.toppled and res.t_topple is not None


def test_ten_second_record_at_1khz_keeps_it_rocking():
    """Its speed (target > 100x real time) is `shakebot bench --only rocking`."""
    b, h = 0.02, 0.08
    t = np.arange(0.0, 10.0, 1e-3)
    a = 0.4 * G * np.sin(2 * np.pi * 5 * t)  # keeps it rocking for the whole 10 s
    res = rocking_response(t, a, b, h)
    assert res.rocked and res.impacts > 50 and not res.toppled


def test_cosine_pulse_is_the_architecture_guide_pulse():
    pga_g, kappa = 0.5, 0.1
    t, a = cosine_pulse_acceleration(pga_g, kappa, dt=1e-4)
    f = 1 / (2 * math.pi * kappa)
    assert t[-1] == pytest.approx(1 / f)
    assert a.max() == pytest.approx(pga_g * G)
    v = np.concatenate([[0], np.cumsum(0.5 * (a[1:] + a[:-1]) * np.diff(t))])
    assert v.max() / a.max() == pytest.approx(kappa, rel=1e-3)  # PGV/PGA
    assert v[-1] == pytest.approx(0.0, abs=1e-4)


def test_cosine_boundary_long_pulses_tend_to_uplift_and_short_ones_need_more():
    b, h = 0.02, 0.08
    pts = cosine_pulse_overturn_boundary(b, h, [1.0, 0.1, 0.05], scan_step_g=0.02, pga_max_g=2.0,
                                         tol_g=2e-4)
    long_, mid, short = (p.pga_g for p in pts)
    # quasi-static limit: a pulse much longer than 1/p overturns as soon as it uplifts
    assert long_ == pytest.approx(0.25, rel=0.03)
    assert short > mid > long_
    for pt in pts:
        # bracketed to tol_g (toppling is not monotonic in PGA: islands may sit just above)
        assert topples_cosine(pt.pga_g + 2e-4, pt.pgv_pga_s, b, h)
        assert not topples_cosine(pt.pga_g - 2e-4, pt.pgv_pga_s, b, h)
        assert not topples_cosine(0.5 * (0.25 + pt.pga_g), pt.pgv_pga_s, b, h)


def test_cosine_boundary_reports_safe_islands():
    b, h = 0.02, 0.08
    (pt,) = cosine_pulse_overturn_boundary(b, h, [0.03], scan_step_g=0.02, pga_max_g=2.2)
    assert pt.pga_g is not None and pt.islands
    for lo, hi in pt.islands:
        assert lo > pt.pga_g
        assert not topples_cosine(0.5 * (lo + hi), 0.03, b, h)
        assert topples_cosine(lo - 0.01, 0.03, b, h)


def test_sampling_rate_does_not_change_the_outcome():
    """The same pulse sampled at 10 kHz (decimated inside) and at 1 kHz gives the same threshold."""
    b, h, kappa = 0.02, 0.08, 0.05

    def threshold(dt):
        lo, hi = 0.25, 1.0
        for _ in range(14):
            mid = 0.5 * (lo + hi)
            t, a = cosine_pulse_acceleration(mid, kappa, dt=dt)
            top = rocking_response(t, a, b, h, tail_s=0.0, record=False).toppled
            lo, hi = (lo, mid) if top else (mid, hi)
        return hi

    assert threshold(1e-4) == pytest.approx(threshold(1e-3), rel=0.01)


def test_boundary_scan_finds_a_narrow_window_below_the_coarse_boundary():
    """b 0.02, h 0.08, PGV/PGA 0.0823 s: the block topples in a 0.0045 g window from 0.2838 g,
    stands again up to 0.2903 g, then topples. A plain 0.02 g scan (levels 0.27, 0.29) steps over
    the window and reports 0.2903 g; the window rescan finds 0.2838 g within tol_g."""
    from drivers.physics.rocking import cosine_pulse_overturn_boundary, topples_cosine

    (p,) = cosine_pulse_overturn_boundary(0.02, 0.08, [0.0823], tol_g=1e-3)
    assert p.pga_g == pytest.approx(0.2838, abs=1e-3)
    assert topples_cosine(p.pga_g + 1e-3, 0.0823, 0.02, 0.08)
    assert not topples_cosine(p.pga_g - 1e-3, 0.0823, 0.02, 0.08)
    assert p.islands and p.islands[0][0] == pytest.approx(0.2883, abs=1e-3)
    (coarse,) = cosine_pulse_overturn_boundary(0.02, 0.08, [0.0823], window_g=0.02)
    assert coarse.pga_g == pytest.approx(0.2903, abs=1e-3)  # the old answer, for contrast


@pytest.mark.parametrize("b,h,k", [(0.02, 0.08, 0.06), (0.015, 0.09, 0.11), (0.025, 0.07, 0.045)])
def test_boundary_scan_agrees_with_a_brute_force_fine_scan(b, h, k):
    """Against every 0.0025 g from uplift to 0.15 g above: the first toppling PGA agrees to
    the fine step (varied blocks, so nothing is tuned to the shipped one)."""
    from drivers.physics.rocking import block_geometry, cosine_pulse_overturn_boundary, topples_cosine

    up = block_geometry(b, h).uplift_g
    levels = up + 0.0025 * np.arange(61)
    first = next((a for a in levels if topples_cosine(float(a), k, b, h)), None)
    (p,) = cosine_pulse_overturn_boundary(b, h, [k], pga_max_g=float(levels[-1]))
    if first is None:
        assert p.pga_g is None
    else:
        assert first - 0.0025 - 1e-3 <= p.pga_g <= first + 1e-3
