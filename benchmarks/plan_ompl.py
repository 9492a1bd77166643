"""Our planner against OMPL's (Sucan, Moll & Kavraki, "The Open Motion Planning Library",
IEEE RAM 19(4), 2012) on the paper's maps, with the same clearance and the same time.

Per map, vehicle and seed: OMPL's InformedRRTstar (Gammell et al., IROS 2014), BITstar
(Gammell et al., ICRA 2015) and RRTConnect (Kuffner & LaValle, ICRA 2000) followed by
PathSimplifier.simplifyMax, each planning one vehicle alone, at the wall-clock budget our
planner took per vehicle (plan_routes(...).planning_time / n_vehicles, hssa, same map and
seed) and at 1 s. Our rows plan all vehicles together (with space-time separation), and
their length is the flown quintic trajectory's; OMPL's is its polyline's. Quality is
length / reference, the deterministic shortest path of study.reference.

Collision test: a state is valid iff it is outside every obstacle grown by world.radius
(ObstacleArrays.contains), a motion iff the exact segment test finds no hit (a custom
MotionValidator calling the planner's compiled segment test); every OMPL path is checked
again with ObstacleArrays.first_hit. OMPL seeds its generator once per process (RNG.setSeed after
sampling started is refused), so each (map, seed) runs in its own worker process; planners
run one at a time so their wall-clock budgets do not compete.

OMPL is a benchmark-only dependency (its PyPI wheel, 2.0.1):

    pip install ompl==2.0.1
    python benchmarks/plan_ompl.py [--quick] [--seeds 5] [--maps map1 map2] [--per-vehicle]
                                   [--save runs.jsonl]      # --load runs.jsonl: tables only

--maps takes map files too, e.g. the seeded worlds of benchmarks/worlds.py:
    python benchmarks/worlds.py window --size 80 --obstacles 0 --vehicles 5 > window-80.toml
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

MAPS = ("map2d", "map1", "map2", "map3", "map4")
OMPL_PLANNERS = ("InformedRRTstar", "BITstar", "RRTConnect+simplify")
FIXED_BUDGET = 1.0  # [s] per vehicle, beside "ours"
INSTALL_HINT = "OMPL is not installed; it is a benchmark-only dependency: pip install ompl==2.0.1"


# ---------------------------------------------------------------- collision test


def segment_test(world, radius: float):
    """free(a, b) for sequences of floats: the segment misses every grown obstacle. The
    planner's own compiled test (kernels.first_hits) on one segment, about 2.5 us a call."""
    import numpy as np

    from planner import kernels
    from planner.problem import ObstacleArrays

    kernels.load()
    obs = ObstacleArrays(world, radius).kernel
    A, B = np.empty((1, world.dim)), np.empty((1, world.dim))

    def free(a, b) -> bool:
        A[0], B[0] = a, b
        return bool(kernels.first_hits(A, B, obs)[0] == np.inf)  # OMPL takes a Python bool only

    return free


# ---------------------------------------------------------------- OMPL worker


def ompl_run(world, index: int, planner: str, budget: float, free) -> dict:
    """One OMPL solve for vehicle `index`: its time, length and whether it is valid."""
    import numpy as np
    from ompl import base as ob
    from ompl import geometric as og

    from planner.problem import ObstacleArrays
    from study.reference import flyable_box

    dim = world.dim
    lo, hi = flyable_box(world, world.radius)
    space = ob.RealVectorStateSpace(dim)
    bounds = ob.RealVectorBounds(dim)
    for k in range(dim):
        bounds.setLow(k, float(lo[k]))
        bounds.setHigh(k, float(hi[k]))
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    si = ss.getSpaceInformation()
    ss.setStateValidityChecker(lambda s: free([s[k] for k in range(dim)], [s[k] for k in range(dim)]))

    class SegmentValidator(ob.MotionValidator):
        def checkMotion(self, s1, s2) -> bool:
            return free([s1[k] for k in range(dim)], [s2[k] for k in range(dim)])

    validator = SegmentValidator(si)
    si.setMotionValidator(validator)
    v = world.vehicles[index]
    start, goal = space.allocState(), space.allocState()
    for k in range(dim):
        start[k], goal[k] = float(v.start[k]), float(v.goal[k])
    ss.setStartAndGoalStates(start, goal)
    ss.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
    kind = {"InformedRRTstar": og.InformedRRTstar, "BITstar": og.BITstar,
            "RRTConnect+simplify": og.RRTConnect}[planner]
    ss.setPlanner(kind(si))
    t0 = time.perf_counter()
    status = ss.solve(budget)
    exact = ss.haveExactSolutionPath()
    out = {"time": 0.0, "length": None, "valid": False}
    if exact:
        path = ss.getSolutionPath()
        if planner == "RRTConnect+simplify":
            og.PathSimplifier(si).simplifyMax(path)
        out["time"] = time.perf_counter() - t0
        pts = np.array([[path.getState(i)[k] for k in range(dim)] for i in range(path.getStateCount())])
        hit = ObstacleArrays(world, world.radius).first_hit(pts[:-1], pts[1:])
        out["length"] = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
        out["valid"] = bool(not np.isfinite(hit).any())
    else:
        out["time"] = time.perf_counter() - t0
    out["status"] = str(status)
    return out


