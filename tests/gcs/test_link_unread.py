"""gcs.link: message ids a reader does not read (`VehicleLink.unread`, as gcs.fly sets them
for a flight) are passed over from their frame headers, undecoded; everything else comes as
before, whether a datagram holds one frame, several, signed ones, or garbage (over an
in-memory link, real pymavlink on the vehicle's side)."""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from gcs.link import MEMORY, VehicleLink, memory_pair, message_ids  # noqa: E402
from missions.mavlink import signing_timestamp  # noqa: E402

KEY = bytes(range(32))


class _Frames:
    def __init__(self):
        self.frames: list[bytes] = []

    def write(self, buf):
        self.frames.append(bytes(buf))


def _vehicle(signing_key=None):
    out = _Frames()
    mav = mavlink.MAVLink(out, srcSystem=1, srcComponent=1)
    if signing_key is not None:
        mav.signing.secret_key, mav.signing.sign_outgoing = signing_key, True
        mav.signing.timestamp = signing_timestamp()
    return mav, out


def _position(mav, ms):
    mav.send(mav.global_position_int_encode(ms, 473977418, 85455939, 500000, 10000, 1, 2, 3, 0))


def _status(mav):
    mav.send(mav.sys_status_encode(0, 0, 0, 500, 12000, -1, -1, 0, 0, 0, 0, 0, 0))


def _received(datagrams, unread=(), signing_key=None):
    ours, theirs = memory_pair()
    link = VehicleLink(MEMORY, sysid=1, sock=ours, signing_key=signing_key)
    link.unread = message_ids(unread)
    try:
        for d in datagrams:
            theirs.send(d)
        got = []
        while (m := link.poll()) is not None:
            got.append((m.get_type(), getattr(m, "time_boot_ms", None)))
        return got
    finally:
        link.close()
        theirs.close()


def test_unread_ids_are_passed_over_in_single_and_batched_datagrams():
    mav, out = _vehicle()
    _position(mav, 100)
    _status(mav)
    _position(mav, 200)
    _status(mav)
    _position(mav, 300)
    p1, s1, p2, s2, p3 = out.frames
    datagrams = [p1, s1, s2 + p2, p3 + s2 + s1]  # one frame each, then batched
    everything = [("GLOBAL_POSITION_INT", 100), ("SYS_STATUS", None), ("SYS_STATUS", None),
                  ("GLOBAL_POSITION_INT", 200), ("GLOBAL_POSITION_INT", 300),
                  ("SYS_STATUS", None), ("SYS_STATUS", None)]
    assert _received(datagrams) == everything
    assert _received(datagrams, ["SYS_STATUS"]) == [m for m in everything
                                                      if m[0] != "SYS_STATUS"]
    assert _received(datagrams, ["GLOBAL_POSITION_INT"]) == [m for m in everything
                                                               if m[0] == "SYS_STATUS"]


def test_signed_frames_are_measured_with_their_signature():
    mav, out = _vehicle(KEY)
    _status(mav)
    _position(mav, 100)
    _status(mav)
    _position(mav, 200)
    s1, p1, s2, p2 = out.frames
    assert s1[2] & mavlink.MAVLINK_IFLAG_SIGNED
    assert _received([s1 + p1, s2 + p2], signing_key=KEY) == [
        ("SYS_STATUS", None), ("GLOBAL_POSITION_INT", 100), ("SYS_STATUS", None),
        ("GLOBAL_POSITION_INT", 200)]
    got = _received([s1 + p1, s2 + p2], ["SYS_STATUS"], signing_key=KEY)
    assert got == [("GLOBAL_POSITION_INT", 100), ("GLOBAL_POSITION_INT", 200)]


def test_what_is_not_whole_frames_goes_to_the_decoder_as_it_came():
    mav, out = _vehicle()
    _position(mav, 100)
    _status(mav)
    _position(mav, 200)
    p1, s1, p2 = out.frames
    # a truncated unread frame after a position: not whole frames, so all of it is decoded
    # (the position comes; pymavlink keeps the half frame, and the next datagram, a
    # position, completes it into a frame with a bad CRC, as without `unread`)
    datagrams = [b"junk" + s1, p1 + s1[:-3], p2]
    assert _received(datagrams, ["SYS_STATUS"]) == _received(datagrams)
    assert ("GLOBAL_POSITION_INT", 100) in _received(datagrams, ["SYS_STATUS"])
