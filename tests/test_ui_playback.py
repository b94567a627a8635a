"""Record playback in the console (Pilot, real Engine, fast sim clock): the picker shows only record
files, the source peaks match the published record, fit / time scale give a commanded trace that
passes the envelope, and the record is played and saved as a trial."""

from __future__ import annotations

import asyncio
import shutil
from pathlib import Path

from drivers.rigconfig import G
from shakebot_tui.storage.session import read_trials
from shakebot_tui.ui.screens.modals import ConfirmScreen
from shakebot_tui.ui.screens.playback import PlaybackScreen, RecordTree
from shakebot_tui.ui.testing import (close_sim_app, on_screen, pick_record, quick_rig_file, screen_text, sim_app,
                                     wait_for)

DATA = Path(__file__).parent / "data"
RECORD = "RSN6_IMPVALL.I_I-ELC180-hor1.AT2"


def _at2_pga_g(path: Path) -> float:
    """Max |acceleration| of a PEER .AT2 in g, parsed here by hand (4 header lines, then values)."""
    values = [float(tok) for line in path.read_text().splitlines()[4:] for tok in line.split()]
    return max(abs(v) for v in values)


async def _open_playback(pilot) -> PlaybackScreen:
    await pilot.press("r")
    return await on_screen(pilot, PlaybackScreen)


async def _play(pilot, app, until=lambda row: True) -> dict:
    """ctrl+r, confirm with y, wait for the trial's row (one that until(row) accepts)."""
    await pilot.press("ctrl+r")
    assert await on_screen(pilot, ConfirmScreen)
    await pilot.press("y")
    assert await wait_for(pilot, lambda: app.last_row is not None and until(app.last_row), 60)
    return app.last_row


def _tree_labels(tree: RecordTree) -> set[str]:
    return {str(n.label) for n in tree.root.children}


def test_record_playback(tmp_path):
    root = tmp_path / "records"
    (root / "more").mkdir(parents=True)
    shutil.copy(DATA / RECORD, root / RECORD)
    (root / "notes.toml").write_text("x = 1\n")
    (root / "photo.png").write_bytes(b"\x89PNG")
    (root / "two-column.csv").write_text("t_s,acc_g\n0,0\n0.01,0.1\n0.02,0\n")

    async def go():
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path))
        try:
            async with app.run_test(size=(100, 30)) as pilot:
                scr = await _open_playback(pilot)
                await pick_record(pilot, scr, root, RECORD)
                # the picker lists only folders and record types
                assert _tree_labels(scr.query_one(RecordTree)) == {"more", RECORD, "two-column.csv"}
                text = screen_text(app)
                assert f"source PGA {_at2_pga_g(root / RECORD):.3f} g" in text, text
                # fit to the rig, and play it 10x faster (similitude time scale 0.01)
                scr.query_one("#rec-fit").toggle()
                lam = scr.query_one("#rec-lambda")
                lam.value = "0.01"
                assert await wait_for(pilot, lambda: scr.traj is not None and scr.traj.meta.get("fitted")
                                      and abs(scr.traj.meta["time_scale"] - 0.01) < 1e-12, 20)
                assert await wait_for(pilot, lambda: scr.ok)
                assert "envelope passes" in screen_text(app)
                dur = scr.traj.duration_s
                src = scr.acc.duration_s
                assert 0.09 * src < dur < 0.1 * src + 5.0   # time x sqrt(0.01), plus the rest tail
                row = await _play(pilot, app)
                folder = Path(app.engine.session.path)
        finally:
            close_sim_app(app)
        assert row["motion_kind"] == "record" and row["outcome"] == "completed"
        rows = read_trials(folder)
        assert rows[-1]["trial"] == row["trial"] and rows[-1]["record"].endswith(RECORD)
        # fitted: the played PGA is the largest the rig allows (<= 1.2 g design limit), not the source's
        assert 0.0 < rows[-1]["desired_pga_g"] <= 11.8 / G + 1e-9

    asyncio.run(go())


