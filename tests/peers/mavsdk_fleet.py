"""Start MAVSDK vehicles (tests/peers/mavsdk_vehicle.py, all in one process), optionally behind
the seeded lossy proxy, and read back what each received."""

from __future__ import annotations

import contextlib
import json
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from lossy_proxy import LossyProxy
from ports import HeldPorts

from missions.mavlink import MissionItem
from sim.faults import FaultConfig

VEHICLE = Path(__file__).with_name("mavsdk_vehicle.py")


class _ItemMsg:
    """A received item in the shape MissionItem.from_message reads."""

    def __init__(self, fields: dict):
        self.__dict__.update(fields)

    def get_type(self) -> str:
        return "MISSION_ITEM_INT"


@dataclass(kw_only=True)
class Fleet:
    urls: list[str]  # the ground station's addresses, one per vehicle (udpin)
    outs: list[Path]
    proxy: LossyProxy | None

    def received(self, i: int, what: str = "missions") -> list[list[MissionItem]]:
        """Every mission (`what` "fences": fence) vehicle i (0-based) received, oldest
        first."""
        if not self.outs[i].exists():
            return []
        doc = json.loads(self.outs[i].read_text())
        return [[MissionItem.from_message(_ItemMsg(f)) for f in m] for m in doc[what]]


@contextlib.contextmanager
def mavsdk_fleet(n: int, tmp: Path, *, faults: FaultConfig | None = None, seed: int = 1,
                 refuse_arm: bool = False, listen_ports: list[int] | None = None,
                 heartbeat_period: float | None = None) -> Iterator[Fleet]:
    """n MAVSDK vehicles (system ids 1..n) that send to udpin ports of ours (held until the
    vehicles are ready, released as the test gets them), or, with `listen_ports`, listen
    there themselves (udpin) for a ground station to speak first. `heartbeat_period`: each
    also repeats MAVSDK's HEARTBEAT that often (MAVSDK's own: once a second), for tests where
    a ground station connects many times and the wait for the first HEARTBEAT is not the
    subject."""
    held = HeldPorts(0 if listen_ports else n)
    ports = listen_ports or held.ports
    proxy = LossyProxy(ports, faults, seed=seed) if faults is not None else None
    targets = proxy.vehicle_ports if proxy else ports
    outs = [tmp / f"mavsdk{i + 1}.json" for i in range(n)]
    procs = []
    try:
        # every vehicle in one process (each its own Mavsdk instance): one Python start-up and
        # MAVSDK import (~0.2 s of CPU) for the fleet instead of one per vehicle
        argv = [sys.executable, str(VEHICLE)]
        for i, port in enumerate(targets):
            url = (f"udpin://127.0.0.1:{port}" if listen_ports else
                   f"udpout://127.0.0.1:{port}")
            argv += ["--sysid", str(i + 1), "--connect", url, "--out", str(outs[i])]
        if refuse_arm:
            argv.append("--refuse-arm")
        if heartbeat_period:
            argv += ["--heartbeat-period", f"{heartbeat_period:g}"]
        procs.append(subprocess.Popen(argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                      stderr=subprocess.DEVNULL, text=True))
        for p in procs:
            assert p.stdout.readline().strip() == "ready"
        held.release()  # the test's ground station binds them next
        yield Fleet(urls=[f"udpin:127.0.0.1:{p}" for p in ports], outs=outs, proxy=proxy)
    finally:
        held.release()
        for p in procs:  # SIGTERM, not stdin's end: MAVSDK's orderly shutdown takes ~0.6 s
            p.terminate()  # for five, and what they received is on disk already
        for p in procs:
            try:
                p.wait(5)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
            for f in (p.stdin, p.stdout):
                with contextlib.suppress(OSError):
                    f.close()
        if proxy is not None:
            proxy.close()
