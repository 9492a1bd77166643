"""What the planner hands on: per-vehicle routes, trajectories, costs and checks, and the
plan file (JSON, documented in README.md "Plan file format")."""

from __future__ import annotations

import json
import os
import re
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from missions.loader import MAX_COORD, MAX_EXTENT, MAX_PLANNED
from missions.schema import SchemaError, check_keys, number, safe_name

PLAN_FORMAT = "salpgcs-plan"
PLAN_VERSION = 1


@dataclass(frozen=True, kw_only=True)
class CostBreakdown:
    """The paper's Eq. 12: total = P1*fuel + P2*divergence + P3*gap (+ our separation term)."""

    total: float
    fuel: float
    divergence: float
    gap: float
    separation: float = 0.0


@dataclass(kw_only=True, eq=False)
class VehiclePlan:
    id: int
    start: tuple[float, ...]
    goal: tuple[float, ...]
    waypoints: np.ndarray  # (K+2, dim) the optimizer's route incl. start and goal
    t: np.ndarray  # (T,) [s] from the synchronised start, constant cruise speed
    xyz: np.ndarray  # (T, dim) the quintic trajectory, consecutive samples <= 0.05 apart
    departure_delay: float = 0.0  # [s] waits at its start this long before leaving
    cost: CostBreakdown
    length: float  # [map units] of the trajectory
    turning_points: int
    clearance: float  # [map units] min distance of the vehicle centre to any obstacle
    collision_free: bool
    convergence: np.ndarray = field(default_factory=lambda: np.zeros(0))  # best cost per iter
    repairs: int = 0  # extra sub-points the trajectory needed to stay collision-free
    failure: str | None = None  # why this vehicle's plan is not safe, one line (None: it is)

    @property
    def track(self) -> tuple[np.ndarray, np.ndarray]:
        return self.t, self.xyz


@dataclass(kw_only=True, eq=False)
class Plan:
    map: str
    map_source: str
    algorithm: str
    seed: int | None
    cruise_speed: float  # [map units / s]
    radius: float  # [map units]
    separation: float  # [map units] required minimum
    vehicles: list[VehiclePlan]
    min_separation: float = np.inf  # achieved, over every pair and instant
    min_separation_at: tuple[float, int, int] = (0.0, 0, 0)  # (t, i, j)
    planning_time: float = 0.0  # [s] wall clock
    priority: list[int] = field(default_factory=list)  # order the vehicles were planned in

    @property
    def separated(self) -> bool:
        return self.min_separation >= self.separation - 1e-9

    @property
    def collision_free(self) -> bool:
        return all(v.collision_free for v in self.vehicles)

    @property
    def ok(self) -> bool:
        return self.collision_free and self.separated

    def to_json(self) -> dict:
        def pts(a):
            return [[round(float(c), 6) for c in p] for p in np.asarray(a)]

        return {
            "format": PLAN_FORMAT,
            "version": PLAN_VERSION,
            "map": self.map,
            "map_source": self.map_source,
            "algorithm": self.algorithm,
            "seed": self.seed,
            "cruise_speed": self.cruise_speed,
            "radius": self.radius,
            "separation": self.separation,
            "min_separation": _finite(self.min_separation),
            "min_separation_at": {
                "t": self.min_separation_at[0],
                "vehicles": list(self.min_separation_at[1:]),
            },
            "planning_time": self.planning_time,
            "priority": self.priority,
            "vehicles": [
                {
                    "id": v.id,
                    "start": list(v.start),
                    "goal": list(v.goal),
                    "waypoints": pts(v.waypoints),
                    "departure_delay": v.departure_delay,
                    "trajectory": {"t": [round(float(x), 6) for x in v.t], "xyz": pts(v.xyz)},
                    "cost": {
                        "total": v.cost.total,
                        "fuel": v.cost.fuel,
                        "divergence": v.cost.divergence,
                        "gap": v.cost.gap,
                        "separation": v.cost.separation,
                    },
                    "length": v.length,
                    "turning_points": v.turning_points,
                    "clearance": _finite(v.clearance),
                    "collision_free": v.collision_free,
                    "repairs": v.repairs,
                    "convergence": [float(c) for c in v.convergence],
                    **({"failure": v.failure} if v.failure else {}),
                }
                for v in self.vehicles
            ],
        }

    @classmethod
    def from_json(cls, doc) -> Plan:
        """A plan from its JSON document, strictly checked (unknown keys, types, ranges,
        shapes); raises PlanError naming the field."""
        return _PlanReader().plan(doc)


