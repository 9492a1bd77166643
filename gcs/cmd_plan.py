"""`gcs plan`: plan every vehicle of a map, print the table, write the plan file and the
Rerun recording."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from missions import MapError, World, check_plannable, load_map
from missions.loader import MAX_EXTENT, MIN_SEPARATION
from planner import Plan, plan_routes, save_plan
from planner.multi import DELAYS, MAX_TRAFFIC_DT, SEPARATION_MARGIN
from planner.optimizers import ALGORITHMS
from planner.plan import MAX_SPEED

from .cli import Env, ExitStatus
from .options import number, output_file
from .recording_writer import RecordingWriter, trace

MAX_EVALUATIONS = 1_000_000  # pop x iters per vehicle (the paper's largest: 150 x 500)
MAX_TRAFFIC_SAMPLES = 1_000_000  # other vehicles x time steps of the separation grid (~40 s here)


def add_planning_arguments(p: argparse.ArgumentParser) -> None:
    """The options every planning command shares (also used by plan-and-upload)."""
    p.add_argument("--map", required=True,
                   help="shipped map name (map1..map4, map2d, rocks) or path to a .toml")
    p.add_argument("--seed", type=number(lo=0, hi=2**63 - 1, integer=True), default=0,
                   help="random seed, >= 0: same seed, same plan (default 0)")
    p.add_argument("--pop", type=number(lo=1, hi=10_000, integer=True), default=25,
                   help="population size (default 25)")
    p.add_argument("--iters", type=number(lo=1, hi=100_000, integer=True), default=40,
                   help=f"iterations (default 40; pop x iters at most {MAX_EVALUATIONS:,})")
    p.add_argument("--algorithm", default="hssa", choices=sorted(ALGORITHMS),
                   help="optimizer (default hssa: hybrid SSA; ssa: the paper's)")
    p.add_argument("--waypoints", type=number(lo=1, hi=100, integer=True), default=6, dest="k",
                   help="K, intermediate waypoints per route (default 6; hssa may use more)")
    p.add_argument("--separation", type=number(lo=MIN_SEPARATION, hi=MAX_EXTENT), default=None,
                   help="minimum distance between vehicles [map units], at least twice the"
                        " vehicle radius (default: the map's)")
    p.add_argument("--speed", type=number(lo=0, hi=MAX_SPEED, lo_open=True), default=0.5,
                   help="cruise speed [map units/s] (default 0.5 = 5 m/s at 10 m/unit)")
    p.add_argument("--quiet", action="store_true", help="only errors: no progress, no tables")


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_planning_arguments(p)
    p.add_argument("--out", type=output_file, default=None,
                   help="plan file (default MAP-plan.json in the current directory)")
    p.add_argument("--rrd", type=output_file, default=None,
                   help="Rerun recording (default MAP-plan.rrd in the current directory)")


def check_planning_arguments(args) -> str | None:
    """What argparse cannot check alone: the evaluation budget."""
    if args.pop * args.iters > MAX_EVALUATIONS:
        return (f"--pop {args.pop} x --iters {args.iters} = {args.pop * args.iters:,} evaluations"
                f" per vehicle: at most {MAX_EVALUATIONS:,}")
    return None


def check_against_map(world: World, args, radius: float) -> str | None:
    """The options against the map: the separation against the radius (as the map file's
    own), and the size of the planner's space-time separation grid, refused up front."""
    sep = world.separation if args.separation is None else args.separation
    if sep < 2 * radius:
        return (f"--separation {sep:g} is less than twice the vehicle radius {radius:g}"
                f" of map {world.name}")
    # the grid planner.multi builds: every other vehicle at time steps of dt over a horizon
    # of at most twice the diagonal at cruise speed plus the longest departure delay
    diag = float(np.linalg.norm(world.hi - world.lo))
    dt = min(MAX_TRAFFIC_DT, sep * SEPARATION_MARGIN * (1 - 1 / SEPARATION_MARGIN) / args.speed)
    steps = (2 * diag / args.speed + max(DELAYS)) / dt
    samples = (len(world.vehicles) - 1) * steps
    if samples > MAX_TRAFFIC_SAMPLES:
        return (f"map {world.name} at --speed {args.speed:g} and separation {sep:g} needs a"
                f" separation grid of {samples:.3g} samples ({len(world.vehicles) - 1} other"
                f" vehicles x {steps:.3g} time steps): at most {MAX_TRAFFIC_SAMPLES:.3g}"
                " (raise --speed, or use a smaller map or fewer vehicles)")
    return None


def failures(plan: Plan, world: World | None = None) -> list[str]:
    """One line per problem of a plan: each vehicle that is not collision-free and why (the
    planner's reason, planner.multi.explain), each pair of vehicles that comes closer than
    the separation."""
    from planner.checks import min_separation

    lines = []
    for v in plan.vehicles:
        if v.collision_free:
            continue
        if v.failure:
            lines.append(f"vehicle {v.id}: {v.failure}")
        elif v.cost.gap > 0:
            lines.append(f"vehicle {v.id}: no collision-free route to its goal found (the best"
                         f" route runs into an obstacle {v.cost.gap:.3g} from the goal)")
        else:
            lines.append(f"vehicle {v.id}: its trajectory comes {v.clearance:.3g} from an"
                         f" obstacle, closer than the vehicle radius {plan.radius:g}")
    if not plan.separated:
        for a in range(len(plan.vehicles)):
            for b in range(a + 1, len(plan.vehicles)):
                va, vb = plan.vehicles[a], plan.vehicles[b]
                s = min_separation([va.track, vb.track], ids=[va.id, vb.id])
                if s.distance < plan.separation - 1e-9:
                    lines.append(f"vehicles {va.id} and {vb.id}: {s.distance:.3f} apart at"
                                 f" t={s.t:.1f} s (required {plan.separation:g})")
    return lines


