"""Deterministic any-angle paths: the seed of the hybrid planner (on an adaptive grid) and
the reference shortest path of the benchmarks (on a uniform voxel grid).

1. Search a graph of free cells:
   - AdaptiveGraph (the seed): a coarse grid of about SEED_CELLS cells whose cells that lie
     in a gap (near two grown obstacles that do not touch, the gap not yet crossed by whole
     free cells of that size) are split in halves, again and again, down to cells of
     SEED_CLEARANCE / 2 / sqrt(dim), within SEED_BUDGET cells. A
     cell is a node only if it lies wholly outside every grown obstacle; neighbouring cells
     of any sizes are joined. So every passage whose free width beyond 2 * radius exceeds
     SEED_CLEARANCE is in the graph whatever the map's size (README, "How planning works").
     A* with the straight-line distance (compiled: seed_kernels.graph_astar).
   - VoxelGraph (the references): cell centres at least the vehicle radius plus half a cell
     from every obstacle, 26-connected (8 in 2D), A* with the octile distance
     (kernels.grid_astar).
2. Pull the voxel path taut: from each vertex jump to the farthest visible later vertex.
3. Tighten: move each bend toward the straight line between its neighbours while both new
   legs stay collision-free (exact segment tests, compiled), until nothing moves. The
   result is a locally shortest path in the grid path's homotopy class.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from functools import lru_cache

import numpy as np

from geometry import Convex, PackedObstacles, pack
from missions import World

from . import kernels, seed_kernels
from .problem import ObstacleArrays, flyable_box

SEED_CLEARANCE = 0.05  # [map units] every passage wider than 2 * radius + this is found
NUDGE = (1e-3, 3e-3, 1e-2)  # [map units] how far a start or goal on a grown obstacle's boundary
# is moved off it to join the seed graph
NEAR = 1.25  # [cells] a cell is in a gap if both obstacles come this close to it ...
SEED_BUDGET = 1_000_000  # cells classified at most (all levels; a 25-unit tunnel in a 100-unit map needs 1M)
RESOLVED = 1.3 + np.sqrt([0, 1, 2, 3])  # ... and the gap is narrower than this many cells


class VoxelGraph:
    """Free cells of a world at cell size h (26-connected, 8 in 2D), built once per world."""

    def __init__(self, world: World, radius: float, h: float):
        self.world, self.h = world, h
        lo = world.lo + radius
        hi = world.hi - radius
        self.shape = tuple(int(max(1, np.floor((hi[i] - lo[i]) / h))) + 1 for i in range(world.dim))
        axes = [lo[i] + h * np.arange(n) for i, n in enumerate(self.shape)]
        self.centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, world.dim)
        # the same grown obstacles as the optimizer's segment test, plus half a cell so that
        # straight moves between neighbouring free cells stay clear too
        self.free = ~ObstacleArrays(world, radius).contains(self.centres, grow=0.5 * h)
        self._free_idx = np.flatnonzero(self.free)

    def nearest_visible(self, p: np.ndarray, obstacles: ObstacleArrays, k: int = 64) -> int:
        d = np.linalg.norm(self.centres[self._free_idx] - p, axis=1)
        near = np.argpartition(d, k)[:k] if len(d) > k else np.arange(len(d))
        cand = self._free_idx[near[np.argsort(d[near], kind="stable")]]
        hit = obstacles.first_hit(np.broadcast_to(p, (len(cand), p.size)), self.centres[cand])
        vis = cand[~np.isfinite(hit)]
        return int(vis[0] if len(vis) else cand[0])

    def path(self, start, goal, obstacles: ObstacleArrays) -> np.ndarray | None:
        """Voxel path start -> goal as points (incl. start and goal), or None if cut off."""
        start, goal = np.asarray(start, float), np.asarray(goal, float)
        s = self.nearest_visible(start, obstacles)
        g = self.nearest_visible(goal, obstacles)
        cells = kernels.grid_astar(self.free, np.array(self.shape, np.int64), self.h, s, g)
        if len(cells) == 0:
            return None
        return np.vstack([start, self.centres[cells], goal])


SEED_CELLS = {2: 40_000, 3: 15_000}  # the seed's grid (map 2, 3D: ~6 ms per search)


def cell_size(world: World, max_cells: int | None = None) -> float:
    """Cell size that keeps the grid near `max_cells` cells (default: SEED_CELLS)."""
    max_cells = SEED_CELLS[world.dim] if max_cells is None else max_cells
    vol = float(np.prod(world.hi - world.lo))
    return (vol / max_cells) ** (1.0 / world.dim)


@lru_cache(maxsize=16)
def voxel_graph(world: World, radius: float, h: float | None = None) -> VoxelGraph:
    """The voxel graph of a world (worlds hash by identity), built once and reused."""
    return VoxelGraph(world, radius, cell_size(world) if h is None else h)


class AdaptiveGraph:
    """Free cells of a world at several sizes, refined where the cell lies in a gap between
    two obstacles (or near a start or goal), built once per world.

    Levels l = 0, 1, ...: cells of size s0 / 2**l tiling the flyable box from its lower
    corner. Each cell of a level is classified (seed_kernels.classify): FREE cells (no
    grown obstacle within the cell's circumradius of its centre) are nodes; SOLID cells are
    dropped; a cell near obstacles is split into 2**dim cells of the next level if it lies in
    a gap, touches a split gap cell, or lies within 1.5 cells of a start or goal that is
    closer to an obstacle than the cell's diagonal, else dropped. Edges join touching
    nodes, with no test: the segment between the centres of two touching cells stays
    inside them."""

    def __init__(self, world: World, radius: float, h0: float | None = None,
                 clearance: float = SEED_CLEARANCE, max_cells: int | None = None):
        self.world, self.radius, self.clearance = world, radius, clearance
        max_cells = SEED_BUDGET if max_cells is None else max_cells
        dim = world.dim
        self.lo, hi = flyable_box(world, radius)
        self.h0 = cell_size(world) if h0 is None else h0
        self.n0 = n0 = np.maximum(1, np.ceil((hi - self.lo) / self.h0 - 1e-9)).astype(np.int64)
        # a point of clearance c (beyond the radius) lies in a cell whose centre has
        # clearance c - half; that cell is FREE once half <= c - half, i.e. s sqrt(dim) <= c
        s_min = 0.5 * clearance / np.sqrt(dim)
        self.levels = max(0, int(np.ceil(np.log2(self.h0 / s_min))))
        obs = pack(world.obstacles, dim, radius, (np.asarray(self.lo, float), np.asarray(hi, float)))
        inner = [o.vertices.mean(axis=0) for o in world.obstacles if isinstance(o, Convex)]
        gap_w = _gaps(obs, inner, self.lo, hi, clearance)
        ends = np.array([p for v in world.vehicles for p in (v.start, v.goal)], float).reshape(-1, dim)
        # an end sees a free cell of size s near it once s sqrt(dim) is below its clearance
        m = len(gap_w)
        every = (np.zeros(len(ends), np.int64), np.array([0, m], np.int64), np.arange(m, dtype=np.int64))
        end_clear = seed_kernels.classify(np.ascontiguousarray(ends), *every, 0.0, 0.0, gap_w, 0.0, obs)[1]
        children = np.array(np.meshgrid(*[[0, 1]] * dim, indexing="ij")).reshape(dim, -1).T
        coords = np.array(np.meshgrid(*[np.arange(n) for n in n0], indexing="ij")).reshape(dim, -1).T
        self.cells: list[np.ndarray] = []  # per level: integer coordinates of the nodes
        self.refined = 0  # cells split, all levels
        self.stats = []  # per level: cells, gap cells, mixed cells, split cells
        parent = np.zeros(len(coords), np.int64)
        cand_ptr, cand = np.array([0, m], np.int64), np.arange(m, dtype=np.int64)
        total = 0
        self.complete_to = clearance  # the passage width beyond 2 * radius always found
        for level in range(self.levels + 1):
            s = self.h0 / 2**level
            centres = self.lo + (coords + 0.5) * s
            state, near_ptr, near = _classify(centres, parent, cand_ptr, cand, 0.5 * s * np.sqrt(dim),
                                              NEAR * s, gap_w, RESOLVED[dim] * s, obs)
            self.cells.append(coords[state == seed_kernels.FREE])
            total += len(coords)
            if level == self.levels:
                break
            gap = state == seed_kernels.NARROW
            split = gap.copy()
            mixed = state == seed_kernels.MIXED
            if mixed.any() and gap.any():
                split[mixed] = seed_kernels.touching(coords[mixed], coords[gap], n0 * 2**level, _offsets(dim))
            close = ends[end_clear < s * np.sqrt(dim)]  # too close to an obstacle for this s
            if mixed.any() and len(close):
                # the cells whose centre lies within 1.5 s of such an end (max norm)
                base = np.floor((close - self.lo) / s).astype(np.int64)
                block = np.array(np.meshgrid(*[np.arange(-3, 4)] * dim, indexing="ij")).reshape(dim, -1).T
                cand = (base[:, None, :] + block[None]).reshape(-1, dim)
                cand = cand[(np.abs(self.lo + (cand + 0.5) * s - np.repeat(close, len(block), axis=0))
                             .max(axis=1) <= 1.5 * s)]
                near_end = seed_kernels.touching(coords[mixed], cand, n0 * 2**level,
                                                 np.zeros((1, dim), np.int64))
                split[np.flatnonzero(mixed)[near_end]] = True
            self.stats.append((len(state), int(gap.sum()), int(mixed.sum()), int(split.sum())))
            if total + len(children) * split.sum() > max_cells:
                # out of budget: passages this level's free cells cross are still all found
                self.complete_to = max(clearance, 2 * s * np.sqrt(dim))
                break
            self.refined += int(split.sum())
            which = np.flatnonzero(split)
            parent = np.repeat(np.arange(len(which)), len(children))
            cand_ptr, cand = _take(near_ptr, near, which)
            coords = (coords[split][:, None, :] * 2 + children[None]).reshape(-1, dim)
            if len(coords) == 0:
                break
        self._build_edges()

    def _build_edges(self) -> None:
        dim = self.world.dim
        self.xyz = np.vstack([self.lo + (c + 0.5) * (self.h0 / 2**lvl)
                              for lvl, c in enumerate(self.cells)]).reshape(-1, dim)
        coords = np.vstack(self.cells).reshape(-1, dim).astype(np.int64)
        level = np.repeat(np.arange(len(self.cells)), [len(c) for c in self.cells]).astype(np.int64)
        # the segment between the centres of two touching cells stays inside the two (checked
        # for every placement of a cell of half, quarter ... the size): free cells need no test
        index = seed_kernels.level_index(coords, level, self.n0)
        offs = _offsets(dim)
        parts = _in_parallel(
            lambda u0, u1: seed_kernels.link_cells(coords, level, self.n0, offs, *index, u0, u1),
            len(coords))
        a, b = (np.concatenate(x) for x in zip(*parts))
        self.indptr, self.indices, self.weights = seed_kernels.to_csr(a, b, self.xyz)
        # nearest nodes of a start or goal (_joins): the nodes by the level-0 cell they lie in
        cell0 = np.zeros(len(coords), np.int64)
        for k in range(dim):
            cell0 = cell0 * self.n0[k] + (coords[:, k] >> level)
        self._bucket = np.argsort(cell0, kind="stable")
        counts = np.bincount(cell0, minlength=int(np.prod(self.n0)))
        self._bucket_ptr = np.r_[0, np.cumsum(counts)].astype(np.int64)
        self.edges = len(a)

    @property
    def nodes(self) -> int:
        return len(self.xyz)

    def _joins(self, p: np.ndarray, obstacles: ObstacleArrays) -> tuple[np.ndarray, np.ndarray]:
        """Nodes the point p sees among its nearest ones, with their distances."""
        n = len(self.xyz)
        for k in (64, 1024):
            near, d = seed_kernels.nearest(p, k, self.xyz, self.lo, self.h0, self.n0, self._bucket_ptr,
                                           self._bucket)
            hit = obstacles.first_hit(np.broadcast_to(p, (len(near), p.size)), self.xyz[near])
            vis = ~np.isfinite(hit)
            if vis.any() or len(near) == n:
                return near[vis], d[vis]
        return np.zeros(0, np.int64), np.zeros(0)

    def path(self, start, goal, obstacles: ObstacleArrays) -> np.ndarray | None:
        """Graph path start -> goal as points (incl. start and goal), or None if cut off."""
        start, goal = np.asarray(start, float), np.asarray(goal, float)
        if self.nodes == 0:
            return None
        if not np.isfinite(obstacles.first_hit(start[None], goal[None])[0]):
            return np.vstack([start, goal])
        s, src, src_w = self._joins_near(start, obstacles)
        g, dst, dst_w = self._joins_near(goal, obstacles)
        if len(src) == 0 or len(dst) == 0:
            return None
        nodes = seed_kernels.graph_astar(self.indptr, self.indices, self.weights, self.xyz,
                                         src, src_w, dst, dst_w, g)
        if len(nodes) == 0:
            return None
        return np.vstack([start, *([s] if s is not start else []), self.xyz[nodes],
                          *([g] if g is not goal else []), goal])

    def _joins_near(self, p: np.ndarray, obstacles: ObstacleArrays):
        """(q, nodes, distances): _joins of q = p, or, when p sees no node because it lies on
        a grown obstacle's boundary (a vehicle held where its route passes an obstacle at the
        radius exactly: every segment from it starts with a hit), of the first point within
        NUDGE of it that sees one (the distances include the nudge)."""
        near, d = self._joins(p, obstacles)
        if len(near):
            return p, near, d
        for eps in NUDGE:
            for q in p + eps * directions(len(p)):
                near, d = self._joins(q, obstacles)
                if len(near):
                    return q, near, d + eps
        return p, near, d


def directions(dim: int) -> np.ndarray:
    """The 3**dim - 1 unit vectors towards a cube's faces, edges and corners (8 in 2D)."""
    dirs = np.array(np.meshgrid(*[[-1.0, 0.0, 1.0]] * dim, indexing="ij")).reshape(dim, -1).T
    dirs = dirs[np.any(dirs != 0, axis=1)]
    return dirs / np.linalg.norm(dirs, axis=1)[:, None]


