"""Seeded mutants of a real plan file and of real mission files: reading them raises a
one-line ValueError or gives a plan that still belongs to its map, never anything else; a
renamed or added key is always refused."""

import json
import math
import random

import pytest

from gcs.export import read_mission_file, to_qgc_plan, to_waypoints
from gcs.mission_build import build_missions
from missions import load_map
from planner import plan_routes, save_plan
from planner.plan import PlanError, check_against_world, load_plan

WEIRD = [math.nan, math.inf, -1e308, 10**30, -1, 0, 1e-9, "x", True, None, [], {}]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzz")
    world = load_map("map2")
    plan = plan_routes(world, pop=5, iters=3, seed=2)
    m = build_missions(world, plan).missions[0]
    for v in plan.vehicles:  # a short plan keeps 300 mutants fast; still a valid plan
        keep = sorted({*range(0, len(v.t), 25), len(v.t) - 1})
        v.t, v.xyz = v.t[keep], v.xyz[keep]
    save_plan(plan, d / "p.json")
    (d / "m.plan").write_text(json.dumps(to_qgc_plan(m.items, cruise_speed=5.0)))
    (d / "m.waypoints").write_text(to_waypoints(m.items))
    return d, world


def paths(doc, path=()):
    """Every key and index of the document (of long lists the first and last few)."""
    if path:
        yield path
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from paths(v, (*path, k))
    elif isinstance(doc, list):
        idx = list(range(len(doc)))
        for i in (idx[:3] + idx[-2:] if len(doc) > 5 else idx):
            yield from paths(doc[i], (*path, i))


def mutate(rng, text: str, where: list):
    m = json.loads(text)
    path = rng.choice(where)
    parent = m
    for p in path[:-1]:
        parent = parent[p]
    key = path[-1]
    if isinstance(parent, dict) and rng.random() < 0.3:
        new = key[:-1] + "_" if rng.random() < 0.5 else key + "s"
        parent[new] = parent.pop(key)
        return m, new
    if isinstance(parent, list) and rng.random() < 0.2:
        parent.pop(key)
        return m, None
    parent[key] = rng.choice(WEIRD)
    return m, None


def test_plan_file_mutants(files, tmp_path):
    d, world = files
    text = (d / "p.json").read_text()
    where = list(paths(json.loads(text)))
    rng = random.Random("salpgcs-plan")
    refused = 0
    for _ in range(300):
        mutant, renamed = mutate(rng, text, where)
        p = tmp_path / "x.json"
        p.write_text(json.dumps(mutant))
        try:
            check_against_world(load_plan(p), world)
        except (ValueError, PlanError) as e:
            refused += 1
            assert "\n" not in str(e)
            if renamed:
                assert renamed in str(e)
            continue
        assert renamed is None, f"{renamed} accepted"
    assert refused > 150


@pytest.mark.parametrize("name", ["m.plan", "m.waypoints"])
def test_mission_file_mutants(files, tmp_path, name):
    d, _ = files
    text = (d / name).read_text()
    rng = random.Random(f"salpgcs-{name}")
    where = list(paths(json.loads(text))) if name.endswith(".plan") else []
    for _ in range(200):
        if name.endswith(".plan"):
            mutant, _ = mutate(rng, text, where)
            body = json.dumps(mutant)
        else:
            lines = text.splitlines()
            i = rng.randrange(1, len(lines))
            f = lines[i].split("\t")
            f[rng.randrange(len(f))] = str(rng.choice(WEIRD + ["1e39", "300", "70000", "-", ""]))
            lines[i] = "\t".join(f)
            body = "\n".join(lines) + "\n"
        p = tmp_path / name
        p.write_text(body)
        try:
            read_mission_file(p)
        except ValueError as e:
            assert "\n" not in str(e) and str(e).startswith(str(p))


def test_export_of_plan_mutants_never_crashes(files, tmp_path):
    """End to end through `gcs export --force` (in-process): exit 0 or 2, never a traceback."""
    import io

    from gcs.cli import Env, main

    d, _ = files
    text = (d / "p.json").read_text()
    where = list(paths(json.loads(text)))
    rng = random.Random("salpgcs-export")
    codes = []
    for _ in range(100):
        mutant, _ = mutate(rng, text, where)
        p = tmp_path / "x.json"
        p.write_text(json.dumps(mutant))
        err = io.StringIO()
        codes.append(main(["export", str(p), "--out", str(tmp_path / "o"), "--force"],
                          Env(stdout=io.StringIO(), stderr=err)))
        assert codes[-1] in (0, 2) and "Traceback" not in err.getvalue()
    assert 0 in codes and 2 in codes
