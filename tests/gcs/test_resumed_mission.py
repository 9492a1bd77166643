"""A mission re-planned in flight, as the simulator flies it (in-memory transport): held
mid-flight, the new mission (gcs.mission_build.build_resumed_mission) uploaded and verified
while the other vehicle flies on, DO_SET_MISSION_CURRENT to its first waypoint, AUTO at
resume_at: it waits at the hold point until then and flies the new route at the new
mission's speed (its DO_CHANGE_SPEED runs again on resume) to the new goal."""

from dataclasses import replace

import numpy as np
import pytest
from gcs_simproc import map2_missions
from gcs_synthetic import vehicle_plan
from memory_sim import memory_sim

from gcs.dialect import Command
from gcs.flight_telemetry import Flight, VehicleFlight, observe
from gcs.fly import ack_all, start
from gcs.link import wait_readable
from gcs.mission_build import build_resumed_mission, clearance_radius
from gcs.mission_protocol import MissionClient, upload_all
from gcs.replanning import _resumed_missions
from missions import load_map
from missions.mavlink import Cmd
from planner import plan_routes
from planner.checks import positions_at
from planner.replan import Hazards, replan


def test_a_held_vehicle_flies_its_new_mission_from_the_hold_point_at_resume_at():
    world, ms = map2_missions()
    w3 = world.embedded()
    with memory_sim("map2", 2, speedup=50) as links:
        for lk in links:
            lk.wait_heartbeat(5.0)
        missions = ms.missions[:2]
        assert all(o.ok for o in upload_all([MissionClient(lk) for lk in links],
                                            [lk.dialect.mission(m.items)
                                             for lk, m in zip(links, missions)]))
        vf = {lk.sysid: VehicleFlight(id=lk.sysid, name=lk.name,
                                      last_seq=len(m.items) - 1)
              for lk, m in zip(links, missions)}
        flight = Flight(vehicles=list(vf.values()), t0=0.0)

        def observer(lk, m):
            observe(vf[lk.sysid], m, w3, lk)

        def read_until(cond, links=links):
            while not cond():
                wait_readable(links, 0.05)
                for lk in links:
                    while (m := lk.poll()) is not None:
                        observer(lk, m)

        start(links, flight, observer, 5.0)
        clock = lambda: flight.now - flight.t0  # noqa: E731
        one, other = links
        read_until(lambda: clock() > 6.0)
        ack_all([one], lambda lk: lk.dialect.hold, 5.0, observer)
        held_at = len(vf[1].t)
        read_until(lambda: len(vf[1].t) > held_at + 2)
        hold = vf[1].xyz[-1].copy()
        now = clock()
        resume_at = now + 4.0
        rest = missions[0].points[missions[0].t > now][:6]  # on along its route, slower
        goal = rest[-1]
        xyz = np.r_[hold[None, :], rest]
        s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(xyz, axis=0), axis=1))]
        vp = replace(vehicle_plan(1, [hold, goal], speed=0.4), t=resume_at + s / 0.4, xyz=xyz)
        new = build_resumed_mission(w3, vp, home=np.array(world.vehicles[0].start, float),
                                    resume_at=resume_at, cruise_speed=0.4)
        assert [it.command for it in new.items[:4]] == [
            Cmd.NAV_WAYPOINT, Cmd.NAV_TAKEOFF, Cmd.NAV_WAYPOINT, Cmd.DO_CHANGE_SPEED]
        assert new.first_waypoint == 2
        flown_before = len(vf[2].t)
        one.tap = lambda m: observer(one, m)  # its telemetry still recorded meanwhile
        MissionClient(one).upload_verified(one.dialect.mission(new.items))  # 2 flies on
        one.tap = None
        vf[1].last_seq = len(new.items) - 1
        ack_all([one], lambda lk: Command(what="set current", command=Cmd.DO_SET_MISSION_CURRENT,
                                          params=(new.first_waypoint,)), 5.0, observer)
        read_until(lambda: clock() >= resume_at)
        ack_all([one], lambda lk: lk.dialect.resume, 5.0, observer)
        acked = clock()  # the vehicle's time when its COMMAND_ACK had come
        read_until(lambda: vf[1].done or clock() > resume_at + 200)
        n = len(vf[1].t)
        read_until(lambda: len(vf[1].t) > n + 1)  # a position from after the goal
    t, xyz = vf[1].track
    t = t - flight.t0
    waiting = (t > now) & (t < resume_at - 0.1)
    assert waiting.sum() > 3
    assert np.abs(xyz[waiting] - hold).max() < 1e-3  # held where it stopped until resume_at
    moved = np.flatnonzero((t > now) & (np.linalg.norm(xyz - hold, axis=1) > 1e-3))[0]
    left = t[moved] - np.linalg.norm(xyz[moved] - hold) / 0.4  # when it left the hold point
    # not before the clock said so, and on the command (within a telemetry period of its ACK:
    # how late the ACK itself comes depends on the machine's load, not on the code)
    assert resume_at - 0.05 <= left <= acked + 0.25
    flying = t > left + 0.2
    lag = np.linalg.norm(xyz[flying] - positions_at(t[flying] - (left - resume_at), new.t,
                                                    new.points), axis=1)
    assert lag.max() < 0.02  # on the new mission, at its speed (its DO_CHANGE_SPEED re-run)
    assert vf[1].complete and not vf[1].crashed
    assert np.linalg.norm(xyz[-1] - goal) < 0.02
    assert len(vf[2].t) > flown_before  # the other vehicle's telemetry went on meanwhile


def test_a_mission_resumed_from_within_the_radius_may_only_get_away():
    """Vehicle 4 held 0.0995 below obstacle 3 (radius 0.1), where its route passes at the
    radius and its telemetry rounded it nearer: the re-plan's resumed mission starts there and
    comes no nearer, so the gcs takes it (VehicleMission.clear, the planner's rule); a mission
    that came nearer than it starts is refused, and one from outside the radius needs it all
    along, as before."""
    world = load_map("map2")
    plan = plan_routes(world, seed=0)
    pos = {v.id: positions_at(np.array([10.0]), *v.track)[0] for v in plan.vehicles}
    pos[4] = np.array([15.24, 3.93, 2.0005])
    r = replan(world, plan, now=10.0, resume_at=13.0, positions=pos, replan_ids=[4],
               hazards=Hazards())
    assert r.ok, r.failures
    m = _resumed_missions(world, r.plan, [4], resume_at=13.0, speeds={}, tolerance=0.02,
                          static=())[4]
    radius = clearance_radius(world.embedded())
    assert m.start_clearance == pytest.approx(0.0995, abs=1e-4)
    assert m.start_clearance - 1e-9 <= m.clearance < radius and m.clear(radius)
    assert not replace(m, clearance=m.start_clearance - 1e-3).clear(radius)
    assert not replace(m, start_clearance=np.inf).clear(radius)
