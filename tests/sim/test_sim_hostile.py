"""Faults, signing, bad command lines and clean shutdown (the last two against the real
process)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from sim_harness import (
    REPO,
    acks_until_status,
    command,
    download,
    hello,
    mavlink,
    sample_items,
    upload,
    wait_msg,
)

from sim.faults import FaultConfig, FaultyChannel


def run_cli(*args, timeout=20):
    return subprocess.run([sys.executable, "-m", "sim", *args], cwd=REPO, capture_output=True,
                          text=True, timeout=timeout)


def run_in_process(capsys, *args) -> tuple[int, str]:
    """`sim ARGS` through sim.cli.main in this process: (exit status, stderr)."""
    from sim.cli import main

    capsys.readouterr()
    code = main(list(args))
    return code, capsys.readouterr().err


BAD_COMMAND_LINES = [
    (["serve", "--map", "nosuchmap"], "unknown map name"),
    (["serve", "--map", "map1", "--out-ports", "15000,abc"], "not a port number"),
    (["serve", "--map", "map1", "--out-ports", "15000,15010"], "2 port(s) given for 5"),
    (["serve", "--map", "map1", "--vehicles", "9"], "has 5 vehicle(s)"),
    (["serve", "--map", "map1", "--loss", "1.5"], "--loss must be a probability"),
    (["serve", "--map", "map1", "--signing-key", "/nonexistent/key"], "cannot read"),
    (["serve", "--map", "map1", "--speedup", "0"], "--speedup must be > 0"),
    (["serve", "--map", "map1", "--idle-cancel", "0"], "--idle-cancel must be > 0"),
    (["serve", "--map", "map1", "--log", "/nonexistent/dir/log.jsonl"], "cannot open --log"),
    (["serve", "--map", "map1", "--host", "no.such.host.invalid"], "cannot open sockets"),
    (["serve", "--map", "map1", "--rate", "500"], "--rate must be"),
    (["check", "--connect", "bogus:thing"], "--connect"),
    (["serve", "--map", "map1", "--autopilot", "bogus"], "invalid choice: 'bogus'"),
    (["serve", "--map", "map1", "--speedup", "fast"], "invalid float value"),
]


@pytest.mark.parametrize("args, needle", BAD_COMMAND_LINES)
def test_bad_command_line_is_one_line_exit_2(capsys, args, needle):
    code, err = run_in_process(capsys, *args)
    assert code == 2
    assert needle in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("args, needle", [BAD_COMMAND_LINES[0], BAD_COMMAND_LINES[-1]],
                         ids=["checked-by-sim", "checked-by-argparse"])
def test_bad_command_line_exits_2_from_the_process(args, needle):
    """The same through the real `python -m sim` process: its exit status, no traceback."""
    r = run_cli(*args)
    assert r.returncode == 2
    assert needle in r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_fault_channel_is_seeded_and_honest():
    cfg = FaultConfig(loss=0.3, duplicate=0.1, reorder=0.2)

    def run(seed):
        ch = FaultyChannel(cfg, np.random.default_rng(seed))
        out = []
        for k in range(2000):
            out += ch.push(k, now=k * 0.01)
        out += ch.pop_ready(1e9)
        return out, ch.stats

    a, sa = run(3)
    b, _ = run(3)
    c, _ = run(4)
    assert a == b and a != c
    assert 0.25 < sa.dropped / 2000 < 0.35
    assert a != sorted(a)  # some datagrams were overtaken
    assert len(a) > len(set(a))  # some came twice


def test_lossy_link_upload_still_exact(sim_factory):
    # 5x: the link's faults and the protocol's timers are wall-clock at any speedup; the
    # position count below is sim time (2 s of it in 0.4 s)
    sim = sim_factory("--loss", "0.2", "--duplicate", "0.2", "--reorder", "0.2",
                      "--latency", "20", "--seed", "11", "--rate", "50", "--speedup", "5",
                      vehicles=1)
    conn = sim.conns[0]
    hello(conn, timeout=10)
    items = sample_items(15)
    # re-sent after 0.1 s of silence: above the link's round trip (2 x 20 ms latency) and
    # below its worst (a reordered datagram is held 30-60 ms more each way), so a retry
    # means a loss, or a duplicate for the vehicle to bear
    assert upload(conn, items, timeout=20, retry=0.1) == mavlink.MAV_MISSION_ACCEPTED
    got = download(conn, timeout=10, retry=0.1)
    assert [(m.seq, m.command, m.x, m.y) for m in got[1:]] == \
        [(i["seq"], i["command"], i["x"], i["y"]) for i in items[1:]]
    # and the loss is visible to the ground station: about 1/5 of positions missing, counted
    # over 100 position periods of sim time (50 Hz: 2 s), however fast the machine runs them
    # (the share is 0.8 +- 0.04). The window starts 20 periods after the first position heard
    # and is counted once one 20 periods after it has come: 20 periods (0.4 s of sim time) are
    # at least 80 ms of wall time at 5x, more than the link holds any datagram (20 ms latency,
    # a reordered one 30-60 ms more). So none of the window's was read by the download before
    # (it reads and drops positions: the first heard may be a held older one) or is still on
    # its way: a busy machine's were taken for lost (0.64 seen, with 20 % dropped).
    stamps = set()
    margin, window = 20 * 20, 100 * 20  # [ms sim]
    deadline = time.monotonic() + 60  # only a guard against a stream that stopped
    while time.monotonic() < deadline and (not stamps or
                                           max(stamps) - min(stamps) < 2 * margin + window):
        m = conn.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=0.1)
        if m is not None:
            stamps.add(m.time_boot_ms)
    assert stamps and max(stamps) - min(stamps) >= 2 * margin + window, "the position stream stopped"
    first = min(stamps) + margin
    assert 0.65 < sum(first <= s < first + window for s in stamps) / 100 < 0.95


def acks_until_counted(conn, counter: str) -> int:
    """COMMAND_ACKs received until the vehicle's SYS_STATUS `counter` is at least 1 (it has
    seen and refused our packet)."""
    return acks_until_status(conn, lambda m: getattr(m, counter) >= 1)


def test_signing_rejects_unsigned_wrong_and_replayed(sim_factory, tmp_path):
    key = bytes(range(32))
    (tmp_path / "key").write_bytes(key)
    # 10x: SYS_STATUS (1 Hz of sim time) tells what the vehicle refused ten times a second
    sim = sim_factory("--signing-key", str(tmp_path / "key"), "--speedup", "10", vehicles=1)
    conn = sim.conns[0]
    conn.setup_signing(key, sign_outgoing=True)
    hb = hello(conn)
    assert hb._signed  # the vehicle signs what it sends (verified with our key)
    req = mavlink.MAV_CMD_REQUEST_MESSAGE
    assert command(conn, req, 148) == mavlink.MAV_RESULT_ACCEPTED
    sig = conn.mav.signing
    sig.sign_outgoing = False  # unsigned: ignored
    conn.mav.command_long_send(1, 1, req, 0, 242, 0, 0, 0, 0, 0, 0)
    assert acks_until_counted(conn, "errors_count1") == 0
    sig.sign_outgoing = True
    sig.secret_key = bytes(32)  # wrong key: ignored (and we cannot read it either)
    conn.mav.command_long_send(1, 1, req, 0, 242, 0, 0, 0, 0, 0, 0)
    sig.secret_key = key
    assert acks_until_counted(conn, "errors_count2") == 0
    frame = conn.mav.command_long_encode(1, 1, req, 0, 242, 0, 0, 0, 0, 0, 0).pack(conn.mav)
    conn.write(frame)
    assert wait_msg(conn, "COMMAND_ACK", 2.0) is not None
    conn.write(frame)  # replayed: ignored
    assert acks_until_counted(conn, "errors_count3") == 0, "replay answered"
    st = wait_msg(conn, "SYS_STATUS", 3, cond=lambda m: m.errors_count3 >= 1)
    assert st is not None, "replay not counted"
    assert st.errors_count1 >= 1 and st.errors_count2 >= 1  # unsigned, bad signature


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_clean_shutdown_flushes_log(sim_factory, sig):
    sim = sim_factory("--speedup", "10", vehicles=2, process=True)
    hello(sim.conns[0])
    assert wait_msg(sim.conns[0], "GLOBAL_POSITION_INT", 10, cond=lambda m: m.time_boot_ms > 3200)
    sim.proc.send_signal(sig)
    assert sim.proc.wait(5) == 0
    lines = sim.log_path.read_text().splitlines()
    recs = [json.loads(line) for line in lines]  # every line complete
    assert {r["id"] for r in recs} == {1, 2}
    assert max(r["t"] for r in recs) > 3.0
    assert "flight log closed" in sim.stderr_path.read_text()


def test_signing_key_file_is_read_by_the_core(tmp_path, capsys):
    """`sim serve` reads keys with the shared core's reader (one reader for both ends;
    tests/missions/test_mavlink.py covers its formats); a bad file is a one-line error."""
    import hashlib

    from missions.mavlink import read_signing_key
    from sim.cli import read_key

    (tmp_path / "phrase").write_text("correct horse battery staple\n")
    assert read_key(str(tmp_path / "phrase")) == read_signing_key(tmp_path / "phrase") == \
        hashlib.sha256(b"correct horse battery staple").digest()
    (tmp_path / "empty").write_text("  \n")
    code, err = run_in_process(capsys, "serve", "--map", "map1", "--signing-key",
                               str(tmp_path / "empty"))
    assert code == 2 and "empty signing key file" in err
    assert len(err.strip().splitlines()) == 1
