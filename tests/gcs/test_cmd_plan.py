"""`gcs plan` in-process: the table, the plan file and the Rerun recording read back; and as
the program, whose recording a second process writes."""

import io
import json
import os
import signal
import subprocess
import sys
import uuid
from pathlib import Path

import pytest

from gcs.cli import Env, ExitStatus, main


def run(argv):
    out, err = io.StringIO(), io.StringIO()
    code = main(argv, Env(stdout=out, stderr=err))
    return code, out.getvalue(), err.getvalue()


def entities(path):
    from rerun.chunk import RrdReader

    found = {}
    for chunk in RrdReader(str(path)).stream():
        batch = chunk.to_record_batch()
        found.setdefault(str(chunk.entity_path), []).append(batch)
    return found


def column(batches, name):
    values = []
    for b in batches:
        if name in b.schema.names:
            for row in b.column(name).to_pylist():
                values.extend(row if isinstance(row, list) else [row])
    return values


def test_plan_map2_writes_table_plan_and_recording(tmp_path):
    plan_file, rrd = tmp_path / "p.json", tmp_path / "p.rrd"
    code, out, err = run(["plan", "--map", "map2", "--seed", "3", "--out", str(plan_file),
                          "--rrd", str(rrd)])
    assert code == ExitStatus.OK, err
    lines = out.splitlines()
    assert lines[0].split()[:4] == ["uav", "cost", "fuel", "diverg"]
    assert sum(1 for line in lines if line.strip().endswith("yes")) == 5
    assert "min pairwise separation" in out and ": ok" in out
    assert "planning map2" in err and "vehicle 3:" in err

    doc = json.loads(plan_file.read_text())
    assert doc["map"] == "map2" and [v["id"] for v in doc["vehicles"]] == [1, 2, 3, 4, 5]
    v1 = doc["vehicles"][0]
    assert v1["waypoints"][0] == v1["start"] == [0, 1, 5]
    assert v1["waypoints"][-1] == v1["goal"]
    assert len(v1["trajectory"]["t"]) == len(v1["trajectory"]["xyz"])

    ents = entities(rrd)
    for i in range(1, 6):
        assert f"/world/uav{i}/trajectory" in ents and f"/world/uav{i}/route" in ents
        conv = column(ents[f"/convergence/uav{i}"], "Scalars:scalars")
        assert len(conv) == 40 and all(a >= b for a, b in zip(conv, conv[1:]))  # best so far
        clear = column(ents[f"/checks/clearance/uav{i}"], "Scalars:scalars")
        assert min(clear) >= 0.1 - 1e-6  # the vehicle radius
    sep = column(ents["/checks/separation"], "Scalars:scalars")
    assert min(sep) == pytest.approx(doc["min_separation"], abs=0.05)
    assert "/world/obstacles/boxes" in ents
    assert column(ents["/world/violations"], "Points3D:positions") == []


def test_quiet_and_2d_map(tmp_path):
    code, out, err = run(["plan", "--map", "map2d", "--quiet", "--out", str(tmp_path / "a.json"),
                          "--rrd", str(tmp_path / "a.rrd")])
    assert code == ExitStatus.OK and out == "" and err == ""
    assert (tmp_path / "a.rrd").stat().st_size > 0


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--map", "nosuch"], "unknown map name"),
        (["--map", "map2", "--pop", "0"], "--pop must be at least 1"),
        (["--map", "map2", "--algorithm", "xyz"], "invalid choice"),
        (["--map", "tests/fixtures/map4_paper.toml"], "vehicle 2 start (3, 2, 5) is inside obstacle 2"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, argv, message):
    code, out, err = run(["plan", *argv, "--out", str(tmp_path / "x.json")])
    assert code == ExitStatus.BAD_INPUT
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "x.json").exists()


# --- the program: its recording is written by a forked process (gcs.recording_writer)

ROOT = Path(__file__).resolve().parents[2]  # this checkout, not whichever is installed


def marked(marker):
    """Processes whose environment holds `marker` (the program and its recording writer)."""
    found = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            if marker.encode() in Path(f"/proc/{pid}/environ").read_bytes():
                found.append(int(pid))
        except OSError:
            pass  # gone meanwhile, or not ours
    return found


def program(tmp_path, *args):
    marker = f"SALPGCS_TEST_MARK={uuid.uuid4().hex}"
    env = dict(os.environ, PYTHONUNBUFFERED="1", PYTHONPATH=str(ROOT),
               SALPGCS_TEST_MARK=marker.partition("=")[2])
    argv = [sys.executable, "-m", "gcs", "plan", *args, "--out", str(tmp_path / "p.json"),
            "--rrd", str(tmp_path / "p.rrd")]
    return marker, subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                    text=True, cwd=tmp_path, env=env)


