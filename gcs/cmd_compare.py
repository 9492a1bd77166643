"""`gcs compare`: the paper's Section 5 sweep, its tables, figures and Rerun recording. The
experiment itself lives in planner.compare*; this is its command line (in gcs, which may use
both the planner and the one module that imports rerun).

    gcs compare --out results/            # quick: 3 seeds
    gcs compare --full --out results/     # the paper sweep over 20 seeds
    gcs compare --scheduler tcp://host:8786 --full --out results/   # on a Dask cluster
"""

from __future__ import annotations

import argparse
import logging
import os
import time
from pathlib import Path

from planner.compare import DEFAULT_ALGORITHMS, PAPER_SETTINGS, RESULTS_FILE, make_tasks, sweep
from planner.compare_figures import convergence_curves, write_figures
from planner.compare_tables import group_runs, reference_length, write_report

from .cli import Env, ExitStatus
from .progress import StatusLine

log = logging.getLogger(__name__)

QUICK_SEEDS = 3
FULL_SEEDS = 20


def _names(text: str) -> list[str]:
    return [s.strip() for s in text.split(",") if s.strip()]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, default=Path("compare-out"),
                   help="output directory (runs.jsonl, report.md, CSV, PNG, RRD; default compare-out)")
    p.add_argument("--seeds", type=int, default=None,
                   help=f"seeds per algorithm, map and setting (default {QUICK_SEEDS})")
    p.add_argument("--full", action="store_true",
                   help=f"the full paper sweep: {FULL_SEEDS} seeds unless --seeds says otherwise")
    p.add_argument("--algorithms", type=_names, default=list(DEFAULT_ALGORITHMS),
                   help="comma-separated (default: %(default)s)")
    p.add_argument("--maps", type=_names, default=list(PAPER_SETTINGS),
                   help="comma-separated (default: %(default)s)")
    p.add_argument("--k", type=int, default=6, help="free waypoints per route (default 6)")
    p.add_argument("--workers", type=int, default=None,
                   help="local processes (default: one per core; 1 runs inline)")
    p.add_argument("--scheduler", default=None,
                   help="Dask scheduler address, e.g. tcp://host:8786 (needs the compare extra)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-recording", action="store_true", help="skip the Rerun recording")


class _Progress:
    """The sweep's progress as one status line on stderr (gcs.progress), every 5 s off a
    terminal."""

    def __init__(self, stream):
        self.line = StatusLine(stream, every=5.0)
        self.start = None  # runs already done when this invocation began (resumed)

    def __call__(self, done: int, total: int, elapsed: float) -> None:
        if self.start is None:
            self.start = done
        final = done == total
        if not (final or self.line.due()):
            return
        msg = f"compare: {done}/{total} runs ({100 * done / max(total, 1):.0f}%)"
        fresh = done - self.start
        if fresh > 0 and not final:
            left = elapsed / fresh * (total - done)
            msg += f", {elapsed:.0f} s elapsed, ~{left:.0f} s left"
        self.line.show(msg, final=final)


def run(args: argparse.Namespace, env: Env) -> ExitStatus:
    try:
        return _run(args, env)
    except KeyboardInterrupt:
        env.error("interrupted (finished runs are kept; run the same command to resume)")
        return ExitStatus.INTERRUPTED


def _run(args: argparse.Namespace, env: Env) -> ExitStatus:
    seeds = args.seeds if args.seeds is not None else (FULL_SEEDS if args.full else QUICK_SEEDS)
    if args.workers is not None and args.workers < 1:
        env.error(f"--workers must be at least 1, got {args.workers}")
        return ExitStatus.BAD_INPUT
    if args.scheduler and "://" not in args.scheduler:
        env.error(f"--scheduler wants an address like tcp://host:8786, got {args.scheduler!r}")
        return ExitStatus.BAD_INPUT
    if args.out.exists() and not args.out.is_dir():
        env.error(f"--out {args.out} exists and is not a directory")
        return ExitStatus.BAD_INPUT
    try:
        tasks = make_tasks(args.algorithms, args.maps, seeds, args.k)
    except ValueError as e:
        env.error(str(e))
        return ExitStatus.BAD_INPUT
    t0 = time.perf_counter()
    try:
        records = sweep(tasks, args.out, workers=args.workers, scheduler=args.scheduler,
                        progress=_Progress(env.stderr))
    except RuntimeError as e:
        env.error(str(e))
        return ExitStatus.BAD_INPUT
    except OSError as e:  # an unreachable scheduler, an unwritable directory
        env.error(f"{e} (finished runs are kept in {args.out / RESULTS_FILE})")
        return ExitStatus.ERROR
    wall = time.perf_counter() - t0
    groups = group_runs(records)
    executor = args.scheduler or f"{args.workers or os.cpu_count()} local process(es)"
    has_ref = reference_length(args.maps[0] if args.maps else "map1", 0) is not None
    extra = [
        (f"{len(tasks)} runs: {len(args.algorithms)} algorithms, maps {', '.join(args.maps)}, "
         f"{seeds} seeds, K = {args.k} waypoints, random initial populations; "
         f"this invocation ran for {wall:.1f} s on {executor}."),
        ("Every vehicle is planned alone (single-vehicle route problem), as the paper does; "
         "success = the best route is collision-free and reaches the goal (gap == 0). "
         "Times are CPU seconds per run, summed over vehicles."),
        ("p = two-sided Mann-Whitney U of SSA's total cost (sum over vehicles) against each "
         "algorithm's, over seeds."
         + ("" if has_ref else " No reference optimum available (planner.reference "
                               "missing): the length / reference column is omitted.")),
    ]
    report = write_report(groups, args.out, extra)
    print(f"report: {report}", file=env.stdout)
    if not args.no_figures:
        for path in write_figures(groups, args.out):
            print(f"figure: {path}", file=env.stdout)
    if not args.no_recording:
        rrd = _record(groups, args.out)
        if rrd:
            print(f"recording: {rrd}", file=env.stdout)
    env.stdout.flush()
    return ExitStatus.OK


def _record(groups: dict, out: Path) -> Path:
    """Convergence curves into a Rerun recording (gcs.recording imports rerun)."""
    from .recording import record_convergence

    path = out / "convergence.rrd"
    record_convergence(path, convergence_curves(groups))
    return path
