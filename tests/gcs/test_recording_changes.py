"""What changed in flight, in the recording (issue 16): a scenario's obstacles where they are
on the flight clock, lost and slowed vehicles, a re-plan's old and new tracks and its hold,
fence breaches; read back from the .rrd file as a reviewer's viewer would. The inputs are
built in-process: a hand-made plan on map 2, a flight that follows it exactly (and, after the
re-plan, the new track), a scenario file, a Replan record as gcs.replanning makes it."""

from dataclasses import replace

import numpy as np
import pytest
import rerun_peer
from gcs_synthetic import make_plan, map2_slalom, vehicle_plan
from rerun_peer import RrdReader

from gcs.flight_report import analyse
from gcs.flight_telemetry import Breach, Flight, VehicleFlight
from gcs.mission_build import build_missions, lift
from gcs.recording import Live, pale, time_end, vehicle_color, write_flight_recording
from gcs.replanning import Replan, flown_plan
from missions import load_map, load_scenario
from planner.checks import positions_at

SCENARIO = """
name = "changes"
map = "map2"
[[events]]
at = 8.0
kind = "obstacle"
name = "popup"
type = "box"
min = [7.6, 0.0, 2.2]
max = [8.4, 5.0, 3.8]
until = 30.0
[[events]]
at = 10.0
kind = "obstacle"
name = "drifter"
type = "sphere"
center = [11.0, 1.5, 3.0]
radius = 0.4
velocity = [0.0, 0.2, 0.0]
until = 40.0
[[events]]
at = 20.0
kind = "lost"
vehicle = 3
how = "silent"
[[events]]
at = 5.0
kind = "slow"
vehicle = 1
factor = 0.5
"""
CLOCK = 3.5  # [s] the vehicles' clock at the synchronised start
NOW, RESUME = 8.2, 8.7  # [s] vehicle 1 holds from NOW, leaves at RESUME
BREACH = 12.0  # [s] vehicle 3's fence breach


def _replanned(plan):
    """Vehicle 1 re-planned at t=8.0 s: from where it is at NOW, higher (z 4.6) to its goal."""
    old = plan.vehicles[0]
    here = positions_at(np.array([NOW]), old.t, old.xyz)[0]
    vp = vehicle_plan(1, [tuple(here), (here[0] + 1.0, 1.0, 4.6), (17.9, 1.0, 4.6),
                          (19, 0, 5)], speed=plan.cruise_speed, delay=RESUME)
    vp.t[0] = NOW  # holds from NOW (planner.replan's tracks are on the flight clock)
    new = replace(plan, vehicles=[vp, plan.vehicles[1]])
    line = ("re-plan 1 at t=8.0 s: obstacle popup crosses vehicles 1; re-planned 1; verified"
            " in 0.31 s (event to verified missions), resumed at t=8.7 s")
    return Replan(number=1, t=8.0, cause="obstacle popup crosses vehicles 1", held=(1,),
                  replanned=(1,), ok=True, resume_at=RESUME, latency=0.31,
                  planning_time=0.12, line=line, plan=new)


@pytest.fixture(scope="module")
def changed(tmp_path_factory):
    d = tmp_path_factory.mktemp("changes")
    world = load_map("map2")
    a, b = map2_slalom(1.0), map2_slalom(3.0)
    a[-1], b[-1] = (19, 0, 5), (19, 4, 5)
    plan = make_plan(world, {1: a, 3: b})
    (d / "s.toml").write_text(SCENARIO)
    scenario = load_scenario(d / "s.toml", world)
    r = _replanned(plan)
    ms = build_missions(world, plan, tolerance=0.05)
    vehicles = []
    for vp, vm in zip(flown_plan(plan, [r]).vehicles, ms.missions):  # flown as re-planned
        vehicles.append(VehicleFlight(
            id=vp.id, name=f"vehicle {vp.id}", last_seq=len(vm.items), t=list(vp.t + CLOCK),
            xyz=list(lift(world, vp.xyz)), complete=True, goal_time=float(vp.t[-1] + CLOCK)))
    vehicles[1].breaches.append(Breach(t=CLOCK + BREACH, kind="exclusion",
                                       text="Exclusion fence breached"))
    flight = Flight(vehicles=vehicles, t0=CLOCK)
    report = analyse(flight, ms, flown_plan(plan, [r]), world)
    args = (world, plan, ms, [], flight, report)
    write_flight_recording(d / "f.rrd", *args, scenario=scenario, replans=[r])
    return d, args, scenario, r, rerun_peer.read(d / "f.rrd")


