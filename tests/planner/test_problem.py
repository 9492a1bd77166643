"""The route cost (paper Eq. 9-12) on hand-computed routes, and the vectorised segment test
against FCL."""

import fcl
import numpy as np
import pytest

from missions import load_map, parse_map
from planner.problem import ObstacleArrays, RouteProblem, Traffic, Weights


def world(obstacles, radius=0.0):
    raw = {
        "bounds": {"min": [0, 0, 0], "max": [10, 10, 10]},
        "vehicles": {"starts": [[1, 1, 1]], "goals": [[9, 1, 1]], "radius": radius,
                     "separation": 1.0},
        "obstacles": obstacles,
    }
    return parse_map(raw, "test.toml")


def test_free_route_costs_length_turns_and_no_gap():
    w = world([])
    p = RouteProblem(w, (1, 1, 1), (9, 1, 1), k=2, weights=Weights(divergence=0.5))
    # S(1,1,1) -> (1,5,1) -> (9,5,1) -> G(9,1,1): legs 4 + 8 + 4, two right angles
    x = np.array([[1, 5, 1, 9, 5, 1]], float)
    t = p.terms(x)
    assert t["fuel"][0] == pytest.approx(16.0)
    assert t["divergence"][0] == 2
    assert t["gap"][0] == 0 and not t["collided"][0]
    assert p(x)[0] == pytest.approx(16.0 + 0.5 * 2)


def test_route_into_an_obstacle_stops_there_and_pays_the_gap():
    w = world([{"type": "box", "min": [4, 0, 0], "max": [6, 2, 2]}], radius=0.5)
    p = RouteProblem(w, (1, 1, 1), (9, 1, 1), k=1, weights=Weights(gap=10, collision=50))
    x = np.array([[5, 1, 1]], float)  # straight through the box
    t = p.terms(x)
    # grown by the radius the box starts at x = 3.5: fuel 2.5, gap 5.5 to the goal
    assert t["collided"][0]
    assert t["fuel"][0] == pytest.approx(2.5)
    assert t["gap"][0] == pytest.approx(5.5)
    assert p(x)[0] == pytest.approx(2.5 + 10 * 5.5 + 50)


def test_turning_threshold():
    w = world([])
    p = RouteProblem(w, (0, 0, 0), (2, 2, 0), k=1, weights=Weights(turn_threshold=45))
    gentle = np.array([[1.5, 0.6, 0]])  # ~ 22 deg turn, then ~ 67 deg -> one turn counted
    assert p.terms(gentle)["divergence"][0] == 1
    straight = np.array([[1, 1, 0]])
    assert p.terms(straight)["divergence"][0] == 0


def test_population_is_evaluated_in_one_call():
    w = load_map("map2")
    v = w.vehicles[0]
    p = RouteProblem(w, v.start, v.goal, k=6)
    X = np.random.default_rng(0).uniform(p.lb, p.ub, size=(25, p.n_var))
    f = p(X)
    assert f.shape == (25,)
    assert np.allclose(f, [p(x[None])[0] for x in X])


def _brute_force_shortfall(route, traffic, sep, speed, delay):
    """Straight from the definition: where the route is at every grid time, against every
    other vehicle where it is valid."""
    cum = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(route, axis=0), axis=1))]
    t = np.arange(traffic.pos.shape[1]) * traffic.dt
    flown = np.clip((t - delay) * speed, 0.0, cum[-1])
    at = np.stack([np.interp(flown, cum, route[:, k]) for k in range(route.shape[1])], axis=-1)
    d = np.linalg.norm(traffic.pos - at[None], axis=-1)
    return max(sep - d[traffic.mask].min(), 0.0)


