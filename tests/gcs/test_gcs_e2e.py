"""End to end over real UDP with the real simulator process: `gcs plan-and-upload --map map2
--fly` at a high speedup. All five vehicles reach their goals, nothing collides, separation
holds, and the Rerun recording agrees with the simulator's own flight log."""

import io
import json
import re

import numpy as np
import pytest
import rerun_peer
from rerun_peer import Receiver, RrdReader

from gcs.cli import Env, main
from gcs.recording import pale, vehicle_color
from geometry import ObstacleSet
from missions import load_map
from planner.checks import min_separation

SPEEDUP = 200


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    d = tmp_path_factory.mktemp("e2e")
    out, err = io.StringIO(), io.StringIO()
    argv = ["plan-and-upload", "--map", "map2", "--fly", "--speedup", str(SPEEDUP),
            "--rrd", str(d / "flight.rrd"), "--sim-log", str(d / "flight.jsonl"),
            "--out", str(d / "plan.json")]
    with Receiver(d / "live.rrd") as viewer:  # a Rerun viewer watching live
        code = main([*argv, "--rerun-connect", viewer.url], Env(stdout=out, stderr=err))
    log = [json.loads(line) for line in (d / "flight.jsonl").read_text().splitlines()]
    return code, out.getvalue(), err.getvalue(), log, d


def _log_tracks(log):
    tracks = {}
    for r in log:
        tracks.setdefault(r["id"], []).append((r["t"], r["xyz"]))
    out = {}
    for vid, rows in sorted(tracks.items()):
        t = np.array([a for a, _ in rows])
        x = np.array([b for _, b in rows])
        keep = np.r_[True, np.diff(t) > 0]
        out[vid] = (t[keep], x[keep])
    return out


def test_all_five_reach_their_goals_without_collision(flown):
    code, out, err, log, _ = flown
    assert code == 0, err
    assert "uploaded and verified 5 of 5 missions" in out
    table = [ln.split() for ln in out.splitlines() if ln[:3].strip().isdigit()]
    flight_rows = [r for r in table if r[1] in ("yes", "NO", "CRASH")]
    assert [r[1] for r in flight_rows] == ["yes"] * 5
    events = [r.get("event", "") for r in log]
    assert not [e for e in events if "collision" in e or "crash" in e]
    assert sum(e.startswith("mission_complete") for e in events) == 5
    world = load_map("map2")
    final = _log_tracks(log)
    for v in world.vehicles:
        assert np.linalg.norm(final[v.id][1][-1] - np.asarray(v.goal)) < 0.02


def test_fences_were_uploaded_enabled_and_never_breached(flown):
    code, out, err, log, _ = flown
    assert re.search(r"fences verified and enabled on 5 of 5 vehicles in [\d.]+ s"
                     r" \(FENCE_ACTION brake\)", out), out
    events = [r.get("event", "") for r in log]
    assert events.count("fence_replaced 8") == 5  # the bounds and map 2's seven walls
    assert not [e for e in events if "fence breach" in e]
    assert "FENCE BREACH" not in err


def test_start_was_synchronised(flown):
    starts = [r["t"] for r in flown[3] if r.get("event") == "mission_start"]
    assert len(starts) == 5
    # one burst: in one physics step, or straddling two when the machine is loaded
    assert max(starts) - min(starts) <= 0.02 + 1e-9


def test_separation_held_in_the_simulators_log(flown):
    world = load_map("map2")
    tracks = _log_tracks(flown[3])
    sep = min_separation(list(tracks.values()), ids=list(tracks))
    assert sep.distance >= world.separation


def test_recording_has_every_flown_track_and_checks_agree_with_the_log(flown):
    d = flown[4]
    rows: dict[str, list] = {}
    for ch in RrdReader(str(d / "flight.rrd")).stream():
        rows.setdefault(ch.entity_path, []).append(ch.to_record_batch())
    world = load_map("map2")
    log_tracks = _log_tracks(flown[3])
    obstacles = ObstacleSet(world.obstacles)

    def column(path, name):
        vals = []
        for rb in rows[path]:
            for v in rb.column(name).to_pylist():
                vals.extend(v)
        return np.array(vals, float)

    for v in world.vehicles:
        flown_xyz = column(f"/world/uav{v.id}/flown", "Points3D:positions")
        assert len(flown_xyz) > 100
        assert np.linalg.norm(flown_xyz[-1] - np.asarray(v.goal)) < 0.02
        assert f"/world/uav{v.id}/mission" in rows and f"/world/uav{v.id}/trajectory" in rows
        # clearance recorded vs clearance of the simulator's logged positions
        rec_clear = column(f"/flight/clearance/uav{v.id}", "Scalars:scalars").min()
        log_clear = obstacles.point_clearances(log_tracks[v.id][1]).min()
        assert rec_clear >= world.radius
        assert abs(rec_clear - log_clear) < 0.01
    rec_sep = column("/flight/separation", "Scalars:scalars").min()
    log_sep = min_separation(list(log_tracks.values())).distance
    assert rec_sep >= world.separation
    assert abs(rec_sep - log_sep) < 0.01
    assert "/flight/violations/separation" not in rows
    assert any(p.startswith("/events/uav") for p in rows)


