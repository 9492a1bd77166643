"""Compiled kernels of the adaptive seed search (planner/grid.py, AdaptiveGraph): classify
cells against the grown obstacles, and A* over a graph in CSR form.

Obstacles are geometry.PackedObstacles (grown by the vehicle radius, with the flyable box),
whose flyable box's 2 * dim faces count as obstacles too (the half-spaces outside it).
Per obstacle a point gets a signed distance (negative inside) that never exceeds the true
one (exact for boxes, balls and the flyable box; for a polytope the largest face distance,
a lower bound outside it and the exact depth inside).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .kernels import _pop, _push, _room  # the binary heap grid_astar uses

INF = math.inf

SOLID, FREE, MIXED, NARROW = 0, 1, 2, 3


@njit(cache=True, nogil=True, inline="always")
def _signed(p, o, obs):
    """Signed distance (a lower bound; exact for boxes, balls and faces) from p to obstacle o
    (boxes, balls, polytopes, then the flyable box's faces: axis k low 2k, high 2k + 1)."""
    box_lo, box_hi, ball_c, ball_r, cvx_A, cvx_b, cvx_at, fly_lo, fly_hi = obs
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
    for j in range(N):
        for k in range(dim):
            p[k] = centres[j, k]
        least = INF
        cnt = 0
        for e in range(cand_ptr[parent[j]], cand_ptr[parent[j] + 1]):
            o = cand[e]
            d = _signed(p, o, obs)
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


@njit(cache=True, nogil=True, inline="always")
def _find(keys, lo, hi, key):
    """Index of `key` in the sorted keys[lo:hi], or -1."""
    while lo < hi:
        mid = (lo + hi) >> 1
        if keys[mid] < key:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True, nogil=True)
def link_cells(coords, level, n0, offsets):
    """Edges between touching cells of a multi-level grid. Cell u is the box
    [coords[u], coords[u] + 1] * s0 / 2**level[u] (coords in its level's units, nodes sorted
    by level); offsets: the 3**dim - 1 neighbour offsets, the second half negating the first.
    Returns (a, b, cross): pairs of touching cells, each once, and whether the two differ in
    level."""
    N, dim = coords.shape
    levels = level[N - 1] + 1 if N else 0
    start = np.zeros(levels + 1, np.int64)
    for u in range(N):
        start[level[u] + 1] += 1
    for lv in range(levels):
        start[lv + 1] += start[lv]
    keys = np.empty(N, np.int64)
    order = np.empty(N, np.int64)
    for u in range(N):
        keys[u] = _key(coords[u], n0, level[u])
    for lv in range(levels):
        idx = np.argsort(keys[start[lv]:start[lv + 1]]) + start[lv]
        order[start[lv]:start[lv + 1]] = idx
    skeys = keys[order]
    cap = 16 * N + 16
    a = np.empty(cap, np.int64)
    b = np.empty(cap, np.int64)
    cross = np.empty(cap, np.bool_)
    m = 0
    half = offsets.shape[0] // 2
    cand = np.empty(dim, np.int64)
    for u in range(N):
        lv = level[u]
        for o in range(offsets.shape[0]):
            for coarse in range(lv + 1):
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
                    continue
                key = _key(cand, n0, coarse)
                j = _find(skeys, start[coarse], start[coarse + 1], key)
                if j < start[coarse + 1] and skeys[j] == key:
                    if m == cap:
                        cap *= 2
                        a2, b2, c2 = np.empty(cap, np.int64), np.empty(cap, np.int64), np.empty(cap, np.bool_)
                        a2[:m], b2[:m], c2[:m] = a[:m], b[:m], cross[:m]
                        a, b, cross = a2, b2, c2
                    a[m], b[m], cross[m] = u, order[j], coarse != lv
                    m += 1
    return a[:m], b[:m], cross[:m]


@njit(cache=True, nogil=True, inline="always")
def _key(c, n0, lv):
    """Key of a cell of level lv (coordinates shifted by one: neighbours of edge cells too)."""
    key = 0
    for k in range(c.shape[0]):
        key = key * ((n0[k] << lv) + 2) + (c[k] + 1)
    return key


def load() -> None:
    """Call each kernel once on tiny inputs (loads them from numba's cache)."""
    from geometry import Box, pack

    d = 3
    obs = pack([Box(lo=np.ones(d), hi=np.full(d, 2.0))], d, 0.0, (np.full(d, -1.0), np.full(d, 3.0)))
    classify(np.zeros((2, d)), np.zeros(2, np.int64), np.array([0, 7], np.int64),
             np.arange(7, dtype=np.int64), 0.5, 0.5, np.zeros((7, 7)), 1.0, obs)
    one = np.zeros(1, np.int64)
    graph_astar(np.array([0, 1, 2], np.int64), np.array([1, 0], np.int64), np.ones(2),
                np.zeros((2, d)), one, np.ones(1), one + 1, np.ones(1), np.zeros(d))
    offs = np.array([[1, 0, 0], [-1, 0, 0]], np.int64)
    link_cells(np.zeros((2, d), np.int64), np.array([0, 1], np.int64), np.ones(d, np.int64), offs)
