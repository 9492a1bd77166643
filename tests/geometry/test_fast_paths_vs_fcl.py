"""Every fast path over the obstacle model, held against FCL on seeded random boxes, balls and
convex hulls in 3D and 2D: the compiled segment tests, membership, distance lower bounds,
the polyline clearance search, exact distances and landing heights. The shapes are listed in
shuffled order so that a fast path that loses track of which obstacle is which fails too."""

import fcl
import numpy as np
import pytest
from scipy.optimize import minimize, minimize_scalar

from geometry import Ball, Box, Convex, ObstacleSet, densify, fcl_object, pack, support_height
from planner import kernels

SEEDS = [0, 1, 2]


def random_obstacles(rng, dim: int, n: int = 9) -> list:
    """n obstacles in [0, 10]^dim, a third of each kind, shuffled."""
    out = []
    for i in range(n):
        c = rng.uniform(1, 9, dim)
        if i % 3 == 0:
            half = rng.uniform(0.3, 1.5, dim)
            out.append(Box(lo=c - half, hi=c + half))
        elif i % 3 == 1:
            out.append(Ball(center=c, radius=rng.uniform(0.3, 1.5)))
        else:
            out.append(Convex(vertices=c + rng.normal(scale=0.8, size=(10, dim))))
    rng.shuffle(out)
    return out


def lift(p) -> np.ndarray:
    """2D points into geometry's prisms (z in [-1, 1]), off their mid-plane, where
    fcl.Convex misreads distances (see the last test)."""
    p = np.asarray(p, float)
    return np.array((p[0], p[1], 0.5)) if p.size == 2 else p


# one probe, moved to each point (a new FCL object per query costs more than the query), and
# a result at -inf, which fcl.distance never writes: it returns the distance
PROBE = fcl.CollisionObject(fcl.Sphere(0.0), fcl.Transform())
REQUEST, UNRECORDED = fcl.DistanceRequest(), fcl.DistanceResult(-np.inf)


def fcl_distance(obj, p) -> float:
    """FCL's distance from point p, -1 inside (its signed distance, libccd's EPA, is off by
    up to 4e-4 inside a ball and can abort near a surface)."""
    PROBE.setTranslation(lift(p))
    return fcl.distance(PROBE, obj, REQUEST, UNRECORDED)


def capsule(a, b, r: float) -> fcl.CollisionObject:
    """FCL's own swept volume: a capsule of radius r along the segment a -> b."""
    a, b = lift(a), lift(b)
    d = b - a
    length = float(np.linalg.norm(d))
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, d / length)
    s = np.linalg.norm(axis)
    R = np.eye(3)
    if s > 1e-12:
        k = axis / s
        K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        ang = np.arctan2(s, np.dot(z, d / length))
        R = np.eye(3) + np.sin(ang) * K + (1 - np.cos(ang)) * K @ K
    return fcl.CollisionObject(fcl.Capsule(r, length), fcl.Transform(R, (a + b) / 2))


def fcl_hits(objs, a, b, r: float = 0.0) -> bool:
    cap = capsule(a, b, r)
    return any(fcl.collide(cap, o, fcl.CollisionRequest(), fcl.CollisionResult()) > 0 for o in objs)


def near_surfaces(rng, obstacles, objs, n: int = 12, eps: float = 1e-7) -> np.ndarray:
    """Points eps inside and eps outside each obstacle's surface (found along rays from an
    inner point by bisecting FCL's inside/outside), where a fast path that is a little off
    fails."""
    out = []
    for o, obj in zip(obstacles, objs):
        c = np.mean(o.aabb, axis=0) if not isinstance(o, Convex) else o.vertices.mean(axis=0)
        for u in rng.normal(size=(n, len(c))):
            u /= np.linalg.norm(u)
            lo, hi = 0.0, 20.0  # along c + s u: inside at lo, outside at hi
            for _ in range(60):
                mid = (lo + hi) / 2
                lo, hi = (mid, hi) if fcl_distance(obj, c + mid * u) <= 0 else (lo, mid)
            out += [c + (lo - eps) * u, c + (hi + eps) * u]
    return np.array(out)


def world(seed: int, dim: int):
    rng = np.random.default_rng(seed)
    obstacles = random_obstacles(rng, dim)
    return rng, obstacles, [fcl_object(o) for o in obstacles]


