"""Deterministic reference shortest paths, one per vehicle: route quality is reported as
length / reference (the paper's costs use unstated weights, so lengths are compared with a
shortest-path reference instead).

- 2D worlds whose obstacles are all circles (the paper's Table 4): the exact optimum by a
  tangent visibility graph (start/goal tangents, bitangents between circles, arcs along the
  circles; scipy.sparse.csgraph.dijkstra). A shortest path among discs is made of such
  tangent segments and arcs (Chen & Wang, "Computing shortest paths among curved obstacles
  in the plane", ACM Trans. Algorithms 11(4), 2015; LaValle, "Planning Algorithms", 2006,
  Sec. 6.2.4 for polygons).
- Otherwise: the voxel grid path of grid.shortest_path (A*, taut, tighten, polish)
  and, where there are boxes, a visibility graph over points along the grown boxes' edges
  (3D shortest paths among polyhedra bend on edges: Sharir & Schorr, SIAM J. Comput. 15(1),
  1986) polished the same way; the shorter of the two, so never longer than the grid one.

Obstacles are grown by the vehicle radius exactly as ObstacleArrays grows them, and every
returned path is collision-free under ObstacleArrays(world, world.radius).first_hit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from missions import Ball, World
from planner import grid
from planner.problem import ObstacleArrays, flyable_box

ARC_STEP = 1e-3  # [rad] angular spacing of the arc samples in a returned 2D path
GRID_CELLS = 150_000  # voxel budget of the grid reference
EDGE_POINTS = 1000  # about this many sample points along the grown boxes' edges
EDGE_EPS = 1e-6  # [map units] edge samples sit this far outside the grown boxes
_PAIR_CHUNK = 500_000  # segment-obstacle pairs per vectorised visibility call


@dataclass(frozen=True, kw_only=True, eq=False)
class Reference:
    """One vehicle's reference: a collision-free polyline and its length (for circle
    worlds the exact optimum with true arcs; the polyline is within ~1e-6 of it)."""

    path: np.ndarray
    length: float
    bends: int  # interior points a collision-free polyline along this route needs
    corners: np.ndarray | None = None  # that polyline, start to goal (None for circle worlds)

    def __post_init__(self):
        self.path.setflags(write=False)  # shared through the cache
        if self.corners is not None:
            self.corners.setflags(write=False)


_CACHE: dict[tuple[str, int, float], Reference] = {}


def reference(world: World, index: int) -> Reference:
    """The cached reference of vehicle `index` (0-based into world.vehicles)."""
    key = (world.source or world.name, index, float(world.radius))
    if key not in _CACHE:
        v = world.vehicles[index]
        start, goal = np.asarray(v.start, float), np.asarray(v.goal, float)
        if world.dim == 2 and world.obstacles and all(isinstance(o, Ball) for o in world.obstacles):
            _CACHE[key] = circle_reference(world, start, goal)
        else:
            _CACHE[key] = general_reference(world, start, goal)
    return _CACHE[key]


def reference_path(world: World, index: int) -> np.ndarray:
    """Reference shortest path of vehicle `index` as points (n, dim), start to goal."""
    return reference(world, index).path


def reference_length(world: World, index: int) -> float:
    """Length of the reference shortest path of vehicle `index` [map units]."""
    return reference(world, index).length


# ---------------------------------------------------------------- 2D: discs, exact


def circle_reference(world: World, start: np.ndarray, goal: np.ndarray) -> Reference:
    """Exact shortest path among the world's circles grown by the vehicle radius. The length
    is the optimum on the true circles; the polyline is the same solve on circles inflated
    just enough that its chords (ARC_STEP apart) stay outside the true ones."""
    c = np.array([o.center for o in world.obstacles], float)
    r = np.array([o.radius for o in world.obstacles], float) + world.radius
    lo, hi = flyable_box(world, world.radius)
    exact = _tangent_graph_path(c, r, start, goal, lo, hi, sample=False)
    inflated = (r + 1e-8 * np.maximum(r, 1.0)) / math.cos(ARC_STEP / 2)
    poly = _tangent_graph_path(c, inflated, start, goal, lo, hi, sample=True)
    if exact is None or poly is None:
        raise ValueError(f"{world.name}: no path from {tuple(start)} to {tuple(goal)} among the circles")
    # each arc (all are under half a turn) becomes the corner where its two tangents meet
    return Reference(path=poly[0], length=exact[1], bends=exact[2])


def _tangents_from_point(p: np.ndarray, c: np.ndarray, r: float) -> list[np.ndarray]:
    """The two points where lines through p touch the circle (c, r); none if p is inside."""
    d = float(np.linalg.norm(p - c))
    if d <= r:
        return []
    phi = math.atan2(p[1] - c[1], p[0] - c[0])
    alpha = math.acos(r / d)
    return [c + r * np.array([math.cos(phi + s * alpha), math.sin(phi + s * alpha)]) for s in (1, -1)]


def _bitangents(c1, r1, c2, r2) -> list[tuple[np.ndarray, np.ndarray]]:
    """Segments touching both circles: two outer, and two inner when the circles are apart."""
    d = float(np.linalg.norm(c2 - c1))
    theta = math.atan2(c2[1] - c1[1], c2[0] - c1[0])
    out = []
    for sign2, num in ((1.0, r1 - r2), (-1.0, r1 + r2)):  # outer, inner
        if d <= abs(num):
            continue
        beta = math.acos(num / d)
        for s in (1, -1):
            n = np.array([math.cos(theta + s * beta), math.sin(theta + s * beta)])
            out.append((c1 + r1 * n, c2 + sign2 * r2 * n))
    return out


def _segments_clear(a: np.ndarray, b: np.ndarray, c: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Which segments a->b (m, 2) keep at least r from every centre (touching allowed)."""
    ab = b - a
    ab2 = np.maximum(np.sum(ab * ab, axis=1), 1e-300)
    t = np.einsum("mkd,md->mk", c[None] - a[:, None], ab) / ab2[:, None]
    q = a[:, None] + np.clip(t, 0, 1)[..., None] * ab[:, None]
    dist = np.linalg.norm(q - c[None], axis=-1)
    return np.all(dist >= r[None] * (1 - 1e-12), axis=1)


