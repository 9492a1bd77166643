"""Commands beyond the basic flow: COMMAND_INT, GUIDED takeoff, LAND, set-current, partial
MISSION_START, in-process determinism, and the protocol constants against pymavlink."""

from __future__ import annotations

import numpy as np
import pytest
from sim_harness import (
    command,
    fly,
    hello,
    item,
    mavlink,
    mission_for,
    reached_until_complete,
    upload,
    wait_msg,
)

import missions
from sim import protocol
from sim.server import ServeConfig, Server


def test_enums_match_pymavlink():
    pairs = [(protocol.Cmd, "MAV_CMD_"), (protocol.Result, "MAV_RESULT_"),
             (protocol.MissionResult, "MAV_MISSION_"), (protocol.MissionType, "MAV_MISSION_TYPE_"),
             (protocol.MissionState, "MISSION_STATE_"), (protocol.Frame, "MAV_FRAME_"),
             (protocol.LandedState, "MAV_LANDED_STATE_"), (protocol.MavState, "MAV_STATE_"),
             (protocol.Severity, "MAV_SEVERITY_"), (protocol.ModeFlag, "MAV_MODE_FLAG_"),
             (protocol.Capability, "MAV_PROTOCOL_CAPABILITY_")]
    for enum, prefix in pairs:
        for member in enum:
            name = prefix + member.name
            if enum is protocol.Cmd and not hasattr(mavlink, name):
                name = "MAV_CMD_" + member.name
            assert getattr(mavlink, name) == member.value, name
    for member in protocol.Sensor:
        name = {"GYRO": "SENSOR_3D_GYRO", "ACCEL": "SENSOR_3D_ACCEL", "MAG": "SENSOR_3D_MAG",
                "PRESSURE": "SENSOR_ABSOLUTE_PRESSURE", "GPS": "SENSOR_GPS",
                "MOTOR_OUTPUTS": "SENSOR_MOTOR_OUTPUTS"}.get(member.name, member.name)
        assert getattr(mavlink, "MAV_SYS_STATUS_" + name) == member.value
    modes = mavlink.enums["COPTER_MODE"]
    for m in protocol.CopterMode:
        assert modes[m.value].name == f"COPTER_MODE_{m.name}"


def test_command_int_guided_takeoff_and_land(sim_factory):
    sim = sim_factory("--speedup", "40", vehicles=1)
    conn = sim.conns[0]
    hello(conn)

    def command_int(cmd, frame, p1=0.0, p2=0.0, z=0.0):
        conn.mav.command_int_send(1, 1, frame, cmd, 0, 0, p1, p2, 0, 0, 0, 0, z)
        ack = wait_msg(conn, "COMMAND_ACK", 3, cond=lambda m: m.command == cmd)
        return ack.result

    assert command_int(176, 0, 1, 4) == mavlink.MAV_RESULT_ACCEPTED  # GUIDED
    assert command(conn, 400, 1) == mavlink.MAV_RESULT_ACCEPTED
    home = wait_msg(conn, "GLOBAL_POSITION_INT", 3)
    assert command_int(22, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, z=10.0) == \
        mavlink.MAV_RESULT_ACCEPTED
    assert wait_msg(conn, "EXTENDED_SYS_STATE", 3,
                    cond=lambda m: m.landed_state == mavlink.MAV_LANDED_STATE_TAKEOFF)
    up = wait_msg(conn, "GLOBAL_POSITION_INT", 5, cond=lambda m: m.relative_alt >= 9999)
    assert up is not None and (up.lat, up.lon) == (home.lat, home.lon)  # straight up
    assert wait_msg(conn, "EXTENDED_SYS_STATE", 3,
                    cond=lambda m: m.landed_state == mavlink.MAV_LANDED_STATE_IN_AIR)
    assert command(conn, 400, 0) == mavlink.MAV_RESULT_FAILED  # no disarm in flight
    assert command(conn, mavlink.MAV_CMD_NAV_LAND) == mavlink.MAV_RESULT_ACCEPTED
    assert wait_msg(conn, "HEARTBEAT", 3, cond=lambda m: m.custom_mode == 9)
    # straight above its pad: it lands back on the pad (10 m at 0.5 m/s = 20 s sim)
    landed = wait_msg(conn, "EXTENDED_SYS_STATE", 5,
                      cond=lambda m: m.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND)
    assert landed is not None
    pos = wait_msg(conn, "GLOBAL_POSITION_INT", 3)
    assert pos.alt == home.alt and pos.relative_alt == 0
    hb = wait_msg(conn, "HEARTBEAT", 3)
    assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED


