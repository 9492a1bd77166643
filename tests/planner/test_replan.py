"""Re-planning in flight (planner.replan) on map 2 and a random cluttered world. What the
re-plan gives is checked here with geometry of the test's own: FCL clearance to the shapes,
the exact closest approach to a moving ball's centre and between vehicles (piecewise-linear
tracks on the common clock), the distance to a lost vehicle's column."""

import sys
from pathlib import Path

import numpy as np
import pytest

from geometry import ObstacleSet, densify
from missions import Ball, Box, load_map, load_scenario
from planner import plan_routes
from planner.checks import min_separation, positions_at
from planner.replan import Hazards, MovingObstacle, assess, hazards_of, replan

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from worlds import make_world  # noqa: E402

POPUP = Box(lo=[7.5, 2.5, 0.0], hi=[8.5, 5.0, 6.0], name="popup")  # across half of map 2's corridor


@pytest.fixture(scope="module")
def map2():
    world = load_map("map2")
    return world, plan_routes(world, seed=0)


def where(plan, t: float) -> dict:
    return {v.id: positions_at(np.array([t]), *v.track)[0] for v in plan.vehicles}


def rest(track, lo: float, hi: float = np.inf):
    """The part of a timed track between lo and hi (ends interpolated)."""
    t, xyz = track
    hi = min(hi, max(t[-1], lo + 1e-6))
    ts = np.r_[lo, t[(t > lo) & (t < hi)], hi]
    return ts, positions_at(ts, t, xyz)


def clearance(shapes, vp, now: float) -> float:
    return ObstacleSet(shapes).path_clearance(rest(vp.track, now)[1], step=0.02)


def closest_pair(vehicles, now: float):
    return min_separation([rest(v.track, now) for v in vehicles], ids=[v.id for v in vehicles])


def closest_to_ball(vp, m: MovingObstacle, now: float, until: float) -> float:
    """Exact: the track and the ball's centre both move linearly between the track's times."""
    lo = max(now, m.t0)
    ends = np.array([lo, until])
    centre = m.shape.center + np.outer(ends - m.t0, m.velocity)
    return min_separation([rest(vp.track, lo, until), (ends, centre)]).distance


def assert_resumes(vp, start, goal, now: float, resume_at: float):
    """Holds at `start` from now until at least resume_at, then flies to its goal."""
    held = positions_at(np.array([now, resume_at]), *vp.track)
    assert np.allclose(held, start, atol=1e-9), vp.id
    assert vp.departure_delay >= resume_at and vp.t[0] >= now
    assert np.allclose(vp.xyz[-1], goal)
    assert np.linalg.norm(np.diff(vp.xyz, axis=0), axis=1).max() <= 0.05 + 1e-9


def assert_safe(world, r, now: float, shapes=()):
    """Every re-planned track is clear of the world and `shapes`, every remaining track of
    `shapes`, and every pair separated from now on."""
    for v in r.plan.vehicles:
        if shapes:
            assert clearance(shapes, v, now) >= world.radius - 1e-9, v.id
        if v.id in r.replanned:
            assert clearance(world.obstacles, v, now) >= world.radius - 1e-9, v.id
    s = closest_pair(r.plan.vehicles, now)
    assert s.distance >= world.separation - 1e-9, s
    assert r.plan.min_separation == pytest.approx(s.distance)


