"""Benchmark: concurrent upload + download-and-compare of map 2's five missions over UDP at
several datagram loss rates, against our simulator and against MAVSDK's vehicle side (five
processes behind the seeded lossy proxy of tests/peers). Not a timed test.

    python benchmarks/gcs_upload.py [--peers sim,mavsdk] [--loss 0,0.1,0.2,0.3]
                                    [--repeats 7] [--faults] [--json FILE]

The simulator applies the loss itself (`sim serve --loss`); MAVSDK vehicles sit behind the
proxy, which drops each datagram in both directions with the same probability. --faults adds
10 % duplication and 10 % reordering to either. The missions come from
`planner.plan_routes(map2, seed=0)`. Reported per peer and loss rate: median and worst wall
time of one concurrent upload_all (upload, download, compare) over all five vehicles, re-sends,
failed uploads, and datagrams the ground station sent and received per run.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parents[1] / "tests" / "peers"))
from mavsdk_fleet import mavsdk_fleet  # noqa: E402

from gcs.embedded_sim import EmbeddedSim  # noqa: E402
from gcs.link import VehicleLink  # noqa: E402
from gcs.mission_build import build_missions  # noqa: E402
from gcs.mission_protocol import MissionClient, upload_all  # noqa: E402
from missions import load_map  # noqa: E402
from planner import plan_routes  # noqa: E402
from sim.faults import FaultConfig  # noqa: E402


@contextlib.contextmanager
def _vehicles(peer: str, n: int, loss: float, faults: bool, tmp: Path):
    """Links to n vehicles of `peer` (heartbeats heard) with `loss` on the way."""
    dup = 0.1 if faults else 0.0
    with contextlib.ExitStack() as stack:
        if peer == "sim":
            links = [VehicleLink("udpin:127.0.0.1:0", sysid=i + 1) for i in range(n)]
            extra = ["--loss", str(loss), "--seed", "1"]
            if faults:
                extra += ["--duplicate", str(dup), "--reorder", str(dup)]
            stack.callback(lambda: [lk.close() for lk in links])
            stack.enter_context(EmbeddedSim("map2", [lk.local_port for lk in links],
                                            speedup=10, extra=extra))
        else:
            cfg = FaultConfig(loss=loss, duplicate=dup, reorder=dup)
            fleet = stack.enter_context(mavsdk_fleet(n, tmp, faults=cfg, seed=1))
            links = [VehicleLink(url, sysid=i + 1) for i, url in enumerate(fleet.urls)]
            stack.callback(lambda: [lk.close() for lk in links])
        for lk in links:
            lk.wait_heartbeat(10)
        yield links


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0].replace("\n", " "))
    ap.add_argument("--peers", default="sim,mavsdk", help="comma-separated: sim, mavsdk")
    ap.add_argument("--loss", default="0,0.1,0.2,0.3", help="comma-separated loss rates")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--faults", action="store_true",
                    help="also duplicate and reorder 10%% of datagrams")
    ap.add_argument("--json", help="write the figures here")
    args = ap.parse_args()
    world = load_map("map2")
    plan = plan_routes(world, seed=0)
    missions = build_missions(world, plan).missions
    print(f"map2: {len(missions)} missions, {sum(len(m.items) for m in missions)} items in all"
          f" ({', '.join(str(len(m.items)) for m in missions)})", flush=True)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for peer in args.peers.split(","):
            for loss in [float(x) for x in args.loss.split(",")]:
                times, resends, sent, failures, errors = [], [], [], 0, []
                with _vehicles(peer, len(missions), loss, args.faults, Path(tmp)) as links:
                    for _ in range(args.repeats):
                        clients = [MissionClient(lk) for lk in links]
                        t0 = time.perf_counter()
                        out = upload_all(clients, [lk.dialect.mission(m.items)
                                                   for lk, m in zip(links, missions)])
                        times.append(time.perf_counter() - t0)
                        resends.append(sum(o.stats.resends for o in out))
                        sent.append(sum(o.stats.sent for o in out))
                        failures += sum(not o.ok for o in out)
                        errors.extend(str(o.error) for o in out if not o.ok)
                row = {"peer": peer, "loss": loss, "median_s": statistics.median(times),
                       "max_s": max(times), "median_resends": statistics.median(resends),
                       "median_sent": statistics.median(sent), "failures": failures,
                       "uploads": args.repeats * len(missions)}
                rows.append(row)
                print(f"{peer:6} loss {loss:4.0%}: median {row['median_s']:6.2f} s, worst"
                      f" {row['max_s']:6.2f} s, {row['median_sent']:5.0f} sent,"
                      f" {row['median_resends']:4.0f} re-sends, {failures} of {row['uploads']}"
                      " uploads failed", flush=True)
                for e in sorted(set(errors)):
                    print(f"    failed: {e}", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
