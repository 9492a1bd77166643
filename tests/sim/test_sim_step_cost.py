"""The simulator's cheaper step (issue 12) gives the same answers as the full work."""

from __future__ import annotations

import numpy as np

from missions import load_map
from sim.collision import ObstacleContacts, SweptSphere, VehicleContacts, vehicle_contacts


def test_vehicle_contacts_with_the_gap_check_finds_exactly_what_the_full_check_finds():
    rng = np.random.default_rng(12)
    radius, n = 0.1, 6
    contacts = VehicleContacts(radius)
    pos = rng.uniform(0, 3, (n, 3))
    found = skipped = 0
    for step in range(3000):
        p0 = pos.copy()
        if step % 500 == 250:  # a jump (a crash moved one back): never trusted
            p0[step % n] = rng.uniform(0, 3, 3)
        moves = rng.normal(0, 0.02, (n, 3)) * (rng.random(n) < 0.8)[:, None]
        p1 = np.clip(p0 + moves, 0, 3)
        moving = np.any(p0 != p1, axis=1)
        before = contacts._spent
        got = contacts(p0, p1, moving)
        skipped += contacts._spent > before and contacts._spent < contacts._gap
        assert got == vehicle_contacts(p0, p1, moving, radius), step
        found += len(got)
        pos = p1
    assert found > 10  # vehicles did meet
    assert skipped > 1000  # and most steps were not checked in full


def test_link_packs_the_same_bytes_as_pymavlink():
    import socket

    from sim.faults import FaultConfig, FaultyChannel
    from sim.link import Link, mavlink

    ours, peer = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
    link = Link(sysid=7, host="127.0.0.1", out_addr=("127.0.0.1", 0), sock=ours,
                tx=FaultyChannel(FaultConfig(), np.random.default_rng(0)),
                rx=FaultyChannel(FaultConfig(), np.random.default_rng(1)))

    class Frames(list):
        def write(self, b):
            self.append(bytes(b))

    ref = mavlink.MAVLink(Frames(), srcSystem=7, srcComponent=1)
    messages = [  # zeros at the end, all zeros, arrays, text, extensions left out
        ("heartbeat", dict(type=2, autopilot=3, base_mode=81, custom_mode=0, system_status=3,
                           mavlink_version=3)),
        ("global_position_int", dict(time_boot_ms=1234, lat=-473977418, lon=85455939,
                                     alt=500000, relative_alt=0, vx=0, vy=0, vz=0, hdg=0)),
        ("attitude", dict(time_boot_ms=0, roll=0.0, pitch=0.0, yaw=0.0, rollspeed=0.0,
                          pitchspeed=0.0, yawspeed=0.0)),
        ("battery_status", dict(id=0, battery_function=0, type=1, temperature=32767,
                                voltages=[4200] * 4 + [0xFFFF] * 6, current_battery=1500,
                                current_consumed=3, energy_consumed=-1, battery_remaining=99)),
        ("statustext", dict(severity=6, text=b"Mission complete")),
        ("mission_item_reached", dict(seq=300)),
    ] * 150  # past sequence number 255
    got = []
    for name, fields in messages:
        link.send(name, **fields)
        getattr(ref, name + "_send")(**fields)
        got.append(peer.recv(65535))
    assert got == ref.file
    assert len({f[4] for f in got}) == 256
    link.close()
    peer.close()


def test_obstacle_contacts_with_the_clearance_check_find_exactly_what_the_full_check_finds():
    world = load_map("map2").embedded()
    swept = SweptSphere(world.obstacles, world.radius)
    contacts = ObstacleContacts(swept)
    rng = np.random.default_rng(12)
    lo, hi = np.asarray(world.lo, float), np.asarray(world.hi, float)
    n = 5
    pos = rng.uniform(lo, hi, (n, 3))
    found = skipped = 0
    for step in range(2000):
        p0 = pos.copy()
        if step % 400 == 200:  # a jump: never trusted
            p0[step % n] = rng.uniform(lo, hi)
        moves = rng.normal(0, 0.05, (n, 3)) * (rng.random(n) < 0.8)[:, None]
        p1 = np.clip(p0 + moves, lo, hi)
        moving = np.any(p0 != p1, axis=1)
        idx = np.flatnonzero(moving)
        full = [(int(idx[k]), j, t) for k, j, t in swept.hits(p0[idx], p1[idx])]
        got = contacts(p0, p1, moving)
        skipped += contacts._spent.any()  # not reset: no full check this step
        assert got == full, step
        found += len(got)
        pos = p1
    assert found > 10
    assert skipped > 200


