"""The mission protocol client: against the real simulator in this process over in-memory
links (concurrent verified upload, also on a lossy, duplicating, reordering link; download;
clear; result codes turned into messages; cancel), and end to end over real UDP against the
real simulator process (an unreachable vehicle, MAVLink 2 signing, an exported QGC plan)."""

import io
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import pytest
from gcs_simproc import map2_missions
from memory_sim import memory_sim
from ports import HeldPorts
from sim_process import listening_sim

from gcs.cli import Env, main
from gcs.embedded_sim import EmbeddedSim
from gcs.export import to_waypoints
from gcs.link import MEMORY, LinkError, VehicleLink, memory_pair
from gcs.mission_protocol import (
    MissionClient,
    MissionError,
    MissionResult,
    Timeouts,
    compare_items,
    upload_all,
)
from missions.mavlink import Cmd, MissionType
from sim.faults import FaultConfig


@pytest.fixture(scope="module")
def missions():
    return map2_missions()[1]


@pytest.mark.parametrize("faults", [FaultConfig(), FaultConfig(loss=0.1, duplicate=0.1,
                                                              reorder=0.1)],
                         ids=["clean", "lossy"])
def test_five_vehicles_upload_concurrently_and_verify(missions, faults):
    with memory_sim("map2", seed=7, faults=faults) as links:
        for lk in links:
            lk.wait_heartbeat(10)
        # on the lossy link each lost reply costs a re-send timer: capped at 0.3 s (a count,
        # a list) and 0.1 s (an item) instead of the spec's 1.5 and 0.25 s (the measured
        # round trip brings them lower still once known)
        timeouts = Timeouts(timeout=0.3, item_timeout=0.1) if faults.active else Timeouts()
        events = []  # ("start" | "end", vehicle), in the order they happen

        class Client(MissionClient):
            def upload_verified(self, items):
                events.append(("start", self.vehicle))
                try:
                    return super().upload_verified(items)
                finally:
                    events.append(("end", self.vehicle))

        clients = [Client(lk, timeouts) for lk in links]
        out = upload_all(clients, [m.items for m in missions.missions])
        assert all(o.ok for o in out), [str(o.error) for o in out if not o.ok]
        # concurrently: transfers overlapped, one began before another ended (one after the
        # other, at most one would be under way at any moment); an order of events, not a wall
        # time. (Not all five at once: a clean transfer can end before a busy machine starts
        # the fifth thread.)
        under_way = [sum(+1 if kind == "start" else -1 for kind, _ in events[:k + 1])
                     for k in range(len(events))]
        assert max(under_way) >= 2, events
        assert sorted(v for kind, v in events if kind == "end") == \
            [f"vehicle {i}" for i in range(1, 6)]
        # read back once more, independently of upload_verified (one thread per vehicle)
        with ThreadPoolExecutor(len(clients)) as pool:
            back = list(pool.map(MissionClient.download, clients))
        for m, got in zip(missions.missions, back, strict=True):
            assert compare_items(m.items, got) == []
        if faults.active:
            assert sum(o.stats.resends for o in out) > 0


def test_each_vehicle_gets_its_fence_as_soon_as_its_own_mission_is_verified(monkeypatch):
    """plan-and-upload's upload (gcs.cmd_plan_and_upload._upload): a vehicle's fence does not
    wait for the other vehicles' missions. Vehicle 1's mission upload is held until vehicle
    2's fence upload has begun (waiting for the missions first, it never would: the hold
    would run out); every vehicle's fence begins only after its own mission is verified."""
    from gcs.cmd_plan_and_upload import Planned, Settings, _upload, _Vehicles
    from gcs.fence import FenceAction

    world, ms = map2_missions()
    events = []  # (what, vehicle id), in the order they happen
    lock = threading.Lock()
    fence_of_2 = threading.Event()
    held = []  # did vehicle 1's hold end because vehicle 2's fence began?
    plain = MissionClient.upload_verified

    def upload_verified(self, items, mission_type=MissionType.MISSION):
        vid, what = self.link.sysid, MissionType(mission_type).name.lower()
        with lock:
            events.append((f"{what} start", vid))
        if mission_type == MissionType.FENCE and vid == 2:
            fence_of_2.set()
        if mission_type == MissionType.MISSION and vid == 1:
            held.append(fence_of_2.wait(30))  # only a failure waits this long
        got = plain(self, items, mission_type)
        with lock:
            events.append((f"{what} verified", vid))
        return got

    monkeypatch.setattr(MissionClient, "upload_verified", upload_verified)
    with memory_sim("map2") as links:
        vehicles = _Vehicles()
        vehicles.links = {lk.sysid: lk for lk in links}
        for lk in links:
            lk.wait_heartbeat(10)
        settings = Settings(timeouts=Timeouts(), key=None, sim_extra=[], urls=[],
                            fence=FenceAction.BRAKE)
        ids = [m.id for m in ms.missions]
        out = _upload(vehicles, Planned(world=world, plan=None, missions=ms), settings, ids)
    assert held == [True], events
    assert out.verified == 5 and out.fenced == 5 and not out.warnings, out
    assert events.index(("fence start", 2)) < events.index(("mission verified", 1)), events
    for vid in ids:  # a fence only once the vehicle's own mission is verified
        assert events.index(("mission verified", vid)) < events.index(("fence start", vid))
        assert ("fence verified", vid) in events