def test_convex_faces_are_wound_outward():
    """fcl.Convex and the recording's meshes take triangles wound counter-clockwise seen from
    outside; qhull leaves the winding arbitrary."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        c = Convex(vertices=rng.normal(size=(12, 3)))
        v, f = c.vertices, c.faces
        normal = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        outwards = v[f].mean(axis=1) - v.mean(axis=0)
        assert np.all(np.einsum("ij,ij->i", normal, outwards) > 0)
        assert sorted(map(sorted, f.tolist())) == sorted(map(sorted, c.hull.simplices.tolist()))


@pytest.mark.parametrize("dim", [3, 2])
@pytest.mark.parametrize("seed", SEEDS)
def test_segment_hits_are_fcls(seed, dim):
    """The kernels' first hit (obstacles not grown): a hit iff FCL's zero-radius capsule
    collides; the entry point lies on the surface and the segment before it is free."""
    rng, obstacles, objs = world(seed, dim)
    obs = pack(obstacles, dim)
    a, b = rng.uniform(0, 10, (300, dim)), rng.uniform(0, 10, (300, dim))
    t = kernels.first_hits(a, b, obs)
    hit = np.isfinite(t)
    theirs = np.array([fcl_hits(objs, p, q) for p, q in zip(a, b)])
    assert hit.sum() > 50 and (~hit).sum() > 30  # both cases well represented
    assert np.array_equal(hit, theirs)
    for p, q, s in zip(a[hit], b[hit], t[hit]):
        entry = p + s * (q - p)
        d = min(fcl_distance(o, entry) for o in objs)
        assert d <= 1e-9  # on the surface (or inside, at t = 0)
        if s > 0.0:
            assert not fcl_hits(objs, p, p + (s - 1e-9) * (q - p))


@pytest.mark.parametrize("seed", SEEDS)
def test_grown_segment_tests_are_conservative(seed):
    """Grown by the vehicle radius r, a segment the kernels find free is free of FCL's
    capsule of radius r, and every capsule contact is a kernel hit."""
    rng, obstacles, objs = world(seed, 3)
    r = 0.3
    t = kernels.first_hits(*(a := rng.uniform(0, 10, (2, 300, 3))), pack(obstacles, 3, grow=r))
    theirs = np.array([fcl_hits(objs, p, q, r) for p, q in zip(*a)])
    assert theirs.sum() > 50
    assert np.all(np.isfinite(t[theirs]))


@pytest.mark.parametrize("dim", [3, 2])
@pytest.mark.parametrize("seed", SEEDS)
def test_membership_is_fcls_distance(seed, dim):
    """contains: exactly FCL's distance <= 0; grown by g, it holds every point within g
    (exactly those for balls, within g * sqrt(dim) for boxes)."""
    rng, obstacles, objs = world(seed, dim)
    pts = np.r_[rng.uniform(0, 10, (400, dim)), near_surfaces(rng, obstacles, objs)]
    d = np.array([[fcl_distance(o, p) for o in objs] for p in pts])  # (n, m)
    obs = pack(obstacles, dim)
    inside = obs.contains(pts)
    assert inside.sum() > 100 and (~inside).sum() > 300
    assert np.array_equal(inside, d.min(axis=1) <= 0)
    g = 0.4
    grown = obs.contains(pts, grow=g)
    assert np.all(grown[d.min(axis=1) <= g])
    assert np.array_equal(pack(obstacles, dim, grow=g).contains(pts), grown)
    for kind, upper in ((Ball, g), (Box, g * np.sqrt(dim))):
        only = [i for i, o in enumerate(obstacles) if isinstance(o, kind)]
        sub = pack([obstacles[i] for i in only], dim).contains(pts, grow=g)
        near = d[:, only].min(axis=1)
        assert np.array_equal(sub & (near > upper + 1e-9), np.zeros_like(sub))
        if kind is Ball:
            assert np.array_equal(sub, near <= g)


def project(A, b, p, x0):
    """min |x - p|^2 subject to A x <= b (SLSQP)."""
    return minimize(lambda x: float(np.sum((x - p) ** 2)), x0, jac=lambda x: 2 * (x - p), method="SLSQP",
                    constraints=[{"type": "ineq", "fun": lambda x: b - A @ x, "jac": lambda x: -A}],
                    options={"ftol": 1e-14, "maxiter": 500})


@pytest.mark.parametrize("dim", [3, 2])
@pytest.mark.parametrize("seed", SEEDS)
def test_lower_bounds_and_exact_distances(seed, dim):
    """ObstacleSet.lower_bounds never exceeds FCL's distance, per obstacle in the set's order,
    and equals it for boxes and balls; shape.distance and ObstacleSet.distance are FCL's
    outside and the exact depth inside; FCL's distance to a polytope is its projection."""
    rng, obstacles, objs = world(seed, dim)
    solids = ObstacleSet(obstacles)
    pts = rng.uniform(0, 10, (300, dim))
    exact = np.array([[fcl_distance(o, p) for o in objs] for p in pts])
    bound = solids.lower_bounds(pts)
    out = exact > 0
    assert out.mean() > 0.7 and (~out).sum() > 10
    assert np.all(bound[out] <= exact[out] + 1e-12) and np.all(bound[~out] <= 0)
    for k, o in enumerate(obstacles):
        if not isinstance(o, Convex):
            assert np.allclose(bound[out[:, k], k], exact[out[:, k], k], atol=1e-12)
        for p, want, lb in zip(pts[:100], exact[:100, k], bound[:100, k]):
            got = o.distance(p)
            assert got == pytest.approx(solids.distance(p, k), abs=1e-12)
            assert got == pytest.approx(want if want > 0 else lb, abs=1e-12)
            if isinstance(o, Ball):
                assert got == pytest.approx(np.linalg.norm(p - o.center) - o.radius, abs=1e-12)
            if isinstance(o, Box):
                e = np.maximum(o.lo - p, p - o.hi)
                assert got == pytest.approx(np.linalg.norm(np.maximum(e, 0)) or e.max(), abs=1e-12)
        if isinstance(o, Convex):  # the projection onto {A x <= b}, an independent solver
            for p, want in zip(pts[:20], exact[:20, k]):
                res = project(*o.halfspaces, p, o.vertices.mean(axis=0))
                if want > 0 and res.success:
                    assert np.linalg.norm(res.x - p) == pytest.approx(want, abs=1e-7)
    free = np.flatnonzero(out.all(axis=1))[:30]
    got = [solids.point_clearance(pts[i]) for i in free]
    assert [k for _, k in got] == [int(exact[i].argmin()) for i in free]
    assert [d for d, _ in got] == pytest.approx([exact[i].min() for i in free], abs=1e-12)
    many = solids.point_clearances(pts)  # all at once, FCL only where a bound is below the best
    assert many == pytest.approx([solids.point_clearance(p)[0] for p in pts], abs=1e-12)
    assert many[free] == pytest.approx([exact[i].min() for i in free], abs=1e-12)


