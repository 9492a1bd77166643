"""The shipped map 2 scenarios (missions/scenarios) cut map 2's plan where they say: the
pop-up box crosses every planned route after it appears and before any vehicle reaches it,
the moving sphere meets exactly two vehicles where they will be, the lost vehicle is
mid-flight with a neighbour due to pass its descent, the slowed one falls into another's
way. Planned tracks on the flight clock, sampled every 0.05 s."""

import numpy as np
import pytest

from missions import load_map, load_scenario
from planner import plan_routes

WORLD = load_map("map2")
LAND_SPEED = 0.05  # [map units/s] the simulator's LAND_SPEED (50 cm/s) at 10 m per unit


@pytest.fixture(scope="module")
def tracks():
    plan = plan_routes(WORLD, seed=0)
    end = max(v.t[-1] for v in plan.vehicles)
    t = np.arange(0.0, end + 30.0, 0.05)

    def sample(v, times):
        return np.stack([np.interp(times, v.t, v.xyz[:, k]) for k in range(3)], axis=1)

    return t, {v.id: sample(v, t) for v in plan.vehicles}, {v.id: v for v in plan.vehicles}


def clearance(event, t, xyz):
    """Each sample's distance to the event's obstacle where it is then (inf: not there),
    measured in the obstacle's frame (its shape at `at`, the track moved back)."""
    there = np.array([event.present(tt) for tt in t])
    back = xyz - (0 if event.velocity is None else np.outer(t - event.at, event.velocity))
    return np.array([event.shape.distance(p) if ok else np.inf for ok, p in zip(there, back)])


def test_the_popup_crosses_every_route_after_it_appears(tracks):
    t, xyz, _ = tracks
    (popup,) = load_scenario("map2-popup", WORLD).obstacles
    for vid, track in xyz.items():
        d = clearance(popup, t, track)
        assert d.min() < 0, f"vehicle {vid} misses the pop-up"
        first = t[np.argmax(d < WORLD.radius)]
        assert first > popup.at + 10, f"vehicle {vid} reaches it {first - popup.at:.1f} s after"
        # and before it appears nobody was where it will be
        whole = popup.shape_at(popup.at)
        assert min(whole.distance(p) for p in track[t < popup.at]) > WORLD.radius


def test_the_moving_sphere_meets_exactly_two_vehicles(tracks):
    t, xyz, _ = tracks
    (sphere,) = load_scenario("map2-moving-sphere", WORLD).obstacles
    assert sphere.moving
    hit = {vid for vid, track in xyz.items() if clearance(sphere, t, track).min() < WORLD.radius}
    assert hit == {4, 5}
    for vid in set(xyz) - hit:
        assert clearance(sphere, t, xyz[vid]).min() > 1.0  # the others are far from it
    assert np.allclose(sphere.shape_at(20.0).center, sphere.shape.center + 10 * sphere.velocity)


def test_the_lost_vehicle_is_mid_flight_and_its_descent_is_in_a_neighbours_way(tracks):
    t, xyz, plans = tracks
    (lost,) = load_scenario("map2-lost", WORLD).lost
    assert lost.how == "silent"
    v = plans[lost.vehicle]
    assert v.t[0] + 10 < lost.at < v.t[-1] - 10
    where = xyz[lost.vehicle][np.searchsorted(t, lost.at)]
    down = np.where(t[:, None] < lost.at, xyz[lost.vehicle],
                    where - [0, 0, 1] * np.clip((t - lost.at) * LAND_SPEED, 0,
                                                where[2] - 0.1)[:, None])
    gaps = {vid: np.linalg.norm(track - down, axis=1)[t >= lost.at].min()
            for vid, track in xyz.items() if vid != lost.vehicle}
    assert min(gaps.values()) < WORLD.separation, gaps


def test_the_slowed_vehicle_falls_into_anothers_way(tracks):
    t, xyz, plans = tracks
    (slow,) = load_scenario("map2-slow", WORLD).slow
    v = plans[slow.vehicle]
    late = np.where(t < slow.at, t, slow.at + (t - slow.at) * slow.factor)
    track = np.stack([np.interp(late, v.t, v.xyz[:, k]) for k in range(3)], axis=1)
    planned = min(np.linalg.norm(xyz[j] - xyz[slow.vehicle], axis=1).min()
                  for j in xyz if j != slow.vehicle)
    slowed = min(np.linalg.norm(xyz[j] - track, axis=1).min() for j in xyz if j != slow.vehicle)
    assert planned >= WORLD.separation > slowed
