"""Geofences: the items gcs.fence makes from a map lie inside the obstacles (read back by the
simulator's own reader), round-trip through our simulator and MAVSDK's vehicle, and a vehicle
steered out of bounds, above FENCE_ALT_MAX or into a no-fly zone breaches once, with the kind
the ground station records, and does what FENCE_ACTION says. In-memory simulator (real
protocol code at both ends) unless a third-party peer is involved."""

from __future__ import annotations

import io
import json
import os
import threading
import time

import numpy as np
import pytest
from gcs_synthetic import make_plan
from memory_sim import memory_sim

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

from gcs.cli import Env
from gcs.cmd_plan_and_upload import Flown, _flight_verdict
from gcs.fence import (
    FENCE_POLYGON_EXCLUSION,
    FENCE_POLYGON_INCLUSION,
    FenceAction,
    alt_max,
    fence_items,
    grow,
    upload_fence,
)
from gcs.flight_report import analyse
from gcs.flight_telemetry import VehicleFlight, observe
from gcs.fly import fly
from gcs.link import VehicleLink
from gcs.mission_build import build_missions
from gcs.mission_protocol import MissionClient
from geometry.shapes import Ball
from missions import from_geodetic, load_map, to_geodetic
from missions.mavlink import Cmd, CopterMode, Frame, MissionItem, MissionType, deg_e7
from missions.world import World
from sim.fence import zones
from sim.protocol import Sensor

SPEEDUP = 200.0
BALLS = World(name="balls", lo=[0, 0, 0], hi=[10, 10, 10], radius=0.1,
              obstacles=(Ball(center=[5, 5, 5], radius=2.0), Ball(center=[2, 8, 3], radius=1.0)))


def _zones(world, items):
    """The simulator's reading of the items (frame GLOBAL_INT: z AMSL)."""
    return zones(items, lambda lat, lon, alt, frame: from_geodetic(world.geo, lat, lon, alt),
                 world.geo.scale)


@pytest.mark.parametrize("world", [load_map("map2"), load_map("rocks"), load_map("map2d"),
                                   BALLS], ids=lambda w: w.name)
def test_fences_lie_inside_the_obstacles_and_the_bounds_fence_holds_every_route(world):
    got = _zones(world, fence_items(world))
    inclusion = [z for z in got if z.kind == "inclusion"]
    exclusion = [z for z in got if z.kind == "exclusion"]
    assert len(inclusion) == 1 and len(exclusion) == len(world.obstacles)
    w3 = world.embedded()
    for v in w3.vehicles:  # starts and goals may lie on the bounds: inside the grown fence
        for p in (v.start, v.goal):
            assert inclusion[0].contains(np.asarray(p))
    rng = np.random.default_rng(0)
    for zone, obstacle in zip(exclusion, world.obstacles):
        lo = zone.ring.min(axis=0) if zone.ring is not None else zone.center - zone.radius
        hi = zone.ring.max(axis=0) if zone.ring is not None else zone.center + zone.radius
        zlo, zhi = zone.band if zone.band else (w3.lo[2], w3.hi[2])
        pts = rng.uniform([*lo, zlo], [*hi, zhi], size=(400, 3))
        inside = [p for p in pts if zone.contains(p)]
        assert len(inside) > 50
        for p in inside:  # inside the obstacle itself (up to the 1e-7 deg rounding of the
            # vertices, 0.6 mm here): a vehicle keeping its radius from it never enters
            assert obstacle.distance(p[:world.dim]) <= 1e-3, (obstacle, p)
    if world.name == "map2":  # routes pass over and under the walls: the bands must say so
        assert all(z.band is not None for z in exclusion)