def _in_box(p: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.all((p >= lo - 1e-12) & (p <= hi + 1e-12), axis=-1)


def _tangent_graph_path(c, r, start, goal, lo, hi, *, sample: bool):
    """Dijkstra over the tangent graph -> (polyline, length, arcs) or None. With `sample` the
    arcs are sampled every ARC_STEP rad, else the polyline has the tangent points only."""
    nodes: list[np.ndarray] = [start, goal]
    owner: list[int] = [-1, -1]  # circle a node lies on, -1 for start and goal
    segs: list[tuple[int, int]] = []
    for k in range(len(c)):
        for p in (0, 1):
            for t in _tangents_from_point(nodes[p], c[k], r[k]):
                nodes.append(t)
                owner.append(k)
                segs.append((p, len(nodes) - 1))
        for j in range(k + 1, len(c)):
            for t1, t2 in _bitangents(c[k], r[k], c[j], r[j]):
                nodes += [t1, t2]
                owner += [k, j]
                segs.append((len(nodes) - 2, len(nodes) - 1))
    segs.append((0, 1))
    pts = np.array(nodes)
    ok_node = _in_box(pts, lo, hi)
    seg = np.array(segs)
    clear = _segments_clear(pts[seg[:, 0]], pts[seg[:, 1]], c, r) & ok_node[seg].all(axis=1)
    adj: dict[int, list[tuple[int, float, tuple | None]]] = {i: [] for i in range(len(pts))}
    for (u, v), ok in zip(segs, clear):
        if ok:
            w = float(np.linalg.norm(pts[u] - pts[v]))
            adj[u].append((v, w, None))
            adj[v].append((u, w, None))
    for k in range(len(c)):
        _add_arcs(adj, pts, np.array(owner), k, c, r, lo, hi)
    found = _dijkstra(adj, 0, 1)
    if found is None:
        return None
    chain, length = found
    arcs = sum(min(adj[u], key=lambda e: e[1] if e[0] == v else math.inf)[2] is not None
               for u, v in zip(chain[:-1], chain[1:]))
    return _polyline(chain, pts, adj, c, r, sample), length, arcs


def _add_arcs(adj, pts, owner, k, c, r, lo, hi) -> None:
    """Connect angularly neighbouring nodes on circle k by arcs that no other circle cuts."""
    idx = np.flatnonzero(owner == k)
    if len(idx) < 2:
        return
    ang = np.arctan2(pts[idx, 1] - c[k, 1], pts[idx, 0] - c[k, 0])
    order = idx[np.argsort(ang)]
    ang = np.sort(ang)
    others = np.arange(len(c)) != k
    for i in range(len(order)):
        u, v = order[i], order[(i + 1) % len(order)]
        sweep = (ang[(i + 1) % len(order)] - ang[i]) % (2 * math.pi)
        s = ang[i] + np.linspace(0, sweep, max(3, int(sweep / 0.01)))
        arc = c[k] + r[k] * np.c_[np.cos(s), np.sin(s)]
        d = np.linalg.norm(arc[:, None] - c[others][None], axis=-1)
        if np.all(d >= r[others][None]) and _in_box(arc, lo, hi).all():
            w = r[k] * sweep
            adj[u].append((v, w, (k, ang[i], sweep)))
            adj[v].append((u, w, (k, ang[i] + sweep, -sweep)))


def _dijkstra(adj, source: int, target: int) -> tuple[list[int], float] | None:
    """Shortest chain source -> target over `adj` (scipy.sparse.csgraph.dijkstra on the
    lightest of any parallel edges) and its length; None if the target is unreachable."""
    best: dict[tuple[int, int], float] = {}
    for u, edges in adj.items():
        for v, w, _ in edges:
            if w < best.get((u, v), math.inf):
                best[(u, v)] = w
    n = len(adj)
    ij = np.array(list(best), dtype=np.int64).reshape(-1, 2)
    g = coo_matrix((list(best.values()), (ij[:, 0], ij[:, 1])), shape=(n, n)).tocsr()
    dist, pred = dijkstra(g, directed=True, indices=source, return_predecessors=True)
    if not np.isfinite(dist[target]):
        return None
    chain = [target]
    while chain[-1] != source:
        chain.append(int(pred[chain[-1]]))
    return chain[::-1], float(dist[target])


def _polyline(chain, pts, adj, c, r, sample: bool) -> np.ndarray:
    out = [pts[chain[0]]]
    for u, v in zip(chain[:-1], chain[1:]):
        w, arc = min(((w, a) for x, w, a in adj[u] if x == v), key=lambda e: e[0])
        if arc is not None and sample:
            k, a0, sweep = arc
            n = max(1, math.ceil(abs(sweep) / ARC_STEP))
            s = a0 + sweep * np.arange(1, n) / n
            out.extend(c[k] + r[k] * np.c_[np.cos(s), np.sin(s)])
        out.append(pts[v])
    return np.array(out)


# ---------------------------------------------------------------- grid and box edges


def general_reference(world: World, start: np.ndarray, goal: np.ndarray) -> Reference:
    """The shorter of the polished grid path and the polished box-edge visibility path."""
    best = grid.shortest_path(world, start, goal, world.radius, h=grid.cell_size(world, GRID_CELLS),
                              refine=True)
    if world.boxes:
        edge = edge_graph_path(world, start, goal)
        if edge is not None and (best is None or grid.length(edge) < grid.length(best)):
            best = edge
    if best is None:
        raise ValueError(f"{world.name}: no path from {tuple(start)} to {tuple(goal)}")
    corners = shortcut(best, ObstacleArrays(world, world.radius))
    return Reference(path=best, length=grid.length(best), bends=len(corners) - 2,
                     corners=corners)


def shortcut(path: np.ndarray, obstacles: ObstacleArrays) -> np.ndarray:
    """The polyline pulled straight greedily: from each kept point to the farthest later
    point it sees (its interior points are the bends this route needs)."""
    i, kept = 0, [0]
    while i < len(path) - 1:
        later = path[i + 1:]
        clear = ~np.isfinite(obstacles.first_hit(np.repeat(path[i][None], len(later), 0), later))
        i = i + 1 + (int(np.flatnonzero(clear)[-1]) if clear.any() else 0)
        kept.append(i)
    return path[kept]


def reference_bends(world: World, index: int) -> int:
    """Bends of vehicle `index`'s reference route: the K (free waypoints) that route needs
    (`gcs compare --k auto`)."""
    return reference(world, index).bends


@dataclass(frozen=True, kw_only=True, eq=False)
class EdgeGraph:
    """Sample points along the grown boxes' edges and their mutual visibility (lengths)."""

    points: np.ndarray  # (n, dim)
    graph: object  # scipy sparse (n, n), edge weight = segment length
    spacing: float  # [map units] between samples along an edge
    obstacles: ObstacleArrays


_GRAPHS: dict[tuple[str, float], EdgeGraph] = {}


def edge_graph(world: World) -> EdgeGraph:
    """The edge-point visibility graph of a world, built once per (world, radius)."""
    key = (world.source or world.name, float(world.radius))
    if key not in _GRAPHS:
        obstacles = ObstacleArrays(world, world.radius, bounded=True)
        extent = [np.clip(np.minimum(b.hi, world.hi) - np.maximum(b.lo, world.lo), 0, None)
                  for b in world.boxes]
        total = 4 * float(np.sum(extent))  # [map units] of box edges inside the world
        spacing = max(total / EDGE_POINTS, 1e-3)
        pts = edge_points(obstacles, spacing)
        i, j = np.triu_indices(len(pts), 1)
        ok = _visible_pairs(obstacles, pts[i], pts[j])
        w = np.linalg.norm(pts[i[ok]] - pts[j[ok]], axis=1)
        g = coo_matrix((w, (i[ok], j[ok])), shape=(len(pts), len(pts))).tocsr()
        _GRAPHS[key] = EdgeGraph(points=pts, graph=g, spacing=spacing, obstacles=obstacles)
    return _GRAPHS[key]


def edge_points(obstacles: ObstacleArrays, spacing: float) -> np.ndarray:
    """Free points along every edge of every grown box, EDGE_EPS outside it, clipped to
    the flyable box, with the ends of each free stretch (creases with other boxes) kept."""
    lo, hi = obstacles.lo, obstacles.hi
    dim = lo.size
    out = []
    for blo, bhi in zip(obstacles.box_lo, obstacles.box_hi):
        for axis in range(dim):
            rest = [k for k in range(dim) if k != axis]
            for corner in np.ndindex(*(2,) * len(rest)):
                fixed = np.array([(blo[k] - EDGE_EPS, bhi[k] + EDGE_EPS)[s] for k, s in zip(rest, corner)])
                if np.any(fixed < lo[rest]) or np.any(fixed > hi[rest]):
                    continue
                for a0, a1 in _free_stretches(obstacles, axis, rest, fixed,
                                              max(blo[axis], lo[axis]), min(bhi[axis], hi[axis])):
                    n = max(2, math.ceil((a1 - a0) / spacing) + 1)
                    p = np.empty((n, dim))
                    p[:, axis] = np.linspace(a0, a1, n)
                    p[:, rest] = fixed
                    out.append(p)
    pts = np.vstack(out) if out else np.zeros((0, dim))
    return pts[~obstacles.contains(pts) & _in_box(pts, lo, hi)]


def _free_stretches(obstacles, axis, rest, fixed, a0, a1) -> list[tuple[float, float]]:
    """The parts of the line {x_rest = fixed, x_axis in [a0, a1]} outside every grown box."""
    spans = [(a0, a1)] if a1 > a0 else []
    inside = np.all((obstacles.box_lo[:, rest] < fixed) & (fixed < obstacles.box_hi[:, rest]), axis=1)
    for blo, bhi in zip(obstacles.box_lo[inside, axis], obstacles.box_hi[inside, axis]):
        cut = []
        for s0, s1 in spans:
            if blo > s0:
                cut.append((s0, min(s1, blo - EDGE_EPS)))
            if bhi < s1:
                cut.append((max(s0, bhi + EDGE_EPS), s1))
        spans = [(s0, s1) for s0, s1 in cut if s1 >= s0]
    return spans


def _visible_pairs(obstacles: ObstacleArrays, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """first_hit over many segments in chunks that keep the (m, obstacles, dim) arrays small."""
    n_obs = max(1, len(obstacles.box_lo) + len(obstacles.ball_r) + len(obstacles.convex))
    step = max(1, _PAIR_CHUNK // n_obs)
    out = np.empty(len(a), bool)
    for s in range(0, len(a), step):
        out[s : s + step] = ~np.isfinite(obstacles.first_hit(a[s : s + step], b[s : s + step]))
    return out


def edge_graph_path(world: World, start: np.ndarray, goal: np.ndarray) -> np.ndarray | None:
    """Dijkstra from start to goal through the edge-point graph, then grid's polish."""
    eg = edge_graph(world)
    n = len(eg.points)
    ends = np.vstack([start, goal])
    # start (n) and goal (n + 1) see: each other and the visible edge points
    a = np.vstack([np.repeat(ends, n, axis=0), start[None]])
    b = np.vstack([np.tile(eg.points, (2, 1)), goal[None]])
    ok = _visible_pairs(eg.obstacles, a, b)
    rows = np.r_[np.repeat([n, n + 1], n), n][ok]
    cols = np.r_[np.tile(np.arange(n), 2), n + 1][ok]
    w = np.linalg.norm(a[ok] - b[ok], axis=1)
    g = eg.graph.tocoo()
    full = coo_matrix((np.r_[g.data, w], (np.r_[g.row, rows], np.r_[g.col, cols])),
                      shape=(n + 2, n + 2)).tocsr()
    dist, pred = dijkstra(full, directed=False, indices=n, return_predecessors=True)
    if not np.isfinite(dist[n + 1]):
        return None
    chain = [n + 1]
    while chain[-1] != n:
        chain.append(pred[chain[-1]])
    allpts = np.vstack([eg.points, start, goal])
    path = allpts[chain[::-1]]
    return grid.polish(path, eg.obstacles, step=eg.spacing / 2, min_step=1e-5)


__all__ = ["Reference", "flyable_box", "reference", "reference_bends", "reference_length",
           "reference_path", "shortcut"]
