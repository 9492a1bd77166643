"""flight_report.analyse over a flight that follows its plan exactly: the report reads the
flight without changing it, and finds the flown track on the planned one."""

import copy

import numpy as np
import pytest

from gcs.flight_report import analyse, polyline_distance
from gcs.flight_telemetry import Flight, VehicleFlight
from gcs.mission_build import build_missions, lift
from geometry.shapes import Ball
from missions import load_map
from missions.scenario import ObstacleEvent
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


def _exact_flight(world, plan, ms, clock):
    w3 = world.embedded()
    vehicles = [VehicleFlight(id=vp.id, name=f"vehicle {vp.id}", last_seq=len(vm.items),
                              t=list(vp.t + clock), xyz=list(lift(w3, vp.xyz)), complete=True,
                              goal_time=float(vp.t[-1] + clock))
                for vp, vm in zip(plan.vehicles, ms.missions)]
    return Flight(vehicles=vehicles, t0=clock)


def test_clearance_counts_the_scenario_obstacles_where_they_were():
    """A sphere of the scenario 0.05 from vehicle 1 when it passes (static, or moving so as to
    be there just then) sets its least clearance, counted only while the sphere is there and
    where it was then (review 16 finding 10: the map's obstacles only)."""
    world = load_map("map2")
    plan = plan_routes(world, seed=0)
    ms = build_missions(world, plan)
    flight = _exact_flight(world, plan, ms, clock=3.5)
    v1 = plan.vehicles[0]
    k = len(v1.t) // 2
    tk, pk = float(v1.t[k]), np.asarray(v1.xyz[k], float)
    centre = pk + np.array([0.0, 0.0, 0.25])  # 0.25 above it: clearance 0.25 - 0.2 = 0.05
    base = analyse(flight, ms, plan, world).vehicles[0].min_clearance
    assert base > 0.09  # the map's obstacles alone

    def clear(**event):
        e = ObstacleEvent(name="s", **event)
        return analyse(flight, ms, plan, world, events=[e]).vehicles[0].min_clearance

    def expected(at, until=np.inf, v=(0.0, 0.0, 0.0), c0=centre):  # by hand: centre c0 at `at`
        t, xyz = v1.t, np.asarray(v1.xyz, float)
        there = (t >= at) & (t < until)
        c = np.linalg.norm(xyz[there] - (c0 + np.outer(t[there] - at, np.asarray(v))), axis=1) - 0.2
        return min(c.min(), base)

    assert expected(tk - 1.0) <= 0.05
    assert clear(at=tk - 1.0, shape=Ball(center=centre, radius=0.2)) == \
        pytest.approx(expected(tk - 1.0), abs=1e-9)
    assert clear(at=tk - 1.0, shape=Ball(center=centre, radius=0.2), until=tk - 0.5) == \
        pytest.approx(expected(tk - 1.0, tk - 0.5), abs=1e-9)
    assert clear(at=tk + 0.5, shape=Ball(center=centre, radius=0.2)) == \
        pytest.approx(expected(tk + 0.5), abs=1e-9)
    v = np.array([0.3, 0.0, 0.0])
    moving = Ball(center=centre - v * 2.0, radius=0.2)  # there at tk, having moved 2 s
    assert clear(at=tk - 2.0, shape=moving, velocity=v) == \
        pytest.approx(expected(tk - 2.0, v=v, c0=moving.center), abs=1e-9)
    assert clear(at=tk - 2.0, shape=moving, velocity=-v) == \
        pytest.approx(expected(tk - 2.0, v=-v, c0=moving.center), abs=1e-9)  # the other way


def test_polyline_distance_is_the_least_over_every_segment():
    """The pruned search (segments near the nearest vertex) gives what measuring every
    segment gives, on random walks with repeated vertices and points near and far."""
    rng = np.random.default_rng(4)
    for trial in range(40):
        m = int(rng.integers(2, 200))
        line = np.cumsum(rng.normal(size=(m, 3)) * rng.uniform(0.001, 1.0), axis=0)
        if trial % 2:
            line[rng.integers(0, m, 3)] = line[0]  # zero-length and doubling-back segments
        p = line[rng.integers(0, m, 30)] + rng.normal(size=(30, 3)) * rng.uniform(0.0, 3.0)
        a, ab = line[:-1], np.diff(line, axis=0)
        u = np.clip(np.einsum("pmk,mk->pm", p[:, None] - a, ab)
                    / np.maximum((ab * ab).sum(axis=1), 1e-18), 0.0, 1.0)
        every = np.linalg.norm(p[:, None] - (a + u[..., None] * ab), axis=2).min(axis=1)
        assert polyline_distance(p, line) == pytest.approx(every, abs=1e-12)