def _at(chunks, name):
    """(time [s], value) of every row of component `name` (a row of one value: the value)."""
    out = []
    for c in chunks:
        for t, v in zip(c.get("flight_time", []), c.get(name, [])):
            out.append((t / 1e9, v[0] if isinstance(v, list) and len(v) == 1 else v))
    return sorted(out, key=lambda e: e[0])


def test_scenario_obstacles_appear_move_and_disappear_on_the_flight_clock(changed):
    _, _, scenario, _, rec = changed
    [(t, centre)] = _at(rec["/world/scenario/popup/shape"], "Boxes3D:centers")
    [(_, half)] = _at(rec["/world/scenario/popup/shape"], "Boxes3D:half_sizes")
    assert t == 8.0 and np.allclose(np.subtract(centre, half), [7.6, 0.0, 2.2], atol=1e-6)
    assert np.allclose(np.add(centre, half), [8.4, 5.0, 3.8], atol=1e-6)
    [(t, label)] = _at(rec["/world/scenario/popup/label"], "Points3D:labels")
    assert t == 8.0 and label == "popup (t=8 s)"
    assert [t for t, _ in _at(rec["/world/scenario/popup"], "Clear:is_recursive")] == [30.0]
    drifter = scenario.obstacles[1]
    [(t, centre)] = _at(rec["/world/scenario/drifter/shape"], "Ellipsoids3D:centers")
    assert t == 10.0
    moves = _at(rec["/world/scenario/drifter"], "Transform3D:translation")
    assert moves[0][0] == 10.0 and moves[-1][0] == 40.0
    for t, offset in moves[::37]:  # where the viewer draws it is where the sim has it
        assert np.allclose(np.add(centre, offset), drifter.shape_at(min(t, 39.999)).center,
                           atol=1e-4)
    assert [t for t, _ in _at(rec["/world/scenario/drifter"], "Clear:is_recursive")] == [40.0]
    rows = _at(rec["/events/scenario"], "TextLog:text")
    assert [t for t, _ in rows] == [5.0, 8.0, 10.0, 20.0, 30.0, 40.0]
    assert rows[1][1] == "obstacle popup appears: box (7.60, 0.00, 2.20)-(8.40, 5.00, 3.80)"
    assert rows[2][1].endswith("moving at (0.00, 0.20, 0.00) per s")
    assert rows[3][1] == "vehicle 3 lost (stops answering)"
    [(t, lost)] = _at(rec["/world/scenario/uav3_lost"], "Points3D:labels")
    assert t == 20.0 and lost == "uav3 lost (silent) t=20 s"
    [(_, where)] = _at(rec["/world/scenario/uav3_lost"], "Points3D:positions")
    report = changed[1][5]
    assert np.allclose(where, positions_at(np.array([20.0]), *report.tracks[3])[0])
    for chunks in rec.values():  # one timeline: the viewer opens on it
        for c in chunks:
            assert not {"log_time", "log_tick"} & set(c)


