"""Session folder names (issue 13 item 8): distinct names never share a folder, a readable slug is
kept, a long name stays a legal file name, find() reopens exactly its own name, and a replay of a
replay keeps one "(replay of ...)" suffix."""

from pathlib import Path

import pytest

from shakebot_tui.experiments.runner import replay_name
from shakebot_tui.storage.paths import MAX_SESSION_SLUG, session_folder_name
from shakebot_tui.storage.session import Session

PAIRS = [("岩石", "地震"), ("rock 1", "rock/1"), ("PBR A", "PBR-A"), (".", ".."), ("\t", "session"),
         ("rock", "rock-2"), ("a" * 300, "a" * 301)]


@pytest.mark.parametrize("a, b", PAIRS)
def test_distinct_names_get_distinct_folders(tmp_path, a, b):
    fa, fb = Session.create(tmp_path, a).path, Session.create(tmp_path, b).path
    assert fa != fb and fa.is_dir() and fb.is_dir()
    assert Session.find(tmp_path, a) == fa and Session.find(tmp_path, b) == fb
    for f in (fa, fb):
        assert len(f.name) <= 16 + MAX_SESSION_SLUG + 7 and "/" not in f.name


def test_a_plain_name_is_its_own_folder_name_and_a_lossy_one_keeps_its_slug():
    assert session_folder_name("PBR-A") == "PBR-A" and session_folder_name("granite_03") == "granite_03"
    assert session_folder_name("PBR run #1").startswith("PBR-run-1_")
    assert session_folder_name("岩石").startswith("session_")
    assert session_folder_name("x" * 300)[:MAX_SESSION_SLUG] == "x" * MAX_SESSION_SLUG


def test_a_second_session_of_one_name_is_numbered_and_found_newest(tmp_path):
    from datetime import datetime

    t = datetime(2026, 12, 17, 10, 0, 0)
    one = Session.create(tmp_path, "rock 1", now=t).path
    two = Session.create(tmp_path, "rock 1", now=t).path
    assert two.name == one.name + "-2" and Session.find(tmp_path, "rock 1") == two
    assert Session.find(tmp_path, "rock/1") is None


def test_a_replay_of_a_replay_keeps_one_suffix():
    once = replay_name("grid", "20261217-100000-grid")
    twice = replay_name(once, "20261217-110000-grid_1a2b3c")
    assert once == "grid (replay of 20261217-100000-grid)"
    assert twice == "grid (replay of 20261217-110000-grid_1a2b3c)"
    assert Path(session_folder_name(replay_name(twice, "x" * 80))).name
