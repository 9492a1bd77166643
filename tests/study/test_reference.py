"""The reference shortest paths: the exact optimum of the paper's 2D map (Table 4), map 1
vehicle 1 at zero radius against the optimum measured with OMPL and the grid
(benchmarks/plan_ompl.py), and every reference path collision-free from start to goal."""

import dataclasses

import numpy as np
import pytest

from missions import load_map
from planner import grid
from planner.problem import ObstacleArrays
from study.reference import flyable_box, reference_length, reference_path

MAP2D_OPTIMUM = 7.4897  # the tangent-graph optimum; the paper's SSA reports 7.9340
MAP1_V1_OPTIMUM_R0 = 14.4261  # OMPL and the grid agree, map 1 vehicle 1 as a point vehicle


def test_map2d_reference_is_the_exact_tangent_graph_optimum():
    w = load_map("map2d")
    assert reference_length(w, 0) == pytest.approx(MAP2D_OPTIMUM, abs=1e-4)
    # the sampled polyline is the same path, a hair outside the circles
    path = reference_path(w, 0)
    assert grid.length(path) == pytest.approx(reference_length(w, 0), abs=1e-5)
    assert grid.length(path) >= reference_length(w, 0)


def test_map2d_reference_is_shorter_than_any_detour_the_grid_finds():
    w = load_map("map2d")
    g = grid.shortest_path(w, w.vehicles[0].start, w.vehicles[0].goal, w.radius,
                           h=grid.cell_size(w, 150_000), refine=True)
    assert reference_length(w, 0) <= grid.length(g) + 1e-9


def test_map1_vehicle1_point_vehicle_reaches_the_known_optimum():
    w = dataclasses.replace(load_map("map1"), radius=0.0)
    assert reference_length(w, 0) <= MAP1_V1_OPTIMUM_R0 + 1e-3
    # and a vehicle with clearance needs a longer path than a point
    assert reference_length(load_map("map1"), 0) > reference_length(w, 0)


def test_reference_is_never_longer_than_the_grid_path():
    w = load_map("map4")
    h = grid.cell_size(w, 150_000)
    for i, v in enumerate(w.vehicles):
        g = grid.shortest_path(w, v.start, v.goal, w.radius, h=h, refine=True)
        assert reference_length(w, i) <= grid.length(g) + 1e-12


@pytest.mark.parametrize("name", ["map2d", "map1", "map2", "map3", "map4"])
def test_every_reference_path_is_collision_free_from_start_to_goal(name):
    w = load_map(name)
    obstacles = ObstacleArrays(w, w.radius)
    lo, hi = flyable_box(w, w.radius)
    for i, v in enumerate(w.vehicles):
        path = reference_path(w, i)
        np.testing.assert_array_equal(path[0], v.start)
        np.testing.assert_array_equal(path[-1], v.goal)
        assert not np.isfinite(obstacles.first_hit(path[:-1], path[1:])).any(), (name, i)
        assert np.all((path >= lo - 1e-12) & (path <= hi + 1e-12)), (name, i)
        assert reference_length(w, i) == pytest.approx(grid.length(path), abs=1e-5)
        assert reference_length(w, i) >= np.linalg.norm(np.subtract(v.goal, v.start)) - 1e-9


def test_reference_is_cached_per_world_vehicle_and_radius():
    w = load_map("map2d")
    assert reference_path(w, 0) is reference_path(load_map("map2d"), 0)
    wider = dataclasses.replace(w, radius=0.2)
    assert reference_length(wider, 0) > reference_length(w, 0)
