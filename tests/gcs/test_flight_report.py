"""flight_report.analyse over a flight that follows its plan exactly: the report reads the
flight without changing it, and finds the flown track on the planned one."""

import copy

import numpy as np

from gcs.flight_report import analyse
from gcs.flight_telemetry import Flight, VehicleFlight
from gcs.mission_build import build_missions, lift
from missions import load_map
from planner import plan_routes


def test_analyse_does_not_change_the_flight():
    world = load_map("map2d")
    plan = plan_routes(world, seed=1, pop=6, iters=4, radius=0.11)
    ms = build_missions(world, plan, tolerance=0.05)
    w3 = world.embedded()
    clock = 7.25  # the vehicles' clock at the synchronised start, telemetry 0.05 s late
    vehicles = []
    for vp, vm in zip(plan.vehicles, ms.missions):
        xyz = lift(w3, vp.xyz)
        vehicles.append(VehicleFlight(id=vp.id, name=f"vehicle {vp.id}", last_seq=len(vm.items),
                                      t=list(vp.t + clock), xyz=list(xyz), complete=True,
                                      goal_time=float(vp.t[-1] + clock)))
    flight = Flight(vehicles=vehicles, t0=clock - 0.05)
    before = copy.deepcopy(flight)
    report = analyse(flight, ms, plan, world)
    assert flight.t0 == before.t0
    for a, b in zip(flight.vehicles, before.vehicles):
        assert a.t == b.t and np.array_equal(np.array(a.xyz), np.array(b.xyz))
        assert a.events == b.events and a.goal_time == b.goal_time
    assert abs(report.t0 - clock) < 0.02  # from the departure, not the late telemetry
    v = report.vehicles[0]
    assert v.reached_goal and v.max_deviation < 1e-6
    assert abs(v.flight_time - plan.vehicles[0].t[-1]) < 0.02
