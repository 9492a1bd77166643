"""The flight-log checker (tests/peers/flight_checks.py) on hand-made logs: it catches what
happens between two log samples (a track through a box, a moving sphere through a vehicle, two
vehicles crossing), measures clearance while a vehicle flies and separation while one of a
pair does, and states its interpolation bound."""

from __future__ import annotations

import json

import numpy as np
import pytest
from flight_checks import check_flight, read_flight_log

import missions

WORLD = missions.World(name="w", lo=[0, 0, 0], hi=[10, 10, 6],
                       obstacles=(missions.Box(lo=[4, 4, 0], hi=[6, 6, 1], name="block"),),
                       vehicles=(missions.Vehicle(id=1, start=(0, 5, 2), goal=(10, 5, 2)),
                                 missions.Vehicle(id=2, start=(5, 0, 2), goal=(5, 10, 2))))


def pos(t, vid, xyz, armed=True, **extra):
    return {"t": t, "id": vid, "xyz": list(xyz), "mode": "AUTO", "armed": armed, **extra}


def straight(vid, a, b, t0, t1, every=1.0, armed=True):
    """Records every `every` s of a straight flight a -> b over [t0, t1]."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return [pos(t, vid, a + (b - a) * (t - t0) / (t1 - t0), armed)
            for t in np.arange(t0, t1 + 1e-9, every)]


def write(tmp_path, recs) -> str:
    p = tmp_path / "log.jsonl"
    p.write_text("".join(json.dumps(r) + "\n" for r in recs))
    return str(p)


def test_a_track_through_a_box_between_two_samples_is_caught(tmp_path):
    # vehicle 1 flies z = 0.5 through the box (x 4..6) between samples at x = 3.5 and 6.5
    recs = straight(1, (0.5, 5, 0.5), (9.5, 5, 0.5), 0.0, 3.0)
    check = check_flight(write(tmp_path, recs), WORLD)
    c = check.clearance[1]
    assert c.distance < -0.4 and c.other == "block" and 1.0 < c.t < 2.0
    assert check.violations(0.1, 0.5) == [f"{c} (radius 0.1)"]
    assert check.interpolation == pytest.approx(0.0, abs=1e-6)  # straight at constant speed


def test_clearance_is_the_exact_distance_within_the_stated_bound(tmp_path):
    recs = straight(1, (0.5, 5, 1.3), (9.5, 5, 1.3), 0.0, 3.0)  # 0.3 over the box's top
    check = check_flight(write(tmp_path, recs), WORLD)
    assert check.clearance[1].distance == pytest.approx(0.3, abs=1e-9)
    assert check.violations(0.1, 0.5) == [] and check.violations(0.31, 0.5)


def test_only_flying_stretches_count(tmp_path):
    # on the box's top (1e-4 above it) disarmed, armed, up to z = 3, down again, disarmed;
    # then (disarmed) the log puts it inside the box: not flying, not counted
    top = (5, 5, 1.0001)
    recs = ([pos(0.0, 1, top, armed=False), pos(1.0, 1, top, event="armed")]
            + straight(1, top, (5, 5, 3), 1.0, 3.0)[1:]
            + straight(1, (5, 5, 3), top, 3.0, 5.0)[1:]
            + [pos(5.0, 1, top, armed=False, event="disarmed"),
               pos(6.0, 1, (5, 5, 0.5), armed=False)])
    check = check_flight(write(tmp_path, recs), WORLD)
    assert check.clearance[1].distance == pytest.approx(1e-4, abs=1e-9)  # the touchdown
    assert check.clearance[1].t in (1.0, 5.0)
    recs[-2]["armed"] = True  # still armed when the log puts it inside: counted
    assert check_flight(write(tmp_path, recs), WORLD).clearance[1].distance == \
        pytest.approx(-0.5)


def test_a_moving_sphere_through_a_hovering_vehicle_is_caught(tmp_path):
    # vehicle 2 hovers at (5, 8, 2); a sphere (r 0.3) moves east along y = 8 from x = 1 at
    # 1 unit/s from t = 2: its centre passes the vehicle at t = 6, between log samples 2 s apart
    recs = [{"t": 0.0, "event": "scenario clock starts", "scenario": "s"}]
    recs += straight(2, (5, 8, 2), (5, 8, 2), 0.0, 10.0, every=2.0)
    recs.append({"t": 2.0, "at": 2.0, "event": "scenario obstacle ball appears",
                 "obstacle": "ball", "shape": {"type": "sphere", "center": [1, 8, 2],
                                               "radius": 0.3}, "velocity": [1, 0, 0]})
    recs.append({"t": 9.0, "at": 9.0, "event": "scenario obstacle ball gone",
                 "obstacle": "ball"})
    check = check_flight(write(tmp_path, recs), WORLD)
    c = check.scenario_clearance[2]
    assert c.other == "ball" and c.distance == pytest.approx(-0.3, abs=1e-6)
    assert c.t == pytest.approx(6.0, abs=0.01) and check.clock == 0.0
    assert check.violations(0.1, 0.5, vehicles=[1]) == []
    assert check.violations(0.1, 0.5, vehicles=[2]) == [f"{c} (radius 0.1)"]
    # the same sphere 0.5 north of the vehicle: 0.2 clear, exactly, at the same moment
    recs[-2]["shape"]["center"] = [1, 8.5, 2]
    c = check_flight(write(tmp_path, recs), WORLD).scenario_clearance[2]
    assert c.distance == pytest.approx(0.2, abs=1e-9) and c.t == pytest.approx(6.0, abs=0.01)
    # ... and gone at t = 5, before it got there: never near (it was at x = 4 then)
    recs[-1]["t"] = 5.0
    c = check_flight(write(tmp_path, recs), WORLD).scenario_clearance[2]
    assert c.distance == pytest.approx(np.hypot(1, 0.5) - 0.3, abs=1e-6)
    assert read_flight_log(write(tmp_path, recs)).obstacles[0].t_off == 5.0


def test_two_vehicles_crossing_between_samples_are_caught_with_pair_and_time(tmp_path):
    # both cross (5, 5, 3) at t = 5.05; samples every 1 s (at 5.0 they are 0.07 apart)
    recs = (straight(1, (0, 5, 3), (10, 5, 3), 0.05, 10.05)
            + straight(2, (5, 0, 3), (5, 10, 3), 0.05, 10.05))
    check = check_flight(write(tmp_path, recs), WORLD)
    sep = check.separation()
    assert (sep.vehicle, sep.other) == (1, 2)
    assert sep.distance == pytest.approx(0.0, abs=1e-9) and sep.t == pytest.approx(5.05)
    assert check.violations(0.1, 0.5) == [f"{sep} (separation 0.5)"]
    assert check.separation([1]) is None
    # vehicle 2 landed (disarmed) where vehicle 1 flies: still in its way; neither flying: not
    recs = straight(1, (0, 5, 3.3), (10, 5, 3.3), 0.0, 10.0) + [
        pos(t, 2, (5, 5, 3), armed=False) for t in (0.0, 10.0)]
    sep = check_flight(write(tmp_path, recs), WORLD).separation()
    assert sep.distance == pytest.approx(0.3) and sep.t == pytest.approx(5.0)
    recs = [{**r, "armed": False} for r in recs]
    assert check_flight(write(tmp_path, recs), WORLD).separation() is None


def test_an_unlogged_corner_widens_the_stated_bound(tmp_path):
    # (0, 2, 2) -> (2, 2, 2) -> (2, 4, 2) at 1 unit/s, logged only at t = 0 and t = 4
    recs = [pos(0.0, 1, (0, 2, 2)), pos(1.0, 1, (1, 2, 2)), pos(4.0, 1, (2, 4, 2))]
    check = check_flight(write(tmp_path, recs), WORLD, speed=1.0)
    # the chord from (1, 2, 2) to (2, 4, 2) is sqrt(5) long, 3 s were flown: (sqrt(9 - 5)) / 2
    assert check.interpolation == pytest.approx(1.0)
    assert check_flight(write(tmp_path, recs), WORLD).interpolation == pytest.approx(
        np.sqrt(max((3.0 * 1.0) ** 2 - 5.0, 0)) / 2)  # fastest chord: 1 unit/s as well