@pytest.mark.parametrize("seed", SEEDS)
def test_path_clearance_is_the_least_fcl_distance(seed):
    rng, obstacles, objs = world(seed, 3)
    solids = ObstacleSet(obstacles)
    for _ in range(5):
        xyz = rng.uniform(0, 10, (4, 3))
        want = min(solids.point_clearance(p)[0] for p in densify(xyz, 0.05))
        assert solids.path_clearance(xyz, step=0.05) == pytest.approx(want, abs=1e-12)



@pytest.mark.parametrize("seed", SEEDS)
def test_exact_path_clearance_is_the_polylines_own_minimum(seed):
    """path_clearance(exact=True) is the least FCL distance over the whole polyline (scipy's
    bounded minimization on each leg, independent of the golden-section search), never more
    than the sampled one; a chord passing a box's edge between samples is the case the
    missions' check needs (a re-planned mission flew 0.099999 from map 2's obstacle 3)."""
    rng, obstacles, objs = world(seed, 3)
    solids = ObstacleSet(obstacles)
    for _ in range(5):
        xyz = rng.uniform(0, 10, (4, 3))
        want = np.inf
        for a, b in zip(xyz[:-1], xyz[1:]):
            for obj in objs:
                f = lambda u: fcl_distance(obj, a + u * (b - a))  # noqa: E731, B023
                r = minimize_scalar(f, bounds=(0.0, 1.0), method="bounded",
                                    options={"xatol": 1e-10})
                want = min(want, r.fun, f(0.0), f(1.0))
        got = solids.path_clearance(xyz, step=0.05, exact=True)
        if want > 0:  # FCL's distance is 0 inside: the exact depth is ObstacleSet's own
            assert got == pytest.approx(want, abs=1e-7)
        assert got <= solids.path_clearance(xyz, step=0.05) + 1e-12
    box = ObstacleSet([Box(lo=np.array([15.1, 0.0, 2.1]), hi=np.array([15.9, 5.0, 6.0]))])
    a, b = np.array([15.6, 3.9, 1.987]), np.array([14.9, 3.9, 2.0135])
    u = np.linspace(0.0, 1.0, 200_001)[:, None]
    edge = np.hypot(np.maximum(15.1 - (a + u * (b - a))[:, 0], 0.0),
                    2.1 - (a + u * (b - a))[:, 2]).min()  # to the edge x=15.1, z=2.1
    assert box.path_clearance(np.array([a, b]), step=0.02, exact=True) == \
        pytest.approx(edge, abs=1e-9)
    assert box.path_clearance(np.array([a, b]), step=0.02) > edge + 1e-5  # sampled: misses it

