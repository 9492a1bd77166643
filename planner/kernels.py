"""The optimizer's inner loop, compiled with numba: segment-obstacle tests and the route cost
terms of a whole population, one pass per candidate with no temporary arrays.

Obstacles (already grown by the vehicle radius) are `obs`, a geometry.PackedObstacles (a
NamedTuple of arrays built by geometry.pack: boxes, balls, convex faces, the flyable box).
A route problem is a RouteSpec, the other vehicles a TrafficGrid: their positions on a time
grid, pos (n, T, dim), valid where mask (n, T), with a bounding box per block of grid steps
(traffic_blocks) to skip the far ones.

Compiled ahead of time on the first run on a machine with a C compiler (planner/compiled.py), by
numba's JIT otherwise (cached next to this file: cache=True); kernels.load() makes them ready.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from geometry import Box, pack

from .compiled import njit

INF = math.inf


class RouteSpec(NamedTuple):
    """One vehicle's route problem, as route_costs takes it (build it with `of`, which fixes
    the field types numba compiles for)."""

    start: np.ndarray  # (dim,)
    goal: np.ndarray  # (dim,)
    cos_turn: float  # cosine of the heading change that makes a turning point
    weights: np.ndarray  # (5,) P1..P5 of fuel, turning points, gap, collided, shortfall
    delay: float  # [s] waits at start before leaving
    speed: float  # [map units / s]
    separation: float  # [map units] required distance to the traffic
    # a candidate's separation scan stops once its shortfall exceeds this (its column then
    # holds a lower bound): 0 asks only "clear or not" (inf: the exact worst shortfall)
    enough: float = INF

    @classmethod
    def of(cls, start, goal, cos_turn, weights, delay, speed, separation, enough=INF) -> RouteSpec:
        return cls(np.ascontiguousarray(start, float), np.ascontiguousarray(goal, float), float(cos_turn),
                   np.ascontiguousarray(weights, float), float(delay), float(speed), float(separation),
                   float(enough))


class TrafficGrid(NamedTuple):
    """Other vehicles' positions pos (n, T, dim) every dt [s], valid where mask (n, T), and
    their bounding boxes blk_lo, blk_hi (n, blocks, dim) per `block` steps (traffic_blocks).
    Row v asks for the route's separation plus extra[v] (0 for a vehicle; a moving obstacle's
    centre asks for its radius + the vehicle's radius: extra = that - separation)."""

    pos: np.ndarray
    mask: np.ndarray
    blk_lo: np.ndarray
    blk_hi: np.ndarray
    block: int
    dt: float
    extra: np.ndarray  # (n,) [map units]

    @classmethod
    def of(cls, pos, mask, block, dt, extra=None) -> TrafficGrid:
        pos, mask = np.ascontiguousarray(pos, float), np.ascontiguousarray(mask, np.bool_)
        extra = np.zeros(len(pos)) if extra is None else np.ascontiguousarray(extra, float)
        return cls(pos, mask, *traffic_blocks(pos, mask, int(block)), int(block), float(dt), extra)


# The segment tests take the segment as scalars a0 a1 a2 (start) and d0 d1 d2 (direction),
# a2 = d2 = 0 in 2D: slicing arrays per segment costs numba reference counting, which
# would cost more than the tests themselves.


@njit(cache=True, nogil=True, inline="always")
def _ball_hit(a0, a1, a2, d0, d1, d2, c, i, r) -> float:
    """a + t d, t in [0, 1], against the ball (centre c[i], radius r): entry t or inf."""
    f0, f1 = a0 - c[i, 0], a1 - c[i, 1]
    f2 = a2 - c[i, 2] if c.shape[1] == 3 else 0.0
    qa = d0 * d0 + d1 * d1 + d2 * d2
    qb = 2.0 * (f0 * d0 + f1 * d1 + f2 * d2)
    qc = f0 * f0 + f1 * f1 + f2 * f2 - r * r
    if qc <= 0.0:
        return 0.0  # starts inside
    disc = qb * qb - 4.0 * qa * qc
    if qa <= 0.0 or disc < 0.0:
        return INF
    sq = math.sqrt(disc)
    t_in = (-qb - sq) / (2.0 * qa)
    t_out = (-qb + sq) / (2.0 * qa)
    if t_out < 0.0 or t_in > 1.0:
        return INF
    return max(t_in, 0.0)


