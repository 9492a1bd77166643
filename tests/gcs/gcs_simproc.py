"""Missions for tests that drive the real simulator (hand-made routes over map 2)."""

from __future__ import annotations

from gcs_synthetic import make_plan, map2_slalom

from gcs.mission_build import build_missions
from missions import load_map


def map2_missions():
    """Missions for map 2's five vehicles from hand-made slalom routes (no optimizer)."""
    world = load_map("map2")
    routes = {}
    for v in world.vehicles:
        r = map2_slalom(v.start[1], reverse=v.start[0] > 10)
        r[0], r[-1] = v.start, v.goal
        routes[v.id] = r
    return world, build_missions(world, make_plan(world, routes))
