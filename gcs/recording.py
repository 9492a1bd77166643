"""Rerun recordings: the one module that imports rerun (imported lazily: it is large).

One clock: the `flight_time` timeline is seconds from the synchronised start, for the plan (each
vehicle's planned position, the plan's checks) and for the flight alike, from 0 to the last
arrival plus a little; convergence is on the `iteration` timeline. One colour per vehicle
everywhere (`vehicle_color`); planned and flown differ by style: planned is a pale dotted
trajectory and a pale ghost marker, flown a solid full-colour line and a full-colour marker.

Entity layout (N = vehicle id):
- `world/bounds` (hidden), `world/obstacles/*`, `world/labels` (start/goal names, one label
  per place), `world/uavN/{start,goal}`;
- `world/uavN/trajectory` (planned: pale dots), `world/uavN/planned` (ghost marker),
  hidden until clicked: `world/uavN/{route,route_points,mission,mission_points}`;
- `world/uavN/flown` (marker on the clock), `world/uavN/flown_path`;
- `world/violations` (plan), `world/flight_violations` (flight): markers where a check fails;
- `checks/clearance/uavN`, `checks/separation` (planned), `flight/clearance/uavN`,
  `flight/separation`, `flight/deviation/uavN` (flown against planned at the same instant),
  with the limits `checks/radius` and `checks/separation_required`; `flight/violations/*`;
- `convergence/uavN` (best cost per iteration; the last point is the cost after the final
  polish, as printed), drawn for the default view in `convergence_plot/*`;
- `summary` (markdown verdict), `events/*` and `violations` (text logs);
- what changed in flight (issue 16): `world/scenario/NAME/{shape,label}` (a scenario
  obstacle from its time, moving under a Transform3D, cleared at `until`),
  `world/scenario/uavN_{lost,slow}`, `events/scenario`; per re-plan K and re-planned vehicle
  `world/uavN/replanK/{old,new,hold}` (old track dashed, new dotted, the hold) and
  `events/replans`; `world/fence_breaches/uavN_K` and `violations/fence`.

Live: `Live` streams the same entities to a viewer (gRPC) while the command runs.
"""

from __future__ import annotations

import contextlib
import errno
import gc
import os
import signal
import uuid
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from geometry import ObstacleSet
from missions import Ball, Box, Convex, World
from planner.checks import positions_at, separation_series
from planner.plan import Plan

MAX_SERIES = 600  # samples per time series: plenty for a plot, small files
TIME = "flight_time"  # [s] from the synchronised start (planned or flown)
GHOST_STEP = 0.1  # [s] between planned-position samples
END_PAD = 0.05  # share of the last arrival added to the end of the timeline (at least 1 s)
PALETTE = [(70, 150, 255), (255, 150, 40), (70, 200, 90), (190, 120, 255), (40, 210, 220),
           (255, 120, 200), (210, 210, 60), (170, 120, 90), (150, 150, 150), (120, 230, 170)]
BAD = (255, 40, 40)  # violations
LIMIT = (230, 230, 230)  # limit lines
OBSTACLE = (200, 90, 60)
SCENARIO = (250, 200, 40)  # a scenario's obstacles and slowed vehicles (amber)
SCENARIO_TEXT = (170, 110, 0)  # their labels (amber text on the label's pale ground is faint)
DEFAULT_LIVE_URL = "rerun+http://127.0.0.1:9876/proxy"
LIVE_BATCH = 0.1  # [s wall] between live position messages


def vehicle_color(vid: int) -> tuple[int, int, int]:
    """The colour of vehicle `vid` in every view."""
    return PALETTE[(vid - 1) % len(PALETTE)]


def pale(c, k: float = 0.55) -> tuple[int, int, int]:
    """`c` mixed with white: the planned (not flown) style."""
    return tuple(int(round(x + (255 - x) * k)) for x in c)


def _lift(world: World, xyz: np.ndarray) -> np.ndarray:
    """2D map points -> 3D at the flight altitude (what the simulator flies)."""
    xyz = np.asarray(xyz, float)
    if xyz.shape[-1] == 3:
        return xyz
    return np.concatenate([xyz, np.full((*xyz.shape[:-1], 1), world.altitude)], axis=-1)


def _size(world: World) -> float:
    """The world's largest extent [map units]: what marker sizes are a share of."""
    w3 = world.embedded()
    return max(float(np.max(w3.hi - w3.lo)), 1.0)


def _dots(xyz: np.ndarray, spacing: float) -> np.ndarray:
    """Points `spacing` apart along a polyline (the planned trajectory's dotted style)."""
    if len(xyz) < 2:
        return xyz
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(xyz, axis=0), axis=1))]
    at = np.linspace(0.0, s[-1], max(2, int(s[-1] / spacing) + 1))
    return np.stack([np.interp(at, s, xyz[:, k]) for k in range(xyz.shape[1])], axis=-1)


def _decimate(t: np.ndarray, *arrays: np.ndarray, n: int = MAX_SERIES):
    if len(t) <= n:
        return (t, *arrays)
    idx = np.unique(np.linspace(0, len(t) - 1, n).astype(int))
    return (t[idx], *[a[idx] for a in arrays])


def _fmt(x: float, digits: int = 3) -> str:
    return f"{x:.{digits}f}" if np.isfinite(x) else "-"


# --- the time axis, the framing and the blueprint ------------------------------------------

def plan_end(plan: Plan) -> float:
    """[s] the last planned arrival."""
    return max((float(v.t[-1]) for v in plan.vehicles if len(v.t)), default=1.0)


def time_end(plan: Plan, report=None) -> float:
    """[s] where the timeline ends: the last arrival (planned, or flown) or the flown
    separation's violation if later, plus a little."""
    end = plan_end(plan)
    if report is not None:
        end = max([end] + [v.flight_time for v in report.vehicles if v.flight_time is not None]
                  + ([report.separation.t] if not report.separated else []))
    return end + max(1.0, END_PAD * end)


@dataclass(frozen=True, kw_only=True)
class Framing:
    """Where the 3D view looks: at the routes, from the south-west above (top-down for 2D
    maps)."""

    target: np.ndarray
    eye: np.ndarray
    up: np.ndarray


def framing(world: World, plan: Plan) -> Framing:
    pts = [_lift(world, v.xyz) for v in plan.vehicles if len(v.xyz)]
    pts = np.vstack(pts) if pts else np.vstack([world.embedded().lo, world.embedded().hi])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre = (lo + hi) / 2
    size = max(float(np.max(hi - lo)), 1.0)
    if world.dim == 2:  # straight down, north up
        return Framing(target=centre, eye=centre + np.array([0.0, -0.02 * size, 1.25 * size]),
                       up=np.array([0.0, 1.0, 0.0]))
    return Framing(target=centre, eye=centre + size * np.array([-0.35, -0.75, 0.55]),
                   up=np.array([0.0, 0.0, 1.0]))


def _hidden(plan: Plan) -> dict:
    import rerun.blueprint as rrb

    hide = rrb.EntityBehavior(visible=False)
    out = {"world/bounds": hide}
    for v in plan.vehicles:
        for leaf in ("route", "route_points", "mission", "mission_points"):
            out[f"world/uav{v.id}/{leaf}"] = hide
    return out


