"""Planning benchmark (issue 2): every map, the paper's two settings, several seeds, hybrid and
faithful SSA side by side in one run.

Prints per map, algorithm and setting: median planning time for the whole map, mean and best
trajectory length / reference per vehicle, the route (optimizer polyline) length / reference,
and the share of seeds whose plan is collision-free and separated.

    python benchmarks/plan_maps.py [--seeds 10] [--maps map1,map2] [--algorithms hssa,ssa]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np

from missions import load_map
from planner import plan_routes
from planner.grid import length

SETTINGS = ((20, 25), (25, 40))  # (population, iterations), the paper's Tables 7-10


def references(world) -> list[float]:
    try:
        from study.reference import reference_length
    except ImportError:  # reference module not there: the grid search, refined
        from planner import grid

        h = grid.cell_size(world, 150_000)
        return [length(grid.shortest_path(world, v.start, v.goal, world.radius, h=h, refine=True))
                for v in world.vehicles]
    return [reference_length(world, i) for i in range(len(world.vehicles))]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0].replace("\n", " "))
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--maps", default="map1,map2,map3,map4,map2d,rocks")
    ap.add_argument("--algorithms", default="hssa,ssa")
    args = ap.parse_args(argv)
    print(f"{'map':6} {'alg':5} {'pop/it':7} {'median s':>8} {'ok':>5}  "
          f"{'traj/ref mean (best) per vehicle':<60} {'route/ref':>9}")
    summary = {}
    for name in args.maps.split(","):
        world = load_map(name)
        t0 = time.perf_counter()
        refs = np.array(references(world))
        print(f"# {name}: reference lengths {np.round(refs, 4).tolist()} ({time.perf_counter() - t0:.1f} s)",
              file=sys.stderr, flush=True)
        for alg in args.algorithms.split(","):
            for pop, iters in SETTINGS:
                times, ok, traj, route = [], 0, [], []
                for seed in range(args.seeds):
                    plan = plan_routes(world, algorithm=alg, seed=seed, pop=pop, iters=iters)
                    times.append(plan.planning_time)
                    ok += plan.ok
                    traj.append([v.length for v in plan.vehicles])
                    route.append([length(v.waypoints) for v in plan.vehicles])
                traj = np.array(traj) / refs
                route = np.array(route) / refs
                per_vehicle = " ".join(f"{m:.3f}({b:.3f})" for m, b in zip(traj.mean(0), traj.min(0)))
                med = statistics.median(times)
                print(f"{name:6} {alg:5} {pop:3}/{iters:<3} {med:8.3f} {ok:2}/{args.seeds:<2}  "
                      f"{per_vehicle:<60} {route.mean():9.3f}", flush=True)
                summary[(name, alg, pop, iters)] = (med, ok / args.seeds, traj.mean())
    print("\nmean trajectory length / reference over all vehicles and seeds:")
    for alg in args.algorithms.split(","):
        rows = [v for k, v in summary.items() if k[1] == alg]
        print(f"  {alg}: {np.mean([r[2] for r in rows]):.4f}; success "
              f"{np.mean([r[1] for r in rows]) * 100:.0f} %; median planning time per map "
              f"{statistics.median([r[0] for r in rows]):.3f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
