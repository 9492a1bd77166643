"""Re-planning in flight: cases of the issue-16 review (findings 1, 2, 3, 4, 12), in memory
(gcs.link.memory_pair, the real simulator in a thread playing the scenario, the real planner):
a simulator that dies mid-flight ends the flight (timed out), not a hang; an event that comes
while a re-plan is under way holds the vehicles it endangers at once; a held vehicle lost
before its re-plan resumes is not resumed; a slowed vehicle is re-planned at its speed once;
a crash is a warning line."""

import _thread
import copy
import functools
import io
import logging
import re
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from memory_sim import memory_sim

from gcs.dialect import CUSTOM
from gcs.flight_progress import Progress
from gcs.flight_report import analyse
from gcs.flight_telemetry import Flight, VehicleFlight, observe
from gcs.fly import fly, follow
from gcs.mission_build import build_missions
from gcs.mission_protocol import MissionClient, upload_all
from gcs.replanning import Replanner
from missions import load_map, load_scenario
from missions.mavlink import Cmd, CopterMode
from planner import plan_routes
from planner.checks import positions_at

GUARD = 60.0  # [s wall] a flight that hangs is interrupted (the test fails) after this


@functools.cache
def _map2():
    world = load_map("map2")
    plan = plan_routes(world, seed=0)
    return world, plan, build_missions(world, plan)


@pytest.fixture
def map2():
    """map2's plan and missions, planned once per process (not a module-scoped fixture: that
    made the module's flights one 28 s unit on one worker, tests/conftest.py); the missions
    copied for each test (a flight re-dates its missions' times in place)."""
    world, plan, ms = _map2()
    return world, plan, copy.deepcopy(ms)


def _upload(links, ms):
    for lk in links:
        lk.wait_heartbeat(5.0)
    assert all(o.ok for o in upload_all([MissionClient(lk) for lk in links],
                                        [lk.dialect.mission(m.items)
                                         for lk, m in zip(links, ms.missions)]))


def _fly(map2, tmp_path, scenario: str | None = None, *, speedup: float = 40, stop=None,
         watch=None, **fly_options):
    """map2's plan flown in memory with a Replanner: (flight, replanner, stdout, stderr).
    `scenario` (TOML) is played by the simulator and known to the gcs; `watch(replanner,
    links)` gives the flight's on_position callback. A flight that hangs is interrupted (as
    Ctrl-C would) after GUARD seconds."""
    world, plan, ms = map2
    path = None
    if scenario is not None:
        path = tmp_path / "scenario.toml"
        path.write_text(scenario)
    out, err = io.StringIO(), io.StringIO()
    with memory_sim("map2", speedup=speedup, stop=stop,
                    scenario=str(path) if path else None) as links:
        _upload(links, ms)
        replanner = Replanner(world, plan, ms, links, out=out, err=err,
                              scenario=load_scenario(path, world) if path else None)
        if watch is not None:
            fly_options["on_position"] = watch(replanner, links)
        timer = threading.Timer(GUARD, _thread.interrupt_main)
        timer.start()
        try:
            flight = fly(links, ms.missions, world.embedded(), replanner=replanner,
                         **fly_options)
        finally:
            timer.cancel()
    return flight, replanner, out.getvalue(), err.getvalue()


def test_a_simulator_that_dies_mid_flight_times_the_flight_out(map2, tmp_path, caplog):
    stop = threading.Event()

    def on_position(vid, t, xyz):
        if t > 3.0:
            stop.set()  # the simulator stops: every link falls silent

    with caplog.at_level(logging.WARNING, logger="gcs.fly"):
        flight, *_ = _fly(map2, tmp_path, speedup=20, stop=stop, stall_timeout=1.0,
                          on_position=on_position)
    assert not flight.aborted, "the flight hung until interrupted"
    assert flight.timed_out
    assert any("no position from" in r.getMessage() for r in caplog.records)
    assert not any(v.lost for v in flight.vehicles)  # everyone silent at once: nobody lost


TWO_POPUPS = """
[[events]]
at = 3.0
kind = "obstacle"
name = "west"
type = "box"
min = [5.6, 0.0, 0.0]
max = [6.0, 3.0, 6.0]
[[events]]
at = 4.0
kind = "obstacle"
name = "east"
type = "box"
min = [12.0, 3.6, 0.0]
max = [12.4, 5.0, 6.0]
"""