def blueprint(world: World | None = None, plan: Plan | None = None, *, flight: bool = False,
              series: tuple[str, ...] = (), changes: bool = False, end: float | None = None):
    """The default layout: 3D view and verdict on the left; clearance, separation (and for a
    flight the deviation) beside them, each with its limit; convergence, events and
    violations as tabs (with `changes`, a flight with a scenario or re-plans: first a "what
    changed" tab, open; the viewer opens at the end, the plots showing 0 to `end` [s] if
    given). Without a plan: one time series view per name in `series`."""
    import rerun as rr
    import rerun.blueprint as rrb
    from rerun.blueprint.encodings import TextLogColumn, TimelineColumn

    if plan is None:
        return rrb.Blueprint(
            rrb.Vertical(*[rrb.TimeSeriesView(origin=f"/{s}", name=s) for s in series]),
            collapse_panels=True)
    f = framing(world, plan)
    view3d = rrb.Spatial3DView(
        origin="/world", name=(
            "3D: planned (pale dots, ghost), flown (line, marker); abandoned plan dashed,"
            " scenario obstacles amber" if changes else
            "3D: planned (pale dots, ghost) and flown (line, marker)" if flight else
            "3D: planned (pale dots, ghost marker on the clock)"),
        overrides=_hidden(plan),
        eye_controls=rrb.EyeControls3D(position=f.eye, look_target=f.target, eye_up=f.up),
        line_grid=rrb.LineGrid3D(visible=False))
    # opened at the end (following), a plot would show the last minute only
    axis_x = rrb.TimeAxis(view_range=rr.TimeRange(
        start=rr.TimeRangeBoundary.absolute(seconds=0.0),
        end=rr.TimeRangeBoundary.absolute(seconds=end))) if changes and end else None
    plots = [
        rrb.TimeSeriesView(
            origin="/", name="clearance to obstacles vs vehicle radius", axis_x=axis_x,
            contents=["/checks/clearance/**", "/flight/clearance/**", "/checks/radius",
                      "/flight/violations/clearance_*"],
            axis_y=rrb.ScalarAxis(range=(0.0, max(6 * plan.radius, 0.5)), zoom_lock=False),
            plot_legend=rrb.PlotLegend(corner="RightTop"))]
    if len(plan.vehicles) > 1:
        plots.append(rrb.TimeSeriesView(
            origin="/", name="separation (closest pair) vs required", axis_x=axis_x,
            contents=["/checks/separation", "/flight/separation",
                      "/checks/separation_required", "/flight/violations/separation"],
            axis_y=rrb.ScalarAxis(range=(0.0, 3 * plan.separation), zoom_lock=False),
            plot_legend=rrb.PlotLegend(corner="RightTop")))
    if flight:
        plots.append(rrb.TimeSeriesView(
            origin="/flight/deviation", name="deviation: flown from planned at the same time",
            axis_x=axis_x,
            plot_legend=rrb.PlotLegend(corner="LeftTop")))
    changed = [rrb.TextLogView(
        origin="/", name="what changed: events, re-plans, breaches",
        contents=["/events/scenario", "/events/replans", "/violations/fence"],
        columns=rrb.archetypes.TextLogColumns(  # the time and the text, wide
            timeline_columns=[TimelineColumn(TIME)],
            text_log_columns=[TextLogColumn("EntityPath", visible=False),
                              TextLogColumn("LogLevel", visible=False),
                              TextLogColumn("Body")]))] if changes else []
    tabs = rrb.Tabs(
        *changed,
        rrb.Spatial2DView(origin="/convergence_plot", name="convergence"),
        rrb.TextLogView(origin="/violations", name="violations"),
        rrb.TextLogView(origin="/events", name="events"),
        active_tab=0)
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(view3d, rrb.TextDocumentView(origin="/summary", name="verdict"),
                         row_shares=[3, 2]),
            rrb.Vertical(*plots, tabs),
            column_shares=[3, 2]),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        # a flight where things changed opens at its end: every change drawn
        rrb.TimePanel(state="collapsed", timeline=TIME,
                      play_state="following" if changes else "paused"),
    )


def preload() -> None:
    """Import rerun now (~0.4 s), so that writing the recording after Ctrl-C or SIGTERM is
    not slowed by it. With no garbage collection meanwhile: its imports build objects that
    live to the end (the collections during them cost ~35 ms of CPU); the collector is
    left as it was."""
    was = gc.isenabled()
    gc.disable()
    try:
        import rerun  # noqa: F401
        import rerun.blueprint  # noqa: F401
    finally:
        if was:
            gc.enable()


@contextlib.contextmanager
def recording(path: str | os.PathLike, series: tuple[str, ...] = ("convergence", "checks"),
              default_blueprint=None) -> Iterator:
    """A RecordingStream saved to a temporary file beside `path`, closed and renamed into
    place on exit, also on errors and Ctrl-C (so a recording is never left without footer)."""
    import rerun as rr

    path = Path(path)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.tmp")
    rec = rr.RecordingStream("salpgcs", recording_id=str(uuid.uuid4()))
    bp = default_blueprint if default_blueprint is not None else blueprint(series=series)
    try:
        rec.save(str(tmp), default_blueprint=bp)
    except RuntimeError as e:  # rerun's own error for a file it cannot create
        raise OSError(errno.EIO, f"cannot create the recording ({e})".split(", path:")[0],
                      str(path)) from None
    try:
        yield rec
    finally:
        rec.flush()
        rec.disconnect()
        os.replace(tmp, path)


# --- the world and the plan -----------------------------------------------------------------

def _shown_world(world: World) -> World:
    """The embedded world as drawn: a 2D map's prisms end just below the flight altitude
    (seen from above the route lies on top of them)."""
    w3 = world.embedded()
    if world.dim == 3:
        return w3
    top = 0.9 * world.altitude

    def low(o):
        if isinstance(o, Box):
            return Box(lo=o.lo, hi=[*o.hi[:2], top], name=o.name)
        if isinstance(o, Convex):
            v = np.array(o.vertices, float)
            v[:, 2] = np.minimum(v[:, 2], top)
            return Convex(vertices=v, name=o.name)
        return o

    return replace(w3, obstacles=tuple(low(o) for o in w3.obstacles))


def _place_labels(world: World) -> tuple[np.ndarray, list[str], list]:
    """One label per place (a start and a goal that coincide share "S1 G5"), anchored above
    it; places close together get their labels stacked, so that none covers another."""
    places: dict[tuple, list[str]] = {}
    colors: dict[tuple, tuple] = {}
    w3 = world.embedded()
    for v in w3.vehicles:
        for kind, p in (("S", v.start), ("G", v.goal)):
            key = tuple(np.round(np.asarray(p, float), 3))
            places.setdefault(key, []).append(f"{kind}{v.id}")
            colors.setdefault(key, vehicle_color(v.id))
    keys = sorted(places, key=lambda k: (k[0], k[1], k[2]))
    size = _size(world)
    near, step = 0.08 * size, 0.045 * size
    anchors = []
    for k in keys:
        p = np.array(k, float)
        level = sum(1 for q in anchors if np.linalg.norm(q[:2] - p[:2]) < near)
        up = np.array([0.0, 1.0, 0.0] if world.dim == 2 else [0.0, 0.0, 1.0])  # on screen
        anchors.append(p + up * ((0.035 if world.dim == 2 else 0.02) * size + level * step))
    return (np.array(anchors, float).reshape(-1, 3), [" ".join(places[k]) for k in keys],
            [colors[k] for k in keys])


