"""Re-planning in flight (issue 16): latency from the event to verified new missions, and the
share of random scenarios flown without a breach.

    python benchmarks/replan_latency.py [--runs N] [--random N] [--speedup S] [--skip-50]
                                        [--trees BEFORE,AFTER]

Each run is `gcs plan-and-upload --fly --scenario FILE` with the embedded simulator (real
processes, real UDP), the latency read from its report line ("re-plan 1 ... verified in X s
(event to verified missions)"):
  - 5 vehicles: map 2 with the shipped pop-up (map2-popup, across every route), plan seeds
    0..N-1; target 0.5 s;
  - 50 vehicles: a random world (benchmarks/worlds.py boxes, 40 units, 30 boxes, 50
    vehicles) with a pop-up box across one route (benchmarks/scenarios.py); target 3 s;
  - breaches: N seeded random scenarios (pop-up, drifting sphere, lost vehicle, slowed
    vehicle in turn) on random 4-vehicle worlds, each checked from the simulator's flight log
    (tests/peers/flight_checks.py): clearance to every obstacle (the map's and the
    scenario's, where they were) and separation at every instant.
Prints medians (and the machine's load, which the latency follows: the re-plan is CPU-bound).

Side by side (--trees /work/main,.): every flight is flown by each source tree in turn (`python
-m gcs` of that tree, in a process of its own), the same worlds and scenarios, so that both
see the same load; a median per tree.
"""

from __future__ import annotations

import argparse
import io
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "peers"))
sys.path.insert(0, str(ROOT / "benchmarks"))

from flight_checks import check_flight  # noqa: E402
from scenarios import KINDS, scenario_toml  # noqa: E402
from worlds import make_world, to_toml  # noqa: E402

from gcs.cli import Env, main  # noqa: E402
from planner import plan_routes  # noqa: E402

LINE = re.compile(r"re-plan \d+ at t=[\d.]+ s: .*?; re-planned ([\d, ]+); verified in ([\d.]+) s"
                  r" \(event to verified missions; planning ([\d.]+) s\)")


def fly(map_arg: str, scenario: str, *, seed: int, speedup: float, log: Path,
        tree: str | None = None) -> tuple[int, str]:
    """One flight: this tree's gcs in this process, or `tree`'s in a process of its own."""
    argv = ["plan-and-upload", "--map", map_arg, "--fly", "--seed", str(seed), "--speedup",
            f"{speedup:g}", "--scenario", scenario, "--sim-log", str(log), "--no-rrd"]
    if tree is not None:
        p = subprocess.run([sys.executable, "-m", "gcs", *argv], cwd=tree, capture_output=True,
                           text=True, env={**os.environ, "PYTHONPATH": tree})
        return p.returncode, p.stdout + p.stderr
    out, err = io.StringIO(), io.StringIO()
    code = main(argv, Env(stdout=out, stderr=err))
    return code, out.getvalue() + err.getvalue()


def latencies(text: str) -> list[tuple[int, float, float]]:
    """(vehicles re-planned, latency [s], of which planning [s]) per re-plan reported."""
    return [(len(ids.split(",")), float(s), float(p)) for ids, s, p in LINE.findall(text)]


def run_latency(label: str, cases, speedup: float, target: float, trees) -> None:
    # the event's latency is its first re-plan's; later ones in the same flight (a vehicle
    # found late after resuming) are counted, not averaged in
    got = {t: ([], [], [0]) for t in trees}
    for map_arg, scenario, seed in cases:
        for tree in trees:
            lat_, planning, later = got[tree]
            with tempfile.TemporaryDirectory() as d:
                code, text = fly(map_arg, scenario, seed=seed, speedup=speedup,
                                 log=Path(d) / "log.jsonl", tree=tree)
            lat = latencies(text)
            if lat:
                lat_.append(lat[0][1])
                planning.append(lat[0][2])
                later[0] += len(lat) - 1
            print(f"  {label}{_named(tree)} seed {seed}: exit {code}, re-plans {lat}",
                  file=sys.stderr)
    for tree, (lat_, planning, later) in got.items():
        if lat_:
            med = statistics.median(lat_)
            print(f"{label}{_named(tree)}: median event-to-verified latency {med:.2f} s over"
                  f" {len(lat_)} events ({', '.join(f'{x:.2f}' for x in lat_)}; target"
                  f" {target:g} s: {'met' if med < target else 'NOT met'}), of which planning"
                  f" (planner.replan) {statistics.median(planning):.2f} s; {later[0]} later"
                  " re-plans in the same flights")
        else:
            print(f"{label}{_named(tree)}: no re-plan was verified")


def _named(tree: str | None) -> str:
    return "" if tree is None else f" [{tree}]"


def random_world_case(d: Path, seed: int, *, vehicles: int, size: float, obstacles: int,
                      kind: str) -> tuple[str, str, object]:
    world = make_world("boxes", size=size, obstacles=obstacles, vehicles=vehicles, seed=seed)
    (d / f"world{seed}.toml").write_text(to_toml(world))
    plan = plan_routes(world, seed=0)
    (d / f"{kind}{seed}.toml").write_text(scenario_toml(kind, world, plan, seed))
    return str(d / f"world{seed}.toml"), str(d / f"{kind}{seed}.toml"), world


def main_(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=3, help="latency runs per team (default 3)")
    ap.add_argument("--random", type=int, default=8,
                    help="random scenarios for the breach share (default 8)")
    ap.add_argument("--speedup", type=float, default=10.0, help="simulator (default 10)")
    ap.add_argument("--skip-50", action="store_true", help="no 50-vehicle runs")
    ap.add_argument("--trees", default="",
                    help="BEFORE,AFTER: source trees flown side by side (see the docstring)")
    a = ap.parse_args(argv)
    trees = [str(Path(t).resolve()) for t in a.trees.split(",")] if a.trees else [None]
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores, speedup"
          f" {a.speedup:g}")
    run_latency("5 vehicles (map 2, pop-up)", [("map2", "map2-popup", s) for s in range(a.runs)],
                a.speedup, 0.5, trees)
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        if not a.skip_50:
            cases = []
            for s in range(a.runs):
                w, sc, _ = random_world_case(d, s, vehicles=50, size=40, obstacles=30,
                                             kind="popup")
                cases.append((w, sc, 0))
            run_latency("50 vehicles (random world, pop-up)", cases, a.speedup, 3.0, trees)
        clean, t0 = dict.fromkeys(trees, 0), time.monotonic()
        for s in range(a.random):
            kind = KINDS[s % len(KINDS)]
            w, sc, world = random_world_case(d, 100 + s, vehicles=4, size=16, obstacles=12,
                                             kind=kind)
            for tree in trees:
                code, text = fly(w, sc, seed=0, speedup=a.speedup, log=d / "log.jsonl",
                                 tree=tree)
                bad = check_flight(d / "log.jsonl", world).violations(world.radius,
                                                                       world.separation)
                clean[tree] += not bad
                print(f"  random {kind} {s}{_named(tree)}: exit {code},"
                      f" {'no breach' if not bad else bad}", file=sys.stderr)
        for tree in trees:
            print(f"random scenarios flown with no breach{_named(tree)}: {clean[tree]} of"
                  f" {a.random} ({100 * clean[tree] / max(a.random, 1):.0f} %),"
                  f" {time.monotonic() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main_())
