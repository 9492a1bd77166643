"""A simulator paced by an in-process ground station (ServeConfig.paced, in-memory links: the
tests' memory_sim): a step waits while a reader that is reading has more than PACE_BACKLOG
unread, so on a busy machine the ground station falls no further behind the simulated world
than that; a reader that stops reading holds it for PACE_STALL only. Counted in datagrams and
steps, not seconds."""

from __future__ import annotations

import threading
import time

import pytest

from gcs.link import memory_pair
from missions import load_map
from sim.server import PACE_BACKLOG, ServeConfig, Server

TRUESIZE = 768  # [bytes] the kernel's accounting of one small datagram (PACE_BACKLOG's unit)


def _serve(paced: bool):
    gcs, vehicle = memory_pair()
    server = Server(ServeConfig(world=load_map("map2"), vehicles=1, speedup=200.0,
                                out_addrs=[("127.0.0.1", 0)], sockets=(vehicle,), paced=paced))
    stop = threading.Event()
    thread = threading.Thread(target=server.run, args=(stop.is_set,), daemon=True)
    return gcs, server, stop, thread


def _slow_reader(paced: bool, reads: int = 150) -> tuple[int, int]:
    """(datagrams the simulator sent, datagrams read) with a reader taking one every 2 ms."""
    gcs, server, stop, thread = _serve(paced)
    thread.start()
    try:
        for _ in range(reads):
            gcs.recv(65535)
            time.sleep(0.002)
        sent = server.links[0].stats.datagrams_out
    finally:
        stop.set()
        thread.join(10)
        gcs.close()
    assert not thread.is_alive()
    return sent, reads


@pytest.mark.parametrize("paced", [True, False])
def test_a_paced_simulator_runs_no_further_ahead_of_a_slow_reader_than_its_backlog(paced):
    sent, read = _slow_reader(paced)
    ahead = sent - read
    if paced:  # the backlog, and what one step and the input it answers send beyond it
        assert ahead <= PACE_BACKLOG // TRUESIZE + 10, (sent, read)
    else:  # at 200x it sends ~6000 datagrams a second of wall time
        assert ahead > 10 * (PACE_BACKLOG // TRUESIZE), (sent, read)


def test_a_reader_that_stops_reading_holds_a_paced_simulator_only_for_a_while():
    gcs, server, stop, thread = _serve(True)
    thread.start()
    try:
        for _ in range(20):
            gcs.recv(65535)
        t_stopped = server.time
        deadline = time.monotonic() + 30.0  # a guard: it passes at once on an idle machine
        while server.time < t_stopped + 30.0 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert server.time >= t_stopped + 30.0, "the simulator waited for a reader that had stopped"
    finally:
        stop.set()
        thread.join(10)
        gcs.close()
    assert not thread.is_alive()