@njit(cache=True, nogil=True, inline="always")
def _convex_hit(a0, a1, a2, d0, d1, d2, A, b, lo, hi) -> float:
    """a + t d against the polytope of faces A[lo:hi] x <= b[lo:hi]: entry t or inf."""
    enter, leave = -INF, INF
    three = A.shape[1] == 3
    for f in range(lo, hi):
        num = b[f] - A[f, 0] * a0 - A[f, 1] * a1 - (A[f, 2] * a2 if three else 0.0)
        den = A[f, 0] * d0 + A[f, 1] * d1 + (A[f, 2] * d2 if three else 0.0)
        if den == 0.0:
            if num < 0.0:
                return INF  # parallel to the face, outside it
        elif den < 0.0:
            enter = max(enter, num / den)
        else:
            leave = min(leave, num / den)
    if enter > leave or leave < 0.0 or enter > 1.0:
        return INF
    return max(enter, 0.0)


@njit(cache=True, nogil=True, inline="always")
def _slab(a, d, inv, lo, hi):
    """One axis of the slab test: the t interval of a + t d inside [lo, hi]."""
    if d == 0.0:  # parallel: inside all along, or never
        return (-INF, INF) if lo <= a <= hi else (INF, -INF)
    t1 = (lo - a) * inv
    t2 = (hi - a) * inv
    return (t1, t2) if t1 < t2 else (t2, t1)


@njit(cache=True, nogil=True, inline="always")
def _boxes_hit(a0, a1, a2, d0, d1, d2, lo, hi) -> float:
    """Slab test of a + t d, t in [0, 1], against every closed box [lo[:, i], hi[:, i]]
    (lo, hi: (dim, boxes)): the least entry t, or inf."""
    dim, nb = lo.shape
    best = INF
    i0 = 1.0 / d0 if d0 != 0.0 else 0.0
    i1 = 1.0 / d1 if d1 != 0.0 else 0.0
    i2 = 1.0 / d2 if d2 != 0.0 else 0.0
    # the segment's bounding box: most boxes are missed without any slab arithmetic
    lo0, hi0 = min(a0, a0 + d0), max(a0, a0 + d0)
    lo1, hi1 = min(a1, a1 + d1), max(a1, a1 + d1)
    lo2, hi2 = min(a2, a2 + d2), max(a2, a2 + d2)
    for i in range(nb):
        if (hi0 < lo[0, i] or lo0 > hi[0, i] or hi1 < lo[1, i] or lo1 > hi[1, i]
                or (dim == 3 and (hi2 < lo[2, i] or lo2 > hi[2, i]))):
            continue
        n0, f0 = _slab(a0, d0, i0, lo[0, i], hi[0, i])
        n1, f1 = _slab(a1, d1, i1, lo[1, i], hi[1, i])
        tmin = n0 if n0 > n1 else n1
        tmax = f0 if f0 < f1 else f1
        if dim == 3:
            n2, f2 = _slab(a2, d2, i2, lo[2, i], hi[2, i])
            tmin = tmin if tmin > n2 else n2
            tmax = tmax if tmax < f2 else f2
        if tmin <= tmax and tmax >= 0.0 and tmin <= 1.0:
            t = tmin if tmin > 0.0 else 0.0
            best = t if t < best else best
    return best