def test_an_event_during_a_replan_holds_the_vehicles_it_endangers_at_once(map2, tmp_path):
    """`west` (t=3 s) crosses vehicles 1 and 2: re-plan 1. `east` (t=4 s, while re-plan 1 is
    under way: at speedup 40 its planning is many seconds of flight) crosses vehicle 4, which is
    held at once, before re-plan 1 is done (review finding 1), not when it resumes. The gcs is
    told of `east` once re-plan 1 has begun (as an operator's command would; a gcs stalled
    past t=4 s would learn of both at once, and re-plan them together): any state of re-plan 1
    from holding its vehicles on. The flight is cut short (an operator's Ctrl-C) once vehicle 4
    is held (+2 s for the hold to be heard) or re-plan 1 is done, whichever comes first: no
    moment of the flight clock is assumed (under load the gcs's reaction takes seconds of
    flight at speedup 40). The Ctrl-C is raised by the watch itself on the main thread (the
    next position it hears there: while a re-plan uploads, the helper thread hears that
    re-plan's vehicles), not sent with _thread.interrupt_main, which the main thread takes
    wherever it then is: one full-suite run flew on to the end, not aborted (not reproduced
    in 24 runs; a KeyboardInterrupt raised in a finalizer or callback is dropped)."""

    def watch(replanner, links):
        [east] = [e for e in replanner.obstacles if e.name == "east"]
        replanner.obstacles = [e for e in replanner.obstacles if e is not east]
        told = []

        def on_position(vid, t, xyz):
            if replanner.job is not None and not told:
                told.append(t)
                replanner.obstacles.append(east)  # learnt at its time, now re-plan 1 is begun
            if not on_position.seen:
                on_position.done = on_position.done or bool(replanner.records)
                # held, commanded (vehicle 4 may be in `held` before that: marked to re-plan
                # for leaving late, under load)
                if on_position.held is None and any(
                        what == "held for a re-plan" for _, what in replanner.vehicles[4].events):
                    on_position.held = t
                on_position.seen = ((on_position.held is not None
                                     and t > on_position.held + 2.0)  # its hold heard
                                    or on_position.done or t > 40.0)
            if on_position.seen and not on_position.stopped \
                    and threading.current_thread() is threading.main_thread():
                on_position.stopped = True
                raise KeyboardInterrupt  # the operator's Ctrl-C

        on_position.seen = on_position.done = on_position.stopped = False
        on_position.held = None
        watch.on_position = on_position
        return on_position

    flight, _, out, err = _fly(map2, tmp_path, TWO_POPUPS, watch=watch)
    assert watch.on_position.stopped, out + err
    assert flight.aborted, out + err  # by the test
    assert not watch.on_position.done, ("re-plan 1 was done before vehicle 4 was held", out, err)
    v4 = next(v for v in flight.vehicles if v.id == 4)
    assert any(what == "held for a re-plan" for _, what in v4.events), (v4.events, out, err)
    assert re.search(r"obstacle east: vehicles ([\d, ]+, )?4(, [\d, ]+)? hold until re-plan 1 is"
                     " done", out), out


def test_a_vehicle_lost_while_its_replan_waits_to_resume_is_not_resumed(map2, tmp_path):
    """`west` (t=3 s) crosses vehicles 1 and 2: re-plan 1 holds them (and who else it needs);
    once its missions are verified and it waits to resume them, vehicle 2 lands by itself
    (still talking: the test commands LAND then, as a vehicle's own failsafe would): it is
    not sent the resume, the others fly on to their goals (review finding 2)."""
    world, _, ms = map2
    west = TWO_POPUPS.split("[[events]]\nat = 4.0")[0]
    landed = []

    def watch(replanner, links):
        def on_position(vid, t, xyz):
            job = replanner.resume
            if not landed and job is not None and 2 in job.held and 2 not in job.resumed:
                landed.append(t)
                links[1].command_long(Cmd.DO_SET_MODE, CUSTOM, CopterMode.LAND)
        return on_position

    flight, replanner, out, err = _fly(map2, tmp_path, west, watch=watch)
    assert landed, out + err  # it waited to resume vehicle 2
    assert replanner.records and 2 not in replanner.records[0].replanned, out + err
    v2 = next(v for v in flight.vehicles if v.id == 2)
    assert v2.lost and not any("resumed" in what for _, what in v2.events), (v2.events, out, err)
    report = analyse(flight, ms, replanner.flown_plan(), world)
    assert all(v.reached_goal for v in report.vehicles if v.id != 2), out + err
    assert report.separated, out + err