def fcl_rest_height(obj, xy, r: float, lo: float, hi: float) -> float:
    """Where a sphere of radius r dropped at xy first touches the obstacle: the top of the
    z interval where FCL's distance from (xy, z) is at most r (-inf if none)."""
    f = lambda z: fcl_distance(obj, np.r_[xy, z]) - r  # noqa: E731 - convex along the line
    low = minimize_scalar(f, bounds=(lo - r, hi + r), method="bounded", options={"xatol": 1e-10}).x
    if f(low) > 0:
        return -np.inf
    top = hi + r + 1.0
    for _ in range(45):
        mid = (low + top) / 2
        low, top = (mid, top) if f(mid) <= 0 else (low, mid)
    return low


@pytest.mark.parametrize("seed", SEEDS)
def test_landing_height_never_sinks_into_an_obstacle(seed):
    """support_height + r (where the simulator's vehicle centre rests) is at or above where
    FCL's sphere first touches each obstacle below, and exactly there over a box's top."""
    rng, obstacles, objs = world(seed, 3)
    r, floor = 0.2, 0.0
    xy = rng.uniform(0, 10, (100, 2))
    touched = exact_box = 0
    for p in xy:
        h = support_height(obstacles, p, r, ceiling=20.0, floor=floor)
        rest = [fcl_rest_height(obj, p, r, o.aabb[0][2], o.aabb[1][2]) for o, obj in zip(obstacles, objs)]
        want = max([floor + r, *rest])
        assert h + r >= want - 1e-7
        top = int(np.argmax(rest))
        o = obstacles[top]
        if isinstance(o, Box) and np.all((o.lo[:2] < p) & (p < o.hi[:2])) and h == o.hi[2]:
            assert h + r == pytest.approx(want, abs=1e-7)
            exact_box += 1
        touched += np.isfinite(max(rest))
    assert touched > 10 and exact_box >= 3
    # an obstacle above the vehicle (top over the ceiling) is not landed on
    assert support_height([Box(lo=[0, 0, 0], hi=[1, 1, 5])], [0.5, 0.5], r, ceiling=4.0, floor=0.0) == 0.0


def test_distances_to_a_prism_hold_on_its_mid_plane():
    """World.embedded lifts 2D obstacles to prisms and flies at their mid-height, where
    fcl.Convex's distance is too large (if that check starts failing, FCL was fixed and the
    surface meshes may go); geometry measures to the surface mesh and gets it right."""
    ring = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0], [-0.5, 0.5]])
    prism = Convex(vertices=np.r_[np.c_[ring, np.zeros(5)], np.c_[ring, np.full(5, 2.0)]])
    pts = np.c_[np.random.default_rng(0).uniform(3, 6, (50, 2)), np.ones(50)]  # z = 1: mid-height
    want = [np.linalg.norm(p[:2] - [2.0, np.clip(p[1], 0, 1)]) for p in pts]  # x > 2: the edge x = 2
    assert not np.allclose([fcl_distance(fcl_object(prism), p) for p in pts], want, atol=1e-3)
    assert [prism.distance(p) for p in pts] == pytest.approx(want, abs=1e-12)
    assert [ObstacleSet([prism]).point_clearance(p)[0] for p in pts] == pytest.approx(want, abs=1e-12)
    flat = Convex(vertices=ring)  # and the 2D polygon, probed on its prism's mid-plane
    assert [flat.distance(p[:2]) for p in pts] == pytest.approx(want, abs=1e-12)