def worker(cfg: dict) -> None:
    """One (map, seed): seed OMPL before anything samples, then every vehicle, planner and
    budget in turn; one JSON line per run on stdout."""
    from ompl import util as ou

    from missions import load_map

    ou.RNG.setSeed(int(cfg["seed"]) + 1)  # 0 would mean "pick a random seed"
    ou.setLogLevel(ou.LOG_NONE)
    world = load_map(cfg["map"])
    free = segment_test(world, world.radius)
    for index in range(len(world.vehicles)):
        for label, budget in cfg["budgets"].items():
            for planner in OMPL_PLANNERS:
                r = ompl_run(world, index, planner, budget, free)
                print(json.dumps({"map": world.name, "seed": cfg["seed"], "vehicle": index,
                                  "planner": planner, "budget": label, **r}), flush=True)


def run_worker(cfg: dict) -> list[dict]:
    """A worker in a fresh process (fresh OMPL seed); stderr shown only if it failed."""
    proc = subprocess.run([sys.executable, __file__, "--worker", json.dumps(cfg)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        sys.stderr.write(proc.stderr[-2000:])
    return [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("{")]


# ---------------------------------------------------------------- ours and the table


def ours(world, seed: int, algorithm: str) -> list[dict]:
    """plan_routes on the whole map: per vehicle a row for the trajectory (valid: the plan's
    FCL check) and one for the waypoint route (valid: first_hit); time = planning time / n."""
    import numpy as np

    from planner import plan_routes
    from planner.grid import length
    from planner.problem import ObstacleArrays

    obstacles = ObstacleArrays(world, world.radius)
    plan = plan_routes(world, seed=seed, algorithm=algorithm)
    per = plan.planning_time / len(plan.vehicles)
    rows = []
    for i, v in enumerate(plan.vehicles):
        row = {"map": world.name, "seed": seed, "vehicle": i, "budget": "-", "time": per}
        rows.append({**row, "planner": algorithm, "length": v.length, "valid": bool(v.collision_free)})
        w = v.waypoints
        route_ok = not np.isfinite(obstacles.first_hit(w[:-1], w[1:])).any()
        rows.append({**row, "planner": f"{algorithm} route", "length": length(w), "valid": route_ok})
    return rows


def summarise(rows: list[dict], refs: dict, per_vehicle: bool) -> list[tuple]:
    """Per map and planner (and vehicle): median time, mean and best length / reference
    over the valid runs, success share."""
    groups = defaultdict(list)
    for r in rows:
        key = (r["map"], r["planner"], r["budget"]) + ((r["vehicle"],) if per_vehicle else ())
        groups[key].append(r)
    out = []
    for key, rs in groups.items():
        by_vehicle = defaultdict(list)
        for r in rs:
            if r["valid"]:
                by_vehicle[r["vehicle"]].append(r["length"] / refs[r["map"], r["vehicle"]])
        # mean over vehicles of each vehicle's mean (best) over seeds; none unless every
        # vehicle has a valid run (a mean over the easy vehicles alone would flatter)
        complete = len(by_vehicle) == len({r["vehicle"] for r in rs})
        mean = statistics.fmean(statistics.fmean(v) for v in by_vehicle.values()) if complete else None
        best = statistics.fmean(min(v) for v in by_vehicle.values()) if complete else None
        share = sum(r["valid"] for r in rs) / len(rs)
        out.append((*key, statistics.median(r["time"] for r in rs), mean, best, share))
    return out


def _num(x: float | None) -> str:
    return f"{x:7.4f}" if x is not None else "      -"


def print_table(summary: list[tuple], per_vehicle: bool) -> None:
    order = {m: i for i, m in enumerate(MAPS)}
    head = f"{'map':6} {'planner':20} {'budget':8}" + (" veh" if per_vehicle else "")
    print(f"{head} {'time[s]':>8} {'mean':>7} {'best':>7} {'success':>8}")
    budgets = {"-": 0, "ours": 1}

    def key(r: tuple) -> tuple:
        return order.get(r[0], 99), budgets.get(r[2], 2), r[2], r[1], r[3:-4]

    for row in sorted(summary, key=key):
        m, planner, budget = row[:3]
        veh = f" {row[3] + 1:3d}" if per_vehicle else ""
        t, mean, best, share = row[-4:]
        print(f"{m:6} {planner:20} {budget:8}{veh} {t:8.3f} {_num(mean)} {_num(best)} {share:8.0%}")
    print("mean/best: length / reference; mean over vehicles of each vehicle's mean/best over its "
          "valid runs ('-': some vehicle never valid). success: valid runs. time: per vehicle, median.\n"
          "hssa/ssa: the flown quintic trajectory, '... route': its waypoint polyline; OMPL: its polyline.")


def _reference(world, i: int, reference_length) -> float:
    """study.reference's length, or where its uniform grid misses the passage (a narrow
    window in a big map: benchmarks/worlds.py) the adaptive seed search's polished path."""
    try:
        return reference_length(world, i)
    except ValueError:
        from planner import grid

        v = world.vehicles[i]
        return grid.length(grid.shortest_path(world, v.start, v.goal, world.radius, refine=True))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0].replace("\n", " "))
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="2 seeds")
    ap.add_argument("--maps", nargs="+", default=list(MAPS))
    ap.add_argument("--per-vehicle", action="store_true", help="one row per vehicle too")
    ap.add_argument("--save", type=Path, help="write the raw runs as JSON lines")
    ap.add_argument("--load", type=Path, help="only print the tables of runs saved with --save")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        worker(json.loads(args.worker))
        return 0
    if args.load:
        saved = [json.loads(line) for line in args.load.read_text().splitlines()]
        refs = {(r["map"], r["vehicle"]): r["reference"] for r in saved}
        report(saved, refs, args.per_vehicle)
        return 0
    try:
        import ompl  # noqa: F401
    except ImportError:
        print(INSTALL_HINT)
        return 0
    from missions import load_map
    from study.reference import reference_length

    seeds = range(2 if args.quick else args.seeds)
    rows: list[dict] = []
    refs: dict[tuple[str, int], float] = {}
    t_all = time.perf_counter()
    for name in args.maps:
        world = load_map(name)
        for i in range(len(world.vehicles)):
            refs[world.name, i] = _reference(world, i, reference_length)
        for seed in seeds:
            mine = ours(world, seed, "hssa")
            rows += mine + ours(world, seed, "ssa")
            budgets = {"ours": max(mine[0]["time"], 1e-3), f"{FIXED_BUDGET:g} s": FIXED_BUDGET}
            rows += run_worker({"map": name, "seed": seed, "budgets": budgets})
        print(f"# {name} done ({time.perf_counter() - t_all:.0f} s)", file=sys.stderr, flush=True)
    print("references: " + ", ".join(f"{m} v{i + 1} {L:.4f}" for (m, i), L in refs.items()))
    print(f"seeds: {list(seeds)}; wall clock {time.perf_counter() - t_all:.0f} s")
    if args.save:
        args.save.write_text("".join(json.dumps({**r, "reference": refs[r["map"], r["vehicle"]]}) + "\n"
                                     for r in rows))
    report(rows, refs, args.per_vehicle)
    return 0


def report(rows: list[dict], refs: dict, per_vehicle: bool) -> None:
    shorter = sum(r["valid"] and r["length"] < refs[r["map"], r["vehicle"]] - 1e-9 for r in rows)
    print(f"valid runs shorter than their reference: {shorter} of {sum(r['valid'] for r in rows)}")
    print_table(summarise(rows, refs, per_vehicle=False), per_vehicle=False)
    if per_vehicle:
        print()
        print_table(summarise(rows, refs, per_vehicle=True), per_vehicle=True)


if __name__ == "__main__":
    sys.exit(main())