@pytest.mark.parametrize("delay", [0.0, 3.0])
def test_separation_shortfall_is_the_worst_approach_over_the_time_grid(delay):
    """The compiled penalty skips far blocks of time; it must agree with the definition."""
    w = world([])
    rng = np.random.default_rng(3)
    T, n = 700, 3
    legs = rng.normal(scale=0.05, size=(n, T, 3))
    pos = np.clip(np.array([5.0, 5.0, 5.0]) + np.cumsum(legs, axis=1), 0.5, 9.5)
    mask = rng.random((n, T)) > 0.2
    traffic = Traffic(dt=0.1, pos=pos, mask=mask)
    sep = 1.5
    p = RouteProblem(w, w.vehicles[0].start, w.vehicles[0].goal, k=4, traffic=traffic,
                     separation=sep, speed=0.5, delay=delay)
    X = rng.uniform(p.lb, p.ub, size=(60, p.n_var))
    got = p.terms(X)["separation"]
    want = [_brute_force_shortfall(r, traffic, sep, 0.5, delay) for r in p.routes(X)]
    assert np.allclose(got, want, atol=1e-12)
    assert (got > 0).sum() > 10 and (got == 0).sum() > 0  # both cases were exercised
    # the screening's cheaper form says which candidates keep the separation, and its
    # shortfall never exceeds the true one; at another delay it agrees with a problem built so
    other = 2.0 - delay
    fast = p.at_delay(other, clear_only=True).terms(X)["separation"]
    want = [_brute_force_shortfall(r, traffic, sep, 0.5, other) for r in p.routes(X)]
    assert np.array_equal(fast > 0, np.array(want) > 0)
    assert np.all(fast <= np.array(want) + 1e-12) and np.any(fast < np.array(want) - 1e-6)
    assert np.allclose(p.at_delay(other).terms(X)["separation"], want, atol=1e-12)


def test_segment_test_agrees_with_fcl_on_random_segments_and_boxes():
    rng = np.random.default_rng(7)
    boxes = []
    for _ in range(10):
        lo = rng.uniform(0, 8, 3)
        boxes.append({"type": "box", "min": lo.tolist(), "max": (lo + rng.uniform(0.5, 3, 3)).tolist()})
    w = world(boxes)
    arrays = ObstacleArrays(w, 0.0)
    a = rng.uniform(0, 10, (400, 3))
    b = rng.uniform(0, 10, (400, 3))
    ours = np.isfinite(arrays.first_hit(a, b))
    objs = [
        fcl.CollisionObject(fcl.Box(*(np.array(o["max"]) - o["min"])),
                            fcl.Transform((np.array(o["max"]) + o["min"]) / 2))
        for o in boxes
    ]
    theirs = []
    for p, q in zip(a, b):
        d = q - p
        length = np.linalg.norm(d)
        # a thin capsule along the segment: FCL's own swept-volume test
        z = np.array([0, 0, 1.0])
        axis = np.cross(z, d / length)
        s = np.linalg.norm(axis)
        ang = np.arctan2(s, np.dot(z, d / length))
        if s < 1e-12:
            R = np.eye(3)
        else:
            k = axis / s
            K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
            R = np.eye(3) + np.sin(ang) * K + (1 - np.cos(ang)) * K @ K
        cap = fcl.CollisionObject(fcl.Capsule(1e-6, length), fcl.Transform(R, (p + q) / 2))
        hit = False
        for o in objs:
            res = fcl.CollisionResult()
            if fcl.collide(cap, o, fcl.CollisionRequest(), res):
                hit = True
                break
        theirs.append(hit)
    theirs = np.array(theirs)
    assert theirs.sum() > 50 and (~theirs).sum() > 50  # both cases well represented
    assert (ours == theirs).mean() == 1.0


def test_balls_and_convex_segment_tests():
    w = parse_map({
        "bounds": {"min": [0, 0, 0], "max": [10, 10, 10]},
        "vehicles": {"starts": [[1, 1, 1]], "goals": [[9, 9, 9]], "radius": 0.0},
        "obstacles": [
            {"type": "sphere", "center": [5, 5, 5], "radius": 1},
            {"type": "convex", "vertices": [[7, 0, 0], [9, 0, 0], [8, 2, 0], [8, 1, 2]]},
        ],
    }, "t.toml")
    arr = ObstacleArrays(w, 0.0)
    a = np.array([[0, 5, 5], [0, 6.5, 5], [8, 1, -1], [6, 1, 0.5], [5, 5, 5]], float)
    b = np.array([[10, 5, 5], [10, 6.5, 5], [8, 1, 3], [6, 1, 3], [5, 5, 9]], float)
    t = arr.first_hit(a, b)
    assert t[0] == pytest.approx(0.4)  # enters the sphere at x = 4
    assert not np.isfinite(t[1])  # passes 1.5 above its centre
    assert 0.2 < t[2] < 0.5  # up through the tetrahedron from below
    assert not np.isfinite(t[3])  # beside it
    assert t[4] == 0.0  # starts inside


def test_route_costs_refuses_columns_that_are_not_whole_waypoints():
    p = RouteProblem(world([]), [1, 1, 1], [9, 9, 9], k=2)
    with pytest.raises(ValueError, match="not whole waypoints"):
        p(np.ones((4, 5)))  # 5 columns: not K waypoints of 3 coordinates