class PlanError(ValueError):
    """A malformed plan file: `field: reason` (load_plan adds the file)."""


# what a plan file may hold (README "Plan file format"); anything else is an error
PLAN_KEYS = ("format", "version", "map", "map_source", "algorithm", "seed", "cruise_speed",
             "radius", "separation", "min_separation", "min_separation_at", "planning_time",
             "priority", "vehicles")
VEHICLE_KEYS = ("id", "start", "goal", "waypoints", "departure_delay", "trajectory", "cost",
                "length", "turning_points", "clearance", "collision_free", "repairs",
                "convergence", "failure")
COST_KEYS = ("total", "fuel", "divergence", "gap", "separation")
MAX_SPEED = 100.0  # [map units / s]
MAX_SAMPLES = 1_000_000  # per trajectory
MAX_SYSID = 255  # vehicle ids are MAVLink system ids


class _PlanReader:
    def fail(self, field: str, reason: str):
        raise PlanError(f"{field}: {reason}" if field else reason)

    def obj(self, v, field: str, keys, required=()) -> dict:
        if not isinstance(v, dict):
            self.fail(field, f"expected a JSON object, got {_kind(v)}")
        try:
            check_keys(v, keys, f"{field}." if field else "")
        except SchemaError as e:
            self.fail(e.field, e.reason)
        for k in required:
            if k not in v:
                self.fail(f"{field}.{k}" if field else k, "missing")
        return v

    def num(self, v, field: str, lo=None, hi=None, lo_open=False, integer=False) -> float:
        try:
            return number(v, field, lo=lo, hi=hi, lo_open=lo_open, integer=integer)
        except SchemaError as e:
            self.fail(e.field, e.reason)

    def array(self, v, field: str, ndim: int, dim: int | None = None, min_len: int = 0) -> np.ndarray:
        """Finite numbers: a list (ndim 1) or a list of points of `dim` coordinates (ndim 2)."""
        if not isinstance(v, list):
            self.fail(field, f"expected a list, got {_kind(v)}")
        if len(v) < min_len:
            self.fail(field, f"expected at least {min_len} entries, got {len(v)}")
        if len(v) > MAX_SAMPLES:
            self.fail(field, f"{len(v)} entries: at most {MAX_SAMPLES}")
        try:
            if any(isinstance(x, bool) for x in (v if ndim == 1 else
                                                 (c for p in v if isinstance(p, list) for c in p))):
                raise TypeError
            a = np.asarray(v, dtype=float)
        except (TypeError, ValueError, OverflowError):
            self.fail(field, "expected " + ("numbers" if ndim == 1 else "lists of numbers"
                                            f"{f' of {dim} coordinates' if dim else ''}"))
        if ndim == 2 and len(v) == 0:
            a = a.reshape(0, dim or 3)
        if a.ndim != ndim or (dim is not None and ndim == 2 and a.shape[1] != dim):
            self.fail(field, "expected " + ("a list of numbers" if ndim == 1 else
                                            f"points of {dim or '2 or 3'} coordinates"))
        if not np.all(np.isfinite(a)):
            self.fail(field, "non-finite number (NaN or Infinity)")
        if np.any(np.abs(a) > MAX_COORD):
            self.fail(field, f"a number beyond +-{MAX_COORD:g}")
        return a

    def text(self, v, field: str) -> str | None:
        """An optional one-line string (null or absent: None)."""
        if v is None:
            return None
        if not isinstance(v, str):
            self.fail(field, f"expected a string, got {_kind(v)}")
        if "\n" in v or len(v) > 1000:
            self.fail(field, "expected one line of at most 1000 characters")
        return v

    def point(self, v, field: str, dim: int | None) -> tuple[float, ...]:
        a = self.array([v] if isinstance(v, list) else v, field, 2, dim)
        if a.shape[1] not in (2, 3):
            self.fail(field, f"expected 2 or 3 coordinates, got {a.shape[1]}")
        return tuple(float(c) for c in a[0])

    def plan(self, doc) -> Plan:
        if not isinstance(doc, dict):
            self.fail("", f"not a plan file (expected a JSON object, got {_kind(doc)})")
        if doc.get("format") != PLAN_FORMAT:
            self.fail("", f"not a plan file (format is {doc.get('format')!r})")
        if doc.get("version") != PLAN_VERSION:
            self.fail("", f"unsupported plan version {doc.get('version')!r}")
        self.obj(doc, "", PLAN_KEYS, required=("map", "cruise_speed", "radius", "separation",
                                              "vehicles"))
        try:
            name = safe_name(doc["map"], "map")
        except SchemaError as e:
            self.fail(e.field, e.reason)
        source = doc.get("map_source", name)
        if not isinstance(source, str):
            self.fail("map_source", f"expected a string, got {_kind(source)}")
        algorithm = doc.get("algorithm", "?")
        if not isinstance(algorithm, str):
            self.fail("algorithm", f"expected a string, got {_kind(algorithm)}")
        seed = doc.get("seed")
        if seed is not None:
            seed = int(self.num(seed, "seed", lo=0, hi=2**64, integer=True))
        speed = self.num(doc["cruise_speed"], "cruise_speed", lo=0, hi=MAX_SPEED, lo_open=True)
        radius = self.num(doc["radius"], "radius", lo=0, hi=MAX_EXTENT)
        separation = self.num(doc["separation"], "separation", lo=0, hi=MAX_EXTENT, lo_open=True)
        if separation < 2 * radius:
            self.fail("separation", f"{separation:g} is less than twice the radius {radius:g}")
        raw_v = doc["vehicles"]
        if not isinstance(raw_v, list):
            self.fail("vehicles", f"expected a list, got {_kind(raw_v)}")
        if not raw_v:
            self.fail("vehicles", "no vehicles")
        if len(raw_v) > MAX_PLANNED:
            self.fail("vehicles", f"{len(raw_v)} vehicles: at most {MAX_PLANNED}")
        vehicles: list[VehiclePlan] = []
        dim = None
        for i, v in enumerate(raw_v):
            vp = self.vehicle(v, f"vehicles[{i}]", dim)
            dim = len(vp.start)
            if any(o.id == vp.id for o in vehicles):
                self.fail(f"vehicles[{i}].id", f"vehicle id {vp.id} appears twice")
            vehicles.append(vp)
        ms = doc.get("min_separation")
        ms = np.inf if ms is None else self.num(ms, "min_separation", lo=0)
        at = self.obj(doc.get("min_separation_at", {}), "min_separation_at", ("t", "vehicles"))
        at_t = self.num(at.get("t", 0.0), "min_separation_at.t", lo=0)
        pair = at.get("vehicles", [0, 0])
        if not (isinstance(pair, list) and len(pair) == 2):
            self.fail("min_separation_at.vehicles", "expected two vehicle ids")
        pair = [int(self.num(x, "min_separation_at.vehicles", lo=0, hi=MAX_SYSID, integer=True))
                for x in pair]
        priority = doc.get("priority", [])
        if not isinstance(priority, list):
            self.fail("priority", f"expected a list, got {_kind(priority)}")
        priority = [int(self.num(x, f"priority[{k}]", lo=1, hi=MAX_SYSID, integer=True))
                    for k, x in enumerate(priority)]
        return Plan(
            map=name, map_source=source, algorithm=algorithm, seed=seed, cruise_speed=speed,
            radius=radius, separation=separation, vehicles=vehicles, min_separation=ms,
            min_separation_at=(at_t, *pair),
            planning_time=self.num(doc.get("planning_time", 0.0), "planning_time", lo=0),
            priority=priority,
        )

    def vehicle(self, v, f: str, dim: int | None) -> VehiclePlan:
        self.obj(v, f, VEHICLE_KEYS, required=("id", "start", "goal", "waypoints", "trajectory",
                                               "cost", "length", "turning_points", "clearance",
                                               "collision_free"))
        vid = int(self.num(v["id"], f"{f}.id", lo=1, hi=MAX_SYSID, integer=True))
        start = self.point(v["start"], f"{f}.start", dim)
        dim = len(start)
        goal = self.point(v["goal"], f"{f}.goal", dim)
        tr = self.obj(v["trajectory"], f"{f}.trajectory", ("t", "xyz"), required=("t", "xyz"))
        t = self.array(tr["t"], f"{f}.trajectory.t", 1, min_len=2)
        xyz = self.array(tr["xyz"], f"{f}.trajectory.xyz", 2, dim, min_len=2)
        if len(t) != len(xyz):
            self.fail(f"{f}.trajectory", f"{len(t)} times but {len(xyz)} positions")
        if t[0] < 0 or np.any(np.diff(t) < 0):
            self.fail(f"{f}.trajectory.t", "times must start at >= 0 and never decrease")
        if not np.any(np.linalg.norm(np.diff(xyz, axis=0), axis=1) > 0):
            self.fail(f"{f}.trajectory.xyz", "the trajectory never moves")
        c = self.obj(v["cost"], f"{f}.cost", COST_KEYS, required=COST_KEYS[:4])
        cost = CostBreakdown(**{k: self.num(x, f"{f}.cost.{k}") for k, x in c.items()})
        cf = v["collision_free"]
        if not isinstance(cf, bool):
            self.fail(f"{f}.collision_free", f"expected true or false, got {_kind(cf)}")
        clearance = v["clearance"]
        return VehiclePlan(
            id=vid, start=start, goal=goal,
            waypoints=self.array(v["waypoints"], f"{f}.waypoints", 2, dim, min_len=2),
            t=t, xyz=xyz,
            departure_delay=self.num(v.get("departure_delay", 0.0), f"{f}.departure_delay",
                                     lo=0, hi=1e6),
            cost=cost,
            length=self.num(v["length"], f"{f}.length", lo=0),
            turning_points=int(self.num(v["turning_points"], f"{f}.turning_points", lo=0,
                                        integer=True)),
            clearance=np.inf if clearance is None else self.num(clearance, f"{f}.clearance"),
            collision_free=cf,
            convergence=self.array(v.get("convergence", []), f"{f}.convergence", 1),
            repairs=int(self.num(v.get("repairs", 0), f"{f}.repairs", lo=0, integer=True)),
            failure=self.text(v.get("failure"), f"{f}.failure"),
        )