def _solid(o, color):
    """A 3D shape (geometry's Box / Ball / Convex) as a solid of one colour."""
    import rerun as rr

    solid = rr.components.FillMode.Solid
    if isinstance(o, Box):
        return rr.Boxes3D(mins=[o.lo], sizes=[o.hi - o.lo], colors=[color], fill_mode=solid)
    if isinstance(o, Ball):
        return rr.Ellipsoids3D(centers=[o.center], half_sizes=[[o.radius] * 3], colors=[color],
                               fill_mode=solid)
    return rr.Mesh3D(vertex_positions=o.vertices, triangle_indices=o.faces,
                     vertex_colors=[color] * len(o.vertices))


def log_world(rec, world: World) -> None:
    """Bounds, obstacles, starts and goals (static)."""
    import rerun as rr

    shown = _shown_world(world)
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log("world/bounds", rr.Boxes3D(mins=[shown.lo], sizes=[shown.hi - shown.lo],
                                       colors=[[120, 120, 120]]), static=True)
    boxes = [o for o in shown.obstacles if isinstance(o, Box)]
    if boxes:
        rec.log("world/obstacles/boxes", rr.Boxes3D(
            mins=[b.lo for b in boxes], sizes=[b.hi - b.lo for b in boxes],
            colors=[OBSTACLE] * len(boxes), fill_mode=rr.components.FillMode.Solid),
            static=True)
    for i, o in enumerate(shown.obstacles):
        if not isinstance(o, Box):
            rec.log(f"world/obstacles/{o.kind}{i + 1}", _solid(o, OBSTACLE), static=True)
    size = _size(world)
    for v in shown.vehicles:
        c = vehicle_color(v.id)
        rec.log(f"world/uav{v.id}/start", rr.Points3D([v.start], radii=0.004 * size,
                                                       colors=[c]), static=True)
        rec.log(f"world/uav{v.id}/goal", rr.Boxes3D(centers=[v.goal],
                                                     half_sizes=[[0.005 * size] * 3],
                                                     colors=[c],
                                                     fill_mode=rr.components.FillMode.Solid),
                static=True)
    pts, labels, colors = _place_labels(world)
    rec.log("world/labels", rr.Points3D(pts, radii=0.001, labels=labels, colors=colors,
                                        show_labels=True), static=True)


def _scalars(rec, path: str, t: np.ndarray, values: np.ndarray, *, name: str, color,
             width: float, timeline: str = TIME, sequence: bool = False) -> None:
    """A time series with its legend name, colour and width in the same rows (one chunk:
    readers find the values in every batch of the entity)."""
    import rerun as rr

    n = len(t)
    if not n:
        return
    index = (rr.TimeColumn(timeline, sequence=t) if sequence
             else rr.TimeColumn(timeline, duration=t))
    rec.send_columns(path, indexes=[index], columns=[
        *rr.Scalars.columns(scalars=values),
        *rr.SeriesLines.columns(names=[name] * n, colors=[color] * n, widths=[width] * n)])


def _limit(rec, path: str, name: str, value: float, end: float) -> None:
    """A limit as a horizontal line over the whole clock (sampled densely: the viewer does
    not draw a line between two samples far apart)."""
    t = np.linspace(0.0, end, 200)
    _scalars(rec, path, t, np.full(len(t), value), name=name, color=LIMIT, width=1.5)


def _positions(rec, path: str, t: np.ndarray, xyz: np.ndarray, *, radius: float,
               color) -> None:
    """A moving marker on the clock."""
    import rerun as rr

    n = len(t)
    rec.send_columns(path, indexes=[rr.TimeColumn(TIME, duration=t)],
                     columns=rr.Points3D.columns(positions=xyz, radii=[radius] * n,
                                                 colors=[color] * n))


def convergence_curve(v) -> np.ndarray:
    """The best cost per iteration; the last point is the final cost (after the polish that
    follows the last iteration), the cost the table prints."""
    curve = np.asarray(v.convergence, float).copy()
    if len(curve) and np.isfinite(v.cost.total):
        curve[-1] = min(curve[-1], float(v.cost.total))
    return curve


def _log_convergence_plot(rec, plan: Plan) -> None:
    """Each vehicle's convergence as a curve in a 2D view that needs no timeline: x the
    iteration, y the share of its improvement still to come (the first iteration at the top,
    the final cost at the bottom), with the absolute costs in the legend beside it."""
    import rerun as rr

    w, h, gap = 100.0, 50.0, 10.0
    curves = [(v, convergence_curve(v)) for v in plan.vehicles if len(v.convergence) > 1]
    if not curves:
        return
    n = len(curves[0][1])
    grey = (120, 120, 120)
    rec.log("convergence_plot/axes", rr.LineStrips2D([[[0, 0], [0, h], [w, h]]], colors=[grey],
                                                     radii=0.3), static=True)
    rec.log("convergence_plot/ticks", rr.Points2D(
        [[0, h + 6], [w, h + 6], [-12, 0], [-12, h]], radii=0.01, colors=[grey] * 4,
        labels=["iteration 1", f"{n} + polish", "first", "final"], show_labels=True),
        static=True)
    for i, (v, c) in enumerate(curves):
        span = c[0] - c[-1]
        y = h * (1 - (c - c[-1]) / span) if span > 0 else np.full(len(c), h)
        col = vehicle_color(v.id)
        rec.log(f"convergence_plot/uav{v.id}", rr.LineStrips2D(
            [np.c_[np.linspace(0, w, len(c)), y]], colors=[col], radii=0.6), static=True)
        rec.log(f"convergence_plot/legend/uav{v.id}", rr.Points2D(
            [[w + 35, i * gap]], radii=0.01, colors=[col], show_labels=True,
            labels=[f"uav{v.id} {c[0]:.3f} -> {c[-1]:.3f}"]), static=True)
    rec.log("convergence_plot/margin", rr.Points2D([[w + 75, 0]], radii=0.01,
                                                   colors=[(0, 0, 0, 0)]), static=True)


