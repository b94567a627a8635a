import math

import pytest

from drivers.rigconfig import DEFAULT_RIG, ConfigError, load_rig, parse_rig


def test_default_rig_has_the_papers_numbers():
    rig = load_rig()
    m = rig.mechanics
    assert rig.kind == "sim"
    assert m.pulley_radius_m == 0.02591 and m.pulses_per_rev == 2000
    assert m.travel_between_switches_m == 0.385
    assert m.max_velocity_mps == 0.5 and m.max_acceleration_mps2 == 11.8
    assert m.motor_torque_nm == 1.56 and m.carriage_mass_kg == 2.0
    assert math.isclose(m.step_m, 81.4e-6, rel_tol=1e-3)
    # 0.5 m/s at 81.4 um/step is 6142 steps/s (architecture guide)
    assert int(0.5 / m.step_m) == 6142


def test_payload_acceleration_limit():
    m = load_rig().mechanics
    # tau / (r (m_c + m_s)) / margin = 1.56 / (0.02591 * 4) / 1.25 = 12.04, capped at 11.8
    assert m.max_acceleration_for(2.0) == pytest.approx(11.8)
    big = 1.56 / 0.02591 / (2.0 + 4.0) / 1.25
    assert m.max_acceleration_for(4.0) == pytest.approx(big)


@pytest.mark.parametrize("key,value,needle", [
    ("pulley_radius_m", -1.0, "mechanics.pulley_radius_m = -1.0"),
    ("pulses_per_rev", 12.5, "mechanics.pulses_per_rev"),
    ("max_velocity_mps", float("nan"), "max_velocity_mps"),
    ("carriage_mass_kg", "2", "carriage_mass_kg = '2'"),
    ("wobble", 1, "unknown key"),
])
def test_bad_mechanics_named(key, value, needle):
    with pytest.raises(ConfigError) as ei:
        parse_rig({"kind": "sim", "mechanics": {key: value}}, "x.toml")
    msg = str(ei.value)
    assert msg.startswith("x.toml: ") and needle in msg


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(ConfigError, match="file not found"):
        load_rig(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("kind = \n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_rig(bad)


def test_kind_required_and_checked():
    with pytest.raises(ConfigError, match="kind = missing: is required"):
        parse_rig({}, "r.toml")
    with pytest.raises(ConfigError, match="must be one of sim, pi"):
        parse_rig({"kind": "robot"}, "r.toml")


def test_default_rig_path_exists():
    assert DEFAULT_RIG.exists()


@pytest.mark.parametrize("source", ["rtsp://10.0.0.5/stream", "http://cam.local/mjpg",
                                    "v4l2src device=/dev/video0 ! videoconvert ! appsink"])
def test_a_url_or_pipeline_camera_source_is_refused_unless_allowed(source):
    """camera.source goes to OpenCV: a URL or a GStreamer pipeline would be opened (issue 13 item 11)."""
    with pytest.raises(ConfigError, match=r"camera\.source.*URL or a GStreamer pipeline.*allow_stream"):
        parse_rig({"kind": "pi", "camera": {"source": source}}, "r.toml")
    cfg = parse_rig({"kind": "pi", "camera": {"source": source, "allow_stream": True}}, "r.toml")
    assert cfg.camera.source == source and cfg.camera.allow_stream
    for fine in ("0", "/dev/video2", "clips/bed.mp4"):
        assert parse_rig({"kind": "pi", "camera": {"source": fine}}, "r.toml").camera.source == fine
