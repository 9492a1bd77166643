"""A ground station on the same machine connects without extra flags: heartbeats, identity,
telemetry rates and the start-up lines a parent process waits for."""

from __future__ import annotations

import itertools
import re
import time

from sim_harness import collect_sim_time, command, hello, mavlink, port_of, wait_msg


def test_startup_lines_and_heartbeat_identity(sim_factory):
    sim = sim_factory(vehicles=2)  # the process prints the same (the test below)
    assert sim.stdout_lines[-1] == "ready"
    for i, conn in enumerate(sim.conns):
        port = conn.port.getsockname()[1]
        assert f"vehicle {i + 1} sysid {i + 1} -> 127.0.0.1:{port}" in sim.stdout_lines
        hb = hello(conn, sysid=i + 1)
        assert hb.get_srcComponent() == 1
        assert hb.type == mavlink.MAV_TYPE_QUADROTOR
        assert hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        assert conn.flightmode == "STABILIZE"  # pymavlink decodes ArduCopter modes
        assert hb.get_header().mlen and conn.WIRE_PROTOCOL_VERSION == "2.0"


def test_a_thread_of_the_tests_serves_as_the_process_does(sim_factory):
    """sim_factory serves `sim serve` in a thread of the test process unless asked for the
    process (tests/sim/sim_harness.py): for the same command, the same lines on stdout and in
    the log, the same exit status, and the vehicles answer alike."""
    def numbers_out(lines):
        return [re.sub(r"\d+(\.\d+)?", "N", line) for line in lines]

    runs = []
    for process in (True, False):
        sim = sim_factory("--speedup", "10", vehicles=2, process=process)
        assert sim.stdout_lines == [f"vehicle {i + 1} sysid {i + 1} -> 127.0.0.1:{port_of(c)}"
                                    for i, c in enumerate(sim.conns)] + ["ready"]
        for i, conn in enumerate(sim.conns):
            assert hello(conn, sysid=i + 1).autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        assert sim.stop() == 0
        runs.append((numbers_out(sim.stdout_lines),
                     numbers_out(sim.stderr_path.read_text().splitlines())))
    assert runs[0] == runs[1]
    assert runs[0][0][-1] == "ready" and len(runs[0][1]) == 5  # 2 listening, 2 counts, stopped


def test_telemetry_and_requests(sim_factory):
    sim = sim_factory("--speedup", "20", vehicles=1)
    conn = sim.conns[0]
    hello(conn)
    seen = collect_sim_time(conn, 4.95)  # 5 sim seconds of positions
    for name in ("HEARTBEAT", "SYS_STATUS", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED",
                 "ATTITUDE", "EXTENDED_SYS_STATE", "MISSION_CURRENT", "HOME_POSITION"):
        assert name in seen, f"{name} not streamed"
    gpi = seen["GLOBAL_POSITION_INT"]
    # 10 Hz in sim time: consecutive time_boot_ms 100 ms apart, about 50 in 5 sim seconds
    steps = {b.time_boot_ms - a.time_boot_ms for a, b in itertools.pairwise(gpi)}
    assert steps == {100}
    assert 20 <= len(gpi) <= 60
    assert 2 <= len(seen["HEARTBEAT"]) <= 7
    st = seen["SYS_STATUS"][-1]
    gps = mavlink.MAV_SYS_STATUS_SENSOR_GPS
    assert st.onboard_control_sensors_present & gps and st.onboard_control_sensors_health & gps
    assert seen["EXTENDED_SYS_STATE"][-1].landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND
    assert command(conn, mavlink.MAV_CMD_REQUEST_MESSAGE, 148) == mavlink.MAV_RESULT_ACCEPTED
    ver = wait_msg(conn, "AUTOPILOT_VERSION", 3)
    for cap in ("MISSION_INT", "COMMAND_INT", "MAVLINK2"):
        assert ver.capabilities & getattr(mavlink, f"MAV_PROTOCOL_CAPABILITY_{cap}")
    assert command(conn, mavlink.MAV_CMD_GET_HOME_POSITION) == mavlink.MAV_RESULT_ACCEPTED
    home = wait_msg(conn, "HOME_POSITION", 3)
    assert home is not None
    assert abs(home.altitude - gpi[-1].alt) < 2  # spawned on the pad at home
    assert command(conn, 31999) == mavlink.MAV_RESULT_UNSUPPORTED  # unknown: never silence
    assert command(conn, mavlink.MAV_CMD_REQUEST_MESSAGE, 9999) == mavlink.MAV_RESULT_UNSUPPORTED
    # SET_MESSAGE_INTERVAL: ATTITUDE off
    assert command(conn, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 30, -1) == \
        mavlink.MAV_RESULT_ACCEPTED
    collect_sim_time(conn, 0.5)  # what was on its way before
    assert "ATTITUDE" not in collect_sim_time(conn, 3.0)  # none in 3 sim seconds