def test_a_box_popped_across_the_corridor_is_flown_around_by_the_vehicles_it_crosses(map2):
    world, plan = map2
    now, resume_at = 5.0, 5.5
    hazards = Hazards(static=(POPUP,))
    conflicts = assess(world, plan, now=now, hazards=hazards)
    crossing = {v.id for v in plan.vehicles if clearance([POPUP], v, now) < world.radius}
    assert {c.vehicle for c in conflicts} == crossing and 0 < len(crossing) < len(plan.vehicles)
    for c in conflicts:
        assert c.cause.startswith("crosses obstacle popup at t=") and c.t > now
    pos = where(plan, now)
    r = replan(world, plan, now=now, resume_at=resume_at, positions=pos,
               replan_ids=sorted(crossing), hazards=hazards)
    assert r.ok and not r.failures and set(r.replanned) == crossing
    old = {v.id: v for v in plan.vehicles}
    for v in r.plan.vehicles:
        if v.id in crossing:
            assert_resumes(v, pos[v.id], v.goal, now, resume_at)
        else:
            assert v is old[v.id]  # untouched: its plan as it was
    assert_safe(world, r, now, [POPUP])
    assert assess(world, r.plan, now=now, hazards=hazards) == []


def test_a_moving_sphere_crossing_two_routes_is_dodged_in_space_time(map2):
    world, plan = map2
    now, resume_at = 10.0, 10.5
    # at x = 8 across the corridor (-y), where vehicle 3 is at t = 21.1 s and vehicle 2 at 23.2 s
    ball = Ball(center=[8.0, 6.58, 3.0], radius=0.5, name="ball")
    m = MovingObstacle(ball, np.array([0.0, -0.3, 0.0]), now)
    hazards = Hazards(moving=(m,))
    conflicts = assess(world, plan, now=now, hazards=hazards)
    assert [c.vehicle for c in conflicts] == [2, 3]
    assert all(c.cause.startswith("passes through moving obstacle ball") for c in conflicts)
    pos = where(plan, now)
    r = replan(world, plan, now=now, resume_at=resume_at, positions=pos, replan_ids=[2, 3],
               hazards=hazards)
    assert r.ok and r.replanned == (2, 3)
    until = max(v.t[-1] for v in r.plan.vehicles)
    for v in r.plan.vehicles:  # clear of the ball at every instant, every vehicle
        assert closest_to_ball(v, m, now, until) >= ball.radius + world.radius - 1e-9, v.id
    assert_safe(world, r, now)
    # avoiding the whole swept path (the ball's track across the corridor as a static box)
    # costs both vehicles a longer route than dodging the ball where it is
    swept = Box(lo=[7.5, 0.0, 2.5], hi=[8.5, 5.0, 3.5], name="swept")
    s = replan(world, plan, now=now, resume_at=resume_at, positions=pos, replan_ids=[2, 3],
               hazards=Hazards(static=(swept,)))
    assert s.ok
    new = {v.id: v.length for v in r.plan.vehicles}
    around = {v.id: v.length for v in s.plan.vehicles}
    for i in (2, 3):
        assert new[i] < around[i], (i, new[i], around[i])


def test_a_lost_vehicle_is_dropped_and_its_column_avoided(map2):
    world, plan = map2
    now = 12.0
    pos = where(plan, now)
    lost = pos[3]
    conflicts = assess(world, plan, now=now, hazards=Hazards(), gone={3})
    assert 4 in {c.vehicle for c in conflicts} and 3 not in {c.vehicle for c in conflicts}
    c4 = next(c for c in conflicts if c.vehicle == 4)
    assert "lost vehicle 3's column" in c4.cause
    r = replan(world, plan, now=now, resume_at=now + 0.5, positions=pos,
               replan_ids=[c.vehicle for c in conflicts], hazards=Hazards(), gone={3})
    assert r.ok and 4 in r.replanned
    assert [v.id for v in r.plan.vehicles] == [1, 2, 4, 5]
    for v in r.plan.vehicles:  # the column: from where it was lost down to the floor
        pts = densify(rest(v.track, now)[1], 0.02)
        on_axis = np.c_[np.full((len(pts), 2), lost[:2]), np.clip(pts[:, 2], 0.0, lost[2])]
        assert np.linalg.norm(pts - on_axis, axis=1).min() >= world.separation - 1e-9, v.id
    assert_safe(world, r, now)


