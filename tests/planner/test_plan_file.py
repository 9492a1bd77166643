"""The plan file reader is strict: what is not a plan, an unknown key, a name that would
leave the output directory, a zero cruise speed, no vehicles, duplicate ids or an empty
trajectory are one-line errors naming the field; a real plan reads back unchanged."""

import copy
import json

import numpy as np
import pytest

from missions import load_map
from planner import plan_routes, save_plan
from planner.plan import PlanError, check_against_world, load_plan


@pytest.fixture(scope="module")
def doc(tmp_path_factory):
    plan = plan_routes(load_map("map2"), pop=5, iters=3, seed=1)
    path = tmp_path_factory.mktemp("plan") / "p.json"
    save_plan(plan, path)
    back = load_plan(path)
    assert [v.id for v in back.vehicles] == [1, 2, 3, 4, 5]
    assert np.allclose(back.vehicles[2].xyz, plan.vehicles[2].xyz, atol=1e-6)
    return json.loads(path.read_text())


def edit(doc, fn):
    d = copy.deepcopy(doc)
    fn(d)
    return d


def read(tmp_path, doc) -> str:
    p = tmp_path / "x.json"
    p.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    with pytest.raises(ValueError) as e:
        load_plan(p)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(f"{p}: ")
    return msg


@pytest.mark.parametrize("text, message", [
    ("[]", "not a plan file (expected a JSON object, got a list)"),
    ("null", "got null"),
    ('"x"', "got a string"),
    ("{", "not JSON"),
    ("1" * 5000, "not usable JSON"),
])
def test_what_is_not_a_plan(tmp_path, text, message):
    assert message in read(tmp_path, text)


@pytest.mark.parametrize("change, message", [
    (lambda d: d["vehicles"][0]["trajectory"].update(t=[], xyz=[]),
     "vehicles[0].trajectory.t: expected at least 2 entries, got 0"),
    (lambda d: d.update(map="../escaped"), "map: '../escaped' is not a usable name"),
    (lambda d: d.update(cruise_speed=0), "cruise_speed: must be > 0, got 0"),
    (lambda d: d.update(vehicles=[]), "vehicles: no vehicles"),
    (lambda d: d.update(mapp="x"), "mapp: unknown key; did you mean map?"),
    (lambda d: d["vehicles"][1].update(id=1), "vehicles[1].id: vehicle id 1 appears twice"),
    (lambda d: d["vehicles"][1].update(id=300), "vehicles[1].id: must be <= 255"),
    (lambda d: d["vehicles"][1]["trajectory"]["xyz"][3].__setitem__(0, float("nan")),
     "vehicles[1].trajectory.xyz: non-finite number"),
    (lambda d: d["vehicles"][1]["trajectory"]["xyz"][3].__setitem__(0, 1e308),
     "vehicles[1].trajectory.xyz: a number beyond"),
    (lambda d: d["vehicles"][1]["cost"].update(totl=3),
     "vehicles[1].cost.totl: unknown key; did you mean total?"),
    (lambda d: d["vehicles"][0]["trajectory"]["t"].reverse(), "times must start at >= 0 and never decrease"),
    (lambda d: d["vehicles"][0].pop("trajectory"), "vehicles[0].trajectory: missing"),
    (lambda d: d.update(radius=0.4), "separation: 0.5 is less than twice the radius 0.4"),
])
def test_malformed_plans_name_the_field(tmp_path, doc, change, message):
    assert message in read(tmp_path, edit(doc, change))


def test_a_plan_must_belong_to_its_map(tmp_path, doc):
    p = tmp_path / "ok.json"
    p.write_text(json.dumps(edit(doc, lambda d: d["vehicles"][0]["trajectory"]["xyz"][5]
                                 .__setitem__(1, 99.0))))
    with pytest.raises(PlanError, match=r"vehicles\[0\].trajectory.xyz\[5\]: .* outside the map's bounds"):
        check_against_world(load_plan(p), load_map("map2"))
    with pytest.raises(PlanError, match="map map1 has no vehicle|start"):
        check_against_world(load_plan(p), load_map("map1"))


def test_write_errors_name_the_file_asked_for_and_leave_nothing(tmp_path):
    from planner.plan import write_atomic

    (tmp_path / "d.json").mkdir()
    for target in (tmp_path / "missing" / "p.json", tmp_path / "d.json"):
        with pytest.raises(OSError) as e:
            write_atomic(target, "{}")
        assert e.value.filename == str(target)
    assert [p.name for p in tmp_path.iterdir()] == ["d.json"] and not list((tmp_path / "d.json").iterdir())