@njit(cache=True, nogil=True)
def routes_hit(R, L, obs, out, first_only):
    """For the legs R[p, s] + t L[p, s], t in [0, 1], of routes R (n, >= S, dim) with legs
    L (n, S, dim): the smallest t where each enters a grown obstacle (0 if an end lies
    outside the flyable box), inf if it does not, into out (n, S). With `first_only` a
    route's later legs are skipped after its first hit (left as they were in out). Whole
    populations per call: numba passes arrays with reference counting."""
    fly_lo, fly_hi, ball_c, ball_r = obs.fly_lo, obs.fly_hi, obs.ball_c, obs.ball_r
    n, S, dim = L.shape
    three = dim == 3
    for p in range(n):
        for s in range(S):
            a0, a1, d0, d1 = R[p, s, 0], R[p, s, 1], L[p, s, 0], L[p, s, 1]
            a2 = R[p, s, 2] if three else 0.0
            d2 = L[p, s, 2] if three else 0.0
            outside = False
            for k in range(dim):
                a, e = R[p, s, k], R[p, s, k] + L[p, s, k]
                outside = outside or a < fly_lo[k] or a > fly_hi[k] or e < fly_lo[k] or e > fly_hi[k]
            best = 0.0
            if not outside:
                best = _boxes_hit(a0, a1, a2, d0, d1, d2, obs.box_lo, obs.box_hi)
                for i in range(ball_r.shape[0]):
                    t = _ball_hit(a0, a1, a2, d0, d1, d2, ball_c, i, ball_r[i])
                    best = t if t < best else best
                for c in range(obs.cvx_at.shape[0] - 1):
                    t = _convex_hit(a0, a1, a2, d0, d1, d2, obs.cvx_A, obs.cvx_b, obs.cvx_at[c],
                                    obs.cvx_at[c + 1])
                    best = t if t < best else best
            out[p, s] = best
            if first_only and best < INF:
                break


@njit(cache=True, nogil=True)
def first_hits(a, b, obs):
    """routes_hit for single segments a[j] -> b[j], shape (m, dim) each: (m,)."""
    m, dim = a.shape
    R = a.reshape(m, 1, dim)
    L = (b - a).reshape(m, 1, dim)
    out = np.empty((m, 1))
    routes_hit(R, L, obs, out, False)
    return out[:, 0]


@njit(cache=True, nogil=True)
def _free(a, b, obs, work) -> bool:
    """Does the segment a -> b miss every obstacle? work: (3, dim) scratch."""
    dim = a.shape[0]
    for k in range(dim):
        work[0, k] = a[k]
        work[1, k] = b[k] - a[k]
    routes_hit(work[0:1].reshape(1, 1, dim), work[1:2].reshape(1, 1, dim), obs,
               work[2:3, 0:1], False)
    return work[2, 0] == INF


@njit(cache=True, nogil=True, inline="always")
def _dist(a, b) -> float:
    q = 0.0
    for k in range(a.shape[0]):
        q += (a[k] - b[k]) ** 2
    return math.sqrt(q)


TIGHTEN_ALPHAS = np.array([1.0, 0.5, 0.25, 0.125, 0.0625, 0.03125])


@njit(cache=True, nogil=True)
def tighten_path(path, rounds, drop, obs):
    """Move bends toward the chord of their neighbours (the largest of TIGHTEN_ALPHAS of the
    way that keeps both legs free) and, with `drop`, drop bends whose neighbours see each
    other (never two neighbours at once); every other bend at a time. Until nothing moves."""
    p = path.copy()
    work = np.empty((3, p.shape[1]))
    for _ in range(rounds):
        moved = False
        n = p.shape[0]
        if drop and n > 2:
            keep = np.ones(n, np.bool_)
            prev = False
            for i in range(1, n - 1):
                red = (not prev) and _free(p[i - 1], p[i + 1], obs, work)
                keep[i] = not red
                prev = red
            if not keep.all():
                p = p[keep]
                moved = True
        n = p.shape[0]
        for parity in (1, 2):
            for i in range(parity, n - 1, 2):
                a, c, b = p[i - 1], p[i], p[i + 1]
                ab = b - a
                t = min(max(np.sum((c - a) * ab) / max(np.sum(ab * ab), 1e-12), 0.0), 1.0)
                target = a + t * ab
                for alpha in TIGHTEN_ALPHAS:
                    cand = c + alpha * (target - c)
                    if _free(a, cand, obs, work) and _free(cand, b, obs, work):
                        if _dist(cand, c) > 1e-7:
                            p[i] = cand
                            moved = True
                        break
        if not moved:
            break
    return p


