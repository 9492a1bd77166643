"""The paper's 2D map (a point vehicle, circles) flies end to end: the planner keeps the
clearance the mission check and the simulator need, and the vehicle reaches its goal."""

import io
import json

import numpy as np

from gcs.cli import Env, main
from missions import load_map


def test_map2d_plans_uploads_and_flies_to_its_goal(tmp_path):
    out, err = io.StringIO(), io.StringIO()
    argv = ["plan-and-upload", "--map", "map2d", "--fly", "--speedup", "200", "--no-rrd",
            "--sim-log", str(tmp_path / "log.jsonl"), "--out", str(tmp_path / "plan.json")]
    code = main(argv, Env(stdout=out, stderr=err))
    assert code == 0, err
    assert "uploaded and verified 1 of 1 missions" in out.getvalue()
    log = [json.loads(line) for line in (tmp_path / "log.jsonl").read_text().splitlines()]
    events = [r.get("event", "") for r in log]
    assert "mission_complete" in " ".join(events)
    assert not any("collision" in e for e in events)
    world = load_map("map2d").embedded()
    last = [r["xyz"] for r in log if r["id"] == 1][-1]
    assert np.linalg.norm(np.subtract(last, world.vehicles[0].goal)) < 0.02
    plan = json.loads((tmp_path / "plan.json").read_text())
    assert plan["radius"] >= 0.01  # planned with the flying clearance, not the map's 0