def _gaps(obs: PackedObstacles, inner: list, fly_lo: np.ndarray, fly_hi: np.ndarray,
          margin: float) -> np.ndarray:
    """(m, m) widths of the gaps between grown obstacles (boxes, balls, polytopes, then the
    flyable box's faces: axis k low 2k, high 2k + 1), -1 where they touch or the gap is at
    most `margin` (no passage to find there). Exact for boxes, balls and faces; a pair with
    a polytope gets the distance of their bounding boxes (a lower bound) unless a vertex of
    one lies in the other (touching)."""
    dim = len(fly_lo)
    polys = obs.polytopes()
    box_lo, box_hi = obs.box_lo.T, obs.box_hi.T
    nb, nc, npoly = len(box_lo), len(obs.ball_r), len(polys)
    verts = []
    for (A, b), p in zip(polys, inner):  # the grown polytopes' vertices (face offsets)
        from scipy.spatial import HalfspaceIntersection

        verts.append(HalfspaceIntersection(np.c_[A, -b], p).intersections)
    lo = np.vstack([box_lo, obs.ball_c - obs.ball_r[:, None],
                    *[v.min(axis=0)[None] for v in verts]]).reshape(-1, dim)
    hi = np.vstack([box_hi, obs.ball_c + obs.ball_r[:, None],
                    *[v.max(axis=0)[None] for v in verts]]).reshape(-1, dim)
    n = nb + nc + npoly
    corners = np.stack(np.meshgrid(*[[0, 1]] * dim, indexing="ij"), -1).reshape(-1, dim)
    corners = np.where(corners[None], box_hi[:, None], box_lo[:, None])  # (nb, 2**dim, dim)
    apart = np.maximum(0, np.maximum(lo[:, None] - hi[None], lo[None] - hi[:, None]))
    w = np.linalg.norm(apart, axis=-1)  # bounding boxes: exact for two boxes
    if nc:
        c, r = obs.ball_c, obs.ball_r
        bb = np.linalg.norm(c[:, None] - c[None], axis=-1) - r[:, None] - r[None]
        w[nb:nb + nc, nb:nb + nc] = np.maximum(bb, 0)
        if nb:
            q = np.clip(c[None], box_lo[:, None], box_hi[:, None])  # (nb, nc, dim)
            xb = np.maximum(np.linalg.norm(q - c[None], axis=-1) - r[None], 0)
            w[:nb, nb:nb + nc], w[nb:nb + nc, :nb] = xb, xb.T
    for p, V in enumerate(verts):  # a vertex inside another obstacle: they touch
        i = nb + nc + p
        inside = np.zeros(n, bool)
        if nb:
            within = (V[:, None] >= box_lo - 1e-9) & (V[:, None] <= box_hi + 1e-9)
            inside[:nb] = np.any(np.all(within, axis=-1), axis=0)
        if nc:
            d = np.linalg.norm(V[:, None] - obs.ball_c, axis=-1)
            inside[nb:nb + nc] = np.any(d <= obs.ball_r + 1e-9, axis=0)
        for q, (A, b) in enumerate(polys):
            if q != p:
                inside[nb + nc + q] |= np.any(np.all(V @ A.T <= b + 1e-9, axis=1))
                inside[nb + nc + q] |= np.any(np.all(verts[q] @ polys[p][0].T <= polys[p][1] + 1e-9, axis=1))
        if nb:  # a box's corner inside the polytope
            A, b = polys[p]
            inside[:nb] |= np.any(np.all(corners @ A.T <= b + 1e-9, axis=-1), axis=1)
        w[i, inside] = w[inside, i] = 0.0
    out = np.full((n + 2 * dim, n + 2 * dim), -1.0)
    out[:n, :n] = w
    for k in range(dim):
        for side in range(2):
            f = n + 2 * k + side
            d = lo[:, k] - fly_lo[k] if side == 0 else fly_hi[k] - hi[:, k]
            out[f, :n] = out[:n, f] = np.maximum(d, 0)
            out[f, n + 2 * k + 1 - side] = fly_hi[k] - fly_lo[k]
    out[out <= margin] = -1.0
    np.fill_diagonal(out, -1.0)
    return np.ascontiguousarray(out)


