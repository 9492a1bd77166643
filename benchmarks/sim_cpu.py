"""CPU share of one `sim serve` process simulating N vehicles in real time (speedup 1) at
10 Hz telemetry, all of them flying (AUTO, back-and-forth missions), at N = 5, 50, 100.
Target: 100 vehicles under 50 % of one core. Also checks the telemetry kept its rate.
With --flat TREES: the `sim serve` process of each tree (map2, 5 vehicles, UDP) run flat out,
flying and standing, rounds interleaved: its steps (sim time / 0.02 s) per CPU second.

    python benchmarks/sim_cpu.py [--counts 5,50,100] [--seconds 10]
    python benchmarks/sim_cpu.py --flat /work/main,. [--seconds 5] [--rounds 3]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import sim_fleet

import missions


def measure(n: int, seconds: float, tmp: Path) -> dict:
    path = sim_fleet.fleet_map(n, tmp / f"fleet{n}.toml")
    world = missions.load_map(str(path)).embedded()
    proc, conns = sim_fleet.start(path, n, "--speedup", "1", "--rate", "10")
    try:
        sim_fleet.prepare(world, conns)
        sim_fleet.mission_start(conns)
        sim_fleet.drain(conns, 1.0)  # settle
        c0, t0 = sim_fleet.cpu_seconds(proc.pid), time.monotonic()
        stats = sim_fleet.drain(conns, seconds)
        c1, t1 = sim_fleet.cpu_seconds(proc.pid), time.monotonic()
    finally:
        sim_fleet.stop(proc, conns)
    rates = [s["gpi"] / (t1 - t0) for s in stats.values()]
    return {"n": n, "cpu": (c1 - c0) / (t1 - t0), "gpi_min": min(rates),
            "gpi_mean": sum(rates) / len(rates),
            "datagrams": sum(s["datagrams"] for s in stats.values()) / (t1 - t0),
            "flying": sum(len(s["lons"]) > 10 for s in stats.values())}


def flat(tree: Path, fly: bool, seconds: float) -> float:
    """Steps per CPU second of `tree`'s `sim serve` running flat out (5 vehicles, map2)."""
    sim_fleet.ROOT = tree  # the process runs `python -m sim` there
    proc, conns = sim_fleet.start("map2", 5, "--speedup", "1e6", "--rate", "10")
    try:
        if fly:
            sim_fleet.prepare(missions.load_map("map2"), conns, legs=400)
            sim_fleet.mission_start(conns)
        sim_fleet.drain(conns, 0.5)
        c0 = sim_fleet.cpu_seconds(proc.pid)
        stats = sim_fleet.drain(conns, seconds)
        cpu = sim_fleet.cpu_seconds(proc.pid) - c0
    finally:
        sim_fleet.stop(proc, conns)
    steps = min(s["ms1"] - s["ms0"] for s in stats.values()) / 1000 / 0.02
    return steps / cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--counts", default="5,50,100")
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--flat", default=None, help="comma-separated trees")
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    if args.flat:
        trees = [Path(t).resolve() for t in args.flat.split(",")]
        res: dict = {}
        for _ in range(args.rounds):
            for mode in ("fly", "stand"):
                for t in trees:
                    res.setdefault((t, mode), []).append(flat(t, mode == "fly", args.seconds))
        print(f"sim serve flat out, map2, 5 vehicles, {args.rounds} rounds of {args.seconds:g} s:"
              " steps per CPU second, median and best")
        for mode in ("fly", "stand"):
            base = res[(trees[0], mode)]
            for t in trees:
                r = res[(t, mode)]
                print(f"{str(t):<28} {mode:<6} {statistics.median(r):>7.0f}"
                      f" {statistics.median(r) / statistics.median(base):>5.2f}"
                      f" {max(r):>7.0f} {max(r) / max(base):>5.2f}", flush=True)
        return
    print(f"{'vehicles':>8} {'CPU % of a core':>16} {'GPI Hz min/mean':>16} {'datagrams/s':>12}"
          f" {'flying':>7}")
    with tempfile.TemporaryDirectory() as d:
        for n in (int(x) for x in args.counts.split(",")):
            r = measure(n, args.seconds, Path(d))
            print(f"{r['n']:>8} {100 * r['cpu']:>15.1f}% {r['gpi_min']:>7.1f}/{r['gpi_mean']:<8.1f}"
                  f" {r['datagrams']:>12.0f} {r['flying']:>3}/{r['n']}", flush=True)


if __name__ == "__main__":
    main()