def test_params(sim_factory):
    sim = sim_factory(vehicles=1)
    conn = sim.conns[0]
    hello(conn)
    conn.mav.param_request_list_send(1, 1)
    names = set()
    deadline = time.monotonic() + 3
    types = {}
    count = None
    while time.monotonic() < deadline and (count is None or len(types) < count):
        m = wait_msg(conn, "PARAM_VALUE", 0.5)
        if m:
            types[m.param_id], count = m.param_type, m.param_count
            names.add(m.param_id)
    t = mavlink  # ArduCopter's names and types
    assert {"SYSID_THISMAV": t.MAV_PARAM_TYPE_INT8, "WPNAV_SPEED": t.MAV_PARAM_TYPE_REAL32,
            "RTL_ALT": t.MAV_PARAM_TYPE_INT32, "ARMING_CHECK": t.MAV_PARAM_TYPE_INT32,
            "FENCE_ENABLE": t.MAV_PARAM_TYPE_INT8, "FENCE_ACTION": t.MAV_PARAM_TYPE_INT8,
            "LAND_SPEED": t.MAV_PARAM_TYPE_INT16, "SIM_SPEEDUP": t.MAV_PARAM_TYPE_REAL32}.items() \
        <= types.items()
    # PARAM_SET keeps the parameter's type whatever the request says; fractions of an
    # integer parameter are refused (the unchanged value comes back)
    conn.mav.param_set_send(1, 1, b"RTL_ALT", 2500, mavlink.MAV_PARAM_TYPE_REAL32)
    m = wait_msg(conn, "PARAM_VALUE", 3, cond=lambda m: m.param_id == "RTL_ALT")
    assert (m.param_value, m.param_type) == (2500, mavlink.MAV_PARAM_TYPE_INT32)
    conn.mav.param_set_send(1, 1, b"RTL_ALT", 2500.5, mavlink.MAV_PARAM_TYPE_INT32)
    m = wait_msg(conn, "PARAM_VALUE", 3, cond=lambda m: m.param_id == "RTL_ALT")
    assert m.param_value == 2500
    conn.mav.param_set_send(1, 1, b"CRUISE_SPEED", 7.5, mavlink.MAV_PARAM_TYPE_REAL32)
    m = wait_msg(conn, "PARAM_VALUE", 3, cond=lambda m: m.param_id == "CRUISE_SPEED")
    assert m.param_value == 7.5
    conn.mav.param_request_read_send(1, 1, b"WPNAV_SPEED", -1)
    assert wait_msg(conn, "PARAM_VALUE", 3, cond=lambda m: m.param_id == "WPNAV_SPEED") \
        .param_value == 750.0  # the same speed in ArduCopter's cm/s
    conn.mav.param_set_send(1, 1, b"SYSID_THISMAV", 9, mavlink.MAV_PARAM_TYPE_REAL32)
    m = wait_msg(conn, "PARAM_VALUE", 3, cond=lambda m: m.param_id == "SYSID_THISMAV")
    assert m.param_value == 1  # read-only: the answer is the unchanged value


def test_default_port_scheme_base_plus_step(sim_factory):
    """Without --out-ports, vehicle i sends to base_port + port_step * i (like MAVProxy's
    14550 + 10 i outputs); the base is picked free here, never fixed."""
    import random

    from sim_harness import mavutil

    for _ in range(50):
        base, conns = random.randint(20000, 60000), []
        try:
            for i in range(2):
                conns.append(mavutil.mavlink_connection(f"udpin:127.0.0.1:{base + 7 * i}",
                                                        dialect="ardupilotmega"))
            break
        except OSError:
            for c in conns:
                c.close()
    sim = sim_factory("--base-port", str(base), "--port-step", "7", vehicles=2, conns=[],
                      explicit_ports=False)
    sim.conns = conns
    assert f"vehicle 2 sysid 2 -> 127.0.0.1:{base + 7}" in sim.stdout_lines
    for i, conn in enumerate(conns):
        hb = hello(conn, sysid=i + 1)
        assert hb.get_srcSystem() == i + 1