def test_set_current_and_partial_start(sim_factory):
    world = missions.load_map("map1")
    sim = sim_factory("--speedup", "40", vehicles=1)
    conn = sim.conns[0]
    pts = [(2, 11, 2), (3, 11, 2), (3, 12, 2), (2, 12, 2)]
    fly(conn, mission_for(world, 1, pts), start=False)
    assert command(conn, mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, 4) == mavlink.MAV_RESULT_ACCEPTED
    assert wait_msg(conn, "MISSION_CURRENT", 3, cond=lambda m: m.seq == 4)
    assert command(conn, mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, 99) == mavlink.MAV_RESULT_DENIED
    assert command(conn, 300, 0, 5) == mavlink.MAV_RESULT_ACCEPTED  # from current, up to 5
    assert reached_until_complete(conn) == [4, 5]


def test_deterministic_in_process(tmp_path):
    """Same commands at the same steps -> byte-identical flight logs (two fresh worlds)."""
    world = missions.load_map("map1")
    logs = []
    for run in range(2):
        path = tmp_path / f"run{run}.jsonl"
        srv = Server(ServeConfig(world=world, vehicles=5, out_addrs=[("127.0.0.1", 9)] * 5,
                                 log_path=str(path), seed=5))
        try:
            for v in srv.vehicles:
                v.arm(True)
                v.set_mode(protocol.CopterMode.GUIDED)
                v.takeoff(5.0 + v.id, protocol.Frame.GLOBAL_RELATIVE_ALT)
            for _ in range(300):
                srv.step()
        finally:
            srv.close()
        logs.append(path.read_bytes())
    assert logs[0] == logs[1] and len(logs[0]) > 1000
    last = [line for line in logs[0].splitlines() if b'"id":5' in line][-1]
    assert b'"armed":true' in last
    z = float(last.split(b'"xyz":[')[1].split(b"]")[0].split(b",")[2])
    assert np.isclose(z, world.vehicles[4].start[2] + 1.0)  # +10 m of 10 m/unit