def test_an_untouched_vehicle_that_would_meet_a_held_one_is_replanned_too(map2):
    world, plan = map2
    now, resume_at = 20.0, 23.0  # vehicle 5 follows vehicle 4: holding 4 for 3 s blocks it
    pos = where(plan, now)
    r = replan(world, plan, now=now, resume_at=resume_at, positions=pos, replan_ids=[4],
               hazards=Hazards())
    assert r.ok and r.replanned == (4, 5)
    for v in r.plan.vehicles:
        if v.id in (4, 5):
            assert_resumes(v, pos[v.id], v.goal, now, resume_at)
    assert_safe(world, r, now)


def test_no_safe_replan_holds_the_vehicle_and_says_why(map2):
    world, plan = map2
    now = 5.0
    g = np.array(plan.vehicles[0].goal)  # vehicle 1's goal (19, 0, 5), on the map's edge
    cage = tuple(Box(lo=g + lo, hi=g + hi, name=f"cage-{k}") for k, (lo, hi) in enumerate([
        ([-0.7, 0.0, -0.7], [-0.5, 0.7, 0.7]), ([0.5, 0.0, -0.7], [0.7, 0.7, 0.7]),
        ([-0.7, 0.5, -0.7], [0.7, 0.7, 0.7]), ([-0.7, 0.0, -0.7], [0.7, 0.7, -0.5]),
        ([-0.7, 0.0, 0.5], [0.7, 0.7, 0.7])]))
    hazards = Hazards(static=cage)
    pos = where(plan, now)
    r = replan(world, plan, now=now, resume_at=now + 0.5, positions=pos, replan_ids=[1],
               hazards=hazards)
    assert not r.ok and set(r.failures) == {1}
    line = r.failures[1]
    assert "\n" not in line and "goal is unreachable" in line and "holds at" in line
    v1 = next(v for v in r.plan.vehicles if v.id == 1)
    assert np.allclose(v1.xyz, pos[1]) and v1.failure == line and not v1.collision_free
    assert_safe(world, r, now, list(cage))  # everyone else, and the held vehicle, still safe


def test_a_slowed_vehicle_is_replanned_at_the_speed_it_flies(map2):
    world, plan = map2
    now, resume_at = 8.0, 8.5
    pos = where(plan, now)
    r = replan(world, plan, now=now, resume_at=resume_at, positions=pos, replan_ids=[2],
               hazards=Hazards(), speeds={2: 0.25})
    assert r.ok and r.replanned == (2,)
    v2 = next(v for v in r.plan.vehicles if v.id == 2)
    assert_resumes(v2, pos[2], v2.goal, now, resume_at)
    flying = v2.t > v2.departure_delay
    dt = np.diff(v2.t)[flying[1:]]
    ds = np.linalg.norm(np.diff(v2.xyz, axis=0), axis=1)[flying[1:]]
    assert np.allclose(ds / dt, 0.25)
    assert_safe(world, r, now)


def test_a_random_cluttered_world_replans_around_a_popup_box_and_a_moving_ball():
    world = make_world("boxes", size=20, obstacles=25, vehicles=6, seed=2)
    plan = plan_routes(world, seed=0)
    assert plan.ok
    v = plan.vehicles[0]
    now = 0.3 * v.t[-1]
    ahead = positions_at(np.array([now + 6.0]), *v.track)[0]  # where vehicle 1 will be in 6 s
    box = Box(lo=ahead - 0.5, hi=ahead + 0.5, name="popup")
    pos = where(plan, now)
    assert all(ObstacleSet([box]).point_clearance(p)[0] > world.radius for p in pos.values())
    later = positions_at(np.array([now + 12.0]), *plan.vehicles[1].track)[0]
    m = MovingObstacle(Ball(center=later - [3.0, 0.0, 0.0], radius=0.6, name="ball"),
                       np.array([0.25, 0.0, 0.0]), now)  # meets vehicle 2 where it will be in 12 s
    hazards = Hazards(static=(box,), moving=(m,))
    conflicts = assess(world, plan, now=now, hazards=hazards)
    assert {1, 2} <= {c.vehicle for c in conflicts}
    r = replan(world, plan, now=now, resume_at=now + 0.5, positions=pos,
               replan_ids=[c.vehicle for c in conflicts], hazards=hazards)
    assert r.ok, r.failures
    until = max(x.t[-1] for x in r.plan.vehicles)
    for x in r.plan.vehicles:
        assert closest_to_ball(x, m, now, until) >= m.shape.radius + world.radius - 1e-9, x.id
        if x.id in r.replanned:
            assert_resumes(x, pos[x.id], x.goal, now, now + 0.5)
    assert_safe(world, r, now, [box])


