"""Simulator steps per CPU second, in-process and deterministic: sim.server.Server driven step
by step (no pacing), each vehicle joined to a bare pymavlink ground end by an in-memory
datagram pair; 5 vehicles flying back-and-forth missions (AUTO), hovering (the same, then
LOITER: armed in the air, holding still, as the re-planning flights hold vehicles) or
standing (disarmed).
Every tree given is measured in its own process, rounds interleaved (same load), and its
flight logs compared: the same inputs at the same steps must give the same log.

    python benchmarks/sim_step.py [--trees /work/main,.] [--map map2] [--steps 3000]
                                  [--rounds 3] [--modes fly,hover,stand] [--scenario NAME]
    python benchmarks/sim_step.py --profile fly|hover|stand [--steps 3000]  (cProfile, this tree)
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ["MAVLINK20"] = "1"


def worker(map_name: str, mode: str, steps: int, log_path: str, profile=None,
           scenario: str | None = None) -> dict:
    """Runs in a process whose PYTHONPATH is the tree measured."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    import missions
    from sim.server import ServeConfig, Server

    from missions import load_scenario

    base = missions.load_map(map_name)
    world = base.embedded()
    n = len(world.vehicles)
    pairs = [socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM) for _ in range(n)]
    for pair in pairs:
        for s in pair:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
            s.setblocking(False)
    server = Server(ServeConfig(world=world, vehicles=n, out_addrs=[("127.0.0.1", 0)] * n,
                                speedup=1e9, log_path=log_path,
                                scenario=load_scenario(scenario, base) if scenario else None,
                                sockets=tuple(b for _, b in pairs)))

    class Out:
        def __init__(self, sock):
            self.sock = sock

        def write(self, buf):
            self.sock.send(bytes(buf))

    gs = [mavlink.MAVLink(Out(a), srcSystem=255, srcComponent=190) for a, _ in pairs]

    def replies(k: int) -> list:
        server.poll(0.0)
        out = []
        while True:
            try:
                data = pairs[k][0].recv(65535)
            except BlockingIOError:
                return out
            gs[k].buf, gs[k].buf_index = bytearray(), 0
            out += [m for m in gs[k].parse_buffer(data) or [] if m.get_type() != "BAD_DATA"]

    def wait(k: int, types: set[str]):
        for _ in range(1000):
            for m in replies(k):
                if m.get_type() in types:
                    return m
        raise RuntimeError(f"vehicle {k + 1}: no {types}")

    def command(k: int, commands) -> None:
        for cmd, params in commands:
            gs[k].command_long_send(k + 1, 1, cmd, 0, *params, *[0] * (7 - len(params)))
            wait(k, {"COMMAND_ACK"})

    wire: list[list[bytes]] = [[] for _ in range(n)]

    def run(steps: int) -> None:
        for i in range(steps):  # what Server.run does per step when it runs flat out
            server._drain_burst()
            server.step()
            if i % 20 == 0:  # the ground ends drop what they get (cheap, no parsing)
                for k, (a, _) in enumerate(pairs):
                    try:
                        while data := a.recv(65535):
                            wire[k].append(data)
                    except BlockingIOError:
                        pass

    if mode in ("fly", "hover"):
        for k, v in enumerate(world.vehicles):
            start, sysid = v.start, k + 1
            geo = [missions.to_geodetic(world.geo, p) for p in
                   [start] + [(start[0] + (1.0 if j % 2 == 0 else 0.0), start[1], start[2])
                              for j in range(400)]]
            items = [(0, 16, *geo[0])] + [(3 + j, 16, *g) for j, g in enumerate(geo[1:])]
            items[1:1] = [(1, 22, 0, 0, 0), (2, 178, 0, 0, 0)]
            gs[k].mission_count_send(sysid, 1, len(items), 0)
            while (m := wait(k, {"MISSION_REQUEST_INT", "MISSION_ACK"})).get_type() != \
                    "MISSION_ACK":
                seq, cmd, lat, lon, alt = items[m.seq]
                p2 = 5.0 if cmd == 178 else 0.0
                gs[k].mission_item_int_send(sysid, 1, seq, 0 if seq == 0 else 6 if cmd != 16 else 5,
                                            cmd, 0, 1,
                                            0, p2, 0, 0, round(lat * 1e7), round(lon * 1e7),
                                            alt, 0)
            command(k, ((400, (1,)), (176, (1, 3)), (300, ())))  # arm, AUTO, start
    if mode == "hover":  # 2 s of flight, then LOITER: each holds still where it is
        run(100)
        for k in range(n):
            command(k, ((176, (1, 5)),))
    if profile is not None:
        profile.enable()
    c0 = time.process_time()
    run(steps)
    cpu = time.process_time() - c0
    if profile is not None:
        profile.disable()
    flying = sum(v.armed and not v.crashed for v in server.vehicles)
    server.close()
    h = hashlib.sha256()
    for frames in wire:
        for f in frames:  # one frame a datagram; SYSTEM_TIME's wall clock (and CRC) left out
            h.update(f[:10] + f[18:-2] if f[7:10] == b"\x02\0\0" else f)
        h.update(b"|")
    return {"steps_per_cpu_s": steps / cpu, "flying": flying, "wire": h.hexdigest()[:12],
            "frames": sum(map(len, wire))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--trees", default="/work/main,.")
    ap.add_argument("--map", default="map2")
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--modes", default="fly,hover,stand")
    ap.add_argument("--scenario", default=None, help="a scenario played (e.g. map2-popup)")
    ap.add_argument("--profile", choices=("fly", "hover", "stand"),
                    help="cProfile one run of this tree, top functions by own time")
    ap.add_argument("--worker", nargs=3, metavar=("MODE", "STEPS", "LOG"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    modes = args.modes.split(",")
    if args.worker:
        mode, steps, log = args.worker
        print(json.dumps(worker(args.map, mode, int(steps), log, scenario=args.scenario)))
        return
    if args.profile:
        import cProfile
        import pstats

        prof = cProfile.Profile()
        with tempfile.TemporaryDirectory() as d:
            r = worker(args.map, args.profile, args.steps, os.path.join(d, "log.jsonl"), prof,
                       args.scenario)
        print(json.dumps(r))
        st = pstats.Stats(prof).sort_stats("tottime")
        st.print_stats(25)
        st.sort_stats("cumulative").print_stats(25)
        return
    trees = [str(Path(t).resolve()) for t in args.trees.split(",")]
    res: dict[tuple[str, str], list[float]] = {}
    logs: dict[tuple[str, str], set[str]] = {}
    flying: dict[tuple[str, str], int] = {}
    wires: dict[tuple[str, str], set[str]] = {}
    with tempfile.TemporaryDirectory() as d:
        for _ in range(args.rounds):
            for mode in modes:
                for t in trees:
                    log = os.path.join(d, "log.jsonl")
                    out = subprocess.run(
                        [sys.executable, __file__, "--map", args.map, "--worker", mode,
                         str(args.steps), log] + (["--scenario", args.scenario] if args.scenario
                                                  else []), check=True, capture_output=True, text=True,
                        env={**os.environ, "PYTHONPATH": t}, cwd=t).stdout
                    r = json.loads(out.strip().splitlines()[-1])
                    res.setdefault((t, mode), []).append(r["steps_per_cpu_s"])
                    flying[(t, mode)] = r["flying"]
                    wires.setdefault((t, mode), set()).add(f"{r['wire']}/{r['frames']}")
                    logs.setdefault((t, mode), set()).add(
                        hashlib.sha256(Path(log).read_bytes()).hexdigest()[:12])
    print(f"{args.map}{', ' + args.scenario if args.scenario else ''}, {args.steps} steps, {args.rounds} rounds: steps per CPU second, median"
          " and best (the least disturbed run on a shared machine)")
    print(f"{'tree':<28} {'mode':<6} {'median':>7} {'ratio':>6} {'best':>7} {'ratio':>6}"
          f" {'flying':>6} log, wire bytes/frames")
    for mode in modes:
        base = res[(trees[0], mode)]
        for t in trees:
            r = res[(t, mode)]
            m, b = statistics.median(r), max(r)
            print(f"{t:<28} {mode:<6} {m:>7.0f} {m / statistics.median(base):>6.2f} {b:>7.0f}"
                  f" {b / max(base):>6.2f} {flying[(t, mode)]:>6} "
                  f"{','.join(sorted(logs[(t, mode)]))} {','.join(sorted(wires[(t, mode)]))}")
        same = len(set().union(*(logs[(t, mode)] for t in trees))) == 1
        wired = len(set().union(*(wires[(t, mode)] for t in trees))) == 1
        print(f"{'':<28} {mode:<6} flight logs {'identical' if same else 'DIFFER'},"
              f" wire bytes {'identical' if wired else 'DIFFER'}")


if __name__ == "__main__":
    main()