def test_guided_goto_three_ways(sim_factory):
    """DO_REPOSITION (COMMAND_INT), SET_POSITION_TARGET_GLOBAL_INT and a MISSION_ITEM_INT
    with current=2 (ArduPilot's guided waypoint) each fly GUIDED straight to the point."""
    world = missions.load_map("map1")
    sim = sim_factory("--speedup", "40", vehicles=1)
    conn = sim.conns[0]
    hello(conn)
    assert command(conn, 176, 1, 4) == mavlink.MAV_RESULT_ACCEPTED
    assert command(conn, 400, 1) == mavlink.MAV_RESULT_ACCEPTED
    rel = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    targets = [(2, 11, 2.5), (3, 11, 2.5), (3, 10, 2)]
    geo = [missions.to_geodetic(world.geo, p) for p in targets]
    home_alt = missions.to_geodetic(world.geo, world.vehicles[0].start)[2]
    ints = [missions.to_int(lat, lon) for lat, lon, _ in geo]

    def arrive(k):
        m = wait_msg(conn, "GLOBAL_POSITION_INT", 10,
                     cond=lambda m: abs(m.lat - ints[k][0]) <= 1 and abs(m.lon - ints[k][1]) <= 1
                     and abs(m.alt - geo[k][2] * 1000) < 5)
        assert m is not None, f"target {k} not reached"

    conn.mav.command_int_send(1, 1, rel, mavlink.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, 0,
                              *ints[0], geo[0][2] - home_alt)
    assert wait_msg(conn, "COMMAND_ACK", 3, cond=lambda m: m.command == 192).result == 0
    arrive(0)
    # LOCAL_POSITION_NED from the spawn point: 1 unit north = 10 m, 0.5 up = -5 m down
    lpn = wait_msg(conn, "LOCAL_POSITION_NED", 3)
    assert (lpn.x, lpn.y, lpn.z) == pytest.approx((10.0, 0.0, -5.0), abs=0.02)
    conn.mav.set_position_target_global_int_send(0, 1, 1, mavlink.MAV_FRAME_GLOBAL_INT,
                                                 0b110111111000, *ints[1], geo[1][2],
                                                 0, 0, 0, 0, 0, 0, 0, 0)
    arrive(1)
    conn.mav.mission_item_int_send(1, 1, 0, mavlink.MAV_FRAME_GLOBAL_INT, 16, 2, 0, 0, 0, 0,
                                   0, *ints[2], geo[2][2], 0)
    assert wait_msg(conn, "MISSION_ACK", 3).type == mavlink.MAV_MISSION_ACCEPTED
    arrive(2)
    conn.mav.mission_request_list_send(1, 1, 0)
    assert wait_msg(conn, "MISSION_COUNT", 3).count == 1  # a guided item is not stored


def test_known_killers_refused_with_a_reason(sim_factory):
    """The values that once killed or stalled `sim serve` are refused with a STATUSTEXT, and
    the vehicle goes on (HOME_POSITION, sent every 5 s, once overflowed its altitude field)."""
    sim = sim_factory("--speedup", "40", vehicles=1)
    conn = sim.conns[0]
    hello(conn)
    denied = mavlink.MAV_RESULT_DENIED
    cases = [
        (mavlink.MAV_CMD_DO_SET_HOME, (0, 0, 0, 0, 47.39, 8.54, 3e6), "altitude"),
        (mavlink.MAV_CMD_DO_REPOSITION, (-1, 0, 0, 0, 500.0, 8.54, 10.0), "latitude"),
        (mavlink.MAV_CMD_DO_CHANGE_SPEED, (1, 1e-30, -1), "speed"),
        (mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (33, 1e30), "interval"),
        (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (float("nan"),), "arm"),
        (mavlink.MAV_CMD_DO_SET_MODE, (1, float("inf")), "custom mode"),
        (mavlink.MAV_CMD_MISSION_START, (-2**31, 0), "first item"),
    ]
    for cmd, params, word in cases:
        conn.mav.command_long_send(1, 1, cmd, 0, *params, *[0.0] * (7 - len(params)))
        text = wait_msg(conn, "STATUSTEXT", 3, cond=lambda m, w=word: w in m.text)
        assert text is not None and text.severity == mavlink.MAV_SEVERITY_WARNING, cmd
        ack = wait_msg(conn, "COMMAND_ACK", 3, cond=lambda m, c=cmd: m.command == c)
        assert ack.result == denied, (cmd, ack.result)
    # a mission item 3000 km up is refused with the parameter it is in
    items = [item(0, 16), item(1, 22, alt=10), item(2, 16, 47.39, 8.54, 3e6)]
    assert upload(conn, items) == mavlink.MAV_MISSION_INVALID_PARAM7
    for _ in range(2):  # two more periodic HOME_POSITIONs: still alive and well
        assert wait_msg(conn, "HOME_POSITION", 5) is not None
    assert sim.alive()
    sim.stop()
    assert "0 handler errors, 0 encode errors" in sim.stderr_path.read_text()
