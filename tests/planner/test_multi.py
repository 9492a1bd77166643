"""Every shipped map plans collision-free and separated; a seed makes a plan reproducible."""

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from geometry import ObstacleSet
from missions import Box, builtin_maps, load_map
from planner import load_plan, plan_routes, save_plan
from planner.checks import min_separation

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from worlds import make_world  # noqa: E402


@pytest.mark.parametrize("name", builtin_maps())
def test_every_shipped_map_plans_collision_free_and_separated(name):
    world = load_map(name)
    plan = plan_routes(world, seed=1)
    assert plan.collision_free and plan.separated, name
    obstacles = ObstacleSet(world.obstacles)
    for v in plan.vehicles:
        # independent re-check with FCL on the trajectory as written
        clearance = obstacles.path_clearance(v.xyz, step=0.02)
        assert clearance >= world.radius - 1e-6
        assert np.allclose(v.xyz[0], v.start) and np.allclose(v.xyz[-1], v.goal)
        assert np.linalg.norm(np.diff(v.xyz, axis=0), axis=1).max() <= 0.05 + 1e-9
        assert np.all(np.diff(v.t) >= 0)
    sep = min_separation([v.track for v in plan.vehicles])
    assert sep.distance >= world.separation - 1e-9


def test_same_seed_same_plan_other_seed_other_plan():
    world = load_map("map1")
    a = plan_routes(world, seed=5, algorithm="ssa", pop=10, iters=8)
    b = plan_routes(world, seed=5, algorithm="ssa", pop=10, iters=8)
    c = plan_routes(world, seed=6, algorithm="ssa", pop=10, iters=8)
    for va, vb in zip(a.vehicles, b.vehicles):
        assert np.array_equal(va.waypoints, vb.waypoints)
        assert np.array_equal(va.convergence, vb.convergence)
    assert any(not np.array_equal(va.waypoints, vc.waypoints) for va, vc in zip(a.vehicles, c.vehicles))


def test_plan_file_round_trip(tmp_path):
    plan = plan_routes(load_map("map2d"), seed=0)
    save_plan(plan, tmp_path / "p.json")
    back = load_plan(tmp_path / "p.json")
    assert back.map == "map2d" and back.vehicles[0].id == 1
    assert np.allclose(back.vehicles[0].xyz, plan.vehicles[0].xyz, atol=1e-6)
    (tmp_path / "bad.json").write_text('{"format": "other"}')
    with pytest.raises(ValueError, match="not a plan file"):
        load_plan(tmp_path / "bad.json")


def test_goal_that_is_another_vehicles_start_is_reached_after_it_left():
    world = load_map("map2")  # vehicle 2 ends where vehicle 5 starts, 3 and 4 swap ends
    plan = plan_routes(world, seed=0)
    by_id = {v.id: v for v in plan.vehicles}
    arrive_2 = by_id[2].t[-1]
    from planner.checks import positions_at

    p5 = positions_at(np.array([arrive_2]), *by_id[5].track)[0]
    assert np.linalg.norm(p5 - np.asarray(world.vehicles[4].start)) >= world.separation


@pytest.mark.parametrize("algorithm", sorted(__import__("planner.optimizers").optimizers.ALGORITHMS))
def test_every_algorithm_plans_through_the_same_planner(algorithm):
    plan = plan_routes(load_map("map2d"), algorithm=algorithm, seed=0, pop=12, iters=10)
    assert plan.algorithm == algorithm and len(plan.vehicles) == 1
    for v in plan.vehicles:
        assert len(v.convergence) == 10
        assert np.all(np.diff(v.convergence) <= 0)  # best so far never gets worse
        assert np.allclose(v.waypoints[0], v.start) and np.allclose(v.waypoints[-1], v.goal)