def test_a_replan_shows_the_old_track_dashed_the_new_one_and_the_hold(changed):
    _, (_, plan, *_), _, r, rec = changed
    [(t, line)] = _at(rec["/events/replans"], "TextLog:text")
    assert t == 8.0 and line == r.line
    old = plan.vehicles[0]
    dots = _at(rec["/world/uav1/trajectory"], "Points3D:positions")
    assert [t for t, _ in dots] == [0.0, 8.0]  # the first plan, cut at the re-plan
    here = positions_at(np.array([8.0]), old.t, old.xyz)[0]
    assert np.max(np.array(dots[0][1])[:, 0]) > 18.9
    assert np.max(np.array(dots[1][1])[:, 0]) <= here[0] + 1e-9
    [(t, dashes)] = _at(rec["/world/uav1/replan1/old"], "LineStrips3D:strips")
    assert t == 8.0 and len(dashes) > 50
    assert np.allclose(dashes[0][0], here) and np.allclose(dashes[-1][-1], old.xyz[-1],
                                                           atol=0.3)
    on_old = np.array([p for s in dashes for p in s])
    gap = np.min(np.linalg.norm(on_old[:, None] - old.xyz[None], axis=2), axis=1)
    assert gap.max() < 0.05  # the dashes lie on the abandoned track
    color = _at(rec["/world/uav1/replan1/old"], "LineStrips3D:colors")[0][1]
    assert ((color >> 24) & 255, (color >> 16) & 255, (color >> 8) & 255) == \
        pale(vehicle_color(1), 0.5)
    new = r.plan.vehicles[0]
    [(t, ndots)] = _at(rec["/world/uav1/replan1/new"], "Points3D:positions")
    assert t == 8.0 and np.allclose(ndots[0], new.xyz[0]) and np.allclose(ndots[-1], new.xyz[-1])
    hold = rec["/world/uav1/replan1/hold"]
    [(t, label)] = _at(hold, "Points3D:labels")
    assert t == 8.0 and label == "uav1 holds 8.0-8.7 s"
    assert [t for t, _ in _at(hold, "Clear:is_recursive")] == [RESUME]
    ghost = _at(rec["/world/uav1/planned"], "Points3D:positions")
    t20 = next(p for t, p in ghost if abs(t - 20.0) < 1e-6)
    assert np.allclose(t20, positions_at(np.array([20.0]), new.t, new.xyz)[0])  # the new plan
    assert "/world/uav3/replan1/old" not in rec  # untouched vehicles keep their plan


def test_a_replan_without_a_safe_plan_shows_the_vehicles_holding_for_good(changed, tmp_path):
    _, args, scenario, r, _ = changed
    line = ("re-plan 2 at t=25.0 s: vehicle 3 is 0.300 off its planned position: no safe"
            " re-plan (...); vehicles 3 hold where they are (no safe re-plan after 3 attempts)")
    failed = Replan(number=2, t=25.0, cause="vehicle 3 is 0.300 off its planned position",
                    held=(3,), replanned=(), ok=False, attempts=3, line=line)
    write_flight_recording(tmp_path / "f.rrd", *args, replans=[r, failed])
    rec = rerun_peer.read(tmp_path / "f.rrd")
    assert _at(rec["/events/replans"], "TextLog:text") == [(8.0, r.line), (25.0, line)]
    assert _at(rec["/events/replans"], "TextLog:level")[1][1] == "WARN"
    [(t, label)] = _at(rec["/world/uav3/replan2/hold"], "Points3D:labels")
    assert t == 25.0 and label == "uav3 holds from 25.0 s: no safe re-plan"
    assert "/world/uav3/replan2/old" not in rec  # it flies nothing new
    summary = rerun_peer.values(rec["/summary"], "TextDocument:text")[0]
    assert ("| 2 | 25.0 | vehicle 3 is 0.300 off its planned position | 3 | - | - | - |"
            " **held: no safe re-plan** |") in summary


