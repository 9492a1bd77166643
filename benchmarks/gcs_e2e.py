"""Benchmark: wall time of the whole `gcs plan-and-upload --map map2 --fly` (a fresh Python
process: imports, planning, embedded simulator, upload, flight, report, recording) at high
simulator speedups. Not a timed test.

    python benchmarks/gcs_e2e.py [--speedup 300,1000] [--repeats 3] [--no-rrd]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0].replace("\n", " "))
    ap.add_argument("--speedup", default="300,1000")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-rrd", action="store_true", help="skip the Rerun recording")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        for s in args.speedup.split(","):
            times, codes = [], []
            for _ in range(args.repeats):
                argv = [sys.executable, "-m", "gcs", "plan-and-upload", "--map", "map2",
                        "--fly", "--speedup", s, "--quiet",
                        *(["--no-rrd"] if args.no_rrd else ["--rrd", str(Path(d) / "f.rrd")])]
                t0 = time.perf_counter()
                p = subprocess.run(argv, capture_output=True, text=True, cwd=d)
                times.append(time.perf_counter() - t0)
                codes.append(p.returncode)
                if p.returncode:
                    print(p.stderr.strip().splitlines()[-1], file=sys.stderr)
            print(f"speedup {s:>5}: median {statistics.median(times):6.2f} s wall,"
                  f" min {min(times):6.2f} s, exit codes {codes}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