def test_a_box_popped_up_on_a_vehicle_holds_it_and_says_so(map2):
    world, plan = map2
    now = 5.0
    pos = where(plan, now)
    box = Box(lo=pos[2] - 0.3, hi=pos[2] + 0.3, name="lid")
    r = replan(world, plan, now=now, resume_at=now + 0.5, positions=pos, replan_ids=[2],
               hazards=Hazards(static=(box,)))
    assert not r.ok and set(r.failures) == {2}
    assert r.failures[2].startswith("no safe re-plan (it is inside obstacle lid); it holds at")


@pytest.mark.parametrize("name, now, touched", [
    ("map2-popup", 8.0, {1, 2, 3, 4, 5}), ("map2-moving-sphere", 10.0, {4, 5}),
    ("map2-lost", 28.0, {2})])
def test_the_shipped_map2_scenarios_replan_safe_at_their_events(map2, name, now, touched):
    world, plan = map2
    scenario = load_scenario(name, world)
    hazards = hazards_of(scenario.obstacles, now)
    gone = {e.vehicle for e in scenario.lost if e.at <= now}
    pos = where(plan, now)
    conflicts = assess(world, plan, now=now, hazards=hazards, gone=gone, positions=pos)
    assert {c.vehicle for c in conflicts} == touched
    r = replan(world, plan, now=now, resume_at=now + 0.5, positions=pos, gone=gone,
               replan_ids=sorted(touched), hazards=hazards)
    assert r.ok and set(r.replanned) == touched, r.failures
    assert {v.id for v in r.plan.vehicles} == {1, 2, 3, 4, 5} - gone
    until = max(v.t[-1] for v in r.plan.vehicles)
    for v in r.plan.vehicles:
        for m in hazards.moving:
            assert closest_to_ball(v, m, now, until) >= m.shape.radius + world.radius - 1e-9
    assert_safe(world, r, now, list(hazards.static))


def test_a_moving_sphere_reaching_a_vehicle_waiting_at_its_goal_is_a_conflict(map2):
    """A vehicle that has arrived stays in the world (held at its goal) until everyone has:
    a sphere drifting onto its goal after it arrived is seen (review finding 5)."""
    world, plan = map2
    first = min(plan.vehicles, key=lambda v: v.t[-1])
    arrive = float(first.t[-1])
    assert arrive + 1.5 < max(float(v.t[-1]) for v in plan.vehicles)
    goal = np.asarray(first.goal, float)
    now = arrive - 3.0  # it reaches the goal 1 s after the vehicle does
    drift = MovingObstacle(Ball(center=goal + [0.0, 2.0, 0.0], radius=0.3, name="drift"),
                           np.array([0.0, -0.5, 0.0]), now)
    conflicts = {c.vehicle: c for c in assess(world, plan, now=now,
                                              hazards=Hazards(moving=(drift,)))}
    assert first.id in conflicts
    assert conflicts[first.id].t > arrive
    assert "drift" in conflicts[first.id].cause


