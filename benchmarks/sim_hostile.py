"""Hostile input while a mission flies: N valid frames with hostile numbers (NaN, +-inf,
+-1e38, integer limits: tests/sim/hostile_frames.py) for every message the vehicle handles,
sent as fast as the vehicle answers (at most --window COMMAND_ACKs outstanding). Prints what
the simulator received and handled, its exception counters, heartbeats per wall and per sim
second during the attack, and the mission's duration with and without the attack.

    python benchmarks/sim_hostile.py [--frames 100000] [--speedup 10]
"""

from __future__ import annotations

import argparse
import json
import select
import socket
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "sim"))
from hostile_frames import ACKED_IDS, hostile_frames, msg_id  # noqa: E402
from sim_harness import ARENA, events, exit_counters, fly, mission_for, start_sim  # noqa: E402

import missions  # noqa: E402

SPEED = 0.5  # [m/s] 80 m: 160 s of sim time, longer than the attack


def run(tmp: Path, frames: list[bytes] | None, speedup: float, window: int) -> dict:
    arena = tmp / "arena.toml"
    arena.write_text(ARENA.replace("[[1, 5, 2], [9, 5, 2], [1, 15, 2]]",
                                   "[[1, 3, 2], [1, 6, 2], [1, 9, 2]]"))
    world = missions.load_map(str(arena))
    sim = start_sim(tmp, "--speedup", str(speedup), vehicles=1, map_name=str(arena))
    conn = sim.conns[0]
    out: dict = {}
    try:
        fly(conn, mission_for(world, 1, [(9, 3, 2)], speed=SPEED))
        port = sim.listen_ports()[1]
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        sock.bind(("127.0.0.1", 0))
        sock.setblocking(False)
        beats, stamps, acks, commands = 0, [], 0, 0

        def drain() -> None:
            nonlocal beats, acks
            while (m := conn.recv_match(blocking=False)) is not None:
                if m.get_type() == "HEARTBEAT":
                    beats += 1
                elif m.get_type() == "GLOBAL_POSITION_INT":
                    stamps.append(m.time_boot_ms)
            while True:
                try:
                    acks += msg_id(sock.recv(4096)) == 77
                except BlockingIOError:
                    break

        drain()
        beats, stamps = 0, []
        t0 = time.monotonic()
        if frames is None:
            while time.monotonic() - t0 < 3.0:
                time.sleep(0.05)
                drain()
        else:
            for k, f in enumerate(frames):
                sock.sendto(f, ("127.0.0.1", port))
                commands += msg_id(f) in ACKED_IDS
                while commands - acks > window:
                    select.select([sock], [], [], 0.05)
                    drain()
                if k % 100 == 0:
                    drain()
        drain()
        wall = time.monotonic() - t0
        sock.close()
        out.update(alive=sim.proc.poll() is None, wall=wall, beats_wall=beats / wall,
                   span=(stamps[-1] - stamps[0]) / 1000 if len(stamps) > 1 else 0.0)
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and \
                '"event":"mission_complete"' not in sim.log_path.read_text():
            time.sleep(0.2)
    finally:
        sim.stop()
        for c in sim.conns:
            c.close()
    recs = [json.loads(x) for x in sim.log_path.read_text().splitlines()]
    t_start = events(recs, 1, "mission_start")[0]["t"]
    t_end = events(recs, 1, "item_reached 3")[0]["t"]
    out.update(counters=exit_counters(sim), mission=t_end - t_start,
               beats_sim=beats / out["span"] if out["span"] else 0.0)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--frames", type=int, default=100_000)
    ap.add_argument("--speedup", type=float, default=10.0)
    ap.add_argument("--window", type=int, default=4, help="COMMAND_ACKs outstanding at most")
    args = ap.parse_args()
    frames = hostile_frames(args.frames, 1, seed=7)
    with tempfile.TemporaryDirectory() as d:
        for name in ("clean", "attack"):
            (Path(d) / name).mkdir()
        clean = run(Path(d) / "clean", None, args.speedup, args.window)
        hot = run(Path(d) / "attack", frames, args.speedup, args.window)
    c = hot["counters"]
    print(f"frames sent {len(frames)}, received by the sim {c['datagrams in']}, "
          f"handler errors {c['handler errors']}, encode errors {c['encode errors']}, "
          f"process alive {hot['alive']}")
    print(f"attack: {hot['wall']:.1f} s wall, {c['datagrams in'] / hot['wall']:.0f} datagrams/s "
          f"handled, {hot['span']:.1f} s of sim time")
    print(f"heartbeats: {clean['beats_wall']:.2f}/s wall without attack, "
          f"{hot['beats_wall']:.2f}/s wall and {hot['beats_sim']:.2f}/s sim during it "
          f"(speedup {args.speedup:g})")
    print(f"mission duration [s sim]: {clean['mission']:.3f} without, {hot['mission']:.3f} "
          f"with the attack")


if __name__ == "__main__":
    main()