def test_a_slowed_vehicle_is_replanned_at_its_speed_once_whichever_detector_fires(map2, tmp_path):
    """Vehicle 1 flies at 0.2 x its speed from t=45 s (5.5 s before its goal: the rest takes
    27.5 s of flight so): it falls 0.05 behind its plan before three slow reports come, and
    is re-planned at the speed it shows, once; it reaches its goal (review finding 3: it was
    re-planned at the mission's speed again and again: at this speed it falls behind such a
    mission within a fraction of a second, so 27 s of flight would show it many times).
    (At 0.04 x, as before, the rest took two minutes of flight, two thirds of the test's CPU,
    for nothing more: it falls behind its plan at 0.96 x the mission's speed there, 0.8 x
    here, and is as slow as SLOW_SHARE says either way.) (From t=48 s, 2.5 s before its goal,
    the gcs had 80 ms of wall time at speedup 40 to see it slow before the mission's planned
    end: once under load it did not, and then stopped judging it 1 s after that end; it now
    judges a vehicle until it is done.)"""
    world, _, ms = map2
    flight, replanner, out, err = _fly(map2, tmp_path, '[[events]]\nat = 45.0\nkind = "slow"\n'
                                       'vehicle = 1\nfactor = 0.2\n')
    mine = [r for r in replanner.records if 1 in r.held]
    assert len(mine) == 1 and mine[0].ok and "vehicle 1 slowed to" in mine[0].cause, out + err
    report = analyse(flight, ms, replanner.flown_plan(), world)
    assert all(v.reached_goal for v in report.vehicles), out + err


def test_a_crash_is_a_warning_line_of_its_own(map2, tmp_path):
    """A sphere appears on vehicle 1 at t=20 s: it crashes (as it must); the gcs says so in a
    warning line of its own (review finding 12). The flight is cut short (an operator's
    Ctrl-C, raised on the main thread as in the tests above) once the gcs has said it: the
    rest of the flight (30 s of it) is not what the test is about."""
    [at] = positions_at(np.array([20.0]), *map2[1].vehicles[0].track)

    def watch(replanner, links):
        def on_position(vid, t, xyz):
            if not on_position.stopped and "vehicle 1 crashed at t=" in replanner.err.getvalue() \
                    and threading.current_thread() is threading.main_thread():
                on_position.stopped = True
                raise KeyboardInterrupt  # the operator's Ctrl-C

        on_position.stopped = False
        watch.on_position = on_position
        return on_position

    flight, _, out, err = _fly(map2, tmp_path, '[[events]]\nat = 20.0\nkind = "obstacle"\n'
                               'name = "wall"\ntype = "sphere"\nradius = 0.4\n'
                               f'center = [{at[0]:.3f}, {at[1]:.3f}, {at[2]:.3f}]\n',
                               watch=watch)
    assert next(v for v in flight.vehicles if v.id == 1).crashed
    assert "gcs: WARNING: vehicle 1 crashed at t=" in err, out + err
    assert watch.on_position.stopped and flight.aborted, out + err  # by the test


def test_a_vehicle_that_would_fly_into_a_held_one_is_held_with_it_at_once(map2, tmp_path):
    """Vehicle 5 follows vehicle 4 two seconds behind on the same route. Vehicle 4 slows to a
    half its speed at t=20 s and is held for a re-plan: vehicle 5 would reach it within a
    second or two of flight, long before any re-plan is done, so it is held with it at once
    (the map2-popup regression of the first fix: a held vehicle was run into by the one
    behind it, 0.204 apart, while the planner found that it had to re-plan that one too).
    The pair is 1.0 apart and closes at 0.25 a second once 4 slows: the gcs has about 1.6 s
    of flight to see it (0.2 s to fall the track tolerance behind, three reports) and hold
    both. That is 80 ms of wall time at speedup 20, which a loaded machine does not grant a
    process that runs the simulator and the gcs side by side: at load 3-9, 4 of 30 runs
    failed, the slowdown seen 2-16 s of flight late (the pair already 0.26-0.48 apart, no
    safe re-plan left; or vehicle 5 already past). At speedup 10 (160 ms) all 15 runs saw it
    within 0.5 s of flight and held both 0.9 or more apart. The flight is cut short (an
    operator's Ctrl-C, raised on the main thread as in the test above) once that re-plan's
    vehicles have left their hold points on their new missions: what the test is about is
    over, and the rest of the flight would double its wall time at this speedup."""
    world, _, ms = map2

    def watch(replanner, links):
        def on_position(vid, t, xyz):
            mine = [r for r in replanner.records if 4 in r.held]
            if mine and not on_position.stopped and not set(mine[0].held) & set(
                    replanner.departing) and threading.current_thread() is threading.main_thread():
                on_position.stopped = True
                raise KeyboardInterrupt  # the operator's Ctrl-C

        on_position.stopped = False
        watch.on_position = on_position
        return on_position

    flight, replanner, out, err = _fly(map2, tmp_path, '[[events]]\nat = 20.0\nkind = "slow"\n'
                                       'vehicle = 4\nfactor = 0.5\n', speedup=10, watch=watch)
    first = next(r for r in replanner.records if 4 in r.held)
    assert 5 in first.held, out + err
    assert first.ok and first.replanned == first.held, out + err
    assert watch.on_position.stopped and flight.aborted, out + err  # by the test
    for vid in first.held:  # both left on their new missions
        assert "resumed on its new mission" in [w for _, w in flight.vehicles[vid - 1].events]
    report = analyse(flight, ms, replanner.flown_plan(), world)
    assert report.separated, out + err
    assert not any(v.crashed for v in report.vehicles), out + err


