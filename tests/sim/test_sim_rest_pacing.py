"""A simulator behind at rest (issue 12): with every vehicle standing, a speedup it cannot keep
up with no longer runs it flat out; it takes its REST_SHARE of a core (after REST_BURST of CPU)
and stops at the same sim time, with every step taken."""

from __future__ import annotations

import socket
import time

from missions import load_map
from sim.server import REST_BURST, REST_SHARE, ServeConfig, Server


def test_standing_vehicles_at_an_unreachable_speedup_take_a_tenth_of_a_core():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sink:
        sink.bind(("127.0.0.1", 0))
        server = Server(ServeConfig(world=load_map("map2"), vehicles=5, speedup=1e5,
                                    out_addrs=[sink.getsockname()] * 5))
        wall0, cpu0 = time.monotonic(), time.thread_time()
        server.run(lambda: False, max_time=20.0)  # 1000 steps, stopped by sim time
        wall, cpu = time.monotonic() - wall0, time.thread_time() - cpu0
    assert server.steps == 1000 and not server.moved
    # the share, its first burst and one step's worth of slack; a loaded machine gives less
    assert cpu <= REST_BURST + REST_SHARE * wall + 0.01, (cpu, wall)