@njit(cache=True, nogil=True)
def polish_path(path, step, min_step, max_tries, dirs, drop, obs):
    """Pattern search on the bends: try each bend moved by `step` along each of `dirs`;
    keep the move that shortens its two legs most while both stay free; after a round with
    no gain (or `max_tries` rounds) tighten briefly and halve the step. Starts tightened."""
    p = tighten_path(path, 200, drop, obs)
    work = np.empty((3, p.shape[1]))
    tries = 0
    while step >= min_step and p.shape[0] > 2:
        improved = False
        tries += 1
        n = p.shape[0]
        for parity in (1, 2):
            for i in range(parity, n - 1, 2):
                a, c, b = p[i - 1], p[i], p[i + 1]
                old = _dist(c, a) + _dist(b, c)
                best_gain, best = 1e-10, -1
                for o in range(dirs.shape[0]):
                    cand = c + step * dirs[o]
                    gain = old - (_dist(cand, a) + _dist(b, cand))
                    if gain > best_gain and _free(a, cand, obs, work) and _free(cand, b, obs, work):
                        best_gain, best = gain, o
                if best >= 0:
                    p[i] = c + step * dirs[best]
                    improved = True
        if not improved or tries >= max_tries:
            p = tighten_path(p, 5, drop, obs)
            step, tries = step / 2, 0
    return p


@njit(cache=True, nogil=True)
def traffic_blocks(pos, mask, block):
    """Bounding box of each vehicle's valid positions per block of `block` grid steps:
    lo, hi (n, blocks, dim); lo > hi (+inf, -inf) where none is valid."""
    n, T, dim = pos.shape
    nb = (T + block - 1) // block
    lo = np.full((n, nb, dim), INF)
    hi = np.full((n, nb, dim), -INF)
    for v in range(n):
        for ti in range(T):
            if mask[v, ti]:
                b = ti // block
                for k in range(dim):
                    lo[v, b, k] = min(lo[v, b, k], pos[v, ti, k])
                    hi[v, b, k] = max(hi[v, b, k], pos[v, ti, k])
    return lo, hi


@njit(cache=True, nogil=True, inline="always")
def _at(R, L, SEG, CUM, p, j, flown, out):
    """Where route p is `flown` along it, into `out`, searching from leg j on; returns the
    leg."""
    S = SEG.shape[1]
    while j < S - 1 and CUM[p, j + 1] <= flown:
        j += 1
    w = min(max((flown - CUM[p, j]) / max(SEG[p, j], 1e-12), 0.0), 1.0)
    for k in range(R.shape[2]):
        out[k] = R[p, j, k] + w * L[p, j, k]
    return j


