"""A seeded mutation fuzzer over the shipped maps: every mutant is written to a real file and
loaded; none may raise anything but MapError, a renamed or added key is always refused, and a
mutant that is accepted must load to a different world when it changed a value (nothing the
user wrote is silently dropped)."""

from __future__ import annotations

import copy
import json
import math
import random
import tomllib
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from missions import MapError, builtin_maps, load_map

N_PER_MAP = 150  # x 6 maps: 900 structured mutants, plus 25 text mutants per map
KNOWN = {"name", "description", "altitude", "bounds", "geo", "vehicles", "obstacles", "min",
         "max", "home", "scale", "radius", "separation", "starts", "goals", "type", "center",
         "vertices"}
WEIRD = [math.nan, math.inf, -math.inf, 1e308, -1e308, 10**300, -(10**300), 0, -1, 1e-9, 1e9,
         "x", True, [], 2**63]


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(type(v))


def to_toml(doc: dict) -> str:
    """The subset of TOML our maps use: scalars, tables of scalars, arrays of tables."""
    lines = [f"{k} = {_value(v)}" for k, v in doc.items()
             if not isinstance(v, dict) and not (isinstance(v, list) and v and
                                                 all(isinstance(x, dict) for x in v))]
    for k, v in doc.items():
        if isinstance(v, dict):
            lines += [f"[{k}]", *(f"{kk} = {_value(vv)}" for kk, vv in v.items())]
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for t in v:
                lines += [f"[[{k}]]", *(f"{kk} = {_value(vv)}" for kk, vv in t.items())]
    return "\n".join(lines) + "\n"


def fingerprint(world) -> str:
    def arr(a):
        return np.round(np.asarray(a, float), 12).tolist()

    return json.dumps([
        world.name, arr(world.lo), arr(world.hi), world.radius, world.separation, world.altitude,
        [world.geo.lat, world.geo.lon, world.geo.alt, world.geo.scale], world.description,
        [[v.id, list(v.start), list(v.goal)] for v in world.vehicles],
        [[o.kind, o.name, *(arr(getattr(o, f)) for f in ("lo", "hi", "center", "radius", "vertices")
                            if hasattr(o, f))] for o in world.obstacles],
    ])


def typo(rng: random.Random, key: str) -> str:
    while True:
        op = rng.randrange(4)
        i = rng.randrange(len(key))
        c = rng.choice("abcdefghijklmnopqrstuvwxyz0_")
        new = [key[:i] + c + key[i + 1:], key[:i] + key[i + 1:], key[:i] + c + key[i:],
               key.rstrip("s") if key.endswith("s") else key + "s"][op]
        if new and new not in KNOWN and new[0].isalpha():
            return new


def leaves(doc, path=()):
    """(path, value) of every number in the document."""
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from leaves(v, (*path, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from leaves(v, (*path, i))
    elif isinstance(doc, (int, float)) and not isinstance(doc, bool):
        yield path, doc


def containers(doc, path=()):
    """(path, dict) of every table in the document (the root included)."""
    if isinstance(doc, dict):
        yield path, doc
        for k, v in doc.items():
            yield from containers(v, (*path, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from containers(v, (*path, i))


def get(doc, path):
    for p in path:
        doc = doc[p]
    return doc


def mutate(rng: random.Random, doc: dict) -> tuple[str, dict, str | None]:
    """(kind, mutant, the key the error must name or None)."""
    m = copy.deepcopy(doc)
    kind = rng.choice(["rename", "rename", "add", "number", "number", "number", "delete", "arity"])
    if kind in ("rename", "add"):
        path, table = rng.choice(list(containers(m)))
        if kind == "rename":
            key = rng.choice(list(table))
            new = typo(rng, key)
            table[new] = table.pop(key)
        else:
            new = typo(rng, rng.choice(sorted(KNOWN)))
            table[new] = rng.choice([1, "x", [1, 2], 0.5])
        return kind, m, new
    if kind in ("number", "arity"):
        path, old = rng.choice(list(leaves(m)))
        parent = get(m, path[:-1])
        if kind == "arity":  # a coordinate too many or too few
            if isinstance(parent, list):
                if rng.random() < 0.5:
                    parent.append(old)
                else:
                    parent.pop(path[-1])
                return kind, m, None
        new = rng.choice(WEIRD + [old * (1 + 1e-3) + 1e-3, old + 0.5, -old])
        parent[path[-1]] = new
        return kind, m, None
    path, table = rng.choice([(p, t) for p, t in containers(m) if t])
    table.pop(rng.choice(list(table)))
    return kind, m, None


def text_mutant(rng: random.Random, text: str) -> str:
    lines = text.splitlines()
    i = rng.randrange(len(lines))
    op = rng.randrange(4)
    if op == 0:
        lines.insert(i, lines[i])  # a duplicated line (duplicate keys, tables)
    elif op == 1 and lines[i]:
        j = rng.randrange(len(lines[i]))
        lines[i] = lines[i][:j] + rng.choice("[]{}=,.\"'#0x-") + lines[i][j + 1:]
    elif op == 2:
        del lines[i]
    else:
        lines[i] = lines[i][::-1]
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("name", builtin_maps())
def test_mutants_never_crash_and_never_drop_what_was_written(tmp_path, name):
    text = resources.files("missions").joinpath("maps", f"{name}.toml").read_text()
    doc = tomllib.loads(text)
    original = fingerprint(load_map(name))
    path = tmp_path / f"{name}.toml"
    path.write_text(to_toml(doc))
    assert fingerprint(load_map(str(path))) == original.replace(f'"{name}"', f'"{name}"', 1)
    rng = random.Random(f"salpgcs-{name}")  # seeded: the same mutants every run
    tried, refused = 0, 0

    def fresh(text: str) -> Path:
        """A new file named as the map's for each mutant: ext4 flushes a file truncated and
        rewritten in place (~3 ms of wall time each, a new file ~0.05 ms)."""
        path = tmp_path / str(tried)
        path.mkdir()
        path /= f"{name}.toml"
        path.write_text(text)
        return path

    for _ in range(N_PER_MAP):
        kind, mutant, must_name = mutate(rng, doc)
        path = fresh(to_toml(mutant))
        tried += 1
        try:
            world = load_map(str(path))
        except MapError as e:
            refused += 1
            assert "\n" not in str(e)
            if must_name:
                assert must_name in str(e), (kind, str(e))
            continue
        assert must_name is None, f"{kind}: {must_name!r} was accepted silently"
        if kind in ("number", "arity"):
            assert fingerprint(world) != original or mutant == doc, \
                f"{kind}: accepted, but the world did not change: {to_toml(mutant)}"
    for _ in range(25):
        path = fresh(text_mutant(rng, text))
        tried += 1
        try:
            load_map(str(path))
        except MapError as e:
            refused += 1
            assert "\n" not in str(e)
    assert tried == N_PER_MAP + 25 and refused > tried // 3
