"""Compiled kernels of the adaptive seed search (planner/grid.py, AdaptiveGraph): classify
cells against the grown obstacles, join touching cells (a hash table of the cells) into a
graph in CSR form, find the nodes nearest a point, and A* over the graph. Also the least
exact distance from a polyline's points to the boxes and balls (least_signed: the plan's
verification, multi._Clearance).

Obstacles are geometry.PackedObstacles (grown by the vehicle radius, with the flyable box),
whose flyable box's 2 * dim faces count as obstacles too (the half-spaces outside it).
Per obstacle a point gets a signed distance (negative inside) that never exceeds the true
one (exact for boxes, balls and the flyable box; for a polytope the largest face distance,
a lower bound outside it and the exact depth inside).
"""

from __future__ import annotations

import math

import numpy as np

from .compiled import njit
from .kernels import _pop, _push, _room  # the binary heap grid_astar uses

INF = math.inf

SOLID, FREE, MIXED, NARROW = 0, 1, 2, 3


@njit(cache=True, nogil=True, inline="always")
def _signed(p, o, box_lo, box_hi, ball_c, ball_r, cvx_A, cvx_b, cvx_at, fly_lo, fly_hi):
    """Signed distance (a lower bound; exact for boxes, balls and faces) from p to obstacle o
    (boxes, balls, polytopes, then the flyable box's faces: axis k low 2k, high 2k + 1).
    The obstacles come as PackedObstacles' arrays, unpacked once by the caller. Calls that
    dispatch on the kind in a loop run many times slower than one loop per kind
    (_box_signed, least_signed): where most obstacles are boxes, loop over those apart."""
    dim = p.shape[0]
    nb, nc = box_lo.shape[1], ball_r.shape[0]
    if o < nb:
        out2, depth = 0.0, INF
        for k in range(dim):
            a, b = box_lo[k, o] - p[k], p[k] - box_hi[k, o]
            e = max(a, b)
            if e > 0.0:
                out2 += e * e
            depth = min(depth, -e)
        return math.sqrt(out2) if out2 > 0.0 else -depth
    o -= nb
    if o < nc:
        q2 = 0.0
        for k in range(dim):
            q2 += (p[k] - ball_c[o, k]) ** 2
        return math.sqrt(q2) - ball_r[o]
    o -= nc
    npoly = cvx_at.shape[0] - 1
    if o < npoly:
        best = -INF
        for f in range(cvx_at[o], cvx_at[o + 1]):
            s = -cvx_b[f]
            for k in range(dim):
                s += cvx_A[f, k] * p[k]
            best = max(best, s)
        return best
    o -= npoly
    k = o // 2
    return p[k] - fly_lo[k] if o % 2 == 0 else fly_hi[k] - p[k]


@njit(cache=True, nogil=True, inline="always")
def _box_signed(p, o, box_lo, box_hi):
    """Signed distance from p to box o: exact, negative depth inside."""
    out2, depth = 0.0, INF
    for k in range(p.shape[0]):
        e = max(box_lo[k, o] - p[k], p[k] - box_hi[k, o])
        if e > 0.0:
            out2 += e * e
        depth = min(depth, -e)
    return math.sqrt(out2) if out2 > 0.0 else -depth