@pytest.mark.parametrize("start, goal", [
    ((15.0, 3.93, 2.0), (0.0, 3.0, 5.0)),  # a start on the edge of obstacle 3 grown by the radius
    ((15.24, 3.93, 2.0), (0.0, 3.0, 5.0)),  # under its face at the radius exactly
    ((19.0, 4.0, 5.0), (9.0, 2.0, 2.0)),  # a goal on the edge of obstacle 2 grown by the radius
])
def test_a_start_or_goal_beside_a_box_edge_is_planned_from_and_to_where_it_is(start, goal):
    """The optimizer grows boxes by the radius into boxes (conservative at edges, closed): a
    start or goal on them, though at least the radius from every obstacle, made every route
    start or end with a hit ("no passage found: the best route runs into an obstacle"). It is
    planned from and to its way out, with the straight legs on the track: by FCL, at least the
    radius from every obstacle all along, from the start to the goal."""
    world = load_map("map2")
    world = replace(world, vehicles=tuple(replace(v, start=start, goal=goal) if v.id == 4 else v
                                          for v in world.vehicles))
    plan = plan_routes(world, seed=0)
    assert plan.ok, [v.failure for v in plan.vehicles]
    v4 = next(v for v in plan.vehicles if v.id == 4)
    assert np.allclose(v4.xyz[0], start) and np.allclose(v4.xyz[-1], goal)
    assert np.allclose(v4.waypoints[0], start) and np.allclose(v4.waypoints[-1], goal)
    assert np.linalg.norm(np.diff(v4.xyz, axis=0), axis=1).max() <= 0.05 + 1e-9
    exact = ObstacleSet(world.obstacles)
    assert exact.path_clearance(v4.xyz, step=0.01, exact=True) >= world.radius - 1e-9
    assert v4.clearance >= world.radius - 1e-9
    assert min_separation([v.track for v in plan.vehicles]).distance >= world.separation - 1e-9


@pytest.mark.parametrize("size, clutter, seed", [(16, 12, s) for s in range(3)]
                         + [(30, 60, 0), (10, 20, 0)])
def test_random_worlds_with_starts_and_goals_beside_box_edges_plan_clear(size, clutter, seed):
    """Seeded cluttered worlds (benchmarks/worlds.py) whose vehicles start or end on an edge
    of a box grown by the radius (two coordinates at the box's face plus or minus the radius,
    at least the radius from every obstacle): every vehicle is planned, and by FCL every
    track keeps the radius from every obstacle from its start to its goal."""
    world = make_world("boxes", size=size, obstacles=clutter, vehicles=4, seed=seed)
    rng = np.random.default_rng(seed)
    exact, r = ObstacleSet(world.obstacles), world.radius
    boxes = [o for o in world.obstacles if isinstance(o, Box)]
    taken = [np.asarray(p, float) for v in world.vehicles for p in (v.start, v.goal)]

    def beside() -> tuple:
        while True:
            b = boxes[rng.integers(len(boxes))]
            p = rng.uniform(b.lo, b.hi)
            for a in rng.choice(3, 2, replace=False):
                p[a] = b.lo[a] - r if rng.random() < 0.5 else b.hi[a] + r
            if (np.all(p >= world.lo + r) and np.all(p <= world.hi - r)
                    and exact.point_clearance(p)[0] >= r
                    and min(np.linalg.norm(p - q) for q in taken) >= 2 * world.separation):
                taken.append(p)
                return tuple(p)

    vehicles = tuple(replace(v, start=beside()) if k % 2 == 0 else replace(v, goal=beside())
                     for k, v in enumerate(world.vehicles))
    world = replace(world, vehicles=vehicles)
    plan = plan_routes(world, seed=0)
    assert plan.ok, [v.failure for v in plan.vehicles]
    for v, w in zip(plan.vehicles, world.vehicles):
        assert np.allclose(v.xyz[0], w.start) and np.allclose(v.xyz[-1], w.goal)
        assert exact.path_clearance(v.xyz, step=0.01, exact=True) >= r - 1e-9, v.id
