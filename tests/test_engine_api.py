"""engine.api: value validation (bad inputs refused with clear messages) and the transition table."""

import math

import pytest

from shakebot_tui.engine import api
from shakebot_tui.engine.api import (
    ACCEPTS, InterlockPolicy, TRANSITIONS, Jog, MotionRequest, MoveTo, RunTrial, SetResponse, SpecimenInfo, State,
    TransitionError, check_transition,
)


@pytest.mark.parametrize("kw, match", [
    (dict(kind="wave"), "motion kind must be one of pulse, record, sine, sweep, noise; got 'wave'"),
    (dict(kind="pulse", pga_g=math.nan, pgv_pga_s=0.1), r"pga_g must be a finite number in \(0, 5\] g; got nan"),
    (dict(kind="pulse", pga_g=-0.3, pgv_pga_s=0.1), "pga_g .* got -0.3"),
    (dict(kind="pulse", pga_g=0.0, pgv_pga_s=0.1), "pga_g"),
    (dict(kind="pulse", pga_g=50.0, pgv_pga_s=0.1), "pga_g .*got 50"),
    (dict(kind="pulse", pga_g=math.inf, pgv_pga_s=0.1), "pga_g"),
    (dict(kind="pulse", pga_g=0.3, pgv_pga_s=-1), "pgv_pga_s"),
    (dict(kind="pulse", pga_g=0.3, pgv_pga_s=1e6), "pgv_pga_s"),
    (dict(kind="pulse", pga_g="0.3", pgv_pga_s=0.1), "pga_g .*got '0.3'"),
    (dict(kind="pulse", pga_g=True, pgv_pga_s=0.1), "pga_g"),
    (dict(kind="pulse", pga_g=0.3), "needs both pga_g"),
    (dict(kind="record"), "needs record_path"),
    (dict(kind="record", record_path="a.AT2", scale=math.nan), "scale"),
    (dict(kind="record", record_path="a.AT2", scale=-2), "scale"),
    (dict(kind="record", record_path="a.AT2", scale=1e9), "scale"),
    (dict(kind="record", record_path="a.AT2", time_scale=0), "time_scale"),
    (dict(kind="record", record_path="a.AT2", scale=2.0, fit=True), "either scale or fit"),
    (dict(kind="record", record_path="a.AT2", units="furlongs"), "units"),
    (dict(kind="record", record_path="a.AT2", dt=-0.01), "dt"),
    (dict(kind="record", record_path="a.AT2", pga_g=0.3), "takes no pga_g"),
    (dict(kind="pulse", pga_g=0.3, pgv_pga_s=0.1, fit=True), "fit applies to records only"),
])
def test_motion_request_refuses_bad_values(kw, match):
    with pytest.raises(ValueError, match=match):
        MotionRequest(**kw)


def test_motion_request_accepts_good_values():
    m = MotionRequest("pulse", pga_g=0.3, pgv_pga_s=0.1)
    assert (m.pga_g, m.pgv_pga_s) == (0.3, 0.1)
    r = MotionRequest("record", record_path="x.AT2", units="gal", fit=True, time_scale=12.6)
    assert r.fit and r.time_scale == 12.6


@pytest.mark.parametrize("kw, match", [
    (dict(mass_kg=-1.0), "mass_kg"), (dict(mass_kg=math.nan), "mass_kg"), (dict(mass_kg=1e4), "mass_kg"),
    (dict(yaw_deg=720.0), "yaw_deg"), (dict(half_width_m=0.0), "half_width_m"),
    (dict(half_height_m=-0.1), "half_height_m"), (dict(name="a\nb"), "one line"),
])
def test_specimen_refuses_bad_values(kw, match):
    with pytest.raises(ValueError, match=match):
        SpecimenInfo(**kw)


def test_commands_refuse_bad_values():
    with pytest.raises(ValueError, match="jog delta_m"):
        Jog(math.nan)
    with pytest.raises(ValueError, match="must not be zero"):
        Jog(0.0)
    with pytest.raises(ValueError, match="move target x_m"):
        MoveTo(1e3)
    with pytest.raises(ValueError, match="toppled, balanced, unknown"):
        SetResponse(1, "fell over")
    with pytest.raises(ValueError, match="trial number"):
        SetResponse(0, "toppled")
    with pytest.raises(ValueError, match="MotionRequest"):
        RunTrial({"kind": "pulse"})  # type: ignore[arg-type]