@njit(cache=True, nogil=True)
def classify(centres, parent, cand_ptr, cand, half, near, gap_w, unresolved, obs):
    """State of each cell (centre, circumradius `half`): FREE if no grown obstacle comes
    within `half` of its centre (the whole cell is free), SOLID if the centre lies deeper than
    `half` inside one, else NARROW if two obstacles a, b lie within `half + near` of the centre
    and the gap between them, gap_w[a, b] (m, m), is one (>= 0: room between them; -1 where
    they touch) narrower than `unresolved` (not yet crossed by free cells of this size),
    else MIXED (near one obstacle, or near obstacles that touch).

    Cell j looks only at the obstacles cand[cand_ptr[parent[j]]:cand_ptr[parent[j] + 1]]
    (its parent's near ones: an obstacle beyond a parent's reach is beyond its children's).
    Returns (state (N,) int8, least signed distance (N,), near_ptr, near): each cell's own
    obstacles within reach, for its children."""
    N, dim = centres.shape
    state = np.empty(N, np.int8)
    dmin = np.empty(N)
    near_ptr = np.zeros(N + 1, np.int64)
    cap = 4 * N + 16
    near_idx = np.empty(cap, np.int64)
    m = gap_w.shape[0]
    dist = np.empty(m)
    idx = np.empty(m, np.int64)
    p = np.empty(dim)
    reach = half + near
    box_lo, box_hi, ball_c, ball_r, cvx_A, cvx_b, cvx_at, fly_lo, fly_hi = obs
    nb = box_lo.shape[1]
    for j in range(N):
        for k in range(dim):
            p[k] = centres[j, k]
        least = INF
        cnt = 0
        e0, e1 = cand_ptr[parent[j]], cand_ptr[parent[j] + 1]
        boxes = e0
        while boxes < e1 and cand[boxes] < nb:  # candidates ascend: the boxes first
            boxes += 1
        for e in range(e0, boxes):  # boxes in a loop of their own: 3 times faster here
            d = _box_signed(p, cand[e], box_lo, box_hi)
            least = min(least, d)
            if d < reach:
                dist[cnt], idx[cnt] = d, cand[e]
                cnt += 1
        for e in range(boxes, e1):
            o = cand[e]
            d = _signed(p, o, box_lo, box_hi, ball_c, ball_r, cvx_A, cvx_b, cvx_at, fly_lo, fly_hi)
            least = min(least, d)
            if d < reach:
                dist[cnt], idx[cnt] = d, o
                cnt += 1
        dmin[j] = least
        if near_ptr[j] + cnt > cap:
            cap = 2 * cap + cnt
            grown = np.empty(cap, np.int64)
            grown[:near_ptr[j]] = near_idx[:near_ptr[j]]
            near_idx = grown
        for c in range(cnt):
            near_idx[near_ptr[j] + c] = idx[c]
        near_ptr[j + 1] = near_ptr[j] + cnt
        if least >= half:
            state[j] = FREE
        elif least <= -half:
            state[j] = SOLID
        else:
            state[j] = MIXED
            for a in range(cnt):
                for b in range(a + 1, cnt):
                    if 0.0 <= gap_w[idx[a], idx[b]] < unresolved:
                        state[j] = NARROW
                        break
                if state[j] == NARROW:
                    break
    return state, dmin, near_ptr, near_idx[:near_ptr[N]]


@njit(cache=True, nogil=True)
def least_signed(pts, obs):
    """The least exact signed distance from the points of a polyline to any box or ball of
    `obs` (polytopes and the flyable box are left out). Consecutive points are close: an
    obstacle's distance drops by at most the step between them, so it is computed again only
    once that bound falls below the least found so far (the result is the same as computing
    every distance). One loop per kind: a loop dispatching on the kind (as _signed) runs 25
    times slower."""
    n, dim = pts.shape
    box_lo, box_hi, ball_c, ball_r = obs.box_lo, obs.box_hi, obs.ball_c, obs.ball_r
    nb, nc = box_lo.shape[1], ball_r.shape[0]
    bound = np.full(nb + nc, -INF)  # a lower bound of each obstacle's distance from p
    best = INF
    p = np.empty(dim)
    for i in range(n):
        step = 0.0
        for k in range(dim):
            if i > 0:
                step += (pts[i, k] - p[k]) ** 2
            p[k] = pts[i, k]
        step = math.sqrt(step) + 1e-9  # rounding
        for o in range(nb):
            bound[o] -= step
            if bound[o] < best:
                bound[o] = _box_signed(p, o, box_lo, box_hi)
                best = min(best, bound[o])
        for o in range(nc):
            bound[nb + o] -= step
            if bound[nb + o] < best:
                q2 = 0.0
                for k in range(dim):
                    q2 += (p[k] - ball_c[o, k]) ** 2
                bound[nb + o] = math.sqrt(q2) - ball_r[o]
                best = min(best, bound[nb + o])
    return best


@njit(cache=True, nogil=True, inline="always")
def _dist(xyz, u, goal):
    q = 0.0
    for k in range(goal.shape[0]):
        q += (xyz[u, k] - goal[k]) ** 2
    return math.sqrt(q)


