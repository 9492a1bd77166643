"""gcs.replanning's per-report detection, kept cheap (issue 21), judges with the same floats as
the plain formulas it replaced: where a vehicle's mission puts it (planner.checks.positions_at),
the path its reports trace over the speed window (np.linalg.norm of np.diff, summed), and the
speeds it reported (GLOBAL_POSITION_INT velocities in map units). Equal to the last bit: the
thresholds they are compared with decide holds and re-plans."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from gcs_simproc import map2_missions

from gcs.flight_telemetry import Flight, VehicleFlight
from gcs.replanning import SPEED_WINDOW, Replanner
from planner.checks import positions_at
from planner.plan import Plan


class _Position:
    """A GLOBAL_POSITION_INT as Replanner.observe reads it."""

    def __init__(self, ms: int, vx: int, vy: int, vz: int):
        self.time_boot_ms, self.vx, self.vy, self.vz = ms, vx, vy, vz

    def get_type(self):
        return "GLOBAL_POSITION_INT"


class _Link:
    sysid = 1


def _replanner():
    world, ms = map2_missions()
    plan = Plan(map=world.name, map_source=world.source, algorithm="synthetic", seed=None,
                cruise_speed=ms.missions[0].cruise_speed, radius=world.radius,
                separation=world.separation, vehicles=[])
    r = Replanner(world, plan, ms, [])
    flight = Flight(vehicles=[VehicleFlight(id=m.id, name=f"uav{m.id}", last_seq=len(m.items))
                              for m in ms.missions], t0=0.0)
    r.attach(flight, None)
    r.start = 0.0
    return r, flight.vehicles[0], ms.missions[0]


def _reference_speed(r, v, span):
    """The path over the window as gcs.replanning measured it before (numpy on the window)."""
    first = r.flying_from.get(v.id)
    if first is None or len(v.t) - first < 2:
        return None
    tail = max(first, len(v.t) - 64)
    t = np.asarray(v.t[tail:], float)
    if t[-1] - t[0] < span:
        return None
    k = max(0, int(np.searchsorted(t, t[-1] - span, side="right")) - 1)
    xyz = np.asarray(v.xyz[tail + k:], float).reshape(-1, 3)
    return float(np.linalg.norm(np.diff(xyz, axis=0), axis=1).sum() / (t[-1] - t[k]))


def test_planned_positions_path_speeds_and_reported_speeds_are_the_plain_formulas_floats():
    r, v, m = _replanner()
    rng = np.random.default_rng(21)
    r.flying_from[v.id] = 3
    speeds = 0
    for i in range(400):
        t = 0.1 * i + rng.normal(0, 0.003)
        if i % 37 == 5:
            t = v.t[-1]  # a repeated report
        elif i % 53 == 7:
            t = v.t[-1] - 0.05  # one out of order
        v.t.append(t)
        v.xyz.append(positions_at(np.array([t]), m.t, m.points)[0] + rng.normal(0, 0.02, 3))
        got, want = r._speed(v, SPEED_WINDOW), _reference_speed(r, v, SPEED_WINDOW)
        assert got == want, (i, got, want)
        speeds += got is not None
        for q in (t, -1.0, float(m.t[-1]) + 3.0, float(m.t[1])):
            assert np.array_equal(r._planned_at(v.id, q),
                                  positions_at(np.array([q]), m.t, m.points)[0])
        vel = [int(c) for c in rng.integers(-300, 300, 3)]
        r.observe(_Link, _Position(int(t * 1000), *vel))
        want_v = np.array([vel[1], vel[0], -vel[2]]) / 100.0 / r.w3.geo.scale
        assert np.array_equal(r._velocity(1), want_v)
        if i == 200:  # re-timed: the planned positions follow the new times
            r.missions[v.id] = m = replace(m, t=m.t + 0.37)
    assert speeds > 300
    assert np.array_equal(r._velocity(2), np.zeros(3))  # nothing reported yet