def log_plan(rec, world: World, plan: Plan, end: float | None = None, replans=()) -> None:
    """Routes, quintic trajectories and the planned position on the clock, convergence
    curves and the plan's checks. After re-plans in flight (gcs.replanning.Replan) the ghost
    marker follows the plan as flown, and the re-planned vehicles' trajectories are
    log_replans' (they change on the clock)."""
    import rerun as rr

    end = time_end(plan) if end is None else end
    flown = {}
    if replans:
        from gcs.replanning import flown_plan  # (imports pymavlink: not for `gcs plan`)

        flown = {v.id: v for v in flown_plan(plan, replans).vehicles}
    obstacles = ObstacleSet(world.obstacles)
    bad_points, bad_rows = [], []
    size = _size(world)
    for v in plan.vehicles:
        base = f"world/uav{v.id}"
        col = vehicle_color(v.id)
        rec.log(f"{base}/route", rr.LineStrips3D([_lift(world, v.waypoints)], radii=0.02,
                                                 colors=[col]), static=True)
        rec.log(f"{base}/route_points", rr.Points3D(_lift(world, v.waypoints), radii=0.05,
                                                    colors=[col]), static=True)
        # on the clock from 0, not static: a re-plan cuts it (log_replans)
        _one_row(rec, f"{base}/trajectory", 0.0, _planned_dots(_lift(world, v.xyz), col, size))
        _ghost(rec, world, flown.get(v.id, v), end, size)
        curve = convergence_curve(v)
        _scalars(rec, f"convergence/uav{v.id}", np.arange(1, len(curve) + 1), curve,
                 name=f"uav{v.id}", color=col, width=2.0, timeline="iteration",
                 sequence=True)
        t, xyz = _decimate(v.t, v.xyz)
        clearance = obstacles.point_clearances(xyz)
        _scalars(rec, f"checks/clearance/uav{v.id}", t, clearance, name=f"uav{v.id} planned",
                 color=pale(col), width=1.5)
        low = clearance < world.radius
        bad_points.extend(_lift(world, xyz[low]))
        if low.any():
            k = int(np.argmin(clearance))
            bad_rows.append((float(t[k]), v.id, "planned clearance", float(clearance[k]),
                             world.radius, _lift(world, xyz[k])))
    _limit(rec, "checks/radius", f"vehicle radius {plan.radius:g}", plan.radius, end)
    if len(plan.vehicles) > 1:
        grid_t, sep = separation_series([v.track for v in plan.vehicles], dt=0.1)
        grid_t, sep = _decimate(grid_t, sep)
        _scalars(rec, "checks/separation", grid_t, np.minimum(sep, 1e3), name="planned",
                 color=(150, 150, 150), width=1.5)
        _limit(rec, "checks/separation_required", f"required {plan.separation:g}",
               plan.separation, end)
        if not plan.separated:
            t_at, i, j = plan.min_separation_at
            for vid in (i, j):
                vp = next(v for v in plan.vehicles if v.id == vid)
                p = _lift(world, vp.xyz[np.argmin(np.abs(vp.t - t_at))])
                bad_points.append(p)
            bad_rows.append((float(t_at), i, f"planned separation to uav{j}",
                             float(plan.min_separation), plan.separation, p))
    rec.log("world/violations", rr.Points3D(np.array(bad_points).reshape(-1, 3),
                                            radii=0.02 * size, colors=[BAD]), static=True)
    _violation_rows(rec, bad_rows, "violations/plan")
    _log_convergence_plot(rec, plan)
    status = "all checks passed" if plan.ok else "CHECKS FAILED"
    rec.log("events/plan", rr.TextLog(
        f"plan {plan.map} ({plan.algorithm}, seed {plan.seed}): {status}; min separation "
        f"{plan.min_separation:.3f} (required {plan.separation:g})",
        level=rr.TextLogLevel.INFO if plan.ok else rr.TextLogLevel.ERROR), static=True)


def _ghost(rec, world: World, vp, end: float, size: float) -> None:
    """The planned position on the clock from 0 to `end` (a pale marker)."""
    t = np.arange(0.0, end + 1e-9, GHOST_STEP)
    _positions(rec, f"world/uav{vp.id}/planned", t, positions_at(t, vp.t, _lift(world, vp.xyz)),
               radius=0.009 * size, color=pale(vehicle_color(vp.id), 0.45))


def _planned_dots(xyz3: np.ndarray, col, size: float):
    """A planned trajectory's style: pale dots."""
    import rerun as rr

    return rr.Points3D(_dots(xyz3, 0.012 * size), radii=0.0035 * size, colors=[pale(col)])


def _violation_rows(rec, rows, path: str) -> None:
    """Violations as rows of a `violations` log, at their time: what, value, limit, where."""
    import rerun as rr

    if not rows:
        return
    texts = [f"t={t:.2f} s uav{vid} {what} {value:.3f} < {limit:g} at"
             f" ({', '.join(f'{c:.2f}' for c in where)})"
             for t, vid, what, value, limit, where in rows]
    rec.send_columns(path, indexes=[rr.TimeColumn(TIME, duration=[max(0.0, r[0]) for r in rows])],
                     columns=rr.TextLog.columns(text=texts, level=["ERROR"] * len(rows)))


def write_plan_recording(path: str | os.PathLike, world: World, plan: Plan) -> None:
    with recording(path, default_blueprint=blueprint(world, plan)) as rec:
        log_world(rec, world)
        log_plan(rec, world, plan)
        log_summary(rec, summary_markdown(world, plan))


# --- ground station: missions as uploaded and the flight (gcs plan-and-upload) ------------

def log_missions(rec, world: World, missions, uploads=()) -> None:
    """Each vehicle's mission polyline as it will be flown (after the 1e-7 deg rounding) and
    one event per vehicle's upload (`uploads`: gcs.cmd_plan_and_upload.VehicleUpload)."""
    import rerun as rr

    for m in missions.missions:
        base = f"world/uav{m.id}"
        col = vehicle_color(m.id)
        rec.log(f"{base}/mission", rr.LineStrips3D([m.points], radii=0.015, colors=[col]),
                static=True)
        rec.log(f"{base}/mission_points", rr.Points3D(m.points, radii=0.04, colors=[col]),
                static=True)
    for u in uploads:
        text = (f"vehicle {u.id}: uploaded and verified {u.items} items" if u.ok
                else f"upload failed: {u.error}")
        rec.log(f"events/upload/uav{u.id}", rr.TextLog(
            text, level=rr.TextLogLevel.INFO if u.ok else rr.TextLogLevel.ERROR), static=True)


def _markers(rec, path: str, t: np.ndarray, values: np.ndarray, name: str) -> None:
    """Crosses on a plot where a check fails."""
    import rerun as rr

    n = len(t)
    rec.send_columns(path, indexes=[rr.TimeColumn(TIME, duration=t)], columns=[
        *rr.Scalars.columns(scalars=values),
        *rr.SeriesPoints.columns(markers=["cross"] * n, colors=[BAD] * n,
                                 marker_sizes=[6.0] * n, names=[name] * n)])


