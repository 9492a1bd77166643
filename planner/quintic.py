"""Quintic trajectory stage (Saxena & Dewangan, Section 3.4, Eq. 13):
S(t) = a5 t^5 + a4 t^4 + a3 t^3 + a2 t^2 + a1 t + a0 per segment between sub-points.

Each segment is the quintic with given position, velocity and acceleration at both ends: in
the segment's own time s = (t - t_i) / h_i in [0, 1], the quintic Hermite form
    S = P0 H0 + h V0 H1 + h^2 A0 H2 + h^2 A1 H3 + h V1 H4 + P1 H5,
    H0 = 1 - 10 s^3 + 15 s^4 - 6 s^5      H5 = 10 s^3 - 15 s^4 + 6 s^5
    H1 = s - 6 s^3 + 8 s^4 - 3 s^5        H4 = -4 s^3 + 7 s^4 - 3 s^5
    H2 = (s^2 - 3 s^3 + 3 s^4 - s^5) / 2  H3 = (s^3 - 2 s^4 + s^5) / 2,
kept as the coefficients a0..a5 of Eq. 13 (in s) and evaluated by Horner's rule. It is the
polynomial scipy's BPoly.from_derivatives builds (in Bernstein form; tests/planner/test_quintic.py
holds the two together), without importing scipy.interpolate (a quarter of a second). At a sub-point the
velocity is a cardinal spline's: half the Catmull-Rom one (neighbours' chord over the time
between them), so slower through a corner, and the acceleration is zero, so
position, velocity and acceleration are continuous. Segment durations are leg length /
cruise speed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Knot velocity as a share of the Catmull-Rom one. 1 overshoots corners (map2's trajectories
# come out 1.7 % longer than their routes), 0.5 adds 0.6 %, 0 stops at every knot.
KNOT_SPEED = 0.5


@dataclass(frozen=True, kw_only=True, eq=False)
class QuinticTrajectory:
    points: np.ndarray  # (n, dim) sub-points
    times: np.ndarray  # (n,) [s] when each sub-point is passed
    coef: np.ndarray  # (n - 1, 6, dim) a0..a5 of each segment, in its own time s in [0, 1]

    @classmethod
    def through(cls, points, speed: float, stop_at=()) -> QuinticTrajectory:
        """Fit the trajectory through `points` at cruise `speed` [map units / s]. At the
        sub-points indexed in `stop_at` the velocity is zero, so the curve keeps exactly to
        the straight legs there (the last-resort repair of a corner that cuts an obstacle)."""
        p = np.asarray(points, float)
        keep = np.r_[True, np.linalg.norm(np.diff(p, axis=0), axis=1) > 1e-9]
        p = p[keep]
        stops = np.zeros(len(keep), bool)
        stops[list(stop_at)] = True
        stops = stops[keep]
        if len(p) < 2:
            raise ValueError("a trajectory needs two distinct points")
        legs = np.diff(p, axis=0)
        ln = np.linalg.norm(legs, axis=1)
        u = legs / ln[:, None]
        # cardinal-spline velocity: KNOT_SPEED times the chord of the neighbours over the
        # time between them (Catmull-Rom at 1); slower through corners, which keeps the
        # curve from overshooting them
        durations = ln / speed
        vel = np.empty_like(p)
        vel[0], vel[-1] = speed * u[0], speed * u[-1]
        vel[1:-1] = KNOT_SPEED * (p[2:] - p[:-2]) / (durations[:-1] + durations[1:])[:, None]
        vel[stops] = 0.0
        acc = np.zeros_like(p)
        times = np.r_[0.0, np.cumsum(durations)]
        return cls(points=p, times=times, coef=_hermite(p, vel, acc, durations))

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def sample(self, t, derivative: int = 0) -> np.ndarray:
        """Position (0), velocity (1) or acceleration (2) at times t: shape (..., dim)."""
        if derivative not in (0, 1, 2):
            raise ValueError("derivative must be 0, 1 or 2")
        t = np.clip(np.asarray(t, float), 0.0, self.duration)
        i = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.coef) - 1)
        h = self.times[i + 1] - self.times[i]
        s = ((t - self.times[i]) / h)[..., None]
        c = self.coef[i]  # (..., 6, dim)
        if derivative:  # d/dt = d/ds / h
            c = c[..., 1:, :] * np.arange(1.0, c.shape[-2])[:, None]
            if derivative == 2:
                c = c[..., 1:, :] * np.arange(1.0, c.shape[-2])[:, None]
        out = c[..., -1, :]
        for j in range(c.shape[-2] - 2, -1, -1):
            out = out * s + c[..., j, :]
        return out / (h[..., None] ** derivative) if derivative else out

    def dense(self, spacing: float = 0.05) -> np.ndarray:
        """Positions along the whole trajectory, consecutive ones at most `spacing` apart."""
        n = max(2, int(np.ceil(self.duration * 4)))
        while True:
            t = np.linspace(0, self.duration, n)
            xyz = self.sample(t)
            step = np.linalg.norm(np.diff(xyz, axis=0), axis=1).max()
            if step <= spacing:
                return xyz
            n = int(np.ceil(n * step / spacing * 1.05)) + 1


def _hermite(p, v, a, h) -> np.ndarray:
    """(n - 1, 6, dim) coefficients a0..a5 in s of the quintics from p[i], v[i], a[i] to
    p[i + 1], v[i + 1], a[i + 1] over durations h[i]."""
    h = h[:, None]
    dp = p[1:] - p[:-1]
    v0, v1 = h * v[:-1], h * v[1:]
    a0, a1 = h * h * a[:-1], h * h * a[1:]
    return np.stack([p[:-1], v0, 0.5 * a0,
                     10 * dp - 6 * v0 - 4 * v1 - 1.5 * a0 + 0.5 * a1,
                     -15 * dp + 8 * v0 + 7 * v1 + 1.5 * a0 - a1,
                     6 * dp - 3 * v0 - 3 * v1 - 0.5 * a0 + 0.5 * a1], axis=1)


def timed_track(xyz: np.ndarray, speed: float, delay: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(t, xyz) of a vehicle flying the polyline at constant `speed` [map units / s] after
    waiting `delay` [s] at its first point (the first point is then repeated at t = 0)."""
    xyz = np.asarray(xyz, float)
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(xyz, axis=0), axis=1))]
    t = delay + s / speed
    if delay > 0:
        return np.r_[0.0, t], np.vstack([xyz[:1], xyz])
    return t, xyz
