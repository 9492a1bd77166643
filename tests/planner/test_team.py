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


def swap_world(n: int, ring: float = 12.0) -> World:
    """n vehicles on a circle, each flying to the opposite point: every route crosses the
    centre (benchmarks/worlds.py's dense swap, without obstacles)."""
    c = np.array([15.0, 15.0, 5.0])
    ang = 2 * np.pi * np.arange(n) / n
    starts = [c + ring * np.array([np.cos(a), np.sin(a), 0.0]) for a in ang]
    vehicles = tuple(Vehicle(id=i + 1, start=tuple(s), goal=tuple(2 * c - s)) for i, s in enumerate(starts))
    return World(name="swap", lo=np.zeros(3), hi=np.array([30.0, 30.0, 10.0]), vehicles=vehicles,
                 radius=0.1, separation=0.5)


def test_a_dense_swap_gives_way_by_departing_later_on_its_seed_lanes():
    """In a large team the departure delays are screened with the seed's lanes and bumps
    before any optimizer runs: vehicles that wait fly a lane within 1 % of the straight line,
    unoptimised, departing on a whole second; the plan is separated on a common clock."""
    world = swap_world(SEED_SHORTCUT_TEAM + 6)
    plan = plan_routes(world, seed=1)
    assert plan.ok, [v.failure for v in plan.vehicles if v.failure]
    exact = min_separation([v.track for v in plan.vehicles], ids=[v.id for v in plan.vehicles])
    assert exact.distance >= world.separation - 1e-9
    waited = [v for v in plan.vehicles if v.departure_delay > 0]
    assert len(waited) >= len(plan.vehicles) // 4
    flown_as_seeded = [v for v in waited if len(v.convergence) == 1]
    assert len(flown_as_seeded) >= len(waited) // 2
    for v in flown_as_seeded:
        straight = float(np.linalg.norm(np.subtract(v.goal, v.start)))
        assert v.length <= 1.01 * straight + 0.01, v.id
        assert float(v.departure_delay).is_integer(), v.departure_delay
    for v in plan.vehicles:
        assert v.length <= 1.03 * float(np.linalg.norm(np.subtract(v.goal, v.start))) + 0.01, v.id


def test_a_vehicle_planned_earlier_keeps_clear_of_a_later_ones_goal_after_it_can_arrive():
    """Vehicle 1 (planned first: its start is nearer a goal) flies a 38-unit line through
    vehicle 2's goal, 18 units along (t = 36 s); vehicle 2 reaches that goal in 10 s and
    waits there. No departure delay tried (up to 20 s) lets vehicle 2 arrive after vehicle 1
    has passed, so vehicle 1 goes round the goal: vehicle 2 flies straight, vehicle 1 a few
    per cent more, the plan separated. (Before, vehicle 1 flew straight through and vehicle
    2 detoured.) Other vehicles make the team large, far off."""
    crossing = (Vehicle(id=1, start=(1.0, 6.0, 6.0), goal=(39.0, 6.0, 6.0)),
                Vehicle(id=2, start=(19.0, 1.0, 6.0), goal=(19.0, 6.0, 6.0)))
    others = tuple(Vehicle(id=3 + i, start=(2.0 + 1.5 * i, 28.0, 2.0), goal=(2.0 + 1.5 * i, 28.0, 5.0))
                   for i in range(SEED_SHORTCUT_TEAM - 1))
    world = World(name="goal", lo=np.zeros(3), hi=np.array([40.0, 30.0, 12.0]),
                  vehicles=crossing + others, radius=0.1, separation=0.5)
    plan = plan_routes(world, seed=0)
    assert plan.collision_free and plan.separated
    assert plan.priority.index(1) < plan.priority.index(2)
    one, two = plan.vehicles[0], plan.vehicles[1]
    assert two.length <= 5.0 * 1.01 and two.departure_delay <= 5.0
    assert 38.0 < one.length <= 38.0 * 1.03
    # vehicle 1 stays the separation away from vehicle 2's goal from vehicle 2's arrival on
    t, xyz = one.track
    later = t >= two.track[0][-1]
    assert np.linalg.norm(xyz[later] - np.array([19.0, 6.0, 6.0]), axis=1).min() >= world.separation
