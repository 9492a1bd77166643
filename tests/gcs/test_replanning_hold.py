"""When no safe re-plan exists (in-memory transport, the real simulator in a thread, the real
planner): a pop-up box over vehicle 1's goal. The gcs holds vehicle 1 where it is (and any
vehicle that would meet it there), tries again, then says in one line that it holds it for
good; the others (re-planned around it where they would meet it) fly on to their goals,
separated from it, and the flight ends with vehicle 1 held (reported as not at its goal), its
`Replan` record not ok."""

import io
import tomllib

import numpy as np
from memory_sim import memory_sim

from gcs.flight_report import analyse
from gcs.fly import fly
from gcs.mission_build import build_missions
from gcs.mission_protocol import MissionClient, upload_all
from gcs.replanning import MAX_ATTEMPTS, Replanner
from missions import load_map
from missions.scenario import parse_scenario
from planner import plan_routes

OVER_GOAL = """
[[events]]
at = 3.0
kind = "obstacle"
name = "shed"
type = "box"
min = [18.4, 0.0, 4.4]
max = [19.6, 0.6, 5.6]
"""


def test_no_safe_replan_holds_the_vehicle_and_says_so_while_the_others_fly_on():
    world = load_map("map2")
    plan = plan_routes(world, seed=0)
    ms = build_missions(world, plan)
    scenario = parse_scenario(tomllib.loads(OVER_GOAL), "over-goal.toml", world)
    out, err = io.StringIO(), io.StringIO()
    with memory_sim("map2", speedup=40) as links:
        for lk in links:
            lk.wait_heartbeat(5.0)
        assert all(o.ok for o in upload_all([MissionClient(lk) for lk in links],
                                            [lk.dialect.mission(m.items)
                                             for lk, m in zip(links, ms.missions)]))
        replanner = Replanner(world, plan, ms, links, scenario=scenario, out=out, err=err)
        flight = fly(links, ms.missions, world.embedded(), replanner=replanner)
    lines = err.getvalue().splitlines()
    assert any("no safe re-plan" in ln and f"after {MAX_ATTEMPTS} attempts" in ln
               and "vehicles 1 hold where they are" in ln for ln in lines), err.getvalue()
    assert sum("re-planning again" in ln for ln in lines) == MAX_ATTEMPTS - 1
    record = replanner.records[0]
    assert not record.ok and 1 in record.held and record.attempts == MAX_ATTEMPTS
    assert all(r.ok and 1 not in r.replanned for r in replanner.records[1:]), out.getvalue()
    report = analyse(flight, ms, replanner.flown_plan(), world)
    by_id = {v.id: v for v in report.vehicles}
    assert not by_id[1].reached_goal and not by_id[1].lost and not by_id[1].crashed
    assert all(by_id[v].reached_goal for v in (2, 3, 4, 5))
    assert report.separated, out.getvalue() + err.getvalue()
    t, xyz = flight.vehicles[0].track
    # held: from some moment on it stays where it is (how soon after the shed appeared
    # depends on the machine's load at speedup 40, so that moment is found, not assumed),
    # and it stays there for good while the others fly to their goals
    moving = np.flatnonzero(np.linalg.norm(xyz - xyz[-1], axis=1) >= 1e-3)
    stopped = t[moving[-1] + 1] if len(moving) else t[0]
    # it did fly on until the shed appeared (at t=3 s; held at once at 40x, it may stand from
    # the report at 3.0 on: `>` failed once on 10.0 - 7.0)
    assert stopped - flight.t0 >= 3.0 - 1e-9
    assert t[-1] - stopped > 20.0  # then held for good while the others flew on
    assert not flight.timed_out