def log_flight(rec, world: World, flight, report, plan: Plan | None = None,
               end: float | None = None, markers: bool = True) -> None:
    """Flown tracks on the clock (0 to `end`), the checks as time series with markers at
    violations, the deviation from the plan at the same instant, and the flight's events
    (armed, mode, items reached, goal, STATUSTEXT) as text log."""
    import rerun as rr

    end = np.inf if end is None else end
    planned = {v.id: v for v in plan.vehicles} if plan is not None else {}
    size = _size(world)
    bad_points, bad_rows = [], []
    for vid, (t, xyz) in report.tracks.items():
        keep = (t >= 0) & (t <= end)
        if not keep.any():
            continue
        before = np.flatnonzero(t < 0)  # on the pad at the start: shown from 0
        if len(before):
            keep[before[-1]] = True
        tk, xk = np.maximum(t[keep], 0.0), xyz[keep]
        base = f"world/uav{vid}"
        col = vehicle_color(vid)
        if markers:  # (a live view has them already)
            _positions(rec, f"{base}/flown", tk, xk, radius=0.007 * size, color=col)
        rec.log(f"{base}/flown_path", rr.LineStrips3D([xk], radii=0.0022 * size,
                                                      colors=[col]), static=True)
        tc, c = report.clearance_series[vid]
        ck = (tc >= 0) & (tc <= end)
        _scalars(rec, f"flight/clearance/uav{vid}", tc[ck], c[ck], name=f"uav{vid} flown",
                 color=col, width=2.5)
        bad = ck & (c < report.radius)
        if bad.any():
            _markers(rec, f"flight/violations/clearance_uav{vid}", tc[bad], c[bad],
                     f"uav{vid} too close")
            bad_points.extend(xyz[bad])
            k = int(np.argmin(c))
            bad_rows.append((float(tc[k]), vid, "flown clearance", float(c[k]), report.radius,
                             xyz[k]))
        vp = planned.get(vid)
        if vp is not None:
            dev = np.linalg.norm(xk - positions_at(tk, vp.t, _lift(world, vp.xyz)), axis=1)
            _scalars(rec, f"flight/deviation/uav{vid}", *_decimate(tk, dev), name=f"uav{vid}",
                     color=col, width=2.0)
    if report.separation_series is not None:
        ts, d = report.separation_series
        d = np.minimum(d, 1e3)
        sk = (ts >= 0) & (ts <= end)
        _scalars(rec, "flight/separation", ts[sk], d[sk], name="flown", color=(255, 230, 120),
                 width=2.5)
        bad = sk & (d < report.required_separation - 1e-9)
        if bad.any():
            _markers(rec, "flight/violations/separation", ts[bad], d[bad], "too close")
            s = report.separation
            where = report.tracks[s.i][1][np.argmin(np.abs(report.tracks[s.i][0] - s.t))]
            bad_points.append(where)
            bad_rows.append((s.t, s.i, f"flown separation to uav{s.j}", s.distance,
                             report.required_separation, where))
    rec.log("world/flight_violations", rr.Points3D(np.array(bad_points).reshape(-1, 3),
                                                   radii=0.02 * size, colors=[BAD]),
            static=True)
    _violation_rows(rec, bad_rows, "violations/flight")
    for v in flight.vehicles:
        if not v.events:
            continue
        t = np.array([e[0] for e in v.events]) - report.t0
        texts = [e[1] if t_ >= 0 else f"{e[1]} (at {t_:.1f} s)" for e, t_ in zip(v.events, t)]
        levels = ["ERROR" if ("crash" in x.lower() or "collision" in x.lower()) else "INFO"
                  for x in texts]
        rec.send_columns(f"events/uav{v.id}",
                         indexes=[rr.TimeColumn(TIME, duration=np.clip(t, 0.0, end))],
                         columns=rr.TextLog.columns(text=texts, level=levels))
    status = "all vehicles reached their goals, checks passed" if report.ok else "CHECKS FAILED"
    s = report.separation
    rec.log("events/flight", rr.TextLog(
        f"flight: {status}; min separation flown {s.distance:.3f} (required"
        f" {report.required_separation:g})",
        level=rr.TextLogLevel.INFO if report.ok else rr.TextLogLevel.ERROR), static=True)


# --- what changed in flight: scenario events, re-plans, fence breaches (issue 16) ---------

def _one_row(rec, path: str, t: float, archetype) -> None:
    """`archetype` at flight time t [s] (send_columns, one row: `log` would add the log_time
    and log_tick timelines, and the viewer opens on the alphabetically first)."""
    import rerun as rr

    cols = [b.partition([len(b.as_arrow_array())]) for b in archetype.as_component_batches()]
    rec.send_columns(path, indexes=[rr.TimeColumn(TIME, duration=[max(0.0, float(t))])],
                     columns=cols)


def _text_rows(rec, path: str, rows: list[tuple[float, str, str]]) -> None:
    """(t, text, level) rows of a text log, at their times."""
    import rerun as rr

    if rows:
        rows = sorted(rows, key=lambda r: r[0])
        rec.send_columns(path, indexes=[rr.TimeColumn(TIME, duration=[max(0.0, r[0])
                                                                     for r in rows])],
                         columns=rr.TextLog.columns(text=[r[1] for r in rows],
                                                    level=[r[2] for r in rows]))


def _where(report, vid: int, t: float) -> np.ndarray | None:
    """Vehicle vid's flown position at t [s] (None: no track)."""
    track = report.tracks.get(vid) if report is not None else None
    if track is None or not len(track[0]):
        return None
    return positions_at(np.array([t]), *track)[0]


def _xyz(p) -> str:
    return "(" + ", ".join(f"{c:.2f}" for c in p) + ")"


def scenario_lines(scenario) -> list[tuple[float, str]]:
    """The scenario's events as (t, one line), in time order (the verdict's table and the
    recording's `events/scenario`)."""
    rows = []
    for e in scenario.events:
        if e.kind == "obstacle":
            lo, hi = e.shape.aabb
            how = (f", moving at {_xyz(e.velocity)} per s" if e.moving else "")
            rows.append((e.at, f"obstacle {e.name} appears: {e.shape.kind} {_xyz(lo)}-"
                               f"{_xyz(hi)}{how}"))
            if e.until is not None:
                rows.append((e.until, f"obstacle {e.name} disappears"))
        elif e.kind == "lost":
            how = "stops answering" if e.how == "silent" else "lands, still talking"
            rows.append((e.at, f"vehicle {e.vehicle} lost ({how})"))
        else:
            rows.append((e.at, f"vehicle {e.vehicle} slowed to {e.factor:g} x its speed"))
    return sorted(rows, key=lambda r: r[0])


def log_scenario(rec, world: World, scenario, end: float) -> None:
    """The scenario's events on the clock: each obstacle (amber, labelled) from its `at`,
    where it is at every instant up to `end` if it moves, gone at `until`
    (`world/scenario/NAME/{shape,label}` under a moving transform); one text row per event
    (`events/scenario`)."""
    import rerun as rr

    size = _size(world)
    up = np.array([0.0, 1.0, 0.0] if world.dim == 2 else [0.0, 0.0, 1.0])
    for e in scenario.obstacles:
        base = f"world/scenario/{e.name}"
        shape = _shown_world(replace(world, obstacles=(e.shape,))).obstacles[0]
        _one_row(rec, f"{base}/shape", e.at, _solid(shape, SCENARIO))
        lo, hi = shape.aabb
        top = (lo + hi) / 2 + up * ((hi - lo) @ up / 2 + 0.02 * size)
        _one_row(rec, f"{base}/label", e.at, rr.Points3D(
            [top], radii=0.001, colors=[SCENARIO_TEXT], labels=[f"{e.name} (t={e.at:g} s)"],
            show_labels=True))
        stop = min(end, e.until if e.until is not None else end)
        if e.moving and stop > e.at:
            t = np.r_[np.arange(e.at, stop, GHOST_STEP), stop]
            v = np.r_[e.velocity, 0.0] if world.dim == 2 else e.velocity
            rec.send_columns(base, indexes=[rr.TimeColumn(TIME, duration=t)],
                             columns=rr.Transform3D.columns(translation=np.outer(t - e.at, v)))
        if e.until is not None:
            _one_row(rec, base, e.until, rr.Clear(recursive=True))
    _text_rows(rec, "events/scenario", [(t, text, "WARN") for t, text in scenario_lines(scenario)])


def log_scenario_vehicles(rec, world: World, scenario, report) -> None:
    """A labelled marker where a lost or slowed vehicle was at its event's time
    (`world/scenario/uavN_lost|slow`)."""
    import rerun as rr

    for e in [*scenario.lost, *scenario.slow]:
        p = _where(report, e.vehicle, e.at)
        if p is None:
            continue
        what = f"lost ({e.how})" if e.kind == "lost" else f"slowed x{e.factor:g}"
        _one_row(rec, f"world/scenario/uav{e.vehicle}_{e.kind}", e.at, rr.Points3D(
            [p], radii=0.012 * _size(world), colors=[BAD if e.kind == "lost" else SCENARIO_TEXT],
            labels=[f"uav{e.vehicle} {what} t={e.at:g} s"], show_labels=True))


