"""Planning latency of a re-plan in flight (issue 16, planner side): from the event (a pop-up
box, a moving sphere, a lost vehicle) to a verified new plan, i.e. planner.replan.assess then
planner.replan.replan, for 5 vehicles (map 2) and 50 vehicles (a random cluttered world,
benchmarks/worlds.py). The targets for the whole chain event -> verified missions on the
vehicles are 0.5 s and 3 s; planning is one part of it.

Each scenario runs --repeats times in this process (the compiled kernels loaded, the graph
of the changed world built anew every time, as in flight); prints per scenario the vehicles
re-planned, the median, min and max wall time of assess + replan, the median CPU time of
the process over it (threads included: on a loaded machine the closer figure to an idle
one's wall time), and whether every re-plan was safe (Replanned.ok, checked by replan
itself with FCL and exact closest approaches). The machine's load average goes to stderr.

    python benchmarks/replan_plan.py [--repeats 5] [--only map2|world]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from worlds import make_world  # noqa: E402

from missions import Ball, Box, load_map  # noqa: E402
from planner import plan_routes  # noqa: E402
from planner.checks import positions_at  # noqa: E402
from planner.replan import Hazards, MovingObstacle, assess, replan  # noqa: E402

BIG = ("boxes", 40, 60, 50)  # class, size, obstacles, vehicles


def where(plan, t: float) -> dict:
    return {v.id: positions_at(np.array([t]), *v.track)[0] for v in plan.vehicles}


def map2_events(plan):
    """(name, now, hazards, gone): the test suite's map 2 scenarios."""
    ball = Ball(center=[8.0, 6.58, 3.0], radius=0.5, name="ball")
    return [
        ("pop-up box", 5.0, Hazards(static=(Box(lo=[7.5, 2.5, 0], hi=[8.5, 5, 6], name="popup"),)), ()),
        ("moving sphere", 10.0, Hazards(moving=(MovingObstacle(ball, np.array([0, -0.3, 0]), 10.0),)), ()),
        ("lost vehicle", 12.0, Hazards(), (3,)),
    ]


def world_events(world, plan):
    """A box popped up where vehicle 1 will be in 6 s, a ball meeting vehicle 2 where it will
    be in 12 s, the vehicle lost that another one's remaining track passes closest, a 6 x 6
    column popped up where most remaining routes cross it (and no vehicle is): each at 30 % of
    vehicle 1's flight."""
    v1, v2 = plan.vehicles[0], plan.vehicles[1]
    now = 0.3 * float(v1.t[-1])
    pos = where(plan, now)

    def nearest_pass(v):  # how close another vehicle's remaining track comes to v's position
        return min(np.linalg.norm(o.xyz[o.t >= now] - pos[v.id], axis=1).min(initial=np.inf)
                   for o in plan.vehicles if o is not v)

    lost = min(plan.vehicles, key=nearest_pass).id
    ahead = positions_at(np.array([now + 6.0]), *v1.track)[0]
    later = positions_at(np.array([now + 12.0]), *v2.track)[0]
    ball = Ball(center=later - [3.0, 0.0, 0.0], radius=0.6, name="ball")
    block = max((Box(lo=np.r_[c - 3.0, world.lo[2]], hi=np.r_[c + 3.0, world.hi[2]], name="block")
                 for c in np.stack(np.meshgrid(*[np.linspace(lo + 6, hi - 6, 7) for lo, hi in
                                                 zip(world.lo[:2], world.hi[:2])]), -1).reshape(-1, 2)),
                key=lambda b: crossed(plan, now, pos, b))
    return [
        ("pop-up box", now, Hazards(static=(Box(lo=ahead - 0.5, hi=ahead + 0.5, name="popup"),)), ()),
        ("moving sphere", now, Hazards(moving=(MovingObstacle(ball, np.array([0.25, 0, 0]), now),)), ()),
        ("lost vehicle", now, Hazards(), (lost,)),
        ("pop-up column", now, Hazards(static=(block,)), ()),
    ]


def crossed(plan, now: float, pos: dict, box: Box) -> int:
    """How many remaining routes enter the box (grown by 0.5), -1 if a vehicle or a goal is
    in it (no re-plan could be safe)."""
    def inside(p):
        return np.all((p >= box.lo - 0.5) & (p <= box.hi + 0.5), axis=-1)

    if any(inside(p) for p in [*pos.values(), *(np.array(v.goal) for v in plan.vehicles)]):
        return -1
    return sum(bool(inside(v.xyz[v.t >= now]).any()) for v in plan.vehicles)


def run(label: str, world, plan, events, repeats: int) -> list[float]:
    medians = []
    for name, now, hazards, gone in events:
        pos = where(plan, now)
        times, cpu, ok, touched = [], [], True, ()
        for _ in range(repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            conflicts = assess(world, plan, now=now, hazards=hazards, gone=frozenset(gone), positions=pos)
            r = replan(world, plan, now=now, resume_at=now + 0.5, positions=pos,
                       replan_ids=[c.vehicle for c in conflicts], hazards=hazards, gone=frozenset(gone))
            times.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
            ok, touched = ok and r.ok, r.replanned
        med = statistics.median(times)
        medians.append(med)
        print(f"{label:<30} {name:<14} re-planned {len(touched):>2} {str(list(touched)):<14}"
              f" median {med:6.3f} s (min {min(times):.3f}, max {max(times):.3f}),"
              f" cpu {statistics.median(cpu):.3f} s  {'ok' if ok else 'NOT OK'}", flush=True)
    return medians


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0].replace("\n", " "))
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--only", choices=("map2", "world"))
    a = ap.parse_args(argv)
    print(f"(load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)", file=sys.stderr)
    if a.only != "world":
        world = load_map("map2")
        plan = plan_routes(world, seed=0)
        run("map2 (5 vehicles)", world, plan, map2_events(plan), a.repeats)
    if a.only != "map2":
        world = make_world(*BIG[:1], size=BIG[1], obstacles=BIG[2], vehicles=BIG[3], seed=0)
        t0 = time.perf_counter()
        plan = plan_routes(world, seed=0)
        print(f"({world.name}: planned in {time.perf_counter() - t0:.1f} s, ok={plan.ok})", file=sys.stderr)
        run(f"{world.name} ({BIG[3]} vehicles)", world, plan, world_events(world, plan), a.repeats)
    return 0


if __name__ == "__main__":
    sys.exit(main())