def test_arducopter_heartbeat_telemetry_and_services(sim_factory):
    """What ArduCopter sends and answers beyond the basics: base_mode 81/217 and STANDBY on
    the ground, GPS_RAW_INT, BATTERY_STATUS, VFR_HUD, SYSTEM_TIME, GET_MESSAGE_INTERVAL,
    REQUEST_DATA_STREAM, a MAVFTP NAK, MISSION_WRITE_PARTIAL_LIST."""
    from sim_harness import command, download, item, upload

    sim = sim_factory("--speedup", "20", vehicles=1)
    conn = sim.conns[0]
    hb = hello(conn)
    assert (hb.base_mode, hb.system_status) == (81, mavlink.MAV_STATE_STANDBY)
    assert command(conn, 176, 1, 4) == mavlink.MAV_RESULT_ACCEPTED  # GUIDED
    assert command(conn, 400, 1) == mavlink.MAV_RESULT_ACCEPTED
    hb = wait_msg(conn, "HEARTBEAT", 3, cond=lambda m: m.base_mode == 217)
    assert hb.system_status == mavlink.MAV_STATE_STANDBY  # armed, still on the ground
    assert command(conn, 22, 0, 0, 0, 0, 0, 0, 5) == mavlink.MAV_RESULT_ACCEPTED
    assert wait_msg(conn, "HEARTBEAT", 5, cond=lambda m: m.system_status == 4)  # ACTIVE
    gps = wait_msg(conn, "GPS_RAW_INT", 3)
    assert (gps.fix_type, gps.satellites_visible) == (3, 10)
    bat = wait_msg(conn, "BATTERY_STATUS", 3)
    assert bat.voltages[:4] == [4200] * 4 and 0 < bat.battery_remaining <= 100
    assert wait_msg(conn, "SYS_STATUS", 3).voltage_battery == 16800
    hud = wait_msg(conn, "VFR_HUD", 3)
    assert hud.throttle == 50 and hud.alt > 0
    assert wait_msg(conn, "SYSTEM_TIME", 3).time_unix_usec > 1_600_000_000 * 10**6
    # message intervals: read back, and changed by REQUEST_DATA_STREAM(POSITION, 2 Hz)
    conn.mav.command_long_send(1, 1, mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, 0, 33, 0, 0, 0, 0,
                               0, 0)
    assert wait_msg(conn, "MESSAGE_INTERVAL", 3).interval_us == 100_000
    conn.mav.request_data_stream_send(1, 1, mavlink.MAV_DATA_STREAM_POSITION, 2, 1)
    conn.mav.command_long_send(1, 1, mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, 0, 33, 0, 0, 0, 0,
                               0, 0)
    assert wait_msg(conn, "MESSAGE_INTERVAL", 3).interval_us == 500_000
    # MAVFTP: OpenFileRO gets a NAK FileNotFound for the same sequence + 1, at once
    req = bytearray(251)
    req[0:2], req[3] = (7).to_bytes(2, "little"), 4
    conn.mav.file_transfer_protocol_send(0, 1, 1, list(req))
    ftp = wait_msg(conn, "FILE_TRANSFER_PROTOCOL", 3)
    assert ftp.payload[0] == 8 and ftp.payload[3:6] == [129, 1, 4] and ftp.payload[12] == 10
    # MISSION_WRITE_PARTIAL_LIST replaces items 2..3 only
    items = [item(k, 16, -35.3632, 149.1652 + 1e-5 * k, 10.0) for k in range(6)]
    assert upload(conn, items) == mavlink.MAV_MISSION_ACCEPTED
    conn.mav.mission_write_partial_list_send(1, 1, 2, 3, 0)
    for k in (2, 3):
        req = wait_msg(conn, "MISSION_REQUEST_INT", 3)
        assert req.seq == k
        conn.mav.mission_item_int_send(1, 1, **{**items[k], "z": 20.0})
    assert wait_msg(conn, "MISSION_ACK", 3).type == mavlink.MAV_MISSION_ACCEPTED
    assert [m.z for m in download(conn)[1:]] == [10.0, 20.0, 20.0, 10.0, 10.0]
    conn.mav.mission_write_partial_list_send(1, 1, 4, 9, 0)  # past the end
    assert wait_msg(conn, "MISSION_ACK", 3).type == mavlink.MAV_MISSION_ERROR