@njit(cache=True, nogil=True)
def route_costs(x, route, obs, traffic):
    """Cost terms of candidates x (pop, K * dim), routes route.start -> K waypoints ->
    route.goal (a RouteSpec) through the obstacles `obs` (PackedObstacles) among `traffic`
    (a TrafficGrid): columns fuel, turning points, gap, collided, separation shortfall (see
    problem.py for their meaning), and their sum weighted by route.weights. The route stops
    at its first obstacle; turning points count up to there; the separation shortfall is the
    worst (separation + extra[row] - distance) over the traffic's time grid, flying at
    route.speed after route.delay. A traffic block whose box is not nearer to the route's box
    over the same steps than it would have to be to make the shortfall worse is skipped; the
    scan stops once the shortfall exceeds route.enough."""
    start, goal, cos_turn, weights = route.start, route.goal, route.cos_turn, route.weights
    delay, speed, separation, enough = route.delay, route.speed, route.separation, route.enough
    pos, mask, blk_lo, blk_hi = traffic.pos, traffic.mask, traffic.blk_lo, traffic.blk_hi
    block, dt, extra = traffic.block, traffic.dt, traffic.extra
    pop = x.shape[0]
    dim = start.shape[0]
    if x.shape[1] % dim != 0:
        raise ValueError("route_costs: the columns of x are not whole waypoints (K * dim)")
    S = x.shape[1] // dim + 1
    out = np.zeros((pop, 6))
    R = np.empty((pop, S + 1, dim))
    L = np.empty((pop, S, dim))
    SEG = np.empty((pop, S))
    CUM = np.empty((pop, S + 1))
    n_traffic, T = mask.shape
    n_blocks = blk_lo.shape[1]
    here = np.empty(dim)
    HIT = np.full((pop, S), INF)
    box_lo = np.empty(dim)
    box_hi = np.empty(dim)
    WHERE = np.empty((max(block, 1), dim))
    # each row's box over all its blocks, and per candidate the rows whose box comes within
    # their required distance of the candidate's route's box (no other row can ever count)
    row_lo = np.full((n_traffic, dim), INF)
    row_hi = np.full((n_traffic, dim), -INF)
    for v in range(n_traffic):
        for b in range(n_blocks):
            for k in range(dim):
                row_lo[v, k] = min(row_lo[v, k], blk_lo[v, b, k])
                row_hi[v, k] = max(row_hi[v, k], blk_hi[v, b, k])
    near = np.empty(n_traffic, np.int64)
    for p in range(pop):  # the routes, their legs and lengths
        for k in range(dim):
            R[p, 0, k] = start[k]
            R[p, S, k] = goal[k]
        for i in range(S - 1):
            for k in range(dim):
                R[p, i + 1, k] = x[p, i * dim + k]
        CUM[p, 0] = 0.0
        for s in range(S):
            q = 0.0
            for k in range(dim):
                L[p, s, k] = R[p, s + 1, k] - R[p, s, k]
                q += L[p, s, k] * L[p, s, k]
            SEG[p, s] = math.sqrt(q)
            CUM[p, s + 1] = CUM[p, s] + SEG[p, s]
    routes_hit(R, L, obs, HIT, True)
    for p in range(pop):
        # fuel and gap: fly until the first obstacle
        first, fuel, gap = S, 0.0, 0.0
        for s in range(S):
            t = HIT[p, s]
            if t < INF:
                first = s
                fuel += t * SEG[p, s]
                g2 = 0.0
                for k in range(dim):
                    e = R[p, s, k] + t * L[p, s, k] - goal[k]
                    g2 += e * e
                gap = math.sqrt(g2)
                break
            fuel += SEG[p, s]
        # turning points between legs i and i + 1, i before the stop; zero legs skipped
        turns = 0
        for i in range(min(first, S - 1)):
            if SEG[p, i] > 1e-9 and SEG[p, i + 1] > 1e-9:
                c = 0.0
                for k in range(dim):
                    c += L[p, i, k] * L[p, i + 1, k]
                if c / (SEG[p, i] * SEG[p, i + 1]) < cos_turn:
                    turns += 1
        # separation, block by block of the time grid, against the rows near the route
        for k in range(dim):
            box_lo[k] = R[p, 0, k]
            box_hi[k] = R[p, 0, k]
            for i in range(1, S + 1):
                box_lo[k] = min(box_lo[k], R[p, i, k])
                box_hi[k] = max(box_hi[k], R[p, i, k])
        n_near = 0
        for v in range(n_traffic):
            need = separation + extra[v]
            gap2 = 0.0
            for k in range(dim):
                e = max(row_lo[v, k] - box_hi[k], box_lo[k] - row_hi[v, k], 0.0)
                gap2 += e * e
            if need > 0.0 and gap2 < need * need:
                near[n_near] = v
                n_near += 1
        worst = 0.0
        j = 0
        for blk in range(n_blocks):
            if worst > enough:
                break
            t0 = blk * block
            t1 = min(t0 + block, T) - 1
            # the route's box over the block: where it is at both ends, and the vertices between
            j = _at(R, L, SEG, CUM, p, j, max((t0 * dt - delay) * speed, 0.0), here)
            box_lo[:] = here
            box_hi[:] = here
            j1 = _at(R, L, SEG, CUM, p, j, max((t1 * dt - delay) * speed, 0.0), here)
            for k in range(dim):
                box_lo[k] = min(box_lo[k], here[k])
                box_hi[k] = max(box_hi[k], here[k])
                for i in range(j + 1, j1 + 1):
                    box_lo[k] = min(box_lo[k], R[p, i, k])
                    box_hi[k] = max(box_hi[k], R[p, i, k])
            placed = False  # the route's positions over the block's steps, once needed
            for vi in range(n_near):
                v = near[vi]
                if worst > enough:
                    break
                need = separation + extra[v]  # row v's required distance
                reach = need - worst  # only a distance below this makes the shortfall worse
                if reach <= 0.0:
                    continue
                gap2 = 0.0
                for k in range(dim):
                    e = max(blk_lo[v, blk, k] - box_hi[k], box_lo[k] - blk_hi[v, blk, k], 0.0)
                    gap2 += e * e
                if gap2 >= reach * reach:  # also where nobody is there: an empty box is infinitely far
                    continue
                if not placed:
                    jj = j
                    for ti in range(t0, t1 + 1):
                        jj = _at(R, L, SEG, CUM, p, jj, max((ti * dt - delay) * speed, 0.0), here)
                        for k in range(dim):
                            WHERE[ti - t0, k] = here[k]
                    placed = True
                for ti in range(t0, t1 + 1):
                    if mask[v, ti]:
                        d2 = 0.0
                        for k in range(dim):
                            e = WHERE[ti - t0, k] - pos[v, ti, k]
                            d2 += e * e
                        if d2 < reach * reach:
                            worst = need - math.sqrt(d2)
                            reach = need - worst
        out[p, 0] = fuel
        out[p, 1] = turns
        out[p, 2] = gap
        out[p, 3] = 1.0 if first < S else 0.0
        out[p, 4] = worst
        for c in range(5):
            out[p, 5] += weights[c] * out[p, c]
    return out


