"""The world: maps (bounds, obstacles, vehicles' starts and goals) and their geodetic home,
scenarios (timed events during a flight: missions.scenario);
and in `missions.mavlink` the mission-protocol numbers and item type that both ends of the
MAVLink link (gcs and sim, which never import each other) share."""

from .geo import from_geodetic, to_geodetic, to_int
from .loader import MapError, builtin_maps, check_plannable, load_map, parse_map, validate
from .scenario import (
    LostEvent,
    ObstacleEvent,
    Scenario,
    ScenarioError,
    SlowEvent,
    builtin_scenarios,
    load_scenario,
)
from .world import Ball, Box, Convex, GeoHome, Vehicle, World

__all__ = [
    "Ball", "Box", "Convex", "GeoHome", "LostEvent", "MapError", "ObstacleEvent", "Scenario",
    "ScenarioError", "SlowEvent", "Vehicle", "World", "builtin_maps", "builtin_scenarios",
    "check_plannable", "from_geodetic", "load_map", "load_scenario", "parse_map", "to_geodetic",
    "to_int", "validate",
]
