"""`gcs compare`: the paper's Section 5 sweep, its tables, figures and Rerun recording. The
experiment itself lives in the study package; this is its command line (in gcs, which may use
both the planner and the one module that imports rerun).

    gcs compare --out results/            # quick: 3 seeds
    gcs compare --full --out results/     # the paper sweep over 20 seeds, K and budget sweeps
    gcs compare --k auto --out results/   # K = each vehicle's reference bends
    gcs compare --scheduler tcp://host:8786 --full --out results/   # on a Dask cluster
"""

from __future__ import annotations

import argparse
import logging
import os
import time
import uuid
from pathlib import Path

import numpy as np

from study import sensitivity
from study.figures import convergence_curves, write_figures
from study.sweep import DEFAULT_ALGORITHMS, PAPER_SETTINGS, RESULTS_FILE, make_tasks, sweep
from study.tables import group_runs, reference_length, write_report

from .cli import Env, ExitStatus
from .progress import StatusLine

log = logging.getLogger(__name__)

QUICK_SEEDS = 3
FULL_SEEDS = 20
SENSITIVITY_SEEDS = 5  # per K and budget with --full (the 100x budget runs dominate)


def _names(text: str) -> list[str]:
    return [s.strip() for s in text.split(",") if s.strip()]


def _k(text: str) -> int | str:
    if text == "auto":
        return text
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"wants an integer or 'auto', got {text!r}") from None


def _numbers(kind):
    def parse(text: str) -> list:
        try:
            return [kind(x) for x in _names(text)]
        except ValueError:
            raise argparse.ArgumentTypeError(f"wants comma-separated numbers, got {text!r}") from None
    return parse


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
    p.add_argument("--k", type=_k, default=6,
                   help="free waypoints per route: a number (default 6, the paper's) or 'auto' "
                        "(each vehicle's reference route bends)")
    p.add_argument("--k-values", type=_numbers(int), default=None,
                   help="K sweep: comma-separated K, plus auto (default with --full: "
                        + ",".join(map(str, sensitivity.K_VALUES)) + ")")
    p.add_argument("--budgets", type=_numbers(float), default=None,
                   help="budget sweep: factors of the paper's budget at K = 6 (default with "
                        "--full: " + ",".join(map(str, sensitivity.BUDGETS)) + ")")
    p.add_argument("--sensitivity-seeds", type=int, default=None,
                   help=f"seeds of the K and budget sweeps (default {SENSITIVITY_SEEDS}, or "
                        f"--seeds if smaller)")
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
    k_values = args.k_values if args.k_values is not None else (
        list(sensitivity.K_VALUES) if args.full else [])
    budgets = args.budgets if args.budgets is not None else (
        list(sensitivity.BUDGETS) if args.full else [])
    s_seeds = (args.sensitivity_seeds if args.sensitivity_seeds is not None
               else max(1, min(seeds, SENSITIVITY_SEEDS)))
    if any(b <= 0 for b in budgets):
        env.error(f"--budgets factors must be positive, got {budgets}")
        return ExitStatus.BAD_INPUT
    if s_seeds < 1:
        env.error(f"--sensitivity-seeds must be at least 1, got {s_seeds}")
        return ExitStatus.BAD_INPUT
    try:
        for m in args.maps:
            if m not in PAPER_SETTINGS:
                raise ValueError(f"no paper setting for map {m!r} "
                                 f"(choose from {', '.join(PAPER_SETTINGS)})")
        auto = _auto_k(args.maps, env) if args.k == "auto" or k_values else {}
        k = auto if args.k == "auto" else args.k
        tasks = make_tasks(args.algorithms, args.maps, seeds, k)
        k_tasks = sensitivity.k_tasks(args.algorithms, args.maps, s_seeds, k_values,
                                      auto) if k_values else []
        b_tasks = sensitivity.budget_tasks(args.algorithms, args.maps, s_seeds, budgets)
    except ValueError as e:
        env.error(str(e))
        return ExitStatus.BAD_INPUT
    t0 = time.perf_counter()
    everything = list({t.key: t for t in tasks + k_tasks + b_tasks}.values())
    try:
        records = sweep(everything, args.out, workers=args.workers, scheduler=args.scheduler,
                        progress=_Progress(env.stderr))
    except RuntimeError as e:
        env.error(str(e))
        return ExitStatus.BAD_INPUT
    except OSError as e:  # an unreachable scheduler, an unwritable directory
        env.error(f"{e} (finished runs are kept in {args.out / RESULTS_FILE})")
        return ExitStatus.ERROR
    wall = time.perf_counter() - t0
    groups = group_runs({t.key: records[t.key] for t in tasks})
    k_records = {t.key: records[t.key] for t in k_tasks}
    b_records = {t.key: records[t.key] for t in b_tasks}
    executor = args.scheduler or f"{args.workers or os.cpu_count()} local process(es)"
    has_ref = reference_length(args.maps[0] if args.maps else "map1", 0) is not None
    k_text = ("K = each vehicle's reference bends (" + "; ".join(
        f"{m} {list(v)}" for m, v in auto.items()) + ")") if args.k == "auto" else (
        f"K = {args.k} waypoints" + (" (the paper's)" if args.k == 6 else ""))
    extra = [
        (f"{len(everything)} runs: {len(args.algorithms)} algorithms, maps "
         f"{', '.join(args.maps)}, {seeds} seeds, {k_text}, random initial populations"
         + (f"; K sweep {k_values} + auto and budget sweep {budgets}x over {s_seeds} seeds"
            if k_tasks or b_tasks else "")
         + f"; this invocation ran for {wall:.1f} s on {executor}."),
        ("Every vehicle is planned alone (a single-vehicle route problem): our reading of the "
         "paper, whose Eq. 3-4 couple the vehicles but whose tables give one cost per UAV. "
         "Success = the best route is collision-free and reaches the goal (gap == 0). "
         "Times are CPU seconds per run, summed over vehicles, with every optimizer's update "
         "run as numpy (SSA's chain too; the shared cost function is compiled for all; our "
         "hybrid HSSA keeps its compiled moves), so they compare algorithms, not "
         "implementations; evaluations/s = budget / time."),
        ("p = two-sided Mann-Whitney U of SSA's total cost (sum over vehicles) against each "
         "algorithm's, over seeds, shown raw / Holm-corrected; 'significant' means after "
         "correction (5%). Mean ± std with ddof = 1."
         + ("" if has_ref else " No reference optimum available (study.reference "
                               "failed): the length / reference column is omitted.")),
    ]
    more = [t for t in (sensitivity.table_k(k_records, auto or None),
                        sensitivity.table_budget(b_records)) if t is not None]
    report = write_report(groups, args.out, extra, more)
    print(f"report: {report}", file=env.stdout)
    if not args.no_figures:
        paths = write_figures(groups, args.out)
        if k_records or b_records:
            paths.append(sensitivity.figure(k_records, b_records, args.out))
        for path in paths:
            if path is not None:
                print(f"figure: {path}", file=env.stdout)
    if not args.no_recording:
        rrd = _record(groups, args.out)
        if rrd:
            print(f"recording: {rrd}", file=env.stdout)
    env.stdout.flush()
    return ExitStatus.OK