def _dashes(xyz: np.ndarray, dash: float) -> list[np.ndarray]:
    """A polyline as dashes `dash` long with gaps as long (the abandoned plan's style)."""
    pts = _dots(xyz, dash)
    return [pts[i:i + 2] for i in range(0, len(pts) - 1, 2)]


def log_replans(rec, world: World, plan: Plan, replans, since: int = 0) -> None:
    """Each re-plan on the clock (those from index `since` on; the earlier ones say what
    their vehicles fly): a text row at its time (`events/replans`: cause, vehicles, latency,
    as reported); for each re-planned vehicle, at the re-plan's time, its old track from then
    on as pale dashes (`world/uavN/replanK/old`; the dotted trajectory it replaces is cut
    there), its new track as dots (`world/uavN/replanK/new`), and where it holds from the
    re-plan's time until it leaves (`world/uavN/replanK/hold`, gone when it leaves)."""
    import rerun as rr

    size = _size(world)
    _text_rows(rec, "events/replans", [(r.t, r.line, "INFO" if r.ok else "WARN")
                                       for r in replans[since:]])
    flying = {v.id: (f"world/uav{v.id}/trajectory", v) for v in plan.vehicles}
    for k, r in enumerate(replans):
        for vp in (r.plan.vehicles if r.plan is not None else ()):
            if vp.id not in r.replanned or vp.id not in flying:
                continue
            (path, old), col = flying[vp.id], vehicle_color(vp.id)
            base = f"world/uav{vp.id}/replan{r.number}"
            flying[vp.id] = (f"{base}/new", vp)
            if k < since:
                continue
            t, xyz = np.asarray(old.t, float), _lift(world, old.xyz)
            before = t < r.t
            _one_row(rec, path, r.t, _planned_dots(xyz[before], col, size))
            rest = np.r_[positions_at(np.array([r.t]), t, xyz), xyz[~before]]
            _one_row(rec, f"{base}/old", r.t, rr.LineStrips3D(
                _dashes(rest, 0.012 * size), radii=0.002 * size, colors=[pale(col, 0.5)]))
            new = _lift(world, vp.xyz)
            _one_row(rec, f"{base}/new", r.t, _planned_dots(new, col, size))
            if vp.departure_delay > r.t:  # held from the event on
                _one_row(rec, f"{base}/hold", r.t, rr.Points3D(
                    [new[0]], radii=0.011 * size, colors=[pale(col, 0.3)], show_labels=True,
                    labels=[f"uav{vp.id} holds {r.t:.1f}-{vp.departure_delay:.1f} s"]))
                _one_row(rec, f"{base}/hold", vp.departure_delay, rr.Clear(recursive=False))


def log_failed_holds(rec, world: World, replans, report) -> None:
    """Where the vehicles of a re-plan that found no safe plan hold for good, from its time
    (`world/uavN/replanK/hold`, labelled: they stay there)."""
    import rerun as rr

    for r in replans:
        for vid in (r.held if not r.ok else ()):
            p = _where(report, vid, r.t)
            if p is not None:
                _one_row(rec, f"world/uav{vid}/replan{r.number}/hold", r.t, rr.Points3D(
                    [p], radii=0.011 * _size(world), colors=[BAD], show_labels=True,
                    labels=[f"uav{vid} holds from {r.t:.1f} s: no safe re-plan"]))


def log_breaches(rec, world: World, report) -> None:
    """Fence breaches where and when they happened: a red labelled marker at the vehicle's
    flown position from the breach's time on (`world/fence_breaches/uavN_K`) and a row with
    time, kind, the vehicle's text and the place (`violations/fence`)."""
    import rerun as rr

    size = _size(world)
    rows = []
    for v in report.vehicles:
        for k, b in enumerate(v.breaches):
            p = _where(report, v.id, b.t)
            if p is not None:
                _one_row(rec, f"world/fence_breaches/uav{v.id}_{k + 1}", b.t, rr.Points3D(
                    [p], radii=0.014 * size, colors=[BAD], show_labels=True,
                    labels=[f"uav{v.id} {b.kind} fence breach t={b.t:.1f} s"]))
            rows.append((b.t, f"t={b.t:.2f} s uav{v.id} {b.kind} fence breach: {b.text}"
                              + (f" at {_xyz(p)}" if p is not None else ""), "ERROR"))
    _text_rows(rec, "violations/fence", rows)


def log_changes(rec, world: World, plan: Plan, report, *, end: float, scenario=None,
                replans=()) -> None:
    """What changed in flight: the scenario's events, the re-plans, the fence breaches."""
    if scenario is not None:
        log_scenario(rec, world, scenario, end)
        if report is not None:
            log_scenario_vehicles(rec, world, scenario, report)
    log_replans(rec, world, plan, replans)
    if report is not None:
        log_failed_holds(rec, world, replans, report)
        log_breaches(rec, world, report)


def write_flight_recording(path: str | os.PathLike, world: World, plan: Plan, missions,
                           uploads, flight=None, report=None, *, scenario=None,
                           replans=()) -> None:
    """`gcs plan-and-upload`'s recording: the plan, the missions and uploads, the flight,
    what changed in it (`scenario`: missions.Scenario; `replans`: gcs.replanning.Replan
    records, in order) and the verdict."""
    from gcs.replanning import flown_plan

    flown = flight is not None and report is not None
    end = time_end(plan, report if flown else None)
    bp = blueprint(world, plan, flight=flown, changes=bool(scenario or replans), end=end)
    with recording(path, default_blueprint=bp) as rec:
        log_world(rec, world)
        log_plan(rec, world, plan, end=end, replans=replans)
        log_missions(rec, world, missions, uploads)
        if flown:
            log_flight(rec, world, flight, report, flown_plan(plan, replans), end=end)
        log_changes(rec, world, plan, report if flown else None, end=end, scenario=scenario,
                    replans=replans)
        log_summary(rec, summary_markdown(world, plan, missions, uploads,
                                          report if flown else None, scenario=scenario,
                                          replans=replans))


# --- the verdict ---------------------------------------------------------------------------

def _check(name: str, value: str, limit: str, ok: bool) -> str:
    return f"| {name} | {value} | {limit} | {'pass' if ok else '**FAIL**'} |"


