"""Signing timestamps across restarts (mavlink.io Message Signing): the stored timestamp,
a replay of a frame captured before a restart, and a new stream that lags a minute behind."""

from __future__ import annotations

import json

from sim_harness import acks_until_status, command, hello, mavlink, wait_msg

from missions.mavlink import signing_timestamp

KEY = bytes(range(32))
REQ = mavlink.MAV_CMD_REQUEST_MESSAGE
FAST = ("--speedup", "10")  # heartbeats and SYS_STATUS at 10 Hz of wall time; signing keeps
# wall-clock time whatever the speedup


def signed_timestamp(msg) -> int:
    """The signature timestamp of a received signed message [10 us since 2015]."""
    return int.from_bytes(bytes(msg.get_msgbuf()[-12:-6]), "little")


def replays_counted(conn) -> int:
    st = wait_msg(conn, "SYS_STATUS", 3)
    return st.errors_count3


def test_frame_captured_before_a_restart_is_refused_after_it(sim_factory, tmp_path):
    (tmp_path / "key").write_bytes(KEY)
    sim = sim_factory("--signing-key", str(tmp_path / "key"), *FAST, vehicles=1)
    conn = sim.conns[0]
    conn.setup_signing(KEY, sign_outgoing=True)
    hello(conn)
    frame = conn.mav.command_long_encode(1, 1, REQ, 0, 242, 0, 0, 0, 0, 0, 0).pack(conn.mav)
    conn.write(frame)
    assert wait_msg(conn, "COMMAND_ACK", 3) is not None
    assert sim.stop() == 0
    state = json.loads((tmp_path / "key.state.json").read_text())  # stored at exit
    assert state["timestamp"] >= signing_timestamp() - 6_000_000
    assert state["vehicles"]["1"]  # the ground station's stream, with its last timestamp

    again = sim_factory("--signing-key", str(tmp_path / "key"), *FAST, vehicles=1, conns=[conn])
    hb = hello(conn)
    assert hb._signed and signed_timestamp(hb) > state["timestamp"]
    before = replays_counted(conn)
    conn.write(frame)  # the captured frame, replayed after the restart: refused and counted
    assert acks_until_status(conn, lambda m: m.errors_count3 > before) == 0
    # the ground station itself, signing on with fresh timestamps, is heard as before
    assert command(conn, REQ, 242) == mavlink.MAV_RESULT_ACCEPTED
    # a new stream (other link id) whose timestamp lags two minutes behind: refused
    before = replays_counted(conn)  # (reading signed messages moves sig.timestamp on: first)
    sig = conn.mav.signing
    sig.link_id, sig.timestamp = 7, signing_timestamp() - 12_000_000
    conn.mav.command_long_send(1, 1, REQ, 0, 242, 0, 0, 0, 0, 0, 0)
    assert acks_until_status(conn, lambda m: m.errors_count3 > before) == 0
    sig.timestamp = signing_timestamp()  # the same new stream, on time: accepted
    assert command(conn, REQ, 242) == mavlink.MAV_RESULT_ACCEPTED
    again.stop()


def test_local_timestamp_starts_at_the_stored_one(sim_factory, tmp_path):
    """A stored timestamp ahead of the clock (the clock went back) is where signing resumes."""
    (tmp_path / "key").write_bytes(KEY)
    ahead = signing_timestamp() + 360_000_000  # one hour ahead
    state = tmp_path / "state.json"
    state.write_text(json.dumps({"timestamp": ahead, "vehicles": {}}))
    sim = sim_factory("--signing-key", str(tmp_path / "key"), "--signing-state", str(state),
                      vehicles=1)
    conn = sim.conns[0]
    conn.setup_signing(KEY, sign_outgoing=True)
    hb = hello(conn)
    assert signed_timestamp(hb) > ahead