def test_link_packs_every_message_the_simulator_sends_as_pymavlink_and_refuses_the_same():
    """Messages packed in one struct.pack (extension fields left to their defaults, char
    fields, zeros), those with numeric arrays (pymavlink's), and bad fields: what pymavlink
    refuses is counted as an encode error and sent as nothing, the sequence not advanced."""
    import socket

    from sim.faults import FaultConfig, FaultyChannel
    from sim.link import Link, mavlink

    ours, peer = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
    peer.setblocking(False)
    link = Link(sysid=3, host="127.0.0.1", out_addr=("127.0.0.1", 0), sock=ours,
                tx=FaultyChannel(FaultConfig(), np.random.default_rng(0)),
                rx=FaultyChannel(FaultConfig(), np.random.default_rng(1)))

    class Frames(list):
        def write(self, b):
            self.append(bytes(b))

    ref = mavlink.MAVLink(Frames(), srcSystem=3, srcComponent=1)
    messages = [
        ("sys_status", dict(onboard_control_sensors_present=0x3fff, onboard_control_sensors_enabled=7,
                            onboard_control_sensors_health=5, load=120, voltage_battery=16800,
                            current_battery=1500, battery_remaining=99, drop_rate_comm=0,
                            errors_comm=1, errors_count1=2, errors_count2=0, errors_count3=0,
                            errors_count4=4)),
        ("mission_current", dict(seq=3, total=12, mission_state=3, mission_mode=1)),
        ("gps_raw_int", dict(time_usec=123456789, fix_type=3, lat=1, lon=-2, alt=3, eph=100,
                             epv=100, vel=250, cog=35999, satellites_visible=10)),
        ("vfr_hud", dict(airspeed=2.5, groundspeed=2.5, heading=359, throttle=50, alt=512.25,
                         climb=-0.5)),
        ("local_position_ned", dict(time_boot_ms=20, x=1.5, y=-2.25, z=-0.0, vx=0.0, vy=0.0,
                                    vz=1e-9)),
        ("system_time", dict(time_unix_usec=2**60, time_boot_ms=2**32 - 1)),
        ("param_value", dict(param_id=b"WPNAV_SPEED", param_value=500.0, param_type=9,
                             param_count=40, param_index=7)),
        ("statustext", dict(severity=2, text=b"x" * 60)),  # cut to 50 as pymavlink cuts
        ("mission_item_int", dict(target_system=255, target_component=190, seq=4, frame=6,
                                  command=16, current=0, autocontinue=1, param1=0.0,
                                  param2=0.0, param3=0.0, param4=float("nan"), x=-473977418,
                                  y=85455939, z=12.5, mission_type=0)),
        ("home_position", dict(latitude=1, longitude=2, altitude=3, x=0.5, y=0.25, z=0.0,
                               q=[1.0, 0.0, 0.0, 0.0], approach_x=0.0, approach_y=0.0,
                               approach_z=0.0, time_usec=5)),
        ("extended_sys_state", dict(vtol_state=0, landed_state=0)),  # all zeros: one byte
    ]
    bad = [
        ("extended_sys_state", dict(vtol_state=0, landed_state=256)),  # out of range
        ("extended_sys_state", dict(vtol_state=0)),  # missing
        ("extended_sys_state", dict(vtol_state=0, landed_state=1, flying=1)),  # unknown
        ("extended_sys_state", dict(vtol_state=0, flying=1)),  # both
        ("statustext", dict(severity=2, text="not bytes")),
        ("global_position_int", dict(time_boot_ms=0, lat=0.5, lon=0, alt=0, relative_alt=0,
                                     vx=0, vy=0, vz=0, hdg=0)),  # a float for an int
    ]
    got, errors = [], 0
    for name, fields in messages * 30:
        link.send(name, **fields)
        getattr(ref, name + "_send")(**fields)
        got.append(peer.recv(65535))
    for name, fields in bad:
        link.send(name, **fields)
        try:
            getattr(ref, name + "_send")(**fields)
        except Exception:  # noqa: BLE001 - what the link counts
            errors += 1
    assert errors == len(bad)
    assert link.stats.encode_errors == len(bad)
    try:
        extra = peer.recv(65535)
    except BlockingIOError:
        extra = None
    assert extra is None
    assert got == ref.file
    assert link.mav.seq == ref.seq and link.mav.total_bytes_sent == ref.total_bytes_sent
    link.close()
    peer.close()


