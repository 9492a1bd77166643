"""The plan-only recording of a 2D map (`gcs plan --map map2d`), read back as a reviewer's
viewer would: its clock, framing, verdict and convergence; and one picture of it rendered
in Rerun's web viewer (headless Chromium, where it is installed)."""

import io
import subprocess
from pathlib import Path

import numpy as np
import pytest
import recording_picture
import rerun_peer

from gcs.cli import Env, ExitStatus, main
from gcs.recording import pale, vehicle_color


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    d = tmp_path_factory.mktemp("rec")
    return d, *recording_picture.plan_map2d(d)


def test_plan_recording_has_one_clock_the_verdict_and_the_final_cost(planned):
    d, out, plan = planned
    rec = rerun_peer.read(d / "p.rrd")
    v = plan["vehicles"][0]
    arrival = v["trajectory"]["t"][-1]
    ghost = [t / 1e9 for t in rerun_peer.timeline(rec["/world/uav1/planned"], "flight_time")]
    assert ghost[0] == 0.0 and arrival <= ghost[-1] <= 1.05 * arrival + 1.0
    xyz = np.array(rerun_peer.values(rec["/world/uav1/planned"], "Points3D:positions"))
    assert np.linalg.norm(xyz[0, :2] - v["start"]) < 1e-6
    assert np.linalg.norm(xyz[-1, :2] - v["goal"]) < 1e-3
    for chunks in rec.values():
        for c in chunks:
            assert not {"plan_time", "sim_time", "log_time"} & set(c)
    conv = rerun_peer.values(rec["/convergence/uav1"], "Scalars:scalars")
    table_cost = float(next(ln.split()[1] for ln in out.splitlines() if ln.split()[:1] == ["1"]))
    assert conv[-1] == pytest.approx(table_cost, abs=5e-4)  # the printed cost, after polish
    assert "/convergence_plot/uav1" in rec
    summary = rerun_peer.values(rec["/summary"], "TextDocument:text")[0]
    assert summary.startswith("# map2d plan: all 2 checks passed")
    assert "| plan: collision-free | 1 of 1 | all | pass |" in summary
    dots = rerun_peer.values(rec["/world/uav1/trajectory"], "Points3D:colors")[0]
    assert ((dots >> 24) & 255, (dots >> 16) & 255, (dots >> 8) & 255) == pale(vehicle_color(1))
    labels = rerun_peer.values(rec["/world/labels"], "Points3D:labels")
    assert sorted(labels) == ["G1", "S1"]


def test_2d_map_opens_top_down_on_the_route_without_a_separation_panel(planned):
    d, _, plan = planned
    bp = rerun_peer.read(d / "p.rrd", blueprint=True)
    eye = next(c for p, c in bp.items() if p.endswith("/EyeControls3D"))
    pos = np.array(rerun_peer.values(eye, "EyeControls3D:position")[0])
    target = np.array(rerun_peer.values(eye, "EyeControls3D:look_target")[0])
    look = (target - pos) / np.linalg.norm(target - pos)
    assert look[2] < -0.99  # straight down
    route = np.array(plan["vehicles"][0]["trajectory"]["xyz"])
    assert np.all(np.abs(target[:2] - (route.min(axis=0) + route.max(axis=0)) / 2) < 1e-6)
    names = [n for c in bp.values() for n in rerun_peer.values(c, "ViewBlueprint:display_name")]
    assert "verdict" in names and "clearance to obstacles vs vehicle radius" in names
    assert not any(n.startswith("separation") for n in names)  # one vehicle
    rec = rerun_peer.read(d / "p.rrd")
    tops = [max(p[2] for p in rerun_peer.values(c, "Mesh3D:vertex_positions"))
            for p, c in rec.items() if p.startswith("/world/obstacles/")]
    assert tops and max(tops) < 1.0  # below the flight altitude of map2d


@pytest.mark.skipif(not recording_picture.available(),
                    reason="needs Chromium and Pillow")
def test_the_recording_renders_to_a_picture_that_is_not_blank(planned, tmp_path):
    # under xdist the picture of the same `gcs plan --map map2d` renders in the background
    # while the other tests run (tests/peers/recording_picture.py); this test runs last
    pytest.importorskip("PIL.Image")
    code, err, png = recording_picture.result(planned[0] / "p.rrd", tmp_path / "shot.png")
    assert code == 0, err
    shown = recording_picture.parts(png)
    assert shown["colours"] > 500, shown  # not one flat colour
    assert shown["route"] > 400, shown  # the planned route's dots in the 3D view (783 px)
    assert shown["clearance"] > 500, shown  # its clearance's line in the plot (~1900 px)


def test_live_view_without_a_viewer_is_one_line_before_planning(tmp_path):
    import socket

    from ports import HeldPorts

    with HeldPorts(1, socket.SOCK_STREAM) as held:  # bound, not listening: refused
        url = f"rerun+http://127.0.0.1:{held.ports[0]}/proxy"
        out, err = io.StringIO(), io.StringIO()
        code = main(["plan-and-upload", "--map", "map2d", "--rerun-connect", url, "--rrd",
                     str(tmp_path / "f.rrd")], Env(stdout=out, stderr=err))
    assert code == ExitStatus.ERROR
    assert err.getvalue().splitlines() == [
        f"gcs: error: cannot start the live view: no Rerun viewer at {url} (Connection"
        f" refused); start one with `rerun --port {url.split(':')[-1].split('/')[0]}`"]
    assert "planning" not in out.getvalue() and not (tmp_path / "f.rrd").exists()


def test_rerun_serve_serves_the_web_viewer_until_ctrl_c(tmp_path):
    import os
    import signal
    import socket
    import sys
    import urllib.request

    from ports import HeldPorts

    held = HeldPorts(1, socket.SOCK_STREAM)
    port = held.ports[0]
    root = Path(__file__).resolve().parents[2]
    held.release()  # the command's web viewer binds it
    p = subprocess.Popen([sys.executable, "-m", "gcs", "plan-and-upload", "--map", "map2d",
                          "--quiet", "--rrd", str(tmp_path / "f.rrd"), "--rerun-serve",
                          str(port)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         cwd=tmp_path, env=dict(os.environ, PYTHONPATH=str(root)))
    try:
        lines = []
        while not any(ln.startswith("serving the recording at") for ln in lines):
            line = p.stdout.readline()
            assert line, p.stderr.read()
            lines.append(line)
        url = lines[0].split()[-1]
        assert url.startswith(f"http://127.0.0.1:{port}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A")
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10) as page:
            assert page.status == 200 and b"<html" in page.read(2000).lower()
        assert (tmp_path / "f.rrd").exists()  # the file is written before serving
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=20)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 0, err
    with socket.socket() as s:  # the web viewer stopped with the command
        assert s.connect_ex(("127.0.0.1", port)) != 0


def test_preloading_rerun_collects_no_garbage_and_leaves_the_collector_as_it_was(monkeypatch):
    """gcs.recording.preload imports rerun with the collector off (its objects live to the
    end), then puts it back as it was: on in a program, off where a caller has it off."""
    import builtins
    import gc

    from gcs import recording

    seen = []
    real = builtins.__import__

    def spy(name, *args, **kw):
        if name.startswith("rerun"):
            seen.append(gc.isenabled())
        return real(name, *args, **kw)

    monkeypatch.setattr(builtins, "__import__", spy)
    assert gc.isenabled()
    recording.preload()
    assert gc.isenabled() and seen and not any(seen)
    gc.disable()
    try:
        recording.preload()
        assert not gc.isenabled()
    finally:
        gc.enable()
