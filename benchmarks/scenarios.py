"""Seeded random scenarios (missions.scenario files) for a world and its plan: a pop-up box
across a vehicle's route, a sphere drifting across one, a vehicle lost mid-flight, a vehicle
slowed (for tests/gcs/test_replanning.py and benchmarks/replan_latency.py).

Each obstacle is placed on a vehicle's planned route ahead of it, where the route is at least
WARNING seconds after the event, and where no vehicle is within reach of it when it appears.
"""

from __future__ import annotations

import numpy as np

from missions import World
from planner.checks import positions_at
from planner.plan import Plan

KINDS = ("popup", "moving", "lost", "slow")
HALF = 0.3  # [map units] half the side of a pop-up box
SPHERE = 0.3  # [map units] radius of a drifting sphere
DRIFT = 0.2  # [map units/s]
CLEAR = 1.0  # [map units] no vehicle this close to an obstacle when it appears
WARNING = 5.0  # [s] at least this long from the event to when the route meets the obstacle


def _pt(p) -> str:
    return "[" + ", ".join(f"{float(c):.4f}" for c in p) + "]"


def _spot(world: World, plan: Plan, rng, margin: float):
    """(vehicle, time the obstacle is met, where, the event's time): a point of a route in
    its middle half, at least `margin` inside the bounds and CLEAR from every vehicle when
    the event comes, and from every start and goal."""
    for _ in range(200):
        vp = plan.vehicles[int(rng.integers(len(plan.vehicles)))]
        t0, t1 = float(vp.departure_delay), float(vp.t[-1])
        tc = t0 + rng.uniform(0.45, 0.65) * (t1 - t0)
        at = t0 + 0.25 * (tc - t0)
        if tc - at < WARNING:
            continue
        c = positions_at(np.array([tc]), vp.t, vp.xyz)[0]
        if np.any(c < world.lo + margin) or np.any(c > world.hi - margin):
            continue
        near = [positions_at(np.array([at]), v.t, v.xyz)[0] for v in plan.vehicles]
        near += [np.asarray(v.start) for v in world.vehicles] + [np.asarray(v.goal)
                                                                  for v in world.vehicles]
        if min(np.linalg.norm(np.asarray(p) - c) for p in near) > CLEAR + margin:
            return vp, tc, c, at
    raise ValueError(f"{world.name}: no room for a scenario obstacle")


def scenario_toml(kind: str, world: World, plan: Plan, seed: int) -> str:
    """One scenario of `kind` (KINDS) as a TOML document."""
    rng = np.random.default_rng([KINDS.index(kind), seed])
    head = f'name = "{kind}-{seed}"\nmap = "{world.name}"\n\n[[events]]\n'
    if kind == "popup":
        _, _, c, at = _spot(world, plan, rng, HALF)
        return head + (f'at = {at:.2f}\nkind = "obstacle"\nname = "popup"\ntype = "box"\n'
                       f"min = {_pt(c - HALF)}\nmax = {_pt(c + HALF)}\n")
    if kind == "moving":
        vp, tc, c, at = _spot(world, plan, rng, SPHERE)
        d = np.diff(positions_at(np.array([tc - 0.1, tc + 0.1]), vp.t, vp.xyz), axis=0)[0]
        side = np.cross(d, [0.0, 0.0, 1.0])
        side = side / (np.linalg.norm(side) or 1.0)
        vel = DRIFT * side * (1 if rng.random() < 0.5 else -1)
        start = c - vel * (tc - at)  # on the route when the vehicle would be there
        if np.any(start < world.lo + SPHERE) or np.any(start > world.hi - SPHERE):
            start = c  # no room to drift in from the side: it appears on the route
        until = at + 2 * (tc - at)
        return head + (f'at = {at:.2f}\nkind = "obstacle"\nname = "drifter"\ntype = "sphere"\n'
                       f"center = {_pt(start)}\nradius = {SPHERE}\nvelocity = {_pt(vel)}\n"
                       f"until = {until:.2f}\n")
    vp = plan.vehicles[int(rng.integers(len(plan.vehicles)))]
    at = float(vp.departure_delay) + rng.uniform(0.3, 0.6) * float(vp.t[-1] - vp.departure_delay)
    if kind == "lost":
        return head + f'at = {at:.2f}\nkind = "lost"\nvehicle = {vp.id}\nhow = "silent"\n'
    return head + f'at = {at:.2f}\nkind = "slow"\nvehicle = {vp.id}\nfactor = 0.5\n'
