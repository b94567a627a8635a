"""Benchmarks for `shakebot bench`: each module defines run(quick: bool) -> list[BenchResult].

Results are ratios against a baseline measured in the same process, never absolute timings alone.
"""

from __future__ import annotations

import contextlib
from dataclasses import asdict, dataclass
from typing import Iterator


@dataclass(frozen=True)
class BenchResult:
    name: str
    value: float
    unit: str
    baseline: str = ""
    baseline_value: float | None = None
    ratio: float | None = None  # value / baseline_value, oriented so > 1 means ours is better
    note: str = ""

    def as_dict(self) -> dict:
        return asdict(self)


# Modules run by `shakebot bench`, in order (a module that does not exist yet is skipped): names
# under shakebot_tui.benchmarks, except those in ELSEWHERE (the console's, which needs Textual and
# so lives in ui/: nothing below ui imports it).
MODULES = ("stepgen", "sim", "detection", "corners", "realism", "fusion", "engine", "rocking", "fidelity",
           "coverage", "adaptive", "cpu", "ui")
ELSEWHERE = {"ui": "shakebot_tui.ui.benchmark"}


def module_name(name: str) -> str:
    """The importable module of benchmark `name`."""
    return ELSEWHERE.get(name, f"shakebot_tui.benchmarks.{name}")


@contextlib.contextmanager
def one_cv_thread() -> Iterator[None]:
    """Run OpenCV on one thread (the per-core figures the issues ask for), then restore it."""
    import cv2

    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        yield
    finally:
        cv2.setNumThreads(threads)