def test_transition_table_is_explicit_and_closed():
    assert set(TRANSITIONS) == set(State)
    for old, news in TRANSITIONS.items():
        assert old not in news
    # every state can fault except faulted itself, and only Acknowledge leaves FAULTED
    for s in State:
        if s is not State.FAULTED:
            assert State.FAULTED in TRANSITIONS[s]
    assert TRANSITIONS[State.FAULTED] == {State.IDLE, State.READY}
    # nothing jumps from idle straight into a trial
    with pytest.raises(TransitionError, match="idle -> running is not allowed"):
        check_transition(State.IDLE, State.RUNNING)
    with pytest.raises(TransitionError):
        check_transition(State.FAULTED, State.RUNNING)
    check_transition(State.READY, State.RUNNING)
    # commands are accepted only where the table can take them
    assert "RunTrial" in ACCEPTS[State.READY] and "RunTrial" not in ACCEPTS[State.IDLE]
    for s in (State.FAULTED, State.RUNNING, State.HOMING):
        assert ACCEPTS[s] == frozenset()


def test_fault_reasons_cover_the_interlocks():
    for r in ("estop", "limit_switch", "driver_alarm", "accelerometer_lost", "camera_lost",
              "position_deviation", "worker_exception", "signal"):
        assert r in api.FAULT_REASONS


def test_position_deviation_policy_is_validated():
    with pytest.raises(ValueError, match="position_tolerance_m"):
        InterlockPolicy(position_tolerance_m=-1.0)
    with pytest.raises(ValueError, match="sensor_lost_s"):
        InterlockPolicy(sensor_lost_s=float("nan"))


def test_envelope_caps_only_ever_tighten_the_rig():
    from drivers.rigconfig import load_rig
    from shakebot_tui.engine.api import EnvelopeCaps

    mech = load_rig().mechanics
    loose = EnvelopeCaps(max_velocity_mps=3.0, max_acceleration_mps2=50.0, max_displacement_m=1.0).apply(mech)
    assert (loose.max_velocity_mps, loose.max_acceleration_mps2, loose.travel_margin_m) == (
        mech.max_velocity_mps, mech.max_acceleration_mps2, mech.travel_margin_m)
    tight = EnvelopeCaps(max_velocity_mps=0.2, max_displacement_m=0.05).apply(mech)
    assert tight.max_velocity_mps == 0.2 and tight.max_acceleration_mps2 == mech.max_acceleration_mps2
    assert (tight.travel_between_switches_m - 2 * tight.travel_margin_m) / 2 == pytest.approx(0.05)
    with pytest.raises(ValueError, match="max_velocity_mps"):
        EnvelopeCaps(max_velocity_mps=float("nan"))


def test_a_motion_the_planner_refuses_is_a_refusal_not_a_worker_exception(tmp_path):
    """A request valid by type but impossible to plan (a record compressed a trillion times) must
    come back as Refused with the planner's reason - the worker must not fault."""
    from pathlib import Path
    from drivers.rig import build_rig
    from shakebot_tui.engine.api import Engine, Home, MotionRequest, Refused, RunTrial, State

    rig = build_rig(None, realtime=False)
    eng = Engine(rig, data_dir=tmp_path, use_camera=False)
    try:
        eng.start()
        eng.submit(Home())
        assert eng.wait_idle(60)
        eng.poll_events()
        rec = Path(__file__).parent / "data" / "RSN6_IMPVALL.I_I-ELC180-hor1.AT2"
        eng.submit(RunTrial(MotionRequest("record", record_path=str(rec), time_scale=1e-12), accept_nominal=True))
        assert eng.wait_idle(60)
        refused = [e for e in eng.poll_events() if isinstance(e, Refused)]
        assert refused and "cannot plan record" in refused[-1].reason, refused
        assert eng.state is State.READY
    finally:
        eng.shutdown()
        rig.close()
