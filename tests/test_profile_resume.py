"""Running a profile again into the session that holds some of its trials (issue 13 item 9): it is
refused unless the operator says --resume (play only the rest) or --new-session; resuming never
replays a done motion, an adaptive search picks up where it stopped, and profile.toml then lists
every trial in the folder."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from drivers.rigconfig import load_rig
from shakebot_tui.cli import main
from shakebot_tui.experiments.plan import ProfilePlan
from shakebot_tui.experiments.profile import load_profile, parse_profile
from shakebot_tui.experiments.resume import ResumeError, resume_plan
from shakebot_tui.storage.session import read_trials
from shakebot_tui.ui.testing import quick_rig_file

HEAD = """name = "resume test"
[specimen]
name = "block"
mass_kg = 0.3
"""


def _profile(tmp_path: Path, name: str, pgas: list[float]) -> Path:
    p = tmp_path / f"{name}.toml"
    p.write_text(HEAD + "".join(f"[[pulses]]\npga_g = {a}\npgv_pga_s = 0.1\n" for a in pgas))
    return p


def _run(capsys, prof: Path, data: Path, rig: Path, *extra: str) -> tuple[int, dict | None, str]:
    rc = main(["run", str(prof), "--headless", "--accept-nominal", "--data", str(data), "--rig", str(rig),
               "--json", *extra])
    out = capsys.readouterr()
    return rc, (json.loads(out.out) if out.out.strip() else None), out.err


def test_a_second_run_is_refused_resumed_or_new(tmp_path, capsys):
    rig = quick_rig_file(tmp_path)
    data = tmp_path / "data"
    rc, first, _ = _run(capsys, _profile(tmp_path, "two", [0.1, 0.15]), data, rig)
    assert rc == 0 and len(first["trials"]) == 2
    session = Path(first["session_dir"])
    four = _profile(tmp_path, "four", [0.1, 0.15, 0.2, 0.12])

    rc, out, err = _run(capsys, four, data, rig)              # neither flag: nothing is played
    assert rc == 1 and out is None
    assert "already holds 2 trial(s): pass --resume" in err and "--new-session" in err
    assert len(read_trials(session)) == 2

    rc, out, err = _run(capsys, four, data, rig, "--resume")
    assert rc == 0, err
    assert "resuming: 2 trial(s) of this profile are already in the session" in err
    assert [r["pga_g"] for r in out["trials"]] == [0.2, 0.12]           # only what was not done
    rows = read_trials(session)
    assert [r["trial"] for r in rows] == [1, 2, 3, 4] and [r["pga_g"] for r in rows] == [0.1, 0.15, 0.2, 0.12]
    saved = load_profile(session / "profile.toml").planned_trials()     # every trial in the folder
    assert [m.pga_g for m in saved] == [0.1, 0.15, 0.2, 0.12]

    rc, out, err = _run(capsys, four, data, rig, "--resume")           # all done: nothing moves
    assert rc == 0 and out["trials"] == [] and "the plan is complete" in err
    assert len(read_trials(session)) == 4

    other = _profile(tmp_path, "other", [0.3, 0.1])
    rc, out, err = _run(capsys, other, data, rig, "--resume")
    assert rc == 1 and "is not the profile's next motion" in err and "--new-session" in err
    assert len(read_trials(session)) == 4

    rc, out, err = _run(capsys, four, data, rig, "--new-session")
    assert rc == 0 and len(out["trials"]) == 4 and Path(out["session_dir"]) != session
    assert len(read_trials(session)) == 4


def _respond(pga: float) -> str:
    return "toppled" if pga > 0.31 else "balanced"


def test_an_adaptive_search_resumes_where_it_stopped():
    """Three answered trials fed back from the session's rows leave the search exactly where a
    run that never stopped would be: the same next motion, and then the same ones after it."""
    mech = load_rig().mechanics
    prof = parse_profile({"name": "a", "adaptive": [{"pgv_pga_s": 0.1, "pga_min_g": 0.1, "pga_max_g": 0.45,
                                                     "tolerance_g": 0.01, "max_trials": 8}]}, "a.toml")
    live = ProfilePlan(prof, mech)
    rows = []
    for n in range(1, 4):
        m = live.next_motion()
        rows.append({"trial": n, "motion_kind": "pulse", "pga_g": m.pga_g, "pgv_pga_s": m.pgv_pga_s,
                     "outcome": "completed", "response": _respond(m.pga_g), "specimen": "block"})
        live.observe(m, _respond(m.pga_g))
    rows.insert(1, dict(rows[1], trial=99, outcome="aborted", response="unknown"))   # retried: played again
    resumed = ProfilePlan(prof, mech)
    played = resume_plan(resumed, rows, Path("/s"))
    assert [m.pga_g for m in played] == [r["pga_g"] for r in rows if r["outcome"] == "completed"]
    for _ in range(3):
        a, b = live.next_motion(), resumed.next_motion()
        assert a == b and a is not None
        live.observe(a, _respond(a.pga_g))
        resumed.observe(b, _respond(b.pga_g))


def test_a_row_of_another_motion_is_refused():
    prof = parse_profile({"name": "p", "pulses": [{"pga_g": 0.2, "pgv_pga_s": 0.1}]}, "p.toml")
    plan = ProfilePlan(prof, load_rig().mechanics)
    with pytest.raises(ResumeError, match="trial 1 .* is not the profile's next motion"):
        resume_plan(plan, [{"trial": 1, "motion_kind": "pulse", "pga_g": 0.3, "pgv_pga_s": 0.1,
                            "outcome": "completed"}], Path("/s"))
