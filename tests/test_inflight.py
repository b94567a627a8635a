"""The trial in flight (storage.inflight): written before the bed moves, kept up to date at most
every 0.5 s of rig time, cleared with the row; a session reopened after a crash records the trial
as aborted, saying where it stopped."""

from shakebot_tui.storage.inflight import IN_FLIGHT_FILE
from shakebot_tui.storage.session import Session, read_trials


def test_a_crash_before_the_row_leaves_an_aborted_row_on_reopen(tmp_path):
    s = Session.create(tmp_path, "crash")
    n = s.reserve_trial()
    s.in_flight.start({"trial": n, "motion_kind": "pulse", "pga_g": 0.3, "pgv_pga_s": 0.1, "duration_s": 0.63,
                       "specimen": "rock", "start_m": None})
    text0 = (s.path / IN_FLIGHT_FILE).read_text()
    s.in_flight.progress("baseline", 0.1, 10.0)
    s.in_flight.progress("motion", 0.1, 10.2)      # a new phase is written at once
    s.in_flight.progress("motion", 0.3, 10.4)      # 0.2 s later: not rewritten
    assert "motion" in (s.path / IN_FLIGHT_FILE).read_text() and text0 != (s.path / IN_FLIGHT_FILE).read_text()
    assert "elapsed_s = 0.1" in (s.path / IN_FLIGHT_FILE).read_text()
    s.in_flight.progress("motion", 0.45, 10.75)
    assert "elapsed_s = 0.45" in (s.path / IN_FLIGHT_FILE).read_text()
    # the process dies here; the next one opens the session
    again = Session.open(s.path)
    row = read_trials(s.path)[0]
    assert row["trial"] == n and row["outcome"] == "aborted" and row["specimen"] == "rock" and row["pga_g"] == 0.3
    assert row["reason"] == ("interrupted: the process ended during the trial (0.45 s into the motion of 0.63 s); "
                             "the bed may have moved")
    assert again.next_trial == n + 1 and not (s.path / IN_FLIGHT_FILE).exists()
    Session.open(s.path)                            # once only
    assert len(read_trials(s.path)) == 1


def test_a_recorded_trial_clears_its_trace(tmp_path):
    s = Session.create(tmp_path, "ok")
    s.in_flight.start({"trial": 1, "motion_kind": "pulse"})
    s.append_trial({"trial": 1, "motion_kind": "pulse", "outcome": "completed"})
    s.in_flight.clear()
    assert not (s.path / IN_FLIGHT_FILE).exists()
    Session.open(s.path)
    assert [r["outcome"] for r in read_trials(s.path)] == ["completed"]
