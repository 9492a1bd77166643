"""The ground station against vehicles we did not write: MAVSDK's vehicle side (MissionRaw-
and ActionServer, one process per vehicle), directly and through a seeded lossy proxy. What
each vehicle received is compared with what was planned, item by item."""

from __future__ import annotations

import io

import pytest
from mavsdk_fleet import mavsdk_fleet

from gcs.cli import Env, main
from gcs.dialect import GENERIC
from gcs.export import to_qgc_plan
from gcs.fence import fence_items
from gcs.mission_build import build_missions
from gcs.mission_items import compare_items
from missions import load_map
from planner.plan import load_plan
from sim.faults import FaultConfig

pytest.importorskip("mavsdk")

HEARTBEAT = 0.1  # [s] the vehicles' HEARTBEAT repeated (MAVSDK's own: 1 s): the ground
# station's wait for the first one after binding its ports is not the subject here


def _same_mission(want, got):
    """Item by item: commands, frames and params exactly, positions to 2e-7 deg and 1 mm (the
    plan file the missions are rebuilt from stores coordinates to a few micrometres)."""
    assert len(got) == len(want)
    for a, b in zip(want, got):
        assert (a.seq, a.command, a.frame, a.autocontinue) == (b.seq, b.command, b.frame,
                                                               b.autocontinue)
        assert [a.param1, a.param2, a.param3, a.param4] == pytest.approx(
            [b.param1, b.param2, b.param3, b.param4], rel=1e-6, abs=1e-6, nan_ok=True)
        assert abs(a.x - b.x) <= 2 and abs(a.y - b.y) <= 2 and abs(a.z - b.z) < 1e-3


def _run(argv):
    out, err = io.StringIO(), io.StringIO()
    code = main(argv, Env(stdout=out, stderr=err))
    return code, out.getvalue(), err.getvalue()


@pytest.mark.parametrize("faults", [None, FaultConfig(loss=0.05, duplicate=0.05, reorder=0.05)],
                         ids=["direct", "lossy-5%"])
def test_plan_and_upload_to_five_mavsdk_vehicles(tmp_path, faults):
    plan_file = tmp_path / "plan.json"
    with mavsdk_fleet(5, tmp_path, faults=faults, seed=3, heartbeat_period=HEARTBEAT) as fleet:
        argv = ["plan-and-upload", "--map", "map2", "--no-rrd", "--out", str(plan_file)]
        for url in fleet.urls:
            argv += ["--connect", url]
        code, out, err = _run(argv)
        assert code == 0, err
        assert "uploaded and verified 5 of 5 missions" in out
        world = load_map("map2")
        missions = build_missions(world, load_plan(plan_file)).missions
        for i, m in enumerate(missions):
            got = fleet.received(i)
            assert got, f"vehicle {i + 1} received nothing"
            want = GENERIC.mission(m.items)  # MAVSDK's autopilot is generic: no home item
            _same_mission(want, got[-1])
            assert len(got[-1]) == len(m.items) - 1
            # MissionRawServer takes the fence too (verified by download), but has no
            # parameters: the fence is not enabled, one warning line per vehicle, no failure
            _same_mission(fence_items(world), fleet.received(i, "fences")[-1])
        assert err.count("its fence is uploaded but not enabled") == 5, err
        if faults is None:  # it says so (PARAM_ERROR): asked once, not three times
            assert err.count("has no parameter FENCE_ACTION (PARAM_ERROR DOES_NOT_EXIST)"
                             ) == 5, err


def test_upload_file_through_20_percent_loss(tmp_path):
    world = load_map("map2")
    from gcs_simproc import map2_missions

    items = map2_missions()[1].missions[0].items[:12]
    plan = tmp_path / "short.plan"
    import json

    plan.write_text(json.dumps(to_qgc_plan(items, cruise_speed=5.0)))
    faults = FaultConfig(loss=0.2, duplicate=0.1, reorder=0.1)
    with mavsdk_fleet(1, tmp_path, faults=faults, seed=5, heartbeat_period=HEARTBEAT) as fleet:
        code, out, err = _run(["upload", str(plan), "--connect", fleet.urls[0]])
        assert code == 0, err
        assert "vehicle 1: uploaded and verified 11 items" in out and "generic" in out
        assert compare_items(GENERIC.mission(items), fleet.received(0)[-1],
                             home_item=False) == []
    assert world.name == "map2"


def test_fly_refused_by_a_vehicle_names_the_result(tmp_path):
    with mavsdk_fleet(5, tmp_path, refuse_arm=True, heartbeat_period=HEARTBEAT) as fleet:
        argv = ["plan-and-upload", "--map", "map2", "--no-rrd", "--fly"]
        for url in fleet.urls:
            argv += ["--connect", url]
        code, out, err = _run(argv)
    assert code == 1
    assert "uploaded and verified 5 of 5 missions" in out
    assert "refused to arm" in err and "MAV_RESULT" not in err
    assert any(name in err for name in ("DENIED", "TEMPORARILY_REJECTED", "FAILED")), err