@njit(cache=True, nogil=True)
def graph_astar(indptr, indices, weights, xyz, src, src_w, dst, dst_w, goal):
    """Shortest path on a graph in CSR form (nodes at xyz, edge lengths `weights`) from a
    virtual start joined to nodes src (at distances src_w) to a virtual goal at `goal`
    joined to nodes dst (distances dst_w). A* with the straight-line distance (admissible,
    consistent). Returns the graph nodes of the path in order (empty if there is none)."""
    N, dim = xyz.shape
    g = np.full(N + 1, INF)
    parent = np.full(N + 1, -1, np.int64)
    done = np.zeros(N + 1, np.bool_)
    to_goal = np.full(N, INF)
    for i in range(dst.shape[0]):
        to_goal[dst[i]] = min(to_goal[dst[i]], dst_w[i])
    keys, vals = np.empty(4096), np.empty(4096, np.int64)
    n = 0

    for i in range(src.shape[0]):
        u = src[i]
        if src_w[i] < g[u]:
            g[u] = src_w[i]
            parent[u] = -2  # joined to the start
            keys, vals = _room(keys, vals, n)
            n = _push(keys, vals, n, g[u] + _dist(xyz, u, goal), u)
    while n > 0:
        cur, n = _pop(keys, vals, n)
        if done[cur]:
            continue
        done[cur] = True
        if cur == N:
            break
        if to_goal[cur] < INF and g[cur] + to_goal[cur] < g[N]:
            g[N], parent[N] = g[cur] + to_goal[cur], cur
            keys, vals = _room(keys, vals, n)
            n = _push(keys, vals, n, g[N], N)
        for e in range(indptr[cur], indptr[cur + 1]):
            nxt = indices[e]
            if done[nxt]:
                continue
            cand = g[cur] + weights[e]
            if cand < g[nxt]:
                g[nxt], parent[nxt] = cand, cur
                keys, vals = _room(keys, vals, n)
                n = _push(keys, vals, n, cand + _dist(xyz, nxt, goal), nxt)
    if not done[N]:
        return np.empty(0, np.int64)
    count, c = 0, parent[N]
    while c >= 0:
        count += 1
        c = parent[c]
    out = np.empty(count, np.int64)
    c = parent[N]
    for i in range(count - 1, -1, -1):
        out[i] = c
        c = parent[c]
    return out


_HASH = np.uint64(0x9E3779B97F4A7C15)  # Fibonacci hashing: the top bits of key * this


@njit(cache=True, nogil=True, inline="always")
def _slot(key, bits):
    return np.int64((np.uint64(key) * _HASH) >> np.uint64(64 - bits))


@njit(cache=True, nogil=True)
def level_index(coords, level, n0):
    """The nodes of a multi-level grid (coords in their level's units) as an open-addressing
    hash table from (level, key) to node: (table (slots, 2): key and node, -1 where empty;
    bits: log2 of the slots; levels)."""
    N = coords.shape[0]
    levels = level.max() + 1 if N else 1
    bits = 4
    while (1 << bits) < 2 * N:
        bits += 1
    table = np.full((1 << bits, 2), -1, np.int64)
    mask = (1 << bits) - 1
    for u in range(N):
        key = _key(coords[u], n0, level[u]) * levels + level[u]
        h = _slot(key, bits)
        while table[h, 1] >= 0:
            h = (h + 1) & mask
        table[h, 0], table[h, 1] = key, u
    return table, bits, levels


@njit(cache=True, nogil=True, inline="always")
def _lookup(table, bits, key):
    """The node stored under `key` in a level_index table, or -1."""
    mask = (1 << bits) - 1
    h = _slot(key, bits)
    while table[h, 1] >= 0:
        if table[h, 0] == key:
            return table[h, 1]
        h = (h + 1) & mask
    return -1


