"""`gcs export PLAN.json [--out DIR]`: each vehicle's mission as a QGroundControl .plan and a
QGC WPL 110 .waypoints file, built and checked exactly as `plan-and-upload` would upload it."""

from __future__ import annotations

import argparse
import errno
import json
from pathlib import Path

from gcs.cli import Env, ExitStatus
from gcs.export import check_items, to_qgc_plan, to_waypoints
from gcs.mission_build import DEFAULT_TOLERANCE, MissionSet, build_missions
from gcs.options import number
from missions import MapError, World, load_map
from planner.plan import Plan, PlanError, check_against_world, load_plan, write_atomic

TOLERANCE = number(lo=0.001, hi=10, unit="map units")  # 0.001: about the 1e-7 deg rounding


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("plan", metavar="PLAN.json", help="a plan file written by `gcs plan`")
    parser.add_argument("--out", default=".", metavar="DIR",
                        help="directory for the files, created if missing (default: current)")
    parser.add_argument("--map", metavar="NAME|PATH",
                        help="the plan's map, if it cannot be found from the plan file")
    parser.add_argument("--tolerance", type=TOLERANCE, default=DEFAULT_TOLERANCE, metavar="UNITS",
                        help="largest distance of the mission from the trajectory [map units]"
                             f" (default {DEFAULT_TOLERANCE:g})")
    parser.add_argument("--force", action="store_true",
                        help="write missions that fail the safety checks (loud warning)")


def world_for(plan: Plan, override: str | None = None) -> World:
    """The plan's map: --map if given, else the file it was planned on, else its name."""
    candidates = [override] if override else [plan.map_source, plan.map]
    err = None
    for c in candidates:
        if not c:
            continue
        try:
            return load_map(c)
        except MapError as e:
            err = e
    raise MapError(str(candidates[0]), "", f"cannot load the plan's map ({err}); pass --map")


def warn_unsafe(ms: MissionSet, env: Env, force: bool) -> bool:
    """Print the safety problems; True if the caller may go on."""
    for p in ms.problems:
        print(f"gcs: {'WARNING' if force else 'error'}: unsafe mission: {p}", file=env.stderr)
    if ms.problems and force:
        print("gcs: WARNING: --force given: going on with missions that failed the safety"
              " checks", file=env.stderr)
    return not ms.problems or force


def output_dir(text: str) -> Path:
    """The --out directory, created when missing (OSError naming `text` if it cannot be)."""
    out = Path(text)
    if out.exists() and not out.is_dir():
        raise OSError(errno.ENOTDIR, "not a directory", text)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OSError(e.errno, e.strerror, text) from None
    return out


def inside(out: Path, name: str) -> Path:
    """out/name, refusing a name that would leave `out` (names come from files)."""
    p = out / name
    if p.resolve().parent != out.resolve():
        raise ValueError(f"{name!r} would be written outside {out}")
    return p


def run(args: argparse.Namespace, env: Env) -> ExitStatus:
    try:
        plan = load_plan(args.plan)
        world = world_for(plan, args.map)
        check_against_world(plan, world)
    except PlanError as e:
        env.error(f"{args.plan}: {e}")
        return ExitStatus.BAD_INPUT
    except (ValueError, MapError) as e:
        env.error(str(e))
        return ExitStatus.BAD_INPUT
    ms = build_missions(world, plan, tolerance=args.tolerance)
    if not warn_unsafe(ms, env, args.force):
        env.error("refusing to export unsafe missions (use --force to override)")
        return ExitStatus.ERROR
    try:
        for m in ms.missions:
            check_items(m.items, f"vehicle {m.id}'s mission")
    except ValueError as e:
        env.error(f"{e} (not exported)")
        return ExitStatus.ERROR
    try:
        out = output_dir(args.out)
        files = []
        for m in ms.missions:
            stem = f"{plan.map}-uav{m.id}"
            speed = m.cruise_speed * world.geo.scale
            files.append((inside(out, f"{stem}.plan"),
                          json.dumps(to_qgc_plan(m.items, cruise_speed=speed), indent=2) + "\n"))
            files.append((inside(out, f"{stem}.waypoints"), to_waypoints(m.items)))
    except ValueError as e:
        env.error(str(e))
        return ExitStatus.BAD_INPUT
    except OSError as e:
        env.error(f"--out {e.filename}: {e.strerror}")
        return ExitStatus.BAD_INPUT
    written = []
    try:
        for path, text in files:
            new = not path.exists()
            write_atomic(path, text)
            if new:
                written.append(path)
    except OSError as e:
        for p in written:  # no partial export (files it replaced are not restored)
            p.unlink(missing_ok=True)
        env.error(f"cannot write {path}: {e.strerror}")
        return ExitStatus.BAD_INPUT
    for m in ms.missions:
        stem = out / f"{plan.map}-uav{m.id}"
        print(f"vehicle {m.id}: {len(m.items)} items -> {stem}.plan, {stem}.waypoints",
              file=env.stdout)
    return ExitStatus.OK
