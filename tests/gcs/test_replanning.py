"""Re-planning in flight, end to end over real UDP with the real simulator process: `gcs
plan-and-upload --fly --scenario FILE` on map 2 (a pop-up box across the corridor, a sphere
drifting across two routes, a vehicle lost mid-flight) and on a random cluttered world (a
pop-up across a route). Every remaining vehicle reaches its goal, clearance (to the map's
obstacles and the scenario's, where they were) and separation hold at every instant of the
flown tracks as the simulator's flight log has them (tests/peers/flight_checks.py: the
records joined by straight lines, every waypoint reached among them), and the re-plan is
reported with its latency."""

import io
import re
import sys
from pathlib import Path

import pytest
from flight_checks import check_flight

from gcs.cli import Env, main
from missions import load_map
from planner import plan_routes

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from scenarios import scenario_toml  # noqa: E402
from worlds import make_world, to_toml  # noqa: E402

SPEEDUP = 10  # the gcs reacts in wall time: flight time = wall time x the speedup
# map2-lost: vehicle 3 falls silent at t=28.0 s and vehicle 2, behind it, comes within the
# separation of its column (where it comes down) at t=29.6 s. With the default --lost-timeout
# (1 s of flight) the gcs learns of the loss at t=29.0-29.1 and has 0.5 s of flight to hold
# vehicle 2: 50 ms of wall time at speedup 10, which a loaded machine does not grant (the
# assessment alone took 52 ms at load 14; held at 0.479 from the column, vehicle 2 breached
# the separation, and its re-plans, which may then close in by 0.02, were refused by the
# gcs's check against vehicle 3's last position three times: held for good, "the flight did
# not go as planned (vehicles 2)"). Learnt after 0.3 s of silence it has 1.2 s of flight
# (120 ms of wall); the loss and the re-plan around the column are the same.
EXTRA = {"map2-lost": ("--lost-timeout", "0.3")}
REPLAN = re.compile(r"re-plan (\d+) at t=([\d.]+) s: (.*); re-planned ([\d, ]+); verified in"
                    r" ([\d.]+) s \(event to verified missions; planning [\d.]+ s\)")


def _fly(tmp: Path, map_arg: str, scenario: str, *extra: str):
    out, err = io.StringIO(), io.StringIO()
    log = tmp / "flight.jsonl"
    code = main(["plan-and-upload", "--map", map_arg, "--fly", "--speedup", str(SPEEDUP),
                 "--scenario", scenario, "--sim-log", str(log), "--no-rrd", *extra],
                Env(stdout=out, stderr=err))
    return code, out.getvalue(), err.getvalue(), log


def _rows(out: str) -> dict[int, str]:
    """vehicle id -> the flight table's goal column."""
    return {int(r[0]): r[1] for r in (ln.split() for ln in out.splitlines())
            if len(r) > 2 and r[0].isdigit() and r[1] in ("yes", "NO", "CRASH", "LOST")}


@pytest.mark.parametrize("name", ["map2-popup", "map2-moving-sphere", "map2-lost"])
def test_every_remaining_vehicle_reaches_its_goal_after_a_reported_replan(name, tmp_path):
    """One flight per scenario, and one test: the verdict and the flight log's check of the
    same flight (two tests sharing a module-scoped flight made the three flights one 25-30 s
    unit on one worker)."""
    code, out, err, log = _fly(tmp_path, "map2", name, *EXTRA.get(name, ()))
    assert code == (1 if name == "map2-lost" else 0), out + err  # a lost vehicle: exit 1
    replans = REPLAN.findall(out)
    assert replans, out + err
    for *_, ids, latency in replans:
        assert float(latency) > 0 and ids.strip()
    rows = _rows(out)
    if name == "map2-lost":
        assert rows.pop(3) == "LOST"
        assert "vehicle 3 lost (no HEARTBEAT or position" in out
        assert "gcs: error: vehicles 3 lost in flight (every other vehicle reached" in err
    else:
        assert "obstacle" in replans[0][2]
    assert set(rows.values()) == {"yes"}, out + err
    # clearance and separation hold at every instant of the flight log
    world = load_map("map2")
    check = check_flight(log, world)
    assert not check.violations(world.radius, world.separation), out
    if name != "map2-lost":  # the scenario's obstacle was met by none
        assert check.scenario_clearance


def test_a_popup_across_a_route_in_a_random_cluttered_world(tmp_path):
    world = make_world("boxes", size=16, obstacles=12, vehicles=4, seed=3)
    (tmp_path / "world.toml").write_text(to_toml(world))
    plan = plan_routes(world, seed=0)  # as gcs will plan it (same seed)
    (tmp_path / "popup.toml").write_text(scenario_toml("popup", world, plan, seed=1))
    code, out, err, log = _fly(tmp_path, str(tmp_path / "world.toml"),
                               str(tmp_path / "popup.toml"))
    assert code == 0, out + err
    assert REPLAN.search(out), out
    assert set(_rows(out).values()) == {"yes"}
    check = check_flight(log, world)
    assert not check.violations(world.radius, world.separation)
