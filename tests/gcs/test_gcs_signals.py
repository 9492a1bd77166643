"""SIGTERM stops `gcs plan-and-upload` the way Ctrl-C does (tests/gcs/test_gcs_abort.py), a
second signal right after the first cannot cut the clean-up short, and transfers in flight
are cancelled rather than waited for: exit status 130, the recording closed, renamed into
place and readable; --quiet prints nothing, the flight table included."""

import io
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from rerun_peer import RrdReader

from gcs.cli import Env, main

ROOT = Path(__file__).resolve().parents[2]  # this checkout, not whichever is installed
SHORT = """
name = "short"
[bounds]
min = [0, 0, 0]
max = [4, 2, 2]
[vehicles]
starts = [[0.5, 1, 1]]
goals = [[2.5, 1, 1]]
"""


def test_sigterm_then_sigint_during_a_slow_upload(tmp_path):
    """A 60 s transfer timeout on a 70 % lossy link: SIGTERM must not wait for the transfers
    to give up, and a SIGINT 0.2 s later must not cut the recording short."""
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
        p.send_signal(signal.SIGTERM)
        time.sleep(0.2)
        second = p.poll() is None  # still cleaning up (writing the recording takes ~0.5 s)
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=30)  # far below the 60 s a wait would take
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 130, err
    assert out == "" and "Traceback" not in err
    assert "gcs: error: interrupted" in err
    # the second signal was noted ("stopping already") during the clean-up, or ignored once the
    # clean-up was over: either way not obeyed (exit 130, the recording whole)
    assert second or "stopping already" not in err
    assert {ch.entity_path for ch in RrdReader(str(rrd)).stream()} >= {"/world/bounds"}
    assert not list(tmp_path.glob(".*.tmp"))


def test_quiet_flight_prints_nothing(tmp_path):
    m = tmp_path / "short.toml"
    m.write_text(SHORT)
    out, err = io.StringIO(), io.StringIO()
    code = main(["plan-and-upload", "--map", str(m), "--fly", "--quiet", "--speedup", "100",
                 "--pop", "5", "--iters", "3", "--rrd", str(tmp_path / "f.rrd")],
                Env(stdout=out, stderr=err))
    assert code == 0, err.getvalue()
    assert out.getvalue() == "" and err.getvalue() == ""
    assert "/world/uav1/flown" in {ch.entity_path for ch in RrdReader(str(tmp_path / "f.rrd")).stream()}


def _wait_until_catching_sigterm(p: subprocess.Popen, limit: float = 60.0) -> None:
    """Until the process has its SIGTERM handler (Linux: SigCgt in /proc/PID/status), so a
    loaded machine's slow imports do not let the default action kill it."""
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        assert p.poll() is None, p.communicate()[1]
        status = Path(f"/proc/{p.pid}/status").read_text()
        caught = int(next(ln.split()[1] for ln in status.splitlines()
                          if ln.startswith("SigCgt:")), 16)
        if caught >> (signal.SIGTERM - 1) & 1:
            return
        time.sleep(0.02)
    raise AssertionError("gcs never installed its SIGTERM handler")


def test_sigterm_stops_any_command_like_ctrl_c(tmp_path):
    """Not only plan-and-upload: `gcs status` waiting for a vehicle stops on SIGTERM with
    the Ctrl-C exit status and message, no traceback."""
    argv = [sys.executable, "-m", "gcs", "status", "--connect", "udpin:127.0.0.1:0",
            "--timeout", "60"]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         cwd=tmp_path, env=env)
    try:
        _wait_until_catching_sigterm(p)  # imported and waiting for a HEARTBEAT
        p.send_signal(signal.SIGTERM)
        out, err = p.communicate(timeout=10)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 130, err
    assert err.strip() == "gcs: error: interrupted"


def test_a_signal_while_the_handler_is_installed_is_still_ctrl_c(monkeypatch):
    """SIGTERM can land between installing its handler and entering the command (seen in
    CI): still one line and exit status 130, no traceback."""
    real = signal.signal

    def install_then_signal(signum, handler):
        saved = real(signum, handler)
        if signum == signal.SIGTERM and callable(handler):
            handler(signum, None)  # the signal arrives at once
        return saved

    monkeypatch.setattr(signal, "signal", install_then_signal)
    err = io.StringIO()
    code = main(["status", "--connect", "udpin:127.0.0.1:0", "--timeout", "5"],
                Env(stdout=io.StringIO(), stderr=err))
    assert code == 130 and err.getvalue().strip() == "gcs: error: interrupted"
