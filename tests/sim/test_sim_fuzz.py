"""Hostile input: >= 10 000 mutated datagrams (random bytes, truncated and bit-flipped frames,
well-formed frames with random field values, messages for other system ids, out-of-order
items, MISSION_COUNT 65535) while two vehicles fly; afterwards every vehicle answers and
flies, and the flights under fire kept their exact timing."""

from __future__ import annotations

import json
import math
import random
import select
import socket
import struct
import time

import pytest
from hostile_frames import ACKED_IDS, hostile_frames, msg_id
from sim_harness import ARENA, command, events, exit_counters, fly, hello, mavlink, mission_for, wait_msg

import missions

N_DATAGRAMS = 12_000
FMT_RANDOM = {"b": (-128, 127), "B": (0, 255), "h": (-32768, 32767), "H": (0, 65535),
              "i": (-2**31, 2**31 - 1), "I": (0, 2**32 - 1), "q": (-2**63, 2**63 - 1),
              "Q": (0, 2**64 - 1)}
TARGETED = ["COMMAND_LONG", "COMMAND_INT", "MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM",
            "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_REQUEST_LIST", "MISSION_ACK",
            "MISSION_SET_CURRENT", "PARAM_SET", "PARAM_REQUEST_READ", "SET_MODE",
            "SETUP_SIGNING", "HEARTBEAT"]
SAFE_COMMANDS = [400, 176, 300, 22, 20, 21]  # never sent with meaningful params (see below)


INT_CODES = {"int8_t": "b", "uint8_t": "B", "int16_t": "h", "uint16_t": "H",
             "int32_t": "i", "uint32_t": "I", "int64_t": "q", "uint64_t": "Q"}


def random_value(ftype, n, rng):
    if ftype == "char":
        return rng.randbytes(max(n, 1)).rstrip(b"\0")
    if ftype in ("float", "double"):
        return float(rng.choice([math.nan, math.inf, -math.inf, 0.0, 1e30, rng.gauss(0, 1e3)]))
    code = INT_CODES[ftype.replace("_mavlink_version", "")]
    if code in "qQ":
        return rng.randrange(2**62)
    lo, hi = FMT_RANDOM[code]
    return rng.randint(lo, hi)


def random_fields(cls, rng):
    """Random values for every field of a pymavlink message class (NaN/inf for floats)."""
    values = []
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        n = cls.array_lengths[cls.ordered_fieldnames.index(name)]
        if ftype == "char" or n == 0:
            values.append(random_value(ftype, n, rng))
        else:
            values.append([random_value(ftype, n, rng) for _ in range(n)])
    return values


def make_datagrams(rng, target_sysid, templates):
    """Yield hostile datagrams; `templates` are valid frames to truncate and flip."""
    enc = mavlink.MAVLink(None, srcSystem=77, srcComponent=190)
    classes = [mavlink.mavlink_map[mavlink.__dict__[f"MAVLINK_MSG_ID_{n}"]] for n in TARGETED]
    all_classes = list(mavlink.mavlink_map.values())
    for _k in range(N_DATAGRAMS):
        kind = rng.randrange(6)
        if kind == 0:  # random bytes, sometimes with a MAVLink start marker
            d = bytearray(rng.randbytes(rng.randrange(1, 300)))
            if rng.random() < 0.5:
                d[0] = 0xFD
            yield bytes(d)
        elif kind == 1:  # truncated valid frame
            t = rng.choice(templates)
            yield t[: rng.randrange(1, len(t))]
        elif kind == 2:  # bit flips in a valid frame
            t = bytearray(rng.choice(templates))
            for _ in range(rng.randrange(1, 4)):
                t[rng.randrange(len(t))] ^= 1 << rng.randrange(8)
            yield bytes(t)
        else:  # well-formed frame (valid CRC), random fields, often aimed at the target
            cls = rng.choice(classes) if kind >= 4 else rng.choice(all_classes)
            try:
                msg = cls(*random_fields(cls, rng))
                if hasattr(msg, "target_system"):
                    msg.target_system = target_sysid if rng.random() < 0.6 else \
                        rng.randrange(256)
                if cls.__name__ == "MAVLink_command_long_message" and \
                        msg.command in SAFE_COMMANDS:
                    msg.command = 31000  # keep the target armed-state/mode out of chance
                if cls.__name__ == "MAVLink_mission_count_message" and rng.random() < 0.3:
                    msg.count = 65535
                enc.srcSystem = rng.randrange(1, 256)
                yield bytes(msg.pack(enc))
            except (struct.error, OverflowError, ValueError, TypeError):
                yield rng.randbytes(40)


