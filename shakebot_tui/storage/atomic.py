"""Crash-safe file writes: a file is either its old content or its new content, never half of each."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def fsync_dir(path: str | Path) -> None:
    """Make a rename/creation inside directory `path` durable (no-op where unsupported)."""
    try:
        fd = os.open(str(path), os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _umask() -> int:
    """The process's umask (read by setting it and putting it back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write `data` to `path` via a temp file in the same folder + fsync + rename + fsync(folder).
    The file gets the mode a plain open() would give it (0666 less the umask), not the temp
    file's private 0600: a lab shares its data folder."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=str(p.parent))
    try:
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, p)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    fsync_dir(p.parent)


def atomic_write_text(path: str | Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def append_durable(path: str | Path, text: str) -> None:
    """Append `text` to `path`, then fsync before returning (the line is on disk).

    All or nothing: if the write or fsync fails (a full disk, a size limit) the file is cut back
    to its old length and the error raised, so a half-written line is never left for the next
    append to be glued onto. A fragment an earlier crash left at the end (no closing newline) is
    closed with a newline first: it stays, on its own line, for the reader to set aside (kept,
    never deleted: storage.session moves such lines to trials-damaged.txt)."""
    p = Path(path)
    new = not p.exists()
    fd = os.open(p, os.O_RDWR | os.O_APPEND | os.O_CREAT, 0o666)
    try:
        size = os.lseek(fd, 0, os.SEEK_END)
        torn = bool(size) and os.pread(fd, 1, size - 1) != b"\n"
        data = (b"\n" if torn else b"") + text.encode("utf-8")
        try:
            done = 0
            while done < len(data):
                done += os.write(fd, data[done:])
            os.fsync(fd)
        except BaseException:
            _truncate_quietly(fd, size)
            raise
    finally:
        os.close(fd)
    if new:
        fsync_dir(p.parent)


def _truncate_quietly(fd: int, size: int) -> None:
    """Put an appended-to file back to `size` bytes (best effort: it is called while failing)."""
    try:
        os.ftruncate(fd, size)
        os.fsync(fd)
    except OSError:
        pass
