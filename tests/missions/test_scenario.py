"""Scenario files: each bad field is refused with its one line (file, field, reason, the
nearest known key for a misspelt one), checked against the map in use; the shipped scenarios
load by name; an obstacle event's shape is where its velocity takes it."""

from __future__ import annotations

import numpy as np
import pytest

from missions import (
    LostEvent,
    ObstacleEvent,
    ScenarioError,
    SlowEvent,
    builtin_scenarios,
    load_map,
    load_scenario,
)
from missions.world import Box

MAP2 = load_map("map2")
BOX = 'kind = "obstacle"\ntype = "box"\nmin = [7, 1, 2]\nmax = [8, 4, 4]\n'
SPHERE = 'kind = "obstacle"\ntype = "sphere"\ncenter = [11, 1.5, 3]\nradius = 0.4\n'


def write(tmp_path, text: str):
    p = tmp_path / "s.toml"
    p.write_text(text)
    return p


def event(body: str, at: str = "at = 5.0") -> str:
    return f"[[events]]\n{at}\n{body}\n"


def refused(tmp_path, text: str, world=MAP2) -> str:
    p = write(tmp_path, text)
    with pytest.raises(ScenarioError) as e:
        load_scenario(p, world)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(f"{p}: "), msg
    return msg[len(f"{p}: "):]


@pytest.mark.parametrize("text, message", [
    ("evnts = []", "evnts: unknown key; did you mean events?"),
    ('map = "map1"', "map: this scenario is for map 'map1', the map in use is 'map2'"),
    ('name = "../x"', "name: '../x' is not a usable name"),
    ("events = 3", "events: expected an array of tables ([[events]])"),
    (event(BOX + "velocty = [0, 1, 0]"), "events[0].velocty: unknown key; did you mean velocity?"),
    (event(BOX + "factor = 0.5"), "events[0].factor: not a key of an obstacle event"),
    (event('kind = "lost"\nvehicle = 3\nfactor = 0.5'),
     "events[0].factor: not a key of a lost event (its keys: at, how, kind, vehicle)"),
    (event('kind = "fly"'), "events[0].kind: unknown event kind 'fly' (obstacle, lost, slow)"),
    (event('vehicle = 3'), "events[0].kind: missing (obstacle, lost, slow)"),
    (event('kind = "lost"\nvehicle = 3', at="at = -1"), "events[0].at: must be >= 0 s, got -1"),
    (event('kind = "lost"\nvehicle = 3', at="at = nan"),
     "events[0].at: non-finite number nan: must be finite"),
    (event('kind = "lost"\nvehicle = 3', at=""), "events[0].at: missing"),
    (event('kind = "lost"\nvehicle = 9'), "events[0].vehicle: vehicle 9 is not in map map2"
                                          " (vehicles 1-5)"),
    (event('kind = "lost"\nvehicle = 0'), "events[0].vehicle: vehicle 0 is not in map map2"),
    (event('kind = "lost"\nvehicle = 2.0'), "events[0].vehicle: expected a vehicle id"),
    (event('kind = "lost"'), "events[0].vehicle: missing"),
    (event('kind = "lost"\nvehicle = 1\nhow = "loud"'),
     "events[0].how: expected one of 'silent', 'land', got 'loud'"),
    (event('kind = "lost"\nvehicle = 2') + event('kind = "lost"\nvehicle = 2', at="at = 9"),
     "events[1].vehicle: vehicle 2 is already lost in events[0]"),
    (event('kind = "slow"\nvehicle = 2\nfactor = 1.5'), "events[0].factor: must be <= 1, got 1.5"),
    (event('kind = "slow"\nvehicle = 2\nfactor = 0'), "events[0].factor: must be > 0, got 0"),
    (event('kind = "slow"\nvehicle = 2'), "events[0].factor: missing"),
    (event(SPHERE.replace("[11, 1.5, 3]", "[11, 1.5]")),
     "events[0].center: expected 3 coordinates, got 2"),
    (event(SPHERE.replace("[11, 1.5, 3]", "[0.2, 1.5, 3]")),
     "events[0]: obstacle event-1 (-0.2, 1.1, 2.6)-(0.6, 1.9, 3.4) is not inside the map bounds"
     " (0, 0, 0)-(20, 5, 6)"),
    (event(SPHERE + "velocity = [0, inf, 0]"),
     "events[0].velocity[1]: non-finite number inf: must be finite"),
    (event(SPHERE + "velocity = [0, 1]"), "events[0].velocity: expected 3 coordinates, got 2"),
    (event(SPHERE + "velocity = [0, 1e4, 0]"), "events[0].velocity: (0, 10000, 0): at most 1000"),
    (event(SPHERE + "until = 4"), "events[0].until: must be > 5 s (after at), got 4"),
    (event(SPHERE + "until = 5"), "events[0].until: must be > 5 s (after at), got 5"),
    (event(SPHERE.replace('type = "sphere"\n', "")),
     "events[0].type: missing (box is the default, but this obstacle has center, radius)"),
    (event(SPHERE.replace("sphere", "cube")), "events[0].type: unknown obstacle type 'cube'"),
    (event(SPHERE.replace("radius = 0.4", "radius = -1")), "events[0].radius: must be > 0"),
    (event(SPHERE.replace("radius", "radious")),
     "events[0].radious: unknown key; did you mean radius?"),
    (event(BOX.replace("max = [8, 4, 4]", "max = [6, 4, 4]")),
     "events[0]: min 7 >= max 6 on axis x"),
    (event(BOX + 'name = "3"'), "events[0].name: '3' is not a usable obstacle name"),
    (event(BOX + 'name = "a"') + event(SPHERE + 'name = "a"'),
     "events[1].name: 'a' is already the name of events[0]"),
    ("[[events]]\n" + "x = [" * 600 + "]" * 600, "malformed TOML"),
])
def test_each_bad_field_is_its_one_line(tmp_path, text, message):
    assert message in refused(tmp_path, text)