@njit(cache=True, nogil=True, inline="always")
def _push(keys, vals, n, key, val):
    """Binary min-heap on parallel arrays holding n entries: add one, return the new n."""
    i = n
    keys[i], vals[i] = key, val
    while i > 0:
        up = (i - 1) >> 1
        if keys[up] <= keys[i]:
            break
        keys[up], keys[i] = keys[i], keys[up]
        vals[up], vals[i] = vals[i], vals[up]
        i = up
    return n + 1


@njit(cache=True, nogil=True, inline="always")
def _pop(keys, vals, n):
    """Remove the least entry: (its value, the new n)."""
    val = vals[0]
    n -= 1
    keys[0], vals[0] = keys[n], vals[n]
    i = 0
    while True:
        c = 2 * i + 1
        if c >= n:
            break
        if c + 1 < n and keys[c + 1] < keys[c]:
            c += 1
        if keys[i] <= keys[c]:
            break
        keys[c], keys[i] = keys[i], keys[c]
        vals[c], vals[i] = vals[i], vals[c]
        i = c
    return val, n


@njit(cache=True, nogil=True, inline="always")
def _room(keys, vals, n):
    """The heap's arrays with room for one more entry."""
    if n < keys.shape[0]:
        return keys, vals
    k2, v2 = np.empty(2 * n), np.empty(2 * n, np.int64)
    k2[:n], v2[:n] = keys[:n], vals[:n]
    return k2, v2


