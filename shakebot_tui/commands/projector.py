"""`shakebot projector`: the read-only projector view of a running console (its live gauges,
countdown, result and diagram), in this terminal or served to a browser (textual-serve)."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

NAME = "projector"
HELP = "read-only projector view of the running console (in this terminal, or --serve to a browser)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", metavar="DIR", default=None,
                        help="the console's data folder (default: $SHAKEBOT_DATA or ~/.local/share/shakebot)")
    parser.add_argument("--feed", metavar="SOCKET", default=None,
                        help="the console's feed socket (default: DIR/projector.sock)")
    parser.add_argument("--serve", action="store_true",
                        help="serve the view to a browser instead of showing it here")
    parser.add_argument("--host", default=None,
                        help="address to listen on with --serve (default 127.0.0.1; another needs --public)")
    parser.add_argument("--port", type=int, default=8000, help="port for --serve (default 8000)")
    parser.add_argument("--public", action="store_true",
                        help="listen on the network (default 0.0.0.0) behind a one-time token link")


def _feed(args: argparse.Namespace) -> Path:
    from shakebot_tui.storage.paths import default_data_dir
    from shakebot_tui.ui.feed import feed_path

    if args.feed:
        return Path(args.feed).expanduser()
    return feed_path(Path(args.data).expanduser() if args.data else default_data_dir())


def _serve(args: argparse.Namespace, feed: Path) -> int:
    from shakebot_tui.ui.serve import OneTimeToken, is_loopback, make_server, missing_server

    host = args.host or ("0.0.0.0" if args.public else "127.0.0.1")
    if not is_loopback(host) and not args.public:
        print(f"shakebot: --host {host} is a network address: add --public (the link then needs a "
              "one-time token), or leave --host out for 127.0.0.1", file=sys.stderr)
        return 1
    if not 1 <= args.port <= 65535:
        print(f"shakebot: --port {args.port}: must be 1 to 65535", file=sys.stderr)
        return 1
    missing = missing_server()
    if missing:
        print(f"shakebot: {missing}", file=sys.stderr)
        return 1
    guard = OneTimeToken() if args.public else None
    command = shlex.join([sys.executable, "-m", "shakebot_tui", "projector", "--feed", str(feed)])
    shown = "<this machine's address>" if host == "0.0.0.0" else host
    link = f"http://{shown}:{args.port}/" + (f"?token={guard.token}" if guard else "")
    print(f"shakebot: projector view of {feed} at {link}" + (
        "\n  (a one-time link: it opens one browser; restart to make a new one)" if guard else ""), flush=True)
    make_server(command, host=host, port=args.port, guard=guard).serve()
    return 0


def run(args: argparse.Namespace) -> int:
    feed = _feed(args)
    if args.serve:
        return _serve(args, feed)
    if args.public or args.host:
        print("shakebot: --host and --public belong to --serve", file=sys.stderr)
        return 1
    from shakebot_tui.ui.feed import FeedClient
    from shakebot_tui.ui.projector import ProjectorApp

    client = FeedClient(feed).start()
    try:
        ProjectorApp(client).run()
    finally:
        client.close()
    return 0
