"""SIGTERM stops `gcs plan-and-upload --fly` the way Ctrl-C does, and a second signal right
after the first cannot cut the clean-up short: the vehicles are told to hold, the recording is
closed, renamed into place and readable, the exit status is 130; --quiet prints nothing."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from rerun.chunk import RrdReader

ROOT = Path(__file__).resolve().parents[2]  # this checkout, not whichever is installed


def test_sigterm_then_sigint_still_holds_and_closes_the_recording(tmp_path):
    rrd, flog = tmp_path / "f.rrd", tmp_path / "f.jsonl"
    argv = [sys.executable, "-m", "gcs", "plan-and-upload", "--map", "map2", "--fly", "--quiet",
            "--speedup", "5", "--rrd", str(rrd), "--sim-log", str(flog)]
    env = dict(os.environ, PYTHONUNBUFFERED="1", PYTHONPATH=str(ROOT))
    p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         cwd=tmp_path, env=env)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and p.poll() is None:
            if flog.exists() and '"mission_start"' in flog.read_text():
                break  # flying (the log is flushed every wall second)
            time.sleep(0.05)
        assert p.poll() is None, p.communicate()[1]
        p.send_signal(signal.SIGTERM)
        time.sleep(0.2)
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 130, err
    assert out == ""  # --quiet: not even the flight table
    assert "Traceback" not in err and "stopping already" in err  # the second signal
    events = [json.loads(ln).get("event", "") for ln in flog.read_text().splitlines()]
    assert sum(e == "mode LOITER" for e in events) == 5
    paths = {ch.entity_path for ch in RrdReader(str(rrd)).stream()}
    assert {f"/world/uav{i}/flown" for i in range(1, 6)} <= paths
    assert not list(tmp_path.glob(".*.tmp"))


def test_ctrl_c_during_a_slow_upload_cancels_it_instead_of_waiting(tmp_path):
    """With a 60 s transfer timeout on a 70 % lossy link, Ctrl-C must not wait for the
    transfers to give up: they are cancelled, and the recording is still written."""
    rrd, flog = tmp_path / "u.rrd", tmp_path / "u.jsonl"
    argv = [sys.executable, "-m", "gcs", "plan-and-upload", "--map", "map2", "--quiet",
            "--sim-args", "--loss 0.7", "--transfer-timeout", "60", "--rrd", str(rrd),
            "--sim-log", str(flog)]
    env = dict(os.environ, PYTHONUNBUFFERED="1", PYTHONPATH=str(ROOT))
    p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         cwd=tmp_path, env=env)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and p.poll() is None and not flog.exists():
            time.sleep(0.05)
        time.sleep(1.0)  # heartbeats heard, uploads under way
        assert p.poll() is None, p.communicate()[1]
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=30)  # far below the 60 s a wait would take
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 130, err
    assert out == "" and "Traceback" not in err
    assert {ch.entity_path for ch in RrdReader(str(rrd)).stream()} >= {"/world/bounds"}