def test_a_vehicle_flying_at_its_speed_off_its_timeline_is_re_timed_not_re_planned(map2, tmp_path):
    """At t=10 s the gcs's timeline of vehicle 3 is put 0.3 s late (as a hold, a resume or a
    departure dated a little wrong would): vehicle 3, flying its mission at its speed, is
    0.15 ahead of where the gcs expects it. Its mission is re-timed from where it is (still
    safe), not re-planned: no re-plan, no hold, everyone at the goal (the false alarms of
    review 16: one run re-planned vehicle 1 47 times, another held vehicle 2 for good)."""
    world, _, ms = map2
    shifted = []

    def watch(replanner, links):
        def on_position(vid, t, xyz):
            if not shifted and replanner.synced and replanner.clock > 10.0:
                shifted.append(t)
                m = replanner.missions[3]
                replanner.missions[3] = replace(m, t=m.t + 0.3)
        return on_position

    flight, replanner, out, err = _fly(map2, tmp_path, watch=watch)
    assert shifted
    assert not replanner.records, out + err
    assert "vehicle 3 is 0.1" in out and "its mission re-timed from where it is" in out, out
    v3 = next(v for v in flight.vehicles if v.id == 3)
    assert not any(what == "held for a re-plan" for _, what in v3.events)
    report = analyse(flight, ms, replanner.flown_plan(), world)
    assert all(v.reached_goal for v in report.vehicles), out + err


def test_missions_verified_after_their_departure_leave_later_together(map2, tmp_path):
    """The first re-plan's missions are held back (checked late, then uploaded for real) until
    they should have left: all five vehicles hold, so they leave later together (nothing
    changes among them), in the first attempt: not re-planned again and again (each attempt
    the same lateness) until held for good. They are held back before the links are handed
    over to the upload: the main loop reads everyone meanwhile, as the upload thread does
    during a slow upload. (Held back inside the upload, with nobody reading the links, the
    backlog read afterwards put the gcs's clock back by most of the pause: 1 of 4 runs found
    the missions in time, in a fresh clone's suite too.)"""
    world, _, ms = map2
    popup = (Path(__file__).parents[2] / "missions/scenarios/map2-popup.toml").read_text()
    popup = popup.replace("at = 8.0", "at = 6.0")  # (held at 8 s vehicle 4 stood where the
    # planner's grid search finds no way out: "its goal is unreachable", held for good)
    late = []

    def watch(replanner, links):
        check = replanner._check

        def check_late(job, new):
            if job.number == 1 and not late:
                leave = min(m.departure_delay for m in new.values())
                late.append(leave)
                while replanner.clock < leave + 1.0:  # the clock heard, a lower bound
                    time.sleep(0.01)
            return check(job, new)

        replanner._check = check_late
        return lambda vid, t, xyz: None

    flight, replanner, out, err = _fly(map2, tmp_path, popup, speedup=20, watch=watch)
    assert late, out + err
    [first, *_] = replanner.records
    assert first.ok and first.attempts == 1 and first.replanned == (1, 2, 3, 4, 5), out + err
    assert first.resume_at > late[0]
    report = analyse(flight, ms, replanner.flown_plan(), world)
    assert report.separated and all(v.reached_goal for v in report.vehicles), out + err


def test_a_flight_that_has_re_planned_still_times_out_long_after_its_planned_end():
    """gcs.fly.follow ends a flight still under way 1.5 x its planned end + 10 s after the
    start (timed out), also once a re-plan has been under way: the replanner's end is unknown
    (inf) meanwhile, and follow kept it, so such a flight never timed out (one test flew 6330
    s of flight until killed). A stand-in replanner: a re-plan under way for its first steps,
    then none; nobody ever finishes (it gives up itself after 60 s of flight, so that the
    flight ends, not timed out, where follow would fly on for ever)."""
    world = load_map("map2")

    class Replanning:
        idle = True
        steps = 0

        def step(self):
            self.steps += 1

        @property
        def duration(self):
            return np.inf if self.steps < 5 else 2.0  # [s flight]

        @property
        def last_heard(self):
            return time.monotonic()

        def is_busy(self, sysid):
            return False

        def finished(self, v):
            return v.now > 60.0

    with memory_sim("map2", vehicles=1, speedup=100) as links:
        links[0].wait_heartbeat(5.0)
        v = VehicleFlight(id=1, name="uav1", last_seq=1)
        flight = Flight(vehicles=[v], t0=0.0)
        follow(links, flight, lambda lk, m: observe(v, m, world.embedded(), lk), duration=2.0,
               stall_timeout=5.0, progress=Progress(None), replanner=Replanning())
    assert flight.timed_out
    assert 1.5 * 2.0 + 10.0 < flight.now - flight.t0 < 60.0
