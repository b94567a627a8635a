"""Telemetry: the latest TelemetrySnapshot plus fixed-size ring buffers, behind one short lock.

The worker writes (update / push); the UI reads (snapshot / traces) at any rate. Every method holds
the lock only for a dict update or an array copy, so a reader never stalls the worker.
"""

from __future__ import annotations

import threading
from dataclasses import fields, replace
from typing import Any

import numpy as np

from shakebot_tui.engine.snapshot import TelemetrySnapshot

TRACE_NAMES = ("t", "commanded", "measured", "velocity", "acceleration")
_SNAP_FIELDS = frozenset(f.name for f in fields(TelemetrySnapshot))


class RingBuffer:
    """Fixed-capacity columns of float64; the oldest rows are overwritten."""

    def __init__(self, capacity: int, names: tuple[str, ...]) -> None:
        self.capacity = int(capacity)
        self.names = names
        self._data = np.full((len(names), self.capacity), np.nan)
        self._head = 0   # next write index
        self._count = 0

    def push(self, columns: dict[str, np.ndarray]) -> None:
        n = len(next(iter(columns.values())))
        if n == 0:
            return
        block = np.vstack([np.broadcast_to(np.asarray(columns.get(k, np.nan), dtype=float), (n,))
                           for k in self.names])
        if n >= self.capacity:
            block = block[:, -self.capacity:]
            n = self.capacity
        end = self._head + n
        if end <= self.capacity:
            self._data[:, self._head:end] = block
        else:
            k = self.capacity - self._head
            self._data[:, self._head:] = block[:, :k]
            self._data[:, : n - k] = block[:, k:]
        self._head = end % self.capacity
        self._count = min(self.capacity, self._count + n)

    def arrays(self) -> dict[str, np.ndarray]:
        if self._count < self.capacity:
            out = self._data[:, : self._count].copy()
        else:
            out = np.roll(self._data, -self._head, axis=1).copy()
        return {k: out[i] for i, k in enumerate(self.names)}

    def clear(self) -> None:
        self._head = 0
        self._count = 0


class Telemetry:
    """snapshot() -> TelemetrySnapshot; traces() -> {t, commanded, measured, velocity, acceleration}
    (numpy copies, oldest first, at most `capacity` samples; measured is NaN without a camera fix)."""

    def __init__(self, capacity: int = 4096) -> None:
        self._lock = threading.Lock()
        self._snap = TelemetrySnapshot()
        self._ring = RingBuffer(capacity, TRACE_NAMES)

    def snapshot(self) -> TelemetrySnapshot:
        with self._lock:
            return self._snap

    def traces(self) -> dict[str, np.ndarray]:
        with self._lock:
            return self._ring.arrays()

    # ---- worker side ----------------------------------------------------------------------------
    def update(self, **values: Any) -> None:  # Any: TelemetrySnapshot fields of many types
        bad = set(values) - _SNAP_FIELDS
        if bad:
            raise KeyError(f"unknown telemetry fields: {sorted(bad)}")
        with self._lock:
            self._snap = replace(self._snap, **values)

    def push(self, **columns: np.ndarray) -> None:
        with self._lock:
            self._ring.push(columns)

    def clear_traces(self) -> None:
        with self._lock:
            self._ring.clear()