def summary_markdown(world: World, plan: Plan, missions=None, uploads=None,
                     report=None, *, scenario=None, replans=()) -> str:
    """The verdict: every check with pass/fail, then the plan, upload and flight tables, and
    what changed in flight (the scenario's events, the re-plans, the fence breaches)."""
    checks = []
    n = len(plan.vehicles)
    free = sum(v.collision_free for v in plan.vehicles)
    checks.append(_check("plan: collision-free", f"{free} of {n}", "all", free == n))
    vc = min(plan.vehicles, key=lambda v: v.clearance)
    checks.append(_check("plan: min clearance", f"{_fmt(vc.clearance)} (uav{vc.id})",
                         f">= radius {plan.radius:g}", vc.clearance >= plan.radius - 1e-9))
    if n > 1:
        t, i, j = plan.min_separation_at
        checks.append(_check("plan: min separation",
                             f"{_fmt(plan.min_separation)} (uav{i}-uav{j} at {t:.1f} s)",
                             f">= {plan.separation:g}", plan.separated))
    if missions is not None:
        ms = missions
        dev = max(m.deviation for m in ms.missions)
        mc = min(ms.missions, key=lambda m: m.clearance)
        checks.append(_check("missions: deviation from trajectory", _fmt(dev, 4),
                             f"<= tolerance {ms.tolerance:g}", dev <= ms.tolerance + 1e-9))
        checks.append(_check("missions: min clearance", f"{_fmt(mc.clearance)} (uav{mc.id})",
                             f">= radius {ms.radius:g}", mc.clearance >= ms.radius - 1e-9))
        if n > 1:
            s = ms.separation
            checks.append(_check("missions: min separation",
                                 f"{_fmt(s.distance)} (uav{s.i}-uav{s.j} at {s.t:.1f} s)",
                                 f">= {ms.required_separation:g}",
                                 s.distance >= ms.required_separation - 1e-9))
    if uploads is not None:
        ok = sum(u.ok for u in uploads)
        checks.append(_check("upload: verified by download", f"{ok} of {n}", "all", ok == n))
    if report is not None:
        lost = [v.id for v in report.vehicles if v.lost]
        reached = sum(v.reached_goal and not v.crashed and not v.lost for v in report.vehicles)
        checks.append(_check("flight: goals reached", f"{reached} of {n - len(lost)}" + (
            f" (lost: {', '.join(f'uav{i}' for i in lost)})" if lost else ""), "all",
            reached == n - len(lost) and not report.aborted))
        breaches = sum(len(v.breaches) for v in report.vehicles)
        checks.append(_check("flight: fence breaches", str(breaches), "none", not breaches))
        fc = min(report.vehicles, key=lambda v: v.min_clearance)
        checks.append(_check("flight: min clearance", f"{_fmt(fc.min_clearance)} (uav{fc.id})",
                             f">= radius {report.radius:g}",
                             fc.min_clearance >= report.radius))
        if n > 1:
            s = report.separation
            checks.append(_check("flight: min separation",
                                 f"{_fmt(s.distance)} (uav{s.i}-uav{s.j} at {s.t:.1f} s)",
                                 f">= {report.required_separation:g}", report.separated))
        dv = max(report.vehicles, key=lambda v: v.max_timed_deviation)
        checks.append(f"| flight: max deviation from planned position | "
                      f"{_fmt(dv.max_timed_deviation)} (uav{dv.id}) | - | info |")
    failed = sum("**FAIL**" in c for c in checks)
    what = "flight" if report is not None else ("upload" if uploads is not None else "plan")
    head = (f"# {plan.map} {what}: all {len(checks)} checks passed" if not failed else
            f"# {plan.map} {what}: {failed} of {len(checks)} checks FAILED")
    lines = [head, "", "| check | value | limit | result |", "|---|---|---|---|", *checks, ""]
    lines += [f"## Plan ({plan.algorithm}, seed {plan.seed}, {plan.planning_time:.1f} s)", "",
              "| uav | cost | length | clear | delay s | arrives s | free |",
              "|---|---|---|---|---|---|---|"]
    for v in plan.vehicles:
        lines.append(f"| uav{v.id} | {v.cost.total:.3f} | {v.length:.3f} | {_fmt(v.clearance)}"
                     f" | {v.departure_delay:.1f} | {float(v.t[-1]):.1f} |"
                     f" {'yes' if v.collision_free else '**NO**'} |")
    if uploads is not None:
        lines += ["", "## Upload", "", "| uav | result | items |", "|---|---|---|"]
        for u in uploads:
            lines.append(f"| uav{u.id} | {'verified' if u.ok else '**' + str(u.error) + '**'}"
                         f" | {u.items} |")
    if report is not None:
        lines += ["", "## Flight", "",
                  "| uav | goal | time s | flown | planned | dev | dev@t | clear |",
                  "|---|---|---|---|---|---|---|---|"]
        for v in report.vehicles:
            goal = "**CRASH**" if v.crashed else ("yes" if v.reached_goal else
                                                  "lost" if v.lost else "**NO**")
            ft = f"{v.flight_time:.2f}" if v.flight_time is not None else "-"
            lines.append(f"| uav{v.id} | {goal} | {ft} | {v.flown_length:.3f} |"
                         f" {v.planned_length:.3f} | {_fmt(v.max_deviation)} |"
                         f" {_fmt(v.max_timed_deviation)} | {_fmt(v.min_clearance)} |")
        if report.aborted:
            lines.append("\nflight **ABORTED** by the operator: vehicles told to hold")
        if report.timed_out:
            lines.append("\nflight **TIMED OUT**: not every vehicle finished")
    lines += _changes_markdown(scenario, replans, report)
    lines += ["", "map units, times in s from the synchronised start; dev@t: distance from the"
              " planned position at that moment"]
    return "\n".join(lines)


def _changes_markdown(scenario, replans, report) -> list[str]:
    """The verdict's tables of what changed in flight."""
    lines = []
    if scenario is not None:
        lines += ["", f"## Scenario {scenario.name}", "", "| t s | event |", "|---|---|"]
        lines += [f"| {t:.1f} | {text} |" for t, text in scenario_lines(scenario)]
    if replans:
        lines += ["", "## Re-plans", "",
                  "| # | t s | cause | held | re-planned | resume at s | latency s | result |",
                  "|---|---|---|---|---|---|---|---|"]
        ids = lambda x: ", ".join(map(str, x)) or "-"  # noqa: E731
        for r in replans:
            lines.append(
                f"| {r.number} | {r.t:.1f} | {r.cause} | {ids(r.held)} | {ids(r.replanned)} |"
                f" {'-' if r.resume_at is None else f'{r.resume_at:.1f}'} |"
                f" {'-' if r.latency is None else f'{r.latency:.2f}'} |"
                f" {'flown' if r.ok else '**held: no safe re-plan**'} |")
        lines.append("\nlatency: wall seconds from the event to the new missions verified")
    found = sorted(((b, v.id) for v in report.vehicles for b in v.breaches),
                   key=lambda e: e[0].t) if report is not None else []
    if found:
        lines += ["", "## Fence breaches", "", "| uav | t s | kind | the vehicle said |",
                  "|---|---|---|---|"]
        lines += [f"| uav{vid} | {b.t:.1f} | {b.kind} | {b.text} |" for b, vid in found]
    return lines


def log_summary(rec, text: str) -> None:
    import rerun as rr

    rec.log("summary", rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN), static=True)


# --- live: the same entities to a running viewer while the command runs --------------------