def _kind(v) -> str:
    return {dict: "an object", list: "a list", str: "a string", bool: "true/false",
            type(None): "null"}.get(type(v), type(v).__name__)


def _finite(x: float) -> float | None:
    return None if not np.isfinite(x) else float(x)


def _inf(x) -> float:
    return np.inf if x is None else float(x)


def write_atomic(path: str | os.PathLike, text: str) -> None:
    """Write to a temporary file beside `path`, then rename: a reader never sees half a file."""
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent or ".")
    except OSError as e:  # name the file asked for, not the temporary one
        raise OSError(e.errno, e.strerror, str(path)) from None
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except OSError as e:
        Path(tmp).unlink(missing_ok=True)
        raise OSError(e.errno, e.strerror, str(path)) from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


_NUMBER_LIST = re.compile(r"\[\s*([-+0-9.eE,\s]+?)\s*\]")


def dumps(doc: dict) -> str:
    """Indented JSON with every list of plain numbers (a point, a time series) on one line."""
    text = json.dumps(doc, indent=1)
    return _NUMBER_LIST.sub(lambda m: "[" + ", ".join(x.strip() for x in m.group(1).split(",")) + "]", text)


def save_plan(plan: Plan, path: str | os.PathLike) -> None:
    write_atomic(path, dumps(plan.to_json()) + "\n")


