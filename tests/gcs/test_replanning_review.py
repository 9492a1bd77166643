"""Re-planning in flight: the cases of the issue-16 review (/work/brief/REVIEW16.md findings
1, 2, 4), in memory (gcs.link.memory_pair, the real simulator in a thread, the real planner):
a simulator that dies mid-flight ends the flight (timed out), not a hang; an event that comes
while a re-plan is under way is assessed, and the vehicles it endangers held, at once."""

import _thread
import io
import logging
import threading
import tomllib

import pytest
from memory_sim import memory_sim

from gcs.fly import fly
from gcs.mission_build import build_missions
from gcs.mission_protocol import MissionClient, upload_all
from gcs.replanning import Replanner
from missions import load_map
from missions.scenario import parse_scenario
from planner import plan_routes

GUARD = 60.0  # [s wall] a flight that hangs is interrupted (the test fails) after this


@pytest.fixture(scope="module")
def map2():
    world = load_map("map2")
    plan = plan_routes(world, seed=0)
    return world, plan, build_missions(world, plan)


def _upload(links, ms):
    for lk in links:
        lk.wait_heartbeat(5.0)
    assert all(o.ok for o in upload_all([MissionClient(lk) for lk in links],
                                        [lk.dialect.mission(m.items)
                                         for lk, m in zip(links, ms.missions)]))


def _guarded(run):
    """run() with a guard that interrupts it (as Ctrl-C would) if it hangs."""
    timer = threading.Timer(GUARD, _thread.interrupt_main)
    timer.start()
    try:
        return run()
    finally:
        timer.cancel()


def test_a_simulator_that_dies_mid_flight_times_the_flight_out(map2, caplog):
    world, plan, ms = map2
    stop = threading.Event()
    out, err = io.StringIO(), io.StringIO()

    def on_position(vid, t, xyz):
        if t > 3.0:
            stop.set()  # the simulator stops: every link falls silent

    with memory_sim("map2", speedup=20, stop=stop) as links:
        _upload(links, ms)
        replanner = Replanner(world, plan, ms, links, out=out, err=err)
        with caplog.at_level(logging.WARNING, logger="gcs.fly"):
            flight = _guarded(lambda: fly(links, ms.missions, world.embedded(),
                                          stall_timeout=1.0, on_position=on_position,
                                          replanner=replanner))
    assert not flight.aborted, "the flight hung until interrupted"
    assert flight.timed_out
    assert any("no position from" in r.getMessage() for r in caplog.records)
    assert not any(v.lost for v in flight.vehicles)  # everyone silent at once: nobody lost
