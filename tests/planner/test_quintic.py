"""Quintic segments: boundary conditions, C2 continuity, corner repair."""

import numpy as np
import pytest

from planner.quintic import KNOT_SPEED, QuinticTrajectory, timed_track

PTS = np.array([[0, 0, 0], [2, 0, 0], [2, 2, 1], [4, 3, 1], [4, 3, 3]], float)


def test_passes_every_sub_point_at_its_time_with_cruise_speed():
    q = QuinticTrajectory.through(PTS, speed=0.5)
    assert np.allclose(q.sample(q.times), PTS, atol=1e-9)
    legs = np.linalg.norm(np.diff(PTS, axis=0), axis=1)
    assert np.allclose(np.diff(q.times), legs / 0.5)
    speeds = np.linalg.norm(q.sample(q.times, 1), axis=1)
    assert speeds[0] == pytest.approx(0.5) and speeds[-1] == pytest.approx(0.5)
    # through a corner: the neighbours' chord over the time between them, below cruise
    chord = np.linalg.norm(PTS[2:] - PTS[:-2], axis=1)
    assert np.allclose(speeds[1:-1], KNOT_SPEED * chord / (legs[:-1] + legs[1:]) * 0.5)
    assert np.all(speeds[1:-1] < 0.5)
    assert np.allclose(q.sample(q.times, 2), 0.0, atol=1e-9)


def test_straight_run_keeps_to_the_line_and_its_duration():
    q = QuinticTrajectory.through([[0, 0, 0], [1, 0, 0], [3, 0, 0]], speed=0.8)
    t = np.linspace(0, q.duration, 50)
    xyz = q.sample(t)
    assert np.allclose(xyz[:, 1:], 0) and np.all(np.diff(xyz[:, 0]) > 0)
    assert q.duration == pytest.approx(3 / 0.8)


@pytest.mark.parametrize("derivative", [0, 1, 2])
def test_continuous_position_velocity_acceleration(derivative):
    q = QuinticTrajectory.through(PTS, speed=0.7)
    eps = 1e-7
    for t in q.times[1:-1]:
        left = q.sample(t - eps, derivative)
        right = q.sample(t + eps, derivative)
        assert np.allclose(left, right, atol=1e-5)


def test_stop_at_corner_keeps_to_the_straight_legs():
    q = QuinticTrajectory.through(PTS, speed=0.5, stop_at=range(1, 4))
    xyz = q.dense(0.01)
    # every sample lies on one of the legs
    def on_leg(p):
        for a, b in zip(PTS[:-1], PTS[1:]):
            d = b - a
            s = np.clip(np.dot(p - a, d) / np.dot(d, d), 0, 1)
            if np.linalg.norm(a + s * d - p) < 1e-6:
                return True
        return False

    assert all(on_leg(p) for p in xyz)


def test_dense_sampling_spacing_and_timing():
    q = QuinticTrajectory.through(PTS, speed=0.5)
    xyz = q.dense(0.05)
    assert np.linalg.norm(np.diff(xyz, axis=0), axis=1).max() <= 0.05
    t, track = timed_track(xyz, 0.5, delay=3.0)
    assert t[0] == 0 and t[1] == 3.0 and np.allclose(track[0], track[1])
    arc = np.linalg.norm(np.diff(xyz, axis=0), axis=1).sum()
    assert t[-1] == pytest.approx(3.0 + arc / 0.5)


def test_degenerate_input():
    with pytest.raises(ValueError, match="two distinct points"):
        QuinticTrajectory.through([[1, 1, 1], [1, 1, 1]], 0.5)


@pytest.mark.parametrize("derivative", [0, 1, 2])
def test_same_polynomials_as_scipys_bernstein_form(derivative):
    """The closed-form quintic Hermite segments are the ones scipy's BPoly.from_derivatives
    builds from the same knots (positions, velocities, accelerations), in 2D and 3D, with a
    stop at a corner and with non-zero accelerations at the knots."""
    from scipy.interpolate import BPoly

    from planner.quintic import _hermite

    rng = np.random.default_rng(3)
    for pts, stops in ((PTS, ()), (PTS[:, :2], ()), (PTS, (2,))):
        q = QuinticTrajectory.through(pts, speed=0.7, stop_at=stops)
        vel = q.sample(q.times, 1)
        ref = BPoly.from_derivatives(q.times, np.stack([q.points, vel, np.zeros_like(vel)], axis=1))
        t = np.r_[q.times, rng.uniform(0, q.duration, 200)]
        assert np.allclose(q.sample(t, derivative), ref(t, nu=derivative), rtol=0, atol=1e-9)
    acc = rng.normal(size=PTS.shape)
    times = np.r_[0.0, np.cumsum(rng.uniform(0.5, 3, len(PTS) - 1))]
    q = QuinticTrajectory(points=PTS, times=times,
                          coef=_hermite(PTS, vel := rng.normal(size=PTS.shape), acc, np.diff(times)))
    ref = BPoly.from_derivatives(times, np.stack([PTS, vel, acc], axis=1))
    t = rng.uniform(0, times[-1], 300)
    assert np.allclose(q.sample(t, derivative), ref(t, nu=derivative), rtol=0, atol=1e-9)
