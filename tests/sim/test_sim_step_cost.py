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