@pytest.fixture
def arena(tmp_path):
    p = tmp_path / "arena.toml"
    # three vehicles on parallel tracks, far from each other and from the wall
    p.write_text(ARENA.replace("[[1, 5, 2], [9, 5, 2], [1, 15, 2]]",
                               "[[1, 3, 2], [1, 6, 2], [1, 9, 2]]"))
    return p


def test_fuzz_every_vehicle_survives(sim_factory, arena):
    world = missions.load_map(str(arena))
    sim = sim_factory("--speedup", "20", vehicles=3, map_name=str(arena))
    c = sim.conns
    listen = sim.listen_ports()
    assert sorted(listen) == [1, 2, 3]
    # vehicles 2 and 3 fly 8 units (80 m at 2 m/s = 40 s sim, 2 s wall) while all three are
    # fuzzed
    for vid in (2, 3):
        fly(c[vid - 1], mission_for(world, vid, [(9, world.vehicles[vid - 1].start[1], 2)],
                                    speed=2.0), sysid=vid)
    hello(c[0])
    templates = []
    enc = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    for m in (enc.command_long_encode(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0),
              enc.mission_count_encode(1, 1, 5, 0),
              enc.mission_item_int_encode(1, 1, 3, 6, 16, 0, 1, 0, 0, 0, 0, 1, 2, 3, 0),
              enc.param_set_encode(1, 1, b"CRUISE_SPEED", 3.0, 9)):
        templates.append(bytes(m.pack(enc)))
    while c[1].recv_match(blocking=False) is not None:
        pass
    fuzz_start = wait_msg(c[1], "GLOBAL_POSITION_INT", 2, sysid=2).time_boot_ms / 1000  # [s sim]
    rng = random.Random(2024)  # (numpy's Generator: several times the time, per draw)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sent = 0
    try:
        for vid in (1, 2, 3):
            gen = make_datagrams(rng, vid, templates)
            for k, d in enumerate(gen):
                if k >= N_DATAGRAMS // 3 + 1:
                    break
                sock.sendto(d, ("127.0.0.1", listen[vid]))
                sent += 1
                if k % 200 == 0:
                    time.sleep(0.005)  # keep within the socket buffer
    finally:
        sock.close()
    assert sent >= 10_000
    assert sim.alive(), "the simulator died"
    # every vehicle still answers
    for vid in (1, 2, 3):
        hello(c[vid - 1], vid)
        while c[vid - 1].recv_match(blocking=False) is not None:
            pass
        assert command(c[vid - 1], 512, 148, sysid=vid) == mavlink.MAV_RESULT_ACCEPTED
    st = wait_msg(c[0], "SYS_STATUS", 3)
    assert st.errors_comm > 0  # the garbage was counted
    # the fuzzed-but-idle vehicle 1 can still be given a mission and fly it
    for _ in range(12):  # a fuzzed MISSION_COUNT may hold the upload slot for up to 8 s
        conn = c[0]
        conn.mav.mission_count_send(1, 1, 0, 0)
        ack = wait_msg(conn, "MISSION_ACK", 1.0)
        if ack is not None and ack.type == mavlink.MAV_MISSION_ACCEPTED:
            break
    command(c[0], 176, 1, 4)  # GUIDED (the fuzzer may have left it anywhere)
    fly(c[0], mission_for(world, 1, [(9, 3, 2)], speed=8.0), sysid=1)
    assert wait_msg(c[0], "STATUSTEXT", 20, cond=lambda m: m.text == "Mission complete")
    deadline = time.monotonic() + 20  # vehicles 2 and 3 finish too (the log is flushed live)
    while time.monotonic() < deadline:
        text = sim.log_path.read_text()
        if text.count('"event":"mission_complete"') >= 3:
            break
        time.sleep(0.2)
    sim.stop()
    recs = [json.loads(x) for x in sim.log_path.read_text().splitlines()]
    for vid in (2, 3):
        t0 = events(recs, vid, "mission_start")[0]["t"]
        t1 = events(recs, vid, "item_reached 3")[0]["t"]
        assert t0 < fuzz_start < t1 - 1.0  # the fuzzing began while they were flying
        assert t1 - t0 == pytest.approx(40.0, abs=2e-3), "fuzzing disturbed the flight"
        assert not events(recs, vid, "collision") and not events(recs, vid, "crash")
    assert events(recs, 1, "mission_complete")


