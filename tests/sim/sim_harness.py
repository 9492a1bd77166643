"""Helpers that start `sim serve` and talk to it over real UDP with pymavlink. By default the
command is served by a thread of the test process (the real sim.cli and Server, ~no start-up:
a `python -m sim` process costs ~0.3 s of CPU to import and build its map); `process=True`
starts the real process where the process is what is tested.

Ports: the test binds its `udpin:` sockets on ephemeral ports first and passes them with
--out-ports (as the ground station does), so no fixed port is ever used.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import select
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402
from sim_thread import ServeThread  # noqa: E402 - tests/peers

import missions  # noqa: E402

mavlink = mavutil.mavlink
REPO = Path(__file__).resolve().parents[2]


def exclusive_udpin(conn) -> None:
    """Re-bind a pymavlink `udpin:HOST:0` connection on a socket without SO_REUSEADDR.

    pymavlink sets SO_REUSEADDR on udpin sockets, and Linux then may hand the same ephemeral
    port to two such sockets in different processes (other test runs): datagrams for one
    would reach the other. An exclusive socket never shares its port."""
    host = conn.port.getsockname()[0]
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)
    sock.bind((host, 0))
    sock.setblocking(False)
    conn.port.close()
    conn.port, conn.fd = sock, sock.fileno()


def connect_udpin() -> mavutil.mavfile:
    conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", dialect="ardupilotmega",
                                      source_system=255, source_component=190)
    exclusive_udpin(conn)
    return conn


def port_of(conn) -> int:
    return conn.port.getsockname()[1]


@dataclass
class Sim:
    """A running `sim serve`: the process (`proc`), or the same command served by a thread of
    this process (`thread`, tests/peers/sim_thread.py)."""
    conns: list
    stderr_path: Path
    log_path: Path | None
    stdout_lines: list = field(default_factory=list)
    proc: subprocess.Popen | None = None
    thread: ServeThread | None = None

    def listen_ports(self) -> dict[int, int]:
        text = self.stderr_path.read_text()
        return {int(a): int(b) for a, b in re.findall(r"vehicle (\d+) listens on [\d.]+:(\d+)",
                                                       text)}

    def alive(self) -> bool:
        return self.thread.alive() if self.proc is None else self.proc.poll() is None

    def stop(self, sig_term: bool = True) -> int:
        if self.proc is None:
            return self.thread.stop()
        if self.proc.poll() is None:
            self.proc.terminate() if sig_term else self.proc.send_signal(2)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        return self.proc.returncode


def start_sim(tmp_path: Path, *args: str, vehicles: int = 1, map_name: str = "map1",
              log: bool = True, conns=None, timeout: float = 15.0,
              explicit_ports: bool = True, process: bool = False) -> Sim:
    """`sim serve --map MAP --vehicles N ARGS`, each vehicle sending to one of `conns`, served
    by a thread of this process, or with `process` the real `python -m sim` process (for
    what only a process has: signals, exit status, its start-up)."""
    conns = conns if conns is not None else [connect_udpin() for _ in range(vehicles)]
    ports = ["--out-ports", ",".join(str(port_of(c)) for c in conns)] if explicit_ports else []
    log_path = tmp_path / "flight.jsonl" if log else None
    argv = ["serve", "--map", map_name, "--vehicles", str(vehicles), *ports, *args]
    if log_path:
        argv += ["--log", str(log_path)]
    stderr_path = tmp_path / f"sim-stderr-{time.monotonic_ns()}.txt"
    if not process:
        thread = ServeThread(argv, stderr_path).start(timeout)
        return Sim(conns=conns, stderr_path=stderr_path, log_path=log_path, thread=thread,
                   stdout_lines=thread.stdout_lines)
    proc = subprocess.Popen([sys.executable, "-m", "sim", *argv], cwd=REPO,
                            stdout=subprocess.PIPE,
                            stderr=open(stderr_path, "w"))  # noqa: SIM115
    sim = Sim(proc=proc, conns=conns, stderr_path=stderr_path, log_path=log_path)
    deadline = time.monotonic() + timeout  # a guard against a hung start, not a speed limit:
    buf = b""  # on a busy machine importing and building the map alone can take 15 s
    fd = proc.stdout.fileno()
    while time.monotonic() < deadline:
        r, _, _ = select.select([fd], [], [], 0.2)
        if r:
            chunk = os.read(fd, 65536)
            if not chunk:
                break
            buf += chunk
            *lines, buf = buf.split(b"\n")
            sim.stdout_lines += [ln.decode() for ln in lines]
            if "ready" in sim.stdout_lines:
                return sim
        if proc.poll() is not None:
            break
    sim.stop()
    raise RuntimeError(f"sim did not become ready: {stderr_path.read_text()}")


@pytest.fixture
def sim_factory(tmp_path):
    started: list[Sim] = []

    def make(*args, **kw) -> Sim:
        s = start_sim(tmp_path, *args, **kw)
        started.append(s)
        return s

    try:
        yield make
    finally:
        with contextlib.ExitStack() as stack:  # every one stopped, even if one fails to
            for s in started:
                stack.callback(lambda s=s: [c.close() for c in s.conns])
                stack.callback(s.stop)


# --- plain pymavlink client helpers --------------------------------------------------------
def wait_msg(conn, types, timeout=5.0, cond=None, sysid=None):
    deadline = time.monotonic() + timeout
    if isinstance(types, str):
        types = [types]
    while time.monotonic() < deadline:
        m = conn.recv_match(type=types, blocking=True, timeout=0.1)
        if m is None:
            continue
        if sysid is not None and m.get_srcSystem() != sysid:
            continue
        if cond is None or cond(m):
            return m
    return None


def collect_sim_time(conn, seconds: float, timeout: float = 60.0) -> dict[str, list]:
    """Every message received, by type, until the GLOBAL_POSITION_INT stamps span `seconds`
    of sim time (so a busy machine changes how long it takes, not what is counted)."""
    seen: dict[str, list] = {}
    first = last = None
    deadline = time.monotonic() + timeout  # only a guard against a stream that stopped
    while last is None or last - first < seconds * 1000:
        assert time.monotonic() < deadline, f"no {seconds:g} s of positions in {timeout:g} s"
        m = conn.recv_match(blocking=True, timeout=0.1)
        if m is None:
            continue
        seen.setdefault(m.get_type(), []).append(m)
        if m.get_type() == "GLOBAL_POSITION_INT":
            first = m.time_boot_ms if first is None else first
            last = m.time_boot_ms
    return seen


def acks_until_status(conn, cond, timeout: float = 10.0) -> int:
    """COMMAND_ACKs received until a SYS_STATUS for which `cond` holds: the vehicle has seen
    and counted what we sent (an ACK for it would have come first). Counts events instead of
    waiting a second for an ACK that must not come."""
    acks = 0
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = conn.recv_match(type=["COMMAND_ACK", "SYS_STATUS"], blocking=True, timeout=0.1)
        if m is None:
            continue
        if m.get_type() == "COMMAND_ACK":
            acks += 1
        elif cond(m):
            return acks
    raise AssertionError("SYS_STATUS never counted what was sent")


def reached_until_complete(conn, timeout=10.0) -> list[int]:
    """The seq of every MISSION_ITEM_REACHED until the "Mission complete" STATUSTEXT."""
    seen = []
    while True:
        m = wait_msg(conn, ["MISSION_ITEM_REACHED", "STATUSTEXT"], timeout)
        assert m is not None, f"no item reached nor mission complete within {timeout} s"
        if m.get_type() == "STATUSTEXT":
            if m.severity == mavlink.MAV_SEVERITY_DEBUG:
                continue  # the vehicle logging a DO item
            assert m.text == "Mission complete"
            return seen
        seen.append(m.seq)


def hello(conn, sysid=1, timeout=5.0):
    """Wait for the vehicle's heartbeat (udpin learns the peer from it)."""
    hb = wait_msg(conn, "HEARTBEAT", timeout, sysid=sysid)
    assert hb is not None, "no HEARTBEAT from the vehicle"
    conn.target_system, conn.target_component = sysid, 1
    return hb


