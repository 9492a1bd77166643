"""Ctrl-C during `--fly`: every vehicle is told to hold (LOITER), the recording is closed and
readable, the exit status is 130."""

import json
import os
import re
import signal
import subprocess
import sys
import time

from rerun_peer import RrdReader


def test_ctrl_c_holds_the_vehicles_and_closes_the_recording(tmp_path):
    rrd, flog = tmp_path / "f.rrd", tmp_path / "f.jsonl"
    argv = [sys.executable, "-m", "gcs", "plan-and-upload", "--map", "map2", "--fly",
            "--speedup", "5", "--rrd", str(rrd), "--sim-log", str(flog)]
    p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         cwd=tmp_path, env=dict(os.environ, PYTHONUNBUFFERED="1"))
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            line = p.stderr.readline()
            m = re.match(r"t=\s*([\d.]+)s", line)
            if m and float(m.group(1)) > 2.0:
                break  # flying for 2 s of sim time
            assert line or p.poll() is None, "gcs exited before flying"
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 130, err
    assert "ABORTED" in out
    events = [json.loads(ln).get("event", "") for ln in flog.read_text().splitlines()]
    assert sum(e == "mode LOITER" for e in events) == 5
    assert not any("mission_complete" in e for e in events)
    paths = {ch.entity_path for ch in RrdReader(str(rrd)).stream()}
    assert {f"/world/uav{i}/flown" for i in range(1, 6)} <= paths
    assert not list(tmp_path.glob(".*.tmp"))  # the recording was renamed into place