def load_plan(path: str | os.PathLike) -> Plan:
    """Read a plan file; raises ValueError with a one-line reason on anything malformed."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ValueError(f"{path}: no such plan file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: cannot read ({getattr(e, 'strerror', None) or e})") from None
    try:
        doc = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as e:
        raise ValueError(f"{path}: not JSON ({e})") from None
    except ValueError as e:  # e.g. an integer of more than 4300 digits
        raise ValueError(f"{path}: not usable JSON ({e})") from None
    try:
        return Plan.from_json(doc)
    except PlanError as e:
        raise ValueError(f"{path}: {e}") from None


def check_against_world(plan: Plan, world) -> None:
    """The plan belongs to `world`: same dimension, every vehicle the map's with the map's
    start and goal, every trajectory sample inside the bounds. Raises PlanError."""
    mine = {v.id: v for v in world.vehicles}
    for i, v in enumerate(plan.vehicles):
        f = f"vehicles[{i}]"
        if len(v.start) != world.dim:
            raise PlanError(f"{f}: {len(v.start)}D plan but the map {world.name} is {world.dim}D")
        m = mine.get(v.id)
        if m is None:
            raise PlanError(f"{f}.id: map {world.name} has no vehicle {v.id}")
        for kind in ("start", "goal"):
            if not np.allclose(getattr(v, kind), getattr(m, kind), atol=1e-6):
                raise PlanError(f"{f}.{kind}: {list(getattr(v, kind))} but the map's vehicle"
                                f" {v.id} {kind} is {list(getattr(m, kind))}")
        out = np.any((v.xyz < world.lo - 1e-6) | (v.xyz > world.hi + 1e-6), axis=1)
        if np.any(out):
            k = int(np.argmax(out))
            raise PlanError(f"{f}.trajectory.xyz[{k}]: {[round(float(c), 6) for c in v.xyz[k]]}"
                            f" is outside the map's bounds")
