"""Seeded link faults: loss, duplication, reordering and latency, per direction of a link.

Decisions come from an injected `numpy.random.Generator`, so a run is reproducible for a
seed given the same traffic. Delays are wall-clock (it models the network, not the vehicle).
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass
from itertools import count
from typing import Any

import numpy as np

REORDER_HOLD = 0.03  # [s] extra delay of a reordered datagram, so later ones overtake it


@dataclass(frozen=True, kw_only=True)
class FaultConfig:
    loss: float = 0.0  # probability a datagram is dropped
    duplicate: float = 0.0  # probability a datagram is delivered twice
    reorder: float = 0.0  # probability a datagram is held back behind later ones
    latency: float = 0.0  # [s] one-way delay added to every datagram

    @property
    def active(self) -> bool:
        return bool(self.loss or self.duplicate or self.reorder or self.latency)

    def __post_init__(self):
        for name in ("loss", "duplicate", "reorder"):
            p = getattr(self, name)
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"--{name} must be a probability in [0, 1], got {p}")
        if not 0.0 <= self.latency <= 60.0:
            raise ValueError(f"--latency must be 0..60000 ms, got {self.latency * 1000:g}")


@dataclass(kw_only=True)
class FaultStats:
    passed: int = 0
    dropped: int = 0
    duplicated: int = 0
    reordered: int = 0


class FaultyChannel:
    """One direction of one link: `push` datagrams in, `pop_ready` them out when due."""

    def __init__(self, config: FaultConfig, rng: np.random.Generator):
        self.config, self.rng = config, rng
        self.active = config.active  # (frozen) asked for every datagram
        self.stats = FaultStats()
        self._heap: list[tuple[float, int, Any]] = []
        self._tie = count()

    def push(self, item: Any, now: float) -> list[Any]:
        """Queue `item`; returns what is deliverable right away (fast path without faults)."""
        cfg = self.config
        if not self.active:
            self.stats.passed += 1
            return [item]
        if cfg.loss and self.rng.random() < cfg.loss:
            self.stats.dropped += 1
            return []
        copies = 1
        if cfg.duplicate and self.rng.random() < cfg.duplicate:
            copies = 2
            self.stats.duplicated += 1
        for _ in range(copies):
            due = now + cfg.latency
            if cfg.reorder and self.rng.random() < cfg.reorder:
                due += REORDER_HOLD * (1.0 + self.rng.random())
                self.stats.reordered += 1
            heapq.heappush(self._heap, (due, next(self._tie), item))
        self.stats.passed += 1
        return self.pop_ready(now)

    def pop_ready(self, now: float) -> list[Any]:
        if not self._heap:
            return []
        out = []
        while self._heap and self._heap[0][0] <= now:
            out.append(heapq.heappop(self._heap)[2])
        return out

    @property
    def next_due(self) -> float | None:
        return self._heap[0][0] if self._heap else None