N_HOSTILE = 15_000  # benchmarks/sim_hostile.py sends 100 000
ACK_WINDOW = 4  # [COMMAND_ACKs] outstanding at most: send fast, but not into a full buffer
PROBE_EVERY = 25  # [datagrams] a command the vehicle answers (UNSUPPORTED) after this many, so
# the window also paces the frames it never answers: on a busy machine the vehicle's socket
# buffer (a few hundred datagrams) would overflow and the kernel would drop some
_GCS = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
PROBE = bytes(_GCS.command_long_encode(1, 1, 31999, 0, 0, 0, 0, 0, 0, 0, 0).pack(_GCS))


def test_hostile_values_while_a_mission_flies(sim_factory, arena):
    """Valid frames of every handled message with NaN/inf/1e38/integer-limit fields: no
    exception anywhere (0 handler and encode errors), heartbeats at 1 Hz of sim time, and the
    mission takes exactly as long as without the attack (80 m at 2 m/s = 40 s)."""
    world = missions.load_map(str(arena))
    sim = sim_factory("--speedup", "20", vehicles=1, map_name=str(arena))  # 2 s wall
    conn = sim.conns[0]
    frames = hostile_frames(N_HOSTILE, 1, seed=7)  # made first: the attack must begin while
    fly(conn, mission_for(world, 1, [(9, 3, 2)], speed=2.0))  # the 40 s mission flies
    port = sim.listen_ports()[1]
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    beats, stamps, complete = 0, [], False
    commands, acks = 0, 0

    def drain():
        """Count the vehicle's heartbeats, keep its position stamps, see its mission complete.
        Its datagrams (one frame each) are read whole and only those three kinds decoded:
        pymavlink decoding all ~20 000 (its replies to the attack, ~10 us each) cost ~0.3 s of
        the test thread's ~0.9 s of CPU."""
        nonlocal beats, complete, acks
        while True:
            try:
                d = conn.port.recv(4096)
            except BlockingIOError:
                break
            kind = msg_id(d)
            if kind == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
                beats += 1
            elif kind in (mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, mavlink.MAVLINK_MSG_ID_STATUSTEXT):
                m = conn.mav.decode(bytearray(d))
                if kind == mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
                    stamps.append(m.time_boot_ms)
                elif m.text == "Mission complete":
                    complete = True
        while True:
            try:
                d = sock.recv(4096)
            except BlockingIOError:
                break
            acks += msg_id(d) == 77  # COMMAND_ACK

    try:
        while conn.recv_match(blocking=False) is not None:  # what came before (and pymavlink's
            pass  # buffer: drain reads the socket)
        for k, f in enumerate(frames):
            if k % PROBE_EVERY == 0:
                sock.sendto(PROBE, ("127.0.0.1", port))
                commands += 1
            sock.sendto(f, ("127.0.0.1", port))
            commands += msg_id(f) in ACKED_IDS
            while commands - acks > ACK_WINDOW:
                if not sim.alive():
                    break
                select.select([sock], [], [], 0.05)
                drain()
            if k % 100 == 0:
                drain()
        drain()
    finally:
        sock.close()
    assert sim.alive(), "the simulator died"
    span = (stamps[-1] - stamps[0]) / 1000  # [s sim] the attack's duration
    assert span > 1.0
    assert abs(beats - span) <= 2, f"{beats} heartbeats in {span:.1f} s of sim time"
    assert complete or wait_msg(conn, "STATUSTEXT", 30, cond=lambda m: m.text == "Mission complete")
    sim.stop()
    counters = exit_counters(sim)
    assert counters["handler errors"] == 0 and counters["encode errors"] == 0
    assert counters["datagrams in"] >= N_HOSTILE
    recs = [json.loads(x) for x in sim.log_path.read_text().splitlines()]
    t0 = events(recs, 1, "mission_start")[0]["t"]
    t1 = events(recs, 1, "item_reached 3")[0]["t"]
    assert t0 < stamps[0] / 1000 < t1  # the attack began while the vehicle flew
    assert t1 - t0 == pytest.approx(40.0, abs=2e-3), "the attack disturbed the flight"
    assert [r["event"] for r in events(recs, 1)] == [  # the attack caused no event at all
        "mission_replaced 4", "armed", "mode AUTO", "mission_start", "do 2 DO_CHANGE_SPEED 0 2 0 0",
        "takeoff", "item_reached 1", "item_reached 3", "mission_complete"]