def command(conn, cmd, *params, sysid=1, timeout=3.0):
    p = list(params) + [0.0] * (7 - len(params))
    conn.mav.command_long_send(sysid, 1, cmd, 0, *p)
    ack = wait_msg(conn, "COMMAND_ACK", timeout, cond=lambda m: m.command == cmd, sysid=sysid)
    assert ack is not None, f"no COMMAND_ACK for {cmd}"
    return ack.result


def item(seq, command, lat=0.0, lon=0.0, alt=0.0, frame=None, p1=0.0, p2=0.0,
         mission_type=0):
    frame = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT if frame is None else frame
    return {"seq": seq, "frame": frame, "command": command, "current": 0, "autocontinue": 1,
                "param1": p1, "param2": p2, "param3": 0.0, "param4": 0.0, "x": round(lat * 1e7),
                "y": round(lon * 1e7), "z": float(alt), "mission_type": mission_type}


def upload(conn, items, sysid=1, timeout=5.0, mission_type=0, retry=1.0):
    """Upload with MISSION_ITEM_INT, re-sending the last message after `retry` seconds of
    silence (a lossy link); returns the final MISSION_ACK type."""
    def send_count():
        conn.mav.mission_count_send(sysid, 1, len(items), mission_type)

    last = send_count
    last()
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = wait_msg(conn, ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], retry,
                     sysid=sysid, cond=lambda m: m.mission_type == mission_type)
        if m is None:
            last()
            continue
        if m.get_type() == "MISSION_ACK":
            if m.type == mavlink.MAV_MISSION_INVALID_SEQUENCE:
                continue  # not fatal: the vehicle asks again
            return m.type
        if m.seq >= len(items):
            continue

        def last(seq=m.seq):
            conn.mav.mission_item_int_send(sysid, 1, **items[seq])

        last()
        deadline = time.monotonic() + timeout
    raise AssertionError("upload timed out")