@njit(cache=True, nogil=True)
def link_cells(coords, level, n0, offsets, table, bits, levels, u0, u1):
    """Edges between touching cells of a multi-level grid, for the cells u0 <= u < u1.
    Cell u is the box [coords[u], coords[u] + 1] * s0 / 2**level[u]; (table, bits, levels)
    its level_index; offsets: the 3**dim - 1 neighbour offsets, the second half negating
    the first. Returns (a, b): each pair of touching cells once (a the finer or, at the
    same level, by the offset's half), in order of a."""
    dim = coords.shape[1]
    cap = 16 * (u1 - u0) + 16
    a = np.empty(cap, np.int64)
    b = np.empty(cap, np.int64)
    m = 0
    half = offsets.shape[0] // 2
    cand = np.empty(dim, np.int64)
    for u in range(u0, u1):
        lv = level[u]
        for o in range(offsets.shape[0]):
            # the cells across u's face, edge or corner in direction o, from u's level to
            # coarser ones: nodes are disjoint, so at most one of them is a node; and once u
            # is not on its ancestor's boundary that way, it is not on a coarser one's either
            for coarse in range(lv, -1, -1):
                if coarse == lv and o >= half:
                    continue  # each same-level pair once
                f = 1 << (lv - coarse)
                ok = True
                for k in range(dim):
                    anc = coords[u, k] // f
                    off = offsets[o, k]
                    if off == 1 and coords[u, k] + 1 != (anc + 1) * f:
                        ok = False
                    if off == -1 and coords[u, k] != anc * f:
                        ok = False
                    cand[k] = anc + off
                if not ok:
                    break
                v = _lookup(table, bits, _key(cand, n0, coarse) * levels + coarse)
                if v >= 0:
                    if m == cap:
                        cap *= 2
                        a2, b2 = np.empty(cap, np.int64), np.empty(cap, np.int64)
                        a2[:m], b2[:m] = a[:m], b[:m]
                        a, b = a2, b2
                    a[m], b[m] = u, v
                    m += 1
                    break
    return a[:m], b[:m]


@njit(cache=True, nogil=True)
def to_csr(a, b, xyz):
    """The undirected graph of edges (a, b) over the nodes xyz in CSR form (indptr,
    indices, weights: the straight-line lengths): row u lists the edges where u is a, in
    their order, then those where u is b."""
    N, dim = xyz.shape
    E = a.shape[0]
    indptr = np.zeros(N + 1, np.int64)
    for e in range(E):
        indptr[a[e] + 1] += 1
        indptr[b[e] + 1] += 1
    for u in range(N):
        indptr[u + 1] += indptr[u]
    fill = indptr[:N].copy()
    indices = np.empty(2 * E, np.int64)
    weights = np.empty(2 * E)
    for side in range(2):
        for e in range(E):
            u, v = (a[e], b[e]) if side == 0 else (b[e], a[e])
            q = 0.0
            for k in range(dim):
                q += (xyz[u, k] - xyz[v, k]) ** 2
            indices[fill[u]] = v
            weights[fill[u]] = math.sqrt(q)
            fill[u] += 1
    return indptr, indices, weights


@njit(cache=True, nogil=True)
def touching(cells, others, n, offsets):
    """Which cells (integer coordinates, one level of n cells per axis) have one of
    `others` (same level) among their 3**dim - 1 neighbours."""
    table, bits, _ = level_index(others, np.zeros(others.shape[0], np.int64), n)
    out = np.zeros(cells.shape[0], np.bool_)
    cand = np.empty(cells.shape[1], np.int64)
    for i in range(cells.shape[0]):
        for o in range(offsets.shape[0]):
            for k in range(cells.shape[1]):
                cand[k] = cells[i, k] + offsets[o, k]
            if _lookup(table, bits, _key(cand, n, 0)) >= 0:
                out[i] = True
                break
    return out


