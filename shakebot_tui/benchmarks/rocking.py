"""Rocking-block speed: the Housner block (drivers.physics.rocking.rocking_response) integrating a
10 s, 1 kHz ground motion that keeps it rocking (many impacts), as simulated seconds per wall
second (ratio against real time = 1). The target (a 10 s record in < 0.1 s: > 100x) used to be a
test assertion; it depends on the machine's load, so it is read off here."""

from __future__ import annotations

import time

import numpy as np

from drivers.physics.rocking import rocking_response
from drivers.units import G
from shakebot_tui.benchmarks import BenchResult


def run(quick: bool = False) -> list[BenchResult]:
    b, h = 0.02, 0.08
    t = np.arange(0.0, 10.0, 1e-3)
    a = 0.4 * G * np.sin(2 * np.pi * 5 * t)
    best = float("inf")
    res = None
    for _ in range(1 if quick else 5):
        t0 = time.perf_counter()
        res = rocking_response(t, a, b, h)
        best = min(best, time.perf_counter() - t0)
    speed = float(t[-1]) / best
    assert res is not None
    return [BenchResult("rocking.ten_second_record", speed, "x real time", baseline="real time",
                        baseline_value=1.0, ratio=speed,
                        note=f"{best * 1e3:.1f} ms for 10 s at 1 kHz, {res.impacts} impacts "
                             f"(target > 100x); best of {1 if quick else 5}")]
