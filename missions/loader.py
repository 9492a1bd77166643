"""Read and validate map files (TOML, documented in README.md "Map file format").

Every problem is raised as one `MapError` naming the file, the field and the reason, so the
command line can print it on one line and exit with status 2.
"""

from __future__ import annotations

import itertools
import re
import tomllib
from dataclasses import replace
from importlib import resources
from pathlib import Path

import numpy as np

from .geo import to_geodetic
from .schema import SchemaError, check_keys, number, safe_name
from .world import (
    DEFAULT_ALTITUDE,
    DEFAULT_RADIUS,
    DEFAULT_SEPARATION,
    Ball,
    Box,
    Convex,
    GeoHome,
    Vehicle,
    World,
)


class MapError(ValueError):
    """A map that cannot be used: `file`, `field` and `reason` say where and why."""

    def __init__(self, file: str, field: str, reason: str):
        self.file, self.field, self.reason = file, field, reason
        super().__init__(f"{file}: {field}: {reason}" if field else f"{file}: {reason}")


def builtin_maps() -> list[str]:
    """Names of the maps shipped in missions/maps."""
    return shipped("maps")


def shipped(folder: str) -> list[str]:
    """Names of the TOML files shipped in missions/FOLDER (maps, scenarios)."""
    return sorted(
        p.name[:-5] for p in resources.files("missions").joinpath(folder).iterdir()
        if p.name.endswith(".toml")
    )


def resolve(name_or_path: str, folder: str = "maps", error: type[ValueError] = MapError) -> Path:
    """A shipped name (`map2`, from missions/FOLDER) or a path to a file."""
    what = folder[:-1]
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists() or "/" in name_or_path:
        if not p.is_file():
            raise error(name_or_path, "", f"no such {what} file")
        return p
    builtin = resources.files("missions").joinpath(folder, f"{name_or_path}.toml")
    if not builtin.is_file():
        raise error(name_or_path, "",
                    f"unknown {what} name (shipped {folder}: {', '.join(shipped(folder))})")
    return Path(str(builtin))


# Limits (README "Map file format"): beyond them planning runs away or the geodetic
# conversion stops meaning anything, so such maps are refused up front.
MAX_COORD = 1e6  # [map units] largest |coordinate|
MIN_EXTENT, MAX_EXTENT = 0.1, 1000.0  # [map units] size of the bounds on each axis
MAX_VEHICLES = 255  # vehicle ids are MAVLink system ids (the simulator serves that many)
MAX_PLANNED = 100  # planning is sequential: 100 vehicles in a 100-unit world take seconds (README)
MAX_OBSTACLES = 1000
MAX_VERTICES = 1000  # per convex obstacle
# planning time grows with vehicles x obstacle tests: 5 vehicles among 1000 convex obstacles
# (20 faces each) took 34 s here, among 1000 boxes 16 s
OBSTACLE_COST = 10  # a box or a sphere, in convex faces
MAX_WORK = 100_000  # vehicles x obstacle cost
MIN_SEPARATION = 0.01  # [map units] (the planner's time grid step shrinks with it)
MIN_LEG = 0.01  # [map units] least distance from a vehicle's start to its goal
MIN_SCALE, MAX_SCALE = 1e-3, 1e3  # [m per map unit]
MAX_HOME_LAT = 89.0  # [deg] the local tangent plane breaks down at the poles
MIN_ALT, MAX_ALT = -1000.0, 100_000.0  # [m AMSL] of the home and of every corner of the map
MAX_TEXT = 10_000  # characters of a description or an obstacle name
MAX_FILE = 10_000_000  # [bytes] of a map file

