"""The map file's strict schema: unknown tables and keys are refused with the nearest known
name, every number is finite and in its documented range, and sizes that would make planning
run away are refused up front with the figure and the limit."""

from pathlib import Path

import pytest

from missions import MapError, load_map

GOOD = """
name = "t"
[bounds]
min = [0, 0, 0]
max = [10, 10, 10]
[vehicles]
starts = [[1, 1, 1], [2, 2, 2]]
goals = [[9, 9, 9], [8, 8, 8]]
[[obstacles]]
type = "sphere"
center = [5, 5, 5]
radius = 1
"""


def load(tmp_path, text: str):
    p = tmp_path / "m.toml"
    p.write_text(text)
    return load_map(str(p))


def refused(tmp_path, text: str) -> str:
    with pytest.raises(MapError) as e:
        load(tmp_path, text)
    assert "\n" not in str(e.value) and str(e.value).startswith(str(tmp_path / "m.toml"))
    return str(e.value)


@pytest.mark.parametrize("edit, message", [
    (("[[obstacles]]", "[[obstacle]]"), "obstacle: unknown table; did you mean obstacles?"),
    (("[[obstacles]]", "[[ob0tacles]]"), "ob0tacles: unknown table; did you mean obstacles?"),
    (("radius = 1", "radious = 1"), "obstacles[0].radious: unknown key; did you mean radius?"),
    (("[vehicles]", "[vehicles]\naltiqude = 3"), "vehicles.altiqude: unknown key"),
    (('name = "t"', 'name = "t"\naltiqude = 3'), "altiqude: unknown key; did you mean altitude?"),
    (("[bounds]", "[bound]"), "bound: unknown table; did you mean bounds?"),
    (('type = "sphere"', 'tpe = "sphere"'), "obstacles[0].tpe: unknown key; did you mean type?"),
    (('type = "sphere"', 'type = "box"'), "obstacles[0].center: unknown key"),
])
def test_unknown_tables_and_keys_are_refused_with_a_suggestion(tmp_path, edit, message):
    text = GOOD.replace(*edit)
    assert text != GOOD
    assert message in refused(tmp_path, text)


@pytest.mark.parametrize("edit, message", [
    (("max = [10, 10, 10]", "max = [1e308, 10, 10]"), "bounds.max[0]: must be <= 1e+06"),
    (("max = [10, 10, 10]", "max = [1e5, 10, 10]"), "extent 100000 on axis x is outside the supported"),
    (("max = [10, 10, 10]", "max = [1e-9, 10, 10]"), "extent 1e-09 on axis x is outside"),
    (("[1, 1, 1], [2", f"[{'9' * 300}, 1, 1], [2"), "an integer of 300 digits"),
    (("[1, 1, 1], [2", "[-1e308, 1, 1], [2"), "vehicles.starts[0][0]: must be >= -1e+06"),
    (('name = "t"', 'name = "../escaped"'), "name: '../escaped' is not a usable name"),
    (("[vehicles]", "[vehicles]\nradius = 6"), "vehicles.radius: must be <= 5"),
    (("[vehicles]", "[vehicles]\nseparation = 0"), "vehicles.separation: must be >= 0.01"),
    (("radius = 1", "radius = nan"), "obstacles[0].radius: non-finite number nan"),
    (("radius = 1", "radius = true"), "obstacles[0].radius: expected a number, got True"),
    (("max = [10, 10, 10]\n", 'max = [10, 200, 10]\n[geo]\nhome = [89, 0, 0]\nscale = 1000\n'),
     "map corner (0, 200, 0) is at latitude 90.8"),
    (("[bounds]", '[geo]\nhome = [95, 0, 0]\n[bounds]'), "geo.home: latitude/longitude out of range"),
    (("[bounds]", '[geo]\nscale = 0\n[bounds]'), "geo.scale: must be >= 0.001"),
])
def test_numbers_are_finite_and_in_range(tmp_path, edit, message):
    text = GOOD.replace(*edit)
    assert text != GOOD
    assert message in refused(tmp_path, text)


def test_a_thousand_vehicles_are_refused_up_front(tmp_path):
    pts = ", ".join(f"[{1 + i % 30 * 0.3:.1f}, {1 + i // 30 * 0.2:.1f}, 1]" for i in range(1000))
    text = GOOD.replace("starts = [[1, 1, 1], [2, 2, 2]]", f"starts = [{pts}]")
    assert refused(tmp_path, text).endswith("vehicles.starts: 1000 vehicles: at most 255 are supported")


def grid(n: int, z: float) -> str:
    return ", ".join(f"[{0.5 + i % 10 * 0.9:.1f}, {0.5 + i // 10 * 0.9:.1f}, {z}]" for i in range(n))


@pytest.mark.parametrize("vehicles, message", [
    (f"starts = [{grid(110, 1)}]\ngoals = [{grid(110, 9)}]",
     "vehicles.starts: 110 vehicles: at most 100 can be planned"),
    ("starts = [[1, 1, 1], [2, 2, 2]]\ngoals = [[1, 1, 1], [8, 8, 8]]",
     "vehicles.goals[0]: vehicle 1 goal (1, 1, 1) is 0 from its start: nothing to plan"),
])
def test_maps_the_simulator_serves_but_the_planner_refuses(tmp_path, vehicles, message):
    """A fleet parked on its pads (goal = start) or 110 vehicles is a valid map for `sim
    serve`; planning it is refused up front, not attempted."""
    from missions import check_plannable

    text = GOOD.replace("starts = [[1, 1, 1], [2, 2, 2]]\ngoals = [[9, 9, 9], [8, 8, 8]]", vehicles)
    world = load(tmp_path, text)
    with pytest.raises(MapError) as e:
        check_plannable(world, "m.toml")
    assert str(e.value).startswith(f"m.toml: {message}")


def test_map_source_is_absolute_and_a_directory_is_no_map(tmp_path, monkeypatch):
    (tmp_path / "m.toml").write_text(GOOD)
    monkeypatch.chdir(tmp_path)
    world = load_map("m.toml")
    assert world.source == str(tmp_path / "m.toml") and Path(world.source).is_absolute()
    assert load_map("map2").source == "map2"  # shipped maps by name
    (tmp_path / "d.toml").mkdir()
    with pytest.raises(MapError, match="no such map file"):
        load_map("d.toml")
    (tmp_path / "b.toml").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(MapError, match="not a text file"):
        load_map("b.toml")


def test_too_much_planning_work_is_refused_up_front(tmp_path):
    starts = ", ".join(f"[{0.5 + i * 0.45:.2f}, 0.5, 1]" for i in range(20))
    goals = ", ".join(f"[{0.5 + i * 0.45:.2f}, 9.5, 9]" for i in range(20))
    boxes = "".join(f"[[obstacles]]\nmin = [{0.2 + i % 25 * 0.39:.2f}, {0.5 + i // 25 * 0.38:.2f}, 5]\n"
                    f"max = [{0.3 + i % 25 * 0.39:.2f}, {0.6 + i // 25 * 0.38:.2f}, 5.1]\n"
                    for i in range(600))
    text = (GOOD.split("[vehicles]")[0] + f"[vehicles]\nstarts = [{starts}]\ngoals = [{goals}]\n"
            + boxes)
    from missions import check_plannable

    with pytest.raises(MapError) as e:
        check_plannable(load(tmp_path, text))
    assert str(e.value).endswith(
        "obstacles: 20 vehicles x obstacle cost 6,000 (a box or sphere 10, a convex obstacle 1 per"
        " face) = 120,000: at most 100,000 (planning would take minutes)")
