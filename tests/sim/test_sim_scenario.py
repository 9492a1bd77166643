"""Scenarios in the simulator (sim/scenario.py): the flight clock starts with the first active
mission; an obstacle that appears in front of a vehicle flying on is a collision, one that
moves into a vehicle standing still too, where and when the geometry says; a silent lost
vehicle stops answering yet is logged landing; a vehicle lost with "land" says so and lands
still talking; a slowed vehicle flies at factor x its commanded speed, later changes
included. The real Server runs in this process over real UDP, driven with plain pymavlink."""

from __future__ import annotations

import contextlib
import json
import threading
import time

import numpy as np
import pytest
from flight_checks import check_flight, read_flight_log
from sim_harness import (
    ARENA,
    command,
    connect_udpin,
    events,
    fly,
    hello,
    mavlink,
    mission_for,
    port_of,
    wait_msg,
)

import missions
from missions.scenario import parse_scenario
from sim.server import ServeConfig, Server

SPEEDUP = 50.0
SPEED = 0.5  # [map units/s] the missions' 5 m/s at 10 m per unit


@pytest.fixture(scope="module")
def arena(tmp_path_factory):
    p = tmp_path_factory.mktemp("arena") / "arena.toml"
    p.write_text(ARENA)
    return missions.load_map(str(p))


def scenario(world, text: str):
    import tomllib

    return parse_scenario(tomllib.loads(text), "test.toml", world, default_name="test")


@contextlib.contextmanager
def served(world, scn, tmp_path, vehicles: int = 1):
    """The real Server in a thread (real UDP on 127.0.0.1), one pymavlink udpin each;
    yields (server, conns); the flight log is read with `log(tmp_path)` afterwards."""
    conns = [connect_udpin() for _ in range(vehicles)]
    server = Server(ServeConfig(world=world, vehicles=vehicles, speedup=SPEEDUP,
                                out_addrs=[("127.0.0.1", port_of(c)) for c in conns],
                                log_path=str(tmp_path / "flight.jsonl"), scenario=scn))
    stop = threading.Event()
    thread = threading.Thread(target=server.run, args=(stop.is_set,), daemon=True)
    thread.start()
    try:
        yield server, conns
    finally:
        stop.set()
        thread.join(10)
        for c in conns:
            c.close()
    assert not thread.is_alive()


def log(tmp_path) -> list[dict]:
    return [json.loads(line) for line in (tmp_path / "flight.jsonl").read_text().splitlines()]


def until(condition, timeout: float = 30.0) -> None:
    """Wait for `condition()` (a guard against a hang, not a speed limit)."""
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.01)


def scenario_lines(recs, prefix: str) -> list[dict]:
    return [r for r in recs if "id" not in r and r.get("event", "").startswith(prefix)]


EAST = [(9, 5, 2)]  # vehicle 1 of the arena: (1, 5, 2) -> (9, 5, 2), 16 s at SPEED


def test_clock_starts_with_the_mission_and_a_popup_in_front_is_a_collision(arena, tmp_path):
    scn = scenario(arena, '[[events]]\nat = 2.0\nkind = "obstacle"\nname = "wall"\n'
                          'type = "box"\nmin = [5, 4, 1]\nmax = [5.5, 6, 3]\n')
    with served(arena, scn, tmp_path) as (server, (conn,)):
        hello(conn)
        until(lambda: server.time > 3.0)  # idle for 3 s of sim time: no clock yet
        assert server.scenario.start is None
        fly(conn, mission_for(arena, 1, EAST))
        crash = wait_msg(conn, "STATUSTEXT", 30, cond=lambda m: m.text.startswith("Collision"))
        assert crash is not None and crash.text == "Collision with obstacle wall"
    recs = log(tmp_path)
    (clock,) = scenario_lines(recs, "scenario clock starts")
    start = events(recs, 1, "mission_start")[0]["t"]
    assert clock["t"] == pytest.approx(start) and start > 3.0 and clock["scenario"] == "test"
    (appears,) = scenario_lines(recs, "scenario obstacle wall appears")
    assert appears["t"] == pytest.approx(start + 2.0) and appears["at"] == 2.0
    assert appears["shape"] == {"type": "box", "min": [5, 4, 1], "max": [5.5, 6, 3]}
    samples = [r for r in recs if r.get("obstacle") == "wall" and "event" not in r]
    assert samples and min(r["t"] for r in samples) >= start + 2.0 - 1e-9
    assert not [r for r in recs if "obstacle" in r and r["t"] < start + 2.0 - 1e-9]
    (hit,) = events(recs, 1, "collision obstacle wall")
    # the sphere (radius 0.1) touches x = 5 with its centre at 4.9, 3.9 units from the start;
    # a crash is logged at the end of its step (0.02 s), where the contact was
    assert start + 3.9 / SPEED - 1e-9 <= hit["t"] <= start + 3.9 / SPEED + 0.02 + 1e-9
    assert hit["xyz"] == pytest.approx([4.9, 5, 2], abs=2e-3)  # 1e-7 deg rounding: 1.1 cm
    assert events(recs, 1, "disarmed")
    check = check_flight(tmp_path / "flight.jsonl", arena)  # touching: centre 1 radius away
    assert check.scenario_clearance[1].other == "wall"
    assert check.scenario_clearance[1].distance == pytest.approx(0.1, abs=1e-4)


