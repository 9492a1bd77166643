"""The paper's comparison experiment (Saxena & Dewangan, Section 5): every algorithm on every
map and setting over many seeds, each run an independent task.

A run is (algorithm, map, pop, iters, K, seed): each vehicle of the map gets its own
single-vehicle `RouteProblem` (our reading of the paper: its Eq. 3-4 couple the vehicles,
but its tables report one cost per UAV and no separation term) and its own generator seeded from
numpy `SeedSequence` over the run's key and the vehicle index, so a run's costs are the same
whichever executor (inline, local process pool, Dask) runs it. Finished runs are appended
to `runs.jsonl` one JSON line each, so an interrupted sweep resumes where it stopped.

Every optimizer's update runs as numpy (SSA's chain too, `compiled=False`, the same numbers
as its numba kernel), so times compare algorithms, not implementations; the cost function is
the one compiled call for all. Our hybrid `hssa` (not one of the paper's eight) keeps its
compiled moves.
"""

from __future__ import annotations

import json
import logging
import os
import signal
import time
import zlib
from collections.abc import Callable, Iterable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from missions import load_map
from planner import kernels
from planner.optimizers import ALGORITHMS, make, minimize
from planner.problem import RouteProblem

log = logging.getLogger(__name__)

# The paper's maps and (pop, iters) settings: Table 6 and Tables 7-10.
PAPER_SETTINGS: dict[str, tuple[tuple[int, int], ...]] = {
    "map2d": ((150, 500),),
    "map1": ((20, 25), (25, 40)),
    "map2": ((20, 25), (30, 40)),
    "map3": ((20, 25), (25, 40)),
    "map4": ((20, 25), (25, 40)),
}
# The paper's eight (SSA and seven peers), then our hybrid as an extra row.
DEFAULT_ALGORITHMS = ("ssa", "woa", "sca", "gso", "pso", "iba", "bbo", "gwo", "hssa")
RESULTS_FILE = "runs.jsonl"


@dataclass(frozen=True, kw_only=True)
class Task:
    """One independent run of the sweep."""

    algorithm: str
    map: str
    pop: int
    iters: int
    seed: int
    k: int | tuple[int, ...] = 6  # free waypoints per route; a tuple gives one per vehicle

    @property
    def key(self) -> str:
        k = self.k if isinstance(self.k, int) else "-".join(map(str, self.k))
        return f"{self.algorithm}|{self.map}|{self.pop}x{self.iters}|k{k}|s{self.seed}"

    def k_of(self, vehicle: int) -> int:
        return self.k if isinstance(self.k, int) else self.k[vehicle]

    def seed_sequence(self, vehicle: int) -> np.random.SeedSequence:
        """Entropy from the run's identity only (never the global numpy state)."""
        k = [self.k] if isinstance(self.k, int) else [_crc("k" + "-".join(map(str, self.k)))]
        words = [self.seed, _crc(self.algorithm), _crc(self.map), self.pop, self.iters, *k]
        return np.random.SeedSequence(words, spawn_key=(vehicle,))


def _crc(s: str) -> int:
    return zlib.crc32(s.encode("utf-8"))


def make_tasks(
    algorithms: Iterable[str] = DEFAULT_ALGORITHMS,
    maps: Iterable[str] = tuple(PAPER_SETTINGS),
    seeds: int = 20,
    k: int | dict[str, tuple[int, ...]] = 6,
    settings: dict[str, tuple[tuple[int, int], ...]] | None = None,
) -> list[Task]:
    """The sweep algorithm x map x setting x seed, in a stable order (ValueError if a name
    is unknown). `k`: one K for all, or map -> K per vehicle (`--k auto`)."""
    settings = settings or PAPER_SETTINGS
    algorithms, maps = list(algorithms), list(maps)
    for a in algorithms:
        if a not in ALGORITHMS:
            raise ValueError(f"unknown algorithm {a!r} (choose from {', '.join(ALGORITHMS)})")
    for m in maps:
        if m not in settings:
            raise ValueError(f"no paper setting for map {m!r} (choose from {', '.join(settings)})")
    if seeds < 1:
        raise ValueError(f"--seeds must be at least 1, got {seeds}")
    ks = k if isinstance(k, dict) else dict.fromkeys(maps, k)
    for m in maps:
        if min(np.atleast_1d(ks[m])) < 1:
            raise ValueError(f"--k must be at least 1, got {ks[m]}")
    return [
        Task(algorithm=a, map=m, pop=p, iters=i, seed=s,
             k=ks[m] if isinstance(ks[m], int) else tuple(int(x) for x in ks[m]))
        for m in maps for (p, i) in settings[m] for a in algorithms for s in range(seeds)
    ]


