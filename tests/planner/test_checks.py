"""Verification checks: the clearance of a polyline (FCL, bounded search) against FCL at
every sample, and the separation of timed tracks against the definition."""

import numpy as np
import pytest

from geometry import ObstacleSet, densify
from missions import load_map
from planner.checks import min_separation, positions_at


@pytest.mark.parametrize("name", ["map1", "rocks", "map2d"])
def test_path_clearance_is_the_least_fcl_distance_over_every_sample(name):
    w = load_map(name)
    obstacles = ObstacleSet(w.obstacles)
    rng = np.random.default_rng(5)
    for _ in range(6):
        xyz = rng.uniform(w.lo, w.hi, size=(4, w.dim))
        want = min(obstacles.point_clearance(p)[0] for p in densify(xyz, 0.05))
        assert obstacles.path_clearance(xyz, step=0.05) == pytest.approx(want, abs=1e-9)


@pytest.mark.parametrize("name", ["map1", "rocks", "map2d", "map3"])
def test_the_planners_compiled_clearance_is_the_least_fcl_distance_too(name):
    """The plan's verification (exact and compiled for boxes and balls, FCL for polytopes)
    gives what FCL gives at every sample."""
    from planner.multi import _Clearance

    w = load_map(name)
    fast, obstacles = _Clearance(w.obstacles), ObstacleSet(w.obstacles)
    rng = np.random.default_rng(6)
    for _ in range(6):
        xyz = rng.uniform(w.lo, w.hi, size=(4, w.dim))
        want = min(obstacles.point_clearance(p)[0] for p in densify(xyz, 0.05))
        assert fast(xyz, 0.05) == pytest.approx(want, abs=1e-9)


def test_min_separation_is_exact_between_samples():
    """Two vehicles crossing between their samples: the closest approach is found exactly,
    where a time grid would step over it."""
    t = np.array([0.0, 10.0])
    a = (t, np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]]))
    b = (t, np.array([[5.0, -5.0, 1.0], [5.0, 5.0, 1.0]]))  # passes 1 above a at t = 5
    s = min_separation([a, b], ids=[3, 7])
    assert (s.i, s.j) == (3, 7)
    assert s.distance == pytest.approx(1.0, abs=1e-12)
    assert s.t == pytest.approx(5.0, abs=1e-12)


def test_min_separation_matches_a_fine_time_grid_on_random_tracks():
    rng = np.random.default_rng(2)
    tracks = []
    for _ in range(4):
        t = np.cumsum(rng.uniform(0.05, 0.5, size=40)) + rng.uniform(0, 3)
        tracks.append((t, np.cumsum(rng.normal(scale=0.3, size=(40, 3)), axis=0)))
    grid = np.linspace(0, max(t[-1] for t, _ in tracks), 200_001)
    pos = [positions_at(grid, t, x) for t, x in tracks]
    want = min(np.linalg.norm(pos[i] - pos[j], axis=1).min() for i in range(4) for j in range(i + 1, 4))
    got = min_separation(tracks).distance
    assert got <= want + 1e-12 and got == pytest.approx(want, abs=1e-3)


def test_min_separation_of_one_track_ignores_the_pairs_without_it():
    t = np.array([0.0, 10.0])
    still = [(t, np.array([[x, 0.0, 0.0], [x, 0.0, 0.0]])) for x in (0.0, 0.2, 5.0)]
    assert min_separation(still).distance == pytest.approx(0.2)
    s = min_separation(still, only=2)
    assert s.distance == pytest.approx(4.8) and (s.i, s.j) == (2, 3)
