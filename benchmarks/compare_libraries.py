"""Cross-check our optimizers against maintained libraries on OUR cost function at the same
budget: cost reached and evaluations per second, side by side.

mealpy 3.0.3 pins numpy <= 1.26 and niapy 2.7.1 conflicts with it, so each lives in its own
virtual environment under /tmp (never a project dependency); this script creates them on
first use (`--setup`) and runs itself inside them in `--worker` mode. A library that cannot
be installed or imported is reported as such. Both libraries call the objective once per
solution; ours evaluate whole populations.

    python benchmarks/compare_libraries.py --setup         # create the venvs (network)
    python benchmarks/compare_libraries.py [--pop 30 --iters 100 --seeds 3 --repeat 3 --map map1]

Each seed runs `--repeat` times (the same run, deterministic) and its fastest wall time
counts; evaluations per second are the median over seeds.

Every algorithm that either library has is run (mealpy has no glowworm; niapy has no SSA,
WOA or BBO). Where a library's variant differs from ours (read from their 3.0.3 / 2.7.1
sources; VARIANTS below, printed beside the table):
- greedy selection: mealpy's OriginalSSO, OriginalWOA, OriginalSCA, OriginalGWO and
  OriginalBBO keep a moved agent only if it is better than the one it replaces (ours, like
  the original papers, move the whole population); OriginalSSO also re-sorts the chain.
- velocity caps: mealpy's PSO caps velocities at 0.5 (ub - lb) and has a fixed inertia;
  niapy's PSO clamps them to [-1.5, 1.5] absolute with w = 0.7 (ours: Shi & Eberhart's
  0.9 -> 0.4, no cap).
- re-drawing: mealpy's PSO and SCA re-draw a coordinate that leaves the box uniformly inside
  it (ours clip); niapy repairs by reflection (PSO) or its task's repair (others).
- the bat: both libraries' BA is Yang's original (no improved variant; ours is EBA).
- niapy's GSO uses the paper's absolute step s = 0.03 (ours scale it to the box diagonal);
  niapy's SCA never moves (r1 is always 0 in 2.7.1).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
import types
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
# each with what our cost function imports (missions and planner.problem load geometry, FCL)
VENVS = {
    "mealpy": (Path("/tmp/venv-mealpy"), ["mealpy==3.0.3", "scipy", "numba", "python-fcl==0.7.0.11"]),
    "niapy": (Path("/tmp/venv-niapy"), ["niapy==2.7.1", "scipy", "numba", "python-fcl==0.7.0.11"]),
}
# our name -> (library, "module:Class"); the library's nearest equivalent
LIBRARY_ALGORITHMS = {
    "mealpy": {
        "ssa": "mealpy.swarm_based.SSO:OriginalSSO", "woa": "mealpy.swarm_based.WOA:OriginalWOA",
        "sca": "mealpy.math_based.SCA:OriginalSCA", "pso": "mealpy.swarm_based.PSO:OriginalPSO",
        "gwo": "mealpy.swarm_based.GWO:OriginalGWO", "bbo": "mealpy.bio_based.BBO:OriginalBBO",
        "iba": "mealpy.swarm_based.BA:OriginalBA",
    },
    "niapy": {
        "gso": "niapy.algorithms.basic:GlowwormSwarmOptimization",
        "sca": "niapy.algorithms.basic:SineCosineAlgorithm",
        "pso": "niapy.algorithms.basic:ParticleSwarmAlgorithm",
        "gwo": "niapy.algorithms.basic:GreyWolfOptimizer",
        "iba": "niapy.algorithms.basic:BatAlgorithm",
    },
}


VARIANTS = {
    ("mealpy", "ssa"): "greedy per salp, chain re-sorted",
    ("mealpy", "woa"): "greedy per whale",
    ("mealpy", "sca"): "greedy; out-of-box coordinates re-drawn",
    ("mealpy", "pso"): "velocity cap 0.5 (ub - lb), fixed w; out-of-box re-drawn",
    ("mealpy", "gwo"): "greedy per wolf",
    ("mealpy", "bbo"): "greedy per habitat, elites",
    ("mealpy", "iba"): "Yang's original BA (no EBA)",
    ("niapy", "gso"): "absolute step s = 0.03",
    ("niapy", "sca"): "r1 = 0: never moves (2.7.1)",
    ("niapy", "pso"): "velocity clamp [-1.5, 1.5], w = 0.7, reflect repair",
    ("niapy", "gwo"): "original update",
    ("niapy", "iba"): "Yang's original BA (no EBA)",
}


def load_problem(map_name: str, vehicle: int):
    """Our RouteProblem without running planner/__init__ (it pulls FCL, absent in the venvs)."""
    sys.path.insert(0, str(ROOT))
    if "planner" not in sys.modules:
        pkg = types.ModuleType("planner")
        pkg.__path__ = [str(ROOT / "planner")]
        sys.modules["planner"] = pkg
    from missions import load_map
    from planner import kernels
    from planner.problem import RouteProblem

    kernels.load()  # numba's start-up (and a first compile in a fresh venv) is not timed
    world = load_map(map_name)
    v = world.vehicles[vehicle]
    prob = RouteProblem(world, v.start, v.goal)
    warm_up(prob)
    return prob


def warm_up(prob, seconds: float = 2.0) -> None:
    """Keep the CPU busy on the cost function before anything is timed: the first second or
    so of a process here runs up to twice as slowly (the virtual CPU's clock ramping up)."""
    import numpy as np

    rng = np.random.default_rng(0)
    t_end = time.perf_counter() + seconds
    while time.perf_counter() < t_end:
        prob(rng.uniform(prob.lb, prob.ub, size=(50, prob.n_var)))


def _import(spec: str):
    mod, cls = spec.split(":")
    return getattr(__import__(mod, fromlist=[cls]), cls)


def worker(lib: str, cfg: dict) -> list[dict]:
    """Inside a library's venv: run its algorithms on our cost, one solution per call."""
    import numpy as np

    prob = load_problem(cfg["map"], cfg["vehicle"])
    out = []
    for ours, spec in LIBRARY_ALGORITHMS[lib].items():
        if cfg["algorithms"] and ours not in cfg["algorithms"]:
            continue
        for seed in range(cfg["seeds"]):
            walls = []
            for _ in range(cfg["repeat"]):  # the same run again: its fastest wall time counts
                calls = [0]

                def f(x, calls=calls):
                    calls[0] += 1
                    return float(prob(np.asarray(x, float)[None])[0])

                try:
                    cls = _import(spec)
                    t0 = time.perf_counter()
                    if lib == "mealpy":
                        from mealpy import FloatVar

                        problem = {"obj_func": f, "bounds": FloatVar(lb=prob.lb, ub=prob.ub),
                                   "minmax": "min", "log_to": None}
                        # mealpy evaluates the initial population, then pop per epoch
                        model = cls(epoch=cfg["iters"] - 1, pop_size=cfg["pop"])
                        best = model.solve(problem, seed=seed)
                        fun = float(best.target.fitness)
                    else:
                        from niapy.problems import Problem
                        from niapy.task import Task

                        class P(Problem):
                            def __init__(self):
                                super().__init__(dimension=prob.n_var, lower=prob.lb, upper=prob.ub)

                            def _evaluate(self, x):
                                return f(x)

                        task = Task(problem=P(), max_evals=cfg["pop"] * cfg["iters"])
                        _, fun = cls(population_size=cfg["pop"], seed=seed).run(task)
                        fun = float(fun)
                    walls.append(time.perf_counter() - t0)
                except Exception as e:  # noqa: BLE001 - report any library failure, keep going
                    out.append({"library": lib, "algorithm": ours, "impl": spec, "seed": seed,
                                "error": f"{type(e).__name__}: {e}"})
                    walls = []
                    break
            if walls:
                out.append({"library": lib, "algorithm": ours, "impl": spec, "seed": seed,
                            "fun": fun, "nfev": calls[0], "wall": min(walls)})
    return out


def ours(cfg: dict) -> list[dict]:
    import numpy as np

    from planner.optimizers import make, minimize

    prob = load_problem(cfg["map"], cfg["vehicle"])
    names = sorted({a for lib in LIBRARY_ALGORITHMS.values() for a in lib} | {"hssa"})
    out = []
    for name in names:
        if cfg["algorithms"] and name not in cfg["algorithms"]:
            continue
        for seed in range(cfg["seeds"]):
            walls = []
            for _ in range(cfg["repeat"]):  # the same run again: its fastest wall time counts
                opt = make(name, lb=prob.lb, ub=prob.ub, pop=cfg["pop"], iters=cfg["iters"],
                           rng=np.random.default_rng(seed))
                t0 = time.perf_counter()
                r = minimize(prob, opt)
                walls.append(time.perf_counter() - t0)
            out.append({"library": "ours", "algorithm": name, "impl": f"planner.{name}",
                        "seed": seed, "fun": float(r.fun), "nfev": r.nfev, "wall": min(walls)})
    return out


def setup() -> None:
    for lib, (venv, pkgs) in VENVS.items():
        if not (venv / "bin" / "python").exists():
            subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
        r = subprocess.run([str(venv / "bin" / "python"), "-m", "pip", "install", "-q", *pkgs],
                           capture_output=True, text=True)
        print(f"{lib}: {'installed' if r.returncode == 0 else 'FAILED: ' + r.stderr[-300:]}")


def run_library(lib: str, cfg: dict) -> list[dict] | str:
    py = VENVS[lib][0] / "bin" / "python"
    if not py.exists():
        return f"{lib} not installed (run with --setup; venv {VENVS[lib][0]})"
    r = subprocess.run([str(py), __file__, "--worker", lib, json.dumps(cfg)],
                       capture_output=True, text=True,
                       # its own numba cache: the venv's numpy differs from the project's
                       env={**os.environ, "PYTHONPATH": "", "NUMBA_CACHE_DIR": str(VENVS[lib][0] / "numba")})
    if r.returncode != 0:
        return f"{lib} failed: {r.stderr.strip().splitlines()[-1] if r.stderr else r.returncode}"
    return json.loads(r.stdout.strip().splitlines()[-1])


def _rate(rs: list[dict]) -> float:
    """Evaluations per second: the median over runs (one slow run on a shared machine does
    not decide it)."""
    import statistics

    return statistics.median(r["nfev"] / r["wall"] for r in rs)


def summarise(rows: list[dict]) -> list[str]:
    import numpy as np

    by = {}
    for r in rows:
        by.setdefault((r["algorithm"], r["library"]), []).append(r)
    from scipy.stats import mannwhitneyu

    lines = ["| algorithm | library | implementation | cost mean ± std | best | evals | "
             "evals/s (median) | p vs ours | variant |", "|---|---|---|---|---|---|---|---|---|"]
    for (alg, lib), rs in sorted(by.items()):
        errs = [r["error"] for r in rs if "error" in r]
        if errs:
            lines.append(f"| {alg} | {lib} | {rs[0]['impl']} | error: {errs[0][:80]} | | | |")
            continue
        f = np.array([r["fun"] for r in rs])
        ev = np.mean([r["nfev"] for r in rs])
        rate = _rate(rs)
        mine = [r["fun"] for r in by.get((alg, "ours"), []) if "error" not in r]
        p = ("—" if lib == "ours" or len(mine) < 2 or len(f) < 2 else
             f"{mannwhitneyu(mine, f, alternative='two-sided').pvalue:.2g}")
        sd = f.std(ddof=1) if len(f) > 1 else float("nan")
        lines.append(f"| {alg} | {lib} | {rs[0]['impl']} | {f.mean():.3f} ± {sd:.3f} | "
                     f"{f.min():.3f} | {ev:.0f} | {rate:,.0f} | {p} | "
                     f"{VARIANTS.get((lib, alg), '')} |")
    return lines


def main() -> int:
    if len(sys.argv) > 1 and sys.argv[1] == "--worker":
        print(json.dumps(worker(sys.argv[2], json.loads(sys.argv[3]))))
        return 0
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0].replace("\n", " "))
    ap.add_argument("--setup", action="store_true", help="create/refresh the library venvs")
    ap.add_argument("--map", default="map1")
    ap.add_argument("--vehicle", type=int, default=0)
    ap.add_argument("--pop", type=int, default=30)
    ap.add_argument("--iters", type=int, default=100)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--repeat", type=int, default=3, help="runs per seed; the fastest counts")
    ap.add_argument("--algorithms", default="", help="comma-separated (default: all)")
    args = ap.parse_args()
    if args.setup:
        setup()
    cfg = {"map": args.map, "vehicle": args.vehicle, "pop": args.pop, "iters": args.iters,
           "seeds": args.seeds, "repeat": args.repeat,
           "algorithms": [a for a in args.algorithms.split(",") if a]}
    rows = ours(cfg)
    notes = []
    for lib in VENVS:
        got = run_library(lib, cfg)
        if isinstance(got, str):
            notes.append(got)
        else:
            rows += got
    print(f"compare_libraries: {args.map} vehicle {args.vehicle + 1}, pop {args.pop} x "
          f"{args.iters} iterations = {args.pop * args.iters} evaluations, {args.seeds} seeds")
    print("\n".join(summarise(rows)))
    ssa = [r for r in rows if r["algorithm"] == "ssa" and "error" not in r]
    ours_ssa = [r for r in ssa if r["library"] == "ours"]
    meal_ssa = [r for r in ssa if r["library"] == "mealpy"]
    if ours_ssa and meal_ssa:
        speed = _rate(ours_ssa) / _rate(meal_ssa)
        cost_o = sum(r["fun"] for r in ours_ssa) / len(ours_ssa)
        cost_m = sum(r["fun"] for r in meal_ssa) / len(meal_ssa)
        print(f"\nSSA: ours {speed:.0f}x mealpy's evaluations/s (target >= 50x: "
              f"{'met' if speed >= 50 else 'MISSED'}); mean cost ours {cost_o:.3f} vs mealpy "
              f"{cost_m:.3f} ({'no worse' if cost_o <= cost_m else 'WORSE'}).")
    for n in notes:
        print(f"note: {n}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
