"""Wall time of the full default `gcs compare` sweep (9 algorithms: SSA, the paper's seven
peers and our hybrid; map2d 150/500 and maps 1-4 at two settings each; 20 seeds), from an
empty output directory so nothing is resumed. Target: under 10 minutes on 2 cores. The K and
budget sweeps of `gcs compare --full` are not part of it (their 100x budgets dominate that
command: 250 CPU-seconds of runs at 10 seeds and 3 sensitivity seeds).

    python benchmarks/compare_sweep.py [--seeds 20] [--workers N] [--out DIR]
"""

from __future__ import annotations

import argparse
import io
import os
import sys
import tempfile
import time
from pathlib import Path

from gcs.cli import Env, main
from study.sweep import DEFAULT_ALGORITHMS, PAPER_SETTINGS


def run() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0].replace("\n", " "))
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--out", type=Path, default=None, help="default: a fresh temporary dir")
    args = ap.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="compare_sweep_"))
    if (out / "runs.jsonl").exists():
        print(f"{out} already holds runs: pick an empty --out to time a full sweep",
              file=sys.stderr)
        return 2
    argv = ["compare", "--out", str(out), "--seeds", str(args.seeds)]
    if args.workers:
        argv += ["--workers", str(args.workers)]
    runs = len(DEFAULT_ALGORITHMS) * sum(len(s) for s in PAPER_SETTINGS.values()) * args.seeds
    t0 = time.perf_counter()
    code = main(argv, Env(stdout=io.StringIO(), stderr=sys.stderr))
    wall = time.perf_counter() - t0
    workers = args.workers or os.cpu_count()
    print(f"compare_sweep: {runs} runs ({len(DEFAULT_ALGORITHMS)} algorithms, "
          f"{sum(len(s) for s in PAPER_SETTINGS.values())} map settings, {args.seeds} seeds) "
          f"on {workers} worker(s): {wall:.1f} s wall incl. tables, figures and recording "
          f"(target < 600 s: {'met' if wall < 600 else 'MISSED'}); output in {out}")
    return code


if __name__ == "__main__":
    sys.exit(run())