def _in_parallel(fn, n: int, least: int = 20_000) -> list:
    """fn(u0, u1) over [0, n) in one chunk per core (compiled kernels that release the GIL),
    the results in order; one chunk below `least` items."""
    parts = min(os.cpu_count() or 1, max(1, n // least))
    cuts = [n * i // parts for i in range(parts + 1)]
    if parts == 1:
        return [fn(0, n)]
    with ThreadPoolExecutor(max_workers=parts) as pool:
        return list(pool.map(fn, cuts[:-1], cuts[1:]))


def _classify(centres, parent, cand_ptr, cand, half, near, gap_w, unresolved, obs):
    """seed_kernels.classify in one chunk of cells per core: (state, near_ptr, near)."""
    centres = np.ascontiguousarray(centres)

    def run(u0, u1):
        return seed_kernels.classify(centres[u0:u1], parent[u0:u1], cand_ptr, cand, half, near, gap_w,
                                     unresolved, obs)

    parts = _in_parallel(run, len(centres))
    if len(parts) == 1:
        state, _, near_ptr, near_idx = parts[0]
        return state, near_ptr, near_idx
    shift = np.cumsum([0] + [len(p[3]) for p in parts[:-1]])
    near_ptr = np.concatenate([[0]] + [p[2][1:] + s for p, s in zip(parts, shift)]).astype(np.int64)
    return np.concatenate([p[0] for p in parts]), near_ptr, np.concatenate([p[3] for p in parts])


def _take(ptr: np.ndarray, idx: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The CSR rows `rows` of (ptr, idx), as a CSR of their own."""
    lens = ptr[rows + 1] - ptr[rows]
    new_ptr = np.r_[0, np.cumsum(lens)].astype(np.int64)
    at = np.repeat(ptr[rows] - new_ptr[:-1], lens) + np.arange(new_ptr[-1])
    return new_ptr, np.ascontiguousarray(idx[at])


def _offsets(dim: int) -> np.ndarray:
    """The 3**dim - 1 neighbour offsets, ordered so that the second half negates the first."""
    offs = np.array(np.meshgrid(*[[-1, 0, 1]] * dim, indexing="ij")).reshape(dim, -1).T
    offs = offs[np.any(offs != 0, axis=1)]
    half = len(offs) // 2
    return np.vstack([offs[half:], offs[:half][::-1]])


@lru_cache(maxsize=16)
def adaptive_graph(world: World, radius: float) -> AdaptiveGraph:
    """The seed search's graph of a world (worlds hash by identity), built once and reused."""
    return AdaptiveGraph(world, radius)


def visible(obstacles: ObstacleArrays, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return ~np.isfinite(obstacles.first_hit(a, b))


def taut(path: np.ndarray, obstacles: ObstacleArrays) -> np.ndarray:
    """Greedy shortcut: from each kept vertex, jump to the farthest visible later vertex."""
    out = [path[0]]
    i = 0
    n = len(path)
    while i < n - 1:
        later = path[i + 1 :]
        ok = visible(obstacles, np.broadcast_to(path[i], later.shape), later)
        j = i + 1 + (int(np.flatnonzero(ok)[-1]) if ok.any() else 0)
        out.append(path[j])
        i = j
    return np.array(out)


def tighten(path: np.ndarray, obstacles: ObstacleArrays, rounds: int = 200, drop: bool = True) -> np.ndarray:
    """Move bends toward the chord of their neighbours while both legs stay free; drop bends
    whose neighbours see each other. Deterministic; stops when nothing improves."""
    return kernels.tighten_path(np.array(path, float), rounds, drop, obstacles.kernel)


def shorten(path: np.ndarray, obstacles: ObstacleArrays, rounds: int = 6, rel: float = 1e-4) -> np.ndarray:
    """Tighten, then split every leg at its middle and tighten again, until the length gains
    less than `rel`: the split points let a bend that wraps two obstacle edges become two
    bends (tightening alone only moves the bends it has)."""
    path = tighten(path, obstacles)
    for _ in range(rounds):
        mid = (path[:-1] + path[1:]) / 2
        split = kernels.tighten_path(np.insert(path, np.arange(1, len(path)), mid, axis=0), 200,
                                     False, obstacles.kernel)
        cand = tighten(split, obstacles)
        gain = length(path) - length(cand)
        if gain <= 0:
            break
        path = cand
        if gain < rel * length(path):
            break
    return path


def polish(path: np.ndarray, obstacles: ObstacleArrays, step: float, min_step: float = 1e-4,
           rng_seed: int = 0, drop: bool = True, max_tries: int = 25) -> np.ndarray:
    """Pattern search on the bends: try moving each bend along the axes (box edges are axis-
    aligned) and a few fixed random directions; keep the move that shortens its two legs
    most while both stay free; halve the step when nothing improves. Deterministic."""
    dim = np.shape(path)[1]
    rand = np.random.default_rng(rng_seed).normal(size=(8, dim))
    dirs = np.vstack([np.eye(dim), -np.eye(dim), rand / np.linalg.norm(rand, axis=1)[:, None]])
    return kernels.polish_path(np.array(path, float), float(step), float(min_step), int(max_tries),
                               dirs, drop, obstacles.kernel)


def length(path: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def resample(path: np.ndarray, k: int) -> np.ndarray:
    """K interior waypoints on the path: its bends first, the rest evenly by arc length
    (points on straight legs, which do not change the geometry)."""
    bends = path[1:-1]
    if len(bends) >= k:
        return bends[:k] if len(bends) == k else bends
    extra = k - len(bends)
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    # give each leg extra points in proportion to its length
    share = np.floor(extra * seg / max(seg.sum(), 1e-12)).astype(int)
    while share.sum() < extra:
        share[np.argmax(seg / (share + 1))] += 1
    pts = []
    for i in range(len(seg)):
        s = np.linspace(0, 1, share[i] + 2)[1:-1, None]
        pts.extend(path[i] + s * (path[i + 1] - path[i]))
        if i < len(seg) - 1:
            pts.append(path[i + 1])
    return np.array(pts)


def shortest_path(
    world: World, start, goal, radius: float, h: float | None = None, refine: bool = False
) -> np.ndarray | None:
    """Graph search (the adaptive graph, or with `h` a voxel grid of cells of size h), then
    taut, then tighten (and `refine`: pattern-search polish): a near-shortest collision-free
    polyline."""
    obstacles = ObstacleArrays(world, radius)
    g = adaptive_graph(world, radius) if h is None else voxel_graph(world, radius, h)
    raw = g.path(start, goal, obstacles)
    if raw is None:
        return None
    path = taut(raw, obstacles)
    path = tighten(path, obstacles) if h is not None else shorten(path, obstacles)
    if not refine:
        return path
    step = g.h if h is not None else g.h0 / 4
    path = polish(path, obstacles, step=step / 2)
    if any(o.kind == "ball" for o in world.obstacles):
        for _ in range(3):  # arcs around round obstacles: subdivide, polish keeping vertices
            mid = (path[:-1] + path[1:]) / 2
            path = np.insert(path, np.arange(1, len(path)), mid, axis=0)
            path = polish(path, obstacles, step=step / 4, drop=False)
    return path