def test_no_collision_with_a_popup_that_appears_behind_the_vehicle(arena, tmp_path):
    # the same box from t = 10 s: the vehicle's sphere left x = 5.5 + 0.1 at t = 9.2 s
    scn = scenario(arena, '[[events]]\nat = 10.0\nkind = "obstacle"\nname = "wall"\n'
                          'type = "box"\nmin = [5, 4, 1]\nmax = [5.5, 6, 3]\n')
    with served(arena, scn, tmp_path) as (_server, (conn,)):
        fly(conn, mission_for(arena, 1, EAST))
        done = wait_msg(conn, "STATUSTEXT", 30, cond=lambda m: m.text in (
            "Mission complete", "Collision with obstacle wall"))
        assert done is not None and done.text == "Mission complete"
    recs = log(tmp_path)
    assert scenario_lines(recs, "scenario obstacle wall appears")
    assert not events(recs, 1, "collision")
    c = check_flight(tmp_path / "flight.jsonl", arena).scenario_clearance[1]
    start = scenario_lines(recs, "scenario clock starts")[0]["t"]
    assert c.distance == pytest.approx(0.5, abs=2e-3) and c.t == pytest.approx(start + 10)


def test_a_moving_sphere_hits_a_vehicle_standing_still_when_it_reaches_it(arena, tmp_path):
    # vehicle 2 stands at (9, 5, 2); the sphere (radius 0.3) comes south along x = 9 from
    # y = 9 at 0.5 units/s: contact with the vehicle sphere (0.1) at y = 5.4, 7.2 s later
    scn = scenario(arena, '[[events]]\nat = 1.0\nkind = "obstacle"\nname = "ball"\n'
                          'type = "sphere"\ncenter = [9, 9, 2]\nradius = 0.3\n'
                          'velocity = [0, -0.5, 0]\nuntil = 30\n')
    with served(arena, scn, tmp_path, vehicles=2) as (_server, (c1, c2)):
        hello(c2, 2)
        fly(c1, mission_for(arena, 1, [(1, 8, 2)]))  # starts the clock, away from the ball
        crash = wait_msg(c2, "STATUSTEXT", 30, sysid=2,
                         cond=lambda m: m.text.startswith("Collision"))
        assert crash is not None and crash.text == "Collision with obstacle ball"
    recs = log(tmp_path)
    start = scenario_lines(recs, "scenario clock starts")[0]["t"]
    (appears,) = scenario_lines(recs, "scenario obstacle ball appears")
    assert appears["velocity"] == [0, -0.5, 0]
    (hit,) = events(recs, 2, "collision obstacle ball")
    # in its step's end (1e-9 of rounding either side: 0.34 + 1.0 + 7.2 = 8.540000000000001)
    assert start + 1.0 + 7.2 - 1e-9 <= hit["t"] <= start + 1.0 + 7.2 + 0.02 + 1e-9
    assert hit["xyz"] == [9, 5, 2] and not events(recs, 1, "collision")
    flog = read_flight_log(tmp_path / "flight.jsonl")
    (ball,) = flog.obstacles
    assert ball.t_on == pytest.approx(start + 1.0) and ball.t_off == np.inf  # the log ended
    samples = flog.samples["ball"]
    for t, shape in samples:  # where it was at each log sample: where its velocity took it
        assert shape["center"] == pytest.approx([9, 9 - 0.5 * (t - start - 1.0), 2], abs=1e-5)
        assert shape["center"] == pytest.approx(ball.at(t).center, abs=1e-5)
    end = max(r["t"] for r in recs)
    assert len(samples) == pytest.approx((end - ball.t_on) * 10, abs=2)  # 10 Hz while there