def make_plan(args, env: Env, min_radius: float = 0.0) -> tuple[World, Plan] | ExitStatus:
    """Load the map and plan it, with progress on stderr; or an exit status after an error.
    `min_radius`: plan with at least this clearance (point-vehicle maps that will be flown)."""
    problem = check_planning_arguments(args)
    if problem:
        env.error(problem)
        return ExitStatus.BAD_INPUT
    try:
        world = load_map(args.map)
        check_plannable(world, args.map)
    except MapError as e:
        env.error(str(e))
        return ExitStatus.BAD_INPUT
    problem = check_against_map(world, args, max(world.radius, min_radius))
    if problem:
        env.error(problem)
        return ExitStatus.BAD_INPUT
    progress = None
    if not args.quiet:
        print(f"planning {world.name}: {len(world.vehicles)} vehicles, {args.algorithm} "
              f"pop {args.pop} x {args.iters} iterations, seed {args.seed}", file=env.stderr)

        def progress(msg: str) -> None:
            print(f"  {msg}", file=env.stderr, flush=True)

    plan = plan_routes(
        world, algorithm=args.algorithm, seed=args.seed, pop=args.pop, iters=args.iters,
        k=args.k, separation=args.separation, cruise_speed=args.speed, progress=progress,
        radius=max(world.radius, min_radius),
    )
    return world, plan


def format_table(plan: Plan) -> str:
    head = (f"{'uav':>3} {'cost':>8} {'fuel':>8} {'diverg':>6} {'gap':>6} {'length':>7} "
            f"{'turns':>5} {'clear':>6} {'delay':>5} {'free':>4}")
    rows = [head, "-" * len(head)]
    for v in plan.vehicles:
        rows.append(
            f"{v.id:>3} {v.cost.total:8.3f} {v.cost.fuel:8.3f} {v.cost.divergence:6.0f} "
            f"{v.cost.gap:6.3f} {v.length:7.3f} {v.turning_points:5d} {v.clearance:6.3f} "
            f"{v.departure_delay:5.1f} {'yes' if v.collision_free else 'NO':>4}"
        )
    if len(plan.vehicles) > 1:
        t, i, j = plan.min_separation_at
        rows.append(
            f"min pairwise separation {plan.min_separation:.3f} (uav{i}-uav{j} at t={t:.1f} s; "
            f"required {plan.separation:g}): {'ok' if plan.separated else 'VIOLATED'}"
        )
    rows.append(f"planning time {plan.planning_time:.3f} s; vehicle radius {plan.radius:g}")
    return "\n".join(rows)


def write_outputs(world: World, plan: Plan, out: str, rrd: str,
                  writer: RecordingWriter | None = None) -> None:
    """The plan file, then the recording (by `writer` if given: the plan file is written while
    it may still be importing rerun): if either cannot be written, neither is left behind (each
    is written to a temporary name and renamed). OSError names `out`/`rrd`."""
    try:
        save_plan(plan, out)
    except OSError as e:
        raise OSError(e.errno, e.strerror or str(e), out) from None
    trace("program: plan file written")
    try:
        if writer is None or not writer.write(rrd, world, plan):
            from .recording import write_plan_recording

            write_plan_recording(rrd, world, plan)
    except OSError as e:
        Path(out).unlink(missing_ok=True)
        raise OSError(e.errno, e.strerror or str(e), rrd) from None


def run(args, env: Env) -> ExitStatus:
    # the program (not a test calling main) forks its recording writer now, with numpy and
    # the planner imported: the writer imports only rerun, while this process plans
    writer = RecordingWriter() if env.program and RecordingWriter.worth_it() else None
    try:
        return _run(args, env, writer)
    finally:
        if writer:
            writer.close()


def _run(args, env: Env, writer: RecordingWriter | None) -> ExitStatus:
    result = make_plan(args, env)
    if isinstance(result, ExitStatus):
        return result
    world, plan = result
    trace("program: planned")
    out = args.out or f"{world.name}-plan.json"
    rrd = args.rrd or f"{world.name}-plan.rrd"
    if Path(out).resolve() == Path(rrd).resolve():
        env.error(f"--out and --rrd are the same file {out}")
        return ExitStatus.BAD_INPUT
    t0 = time.perf_counter()
    try:
        write_outputs(world, plan, out, rrd, writer)
    except OSError as e:
        env.error(f"cannot write {e.filename}: {e.strerror}")
        return ExitStatus.BAD_INPUT
    if not args.quiet:
        print(format_table(plan), file=env.stdout)
        print(f"plan file {out}\nrecording {rrd} ({time.perf_counter() - t0:.1f} s to write; "
              f"open with: rerun {rrd})", file=env.stdout)
    if not plan.ok:
        for line in failures(plan, world):
            env.error(line)
        env.error("the plan is not safe (files written for inspection)")
        return ExitStatus.ERROR
    return ExitStatus.OK


if __name__ == "__main__":
    from .cli import main

    sys.exit(main(["plan", *sys.argv[1:]]))