def test_motion_in_python_floats_gives_numpys_numbers():
    """move_toward, a step's velocity and the heading (worked out when asked) as the numpy
    expressions they replace, bit for bit, at scales from 1e-6 to 1e3."""
    import missions
    from sim.physics import move_toward
    from sim.vehicle import Vehicle

    def numpy_move(pos, target, speed, t_left):  # the numpy version replaced
        delta = target - pos
        dist = float(np.sqrt(delta @ delta))
        if dist <= 1e-12:
            return target.copy(), t_left, True
        t_need = dist / speed
        if t_need <= t_left:
            return target.copy(), t_left - t_need, True
        return pos + delta * (speed * t_left / dist), 0.0, False

    world = missions.load_map("map2").embedded()
    v = Vehicle(vid=1, world=world, send=lambda name, **f: None, event=lambda v, e: None,
                rate=10)
    rng = np.random.default_rng(21)
    heading = 0.0
    for k in range(20000):
        scale = 10.0 ** rng.integers(-6, 4)
        pos = rng.normal(0, 1, 3) * scale
        target = pos + rng.normal(0, 1, 3) * scale * (k % 7 != 0)  # some already there
        if k % 11 == 0:
            target[:2] = pos[:2]  # straight up or down: no heading
        speed, t_left = float(rng.uniform(0.1, 5)) * scale, float(rng.uniform(0, 0.02))
        got, want = move_toward(pos, target, speed, t_left), numpy_move(pos, target, speed,
                                                                         t_left)
        assert got[0].tolist() == want[0].tolist() and got[1:] == want[1:], k
        v.prev, v.pos = pos, got[0]
        v.settle(0.02)
        vel = (got[0] - pos) / 0.02
        assert v.vel.tolist() == vel.tolist(), k
        if vel[0] ** 2 + vel[1] ** 2 >= 1e-18:
            heading = float(np.degrees(np.arctan2(vel[0], vel[1])) % 360.0)
        if k % 3 == 0:  # asked now and then, as telemetry asks
            assert v.heading == heading, k
        assert v.still == (got[0].tolist() == pos.tolist())


def test_flight_log_position_lines_are_json_dumps_lines(tmp_path):
    """A position line written out by hand is json.dumps's line for the same record: odd
    floats (NaN, infinities, -0.0, tiny, huge, exact ties), every mode name, armed or not."""
    import json

    from sim.flightlog import FlightLog, _r
    from sim.protocol import CopterMode

    rng = np.random.default_rng(21)
    odd = [float("nan"), float("inf"), -float("inf"), -0.0, 0.0, 1e-7, 5e-7, 2.5e-6, 1e300,
           -1e-300, 0.1 + 0.2, 1234567.0000005, 2.0000005]
    log = FlightLog(tmp_path / "log.jsonl")
    want = []
    for k in range(3000):
        xyz = rng.normal(0, 10.0 ** rng.integers(-8, 8), 3)
        if k % 5 == 0:
            xyz[rng.integers(3)] = odd[k % len(odd)]
        t = float(rng.choice(odd)) if k % 7 == 0 else k * 0.02
        mode = list(CopterMode)[k % len(CopterMode)].name
        armed = bool(k % 2)
        log.write(t=t, vid=k % 5 + 1, xyz=xyz, mode=mode, armed=armed)
        want.append(json.dumps({"t": round(t, 6), "id": k % 5 + 1, "xyz": [_r(c) for c in xyz],
                                "mode": mode, "armed": armed}, separators=(",", ":")))
    log.close()
    assert (tmp_path / "log.jsonl").read_text().splitlines() == want