TOP_KEYS = ("name", "description", "altitude", "bounds", "geo", "vehicles", "obstacles")
TABLE_KEYS = {
    "bounds": ("min", "max"),
    "geo": ("home", "scale"),
    "vehicles": ("radius", "separation", "starts", "goals"),
}
OBSTACLE_KEYS = {
    "box": ("type", "name", "min", "max"),
    "circle": ("type", "name", "center", "radius"),
    "sphere": ("type", "name", "center", "radius"),
    "ball": ("type", "name", "center", "radius"),
    "convex": ("type", "name", "vertices"),
}


def load_map(name_or_path: str) -> World:
    """Load and validate a map by shipped name or by path."""
    path = resolve(name_or_path)
    label = name_or_path if path.name == f"{name_or_path}.toml" else str(path)
    world = parse_map(read_toml(path, label), label, default_name=path.stem)
    if path.name != f"{name_or_path}.toml":  # a path, not a shipped name: stored absolute
        world = replace(world, source=str(path.resolve()))
    validate(world, label)
    return world


def read_toml(path: Path, label: str, error: type[ValueError] = MapError,
              what: str = "map") -> dict:
    """The parsed TOML document at `path` (at most MAX_FILE bytes); errors name `label`."""
    try:
        if path.stat().st_size > MAX_FILE:
            raise error(label, "", f"{path.stat().st_size:,} bytes: a {what} file is at most"
                                   f" {MAX_FILE:,}")
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise error(label, "", "not a text file") from None
    except OSError as e:
        raise error(label, "", f"cannot read ({e.strerror or e})") from None
    except tomllib.TOMLDecodeError as e:
        raise error(label, "", f"malformed TOML ({e})") from None
    except RecursionError:
        raise error(label, "", "malformed TOML (nested too deeply)") from None


class _Reader:
    """Typed reads of a parsed TOML document; every failure raises `error(file, field,
    reason)` (MapError for maps; missions.scenario passes its ScenarioError)."""

    def __init__(self, file: str, error: type[ValueError] = MapError):
        self.file, self.error = file, error

    def fail(self, field: str, reason: str):
        raise self.error(self.file, field, reason)

    def keys(self, doc: dict, known, prefix: str = "") -> None:
        try:
            check_keys(doc, known, prefix)
        except SchemaError as e:
            self.fail(e.field, e.reason)

    def number(self, v, field: str, lo: float | None = -MAX_COORD, hi: float | None = MAX_COORD,
               lo_open: bool = False, unit: str = "") -> float:
        if v is None:
            self.fail(field, "missing")
        try:
            return number(v, field, lo=lo, hi=hi, lo_open=lo_open, unit=unit)
        except SchemaError as e:
            self.fail(e.field, e.reason)

    def point(self, v, field: str, dim: int | None) -> tuple[float, ...]:
        if v is None:
            self.fail(field, "missing")
        if not isinstance(v, list):
            self.fail(field, f"expected a list of coordinates, got {v!r}")
        if dim is not None and len(v) != dim:
            self.fail(field, f"expected {dim} coordinates, got {len(v)}")
        return tuple(self.number(c, f"{field}[{i}]") for i, c in enumerate(v))

    def points(self, v, field: str, dim: int, limit: int, what: str) -> list[tuple[float, ...]]:
        if v is None:
            self.fail(field, "missing")
        if not isinstance(v, list):
            self.fail(field, f"expected a list of points, got {v!r}")
        if len(v) > limit:
            self.fail(field, f"{len(v)} {what}: at most {limit} are supported")
        return [self.point(p, f"{field}[{i}]", dim) for i, p in enumerate(v)]

    def table(self, raw: dict, key: str, required: bool = True) -> dict:
        v = raw.get(key)
        if v is None:
            if required:
                self.fail(key, "missing")
            return {}
        if not isinstance(v, dict):
            self.fail(key, f"expected a table, got {type(v).__name__}")
        self.keys(v, TABLE_KEYS[key], f"{key}.")
        return v

    def text(self, v, field: str) -> str:
        if not isinstance(v, str):
            self.fail(field, f"expected a string, got {v!r}")
        if len(v) > MAX_TEXT:
            self.fail(field, f"{len(v)} characters: at most {MAX_TEXT}")
        return v