@njit(cache=True, nogil=True)
def grid_astar(free, shape, h, start, goal):
    """Shortest 26-connected (8 in 2D) path between flat cell indices on a grid of free
    cells (C order, cell size h, 2D or 3D): A* with the octile distance, the exact grid
    distance without obstacles (consistent, so the goal's first pop is optimal). Returns
    the cell indices start..goal, or an empty array if cut off."""
    dim = shape.shape[0]
    # work on a copy padded with a blocked layer: neighbours need no bounds checks
    pshape = shape + 2
    stride = np.ones(dim, np.int64)
    pstride = np.ones(dim, np.int64)
    for k in range(dim - 2, -1, -1):
        stride[k] = stride[k + 1] * shape[k + 1]
        pstride[k] = pstride[k + 1] * pshape[k + 1]
    n_pad = 1
    for k in range(dim):
        n_pad *= pshape[k]
    coord = np.empty((n_pad, dim), np.int64)  # padded cell -> its (shifted) grid coordinates
    for j in range(n_pad):
        rem = j
        for k in range(dim):
            coord[j, k] = rem // pstride[k]
            rem -= coord[j, k] * pstride[k]
    to_pad = np.empty(free.shape[0], np.int64)
    pfree = np.zeros(n_pad, np.bool_)
    for i in range(free.shape[0]):
        rem, j = i, 0
        for k in range(dim):
            c = rem // stride[k]
            rem -= c * stride[k]
            j += (c + 1) * pstride[k]
        to_pad[i] = j
        pfree[j] = free[i]
    ps, pg = to_pad[start], to_pad[goal]
    n_off = 3**dim - 1
    delta = np.empty(n_off, np.int64)
    cost = np.empty(n_off)
    m = 0
    for code in range(3**dim):
        c, q2, d = code, 0, 0
        for k in range(dim):
            o = c % 3 - 1
            c //= 3
            q2 += o * o
            d += o * pstride[k]
        if q2 > 0:
            delta[m], cost[m] = d, h * math.sqrt(q2)
            m += 1
    r3, r2 = math.sqrt(3.0) - math.sqrt(2.0), math.sqrt(2.0) - 1.0

    g = np.full(n_pad, INF)
    parent = np.full(n_pad, -1, np.int64)
    done = np.zeros(n_pad, np.bool_)
    keys, vals = np.empty(4096), np.empty(4096, np.int64)
    g[ps] = 0.0
    n = _push(keys, vals, 0, 0.0, ps)
    while n > 0:
        cur, n = _pop(keys, vals, n)
        if done[cur]:
            continue
        done[cur] = True
        if cur == pg:
            break
        for o in range(n_off):
            nxt = cur + delta[o]
            if not pfree[nxt] or done[nxt]:
                continue
            cand = g[cur] + cost[o]
            if cand < g[nxt]:
                g[nxt], parent[nxt] = cand, cur
                a = abs(coord[nxt, 0] - coord[pg, 0])
                b = abs(coord[nxt, 1] - coord[pg, 1])
                if dim == 3:  # octile: diagonal moves first
                    c = abs(coord[nxt, 2] - coord[pg, 2])
                    lo, hi = min(a, b, c), max(a, b, c)
                    est = hi + r2 * (a + b + c - lo - hi) + r3 * lo
                else:
                    est = max(a, b) + r2 * min(a, b)
                keys, vals = _room(keys, vals, n)
                n = _push(keys, vals, n, cand + h * est, nxt)
    if not done[pg]:
        return np.empty(0, np.int64)
    count, c = 1, pg
    while c != ps:
        c = parent[c]
        count += 1
    out = np.empty(count, np.int64)
    c = pg
    for i in range(count - 1, -1, -1):
        j = 0
        for k in range(dim):
            j += (coord[c, k] - 1) * stride[k]
        out[i] = j
        c = parent[c]
    return out