class Live:
    """A recording stream to a Rerun viewer as things happen, besides the file: `connect`
    is a viewer's gRPC URL (rerun-sdk's gRPC sink); `serve` starts `rerun --serve-web` on
    127.0.0.1 (the web viewer for someone without a desktop) and streams to it. `close()`
    disconnects and stops what was started."""

    def __init__(self, *, connect: str | None = None, serve: bool = False,
                 web_port: int = 9090):
        import rerun as rr

        self.proc = None
        self.web_url = None
        self.rec = rr.RecordingStream("salpgcs", recording_id=str(uuid.uuid4()))
        self.marker = 0.1
        self.world: World | None = None
        self.first: Plan | None = None  # the plan as made (re-plans change what is flown)
        self.replans: list = []  # streamed as they came (gcs.replanning.Replan)
        self.scenario_sent = False
        self._batch: dict[int, list] = {}
        self._sent = 0.0
        try:
            if serve:
                grpc_port = _free_port()
                self.proc = _serve_web(grpc_port, web_port)
                connect = f"rerun+http://127.0.0.1:{grpc_port}/proxy"
                self.web_url = (f"http://127.0.0.1:{web_port}/?url="
                                f"rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc_port}%2Fproxy")
            url = connect or DEFAULT_LIVE_URL
            _reachable(url)
            self.rec.connect_grpc(url)
        except BaseException:
            self.close()
            raise

    def plan(self, world: World, plan: Plan) -> None:
        self.world, self.first = world, plan
        self.marker = 0.007 * _size(world)
        self.rec.send_blueprint(blueprint(world, plan, flight=True), make_active=True)
        log_world(self.rec, world)
        log_plan(self.rec, world, plan)
        log_summary(self.rec, summary_markdown(world, plan))

    def missions(self, world: World, plan: Plan, missions, uploads) -> None:
        log_missions(self.rec, world, missions, uploads)
        log_summary(self.rec, summary_markdown(world, plan, missions, uploads))
        try:  # sent before the flight: the start burst does not share the CPU with it
            self.rec.flush(timeout_sec=5.0)
        except RuntimeError:
            pass

    def _changes(self) -> None:
        """The layout with the "what changed" tab, once."""
        if not (self.scenario_sent or self.replans):
            self.rec.send_blueprint(blueprint(self.world, self.first, flight=True,
                                              changes=True), make_active=True)

    def scenario(self, scenario) -> None:
        """The scenario's obstacles and events before the flight: the viewer shows each
        when the flight clock reaches it."""
        self._changes()
        self.scenario_sent = True
        # moving obstacles drawn as far as a flight may run (gcs.fly.follow gives up then)
        log_scenario(self.rec, self.world, scenario, 1.5 * plan_end(self.first) + 10.0)

    def replan(self, r) -> None:
        """A re-plan as it is reported (gcs.replanning.Replanner.on_record): its row, the
        old and new tracks, the hold, and the ghost markers of its vehicles on the new plan."""
        from gcs.replanning import flown_plan

        self._changes()
        self.replans.append(r)
        log_replans(self.rec, self.world, self.first, self.replans, since=len(self.replans) - 1)
        flown = flown_plan(self.first, self.replans)
        for v in flown.vehicles:
            if v.id in r.replanned:
                _ghost(self.rec, self.world, v, time_end(flown), _size(self.world))

    def position(self, vid: int, t: float, xyz) -> None:
        """One flown position [map units] at t [s] from the synchronised start (sent in
        batches, LIVE_BATCH apart: the flight loop is not slowed by one message a sample)."""
        import time

        if t >= 0:
            self._batch.setdefault(vid, []).append((t, np.asarray(xyz, float)))
        if time.monotonic() - self._sent >= LIVE_BATCH:
            self._send_positions()

    def _send_positions(self) -> None:
        import time

        for vid, rows in self._batch.items():
            if rows:
                _positions(self.rec, f"world/uav{vid}/flown", np.array([r[0] for r in rows]),
                           np.array([r[1] for r in rows]), radius=self.marker,
                           color=vehicle_color(vid))
        self._batch = {}
        self._sent = time.monotonic()

    def flight(self, world: World, plan: Plan, missions, uploads, flight, report, *,
               scenario=None, replans=()) -> None:
        """The flight's checks, what changed in it (what `scenario` and `replan` did not
        send yet) and the verdict, at its end."""
        from gcs.replanning import flown_plan

        self._send_positions()
        end = time_end(plan, report)
        for r in replans[len(self.replans):]:
            self.replan(r)
        if scenario is not None:
            if not self.scenario_sent:
                self.scenario(scenario)
            log_scenario_vehicles(self.rec, world, scenario, report)
        log_flight(self.rec, world, flight, report, flown_plan(plan, replans), end=end,
                   markers=False)
        log_failed_holds(self.rec, world, replans, report)
        log_breaches(self.rec, world, report)
        log_summary(self.rec, summary_markdown(world, plan, missions, uploads, report,
                                               scenario=scenario, replans=replans))

    def close(self) -> None:
        import subprocess

        try:
            self._send_positions()
            self.rec.flush(timeout_sec=10.0)
            self.rec.disconnect()
        except RuntimeError as e:  # the viewer went away: the file is written all the same
            import logging

            logging.getLogger(__name__).warning("live view: %s", e)
        if self.proc is not None:
            p, self.proc = self.proc, None
            _stop_group(p, signal.SIGTERM)
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                _stop_group(p, signal.SIGKILL)
                p.wait()


def _stop_group(p, sig) -> None:
    """Signal the process group `p` leads (it was started in its own session)."""
    try:
        os.killpg(p.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def _reachable(url: str) -> None:
    """OSError naming `url` unless something listens there (a viewer's gRPC port)."""
    import socket
    from urllib.parse import urlsplit

    u = urlsplit(url)
    try:
        host, port = u.hostname, u.port
    except ValueError:
        host = port = None
    if not u.scheme.startswith("rerun") or not host or not port:
        raise OSError(errno.EINVAL, f"{url}: not a Rerun gRPC URL (rerun+http://HOST:PORT/proxy)")
    try:
        with socket.create_connection((host, port), timeout=2.0):
            pass
    except OSError as e:
        raise OSError(e.errno, f"no Rerun viewer at {url} ({e.strerror or e}); start one with"
                      f" `rerun --port {port}`") from None


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _serve_web(grpc_port: int, web_port: int):
    """`rerun --serve-web` on 127.0.0.1 (the CLI that comes with rerun-sdk), ready when its
    gRPC port accepts connections; OSError if it does not start."""
    import shutil
    import socket
    import subprocess
    import sys
    import time

    try:  # the viewer binary itself (the `rerun` on PATH may be a wrapper that forks it)
        import rerun_cli

        exe = str(Path(rerun_cli.__file__).parent / "rerun")
    except ImportError:
        exe = None
    if exe is None or not os.access(exe, os.X_OK):
        exe = shutil.which("rerun") or shutil.which("rerun", path=str(Path(sys.executable).parent))
    if exe is None:
        raise OSError(errno.ENOENT, "the rerun command (from rerun-sdk) is not on PATH")
    p = subprocess.Popen([exe, "--serve-web", "--bind", "127.0.0.1", "--port", str(grpc_port),
                          "--web-viewer-port", str(web_port)], stdin=subprocess.DEVNULL,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                         env=dict(os.environ, BROWSER="true"), start_new_session=True)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        if p.poll() is not None:
            err = (p.stderr.read() or "").strip().splitlines()
            raise OSError(errno.EADDRINUSE, "rerun --serve-web stopped: "
                          + (err[-1] if err else f"exit {p.returncode}"))
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", grpc_port)) == 0:
                return p
        time.sleep(0.1)
    _stop_group(p, signal.SIGKILL)
    p.wait()
    raise OSError(errno.ETIMEDOUT, "rerun --serve-web did not start within 20 s")