def _auto_k(maps: list[str], env: Env) -> dict[str, tuple[int, ...]]:
    """map -> each vehicle's reference bends (at least 1): the K its shortest route needs."""
    from missions import load_map
    from study.reference import reference_bends

    print("compare: reference routes for --k auto / the K sweep ...", file=env.stderr, flush=True)
    out = {}
    for m in maps:
        w = load_map(m)
        out[m] = tuple(max(1, reference_bends(w, v)) for v in range(len(w.vehicles)))
    return out


def _record(groups: dict, out: Path) -> Path:
    """The Tables 11-14 curves as a Rerun recording readable on open: one time-series panel
    per map (`convergence/<map>/<algorithm>`, every algorithm in its figure colour, a
    penalised one named so), the `iteration` timeline selected. Written to a temporary
    file and renamed, also on errors."""
    import rerun as rr
    import rerun.blueprint as rrb

    from study.figures import rgb

    curves = convergence_curves(groups)
    rate = {(m, a): float(g.success.mean()) for (m, p, i, a), g in groups.items()
            if (p, i) == max(((k[1], k[2]) for k in groups if k[0] == m),
                             key=lambda s: (s[1], s[0]))}
    views = [rrb.TimeSeriesView(origin=f"/convergence/{m}", name=f"{m}: average best cost",
                                plot_legend=rrb.PlotLegend(corner="RightTop", visible=True))
             for m in curves]
    blueprint = rrb.Blueprint(rrb.Grid(*views, grid_columns=min(3, max(1, len(views)))),
                              rrb.TimePanel(timeline="iteration", state="collapsed"),
                              collapse_panels=True)
    path = out / "convergence.rrd"
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.tmp")
    rec = rr.RecordingStream("salpgcs-compare", recording_id=str(uuid.uuid4()))
    rec.save(str(tmp), default_blueprint=blueprint)
    try:
        for m, by_alg in curves.items():
            for a, curve in by_alg.items():
                r = rate.get((m, a), 1.0)
                name = a.upper() + ("" if r == 1.0 else " (penalised)" if r == 0.0
                                    else f" ({100 * r:.0f}% ok)")
                entity = f"convergence/{m}/{a}"
                rec.log(entity, rr.SeriesLines(colors=[rgb(a)], names=name,
                                               widths=2.5 if a == "ssa" else 1.5), static=True)
                rec.send_columns(entity, indexes=[rr.TimeColumn(
                    "iteration", sequence=np.arange(1, len(curve) + 1))],
                    columns=rr.Scalars.columns(scalars=np.asarray(curve, float)))
    finally:
        rec.flush()
        rec.disconnect()
        os.replace(tmp, path)
    return path
