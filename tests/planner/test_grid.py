"""The seed's grid search: A* on the voxel grid against scipy's Dijkstra on the same graph,
and the compiled tighten/polish keeping paths collision-free."""

import itertools

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from missions import load_map
from planner import grid, kernels
from planner.problem import ObstacleArrays


def _dijkstra_length(free: np.ndarray, h: float, s: int, g: int) -> float:
    """The same 26-connected (8 in 2D) graph built explicitly, solved by scipy."""
    shape = free.shape
    idx = np.arange(free.size).reshape(shape)
    rows, cols, w = [], [], []
    for off in itertools.product((-1, 0, 1), repeat=free.ndim):
        if not any(off):
            continue
        src = tuple(slice(max(0, -o), n - max(0, o)) for o, n in zip(off, shape))
        dst = tuple(slice(sl.start + o, sl.stop + o) for sl, o in zip(src, off))
        ok = free[src] & free[dst]
        rows.append(idx[src][ok])
        cols.append(idx[dst][ok])
        w.append(np.full(ok.sum(), h * np.linalg.norm(off)))
    m = coo_matrix((np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))),
                   shape=(free.size, free.size)).tocsr()
    return float(dijkstra(m, indices=s)[g])


@pytest.mark.parametrize("shape", [(40, 30), (14, 12, 10)])
def test_astar_finds_dijkstras_shortest_grid_path(shape):
    rng = np.random.default_rng(len(shape))
    h = 0.7
    for _ in range(5):
        free = rng.random(shape) > 0.3
        cells = np.flatnonzero(free)
        s, g = (int(c) for c in rng.choice(cells, 2, replace=False))
        want = _dijkstra_length(free, h, s, g)
        path = kernels.grid_astar(free.ravel(), np.array(shape, np.int64), h, s, g)
        if not np.isfinite(want):
            assert len(path) == 0
            continue
        assert path[0] == s and path[-1] == g and free.ravel()[path].all()
        steps = np.diff(np.array(np.unravel_index(path, shape)).T, axis=0)
        assert np.abs(steps).max() <= 1
        assert h * np.linalg.norm(steps, axis=1).sum() == pytest.approx(want, rel=1e-12)


@pytest.mark.parametrize("name", ["map2", "rocks", "map2d"])
def test_polished_seed_paths_stay_collision_free_and_get_no_longer(name):
    w = load_map(name)
    obstacles = ObstacleArrays(w, w.radius)
    for v in w.vehicles:
        taut = grid.shortest_path(w, v.start, v.goal, w.radius)
        polished = grid.polish(taut, obstacles, step=0.05, min_step=1e-3)
        for p in (taut, polished):
            assert np.allclose(p[0], v.start) and np.allclose(p[-1], v.goal)
            assert not np.isfinite(obstacles.first_hit(p[:-1], p[1:])).any()
        assert grid.length(polished) <= grid.length(taut) + 1e-12


@pytest.mark.parametrize("start", [(16.0, 4.63, 2.0), (15.99, 4.63, 2.0), (16.0, 2.0, 2.0)])
def test_a_start_on_a_grown_obstacles_edge_still_joins_the_seed_graph(start):
    """A vehicle held where its route passes map 2's obstacle 3 at the radius exactly (0.1
    below its lower face and 0.1 beside it, or 0.01 closer in x): every segment from there
    starts with a hit, and the seed search found no passage, so the re-plan held the vehicle
    for good ("its goal is unreachable", a fresh clone's suite). The start joins the graph
    from a point moved off it by at most 0.01; the route is clear of every obstacle by the
    radius, less that, by FCL."""
    from geometry import ObstacleSet, densify

    w = load_map("map2")
    path = grid.shortest_path(w, np.array(start), np.array((0.0, 1.0, 5.0)), 0.1)
    assert path is not None
    assert np.allclose(path[0], start) and np.allclose(path[-1], (0.0, 1.0, 5.0))
    obstacles = ObstacleSet(w.obstacles)
    here = obstacles.point_clearance(np.array(start))[0]
    clear = min(obstacles.point_clearance(p)[0] for p in densify(path, 0.01))
    assert clear >= min(here, 0.1) - 0.01 - 1e-9, clear