@njit(cache=True, nogil=True)
def nearest(p, k, xyz, lo, h0, n0, bucket_ptr, bucket):
    """The k nearest nodes to p (all if fewer), in order of distance (ties by index), with
    their distances. Nodes are bucketed by the level-0 cell they lie in (bucket_ptr, bucket:
    CSR over the cells in C order of the n0 grid, cells of size h0 from lo); the search
    grows a block of cells around p's until its k-th nearest lies within the block."""
    dim = p.shape[0]
    N = xyz.shape[0]
    k = min(k, N)
    c = np.empty(dim, np.int64)
    span = 0
    for a in range(dim):
        c[a] = min(max(int(math.floor((p[a] - lo[a]) / h0)), 0), n0[a] - 1)
        span = max(span, c[a] + 1, n0[a] - c[a])
    cand = np.empty(N, np.int64)
    d = np.empty(N)
    idx = np.empty(dim, np.int64)
    for r in range(1, span + 1):
        m = 0
        lo_c = np.empty(dim, np.int64)
        hi_c = np.empty(dim, np.int64)
        for a in range(dim):
            lo_c[a], hi_c[a] = max(c[a] - r, 0), min(c[a] + r, n0[a] - 1)
            idx[a] = lo_c[a]
        while True:
            cell = 0
            for a in range(dim):
                cell = cell * n0[a] + idx[a]
            for e in range(bucket_ptr[cell], bucket_ptr[cell + 1]):
                u = bucket[e]
                q = 0.0
                for a in range(dim):
                    q += (xyz[u, a] - p[a]) ** 2
                cand[m], d[m] = u, math.sqrt(q)
                m += 1
            a = dim - 1
            while a >= 0 and idx[a] == hi_c[a]:
                idx[a] = lo_c[a]
                a -= 1
            if a < 0:
                break
            idx[a] += 1
        if m < k and r < span:
            continue
        # the block holds every node within r * h0 of p (p lies in its centre cell, clamped
        # cells only widen it): enough if the k-th nearest found is that near
        order = np.argsort(d[:m], kind="mergesort")
        take = min(k, m)
        if r == span or d[order[take - 1]] <= r * h0:
            return cand[:m][order[:take]], d[:m][order[:take]]
    return np.empty(0, np.int64), np.empty(0)


@njit(cache=True, nogil=True, inline="always")
def _key(c, n0, lv):
    """Key of a cell of level lv (coordinates shifted by one: neighbours of edge cells too)."""
    key = 0
    for k in range(c.shape[0]):
        key = key * ((n0[k] << lv) + 2) + (c[k] + 1)
    return key


_loaded = False


def loaded() -> bool:
    return _loaded


def warm_calls() -> list[tuple[str, tuple]]:
    """(kernel, arguments) on tiny inputs, in the types the planner calls each kernel with
    (kernels.warm_calls)."""
    from geometry import Box, pack

    d = 3
    obs = pack([Box(lo=np.ones(d), hi=np.full(d, 2.0))], d, 0.0, (np.full(d, -1.0), np.full(d, 3.0)))
    one = np.zeros(1, np.int64)
    offs = np.array([[1, 0, 0], [-1, 0, 0]], np.int64)
    coords, level, n0 = np.zeros((2, d), np.int64), np.array([0, 1], np.int64), np.ones(d, np.int64)
    index = level_index(coords, level, n0)  # link_cells takes its results, to_csr link_cells'
    a, b = link_cells(coords, level, n0, offs, *index, 0, 2)
    return [
        ("classify", (np.zeros((2, d)), np.zeros(2, np.int64), np.array([0, 7], np.int64),
                      np.arange(7, dtype=np.int64), 0.5, 0.5, np.zeros((7, 7)), 1.0, obs)),
        ("graph_astar", (np.array([0, 1, 2], np.int64), np.array([1, 0], np.int64), np.ones(2),
                         np.zeros((2, d)), one, np.ones(1), one + 1, np.ones(1), np.zeros(d))),
        ("level_index", (coords, level, n0)),
        ("link_cells", (coords, level, n0, offs, *index, 0, 2)),
        ("to_csr", (a, b, np.zeros((2, d)))),
        ("touching", (coords, coords, n0, offs)),
        ("least_signed", (np.zeros((2, d)), obs)),
        ("nearest", (np.zeros(d), 1, np.zeros((2, d)), np.zeros(d), 1.0, n0, np.array([0, 2], np.int64),
                     np.arange(2, dtype=np.int64))),
    ]


def load() -> float:
    """kernels.load() (which makes these kernels ready too). Returns the seconds spent."""
    from . import kernels

    return kernels.load()