@njit(cache=True, nogil=True)
def salp_chain(X, food, c1, lb, ub, c2, c3, out):
    """One SSA move (Eq. 6-8) of the chain X (n, dim) into out[:n], with the draws c2, c3
    (lead, dim) given: leaders around the food, each follower halfway to its (already
    moved) predecessor; bounds amended after the whole move."""
    n, dim = X.shape
    lead = c2.shape[0]
    for i in range(n):
        for k in range(dim):
            if i < lead:
                step = c1 * ((ub[k] - lb[k]) * c2[i, k] + lb[k])
                out[i, k] = food[k] + step if c3[i, k] >= 0.5 else food[k] - step
            else:
                out[i, k] = 0.5 * (X[i, k] + out[i - 1, k])
    for i in range(n):
        for k in range(dim):
            out[i, k] = min(max(out[i, k], lb[k]), ub[k])


@njit(cache=True, nogil=True)
def local_moves(food, sigma, normal, pick, block, lb, ub, out):
    """The hybrid's local search into out (m, dim): the food moved by normal * sigma; every
    other row (the even ones) moves only the coordinates of block pick[i]; clipped."""
    m, dim = normal.shape
    for i in range(m):
        for k in range(dim):
            x = food[k] + normal[i, k] * sigma[k]
            if i % 2 == 0 and k // block != pick[i]:
                x = food[k]
            out[i, k] = min(max(x, lb[k]), ub[k])


_loaded = False


def loaded() -> bool:
    return _loaded


def warm_calls() -> list[tuple[str, tuple]]:
    """(kernel, arguments) on tiny inputs, in the types an adaptive-seeded plan calls each
    kernel with: what load() calls (numba's JIT: loaded from its cache, not counted as
    planning) and the types planner.compiled compiles ahead of time; grid_astar in the types
    of the uniform seed search and the study's reference paths (planner.grid)."""
    d = 3
    obs = pack([Box(lo=np.ones(d), hi=np.full(d, 2.0))], d)
    a, b = np.zeros((2, d)), np.full((2, d), 3.0)
    path = np.array([[0.0, 0.0, 0.0], [1.5, 2.5, 1.5], [3.0, 3.0, 3.0]])
    traffic = TrafficGrid.of(np.zeros((1, 4, d)), np.ones((1, 4), np.bool_), 2, 0.2)
    X, lb, ub = np.zeros((4, d)), np.zeros(d), np.ones(d)
    return [
        ("first_hits", (a, b, obs)),
        ("tighten_path", (path, 2, True, obs)),
        ("polish_path", (path, 0.5, 0.25, 2, np.vstack([np.eye(d), -np.eye(d)]), True, obs)),
        ("traffic_blocks", (traffic.pos, traffic.mask, 2)),
        ("route_costs", (np.ones((2, d)), RouteSpec.of(a[0], b[0], 0.7, np.ones(5), 0.0, 0.5, 0.5), obs,
                         traffic)),
        ("salp_chain", (X, lb, 1.0, lb, ub, np.zeros((2, d)), np.zeros((2, d)), X)),
        ("local_moves", (lb, ub, np.zeros((2, d)), np.zeros(2, np.int64), 3, lb, ub, X[:2])),
        ("grid_astar", (np.ones(8, np.bool_), np.full(d, 2, np.int64), 1.0, 0, 7)),
    ]


def load(progress=None) -> float:
    """Make every kernel ready (this module's and seed_kernels'), not counted as planning:
    the ahead-of-time module (built on the first run with a C compiler: planner.compiled), or
    numba's (about 0.4 s on the first compiled call of a process, then 5-30 ms per kernel
    from its cache; compiled on the first run). `progress(message)` hears of a build.
    Returns the seconds spent (0 once loaded)."""
    global _loaded
    if _loaded:
        return 0.0
    from . import compiled, seed_kernels

    took = compiled.load(progress)
    _loaded = seed_kernels._loaded = True
    return took