def run_task(task: Task) -> dict:
    """Plan every vehicle of the map alone with the task's algorithm; a JSON-able record."""
    kernels.load()  # a worker's first run must not be charged numba's start-up
    import scipy.signal  # noqa: F401 - nor the import of SSA's numpy chain (lfilter)
    world = load_map(task.map)
    vehicles = []
    for v, veh in enumerate(world.vehicles):
        prob = RouteProblem(world, veh.start, veh.goal, k=task.k_of(v))
        rng = np.random.Generator(np.random.PCG64(task.seed_sequence(v)))
        extra = {"ssa": {"compiled": False},  # timed as numpy, like its peers
                 "hssa": {"block": world.dim}}.get(task.algorithm, {})  # a whole waypoint
        opt = make(task.algorithm, lb=prob.lb, ub=prob.ub, pop=task.pop, iters=task.iters,
                   rng=rng, **extra)
        t0, c0 = time.perf_counter(), time.process_time()
        res = minimize(prob, opt)
        cpu, wall = time.process_time() - c0, time.perf_counter() - t0
        terms = {name: val[0] for name, val in prob.terms(res.x[None]).items()}
        vehicles.append({
            "cost": float(res.fun), "fuel": float(terms["fuel"]), "gap": float(terms["gap"]),
            "turns": float(terms["divergence"]), "collided": bool(terms["collided"]),
            "success": bool(terms["gap"] == 0.0 and not terms["collided"]),
            "nfev": int(res.nfev), "time": cpu, "wall": wall, "history": res.history.tolist(),
            "x": res.x.tolist(), "k": task.k_of(v),
        })
    # time: CPU seconds of this run (what the tables compare; immune to the other workers
    # sharing the machine), wall: elapsed seconds
    return {"key": task.key, "task": asdict(task), "vehicles": vehicles,
            "time": sum(v["time"] for v in vehicles), "wall": sum(v["wall"] for v in vehicles)}


# ---- results file: one JSON line per finished run, appended atomically -------------------

def load_results(path: Path) -> dict[str, dict]:
    """Finished runs by key. A torn last line (interrupted write) is cut off the file."""
    if not path.exists():
        return {}
    data = path.read_bytes()
    end = data.rfind(b"\n") + 1
    if end < len(data):
        log.warning("%s: dropping an unfinished last line (%d bytes)", path, len(data) - end)
        with open(path, "r+b") as f:
            f.truncate(end)
    out = {}
    for n, line in enumerate(data[:end].splitlines(), 1):
        try:
            rec = json.loads(line)
            out[rec["key"]] = rec
        except (ValueError, KeyError):
            log.warning("%s:%d: skipping an unreadable line", path, n)
    return out


def append_result(path: Path, record: dict) -> None:
    """One O_APPEND write of one whole line, so concurrent readers never see half a run."""
    line = (json.dumps(record, separators=(",", ":")) + "\n").encode("utf-8")
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, line)
    finally:
        os.close(fd)


# ---- executors ---------------------------------------------------------------------------

def execute(tasks: list[Task], workers: int | None = None,
            scheduler: str | None = None) -> Iterator[dict]:
    """Run tasks and yield their records as they finish: inline (workers == 1), on a local
    process pool (default: one worker per core), or on a Dask cluster (`tcp://host:port`)."""
    if not tasks:
        return
    if scheduler:
        yield from _execute_dask(tasks, scheduler)
        return
    workers = workers or os.cpu_count() or 1
    if workers == 1:
        for t in tasks:
            yield run_task(t)
        return
    from concurrent.futures import ProcessPoolExecutor, as_completed

    # Workers ignore Ctrl-C: the parent stops handing out runs and the ones in flight finish.
    pool = ProcessPoolExecutor(max_workers=workers, initializer=_worker_signals)
    try:
        futures = [pool.submit(run_task, t) for t in tasks]
        for f in as_completed(futures):
            yield f.result()
    finally:
        pool.shutdown(wait=False, cancel_futures=True)


def _worker_signals() -> None:
    """Ctrl-C is the parent's; SIGTERM ends a worker (a forked worker would otherwise inherit
    the command's SIGTERM-as-Ctrl-C handler and carry on with the next run)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _execute_dask(tasks: list[Task], scheduler: str) -> Iterator[dict]:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise RuntimeError(
            "--scheduler needs Dask distributed: pip install -e '.[compare]'"
        ) from None
    with Client(scheduler, timeout="10s") as client:
        futures = client.map(run_task, tasks, pure=False)
        for f in as_completed(futures):
            yield f.result()


# ---- the sweep ---------------------------------------------------------------------------

Progress = Callable[[int, int, float], None]  # (done, total, elapsed [s])


def sweep(tasks: list[Task], out: Path, *, workers: int | None = None,
          scheduler: str | None = None, progress: Progress | None = None) -> dict[str, dict]:
    """Run what `out/runs.jsonl` does not have yet; return the records of all `tasks`."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / RESULTS_FILE
    done = load_results(path)
    todo = [t for t in tasks if t.key not in done]
    have = len(tasks) - len(todo)
    if have:
        log.info("resuming: %d of %d runs already in %s", have, len(tasks), path)
    t0 = time.perf_counter()
    if progress:
        progress(have, len(tasks), 0.0)
    runs = execute(todo, workers, scheduler)
    try:
        for n, rec in enumerate(runs, 1):
            append_result(path, rec)
            done[rec["key"]] = rec
            if progress:
                progress(have + n, len(tasks), time.perf_counter() - t0)
    finally:
        runs.close()  # stop the executor now, also on Ctrl-C
    return {t.key: done[t.key] for t in tasks}