def parse_map(raw: dict, file: str, default_name: str = "map") -> World:
    """Turn a parsed TOML document into a World (schema, types, ranges and sizes checked;
    the geometry is `validate`'s)."""
    r = _Reader(file)
    r.keys(raw, TOP_KEYS)
    bounds = r.table(raw, "bounds")
    lo = r.point(bounds.get("min"), "bounds.min", None)
    if len(lo) not in (2, 3):
        r.fail("bounds.min", f"expected 2 or 3 coordinates, got {len(lo)}")
    dim = len(lo)
    hi = r.point(bounds.get("max"), "bounds.max", dim)
    for i in range(dim):
        if lo[i] >= hi[i]:
            r.fail("bounds", f"min {lo[i]:g} >= max {hi[i]:g} on axis {'xyz'[i]}")
        ext = hi[i] - lo[i]
        if not MIN_EXTENT <= ext <= MAX_EXTENT:
            r.fail("bounds", f"extent {ext:g} on axis {'xyz'[i]} is outside the supported"
                             f" {MIN_EXTENT:g}..{MAX_EXTENT:g} map units")

    veh = r.table(raw, "vehicles")
    starts = r.points(veh.get("starts"), "vehicles.starts", dim, MAX_VEHICLES, "vehicles")
    goals = r.points(veh.get("goals"), "vehicles.goals", dim, MAX_VEHICLES, "vehicles")
    if not starts:
        r.fail("vehicles.starts", "no vehicles")
    if len(starts) != len(goals):
        r.fail("vehicles", f"{len(starts)} starts but {len(goals)} goals")
    smallest = min(h - lo_ for lo_, h in zip(lo, hi))
    radius = r.number(veh.get("radius", DEFAULT_RADIUS), "vehicles.radius", 0.0, smallest / 2,
                      unit="(half the smallest extent of the bounds)")
    separation = r.number(veh.get("separation", DEFAULT_SEPARATION), "vehicles.separation",
                          MIN_SEPARATION, MAX_EXTENT)
    if separation < 2 * radius:
        r.fail("vehicles.separation", f"{separation:g} is less than twice the radius {radius:g}")

    obstacles = []
    raw_obs = raw.get("obstacles", [])
    if not isinstance(raw_obs, list):
        r.fail("obstacles", "expected an array of tables ([[obstacles]])")
    if len(raw_obs) > MAX_OBSTACLES:
        r.fail("obstacles", f"{len(raw_obs)} obstacles: at most {MAX_OBSTACLES} are supported")
    for i, o in enumerate(raw_obs):
        obstacles.append(parse_obstacle(r, o, f"obstacles[{i}]", dim, f"obstacle {i + 1}"))

    geo_raw = r.table(raw, "geo", required=False)
    home = geo_raw.get("home", None)
    geo = GeoHome()
    if home is not None:
        lat, lon, alt = r.point(home, "geo.home", 3)
        if not -MAX_HOME_LAT <= lat <= MAX_HOME_LAT or not -180 <= lon <= 180:
            r.fail("geo.home", f"latitude/longitude out of range: ({lat:g}, {lon:g});"
                               f" latitude within +-{MAX_HOME_LAT:g}, longitude within +-180")
        if not MIN_ALT <= alt <= MAX_ALT:
            r.fail("geo.home", f"altitude {alt:g} m is outside {MIN_ALT:g}..{MAX_ALT:g} m")
        geo = GeoHome(lat=lat, lon=lon, alt=alt)
    if "scale" in geo_raw:
        scale = r.number(geo_raw["scale"], "geo.scale", MIN_SCALE, MAX_SCALE, unit="m per map unit")
        geo = GeoHome(lat=geo.lat, lon=geo.lon, alt=geo.alt, scale=scale)

    altitude = r.number(raw.get("altitude", DEFAULT_ALTITUDE), "altitude", 0.0, MAX_EXTENT,
                        lo_open=True)
    if "name" in raw:
        name = raw["name"]
    else:  # from the file name, made usable in output file names
        name = re.sub(r"[^A-Za-z0-9._-]", "_", default_name).lstrip("._-")[:64] or "map"
    try:
        safe_name(name, "name")
    except SchemaError as e:
        r.fail(e.field, e.reason)
    world = World(
        name=name,
        lo=lo,
        hi=hi,
        obstacles=tuple(obstacles),
        vehicles=tuple(
            Vehicle(id=i + 1, start=s, goal=g) for i, (s, g) in enumerate(zip(starts, goals))
        ),
        radius=radius,
        separation=separation,
        altitude=altitude,
        geo=geo,
        description=r.text(raw.get("description", ""), "description"),
        source=file,
    )
    _check_geodetic(world, r)
    return world


