"""The adaptive seed search (planner/grid.py, issue 13): every passage wider than 2 * radius
+ SEED_CLEARANCE is found whatever the map's size, and the plans through it hold when FCL
checks them; a plan that cannot pass says where the way is too narrow."""

import numpy as np
import pytest

from geometry import Box, ObstacleSet
from missions import Vehicle, World
from planner import grid, plan_routes
from planner.checks import min_separation


def window_world(size: float, side: float, seed: int = 0, radius: float = 0.1) -> World:
    """A wall across the middle of a size x size x (0.3 size) map with one square window of
    the given side at a random place, a vehicle on each side."""
    rng = np.random.default_rng(seed)
    hi = np.array([size, size, max(4.0, 0.3 * size)])
    x0, x1 = size / 2 - 0.25, size / 2 + 0.25
    y, z = rng.uniform(1, hi[1] - 1 - side), rng.uniform(1, hi[2] - 1 - side)
    walls = (Box(lo=[x0, 0, 0], hi=[x1, y, hi[2]]), Box(lo=[x0, y + side, 0], hi=[x1, hi[1], hi[2]]),
             Box(lo=[x0, y, 0], hi=[x1, y + side, z]), Box(lo=[x0, y, z + side], hi=[x1, y + side, hi[2]]))
    start = tuple(float(c) for c in rng.uniform([1, 1, 1], [x0 - 1, hi[1] - 1, hi[2] - 1]))
    goal = tuple(float(c) for c in rng.uniform([x1 + 1, 1, 1], [size - 1, hi[1] - 1, hi[2] - 1]))
    return World(name=f"window{size:g}", lo=np.zeros(3), hi=hi, obstacles=walls, radius=radius,
                 separation=max(0.5, 2 * radius), vehicles=(Vehicle(id=1, start=start, goal=goal),))


@pytest.mark.parametrize("size, seed", [(10, 1), (100, 3)])
def test_a_window_just_wider_than_promised_is_found_at_every_map_size(size, seed):
    side = 2 * 0.1 + grid.SEED_CLEARANCE + 0.005
    w = window_world(size, side, seed)
    v = w.vehicles[0]
    path = grid.shortest_path(w, v.start, v.goal, w.radius)
    assert path is not None
    assert ObstacleSet(w.obstacles).path_clearance(path, step=0.01) >= w.radius - 1e-9
    assert np.allclose(path[0], v.start) and np.allclose(path[-1], v.goal)


def test_the_uniform_grid_missed_the_window_the_plan_now_flies_through():
    w = window_world(80, 0.3, seed=4)
    v = w.vehicles[0]
    assert grid.shortest_path(w, v.start, v.goal, w.radius, h=grid.cell_size(w)) is None  # before
    plan = plan_routes(w, pop=10, iters=10)
    assert plan.ok, [x.failure for x in plan.vehicles]
    vp = plan.vehicles[0]
    assert ObstacleSet(w.obstacles).path_clearance(vp.xyz, step=0.01) >= w.radius - 1e-9
    assert vp.length < 1.2 * np.linalg.norm(np.subtract(v.goal, v.start)) + 20  # through, not round


def test_a_window_too_narrow_for_the_radius_is_named_with_its_width():
    w = window_world(10, 0.5, seed=5, radius=0.3)  # needs 0.65, the window is 0.5
    plan = plan_routes(w, pop=5, iters=3)
    assert not plan.ok
    why = plan.vehicles[0].failure
    assert why.startswith("its goal is unreachable: no passage leads there for a vehicle of"
                          " radius 0.3 (grid search); the narrowest gap on the way, near (")
    width = float(why.split("is at most ")[1].split(" wide")[0])
    passes = float(why.split("radius ")[-1].split(" passes")[0])
    assert 0.5 <= width <= 0.5 + 0.06 and 0.2 <= passes < 0.25
    near = np.array([float(c) for c in why.split("near (")[1].split(")")[0].split(",")])
    assert abs(near[0] - 5) < 0.5  # at the wall