def test_clear_then_download_gives_only_home_and_errors_name_vehicle_and_item(missions):
    with memory_sim("map2", 1) as links:
        links[0].wait_heartbeat(10)
        c = MissionClient(links[0])
        c.upload_verified(missions.missions[0].items)
        c.clear()
        assert len(c.download()) == 1  # item 0, home, always remains
        bad = list(missions.missions[0].items)
        bad[5] = type(bad[5])(**{**bad[5].fields(), "command": 31999})
        with pytest.raises(MissionError) as e:
            c.upload(bad)
        assert e.value.result == MissionResult.UNSUPPORTED
        msg = str(e.value)
        assert msg.startswith("vehicle 1: mission upload failed at item 5")
        assert "command" in msg and "remove the item" in msg


def test_unreachable_vehicle_fails_clearly_within_timeout_while_others_complete():
    with listening_sim("map2", 4) as urls:
        out, err = io.StringIO(), io.StringIO()
        argv = ["plan-and-upload", "--map", "map2", "--quiet", "--no-rrd", "--timeout", "1"]
        for url in [*urls, "udpin:127.0.0.1:0"]:  # nobody sends to vehicle 5's port
            argv += ["--connect", url]
        code = main(argv, Env(stdout=out, stderr=err))
    assert code == 1
    errors = err.getvalue()
    assert "vehicle 5: no HEARTBEAT" in errors and "within 1 s" in errors
    assert "failed vehicles: 5" in errors
    assert "vehicle 1" not in errors.replace("vehicles: 5", "")  # the four others completed
    # (no bound on the wall time: planning alone takes 2 s to minutes, with a cold numba cache)


def test_upload_to_a_silent_vehicle_times_out_with_advice():
    link = VehicleLink("udpin:127.0.0.1:0", sysid=1)  # nobody sends to it
    try:
        with pytest.raises(LinkError, match="no HEARTBEAT .* within 0.2 s"):
            link.wait_heartbeat(0.2)
    finally:
        link.close()


@pytest.fixture()
def key_file(tmp_path):
    p = tmp_path / "key.bin"
    p.write_bytes(bytes(range(32)))
    return p


def test_signing_both_ends_works_and_an_unsigned_gcs_is_refused(tmp_path, key_file, missions):
    items = missions.missions[0].items
    wp = tmp_path / "uav1.waypoints"
    wp.write_text(to_waypoints(items))
    held = HeldPorts(1)  # udpin: an unsigned ground station still hears the signed vehicle
    with EmbeddedSim("map2", held.ports, speedup=10, signing_key=str(key_file)):
        base = ["upload", str(wp), "--connect", f"udpin:127.0.0.1:{held.ports[0]}", "--sysid",
                "1"]
        out, err = io.StringIO(), io.StringIO()
        held.release()  # main() binds it next
        assert main([*base, "--signing-key", str(key_file)], Env(stdout=out, stderr=err)) == 0
        assert "uploaded and verified" in out.getvalue()
        # without the key: the vehicle drops everything we send
        out, err = io.StringIO(), io.StringIO()
        fast = ["--reply-timeout", "0.3", "--transfer-timeout", "0.5"]
        assert main([*base, *fast], Env(stdout=out, stderr=err)) == 1
        assert "vehicle 1: mission upload failed" in err.getvalue()
        assert "TIMEOUT" in err.getvalue() and "--signing-key" in err.getvalue()
        # a wrong key: its packets fail our signature check
        wrong = tmp_path / "wrong.key"
        wrong.write_text("not the key")
        out, err = io.StringIO(), io.StringIO()
        # (0.5 s: five of the vehicle's HEARTBEATs at 10x, each failing our check)
        code = main([*base, *fast, "--timeout", "0.5", "--signing-key", str(wrong)],
                    Env(stdout=out, stderr=err))
        assert code == 1 and "bad signature" in err.getvalue()


def test_takeoff_and_speed_items_are_what_the_vehicle_stores(missions):
    m = missions.missions[0]
    assert [it.command for it in m.items[:3]] == [
        Cmd.NAV_WAYPOINT, Cmd.NAV_TAKEOFF, Cmd.DO_CHANGE_SPEED]
    with memory_sim("map2", 1) as links:
        links[0].wait_heartbeat(10)
        got = MissionClient(links[0], Timeouts()).upload_verified(m.items)
        assert got[2].param2 == m.items[2].param2


def test_exported_qgc_plan_uploads_and_verifies(tmp_path, missions):
    import json

    from gcs.export import to_qgc_plan

    items = missions.missions[2].items
    path = tmp_path / "uav3.plan"
    path.write_text(json.dumps(to_qgc_plan(items, cruise_speed=5.0)))
    with listening_sim("map2", 1) as urls:
        out, err = io.StringIO(), io.StringIO()
        code = main(["upload", str(path), "--connect", urls[0]], Env(stdout=out, stderr=err))
    assert code == 0, err.getvalue()
    assert f"vehicle 1: uploaded and verified {len(items)} items" in out.getvalue()


def test_cancel_stops_a_transfer_to_a_silent_vehicle():
    """A transfer cancelled from another thread ends with CANCELLED, long before the
    no-progress limit would end it."""
    import threading

    from gcs.mission_protocol import MissionError, MissionResult

    ours, silent = memory_pair()  # nothing reads the other end
    link = VehicleLink(MEMORY, sysid=1, sock=ours)
    client = MissionClient(link, Timeouts(no_progress=60.0))
    errors = []

    def upload():
        try:
            client.upload(map2_missions()[1].missions[0].items)
        except MissionError as e:
            errors.append(e)

    t = threading.Thread(target=upload)
    t.start()
    time.sleep(0.2)
    client.cancel()
    t.join(5.0)
    link.close()
    silent.close()
    assert not t.is_alive()
    assert len(errors) == 1 and errors[0].result == MissionResult.CANCELLED
    assert "stopped" in str(errors[0])
