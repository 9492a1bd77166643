"""`sim check`, the conformance check, passes against our vehicles (udpin and udpout) and
fails, saying why, when nobody answers."""

from __future__ import annotations

import io
import json
from types import SimpleNamespace

from ports import HeldPorts
from sim_harness import start_sim

from sim.cli import main


def run_check(*args):
    """`sim check ARGS` in this process (tests/sim/test_sim_hostile.py runs the real command
    line's exit statuses)."""
    out, err = io.StringIO(), io.StringIO()
    code = main(["check", *args], out=out, err=err)
    return SimpleNamespace(returncode=code, stdout=out.getvalue(), stderr=err.getvalue())


class _PortOnly:
    """A placeholder 'connection' so start_sim passes a chosen port in --out-ports."""

    def __init__(self, port):
        self.port = self
        self._port = port

    def getsockname(self):
        return ("127.0.0.1", self._port)

    def close(self):
        pass


def test_check_passes_over_udpin(tmp_path):
    """Both vehicles send to one ground-station port; --sysid picks vehicle 2 and the
    commands it sends to every peer are ignored by vehicle 1 (target_system)."""
    held = HeldPorts(1)
    port = held.ports[0]
    sim = start_sim(tmp_path, "--speedup", "10", vehicles=2, conns=[_PortOnly(port),
                                                                   _PortOnly(port)])
    try:
        held.release()  # the check binds it next
        r = run_check("--connect", f"udpin:127.0.0.1:{port}", "--sysid", "2")
    finally:
        sim.stop()
    lines = r.stdout.splitlines()
    assert r.returncode == 0, r.stdout + r.stderr
    for step in ("connect", "capabilities", "home", "upload", "download", "arm", "auto",
                 "complete"):
        assert any(ln.startswith(f"[PASS] {step}:") for ln in lines), step
    assert "sysid 2" in lines[0]
    assert sum("reached" in ln for ln in lines) >= 3
    recs = [json.loads(x) for x in sim.log_path.read_text().splitlines()]
    assert any(r["id"] == 2 and r.get("event") == "mission_complete" for r in recs)
    assert not any(r["id"] == 1 and "event" in r for r in recs)  # vehicle 1 was left alone


def test_check_passes_over_udpout_and_fails_cleanly(tmp_path):
    with HeldPorts(1) as sink:  # the vehicle's fixed output, held (nobody reads it)
        sim = start_sim(tmp_path, "--speedup", "10", vehicles=1,
                        conns=[_PortOnly(sink.ports[0])])
        try:
            listen = sim.listen_ports()[1]
            r = run_check("--connect", f"udpout:127.0.0.1:{listen}")
        finally:
            sim.stop()
    assert r.returncode == 0, r.stdout + r.stderr
    r = run_check("--connect", "udpin:127.0.0.1:0", "--timeout", "0.3")  # nobody sends there
    assert r.returncode == 1
    assert r.stdout.startswith("[FAIL] connect: no vehicle HEARTBEAT")