def test_file_errors(tmp_path):
    with pytest.raises(ScenarioError, match=r"^nope\.toml: no such scenario file$"):
        load_scenario("nope.toml", MAP2)
    with pytest.raises(ScenarioError, match=r"^map9-popup: unknown scenario name \(shipped"
                                            r" scenarios: map2-lost, "):
        load_scenario("map9-popup", MAP2)
    p = tmp_path / "s.toml"
    p.write_bytes(b"\xff\xfe")
    with pytest.raises(ScenarioError, match=r"s\.toml: not a text file$"):
        load_scenario(p, MAP2)


def test_a_2d_map_takes_2d_shapes(tmp_path):
    world = load_map("map2d")
    text = event('kind = "obstacle"\ntype = "circle"\ncenter = [5, 5]\nradius = 1\n'
                 "velocity = [1, 0]")
    s = load_scenario(write(tmp_path, text), world)
    assert s.obstacles[0].shape.center.tolist() == [5, 5]
    assert "expected 2 coordinates, got 3" in refused(tmp_path, event(SPHERE), world)


def test_the_shipped_scenarios_load_by_name_and_by_path():
    names = builtin_scenarios()
    assert {"map2-popup", "map2-moving-sphere", "map2-lost", "map2-slow"} <= set(names)
    for name in names:
        s = load_scenario(name, MAP2)
        assert s.name == name and s.source == name and s.events
    popup = load_scenario("map2-popup", MAP2).obstacles[0]
    assert popup.name == "popup" and isinstance(popup.shape, Box) and not popup.moving
    from importlib import resources

    path = str(resources.files("missions").joinpath("scenarios", "map2-lost.toml"))
    s = load_scenario(path, MAP2)
    assert s.source == path and s.lost == [LostEvent(28.0, 3, "silent")]


def test_events_sorted_defaults_and_kinds(tmp_path):
    text = (event('kind = "slow"\nvehicle = 2\nfactor = 0.5', at="at = 30")
            + event(BOX, at="at = 10") + event('kind = "lost"\nvehicle = 1', at="at = 10")
            + event(SPHERE + "velocity = [0, 0.2, 0]\nuntil = 40", at="at = 0"))
    s = load_scenario(write(tmp_path, text), MAP2)
    assert s.name == "s"  # the file's stem
    assert [e.at for e in s.events] == [0, 10, 10, 30]
    assert [e.kind for e in s.events] == ["obstacle", "obstacle", "lost", "slow"]  # file order
    assert s.lost == [LostEvent(10.0, 1, "silent")] and s.slow == [SlowEvent(30.0, 2, 0.5)]
    sphere, box = s.obstacles
    assert (sphere.name, box.name) == ("event-4", "event-2")  # 1-based position in the file
    assert isinstance(box, ObstacleEvent) and box.until is None and not box.moving
    assert box.shape_at(9.99) is None and box.shape_at(10) is box.shape
    assert box.shape_at(1e6) is box.shape


def test_a_moving_obstacle_is_where_its_velocity_takes_it(tmp_path):
    s = load_scenario(write(tmp_path, event(SPHERE + "velocity = [0, 0.2, 0]\nuntil = 40")),
                      MAP2)
    ev = s.obstacles[0]
    assert ev.moving
    assert ev.shape_at(4.9) is None and ev.shape_at(40.0) is None
    at15 = ev.shape_at(15.0)
    assert np.allclose(at15.center, [11, 3.5, 3]) and at15.radius == 0.4 and at15.name == ev.name
    assert np.allclose(ev.shape_at(5.0).center, [11, 1.5, 3])
    assert ev.shape.distance(np.array([11, 1.5, 3.0])) < 0 < at15.distance(np.array([11, 1.5, 3]))
