"""A simulator behind at rest (issue 12): with every vehicle standing, a speedup it cannot keep
up with no longer runs it flat out; it takes its REST_SHARE of a core (after REST_BURST of CPU)
and stops at the same sim time, with every step taken."""

from __future__ import annotations

import socket
import time

from missions import load_map
from sim import server as server_module
from sim.server import ServeConfig, Server


def test_standing_vehicles_at_an_unreachable_speedup_take_their_share_of_a_core(monkeypatch):
    """At a share of 5 % and a first burst of 5 ms (the defaults, 10 % and 50 ms, scaled down
    so that 300 standing steps, ~50 ms of CPU flat out, are held well apart from flat out
    in well under a second)."""
    share, burst = 0.05, 0.005
    monkeypatch.setattr(server_module, "REST_SHARE", share)
    monkeypatch.setattr(server_module, "REST_BURST", burst)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sink:
        sink.bind(("127.0.0.1", 0))
        server = Server(ServeConfig(world=load_map("map2"), vehicles=5, speedup=1e5,
                                    out_addrs=[sink.getsockname()] * 5))
        wall0, cpu0 = time.monotonic(), time.thread_time()
        server.run(lambda: False, max_time=6.0)  # 300 steps, stopped by sim time
        wall, cpu = time.monotonic() - wall0, time.thread_time() - cpu0
    assert server.steps == 300 and not server.moved
    # the share, its first burst, and what the loop's own waking while held costs beside it
    # (2-3 % of a core measured) with 5 ms of slack; flat out would be ~50 ms of CPU in as much
    # wall time (the bound then ~15 ms); a loaded machine gives less
    assert cpu <= burst + (share + 0.03) * wall + 0.005, (cpu, wall)
