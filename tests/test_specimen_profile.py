"""A profile's [specimen] physics: restitution honoured on the simulated rig, squat blocks refused
before anything moves, a typo'd key reported as unknown (issue 15 item 5)."""

import json
from pathlib import Path

import pytest

from drivers.physics.rocking import cosine_pulse_overturn_boundary, topples_cosine
from drivers.sim.specimen import parse_specimen
from drivers.validate import ConfigError
from shakebot_tui.cli import main
from shakebot_tui.engine.api import SpecimenInfo
from shakebot_tui.experiments.profile import parse_profile

ROOT = Path(__file__).resolve().parent.parent
PULSE = [{"pga_g": 0.3, "pgv_pga_s": 0.05}]


@pytest.fixture(scope="module")
def rig(tmp_path_factory) -> str:
    """The shipped sim rig without its camera (the specimen is what these runs exercise)."""
    import tomllib

    import tomli_w

    with open(ROOT / "profiles" / "rig-sim.toml", "rb") as fh:
        cfg = tomllib.load(fh)
    cfg["camera"]["enabled"] = False
    path = tmp_path_factory.mktemp("rig") / "rig-sim-nocam.toml"
    path.write_text(tomli_w.dumps(cfg))
    return str(path)


def _profile(tmp_path, specimen: str, name="e test") -> Path:
    p = tmp_path / f"{abs(hash(specimen))}.toml"
    p.write_text(f'name = "{name}"\n[specimen]\nname = "block"\n{specimen}\n'
                 '[[pulses]]\npga_g = 0.55\npgv_pga_s = 0.05\n')
    return p


@pytest.mark.parametrize("e", [0.3, None])
def test_the_profiles_restitution_reaches_the_simulated_block(tmp_path, capsys, rig, e):
    """b 0.02, h 0.08 under a 0.55 g, 0.05 s pulse: Housner's e = 0.912 topples it (its boundary
    is 0.36 g there), e = 0.3 loses so much at the first impact that it stands (0.94 g)."""
    b, h = 0.02, 0.08
    assert topples_cosine(0.55, 0.05, b, h) and not topples_cosine(0.55, 0.05, b, h, 0.3)
    (bd,) = cosine_pulse_overturn_boundary(b, h, [0.05], 0.3, pga_max_g=1.5)
    assert bd.pga_g > 0.8
    spec = f"half_width_m = {b}\nhalf_height_m = {h}\n" + (f"restitution = {e}\n" if e is not None else "")
    data = tmp_path / "data"
    rc = main(["run", str(_profile(tmp_path, spec)), "--headless", "--accept-nominal", "--data", str(data),
               "--rig", rig, "--json"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0
    (row,) = out["trials"]
    assert row["outcome"] == "completed"
    assert row["response"] == ("balanced" if e == 0.3 else "toppled")
    saved = (Path(out["session_dir"]) / "profile.toml").read_text()
    assert ("restitution = 0.3" in saved) == (e == 0.3)


def test_a_squat_block_is_refused_before_anything_moves(tmp_path, capsys, rig):
    data = tmp_path / "data"
    prof = _profile(tmp_path, "half_width_m = 0.04\nhalf_height_m = 0.02")  # b/h = 2: e = -0.2
    rc = main(["run", str(prof), "--headless", "--accept-nominal", "--data", str(data), "--rig", rig])
    err = capsys.readouterr().err
    assert rc != 0
    assert "specimen.half_width_m = 0.04" in err and "b/h must be <= 1.41" in err
    assert "give restitution in [0, 1]" in err and len(err.strip().splitlines()) == 1
    assert not list(data.rglob("trials.csv"))  # no session, no trial


def test_squat_blocks_are_fine_with_a_restitution_and_refused_without():
    p = parse_profile({"name": "x", "pulses": PULSE, "specimen": {"half_width_m": 0.04, "half_height_m": 0.02,
                                                  "restitution": 0.5}})
    assert p.specimen.restitution == 0.5
    with pytest.raises(ConfigError, match=r"b/h must be <= 1.41"):
        parse_profile({"name": "x", "pulses": PULSE, "specimen": {"half_width_m": 0.0284, "half_height_m": 0.02}})
    # b/h = 1.41 exactly is fine: sin^2(atan 1.41) = 0.6653, e = 1 - 1.5 x 0.6653 = 0.002
    assert parse_profile({"name": "x", "pulses": PULSE, "specimen": {"half_width_m": 0.0282, "half_height_m": 0.02}})
    with pytest.raises(ValueError, match="b/h must be <= 1.41"):
        SpecimenInfo("s", half_width_m=0.03, half_height_m=0.01)
    with pytest.raises(ValueError, match=r"restitution = 1.5: must be"):
        parse_profile({"name": "x", "pulses": PULSE, "specimen": {"half_width_m": 0.02, "half_height_m": 0.08,
                                                  "restitution": 1.5}})
    with pytest.raises(ConfigError, match=r"sim.specimen.half_width_m = 0.05: b/h = 2.5"):
        parse_specimen({"specimen": {"half_width_m": 0.05, "half_height_m": 0.02}})


def test_a_typo_is_an_unknown_key_with_the_allowed_keys():
    with pytest.raises(ConfigError) as exc:
        parse_profile({"name": "x", "pulses": PULSE, "specimen": {"half_widht_m": 0.02, "half_height_m": 0.08}})
    msg = str(exc.value)
    assert "specimen.half_widht_m = 0.02: unknown key" in msg
    for key in ("half_width_m", "half_height_m", "restitution", "mass_kg"):
        assert key in msg
    assert "give both" not in msg