def test_a_record_played_after_a_pbr_session_does_not_land_in_it(tmp_path):
    """Found in tmux: Finish a PBR session, then Play record - the record became a trial of the
    finished rock session and overwrote its session.toml specimen (name, mass, b, h) with a blank one."""
    from shakebot_tui.ui.screens.modals import ResponseScreen
    from shakebot_tui.ui.screens.session import SessionScreen

    root = tmp_path / "records"
    root.mkdir()
    (root / "tiny.csv").write_text("t_s,acc_g\n0,0\n0.05,0.05\n0.1,0\n0.15,-0.05\n0.2,0\n")

    async def go():
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path))
        try:
            async with app.run_test(size=(100, 30)) as pilot:
                await pilot.press("p")
                ses = await on_screen(pilot, SessionScreen)
                ses.query_one("#spec-name").value = "rock-Z"
                ses.query_one("#spec-b").value = "20"
                ses.query_one("#spec-h").value = "60"
                await pilot.press("enter")
                assert await wait_for(pilot, lambda: ses.view == "plan")
                ses.query_one("#pga").value = "0.1"
                await pilot.pause()
                await pilot.press("ctrl+r")
                assert await on_screen(pilot, ConfirmScreen)
                await pilot.press("y")
                assert await wait_for(pilot, lambda: isinstance(app.screen, ResponseScreen), 60)
                await pilot.press("b")
                assert await wait_for(pilot, lambda: app.screen is ses)
                rock = Path(app.engine.session.path)
                await pilot.press("ctrl+f")
                assert await on_screen(pilot, ConfirmScreen)
                await pilot.press("y")
                assert await wait_for(pilot, lambda: type(app.screen).__name__ == "HomeScreen")
                await pilot.press("r")
                scr = await on_screen(pilot, PlaybackScreen)
                inp = scr.query_one("#record-dir")
                inp.focus()
                inp.value = str(root)
                await pilot.press("enter")
                tree = scr.query_one(RecordTree)
                assert await wait_for(pilot, lambda: _tree_labels(tree) == {"tiny.csv"})
                tree.focus()
                tree.move_cursor(tree.root.children[0])
                await pilot.press("enter")
                assert await wait_for(pilot, lambda: scr.ok, 20)
                await _play(pilot, app, lambda row: row["motion_kind"] == "record")
                played = Path(app.engine.session.path)
        finally:
            close_sim_app(app)
        assert played != rock
        assert [r["motion_kind"] for r in read_trials(rock)] == ["pulse"]
        import tomllib
        spec = tomllib.loads((rock / "session.toml").read_text())["specimen"]
        assert spec["name"] == "rock-Z" and abs(spec["half_width_m"] - 0.02) < 1e-12
        assert read_trials(played)[-1]["record"].endswith("tiny.csv")

    asyncio.run(go())


def test_the_picker_leaves_its_folder_and_the_specimen_mass_is_the_trials(tmp_path):
    """Issue 14 item 12: Backspace on the tree goes up a folder, ctrl+o cycles to the shipped PEER
    records (profiles/records); the specimen mass field is checked (named, with its range) and is
    the mass the trial runs and records with."""
    from drivers.rigconfig import PROFILES_DIR

    root = tmp_path / "records"
    (root / "sub").mkdir(parents=True)
    shutil.copy(DATA / RECORD, root / "sub" / RECORD)

    async def go():
        app = sim_app(tmp_path, rig_file=quick_rig_file(tmp_path))
        try:
            async with app.run_test(size=(100, 30)) as pilot:
                scr = await _open_playback(pilot)
                tree = scr.query_one(RecordTree)
                scr.go_to(root / "sub")
                tree.focus()
                await pilot.press("backspace")
                assert Path(tree.path).resolve() == root.resolve()
                assert scr.query_one("#record-dir").value == str(root.resolve())
                shipped = (PROFILES_DIR / "records").resolve()
                for _ in range(4):
                    if Path(tree.path).resolve() == shipped:
                        break
                    await pilot.press("ctrl+o")
                assert Path(tree.path).resolve() == shipped
                await pick_record(pilot, scr, root / "sub", RECORD)
                scr.query_one("#rec-fit").toggle()
                mass = scr.query_one("#rec-mass")
                mass.value = "3"
                assert await wait_for(pilot, lambda: "specimen mass must be >= 0 and <= 2 kg"
                                      in str(scr.query_one("#record-verdict").render()), 10)
                mass.value = "1.5"
                assert await wait_for(pilot, lambda: scr.ok, 20)
                row = await _play(pilot, app)
        finally:
            close_sim_app(app)
        assert row["specimen_mass_kg"] == 1.5 and row["outcome"] == "completed"

    asyncio.run(go())
