"""Counts of what the seeded fuzzers' mutants do on a code base, to compare two trees:

    PYTHONPATH=/path/to/tree python tests/missions/fuzz_counts.py

(the same mutants as tests/missions/test_map_fuzz.py and tests/gcs/test_gcs_file_fuzz.py;
not a test: it counts instead of stopping at the first failure)."""

import collections
import json
import random
import sys
import tempfile
import tomllib
from importlib import resources
from pathlib import Path

import planner.plan as plan_module

HERE = Path(__file__).resolve().parent
sys.path[1:1] = [str(HERE), str(HERE.parent / "gcs")]
if not hasattr(plan_module, "PlanError"):  # an older tree: let the test module import
    plan_module.PlanError = ValueError
    plan_module.check_against_world = lambda plan, world: None

import test_gcs_file_fuzz as P  # noqa: E402
import test_map_fuzz as M  # noqa: E402

from missions import MapError, builtin_maps, load_map  # noqa: E402


def main() -> None:
    counts = collections.Counter()
    tmp = Path(tempfile.mkdtemp())

    def outcome(what, fn, silent=False):
        try:
            fn()
        except (MapError, ValueError):
            counts[f"{what}: refused"] += 1
            return
        except Exception as e:  # noqa: BLE001 - a traceback in the CLI
            counts[f"{what}: TRACEBACK {type(e).__name__}"] += 1
            return
        counts[f"{what}: {'SILENTLY ACCEPTED' if silent else 'accepted'}"] += 1

    for name in builtin_maps():
        text = resources.files("missions").joinpath("maps", f"{name}.toml").read_text()
        doc = tomllib.loads(text)
        rng = random.Random(f"salpgcs-{name}")
        path = tmp / f"{name}.toml"
        for _ in range(M.N_PER_MAP):
            kind, mutant, must_name = M.mutate(rng, doc)
            path.write_text(M.to_toml(mutant))
            outcome("map", lambda p=path: load_map(str(p)), silent=must_name is not None)
        for _ in range(25):
            path.write_text(M.text_mutant(rng, text))
            outcome("map text", lambda p=path: load_map(str(p)))
    from gcs.export import read_mission_file, to_qgc_plan, to_waypoints
    from gcs.mission_build import build_missions
    from planner import plan_routes, save_plan
    from planner.plan import load_plan

    world = load_map("map2")
    plan = plan_routes(world, pop=5, iters=3, seed=2)
    mission = build_missions(world, plan).missions[0]
    for v in plan.vehicles:
        keep = sorted({*range(0, len(v.t), 25), len(v.t) - 1})
        v.t, v.xyz = v.t[keep], v.xyz[keep]
    save_plan(plan, tmp / "p.json")
    text = (tmp / "p.json").read_text()
    where = list(P.paths(json.loads(text)))
    rng = random.Random("salpgcs-plan")
    for _ in range(300):
        mutant, renamed = P.mutate(rng, text, where)
        (tmp / "x.json").write_text(json.dumps(mutant))
        outcome("plan", lambda: load_plan(tmp / "x.json"), silent=renamed is not None)
    (tmp / "m.plan").write_text(json.dumps(to_qgc_plan(mission.items, cruise_speed=5.0)))
    qgc = (tmp / "m.plan").read_text()
    where = list(P.paths(json.loads(qgc)))
    rng = random.Random("salpgcs-m.plan")
    for _ in range(200):
        (tmp / "m.plan").write_text(json.dumps(P.mutate(rng, qgc, where)[0]))
        outcome("mission .plan", lambda: read_mission_file(tmp / "m.plan"))
    wpl = to_waypoints(mission.items)
    rng = random.Random("salpgcs-m.waypoints")
    for _ in range(200):
        lines = wpl.splitlines()
        i = rng.randrange(1, len(lines))
        f = lines[i].split("\t")
        f[rng.randrange(len(f))] = str(rng.choice(P.WEIRD + ["1e39", "300", "70000", "-", ""]))
        lines[i] = "\t".join(f)
        (tmp / "m.waypoints").write_text("\n".join(lines) + "\n")
        outcome("mission .waypoints", lambda: read_mission_file(tmp / "m.waypoints"))
    for k, v in sorted(counts.items()):
        print(f"{v:5d}  {k}")


if __name__ == "__main__":
    main()
