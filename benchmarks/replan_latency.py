"""Re-planning in flight (issue 16): latency from the event to verified new missions, and the
share of random scenarios flown without a breach.

    python benchmarks/replan_latency.py [--runs N] [--random N] [--speedup S] [--skip-50]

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
"""

from __future__ import annotations

import argparse
import io
import os
import re
import statistics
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


def fly(map_arg: str, scenario: str, *, seed: int, speedup: float, log: Path) -> tuple[int, str]:
    out, err = io.StringIO(), io.StringIO()
    code = main(["plan-and-upload", "--map", map_arg, "--fly", "--seed", str(seed),
                 "--speedup", f"{speedup:g}", "--scenario", scenario, "--sim-log", str(log),
                 "--no-rrd"], Env(stdout=out, stderr=err))
    return code, out.getvalue() + err.getvalue()


def latencies(text: str) -> list[tuple[int, float, float]]:
    """(vehicles re-planned, latency [s], of which planning [s]) per re-plan reported."""
    return [(len(ids.split(",")), float(s), float(p)) for ids, s, p in LINE.findall(text)]


def run_latency(label: str, cases, speedup: float, target: float) -> None:
    # the event's latency is its first re-plan's; later ones in the same flight (a vehicle
    # found late after resuming) are counted, not averaged in
    got, planning, later = [], [], 0
    for map_arg, scenario, seed in cases:
        with tempfile.TemporaryDirectory() as d:
            code, text = fly(map_arg, scenario, seed=seed, speedup=speedup,
                             log=Path(d) / "log.jsonl")
        lat = latencies(text)
        if lat:
            got.append(lat[0][1])
            planning.append(lat[0][2])
            later += len(lat) - 1
        print(f"  {label} seed {seed}: exit {code}, re-plans {lat}", file=sys.stderr)
    if got:
        med = statistics.median(got)
        print(f"{label}: median event-to-verified latency {med:.2f} s over {len(got)} events"
              f" (target {target:g} s: {'met' if med < target else 'NOT met'}), of which"
              f" planning (planner.replan) {statistics.median(planning):.2f} s; {later} later"
              " re-plans in the same flights")
    else:
        print(f"{label}: no re-plan was verified")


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
    a = ap.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores, speedup"
          f" {a.speedup:g}")
    run_latency("5 vehicles (map 2, pop-up)", [("map2", "map2-popup", s) for s in range(a.runs)],
                a.speedup, 0.5)
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        if not a.skip_50:
            cases = []
            for s in range(a.runs):
                w, sc, _ = random_world_case(d, s, vehicles=50, size=40, obstacles=30,
                                             kind="popup")
                cases.append((w, sc, 0))
            run_latency("50 vehicles (random world, pop-up)", cases, a.speedup, 3.0)
        clean, t0 = 0, time.monotonic()
        for s in range(a.random):
            kind = KINDS[s % len(KINDS)]
            w, sc, world = random_world_case(d, 100 + s, vehicles=4, size=16, obstacles=12,
                                             kind=kind)
            code, text = fly(w, sc, seed=0, speedup=a.speedup, log=d / "log.jsonl")
            bad = check_flight(d / "log.jsonl", world).violations(world.radius,
                                                                   world.separation)
            clean += not bad
            print(f"  random {kind} {s}: exit {code}, {'no breach' if not bad else bad}",
                  file=sys.stderr)
        print(f"random scenarios flown with no breach: {clean} of {a.random}"
              f" ({100 * clean / max(a.random, 1):.0f} %), {time.monotonic() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main_())