def _rgb(packed: int) -> tuple[int, int, int]:
    return (packed >> 24) & 255, (packed >> 16) & 255, (packed >> 8) & 255


def test_recording_reads_at_a_glance(flown):
    """One clock from 0 to the last arrival plus a little, one colour per vehicle in 3D and
    in every plot, the verdict and the checks' panels in the default blueprint."""
    d = flown[4]
    rec = rerun_peer.read(d / "flight.rrd")
    plan = json.loads((d / "plan.json").read_text())
    times = [t / 1e9 for chunks in rec.values() for t in rerun_peer.timeline(chunks, "flight_time")]
    arrivals = [float(ln.split()[2]) for ln in flown[1].splitlines()
                if ln[:3].strip().isdigit() and ln.split()[1] == "yes"]
    assert min(times) == 0.0
    assert max(arrivals) <= max(times) <= 1.05 * max(arrivals) + 1.0 + 1e-6
    timelines = {k for chunks in rec.values() for c in chunks for k in c
                 if k in ("sim_time", "plan_time", "log_time", "log_tick")}
    assert not timelines  # no second clock beside flight_time (and iteration)
    colors = set()
    for v in plan["vehicles"]:
        vid, col = v["id"], vehicle_color(v["id"])
        colors.add(col)
        assert {_rgb(c) for c in rerun_peer.values(rec[f"/world/uav{vid}/flown"],
                                                   "Points3D:colors")} == {col}
        assert {_rgb(c) for c in rerun_peer.values(rec[f"/world/uav{vid}/planned"],
                                                   "Points3D:colors")} == {pale(col, 0.45)}
        for path, style, name in ((f"/flight/clearance/uav{vid}", col, f"uav{vid} flown"),
                                  (f"/flight/deviation/uav{vid}", col, f"uav{vid}"),
                                  (f"/checks/clearance/uav{vid}", pale(col), f"uav{vid} planned"),
                                  (f"/convergence/uav{vid}", col, f"uav{vid}")):
            assert {_rgb(c) for c in rerun_peer.values(rec[path], "SeriesLines:colors")} == {style}
            assert set(rerun_peer.values(rec[path], "SeriesLines:names")) == {name}
        conv = rerun_peer.values(rec[f"/convergence/uav{vid}"], "Scalars:scalars")
        assert conv[-1] == pytest.approx(v["cost"]["total"])  # after the final polish
        dev = rerun_peer.values(rec[f"/flight/deviation/uav{vid}"], "Scalars:scalars")
        row = next(r.split() for r in flown[1].splitlines() if r[:3].strip() == str(vid)
                   and r.split()[1] == "yes")
        assert max(dev) == pytest.approx(float(row[6]), abs=2e-3)  # dev@t of the table
    assert len(colors) == len(plan["vehicles"])
    summary = rerun_peer.values(rec["/summary"], "TextDocument:text")[0]
    assert summary.startswith("# map2 flight: all 12 checks passed")
    assert "| upload: verified by download | 5 of 5 | all | pass |" in summary
    assert "| flight: goals reached | 5 of 5 | all | pass |" in summary
    assert "| flight: fence breaches | 0 | none | pass |" in summary
    assert summary.count("| uav3 |") == 3  # plan, upload and flight tables
    assert not rerun_peer.values(rec["/world/flight_violations"], "Points3D:positions")
    assert "/violations/flight" not in rec

    bp = rerun_peer.read(d / "flight.rrd", blueprint=True)
    views = {rerun_peer.values(c, "ViewBlueprint:display_name")[0]:
             rerun_peer.values(c, "ViewBlueprint:class_identifier")[0]
             for path, c in bp.items() if rerun_peer.values(c, "ViewBlueprint:display_name")}
    assert views["verdict"] == "TextDocument"
    assert views["clearance to obstacles vs vehicle radius"] == "TimeSeries"
    assert views["separation (closest pair) vs required"] == "TimeSeries"
    assert views["deviation: flown from planned at the same time"] == "TimeSeries"
    assert views["convergence"] == "2D"
    assert rerun_peer.values(bp["/time_panel"], "TimePanelBlueprint:timeline") == ["flight_time"]
    queries = [q for p, c in bp.items() if p.endswith("ViewContents")
               for q in rerun_peer.values(c, "ViewContents:query")]
    assert "/checks/radius" in queries and "/checks/separation_required" in queries
    hidden = {p.split("/overrides/")[1].removesuffix("/visualizers")
              for p, c in bp.items() if rerun_peer.values(c, "EntityBehavior:visible") == [False]}
    assert {"world/uav3/route", "world/uav3/mission", "world/bounds"} <= hidden


@pytest.mark.filterwarnings("ignore:RRD file has no footer")  # a viewer's --save stream
def test_a_live_viewer_saw_the_plan_and_the_flight(flown):
    live = rerun_peer.read(flown[4] / "live.rrd")
    for vid in range(1, 6):
        assert len(rerun_peer.values(live[f"/world/uav{vid}/flown"], "Points3D:positions")) > 100
        assert f"/world/uav{vid}/trajectory" in live and f"/flight/clearance/uav{vid}" in live
    texts = rerun_peer.values(live["/summary"], "TextDocument:text")
    assert texts[-1].startswith("# map2 flight: all 12 checks passed")
