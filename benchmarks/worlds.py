"""Seeded random worlds for the planning benchmarks and tests (issue 13): the same (class,
size, obstacles, vehicles, seed) always gives the same world.

Classes:
  boxes    random axis-aligned boxes
  spheres  random spheres
  rocks    random convex rocks (hulls of 8-14 points)
  mixed    boxes, spheres and rocks, a third each
  window   a wall across the map (x = middle) with one square window of side 2 * radius +
           `gap`, vehicles on both sides (plus `obstacles` random boxes)
  tunnel   the same through a wall a quarter of the map thick
  swap     vehicles on a circle around the centre, each flying to the opposite point (every
           route crosses the centre), plus `obstacles` random boxes away from the centre

    python benchmarks/worlds.py boxes --size 40 --obstacles 60 --vehicles 10 --seed 1 > w.toml
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from missions import Ball, Box, Convex, Vehicle, World  # noqa: E402

CLASSES = ("boxes", "spheres", "rocks", "mixed", "window", "tunnel", "swap")
RADIUS = 0.1
SEPARATION = 0.5


def dims(size: float) -> tuple[np.ndarray, np.ndarray]:
    """A size x size map, a third of it high (at least 4)."""
    return np.zeros(3), np.array([size, size, max(4.0, size * 0.3)])


def _random_obstacles(rng, lo, hi, n: int, kinds: tuple[str, ...], size: float, keep_out=None):
    """n obstacles of the given kinds (in turn), sized with the map: edges of 2-8 % of it."""
    out = []
    span = hi - lo
    scale = max(size, 10.0)
    tries = 0
    while len(out) < n and tries < 50 * n + 100:
        tries += 1
        kind = kinds[len(out) % len(kinds)]
        c = lo + rng.random(3) * span
        if keep_out is not None and keep_out(c):
            continue
        ext = rng.uniform(0.02, 0.08, 3) * scale
        ext[2] = min(ext[2] * 2, span[2] * 0.8)
        if kind == "box":
            out.append(Box(lo=np.maximum(lo, c - ext / 2), hi=np.minimum(hi, c + ext / 2)))
        elif kind == "ball":
            out.append(Ball(center=c, radius=float(ext[:2].mean() / 2)))
        else:
            m = rng.integers(8, 15)
            pts = c + (rng.random((m, 3)) - 0.5) * ext
            out.append(Convex(vertices=pts))
    return out


def _clear(obstacles, p, need: float) -> bool:
    for o in obstacles:
        if isinstance(o, Box):
            d = np.maximum(o.lo - p, p - o.hi)
            dist = np.linalg.norm(np.maximum(d, 0)) if np.any(d > 0) else d.max()
        elif isinstance(o, Ball):
            dist = np.linalg.norm(p - o.center) - o.radius
        else:
            A, b = o.halfspaces
            dist = (A @ p - b).max()  # a lower bound outside
        if dist < need:
            return False
    return True


def _points(rng, obstacles, lo, hi, n: int, apart: float, region=None) -> list[np.ndarray]:
    """n points clear of every obstacle (radius + 0.3) and `apart` from each other."""
    pts: list[np.ndarray] = []
    margin = RADIUS + 0.3
    a, b = (lo + margin, hi - margin) if region is None else region
    tries = 0
    while len(pts) < n:
        tries += 1
        if tries > 200_000:
            raise RuntimeError(f"cannot place {n} vehicles in this world")
        p = a + rng.random(3) * (b - a)
        if all(np.linalg.norm(p - q) >= apart for q in pts) and _clear(obstacles, p, margin):
            pts.append(p)
    return pts


def make_world(kind: str, size: float = 40, obstacles: int = 30, vehicles: int = 5,
               seed: int = 0, gap: float = 0.1) -> World:
    """One seeded world of class `kind` (see the module's docstring)."""
    if kind not in CLASSES:
        raise ValueError(f"unknown world class {kind!r} (choose from {', '.join(CLASSES)})")
    rng = np.random.default_rng([CLASSES.index(kind), int(size), obstacles, vehicles, seed])
    lo, hi = dims(size)
    apart = 2 * SEPARATION
    obs: list = []
    region_s = region_g = None
    if kind in ("window", "tunnel"):
        x = size / 2
        t = 0.5 if kind == "window" else size / 4
        w = 2 * RADIUS + gap
        cy, cz = rng.uniform(lo[1] + 1, hi[1] - 1 - w), rng.uniform(lo[2] + 1, hi[2] - 1 - w)
        x0, x1 = x - t / 2, x + t / 2
        obs += [Box(lo=[x0, lo[1], lo[2]], hi=[x1, cy, hi[2]], name="wall-south"),
                Box(lo=[x0, cy + w, lo[2]], hi=[x1, hi[1], hi[2]], name="wall-north"),
                Box(lo=[x0, cy, lo[2]], hi=[x1, cy + w, cz], name="wall-below"),
                Box(lo=[x0, cy, cz + w], hi=[x1, cy + w, hi[2]], name="wall-above")]
        near_wall = lambda c: abs(c[0] - x) < t / 2 + 0.1 * size  # noqa: E731
        obs += _random_obstacles(rng, lo, hi, obstacles, ("box",), size, keep_out=near_wall)
        m = RADIUS + 0.3
        region_s = (lo + m, np.array([x0 - 1.0, hi[1] - m, hi[2] - m]))
        region_g = (np.array([x1 + 1.0, lo[1] + m, lo[2] + m]), hi - m)
    elif kind == "swap":
        centre = (lo + hi) / 2
        ring = 0.4 * size
        near_ring = lambda c: abs(np.linalg.norm((c - centre)[:2]) - ring) < 0.1 * size or \
            np.linalg.norm((c - centre)[:2]) < 0.15 * size  # noqa: E731
        obs += _random_obstacles(rng, lo, hi, obstacles, ("box",), size, keep_out=near_ring)
    else:
        kinds = {"boxes": ("box",), "spheres": ("ball",), "rocks": ("convex",),
                 "mixed": ("box", "ball", "convex")}[kind]
        obs += _random_obstacles(rng, lo, hi, obstacles, kinds, size)
    if kind == "swap":
        centre = (lo + hi) / 2
        ring = 0.4 * size
        ang = 2 * np.pi * np.arange(vehicles) / vehicles
        starts = [centre + ring * np.array([np.cos(a), np.sin(a), 0.0]) for a in ang]
        goals = [centre - (s - centre) * np.array([1, 1, 1]) for s in starts]
    else:
        starts = _points(rng, obs, lo, hi, vehicles, apart, region_s)
        goals = _points(rng, obs, lo, hi, vehicles, apart, region_g)
    vs = tuple(Vehicle(id=i + 1, start=tuple(float(c) for c in s), goal=tuple(float(c) for c in g))
               for i, (s, g) in enumerate(zip(starts, goals)))
    name = f"{kind}-{int(size)}-{obstacles}-{vehicles}-{seed}"
    return World(name=name, lo=lo, hi=hi, obstacles=tuple(obs), vehicles=vs, radius=RADIUS,
                 separation=SEPARATION, description=f"benchmarks/worlds.py {name}", source=name)


def to_toml(world: World) -> str:
    """The world as a map file (missions/maps format)."""
    def pt(p):
        return "[" + ", ".join(f"{float(c):.6g}" for c in p) + "]"

    lines = [f'name = "{world.name}"', f'description = "{world.description}"', "",
             "[bounds]", f"min = {pt(world.lo)}", f"max = {pt(world.hi)}", "", "[vehicles]",
             f"radius = {world.radius:g}", f"separation = {world.separation:g}",
             "starts = [" + ", ".join(pt(v.start) for v in world.vehicles) + "]",
             "goals = [" + ", ".join(pt(v.goal) for v in world.vehicles) + "]"]
    for o in world.obstacles:
        lines += ["", "[[obstacles]]"]
        if isinstance(o, Box):
            lines += ['type = "box"', f"min = {pt(o.lo)}", f"max = {pt(o.hi)}"]
        elif isinstance(o, Ball):
            lines += ['type = "sphere"', f"center = {pt(o.center)}", f"radius = {o.radius:.6g}"]
        else:
            lines += ['type = "convex"', "vertices = [" + ", ".join(pt(v) for v in o.vertices) + "]"]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0].replace("\n", " "))
    ap.add_argument("kind", choices=CLASSES)
    ap.add_argument("--size", type=float, default=40)
    ap.add_argument("--obstacles", type=int, default=30)
    ap.add_argument("--vehicles", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--gap", type=float, default=0.1, help="window side beyond 2 * radius")
    a = ap.parse_args(argv)
    sys.stdout.write(to_toml(make_world(a.kind, a.size, a.obstacles, a.vehicles, a.seed, a.gap)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
