"""The real simulator (sim.server.Server) in a thread of the test process, each vehicle joined
to a ground-station VehicleLink by an in-memory datagram pair (gcs.link.memory_pair): the
mission protocol runs its real code at both ends, with the simulator's seeded faults if asked,
but with no process to start and no port to find. For protocol unit tests; end-to-end tests
keep real UDP and the real `sim serve` process."""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator

from gcs.link import MEMORY, VehicleLink, memory_pair
from missions import load_map, load_scenario
from sim.faults import FaultConfig
from sim.server import ServeConfig, Server


@contextlib.contextmanager
def memory_sim(map_name: str, vehicles: int | None = None, *, speedup: float = 10.0,
               faults: FaultConfig | None = None, seed: int = 0,
               log_path: str | None = None,
               scenario: str | None = None,
               stop: threading.Event | None = None) -> Iterator[list[VehicleLink]]:
    """`with memory_sim("map2") as links:` one link per vehicle (system ids 1..n);
    `scenario`: a scenario name or path the simulator plays (missions.scenario); `stop`: set
    it to stop the simulator early (it dies: every link falls silent)."""
    world = load_map(map_name)
    n = vehicles or len(world.vehicles)
    pairs = [memory_pair() for _ in range(n)]
    server = Server(ServeConfig(world=world, vehicles=n, out_addrs=[("127.0.0.1", 0)] * n,
                                speedup=speedup, faults=faults or FaultConfig(), seed=seed,
                                log_path=log_path,
                                scenario=load_scenario(scenario, world) if scenario else None,
                                sockets=tuple(vehicle for _, vehicle in pairs), paced=True))
    stop = stop or threading.Event()
    thread = threading.Thread(target=server.run, args=(stop.is_set,), name="memory-sim",
                              daemon=True)
    links = [VehicleLink(MEMORY, sysid=i + 1, sock=gcs) for i, (gcs, _) in enumerate(pairs)]
    thread.start()
    try:
        yield links
    finally:
        stop.set()
        thread.join(10)
        for lk in links:
            lk.close()
    assert not thread.is_alive(), "the simulator thread did not stop"
