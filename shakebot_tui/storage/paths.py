"""Where Shakebot keeps its data (sessions, calibrations)."""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path


def default_data_dir() -> Path:
    """$SHAKEBOT_DATA, else $XDG_DATA_HOME/shakebot, else ~/.local/share/shakebot."""
    env = os.environ.get("SHAKEBOT_DATA")
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_DATA_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".local" / "share"
    return base / "shakebot"


MAX_SESSION_SLUG = 60   # characters of a session name kept in its folder name


def session_folder_name(name: str) -> str:
    """The folder-name part of a session called `name`: its slug (below), at most
    MAX_SESSION_SLUG characters, plus '_' and 6 hex digits of the name's hash whenever the slug is
    not the name itself, so distinct names never share a folder ("rock 1" and "rock/1", "PBR A"
    and "PBR-A", "岩石" and "地震", ".", a tab) and a long name stays a legal file name."""
    s = slug(name, "session")[:MAX_SESSION_SLUG].rstrip("-.") or "session"
    if s == name:
        return s
    return f"{s}_{hashlib.sha1(name.encode('utf-8', 'surrogatepass')).hexdigest()[:6]}"


def slug(text: str, fallback: str, *, fold: bool = False) -> str:
    """Text -> a folder-safe name (`fallback` when nothing is left). Two forms, each the one its
    folders have always used on disk:
    fold=False (session folders): case kept, runs of anything but [A-Za-z0-9._-] become '-',
      e.g. "PBR run #1" -> "PBR-run-1";
    fold=True (calibration folders): lower case, runs of anything but [a-z0-9] become '-',
      e.g. "Simulated Shakebot" -> "simulated-shakebot".
    Leading/trailing '-' and '.' are dropped."""
    if fold:
        s = re.sub(r"[^a-z0-9]+", "-", text.lower())
    else:
        s = re.sub(r"[^A-Za-z0-9._-]+", "-", text)
    return s.strip("-.") or fallback
