"""End to end over real UDP with the real simulator process: `gcs plan-and-upload --map map2
--fly` at a high speedup. All five vehicles reach their goals, nothing collides, separation
holds, and the Rerun recording agrees with the simulator's own flight log."""

import io
import json

import numpy as np
import pytest
from rerun.chunk import RrdReader

from gcs.cli import Env, main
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
    code = main(argv, Env(stdout=out, stderr=err))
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


def test_start_was_synchronised(flown):
    starts = {r["t"] for r in flown[3] if r.get("event") == "mission_start"}
    assert len(starts) == 1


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
        log_clear = min(obstacles.point_clearance(p)[0] for p in log_tracks[v.id][1])
        assert rec_clear >= world.radius
        assert abs(rec_clear - log_clear) < 0.01
    rec_sep = column("/flight/separation", "Scalars:scalars").min()
    log_sep = min_separation(list(log_tracks.values())).distance
    assert rec_sep >= world.separation
    assert abs(rec_sep - log_sep) < 0.01
    assert "/flight/violations/separation" not in rows
    assert any(p.startswith("/events/uav") for p in rows)