def parse_obstacle(r: _Reader, o, f: str, dim: int, default_name: str):
    """One obstacle table in the map file's syntax (`f` names it in errors): a Box, Ball or
    Convex of dimension `dim` (also the shapes of missions.scenario's events)."""
    if not isinstance(o, dict):
        r.fail(f, "expected a table")
    name = r.text(o.get("name", default_name), f"{f}.name")
    kind = o.get("type", "box")
    if kind not in OBSTACLE_KEYS:
        r.fail(f"{f}.type", f"unknown obstacle type {kind!r} (box, circle, sphere, convex)")
    r.keys(o, {k for keys in OBSTACLE_KEYS.values() for k in keys}, f"{f}.")  # typos first
    if "type" not in o and set(o) - set(OBSTACLE_KEYS["box"]):
        r.fail(f"{f}.type", "missing (box is the default, but this obstacle has"
                            f" {', '.join(sorted(set(o) - set(OBSTACLE_KEYS['box'])))})")
    r.keys(o, OBSTACLE_KEYS[kind], f"{f}.")
    if kind == "box":
        blo = r.point(o.get("min"), f"{f}.min", dim)
        bhi = r.point(o.get("max"), f"{f}.max", dim)
        for a in range(dim):
            if blo[a] >= bhi[a]:
                r.fail(f, f"min {blo[a]:g} >= max {bhi[a]:g} on axis {'xyz'[a]}")
        return Box(lo=blo, hi=bhi, name=name)
    if kind in ("circle", "sphere", "ball"):
        c = r.point(o.get("center"), f"{f}.center", dim)
        rad = r.number(o.get("radius"), f"{f}.radius", 0.0, MAX_EXTENT, lo_open=True)
        return Ball(center=c, radius=rad, name=name)
    verts = r.points(o.get("vertices"), f"{f}.vertices", dim, MAX_VERTICES, "vertices")
    if len(verts) < dim + 1:
        r.fail(f"{f}.vertices", f"need at least {dim + 1} vertices, got {len(verts)}")
    cv = Convex(vertices=verts, name=name)
    try:
        cv.hull  # noqa: B018 - builds and checks the hull
    except Exception:
        r.fail(f"{f}.vertices", "vertices are degenerate (flat or repeated): no volume")
    return cv


def _check_geodetic(world: World, r: _Reader) -> None:
    """Every corner of the (embedded) map converts to a latitude, longitude and altitude a
    vehicle can fly to."""
    lo, hi = [*world.lo], [*world.hi]
    if world.dim == 2:
        lo, hi = [*lo, 0.0], [*hi, 2.0 * world.altitude]
    for corner in itertools.product(*zip(lo, hi)):
        lat, lon, alt = to_geodetic(world.geo, corner)
        if not -90 <= lat <= 90 or not -180 <= lon <= 180:
            r.fail("geo", f"map corner {_fmt(corner)} is at latitude {lat:.4g}, longitude"
                          f" {lon:.4g}: beyond +-90/+-180 (move geo.home or shrink geo.scale)")
        if not MIN_ALT <= alt <= MAX_ALT:
            r.fail("geo", f"map corner {_fmt(corner)} is at altitude {alt:.4g} m AMSL, outside"
                          f" {MIN_ALT:g}..{MAX_ALT:g} m")


