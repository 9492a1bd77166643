"""The obstacles as flat arrays for the compiled segment tests (planner/kernels.py), and the
numpy fast paths over the same arrays: membership and distance lower bounds.

Obstacles are grown by a margin (the vehicle radius): boxes to boxes (conservative at
edges), balls exactly, convex polytopes by offsetting their faces (conservative at edges).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .shapes import Ball, Box, Convex


class PackedObstacles(NamedTuple):
    """What the compiled kernels take as `obs` (numba accepts a NamedTuple of arrays):
    box_lo, box_hi  (dim, nb)   axis-aligned boxes, transposed
    ball_c, ball_r  (nc, dim), (nc,)
    cvx_A, cvx_b    (nf, dim), (nf,)  the faces of every convex polytope, stacked; polytope p
                    owns rows cvx_at[p]:cvx_at[p + 1] (A x <= b inside, unit normals)
    fly_lo, fly_hi  (dim,)      where a segment may be: one with an end outside hits at t = 0
                                (+-inf: anywhere)
    Build it with `pack`."""

    box_lo: np.ndarray
    box_hi: np.ndarray
    ball_c: np.ndarray
    ball_r: np.ndarray
    cvx_A: np.ndarray
    cvx_b: np.ndarray
    cvx_at: np.ndarray
    fly_lo: np.ndarray
    fly_hi: np.ndarray

    def polytopes(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """(A, b) of each convex polytope."""
        at = self.cvx_at
        return [(self.cvx_A[at[p]:at[p + 1]], self.cvx_b[at[p]:at[p + 1]]) for p in range(len(at) - 1)]

    def contains(self, pts: np.ndarray, grow: float = 0.0) -> np.ndarray:
        """Which points (n, dim) lie inside an obstacle (grown by `grow` more)."""
        pts = np.asarray(pts, float)
        inside = np.zeros(len(pts), bool)
        if self.box_lo.shape[1]:
            lo, hi = self.box_lo.T - grow, self.box_hi.T + grow
            inside |= np.any(np.all((pts[:, None] >= lo) & (pts[:, None] <= hi), axis=-1), axis=1)
        if len(self.ball_r):
            d = np.linalg.norm(pts[:, None] - self.ball_c, axis=-1)
            inside |= np.any(d <= self.ball_r + grow, axis=1)
        for A, b in self.polytopes():
            inside |= np.all(pts @ A.T <= b + grow, axis=1)
        return inside

    def lower_bounds(self, pts: np.ndarray) -> np.ndarray:
        """(n, obstacles) lower bounds of the distance from each point to each obstacle, in
        `groups` order (boxes, balls, convex): exact for boxes and balls and inside convex
        polytopes, the largest face distance outside them."""
        pts = np.asarray(pts, float)
        cols = []
        if self.box_lo.shape[1]:
            d = np.maximum(self.box_lo.T - pts[:, None], pts[:, None] - self.box_hi.T)  # (n, nb, dim)
            out = np.linalg.norm(np.maximum(d, 0), axis=-1)
            cols.append(np.where(out > 0, out, d.max(axis=-1)))
        if len(self.ball_r):
            cols.append(np.linalg.norm(pts[:, None] - self.ball_c, axis=-1) - self.ball_r)
        cols += [(pts @ A.T - b).max(axis=1)[:, None] for A, b in self.polytopes()]
        return np.concatenate(cols, axis=1) if cols else np.zeros((len(pts), 0))


def groups(obstacles) -> np.ndarray:
    """The order `pack` keeps obstacles in (boxes, then balls, then convex polytopes): the
    indices into `obstacles`."""
    kinds = [[i for i, o in enumerate(obstacles) if isinstance(o, t)] for t in (Box, Ball, Convex)]
    if sum(map(len, kinds)) != len(obstacles):
        bad = next(o for o in obstacles if not isinstance(o, Box | Ball | Convex))
        raise TypeError(f"unknown obstacle {bad!r}")
    return np.array([i for k in kinds for i in k], np.int64)


def pack(obstacles, dim: int, grow: float = 0.0, fly: tuple | None = None) -> PackedObstacles:
    """The obstacles grown by `grow`, as the kernels' arrays; `fly` = (lo, hi): the box a
    segment must stay in (None: anywhere)."""
    boxes = [o for o in obstacles if isinstance(o, Box)]
    balls = [o for o in obstacles if isinstance(o, Ball)]
    convex = [o for o in obstacles if isinstance(o, Convex)]
    groups(obstacles)  # only known shapes
    faces = [(c.halfspaces[0], c.halfspaces[1] + grow) for c in convex]
    fly_lo, fly_hi = (np.full(dim, -np.inf), np.full(dim, np.inf)) if fly is None else fly

    def f(x):
        return np.ascontiguousarray(x, dtype=float)

    return PackedObstacles(
        box_lo=f(np.array([b.lo - grow for b in boxes]).reshape(-1, dim).T),
        box_hi=f(np.array([b.hi + grow for b in boxes]).reshape(-1, dim).T),
        ball_c=f(np.array([b.center for b in balls]).reshape(-1, dim)),
        ball_r=f(np.array([b.radius + grow for b in balls], float)),
        cvx_A=f(np.vstack([A for A, _ in faces]) if faces else np.zeros((0, dim))),
        cvx_b=f(np.concatenate([b for _, b in faces]) if faces else np.zeros(0)),
        cvx_at=np.cumsum([0] + [len(b) for _, b in faces]).astype(np.int64),
        fly_lo=f(fly_lo),
        fly_hi=f(fly_hi),
    )
