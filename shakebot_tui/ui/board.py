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
