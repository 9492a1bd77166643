"""ArduCopter's mission vocabulary: a QGroundControl survey with camera triggers, splines,
loiter turns, conditions, ROI, servo, relay, gimbal and terrain frames, uploaded and flown with
pymavlink and with MAVSDK's MissionRaw (its own .plan importer)."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import pytest
from qgc_plan import plan_items
from sim_harness import command, download, hello, mavlink, reached_until_complete, upload

import missions
from sim.executor import LOGGED, NAV

PLAN = Path(__file__).parent / "fixtures" / "survey_camera.plan"
MAP1 = missions.load_map("map1")


def nav_seqs(items):
    return [i["seq"] for i in items if i["seq"] > 0 and i["command"] in NAV]


def test_qgc_survey_uploads_and_flies(sim_factory):
    items = plan_items(PLAN)
    sim = sim_factory("--speedup", "100", vehicles=1)
    conn = sim.conns[0]
    hello(conn)
    assert upload(conn, items) == mavlink.MAV_MISSION_ACCEPTED
    got = download(conn)
    assert [(m.command, m.frame, m.x, m.y) for m in got[1:]] == \
        [(i["command"], i["frame"], i["x"], i["y"]) for i in items[1:]]
    assert command(conn, 400, 1) == mavlink.MAV_RESULT_ACCEPTED
    assert command(conn, 176, 1, 3) == mavlink.MAV_RESULT_ACCEPTED
    assert command(conn, 300) == mavlink.MAV_RESULT_ACCEPTED
    assert reached_until_complete(conn, timeout=20) == nav_seqs(items)
    recs = [json.loads(x) for x in _log_after_landing(sim).splitlines()]
    ev = [r["event"] for r in recs if "event" in r]
    logged = [i for i in items if i["command"] in LOGGED]
    for it in logged:  # every camera / gimbal / ROI / servo / relay item was logged
        assert any(e.startswith(f"do {it['seq']} ") for e in ev), it
    rtl = items[-1]["seq"]  # RTL: home, landed, disarmed
    assert ev[-4:] == ["landed", "disarmed", f"item_reached {rtl}", "mission_complete"]
    # the spline leg is a curve: off the straight chord between its ends
    k = next(i["seq"] for i in items if i["command"] == 82)
    prev = max(j for j in nav_seqs(items) if j < k)
    t0 = next(r["t"] for r in recs if r.get("event") == f"item_reached {prev}")
    t1 = next(r["t"] for r in recs if r.get("event") == f"item_reached {k}")
    leg = np.array([r["xyz"] for r in recs if "event" not in r and t0 < r["t"] < t1])
    a, b = leg[0], np.array(missions.from_geodetic(MAP1.geo, items[k]["x"] / 1e7,
                                                   items[k]["y"] / 1e7, 0))[:2]
    d, r = b - a[:2], leg[:, :2] - a[:2]
    off = np.abs(d[0] * r[:, 1] - d[1] * r[:, 0]) / np.linalg.norm(d)
    assert off.max() > 0.05  # [map units] 0.5 m off the chord
    # the terrain-frame waypoint is flown 10 m above home (terrain flat at home)
    k = next(i["seq"] for i in items if i["frame"] == 10)
    at = next(r for r in recs if r.get("event") == f"item_reached {k}")
    assert at["xyz"][2] == pytest.approx(MAP1.vehicles[0].start[2] + 1.0, abs=1e-6)


def _log_after_landing(sim) -> str:
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        text = sim.log_path.read_text()
        if '"event":"landed"' in text:
            break
        time.sleep(0.1)
    sim.stop()
    return sim.log_path.read_text()


def test_mavsdk_mission_raw_imports_and_flies_the_survey(sim_factory, mavsdk_ground):
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.mission_raw import MissionRaw

    m, port = mavsdk_ground
    sim = sim_factory("--speedup", "100", "--out-ports", str(port), vehicles=1,
                      explicit_ports=False, conns=[])
    system = m.first_autopilot(10.0)
    assert system is not None
    from mavsdk.plugins.param import Param
    from mavsdk.plugins.telemetry import FixType, Telemetry

    assert Param(system).get_param_int("RTL_ALT") == 1500  # ArduCopter's type: INT32
    assert Param(system).get_param_float("WPNAV_SPEED") == 500.0
    telemetry = Telemetry(system)
    deadline = time.monotonic() + 5  # MAVSDK shows NO_GPS until a GPS_RAW_INT arrives, and
    while (telemetry.gps_info().fix_type != FixType.FIX_3D  # a NaN voltage until a battery
           or math.isnan(telemetry.battery().voltage_v)) \
            and time.monotonic() < deadline:  # report (nan in 1 of 6 runs at load 14)
        time.sleep(0.05)
    assert telemetry.gps_info().fix_type == FixType.FIX_3D
    assert telemetry.battery().voltage_v == pytest.approx(16.8)
    raw = MissionRaw(system)
    imported = raw.import_qgroundcontrol_mission(str(PLAN))
    items = imported.mission_items
    assert [i.command for i in items] == [i["command"] for i in plan_items(PLAN)]
    raw.upload_mission(items)
    Action(system).arm()
    raw.start_mission()
    deadline = time.monotonic() + 30
    while True:
        p = raw.mission_progress()
        if p.total and p.current >= p.total:
            break
        assert time.monotonic() < deadline, f"mission not finished: {p.current}/{p.total}"
        assert sim.alive()
        time.sleep(0.1)


def test_conditions_gate_do_items_as_arducopter(sim_factory):
    """DO items after a navigation item run while it is flown; a CONDITION_DELAY holds back
    the ones after it, and those still waiting when the leg ends are skipped."""
    from sim_harness import fly, item, read_log

    start = MAP1.vehicles[0].start
    geo = [missions.to_geodetic(MAP1.geo, (start[0] + dx, start[1], start[2])) for dx in (2, 4)]
    items = [item(0, 16), item(1, 22, alt=0.0), item(2, 178, p2=5.0, frame=2),
             item(3, 16, *geo[0], frame=mavlink.MAV_FRAME_GLOBAL_INT),  # 20 m: 4 s at 5 m/s
             item(4, 112, p1=1.5, frame=2), item(5, 178, p2=10.0, frame=2),  # at 1.5 s: 10 m/s
             item(6, 112, p1=100.0, frame=2), item(7, 183, p1=9, p2=1500, frame=2),  # skipped
             item(8, 16, *geo[1], frame=mavlink.MAV_FRAME_GLOBAL_INT)]
    sim = sim_factory("--speedup", "40", vehicles=1)
    fly(sim.conns[0], items)
    assert reached_until_complete(sim.conns[0]) == [1, 3, 8]
    recs = read_log(sim)
    t = {r["event"]: r["t"] for r in recs if "event" in r}
    t_start = t["item_reached 1"]
    assert t["do 5 DO_CHANGE_SPEED 0 10 0 0"] == pytest.approx(t_start + 1.5, abs=0.021)
    assert not any(e.startswith("do 7 ") for e in t)  # its condition was never met
    # 1.5 s at 5 m/s (7.5 m), 12.5 m at 10 m/s, then 20 m at 10 m/s
    assert t["item_reached 3"] - t_start == pytest.approx(1.5 + 1.25, abs=0.021)
    assert t["item_reached 8"] - t["item_reached 3"] == pytest.approx(2.0, abs=1e-3)