def comparable(path):
    """What a viewer shows of a recording, in a form two recordings of the same plan can be
    compared in: each chunk's columns (recording and blueprint), with the clock times, the
    blueprint's random ids and the summary's planning time left out."""
    import re
    import warnings

    import rerun_peer
    from rerun.error_utils import RerunWarning

    with warnings.catch_warnings():
        warnings.simplefilter("error", RerunWarning)  # e.g. "RRD file has no footer"
        stores = [rerun_peer.read(path), rerun_peer.read(path, blueprint=True)]
    some_id = re.compile(r"[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}")
    rows = []
    for store in stores:
        for entity, chunks in store.items():
            for c in chunks:
                c = {k: v for k, v in c.items() if k not in (
                    "log_time", "RecordingInfo:start_time", "ViewportBlueprint:root_container")}
                rows.append(some_id.sub("ID", repr((entity, sorted(c.items())))))
    return sorted(re.sub(r"seed 0, [0-9.]+ s\)", "seed 0, T s)", r) for r in rows)


def test_the_program_writes_the_recording_and_leaves_no_process(tmp_path):
    marker, p = program(tmp_path, "--map", "map2d", "--pop", "4", "--iters", "3")
    out, err = p.communicate(timeout=120)
    assert p.returncode == ExitStatus.OK, err
    assert f"recording {tmp_path / 'p.rrd'}" in out
    ents = entities(tmp_path / "p.rrd")
    assert "/world/uav1/trajectory" in ents and "/summary" in ents
    assert len(column(ents["/convergence/uav1"], "Scalars:scalars")) == 3
    assert json.loads((tmp_path / "p.json").read_text())["map"] == "map2d"
    assert marked(marker) == []
    assert sorted(f.name for f in tmp_path.iterdir()) == ["p.json", "p.rrd"]  # no temporary
    # complete (its footer written: the writer ends with os._exit once the file is closed),
    # and what the same plan's recording written in this process holds, blueprint included
    code, _, err = run(["plan", "--map", "map2d", "--pop", "4", "--iters", "3", "--out",
                        str(tmp_path / "q.json"), "--rrd", str(tmp_path / "q.rrd")])
    assert code == ExitStatus.OK, err
    here = comparable(tmp_path / "q.rrd")
    assert comparable(tmp_path / "p.rrd") == here and len(here) > 40


def test_the_program_on_bad_input_leaves_no_file_and_no_writer(tmp_path):
    marker, p = program(tmp_path, "--map", str(ROOT / "tests/fixtures/map4_paper.toml"))
    out, err = p.communicate(timeout=60)
    assert p.returncode == ExitStatus.BAD_INPUT and "is inside obstacle 2" in err
    assert "Traceback" not in err
    assert marked(marker) == []
    assert list(tmp_path.iterdir()) == []


def test_sigterm_while_planning_leaves_no_file_and_no_writer(tmp_path):
    marker, p = program(tmp_path, "--map", "map2")
    try:
        for line in p.stderr:
            if line.startswith("planning map2"):  # the writer started before this line
                break
        assert len(marked(marker)) == 2  # the program and its writer
        p.send_signal(signal.SIGTERM)
        out, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == ExitStatus.INTERRUPTED and "gcs: error: interrupted" in err
    assert "Traceback" not in err
    assert marked(marker) == []
    assert list(tmp_path.iterdir()) == []


WRITER_SCRIPT = """import sys
from gcs.recording_writer import RecordingWriter
from missions import load_map
from planner import plan_routes

writer = RecordingWriter()  # forked before planning, as the program does
try:
    world = load_map("map2d")
    writer.write(sys.argv[1], world, plan_routes(world, pop=4, iters=2))
except OSError as e:
    print(f"{e.filename}|{e.strerror}")
finally:
    writer.close()
print("writer exit status", writer.returncode)
"""


def test_a_writer_that_cannot_create_the_file_says_so(tmp_path):
    # in a process of its own: the writer is forked, which a test process (threads) is not for
    rrd = tmp_path / "gone" / "p.rrd"
    p = subprocess.run([sys.executable, "-c", WRITER_SCRIPT, str(rrd)], capture_output=True,
                       text=True, timeout=120, env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert p.returncode == 0, p.stderr
    said, status = p.stdout.splitlines()
    filename, _, strerror = said.partition("|")
    assert filename == str(rrd) and "cannot create the recording" in strerror
    assert status == "writer exit status 0"
    assert list(tmp_path.iterdir()) == []