def test_a_point_vehicle_map_is_replanned_with_the_plans_radius():
    """map2d (radius 0) is planned for flight with a clearance (gcs: POINT_RADIUS +
    FLY_MARGIN): the re-plan keeps that clearance, and a circle far from the vehicle is an
    easy detour (review finding 6)."""
    from dataclasses import replace

    world = load_map("map2d")
    plan = plan_routes(replace(world, radius=0.015), seed=0)
    assert world.radius == 0 and plan.radius == 0.015
    circle = Ball(center=[3.6, 5.4], radius=0.3, name="c")
    now = 2.0
    conflicts = assess(world, plan, now=now, hazards=Hazards(static=(circle,)))
    assert conflicts
    r = replan(world, plan, now=now, resume_at=now + 1.0, positions=where(plan, now),
               replan_ids=[c.vehicle for c in conflicts], hazards=Hazards(static=(circle,)))
    assert r.ok, r.failures
    for vp in r.plan.vehicles:
        assert clearance(tuple(world.obstacles) + (circle,), vp, now) >= plan.radius - 1e-9


def test_a_static_obstacle_that_goes_later_is_static_while_it_stands(map2, tmp_path):
    """The shipped pop-up with `until = 200`: its exact box for planning (not the bounding
    ball of a moving obstacle, which fills the corridor), gone after 200 s (review finding 7;
    gcs.replanning takes its hazards from hazards_of)."""
    world, plan = map2
    path = tmp_path / "popup-until.toml"
    path.write_text('[[events]]\nat = 8.0\nkind = "obstacle"\nname = "popup"\ntype = "box"\n'
                    'min = [7.6, 0.0, 2.2]\nmax = [8.4, 5.0, 3.8]\nuntil = 200.0\n')
    events = load_scenario(path, world).obstacles
    h = hazards_of(events, 8.0)
    assert len(h.static) == 1 and not h.moving and isinstance(h.static[0], Box)
    assert hazards_of(events, 200.0) == Hazards()


def test_a_moving_obstacle_is_kept_the_timing_margin_off_not_only_the_radius(map2):
    """A sphere whose surface vehicle 1 passes 0.02 outside its radius (review 16 finding 8:
    a head-on sphere passed 0.0016 outside the radius, "no planned track affected", while
    the gcs lets a vehicle fly 0.05 off its timeline unremarked): without a margin no
    conflict; with the gcs's timing margin a conflict, and the re-plan keeps the margin."""
    world, plan = map2
    now, margin = 10.0, 0.07
    v1 = plan.vehicles[0]
    t1 = 16.0
    p, q = positions_at(np.array([t1, t1 + 0.2]), *v1.track)
    up = np.cross(q - p, [0.0, 1.0, 0.0])
    up /= np.linalg.norm(up)  # across its way, in the vertical plane of its motion
    ball = Ball(center=p + up * (0.3 + world.radius + 0.02), radius=0.3, name="near")
    m = MovingObstacle(ball, np.array([0.0, 1e-6, 0.0]), now)
    assert closest_to_ball(v1, m, now, v1.t[-1]) >= ball.radius + world.radius
    hazards = Hazards(moving=(m,))
    assert 1 not in [c.vehicle for c in assess(world, plan, now=now, hazards=hazards)]
    conflicts = assess(world, plan, now=now, hazards=hazards, moving_margin=margin)
    assert 1 in [c.vehicle for c in conflicts]
    r = replan(world, plan, now=now, resume_at=now + 0.5, positions=where(plan, now),
               replan_ids=[c.vehicle for c in conflicts], hazards=hazards, moving_margin=margin)
    assert r.ok
    until = max(v.t[-1] for v in r.plan.vehicles)
    for v in r.plan.vehicles:
        assert closest_to_ball(v, m, now, until) >= ball.radius + world.radius + margin - 1e-9