def test_a_silent_lost_vehicle_stops_answering_yet_is_logged_landing(arena, tmp_path):
    scn = scenario(arena, '[[events]]\nat = 3.0\nkind = "lost"\nvehicle = 1\n'
                          'how = "silent"\n')
    with served(arena, scn, tmp_path) as (server, (conn,)):
        fly(conn, mission_for(arena, 1, EAST))
        until(lambda: server.scenario.start is not None)
        start = server.scenario.start
        until(lambda: server.time > start + 6.0)
        while conn.recv_match(blocking=False) is not None:  # what came before and just after
            pass
        conn.mav.command_long_send(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 3, 0, 0, 0, 0, 0)
        until(lambda: server.time > start + 12.0)
        assert wait_msg(conn, ["HEARTBEAT", "COMMAND_ACK", "GLOBAL_POSITION_INT"], 0.5) is None
        until(lambda: not server.vehicles[0].armed, timeout=60)  # landed (40 s of sim time)
    recs = log(tmp_path)
    (lost,) = events(recs, 1, "scenario lost silent")
    assert lost["at"] == 3.0 and lost["t"] == pytest.approx(start + 3.0, abs=0.021)
    where = np.array(lost["xyz"])
    assert where[0] == pytest.approx(1 + 3.0 * SPEED, abs=0.02)
    after = [r for r in recs if r.get("id") == 1 and r["t"] > lost["t"]]
    assert after[0]["mode"] == "LAND" and all(r["mode"] == "LAND" for r in after)  # not AUTO
    z = [r["xyz"][2] for r in after]
    assert all(b <= a + 1e-9 for a, b in zip(z, z[1:]))  # straight down, where it was
    assert all(np.allclose(r["xyz"][:2], where[:2], atol=1e-6) for r in after)
    assert z[-1] < 0.2 and events(recs, 1, "landed") and events(recs, 1, "disarmed")
    assert len(after) > 300  # logged at 10 Hz all the way down


def test_a_vehicle_lost_with_land_says_so_and_keeps_talking(arena, tmp_path):
    scn = scenario(arena, '[[events]]\nat = 2.0\nkind = "lost"\nvehicle = 1\nhow = "land"\n')
    with served(arena, scn, tmp_path) as (_server, (conn,)):
        fly(conn, mission_for(arena, 1, EAST))
        text = wait_msg(conn, "STATUSTEXT", 30, cond=lambda m: m.text.startswith("Scenario"))
        assert text is not None and text.text == "Scenario: vehicle lost, landing"
        assert text.severity == mavlink.MAV_SEVERITY_CRITICAL
        hb = wait_msg(conn, "HEARTBEAT", 5, cond=lambda m: m.custom_mode == 9)  # LAND
        assert hb is not None
        assert command(conn, mavlink.MAV_CMD_REQUEST_MESSAGE, 242) == \
            mavlink.MAV_RESULT_ACCEPTED  # still answering
    recs = log(tmp_path)
    assert events(recs, 1, "scenario lost land") and events(recs, 1, "mode LAND")


def test_a_slowed_vehicle_flies_at_factor_times_its_commanded_speed(arena, tmp_path):
    scn = scenario(arena, '[[events]]\nat = 2.0\nkind = "slow"\nvehicle = 1\nfactor = 0.5\n')
    with served(arena, scn, tmp_path) as (server, (conn,)):
        fly(conn, mission_for(arena, 1, EAST))
        until(lambda: server.scenario.start is not None)
        start = server.scenario.start
        until(lambda: server.time > start + 5.0)
        assert command(conn, mavlink.MAV_CMD_DO_CHANGE_SPEED, 1, 2.0) == \
            mavlink.MAV_RESULT_ACCEPTED  # 2 m/s commanded: 0.1 units/s slowed
        changed = server.time
        until(lambda: server.time > changed + 3.0)
    recs = log(tmp_path)
    (slow,) = events(recs, 1, "scenario slow 0.5")
    assert slow["at"] == 2.0
    pos = [r for r in recs if r.get("id") == 1 and "event" not in r]
    t = np.array([r["t"] for r in pos])
    x = np.array([r["xyz"][0] for r in pos])
    speed = np.diff(x) / np.diff(t)

    def median(lo, hi):
        return float(np.median(speed[(t[:-1] >= lo) & (t[1:] <= hi)]))

    assert median(start + 0.2, slow["t"]) == pytest.approx(SPEED, abs=1e-4)
    assert median(slow["t"] + 0.1, start + 5.0) == pytest.approx(SPEED / 2, abs=1e-4)
    assert median(changed + 0.5, changed + 3.0) == pytest.approx(0.1, abs=1e-4)


@pytest.mark.parametrize("argv, message", [
    (["--scenario", "nope"], "sim: error: --scenario: nope: unknown scenario name (shipped"
                             " scenarios: map2-lost"),
    (["--map", "map1", "--scenario", "map2-popup"],
     "sim: error: --scenario: map2-popup: map: this scenario is for map 'map2', the map in use"
     " is 'map1'"),
    (["--vehicles", "2", "--scenario", "map2-lost"],
     "sim: error: --scenario: map2-lost: its lost event at t=28 s is for vehicle 3, but only 2"
     " are served (--vehicles 2)"),
])
def test_sim_serve_refuses_a_bad_scenario_on_one_line(argv, message):
    import io

    from sim.cli import main

    err = io.StringIO()
    argv = ["serve", "--map", "map2", *argv] if "--map" not in argv else ["serve", *argv]
    assert main(argv, out=io.StringIO(), err=err) == 2
    lines = err.getvalue().splitlines()
    assert len(lines) == 1 and lines[0].startswith(message)
