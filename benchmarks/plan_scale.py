"""Planning at scale (issue 13): seeded random worlds of every class (benchmarks/worlds.py),
today's seed search (adaptive) beside the uniform voxel grid it replaced, in one run, every
plan checked with geometry independent of the planner's kernels.

Checks (no planner code): FCL distances from every trajectory segment between samples to
every obstacle (a segment is an FCL capsule of radius 1e-9, all of a vehicle's in one
broadphase manager against the obstacles'), must be >= the vehicle radius; separation on
a common clock, exact between sample times (piecewise-linear relative motion, closed form),
>= the map's separation. A plan succeeds if every vehicle passes both.

Length / reference per vehicle: the reference is the shortest known collision-free path:
study.reference's (grid of 150 000 cells and box-edge visibility, polished) or the adaptive
seed search's polished path, whichever is shorter. On worlds of more than 20 vehicles or 60
obstacles study.reference alone takes minutes: there the reference is the polished seed
path only (marked "seed" in the ref column: an upper bound of the shortest path, so the
ratio may read low).

Prints per class and configuration: success, length / reference (mean, 95th percentile,
max), median planning time, for both seed searches.

    python benchmarks/plan_scale.py [--quick] [--seeds 3] [--classes window,boxes]
    python benchmarks/plan_scale.py --worlds boxes:100:100:100,swap:60:30:100 --search adaptive

Side by side (--trees BEFORE,AFTER): every plan in a fresh process of each tree in turn
(the tree's planner and world generator, numba's loading not timed), --repeat times per
world and seed; prints per world and tree the medians of planning wall and CPU seconds
(process_time: all threads) of plan_routes, safe plans by the checks above, and length /
this tree's polished seed path (mean, p95, max):

    python benchmarks/plan_scale.py --worlds swap:60:30:100 --seeds 2 --repeat 3 \
        --trees /work/main,.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

# (class, size, obstacles, vehicles)
CONFIGS = [
    ("window", 20, 0, 5), ("window", 80, 0, 5), ("window", 100, 30, 10),
    ("tunnel", 40, 0, 5), ("tunnel", 100, 20, 5),
    ("boxes", 10, 5, 5), ("boxes", 40, 60, 10), ("boxes", 100, 200, 20),
    ("spheres", 40, 60, 10), ("rocks", 40, 60, 10), ("mixed", 100, 200, 20),
    ("swap", 20, 10, 10), ("swap", 40, 30, 40), ("boxes", 100, 100, 100),
]
QUICK = [("window", 80, 0, 5), ("boxes", 40, 60, 5), ("swap", 20, 10, 10)]
REFERENCE_LIMIT = (20, 60)  # vehicles, obstacles


# ---------------------------------------------------------------- independent checks


def _fcl_obstacles(world):
    import fcl
    from scipy.spatial import ConvexHull

    from missions import Ball, Box

    objs = []
    for o in world.obstacles:
        if isinstance(o, Box):
            objs.append(fcl.CollisionObject(fcl.Box(*(o.hi - o.lo)), fcl.Transform((o.lo + o.hi) / 2)))
        elif isinstance(o, Ball):
            centre = fcl.Transform(np.asarray(o.center, float))
            objs.append(fcl.CollisionObject(fcl.Sphere(float(o.radius)), centre))
        else:
            v = np.asarray(o.vertices, float)
            hull = ConvexHull(v)
            c = v[hull.vertices].mean(axis=0)
            tris = []
            for f in hull.simplices:
                a, b, d = v[f]
                tris.append(f if np.dot(np.cross(b - a, d - a), a - c) >= 0 else f[[0, 2, 1]])
            flat = np.concatenate([[3, *f] for f in tris]).astype(np.int64)
            objs.append(fcl.CollisionObject(fcl.Convex(v, len(tris), flat), fcl.Transform()))
    mgr = fcl.DynamicAABBTreeCollisionManager()
    mgr.registerObjects(objs)
    mgr.setup()
    return mgr


def _capsules(xyz: np.ndarray):
    """One FCL capsule (radius 1e-9) per segment of the polyline xyz."""
    import fcl

    objs = []
    for a, b in zip(xyz[:-1], xyz[1:]):
        d = b - a
        n = float(np.linalg.norm(d))
        if n < 1e-12:
            continue
        z = d / n
        # rotation taking the capsule's z axis to d
        v = np.cross([0.0, 0.0, 1.0], z)
        s, c = np.linalg.norm(v), z[2]
        if s < 1e-12:
            R = np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
        else:
            vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
            R = np.eye(3) + vx + vx @ vx * ((1 - c) / s**2)
        objs.append(fcl.CollisionObject(fcl.Capsule(1e-9, n), fcl.Transform(R, (a + b) / 2)))
    return objs


def clearance(obstacle_mgr, xyz: np.ndarray) -> float:
    """Least FCL distance from the polyline to any obstacle."""
    import fcl

    if obstacle_mgr is None:
        return np.inf
    mgr = fcl.DynamicAABBTreeCollisionManager()
    mgr.registerObjects(_capsules(xyz))
    mgr.setup()
    data = fcl.DistanceData(fcl.DistanceRequest(enable_signed_distance=True))
    mgr.distance(obstacle_mgr, data, fcl.defaultDistanceCallback)
    return float(data.result.min_distance)


def closest_approach(tracks) -> float:
    """Least distance of any two timed tracks (wait before, hold after), exact between
    the union of their sample times."""
    best = np.inf
    for a in range(len(tracks)):
        ta, xa = tracks[a]
        for b in range(a + 1, len(tracks)):
            tb, xb = tracks[b]
            t = np.union1d(ta, tb)
            pa = np.stack([np.interp(t, ta, xa[:, k]) for k in range(xa.shape[1])], 1)
            pb = np.stack([np.interp(t, tb, xb[:, k]) for k in range(xb.shape[1])], 1)
            r = pa - pb
            d0, dv = r[:-1], r[1:] - r[:-1]
            vv = (dv * dv).sum(1)
            s = np.clip(-(d0 * dv).sum(1) / np.where(vv > 0, vv, 1), 0, 1)
            best = min(best, float(np.linalg.norm(d0 + s[:, None] * dv, axis=1).min()))
    return best


def check(world, plan) -> tuple[bool, list[float]]:
    """(the plan is safe by the independent checks, each vehicle's trajectory length)."""
    mgr = _fcl_obstacles(world) if world.obstacles else None
    ok = True
    lengths = []
    for v in plan.vehicles:
        xyz = np.asarray(v.xyz, float)
        lengths.append(float(np.linalg.norm(np.diff(xyz, axis=0), axis=1).sum()))
        if clearance(mgr, xyz) < world.radius - 1e-6:
            ok = False
    tracks = [(v.t, v.xyz) for v in plan.vehicles]
    if len(tracks) > 1 and closest_approach(tracks) < world.separation - 1e-6:
        ok = False
    return ok, lengths


def references(world) -> tuple[list[float], str]:
    from planner import grid

    if len(world.vehicles) > REFERENCE_LIMIT[0] or len(world.obstacles) > REFERENCE_LIMIT[1]:
        out = []
        for v in world.vehicles:
            p = grid.shortest_path(world, v.start, v.goal, world.radius, refine=True)
            out.append(grid.length(p) if p is not None else np.inf)
        return out, "seed"

    try:
        from study.reference import reference_length
    except ImportError:
        from planner.reference import reference_length
    out = []
    for i, v in enumerate(world.vehicles):
        try:
            ref = reference_length(world, i)
        except ValueError:  # its grid misses the passage (narrow windows)
            ref = np.inf
        p = grid.shortest_path(world, v.start, v.goal, world.radius, refine=True)
        out.append(min(ref, grid.length(p)) if p is not None else ref)
    return out, "study"


# ---------------------------------------------------------------- side by side


def _one(tree: str, spec: str) -> int:
    """Child of --trees: plan the world kind:size:obstacles:vehicles:seed with `tree`'s
    planner; print planning wall and CPU seconds and the plan's vehicles' lengths (JSON)."""
    import json

    sys.path[:0] = [tree, str(Path(tree) / "benchmarks")]
    from worlds import make_world

    from planner import kernels, plan_routes, seed_kernels

    kernels.load()
    seed_kernels.load()
    kind, size, n_obs, n_veh, seed = spec.split(":")
    world = make_world(kind, int(size), int(n_obs), int(n_veh), int(seed))
    c0, w0 = time.process_time(), time.perf_counter()
    plan = plan_routes(world, seed=int(seed))
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    ok, lengths = check(world, plan)
    print(json.dumps({"wall": wall, "cpu": cpu, "ok": ok, "lengths": lengths,
                      "delayed": sum(1 for v in plan.vehicles if v.departure_delay)}))
    return 0


def side_by_side(trees: list[str], configs, seeds: int, repeat: int) -> int:
    """Each world planned by each tree in turn, `repeat` times (see the docstring)."""
    import json
    import subprocess

    from worlds import make_world

    print(f"{'world':22} {'tree':24} {'ok':>5} {'wall s':>7} {'cpu s':>7} {'len/ref mean':>12} "
          f"{'p95':>6} {'max':>6} {'delayed':>7}")
    for kind, size, n_obs, n_veh in configs:
        runs = {t: [] for t in trees}
        refs = []
        for seed in range(seeds):
            refs.append(references(make_world(kind, size, n_obs, n_veh, seed))[0])
            for _ in range(repeat):
                for t in trees:
                    out = subprocess.run(
                        [sys.executable, __file__, "--one", f"{kind}:{size}:{n_obs}:{n_veh}:{seed}",
                         "--tree", str(Path(t).resolve())],
                        capture_output=True, text=True, check=True)
                    runs[t].append((seed, json.loads(out.stdout.strip().splitlines()[-1])))
        for t in trees:
            ratios = np.concatenate([np.array(r["lengths"]) / np.array(refs[s]) for s, r in runs[t]
                                     if r["ok"]])
            ok = sum(r["ok"] for _, r in runs[t])
            q = (f"{ratios.mean():12.4f} {np.percentile(ratios, 95):6.4f} {ratios.max():6.4f}"
                 if len(ratios) else f"{'-':>12} {'-':>6} {'-':>6}")
            print(f"{kind}-{size}-{n_obs}-{n_veh:<7} {t[-24:]:24} {ok:2}/{len(runs[t]):<2} "
                  f"{statistics.median(r['wall'] for _, r in runs[t]):7.2f} "
                  f"{statistics.median(r['cpu'] for _, r in runs[t]):7.2f} {q} "
                  f"{statistics.median(r['delayed'] for _, r in runs[t]):7.0f}", flush=True)
    return 0


# ---------------------------------------------------------------- the run


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0].replace("\n", " "))
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="three small configurations, 2 seeds")
    ap.add_argument("--classes", default="", help="only these world classes (comma-separated)")
    ap.add_argument("--worlds", default="",
                    help="these configurations instead, class:size:obstacles:vehicles comma-separated"
                         " (e.g. boxes:100:100:100,swap:60:30:100)")
    ap.add_argument("--search", default="adaptive,uniform", help="seed searches to run (comma-separated)")
    ap.add_argument("--pop", type=int, default=25)
    ap.add_argument("--iters", type=int, default=40)
    ap.add_argument("--trees", default="", help="BEFORE,AFTER: source trees planned side by side")
    ap.add_argument("--repeat", type=int, default=3, help="runs per tree, world and seed (--trees)")
    ap.add_argument("--one", default="", help=argparse.SUPPRESS)
    ap.add_argument("--tree", default="", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.one:
        return _one(args.tree, args.one)
    from planner import grid, kernels, plan_routes, seed_kernels

    kernels.load()
    seed_kernels.load()
    configs = QUICK if args.quick else CONFIGS
    if args.worlds:
        configs = [(c, int(a), int(b), int(n)) for c, a, b, n in
                   (w.split(":") for w in args.worlds.split(","))]
    if args.classes:
        configs = [c for c in configs if c[0] in args.classes.split(",")]
    seeds = 2 if args.quick else args.seeds
    if args.trees:
        return side_by_side(args.trees.split(","), configs, seeds, args.repeat)
    print(f"{'class':8} {'size':>4} {'obs':>4} {'veh':>4} {'seed search':11} {'ok':>5} "
          f"{'len/ref mean':>12} {'p95':>6} {'max':>6} {'median s':>8} ref")
    for kind, size, n_obs, n_veh in configs:
        rows = {name: ([], [], []) for name in args.search.split(",")}
        for seed in range(seeds):
            from worlds import make_world

            world = make_world(kind, size, n_obs, n_veh, seed)
            t0 = time.perf_counter()
            refs, ref_kind = references(world)
            ref_s = time.perf_counter() - t0
            for search in rows:
                grid.adaptive_graph.cache_clear()  # the references' graph: planning builds its own
                grid.voxel_graph.cache_clear()
                plan = plan_routes(world, seed=seed, pop=args.pop, iters=args.iters, seed_search=search)
                ok, lengths = check(world, plan)
                ok_l, ratio_l, time_l = rows[search]
                ok_l.append(ok)
                time_l.append(plan.planning_time)
                if ok:
                    ratio_l.extend(np.array(lengths) / np.array(refs))
            print(f"#   {world.name}: reference {ref_s:.1f} s", file=sys.stderr, flush=True)
        for search, (ok_l, ratio_l, time_l) in rows.items():
            r = np.array(ratio_l)
            q = (f"{r.mean():12.3f} {np.percentile(r, 95):6.3f} {r.max():6.3f}" if len(r)
                 else f"{'-':>12} {'-':>6} {'-':>6}")
            print(f"{kind:8} {size:4d} {n_obs:4d} {n_veh:4d} {search:11} {sum(ok_l):2}/{len(ok_l):<2} {q} "
                  f"{statistics.median(time_l):8.2f} {ref_kind}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