def test_a_vehicle_passing_a_lost_one_nearer_than_the_separation_is_replanned_away(map2):
    """Vehicle 3 is lost 0.45 beside vehicle 2 (it was passing it when the loss became known;
    map2-lost under load, review of fix16: vehicle 2 held there, "no safe re-plan" three
    times, held for good, and vehicle 3 came down past it 0.495 away). Vehicle 2 is
    re-planned from there, never nearer the lost vehicle's column than it is."""
    world, plan = map2
    now = 12.0
    pos = where(plan, now)
    p2, q2 = positions_at(np.array([now, now + 0.2]), *plan.vehicles[1].track)
    side = np.cross(q2 - p2, [0.0, 0.0, 1.0])
    pos[3] = p2 + 0.45 * side / np.linalg.norm(side)
    r = replan(world, plan, now=now, resume_at=now + 0.5, positions=pos, replan_ids=[2],
               hazards=Hazards(), gone={3})
    assert r.ok and 2 in r.replanned, r.failures
    v2 = next(v for v in r.plan.vehicles if v.id == 2)
    pts = densify(rest(v2.track, now)[1], 0.02)
    lost = pos[3]
    on_axis = np.c_[np.full((len(pts), 2), lost[:2]), np.clip(pts[:, 2], 0.0, lost[2])]
    d = np.linalg.norm(pts - on_axis, axis=1)
    assert d.min() >= d[0] - 0.02 and d[-1] >= world.separation  # (ESCAPE_SLACK)


@pytest.mark.parametrize("held, clear", [
    ((15.24, 3.93, 2.0), 0.1),  # under obstacle 3 (its face at z = 2.1) at the radius exactly
    ((15.0, 3.93, 2.0), 0.02 ** 0.5),  # on the edge of the box grown by the radius
    ((15.03, 3.93, 2.03), 0.0098 ** 0.5),  # inside the grown box past its edge, within the radius
    ((15.24, 3.93, 2.005), 0.095),  # within the radius below the face
])
def test_a_vehicle_held_on_or_inside_the_grown_obstacle_it_passes_is_replanned_away(map2, held,
                                                                                    clear):
    """Vehicle 4's route passes under obstacle 3 at the radius and rounds its edge (a fresh
    clone's suite, map2-moving-sphere under load: held at (15.00, 3.93, 2.00), "no passage
    found: the best route runs into an obstacle" three times, held for good). Held on the
    boxes grown by the radius that the optimizer plans with, or just inside them (rounded
    telemetry, a mission leg cutting the rounded edge), every route from there started with
    a hit. It is re-planned from there, and by FCL it never comes nearer to an obstacle than
    it starts until it is beyond the radius, and stays beyond it from then on."""
    world, plan = map2
    now = 10.0
    pos = where(plan, now)
    pos[4] = np.array(held)
    r = replan(world, plan, now=now, resume_at=now + 3.0, positions=pos, replan_ids=[4],
               hazards=Hazards())
    assert r.ok, r.failures
    v4 = next(v for v in r.plan.vehicles if v.id == 4)
    assert_resumes(v4, pos[4], v4.goal, now, now + 3.0)
    d = ObstacleSet(world.obstacles).point_clearances(densify(rest(v4.track, now)[1], 0.02))
    assert d[0] == pytest.approx(clear, abs=1e-9)
    out = int(np.argmax(d >= world.radius - 1e-9))
    assert d.max() >= world.radius and np.all(d[:out] >= clear - 1e-9), d[:out + 1]
    assert np.all(d[out:] >= world.radius - 1e-9)
    s = closest_pair(r.plan.vehicles, now)
    assert s.distance >= world.separation - 1e-9, s


def test_a_vehicle_held_inside_an_obstacle_has_no_way_out(map2):
    """On the box's face itself (0 from it) no way out is planned: it holds, and says why."""
    world, plan = map2
    pos = where(plan, 10.0)
    pos[4] = np.array([15.5, 3.93, 2.1])
    r = replan(world, plan, now=10.0, resume_at=13.0, positions=pos, replan_ids=[4],
               hazards=Hazards())
    assert not r.ok and r.failures[4].startswith("no safe re-plan") \
        and r.failures[4].endswith("it holds at (15.50, 3.93, 2.10)"), r.failures