def _fmt(p) -> str:
    return "(" + ", ".join(f"{c:g}" for c in p) + ")"


def _obstacle_label(o) -> str:
    if isinstance(o, Box):
        return f"{o.name} {_fmt(o.lo)}-{_fmt(o.hi)}"
    return o.name


def validate(world: World, file: str | None = None) -> None:
    """Geometric checks: starts/goals inside bounds, clear of obstacles by the vehicle
    radius, no two vehicles starting (or ending) at the same point."""
    file = file or world.source or world.name
    lo, hi = world.lo, world.hi
    boxes = [o.aabb for o in world.obstacles]
    for kind in ("start", "goal"):
        pts = [np.asarray(getattr(v, kind)) for v in world.vehicles]
        for v, p in zip(world.vehicles, pts):
            field = f"vehicles.{kind}s[{v.id - 1}]"
            if np.any(p < lo) or np.any(p > hi):
                raise MapError(
                    file, field,
                    f"vehicle {v.id} {kind} {_fmt(p)} is outside the bounds {_fmt(lo)}-{_fmt(hi)}",
                )
            for o, (blo, bhi) in zip(world.obstacles, boxes):
                if np.linalg.norm(np.maximum(np.maximum(blo - p, p - bhi), 0)) > world.radius:
                    continue  # farther from its bounding box than the radius: clear (fast path)
                d = o.distance(p)
                if d < 0:
                    raise MapError(
                        file, field,
                        f"vehicle {v.id} {kind} {_fmt(p)} is inside {_obstacle_label(o)}",
                    )
                if d < world.radius:
                    raise MapError(
                        file, field,
                        f"vehicle {v.id} {kind} {_fmt(p)} is {d:.3g} from {_obstacle_label(o)},"
                        f" closer than the vehicle radius {world.radius:g}",
                    )
        for i in range(len(pts)):
            for j in range(i + 1, len(pts)):
                if np.linalg.norm(pts[i] - pts[j]) < 1e-9:
                    raise MapError(
                        file, f"vehicles.{kind}s[{j}]",
                        f"vehicles {i + 1} and {j + 1} both {kind} at {_fmt(pts[i])}",
                    )


def check_plannable(world: World, file: str | None = None) -> None:
    """What planning needs beyond a valid map (the simulator serves any valid map): at most
    MAX_PLANNED vehicles, each goal away from its start, and a bounded amount of obstacle
    work. Raises MapError naming the figure and the limit."""
    file = file or world.source or world.name
    n = len(world.vehicles)
    if n > MAX_PLANNED:
        raise MapError(file, "vehicles.starts", f"{n} vehicles: at most {MAX_PLANNED} can be"
                                                " planned")
    for v in world.vehicles:
        leg = float(np.linalg.norm(np.subtract(v.goal, v.start)))
        if leg < MIN_LEG:  # refused, not planned as a zero-length route: nothing to fly
            raise MapError(
                file, f"vehicles.goals[{v.id - 1}]",
                f"vehicle {v.id} goal {_fmt(v.goal)} is {leg:.3g} from its start: nothing to"
                f" plan (start and goal must be at least {MIN_LEG:g} apart)",
            )
    cost = sum(len(o.faces) if isinstance(o, Convex) else OBSTACLE_COST for o in world.obstacles)
    if n * cost > MAX_WORK:
        raise MapError(file, "obstacles", f"{n} vehicles x obstacle cost {cost:,} (a box or"
                                          f" sphere {OBSTACLE_COST}, a convex obstacle 1 per"
                                          f" face) = {n * cost:,}: at most {MAX_WORK:,}"
                                          " (planning would take minutes)")