def download(conn, sysid=1, timeout=5.0, mission_type=0, retry=0.3):
    cnt = None
    for _ in range(int(timeout / retry) + 1):
        conn.mav.mission_request_list_send(sysid, 1, mission_type)
        cnt = wait_msg(conn, "MISSION_COUNT", retry, sysid=sysid,
                       cond=lambda m: m.mission_type == mission_type)
        if cnt is not None:
            break
    assert cnt is not None, "no MISSION_COUNT"
    out = []
    for seq in range(cnt.count):
        for _ in range(int(timeout / retry) + 1):
            conn.mav.mission_request_int_send(sysid, 1, seq, mission_type)
            m = wait_msg(conn, "MISSION_ITEM_INT", retry, cond=lambda m, s=seq: m.seq == s,
                         sysid=sysid)
            if m is not None:
                out.append(m)
                break
        else:
            raise AssertionError(f"no item {seq}")
    conn.mav.mission_ack_send(sysid, 1, 0, mission_type)
    return out


# --- missions shared by the sim tests ----------------------------------------------------
MAP1 = missions.load_map("map1")
HOME = missions.to_geodetic(MAP1.geo, MAP1.vehicles[0].start)
WP = mavlink.MAV_CMD_NAV_WAYPOINT


def sample_items(n=6):
    items = [item(0, WP, *HOME[:2], HOME[2], frame=0), item(1, 22, alt=5),
             item(2, 178, p2=4.0)]
    for k in range(3, n):
        lat, lon, alt = missions.to_geodetic(MAP1.geo, (2 + 0.1 * k, 10, 2.5))
        items.append(item(k, WP, lat, lon, alt, frame=mavlink.MAV_FRAME_GLOBAL_INT))
    return items


ARENA = """
name = "arena"
[bounds]
min = [0, 0, 0]
max = [20, 20, 6]
[vehicles]
radius = 0.1
starts = [[1, 5, 2], [9, 5, 2], [1, 15, 2]]
goals = [[9, 5, 2], [1, 5, 2], [19, 15, 2]]
[[obstacles]]
type = "box"
min = [10, 12, 0]
max = [10.01, 18, 6]
"""


def mission_for(world, vid, points, *, speed=5.0, takeoff_alt=0.0, extra=()):
    """seq 0 home, 1 takeoff, 2 change speed, 3.. waypoints (GLOBAL_INT, AMSL), then extra."""
    home = missions.to_geodetic(world.geo, world.vehicles[vid - 1].start)
    items = [item(0, 16, *home[:2], home[2], frame=0), item(1, 22, alt=takeoff_alt),
             item(2, 178, p2=speed)]
    for p in points:
        lat, lon, alt = missions.to_geodetic(world.geo, p)
        items.append(item(len(items), 16, lat, lon, alt, frame=mavlink.MAV_FRAME_GLOBAL_INT))
    for e in extra:
        e = dict(e)
        e["seq"] = len(items)
        items.append(e)
    return items


def fly(conn, items, sysid=1, start=True):
    hello(conn, sysid)
    assert upload(conn, items, sysid=sysid) == mavlink.MAV_MISSION_ACCEPTED
    assert command(conn, 400, 1, sysid=sysid) == mavlink.MAV_RESULT_ACCEPTED
    assert command(conn, 176, 1, 3, sysid=sysid) == mavlink.MAV_RESULT_ACCEPTED
    if start:
        assert command(conn, 300, sysid=sysid) == mavlink.MAV_RESULT_ACCEPTED


def exit_counters(sim) -> dict[str, int]:
    """The per-vehicle counters `sim serve` logs when it stops (vehicle 1)."""
    text = sim.stderr_path.read_text()
    line = next(ln for ln in text.splitlines() if ln.startswith("sim: vehicle 1: ")
                and "datagrams in" in ln)
    return {name: int(n) for n, name in re.findall(r"(\d+) ([a-z ]+?)(?:,|$)", line[16:])}


def read_log(sim) -> list[dict]:
    """Stop the simulator and read its whole flight log."""
    sim.stop()
    return [json.loads(line) for line in sim.log_path.read_text().splitlines()]


def events(recs, vid, prefix=""):
    return [r for r in recs if r.get("id") == vid and r.get("event", "").startswith(prefix)
            and "event" in r]
