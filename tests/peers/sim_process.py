"""`sim serve` for ground-station tests, with no port chosen in advance: each vehicle binds its
own (port 0) and the simulator reports it ("vehicle N listens on HOST:PORT"); the ground
station then talks to it with `udpout:` and the vehicle answers whoever spoke. The vehicles'
fixed outputs (--out-ports) go to sockets held here for the whole run. Served by a thread of
the test (tests/peers/sim_thread.py: the real command over real loopback UDP, without the
~0.4 s of CPU a `python -m sim` process costs); the tests that use it are about the ground
station, not the simulator's process."""

from __future__ import annotations

import contextlib
import re
import socket
import tempfile
from collections.abc import Iterator
from pathlib import Path

from sim_thread import ServeThread


@contextlib.contextmanager
def listening_sim(map_name: str, vehicles: int, *extra: str, speedup: float = 10.0,
                  timeout: float = 30.0) -> Iterator[list[str]]:
    """`with listening_sim("map2", 1, "--autopilot", "px4") as urls:` the `udpout:` address
    of each vehicle, in system-id order."""
    sinks = []
    with contextlib.ExitStack() as stack:
        for _ in range(vehicles):
            s = stack.enter_context(socket.socket(socket.AF_INET, socket.SOCK_DGRAM))
            s.bind(("127.0.0.1", 0))
            sinks.append(s)
        log = Path(stack.enter_context(tempfile.TemporaryDirectory())) / "sim.log"
        argv = ["serve", "--map", map_name, "--vehicles", str(vehicles), "--speedup",
                f"{speedup:g}", "--out-ports", ",".join(str(s.getsockname()[1]) for s in sinks),
                *extra]
        sim = ServeThread(argv, log).start(timeout)
        try:
            ports = dict(re.findall(r"vehicle (\d+) listens on [\d.]+:(\d+)", log.read_text()))
            assert len(ports) == vehicles, f"the simulator did not get ready: {ports}"
            yield [f"udpout:127.0.0.1:{ports[str(i + 1)]}" for i in range(vehicles)]
        finally:
            sim.stop()
