"""Checks on what will be flown: pairwise separation in time between vehicles flying
piecewise-linear timed tracks. (Clearance to obstacles, exact with FCL, is geometry's
ObstacleSet.)

A timed track is (t, xyz): strictly increasing times [s] and positions [map units]; between
samples the vehicle moves linearly, before t[0] it waits at xyz[0], after t[-1] it holds at
xyz[-1] (the paper's vehicles stop at their goal).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, kw_only=True)
class Separation:
    """The closest two vehicles come: `distance` [map units] at time `t` [s], ids i < j."""

    distance: float
    t: float
    i: int
    j: int


def positions_at(t: np.ndarray, track_t: np.ndarray, track_xyz: np.ndarray) -> np.ndarray:
    """Positions of a timed track at times t (waits before, holds after)."""
    return np.stack(
        [np.interp(t, track_t, track_xyz[:, k]) for k in range(track_xyz.shape[1])], axis=-1
    )


def min_separation(
    tracks: list[tuple[np.ndarray, np.ndarray]], ids: list[int] | None = None, only: int | None = None
) -> Separation:
    """Exact closest approach of any two timed tracks (`only`: of track `only` to the
    others): between consecutive sample times of a pair both move linearly, so the pair's
    distance over each such interval has a closed-form minimum."""
    ids = ids or list(range(1, len(tracks) + 1))
    if len(tracks) < 2:
        return Separation(distance=np.inf, t=0.0, i=ids[0] if ids else 0, j=0)
    best = Separation(distance=np.inf, t=0.0, i=ids[0], j=ids[1])
    pairs = [(a, b) for a in range(len(tracks)) for b in range(a + 1, len(tracks))
             if only is None or only in (a, b)]
    lo = np.array([np.min(x, axis=0) for _, x in tracks])
    hi = np.array([np.max(x, axis=0) for _, x in tracks])
    for a, b in pairs:
        if np.linalg.norm(np.maximum(0, np.maximum(lo[a] - hi[b], lo[b] - hi[a]))) >= best.distance:
            continue  # their bounding boxes are farther apart than the closest pair so far
        grid = np.union1d(tracks[a][0], tracks[b][0])  # both move linearly in between
        rel = positions_at(grid, *tracks[a]) - positions_at(grid, *tracks[b])
        d0 = rel[:-1] if len(grid) > 1 else rel
        dv = rel[1:] - d0 if len(grid) > 1 else np.zeros_like(rel)
        vv = np.einsum("td,td->t", dv, dv)
        s = np.clip(-np.einsum("td,td->t", d0, dv) / np.where(vv > 0, vv, 1.0), 0.0, 1.0)
        dist = np.linalg.norm(d0 + s[:, None] * dv, axis=1)
        k = int(np.argmin(dist))
        if dist[k] < best.distance:
            t = grid[k] + (s[k] * (grid[k + 1] - grid[k]) if len(grid) > 1 else 0.0)
            best = Separation(distance=float(dist[k]), t=float(t), i=ids[a], j=ids[b])
    return best


def separation_series(
    tracks: list[tuple[np.ndarray, np.ndarray]], dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """(times, min pairwise distance at each time) for time-series plots."""
    t_end = max(float(t[-1]) for t, _ in tracks)
    grid = np.arange(0.0, t_end + dt, dt)
    pos = np.stack([positions_at(grid, t, x) for t, x in tracks])
    n = len(tracks)
    d = np.full(len(grid), np.inf)
    for a in range(n):
        for b in range(a + 1, n):
            d = np.minimum(d, np.linalg.norm(pos[a] - pos[b], axis=-1))
    return grid, d
