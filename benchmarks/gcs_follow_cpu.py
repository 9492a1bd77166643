"""Benchmark: the ground station's CPU while it follows a flight. One map2 flight in memory (the
simulator in a thread, tests/peers/memory_sim.py, as the re-planning review tests fly it) with a
Replanner; the main thread's CPU (time.thread_time: the telemetry loop, the detection, the
commands; not the planning process) from the start commands to the end of the flight, the
simulator thread's meanwhile, then the flight report's. Not a timed test.

    python benchmarks/gcs_follow_cpu.py [--speedup 40] [--scenario NAME|-] [--repeats 5]
                                        [--trees /work/main,.]

Side by side (--trees): each flight is flown by each source tree in turn (a process of its own
with that tree first on the path), so both see the same load; medians per tree and their ratio.
Also prints each tree's re-plan lines and flight table of its last flight, to compare by eye.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path


def _thread_cpu(tid: int) -> float:
    """[s] CPU of thread `tid` of this process so far (/proc)."""
    with open(f"/proc/self/task/{tid}/stat") as f:
        fields = f.read().rpartition(")")[2].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def child(speedup: float, scenario: str | None) -> None:
    import copy
    import io
    import threading
    import time

    tree = Path(os.environ.get("TREE", "."))
    sys.path[:0] = [str(tree), str(tree / "tests" / "peers")]
    from memory_sim import memory_sim

    from gcs import link
    from gcs.flight_report import analyse, format_table
    from gcs.fly import fly
    from gcs.mission_build import build_missions
    from gcs.mission_protocol import MissionClient, upload_all
    from gcs.replanning import Replanner
    from missions import load_map, load_scenario
    from planner import plan_routes

    world = load_map("map2")
    plan = plan_routes(world, seed=0)
    ms = copy.deepcopy(build_missions(world, plan))
    datagrams = [0]
    recv = link.VehicleLink._read

    def counted(self):
        out = recv(self)
        datagrams[0] += len(out)
        return out

    link.VehicleLink._read = counted
    out, err = io.StringIO(), io.StringIO()
    with memory_sim("map2", speedup=speedup, scenario=scenario) as links:
        for lk in links:
            lk.wait_heartbeat(5.0)
        assert all(o.ok for o in upload_all([MissionClient(lk) for lk in links],
                                            [lk.dialect.mission(m.items)
                                             for lk, m in zip(links, ms.missions)]))
        replanner = Replanner(world, plan, ms, links, out=out, err=err,
                              scenario=load_scenario(scenario, world) if scenario else None)
        datagrams[0] = 0
        sim = next(t for t in threading.enumerate() if t.name == "memory-sim")
        s0, c0, w0 = _thread_cpu(sim.native_id), time.thread_time(), time.monotonic()
        flight = fly(links, ms.missions, world.embedded(), replanner=replanner)
        s1, c1, w1 = _thread_cpu(sim.native_id), time.thread_time(), time.monotonic()
    report = analyse(flight, ms, replanner.flown_plan(), world)
    c2 = time.thread_time()
    print(json.dumps(dict(fly=c1 - c0, sim=s1 - s0, wall=w1 - w0, report=c2 - c1,
                          messages=datagrams[0],
                          ok=report.ok, replans=len(replanner.records),
                          text=out.getvalue() + err.getvalue() + format_table(report))))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0].replace("\n", " "))
    ap.add_argument("--speedup", type=float, default=40)
    ap.add_argument("--scenario", default="-", help="a scenario name or file; - for none")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--trees", default=".", help="source trees, comma-separated")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    scenario = None if args.scenario == "-" else args.scenario
    if args.child:
        child(args.speedup, scenario)
        return 0
    trees = [str(Path(t).resolve()) for t in args.trees.split(",")]
    runs: dict[str, list[dict]] = {t: [] for t in trees}
    for _ in range(args.repeats):
        for tree in trees:
            env = dict(os.environ, TREE=tree,  # (the tree first: a tree of gcs/ alone works)
                       PYTHONPATH=os.pathsep.join([tree, os.environ.get("PYTHONPATH", "")]))
            p = subprocess.run([sys.executable, __file__, "--child", "--speedup",
                                str(args.speedup), "--scenario", args.scenario],
                               capture_output=True, text=True, env=env, cwd=tree)
            if p.returncode:
                print(f"{tree}: exit {p.returncode}: {p.stderr.strip()[-2000:]}",
                      file=sys.stderr)
                continue
            runs[tree].append(json.loads(p.stdout.strip().splitlines()[-1]))
    load = os.getloadavg()[0]
    print(f"map2 in memory at speedup {args.speedup:g}, scenario {args.scenario},"
          f" {args.repeats} flights per tree (load {load:.1f})")
    base = None
    for tree, rs in runs.items():
        if not rs:
            continue
        fly_cpu = statistics.median(r["fly"] for r in rs)
        base = base or fly_cpu
        print(f"{tree}: main thread CPU in flight median {fly_cpu:.3f} s"
              f" (min {min(r['fly'] for r in rs):.3f}; {fly_cpu / base:.2f} x the first tree),"
              f" simulator thread {statistics.median(r['sim'] for r in rs):.3f} s,"
              f" report {statistics.median(r['report'] for r in rs):.3f} s, messages"
              f" {statistics.median(r['messages'] for r in rs):.0f}, wall"
              f" {statistics.median(r['wall'] for r in rs):.2f} s, ok"
              f" {sum(r['ok'] for r in rs)}/{len(rs)}, re-plans {[r['replans'] for r in rs]}")
    for tree, rs in runs.items():
        if rs:
            print(f"--- {tree}, last flight:\n{rs[-1]['text']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
