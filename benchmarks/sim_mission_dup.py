"""Mission uploads over a duplicating link (`sim serve --duplicate P`, both directions):
datagrams of the mission protocol per upload (both directions, as the ground station sees
them), at P = 0, 0.1, 0.3, with a plain ground side that answers every MISSION_REQUEST_INT
with its item and re-sends after 1.5 s of silence (the spec's default timeout). Target: at
most 2x the clean count, and every upload at 30 % duplication succeeds.

    python benchmarks/sim_mission_dup.py [--items 50] [--uploads 5]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "sim"))
from sim_harness import hello, mavlink, sample_items, start_sim  # noqa: E402

RETRY = 1.5  # [s wall] ground side's timeout before re-sending its last message
MISSION_TYPES = ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"]


def upload_counted(conn, items, timeout: float = 60.0) -> tuple[bool, int, float]:
    """(accepted, datagrams of the transfer in both directions, seconds) for one upload."""
    sent = recv = 0

    def send_count():
        nonlocal sent
        conn.mav.mission_count_send(1, 1, len(items), 0)
        sent += 1

    last = send_count
    t0 = time.monotonic()
    last()
    quiet_since = time.monotonic()
    while time.monotonic() - t0 < timeout:
        m = conn.recv_match(type=MISSION_TYPES, blocking=True, timeout=0.05)
        if m is None:
            if time.monotonic() - quiet_since > RETRY:
                last()
                quiet_since = time.monotonic()
            continue
        recv += 1
        quiet_since = time.monotonic()
        if m.get_type() == "MISSION_ACK":
            if m.type == mavlink.MAV_MISSION_INVALID_SEQUENCE:
                continue
            ok, seconds = m.type == mavlink.MAV_MISSION_ACCEPTED, time.monotonic() - t0
            time.sleep(0.3)  # duplicates of the final ACK still on their way
            while conn.recv_match(type=MISSION_TYPES, blocking=False) is not None:
                recv += 1
            return ok, sent + recv, seconds
        if m.seq >= len(items):
            continue

        def last(seq=m.seq):
            nonlocal sent
            conn.mav.mission_item_int_send(1, 1, **items[seq])
            sent += 1

        last()
    return False, sent + recv, time.monotonic() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--items", type=int, default=50)
    ap.add_argument("--uploads", type=int, default=5)
    args = ap.parse_args()
    items = sample_items(args.items)
    print(f"{'duplicate':>9} {'ok':>5} {'datagrams/upload (median)':>26} {'x clean':>8}"
          f" {'seconds (median)':>17}")
    clean = None
    with tempfile.TemporaryDirectory() as d:
        for p in (0.0, 0.1, 0.3):
            tmp = Path(d) / f"dup{p}"
            tmp.mkdir()
            sim = start_sim(tmp, "--duplicate", str(p), "--seed", "3", vehicles=1, log=False)
            try:
                hello(sim.conns[0], timeout=10)
                runs = [upload_counted(sim.conns[0], items) for _ in range(args.uploads)]
            finally:
                sim.stop()
                for c in sim.conns:
                    c.close()
            ok = sum(r[0] for r in runs)
            n = statistics.median(r[1] for r in runs)
            clean = clean or n
            print(f"{p:>9.1f} {ok:>2}/{len(runs):<2} {n:>26.0f} {n / clean:>8.2f}"
                  f" {statistics.median(r[2] for r in runs):>17.2f}", flush=True)


if __name__ == "__main__":
    main()