def test_fence_breaches_are_marked_where_and_when_with_their_kind(changed):
    _, (*_, report), _, _, rec = changed
    [(t, label)] = _at(rec["/world/fence_breaches/uav3_1"], "Points3D:labels")
    assert t == pytest.approx(BREACH) and label == "uav3 exclusion fence breach t=12.0 s"
    [(_, where)] = _at(rec["/world/fence_breaches/uav3_1"], "Points3D:positions")
    assert np.allclose(where, positions_at(np.array([BREACH]), *report.tracks[3])[0])
    [(t, row)] = _at(rec["/violations/fence"], "TextLog:text")
    assert row.startswith("t=12.00 s uav3 exclusion fence breach: Exclusion fence breached at (")
    assert _at(rec["/violations/fence"], "TextLog:level")[0][1] == "ERROR"


def test_the_verdict_lists_the_scenario_the_replans_and_the_breaches(changed):
    d, *_, rec = changed
    summary = rerun_peer.values(rec["/summary"], "TextDocument:text")[0]
    assert "| flight: fence breaches | 1 | none | **FAIL** |" in summary
    assert "## Scenario changes" in summary
    assert "| 20.0 | vehicle 3 lost (stops answering) |" in summary
    assert ("| 1 | 8.0 | obstacle popup crosses vehicles 1 | 1 | 1 | 8.7 | 0.31 | flown |"
            in summary)
    assert "| uav3 | 12.0 | exclusion | Exclusion fence breached |" in summary
    bp = rerun_peer.read(d / "f.rrd", blueprint=True)
    names = [n for c in bp.values() for n in rerun_peer.values(c, "ViewBlueprint:display_name")]
    assert "what changed: events, re-plans, breaches" in names
    # it opens at its end: the plots still show the whole flight
    (world, plan, *_, report) = changed[1]
    ranges = [r for p, c in bp.items() if p.endswith("/TimeAxis")
              for r in rerun_peer.values(c, "TimeAxis:view_range")]
    assert len(ranges) == 3  # clearance, separation, deviation
    for r in ranges:
        assert r["start"] == 0 and r["end"] / 1e9 == pytest.approx(time_end(plan, report))


def test_the_live_view_gets_the_scenario_first_each_replan_as_it_comes_then_the_rest(
        changed, tmp_path):
    _, args, scenario, r, _ = changed
    world, plan, ms, uploads, flight, report = args
    with rerun_peer.Receiver(tmp_path / "live.rrd") as viewer:
        live = Live(connect=viewer.url)
        try:  # as gcs plan-and-upload calls it
            live.plan(world, plan)
            live.missions(world, plan, ms, uploads)
            live.scenario(scenario)  # before the flight
            live.replan(r)  # gcs.replanning.Replanner.on_record, in flight
            live.flight(*args, scenario=scenario, replans=(r,))
        finally:
            live.close()
    rec = rerun_peer.read(tmp_path / "live.rrd")
    assert _at(rec["/events/replans"], "TextLog:text") == [(8.0, r.line)]  # once
    assert len(_at(rec["/events/scenario"], "TextLog:text")) == 6
    assert [t for t, _ in _at(rec["/world/uav1/trajectory"], "Points3D:positions")] == [0.0, 8.0]
    assert len(_at(rec["/world/uav1/replan1/old"], "LineStrips3D:strips")) == 1
    assert "/world/scenario/popup/shape" in rec and "/world/scenario/uav3_lost" in rec
    assert "/world/fence_breaches/uav3_1" in rec
    new = r.plan.vehicles[0]
    ghost = [p for t, p in _at(rec["/world/uav1/planned"], "Points3D:positions")
             if abs(t - 20.0) < 1e-6]
    assert np.allclose(ghost[-1], positions_at(np.array([20.0]), new.t, new.xyz)[0])
    reader = RrdReader(str(tmp_path / "live.rrd"))  # the plan's layout, then this one
    layouts = [[n for ch in reader.stream(store=b)
                for n in rerun_peer.values([rerun_peer._columns(ch.to_record_batch())],
                                           "ViewBlueprint:display_name")]
               for b in reader.blueprints()]
    assert len(layouts) == 2
    assert sum("what changed: events, re-plans, breaches" in names for names in layouts) == 1