def test_dense_swap_through_the_centre_is_separated():
    """Six vehicles on a circle, each flying to the opposite point: every route crosses
    the centre; the plan keeps them apart on a common clock (checked in closed form)."""
    ang = 2 * np.pi * np.arange(6) / 6
    c = np.array([5.0, 5.0, 2.0])
    starts = [tuple(c + 3.5 * np.array([np.cos(a), np.sin(a), 0.0])) for a in ang]
    vs = tuple(Vehicle(id=i + 1, start=s, goal=tuple(2 * c - np.array(s))) for i, s in enumerate(starts))
    w = World(name="swap6", lo=np.zeros(3), hi=np.array([10.0, 10.0, 4.0]), vehicles=vs)
    plan = plan_routes(w, pop=15, iters=15)
    assert plan.ok, [x.failure for x in plan.vehicles]
    assert min_separation([v.track for v in plan.vehicles]).distance >= w.separation


def _small_world() -> World:
    """A wall with a slot and a block: an adaptive graph of a few thousand cells over
    several levels."""
    walls = (Box(lo=[2, 0, 0], hi=[2.5, 2.5, 3]), Box(lo=[2, 2.9, 0], hi=[2.5, 6, 3]),
             Box(lo=[4, 1, 1], hi=[5, 2, 2]))
    return World(name="slot", lo=np.zeros(3), hi=np.array([6.0, 6.0, 3.0]), obstacles=walls,
                 vehicles=(Vehicle(id=1, start=(1, 1, 1), goal=(5, 5, 2)),))


def test_the_graph_joins_exactly_the_touching_free_cells_and_finds_the_nearest_nodes():
    """Against brute force over every pair of nodes: an edge wherever two cells (any levels)
    share a face, edge or corner, none elsewhere; and the k nearest nodes of a point."""
    g = grid.AdaptiveGraph(_small_world(), 0.1, h0=0.5)
    assert len(g.cells) > 2  # refined through the slot
    size = np.repeat([g.h0 / 2**lv for lv in range(len(g.cells))], [len(c) for c in g.cells])
    lo, hi = g.xyz - size[:, None] / 2, g.xyz + size[:, None] / 2
    eps = 1e-9
    closed = np.all((lo[:, None] <= hi[None] + eps) & (lo[None] <= hi[:, None] + eps), axis=-1)
    open_ = np.all((lo[:, None] < hi[None] - eps) & (lo[None] < hi[:, None] - eps), axis=-1)
    assert not open_[~np.eye(len(size), dtype=bool)].any()  # the nodes are disjoint
    want = closed & ~np.eye(len(size), dtype=bool)
    have = np.zeros_like(want)
    rows = np.repeat(np.arange(g.nodes), np.diff(g.indptr))
    have[rows, g.indices] = True
    assert (have == want).all() and g.edges == want.sum() // 2
    assert np.allclose(g.weights, np.linalg.norm(g.xyz[rows] - g.xyz[g.indices], axis=1))
    from planner import seed_kernels

    rng = np.random.default_rng(0)
    for p in rng.uniform([0, 0, 0], [6, 6, 3], size=(20, 3)):
        near, d = seed_kernels.nearest(p, 40, g.xyz, g.lo, g.h0, g.n0, g._bucket_ptr, g._bucket)
        dist = np.linalg.norm(g.xyz - p, axis=1)
        assert np.allclose(d, np.sort(dist)[:40]) and np.allclose(dist[near], d)


def test_least_signed_is_the_least_distance_of_every_point_to_every_box_and_ball():
    """seed_kernels.least_signed skips obstacles its bound keeps above the least found: the
    same value as all the distances (boxes and balls, inside ones negative)."""
    from geometry import pack
    from missions import Ball, Box
    from planner import seed_kernels

    rng = np.random.default_rng(4)
    obstacles = [Box(lo=c, hi=c + rng.uniform(0.5, 2, 3)) for c in rng.uniform(0, 10, (15, 3))]
    obstacles += [Ball(center=tuple(c), radius=0.7) for c in rng.uniform(0, 10, (5, 3))]
    packed = pack(obstacles, 3)
    for _ in range(5):
        pts = np.cumsum(rng.normal(0, 0.1, (400, 3)), axis=0) + rng.uniform(2, 8, 3)
        every = []
        for o in obstacles:
            if isinstance(o, Box):
                e = np.maximum(o.lo - pts, pts - o.hi)
                out = np.linalg.norm(np.maximum(e, 0), axis=1)
                every.append(np.where(out > 0, out, e.max(axis=1)))
            else:
                every.append(np.linalg.norm(pts - o.center, axis=1) - o.radius)
        assert seed_kernels.least_signed(pts, packed) == pytest.approx(np.min(every), abs=1e-12)
