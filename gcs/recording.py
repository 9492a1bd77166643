"""Rerun recordings: the one module that imports rerun (imported lazily: it is large).

Entity layout: `world/bounds`, `world/obstacles/*`, `world/uavN/{start,goal,route,trajectory}`,
`convergence/uavN` on the `iteration` timeline, `checks/clearance/uavN` and
`checks/separation` on the `plan_time` (planned) timeline, `world/violations` where a check
fails. The default blueprint opens on the 3D view with the curves beside it.
"""

from __future__ import annotations

import contextlib
import errno
import os
import uuid
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from geometry import ObstacleSet
from missions import Ball, Box, Convex, World
from planner.checks import separation_series
from planner.plan import Plan

MAX_SERIES = 600  # samples per time series: plenty for a plot, small files


def _lift(world: World, xyz: np.ndarray) -> np.ndarray:
    """2D map points -> 3D at the flight altitude (what the simulator flies)."""
    xyz = np.asarray(xyz, float)
    if xyz.shape[-1] == 3:
        return xyz
    return np.concatenate([xyz, np.full((*xyz.shape[:-1], 1), world.altitude)], axis=-1)


def _blueprint(series: list[str]):
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="/world", name="3D"),
            rrb.Vertical(
                *[rrb.TimeSeriesView(origin=f"/{s}", name=s) for s in series],
                rrb.TextLogView(origin="/events", name="events"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def preload() -> None:
    """Import rerun now (~0.4 s), so that writing the recording after Ctrl-C or SIGTERM is
    not slowed by it."""
    import rerun  # noqa: F401
    import rerun.blueprint  # noqa: F401


@contextlib.contextmanager
def recording(path: str | os.PathLike, series: tuple[str, ...] = ("convergence", "checks")) -> Iterator:
    """A RecordingStream saved to a temporary file beside `path`, closed and renamed into
    place on exit, also on errors and Ctrl-C (so a recording is never left without footer)."""
    import rerun as rr

    path = Path(path)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.tmp")
    rec = rr.RecordingStream("salpgcs", recording_id=str(uuid.uuid4()))
    try:
        rec.save(str(tmp), default_blueprint=_blueprint(list(series)))
    except RuntimeError as e:  # rerun's own error for a file it cannot create
        raise OSError(errno.EIO, f"cannot create the recording ({e})".split(", path:")[0],
                      str(path)) from None
    try:
        yield rec
    finally:
        rec.flush()
        rec.disconnect()
        os.replace(tmp, path)


def log_world(rec, world: World) -> None:
    """Bounds, obstacles, starts and goals (static)."""
    import rerun as rr

    w3 = world.embedded()
    rec.log(
        "world/bounds",
        rr.Boxes3D(mins=[w3.lo], sizes=[w3.hi - w3.lo], colors=[[120, 120, 120]]),
        static=True,
    )
    boxes = [o for o in w3.obstacles if isinstance(o, Box)]
    if boxes:
        rec.log(
            "world/obstacles/boxes",
            rr.Boxes3D(
                mins=[b.lo for b in boxes], sizes=[b.hi - b.lo for b in boxes],
                labels=[b.name for b in boxes], colors=[[200, 90, 60]] * len(boxes),
                fill_mode=rr.components.FillMode.Solid,
            ),
            static=True,
        )
    for i, o in enumerate(w3.obstacles):
        if isinstance(o, Convex):
            rec.log(
                f"world/obstacles/convex{i + 1}",
                rr.Mesh3D(
                    vertex_positions=o.vertices, triangle_indices=o.faces,
                    vertex_colors=[[170, 120, 80]] * len(o.vertices),
                ),
                static=True,
            )
        elif isinstance(o, Ball):
            rec.log(
                f"world/obstacles/ball{i + 1}",
                rr.Ellipsoids3D(centers=[o.center], half_sizes=[[o.radius] * 3]),
                static=True,
            )
    for v in w3.vehicles:
        rec.log(f"world/uav{v.id}/start", rr.Points3D([v.start], radii=0.12, labels=[f"S{v.id}"]),
                static=True)
        rec.log(f"world/uav{v.id}/goal", rr.Points3D([v.goal], radii=0.12, labels=[f"G{v.id}"]),
                static=True)


def _decimate(t: np.ndarray, *arrays: np.ndarray, n: int = MAX_SERIES):
    if len(t) <= n:
        return (t, *arrays)
    idx = np.unique(np.linspace(0, len(t) - 1, n).astype(int))
    return (t[idx], *[a[idx] for a in arrays])


def log_plan(rec, world: World, plan: Plan) -> None:
    """Routes, quintic trajectories, convergence curves and the plan's collision checks."""
    import rerun as rr

    obstacles = ObstacleSet(world.obstacles)
    bad_points = []
    for v in plan.vehicles:
        base = f"world/uav{v.id}"
        rec.log(f"{base}/route", rr.LineStrips3D([_lift(world, v.waypoints)], radii=0.02),
                static=True)
        rec.log(f"{base}/route_points", rr.Points3D(_lift(world, v.waypoints), radii=0.05),
                static=True)
        rec.log(f"{base}/trajectory", rr.LineStrips3D([_lift(world, v.xyz)], radii=0.03),
                static=True)
        if len(v.convergence):
            rec.send_columns(
                f"convergence/uav{v.id}",
                indexes=[rr.TimeColumn("iteration", sequence=np.arange(1, len(v.convergence) + 1))],
                columns=rr.Scalars.columns(scalars=v.convergence),
            )
        t, xyz = _decimate(v.t, v.xyz)
        clearance = np.array([obstacles.point_clearance(p)[0] for p in xyz])
        rec.send_columns(
            f"checks/clearance/uav{v.id}",
            indexes=[rr.TimeColumn("plan_time", duration=t)],
            columns=rr.Scalars.columns(scalars=clearance),
        )
        bad_points.extend(_lift(world, xyz[clearance < world.radius]))
    if len(plan.vehicles) > 1:
        grid_t, sep = separation_series([v.track for v in plan.vehicles], dt=0.1)
        grid_t, sep = _decimate(grid_t, sep)
        rec.send_columns(
            "checks/separation",
            indexes=[rr.TimeColumn("plan_time", duration=grid_t)],
            columns=rr.Scalars.columns(scalars=np.minimum(sep, 1e3)),
        )
        rec.log("checks/separation_required", rr.SeriesLines(names="required"), static=True)
        rec.send_columns(
            "checks/separation_required",
            indexes=[rr.TimeColumn("plan_time", duration=grid_t[[0, -1]])],
            columns=rr.Scalars.columns(scalars=[plan.separation] * 2),
        )
        if not plan.separated:
            t_at, i, j = plan.min_separation_at
            for vid in (i, j):
                vp = next(v for v in plan.vehicles if v.id == vid)
                bad_points.append(_lift(world, vp.xyz[np.argmin(np.abs(vp.t - t_at))]))
    rec.log(
        "world/violations",
        rr.Points3D(np.array(bad_points).reshape(-1, 3), radii=0.15, colors=[[255, 0, 0]]),
        static=True,
    )
    status = "all checks passed" if plan.ok else "CHECKS FAILED"
    rec.log("events", rr.TextLog(
        f"plan {plan.map} ({plan.algorithm}, seed {plan.seed}): {status}; min separation "
        f"{plan.min_separation:.3f} (required {plan.separation:g})",
        level=rr.TextLogLevel.INFO if plan.ok else rr.TextLogLevel.ERROR,
    ), static=True)


def write_plan_recording(path: str | os.PathLike, world: World, plan: Plan) -> None:
    with recording(path) as rec:
        log_world(rec, world)
        log_plan(rec, world, plan)


def write_flight_recording(path: str | os.PathLike, world: World, plan: Plan, missions,
                           uploads, flight=None, report=None) -> None:
    """`gcs plan-and-upload`'s recording: the plan, the missions and uploads, the flight."""
    with recording(path, series=("checks", "flight")) as rec:
        log_world(rec, world)
        log_plan(rec, world, plan)
        log_missions(rec, world, missions, uploads)
        if flight is not None and report is not None:
            log_flight(rec, world, flight, report)


def record_convergence(path: str | os.PathLike, curves: dict[str, dict[str, np.ndarray]]) -> None:
    """`gcs compare`'s convergence curves: `convergence/<map>/<algorithm>` (mean best cost
    per iteration over seeds) on the `iteration` timeline, one plot per map."""
    import rerun as rr

    with recording(path, series=tuple(f"convergence/{m}" for m in curves)) as rec:
        for m, by_alg in curves.items():
            for alg, curve in by_alg.items():
                curve = np.asarray(curve, float)
                rec.log(f"convergence/{m}/{alg}", rr.SeriesLines(names=alg.upper()), static=True)
                rec.send_columns(
                    f"convergence/{m}/{alg}",
                    indexes=[rr.TimeColumn("iteration", sequence=np.arange(1, len(curve) + 1))],
                    columns=rr.Scalars.columns(scalars=curve),
                )


# --- ground station: missions as uploaded and the flight (gcs plan-and-upload) ------------
# `world/uavN/mission` (+ `mission_points`), `world/uavN/flown` (the position on `sim_time`)
# and `flown_path`, `flight/clearance/uavN`, `flight/separation` (+ `separation_required`),
# `flight/violations/*` markers where a check fails, `events/uavN` text on `sim_time`.
# sim_time is seconds from the synchronised start (negative: before it).


def log_missions(rec, world: World, missions, uploads=()) -> None:
    """Each vehicle's mission polyline as it will be flown (after the 1e-7 deg rounding) and
    one event per vehicle's upload (`uploads`: gcs.cmd_plan_and_upload.VehicleUpload)."""
    import rerun as rr

    for m in missions.missions:
        base = f"world/uav{m.id}"
        rec.log(f"{base}/mission", rr.LineStrips3D([m.points], radii=0.015,
                                                   colors=[[80, 160, 255]]), static=True)
        rec.log(f"{base}/mission_points", rr.Points3D(m.points, radii=0.04,
                                                      colors=[[80, 160, 255]]), static=True)
    for u in uploads:
        text = (f"vehicle {u.id}: uploaded and verified {u.items} items" if u.ok
                else f"upload failed: {u.error}")
        rec.log(f"events/upload/uav{u.id}", rr.TextLog(
            text, level=rr.TextLogLevel.INFO if u.ok else rr.TextLogLevel.ERROR), static=True)


def _series(rec, path: str, t: np.ndarray, values: np.ndarray) -> None:
    import rerun as rr

    if len(t):
        rec.send_columns(path, indexes=[rr.TimeColumn("sim_time", duration=t)],
                         columns=rr.Scalars.columns(scalars=values))


def _markers(rec, path: str, t: np.ndarray, values: np.ndarray) -> None:
    import rerun as rr

    rec.log(path, rr.SeriesPoints(markers="cross", colors=[[255, 0, 0]], marker_sizes=6),
            static=True)
    _series(rec, path, t, values)


def log_flight(rec, world: World, flight, report) -> None:
    """Flown tracks on `sim_time`, the checks as time series with markers at violations, and
    the flight's events (armed, mode, items reached, goal, STATUSTEXT) as text log."""
    import rerun as rr

    bad_points = []
    for vid, (t, xyz) in report.tracks.items():
        if not len(t):
            continue
        base = f"world/uav{vid}"
        rec.send_columns(f"{base}/flown", indexes=[rr.TimeColumn("sim_time", duration=t)],
                         columns=rr.Points3D.columns(positions=xyz))
        rec.log(f"{base}/flown_path", rr.LineStrips3D([xyz], radii=0.01,
                                                      colors=[[255, 200, 0]]), static=True)
        tc, c = report.clearance_series[vid]
        _series(rec, f"flight/clearance/uav{vid}", tc, c)
        bad = c < report.radius
        if bad.any():
            _markers(rec, f"flight/violations/clearance_uav{vid}", tc[bad], c[bad])
            bad_points.extend(xyz[bad])
    if report.separation_series is not None:
        ts, d = report.separation_series
        d = np.minimum(d, 1e3)
        _series(rec, "flight/separation", ts, d)
        rec.log("flight/separation_required", rr.SeriesLines(names="required"), static=True)
        _series(rec, "flight/separation_required", ts[[0, -1]],
                np.full(2, report.required_separation))
        bad = d < report.required_separation - 1e-9
        if bad.any():
            _markers(rec, "flight/violations/separation", ts[bad], d[bad])
    rec.log("world/flight_violations", rr.Points3D(np.array(bad_points).reshape(-1, 3),
                                                   radii=0.15, colors=[[255, 0, 0]]), static=True)
    for v in flight.vehicles:
        if not v.events:
            continue
        t = np.array([e[0] for e in v.events]) - report.t0
        texts = [e[1] for e in v.events]
        levels = ["ERROR" if ("crash" in x.lower() or "collision" in x.lower()) else "INFO"
                  for x in texts]
        rec.send_columns(f"events/uav{v.id}", indexes=[rr.TimeColumn("sim_time", duration=t)],
                         columns=rr.TextLog.columns(text=texts, level=levels))
    status = "all vehicles reached their goals, checks passed" if report.ok else "CHECKS FAILED"
    s = report.separation
    rec.log("events/flight", rr.TextLog(
        f"flight: {status}; min separation flown {s.distance:.3f} (required"
        f" {report.required_separation:g})",
        level=rr.TextLogLevel.INFO if report.ok else rr.TextLogLevel.ERROR), static=True)
