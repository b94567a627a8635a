"""What the projector shows, made from the console's state (pure, no textual): the telemetry
snapshot's state and gauges, plus what the screen on top offers through its `board()` (the
classroom: countdown, live PGA, votes, result, theory, diagram). Published on the projector feed
(ui.feed) at the console's telemetry rate."""

from __future__ import annotations

from typing import Any

from drivers.rigconfig import G
from shakebot_tui.ui.text import phase_text


def board_state(snap: Any, mechanics: Any, screen_board: dict[str, Any] | None = None,
                *, mass_kg: float = 0.0) -> dict[str, Any]:
    """The board: state words, gauges (SI values and limits), the fault if any, and the screen's
    own fields (title, caption, big, result, status, votes, theory, diagram)."""
    fault = getattr(snap, "fault", None)
    board: dict[str, Any] = {
        "state": snap.state.value,
        "homed": bool(snap.homed),
        "phase": phase_text(snap.state, snap.message or "", snap.trial_progress),
        "progress": float(snap.trial_progress),
        "position_m": snap.position_m,
        "travel_m": float(mechanics.travel_between_switches_m),
        "velocity_mps": float(snap.velocity_mps),
        "velocity_limit_mps": float(mechanics.max_velocity_mps),
        "acceleration_g": float(snap.acceleration_mps2) / G,
        "acceleration_limit_g": float(mechanics.max_acceleration_for(mass_kg)) / G,
        "fault": fault.describe() if fault is not None else None,
        "title": "", "caption": "", "big": "", "result": "", "status": "",
        "votes": None, "theory": "", "diagram": None,
    }
    if screen_board:
        board.update({k: v for k, v in screen_board.items() if k in board or k == "screen"})
    return board


STAGE_WORDS = {"predict": "The class votes: toppled or balanced?", "countdown": "Stand back!",
               "shaking": "Shaking", "answer": "What did the block do?", "done": "The lesson is over"}


def lesson_board(lesson: Any, index: int, stage: str, results: list[Any], votes: Any,
                 theory_line: Any, *, big: tuple[str, str], result: str) -> dict[str, Any]:
    """The classroom's part of the board: the step, the big figure (caption, value), the result,
    the votes, theory for the pulse played and the class's diagram."""
    n = len(lesson.steps) if lesson is not None else 0
    title = (f"{lesson.name} - step {index + 1} of {n}: {lesson.steps[index].title}"
             if lesson is not None and 0 <= index < n else
             lesson.name if lesson is not None else "Classroom: choosing a lesson")
    last = results[-1] if results and stage == "after" else None
    return {"screen": "classroom", "title": title, "caption": big[0], "big": big[1], "result": result,
            "status": STAGE_WORDS.get(stage, ""),
            "votes": [votes.toppled, votes.balanced] if votes else None,
            "theory": last.theory.sentence() if last is not None and last.theory else "",
            "diagram": {"points": [[r.theory.pgv_pga_s, r.theory.pga_g, r.observed]
                                   for r in results if r.theory is not None],
                        "theory": theory_line}}


def board_of(app: Any) -> dict[str, Any]:
    """The board for the console app as it is now (the top-most screen that offers one)."""
    screen_board: dict[str, Any] | None = None
    for scr in reversed(list(getattr(app, "screen_stack", ()))):
        fn = getattr(scr, "board", None)
        if callable(fn) and getattr(scr, "is_mounted", False):
            screen_board = fn()
            break
    return board_state(app.snapshot, app.mechanics, screen_board)


def start_feed(app: Any) -> Any:
    """The projector feed for this console (ui.feed.FeedServer on its data folder), or None with
    app.feed_error saying why (another console publishes there; an unwritable folder). No toast:
    `shakebot projector` tells the viewer when nobody publishes."""
    from shakebot_tui.ui.feed import FeedServer, feed_path

    if not app.data_dir.is_dir():       # no data folder (yet): nothing of it to publish
        return None
    try:
        return FeedServer(feed_path(app.data_dir)).start()
    except OSError as exc:
        app.feed_error = f"projector feed off: {exc}"
        app.log.warning(app.feed_error)
        return None


def publish(app: Any) -> None:
    feed = getattr(app, "feed", None)
    if feed is not None and feed.clients:      # nobody watching: nothing to make
        try:
            feed.publish(board_of(app))
        except Exception as exc:  # noqa: BLE001 - the projector must never stop the console
            app.feed = None
            feed.close()
            app.notify(f"projector feed stopped: {exc}", severity="warning", timeout=8)
