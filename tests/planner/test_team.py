"""Teams larger than multi.SEED_SHORTCUT_TEAM: a vehicle whose seed path is already clear and
separated skips the optimizer; the plan stays safe (re-checked with FCL and the exact closest
approach of every pair), reproducible, and as short as its seeds."""

import numpy as np

from geometry import ObstacleSet
from missions import Box, Vehicle, World
from planner import grid, plan_routes
from planner.checks import min_separation
from planner.multi import SEED_SHORTCUT_TEAM


def lanes_world(n: int) -> World:
    """n vehicles in parallel lanes 1.2 apart across a 30-unit map, boxes in some lanes."""
    vehicles = tuple(Vehicle(id=i + 1, start=(1.0, 1.0 + 1.2 * i, 3.0), goal=(29.0, 1.0 + 1.2 * i, 3.0))
                     for i in range(n))
    boxes = tuple(Box(lo=np.array([8.0 + 3 * k, 0.6 + 6 * k, 0.0]),
                      hi=np.array([10.0 + 3 * k, 1.6 + 6 * k, 6.0])) for k in range(4))
    return World(name="lanes", lo=np.zeros(3), hi=np.array([30.0, 30.0, 6.0]), obstacles=boxes,
                 vehicles=vehicles, radius=0.1, separation=0.5)


def test_a_large_team_plans_safe_and_as_short_as_its_seeds():
    world = lanes_world(SEED_SHORTCUT_TEAM + 4)
    plan = plan_routes(world, seed=3)
    assert plan.collision_free and plan.separated
    obstacles = ObstacleSet(world.obstacles)
    for v in plan.vehicles:
        assert obstacles.path_clearance(v.xyz, step=0.02) >= world.radius - 1e-6
    exact = min_separation([v.track for v in plan.vehicles], ids=[v.id for v in plan.vehicles])
    assert exact.distance >= world.separation - 1e-9
    assert plan.min_separation == exact.distance  # the plan's closest approach, found with fewer pairs
    skipped = [v for v in plan.vehicles if len(v.convergence) == 1]
    assert len(skipped) >= len(plan.vehicles) // 2  # most lanes are clear and straight: not optimised
    for v in plan.vehicles:
        seed = grid.shortest_path(world, v.start, v.goal, world.radius)
        assert v.length <= grid.length(seed) * 1.01, v.id
    again = plan_routes(world, seed=3)
    for a, b in zip(plan.vehicles, again.vehicles):
        assert np.array_equal(a.xyz, b.xyz) and np.array_equal(a.convergence, b.convergence)