def _wait(link, flight, world, until, timeout=20.0):
    """Observe the vehicle's messages (as the ground station records them) until `until(m)`."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = link.recv(0.05)
        if m is None:
            continue
        observe(flight, m, world, link)
        if until(m):
            return m
    raise AssertionError("timed out")


def _command(link, flight, world, command, *params, frame=Frame.GLOBAL_RELATIVE_ALT_INT,
             x=0, y=0, z=0.0):
    p = [float(v) for v in params] + [0.0] * (4 - len(params))
    link.send("COMMAND_INT", frame=frame, command=command, current=0, autocontinue=0,
              param1=p[0], param2=p[1], param3=p[2], param4=p[3], x=x, y=y, z=z)
    ack = _wait(link, flight, world, lambda m: m.get_type() == "COMMAND_ACK"
                and m.command == command)
    assert ack.result == 0, ack


def _goto(link, flight, world, xyz):
    home_z = world.vehicles[0].start[2]
    lat, lon, _ = to_geodetic(world.geo, xyz)
    _command(link, flight, world, Cmd.DO_REPOSITION, -1, x=deg_e7(lat), y=deg_e7(lon),
             z=float((xyz[2] - home_z) * world.geo.scale))


def _airborne(link, world, items, action, *, log_path=None):
    """Vehicle 1 of map2 with `items` as its fence, enabled with `action`, hovering 0.5 above
    its start in GUIDED; its VehicleFlight."""
    flight = VehicleFlight(id=1, name="vehicle 1", last_seq=0)
    link.wait_heartbeat(5)
    out = upload_fence(MissionClient(link), 1, items, action=action,
                       ceiling=alt_max(world, 1))
    assert out.ok, out
    _command(link, flight, world, Cmd.DO_SET_MODE, 1, CopterMode.GUIDED)
    _command(link, flight, world, Cmd.COMPONENT_ARM_DISARM, 1)
    _command(link, flight, world, Cmd.NAV_TAKEOFF, z=5.0)  # 0.5 map units
    _wait(link, flight, world, lambda m: m.get_type() == "GLOBAL_POSITION_INT"
          and m.relative_alt > 4900)
    return flight


def _follow(link, flight, world, seconds):
    """Observe for `seconds` of sim time."""
    t_end = flight.now + seconds
    _wait(link, flight, world, lambda m: m.get_type() == "GLOBAL_POSITION_INT"
          and flight.now >= t_end)


def test_out_of_bounds_brakes_once_and_reports_an_inclusion_breach(tmp_path):
    world = load_map("map2")
    log = tmp_path / "flight.jsonl"
    with memory_sim("map2", 1, speedup=SPEEDUP, log_path=str(log)) as (link,):
        flight = _airborne(link, world, fence_items(world), FenceAction.BRAKE)
        ok = _wait(link, flight, world, lambda m: m.get_type() == "SYS_STATUS")
        assert ok.onboard_control_sensors_enabled & Sensor.GEOFENCE
        assert ok.onboard_control_sensors_health & Sensor.GEOFENCE
        _goto(link, flight, world, (-2.0, 1.0, 5.5))  # west, out of the map
        _wait(link, flight, world, lambda m: m.get_type() == "HEARTBEAT"
              and m.custom_mode == CopterMode.BRAKE)
        status = _wait(link, flight, world, lambda m: m.get_type() == "FENCE_STATUS")
        bad = _wait(link, flight, world, lambda m: m.get_type() == "SYS_STATUS")
        _follow(link, flight, world, 3.0)
    assert (status.breach_status, status.breach_count, status.breach_type) == (1, 1, 3)
    assert not bad.onboard_control_sensors_health & Sensor.GEOFENCE
    assert [b.kind for b in flight.breaches] == ["inclusion"]
    assert "Polygon fence breached (inclusion 1)" in flight.breaches[0].text
    x = np.array([p[0] for p in flight.xyz])
    edge = world.lo[0] - grow(world)
    assert x.min() > edge - 0.05  # braked just past the fence, far from its target at -2
    assert abs(x[-1] - x[-10]) < 1e-9  # and holds there
    events = [json.loads(r).get("event", "") for r in log.read_text().splitlines()]
    assert sum("fence breach" in e for e in events) == 1


def test_above_the_ceiling_rtl_turns_home_and_reports_an_altitude_breach():
    world = load_map("map2")
    with memory_sim("map2", 1, speedup=SPEEDUP) as (link,):
        flight = _airborne(link, world, fence_items(world), FenceAction.RTL)
        _goto(link, flight, world, (2.0, 1.0, 5.5))
        _wait(link, flight, world, lambda m: m.get_type() == "GLOBAL_POSITION_INT"
              and flight.xyz[-1][0] > 1.99)
        _goto(link, flight, world, (2.0, 1.0, 8.0))  # up through the ceiling at 6.1
        _wait(link, flight, world, lambda m: m.get_type() == "HEARTBEAT"
              and m.custom_mode == CopterMode.RTL)
        _wait(link, flight, world, lambda m: m.get_type() == "GLOBAL_POSITION_INT"
              and flight.xyz[-1][0] < 1.0)  # heading home, x = 0
    assert [b.kind for b in flight.breaches] == ["altitude"]
    assert flight.breaches[0].text == "Max Alt fence breached"
    z = np.array([p[2] for p in flight.xyz])
    assert z.max() < world.hi[2] + grow(world) + 0.05  # turned at the ceiling, not at 8


def _square(world, command, lo, hi, band=None):
    ring = [(lo[0], lo[1]), (hi[0], lo[1]), (hi[0], hi[1]), (lo[0], hi[1])]
    bottom, top = (0.0, 0.0) if band is None else (world.geo.alt + band[0] * world.geo.scale,
                                                   world.geo.alt + band[1] * world.geo.scale)
    out = []
    for x, y in ring:
        lat, lon, _ = to_geodetic(world.geo, (x, y, 0))
        out.append(MissionItem(seq=len(out), frame=Frame.GLOBAL_INT, command=command,
                               param1=4, param2=bottom, x=deg_e7(lat), y=deg_e7(lon), z=top,
                               mission_type=MissionType.FENCE))
    return out


def test_a_no_fly_zone_counts_only_inside_its_altitude_band():
    """A hand-made exclusion fence over open space, 5.2-5.8 high: flown under, no breach;
    flown into, one exclusion breach and the vehicle brakes inside."""
    world = load_map("map2")
    items = _square(world, FENCE_POLYGON_INCLUSION, (-1, -1), (21, 6)) + [
        MissionItem(**{**it.fields(), "seq": 4 + it.seq}) for it in
        _square(world, FENCE_POLYGON_EXCLUSION, (1.5, 0.5), (2.5, 1.5), band=(5.2, 5.8))]
    with memory_sim("map2", 1, speedup=SPEEDUP) as (link,):
        flight = _airborne(link, world, items, FenceAction.BRAKE)
        for target in ((1.0, 1.0, 5.0), (2.0, 1.0, 5.0)):  # below the band, under the zone
            _goto(link, flight, world, target)
            _wait(link, flight, world, lambda m, x=target[0]: m.get_type() ==
                  "GLOBAL_POSITION_INT" and flight.xyz[-1][0] > x - 0.01)
        assert flight.breaches == []
        _goto(link, flight, world, (2.0, 1.0, 6.5))  # up into it
        _wait(link, flight, world, lambda m: m.get_type() == "HEARTBEAT"
              and m.custom_mode == CopterMode.BRAKE)
        _follow(link, flight, world, 2.0)
    assert [b.kind for b in flight.breaches] == ["exclusion"]
    assert "exclusion 1" in flight.breaches[0].text
    assert 5.2 < flight.xyz[-1][2] < 5.3  # braked just inside the band


def test_a_breach_in_flight_is_a_line_and_a_failed_flight(tmp_path):
    """plan-and-upload's flight verdict: a hand-made plan whose vehicle leaves the map (report
    only: it flies on to its goal) is reported with one breach line and exit status 1."""
    world = load_map("map2")
    v1 = world.vehicles[0]
    plan = make_plan(world, {1: [v1.start, (1.5, 1.0, 5.0), (1.5, -0.5, 5.0), (2.5, -0.5, 5.0),
                                 (2.5, 1.0, 5.0)]})
    ms = build_missions(world, plan)
    with memory_sim("map2", 1, speedup=SPEEDUP) as links:
        links[0].wait_heartbeat(5)
        client = MissionClient(links[0])
        client.upload_verified(links[0].dialect.mission(ms.missions[0].items))
        assert upload_fence(client, 1, fence_items(world), action=FenceAction.REPORT,
                            ceiling=alt_max(world, 1)).ok
        flight = fly(links, ms.missions, world.embedded())
    report = analyse(flight, ms, plan, world)
    err = io.StringIO()
    code = _flight_verdict(Flown(flight=flight, report=report), Env(stdout=io.StringIO(),
                                                                      stderr=err), quiet=True)
    lines = [ln for ln in err.getvalue().splitlines() if "FENCE BREACH" in ln]
    assert code == 1 and len(lines) == 1, err.getvalue()
    assert "uav1" in lines[0] and "(inclusion)" in lines[0]
    assert report.vehicles[0].reached_goal  # report only: it flew on


def _fence_store_2d(port: int, stop: threading.Event, stored: list) -> None:
    """A vehicle that keeps fences as ArduPilot's AC_PolyFence_loader does: command, param1,
    latitude, longitude; a download returns frame 0, param2 0, z 0. Real pymavlink, a thread."""
    v = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1,
                                   source_component=1, dialect="ardupilotmega")
    pending, count, beat = [], 0, 0.0
    while not stop.is_set():
        if time.monotonic() - beat > 0.2:
            v.mav.heartbeat_send(2, 3, 1, 0, 3)  # QUADROTOR, ARDUPILOTMEGA
            beat = time.monotonic()
        m = v.recv_match(blocking=True, timeout=0.05)
        if m is None or getattr(m, "mission_type", 1) != MissionType.FENCE:
            continue
        t = m.get_type()
        if t == "MISSION_COUNT":
            pending, count = [], m.count
            v.mav.mission_request_int_send(255, 190, 0, MissionType.FENCE)
        elif t == "MISSION_ITEM_INT" and m.seq == len(pending):
            pending.append((m.command, m.param1, m.x, m.y))
            if len(pending) < count:
                v.mav.mission_request_int_send(255, 190, len(pending), MissionType.FENCE)
            else:
                stored[:] = pending
                v.mav.mission_ack_send(255, 190, 0, MissionType.FENCE)
        elif t == "MISSION_REQUEST_LIST":
            v.mav.mission_count_send(255, 190, len(stored), MissionType.FENCE)
        elif t == "MISSION_REQUEST_INT" and m.seq < len(stored):
            c, p1, x, y = stored[m.seq]
            v.mav.mission_item_int_send(255, 190, m.seq, 0, c, 0, 0, p1, 0, 0, 0, x, y, 0,
                                        MissionType.FENCE)
        elif t == "MISSION_CLEAR_ALL":
            stored.clear()
            v.mav.mission_ack_send(255, 190, 0, MissionType.FENCE)
        elif t == "PARAM_SET":
            v.mav.param_value_send(m.param_id.encode(), m.param_value, m.param_type, 3, 0)
    v.close()


@pytest.mark.parametrize("name", ["map2", "map2d"])
def test_a_vehicle_that_drops_the_altitude_bands(name):
    """Map 2's walls need their bands: a 2D fence store would stop its routes, so the fence is
    cleared again with a warning. Map 2D has no bands: the 2D store holds all of it."""
    world = load_map(name)
    link = VehicleLink("udpin:127.0.0.1:0", sysid=1)
    stop, stored = threading.Event(), []
    peer = threading.Thread(target=_fence_store_2d, args=(link.local_port, stop, stored))
    peer.start()
    try:
        link.wait_heartbeat(5)
        out = upload_fence(MissionClient(link), 1, fence_items(world),
                           action=FenceAction.BRAKE, ceiling=alt_max(world, 1))
    finally:
        stop.set()
        peer.join()
        link.close()
    if name == "map2":
        assert not out.ok and out.error is None and "altitude bands" in out.warning
        assert stored == []
    else:
        assert out.ok, out
        assert len(stored) == len(fence_items(world))
