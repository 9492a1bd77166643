"""gcs.link.burst, the synchronised start's send: every link's frame is packed before any is
written, then written one right after another (over in-memory links, real pymavlink on the
vehicles' side)."""

from __future__ import annotations

import select

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.link import MEMORY, VehicleLink, burst, memory_pair

START = mavlink.MAV_CMD_MISSION_START


def _links(n):
    pairs = [memory_pair() for _ in range(n)]
    return [VehicleLink(MEMORY, sysid=i + 1, sock=ours) for i, (ours, _) in enumerate(pairs)], \
        [theirs for _, theirs in pairs]


def _waiting(sock) -> bool:
    return bool(select.select([sock], [], [], 0)[0])


def test_nothing_is_written_until_every_frame_is_packed_then_each_vehicle_gets_its_own():
    links, vehicles = _links(3)
    try:
        def fails_for_the_last(lk):
            if lk.sysid == 3:
                raise RuntimeError("cannot pack")
            lk.command_long(START, 0, 0)

        with pytest.raises(RuntimeError):
            burst(links, fails_for_the_last)
        assert not any(_waiting(v) for v in vehicles)  # the first two were held back too

        burst(links, lambda lk: lk.command_long(START, 0, 0))
        for i, v in enumerate(vehicles):
            parser = mavlink.MAVLink(None)
            got = parser.parse_buffer(v.recv(65535))
            assert [(m.get_type(), m.target_system, m.command) for m in got] == \
                [("COMMAND_LONG", i + 1, START)]
            assert not _waiting(v)  # one frame each
        links[0].command_long(START, 0, 0)  # and sending is direct again afterwards
        assert _waiting(vehicles[0])
    finally:
        for lk in links:
            lk.close()
        for v in vehicles:
            v.close()
