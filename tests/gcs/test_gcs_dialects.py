"""The ground station speaks each vehicle's dialect: map 2 flown on the simulator's PX4
personality (missions without a home item, AUTO.MISSION to start), and the mission that a PX4
vehicle stores starts with the takeoff, not a home item."""

from __future__ import annotations

import io

from gcs_simproc import map2_missions
from sim_process import listening_sim

from gcs.cli import Env, main
from gcs.link import VehicleLink
from gcs.mission_protocol import MissionClient
from missions.mavlink import Cmd


def test_px4_vehicle_stores_the_mission_without_home():
    items = map2_missions()[1].missions[0].items
    with listening_sim("map2", 1, "--autopilot", "px4") as urls:  # sim serve in a thread
        link = VehicleLink(urls[0], sysid=1)
        try:
            link.wait_heartbeat(10)
            assert link.dialect.name == "PX4"
            client = MissionClient(link)
            client.upload_verified(link.dialect.mission(items))
            got = client.download()
        finally:
            link.close()
    assert len(got) == len(items) - 1
    assert got[0].command == Cmd.NAV_TAKEOFF and got[0].seq == 0
    assert [it.command for it in got] == [it.command for it in items[1:]]


def test_map2_flies_on_the_px4_personality():
    out, err = io.StringIO(), io.StringIO()
    code = main(["plan-and-upload", "--map", "map2", "--fly", "--no-rrd", "--speedup", "300",
                 "--sim-args", "--autopilot px4"], Env(stdout=out, stderr=err))
    assert code == 0, err.getvalue()
    text = out.getvalue()
    assert "uploaded and verified 5 of 5 missions" in text
    rows = [ln.split() for ln in text.splitlines() if ln[:3].strip().isdigit()
            and len(ln.split()) == 8]
    goals = [r[1] for r in rows if r[1] in ("yes", "NO", "CRASH")]
    assert goals == ["yes"] * 5, text
    sep = [ln for ln in text.splitlines() if ln.startswith("min pairwise separation flown")]
    assert len(sep) == 1 and sep[0].endswith(": ok"), text
