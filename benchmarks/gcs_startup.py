"""`gcs plan --map map2` as a whole process: medians of wall and CPU time over N runs, for
this tree and (with --rev) the tree at a git revision side by side, runs interleaved; then
which heavy packages each loads and what importing them costs (python -X importtime).

    python benchmarks/gcs_startup.py [--runs 7] [--rev main~5] [--short]

(--short: only the two `gcs plan` rows and the timeline, for a quiet moment on a shared
machine.)

Rows:
- `gcs plan` the whole command: parse, plan, plan file, Rerun recording (written by a second
  process, forked once the command's imports are done, which imports rerun while the first
  plans, gcs.recording_writer.RecordingWriter);
- `... no recording` the same process with the recording not written (gcs.recording's
  write_plan_recording a no-op, no RecordingWriter: rerun is never imported);
- `... numba JIT kernels` the whole command with SALPGCS_KERNELS=jit: the kernels from numba's
  cache instead of the ahead-of-time module (planner/compiled.py; trees before it: the same);
- `floor` python + numpy + the planner's kernels made ready (kernels.load()), what any
  planning process pays before it plans; `numpy + numba` numba's import alone;
- `import rerun`: python + numpy + rerun (the writer, forked with numpy imported, pays this
  less python + numpy before it writes);
- `python` the interpreter alone.

Then the timeline of the whole command, both processes on one clock (SALPGCS_TRACE: each
traces its steps, gcs.recording_writer.trace): when the program forks the writer, plans,
writes the plan file and sends the job, and hears "written"; when the writer has imported rerun
and gcs.recording, read the job and closed the recording; and when the command ends. Trees
before the trace have only the end.

Then the stages of one `gcs plan` run in one process (wall and CPU seconds of each, from
perf_counter and process_time): the imports, kernels.load() (nothing with the ahead-of-time
module; numba's set-up on the first compiled call, then each kernel from its cache without),
planning, the recording (importing rerun, writing), the plan file, and the exit (Python's
finalization, with and without gc.freeze()).

Run as a user would have it: bytecode caches on (PYTHONDONTWRITEBYTECODE removed; the .pyc
go to a temporary PYTHONPYCACHEPREFIX, not into the tree), the kernels compiled (one
unmeasured run first; a fresh --rev tree compiles its kernels once, about a minute, and is
kept in the temporary directory for the next run). Figures on a shared machine are noisy:
compare the columns of one run.
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TMP = Path(tempfile.gettempdir()) / "gcs-startup"
PLAN = ["-m", "gcs", "plan", "--map", "map2", "--seed", "0", "--quiet"]
NO_RECORDING = ("import sys, gcs.recording as r, gcs.cmd_plan as c;"
                " r.write_plan_recording = lambda *a: None;"
                " w = getattr(c, 'RecordingWriter', None);"  # older trees have none
                " w and setattr(w, 'worth_it', staticmethod(lambda: False));"
                " from gcs.cli import main; sys.exit(main())")
FLOOR = "import numpy, planner.kernels as k; k.load()"
JIT = {"SALPGCS_KERNELS": "jit"}
STAGES = """import time, gc, sys
marks = [("start", time.perf_counter(), time.process_time())]
def mark(name):
    marks.append((name, time.perf_counter(), time.process_time()))
import numpy; mark("import numpy")
import gcs.cmd_plan; mark("import gcs.cmd_plan (planner, FCL; numba if JIT)")
from planner import kernels, plan_routes, save_plan
kernels.load(); mark("kernels.load()")
from missions import load_map
world = load_map("map2"); plan = plan_routes(world, seed=0); mark("plan_routes")
import rerun; mark("import rerun")
from gcs.recording import write_plan_recording
write_plan_recording(sys.argv[1] + "/s.rrd", world, plan); mark("write the recording")
save_plan(plan, sys.argv[1] + "/s.json"); mark("write the plan file")
if sys.argv[2] == "freeze":
    gc.freeze()
for (_, w0, c0), (name, w1, c1) in zip(marks, marks[1:]):
    print(f"{name}\t{w1 - w0}\t{c1 - c0}")
print(f"exit\t{time.time()}", flush=True)
"""
PACKAGES = ["numpy", "numba", "planner.compiled", "scipy", "scipy.interpolate", "scipy.spatial", "fcl",
            "rerun", "pymavlink", "matplotlib", "planner.multi", "gcs.recording"]


def tree_at(rev: str) -> Path:
    """A detached worktree of `rev` in the temporary directory (kept: its numba cache too)."""
    sha = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--verify", f"{rev}^{{commit}}"],
                         capture_output=True, text=True, check=True).stdout.strip()
    where = TMP / f"tree-{sha[:12]}"
    if not where.exists():
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(where), sha],
                       capture_output=True, check=True)
    return where


def env_for(tree: Path, extra: dict | None = None) -> dict:
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONDONTWRITEBYTECODE", "SALPGCS_TRACE", *JIT)}
    env.update(PYTHONPATH=str(tree), PYTHONPYCACHEPREFIX=str(TMP / "pyc"), **(extra or {}))
    return env


def commands(out: Path) -> dict[str, tuple[list[str], dict]]:
    """name -> (command, extra environment)"""
    files = ["--out", str(out / "p.json"), "--rrd", str(out / "p.rrd")]
    return {
        "gcs plan --map map2": ([sys.executable, *PLAN, *files], {}),
        "... no recording": ([sys.executable, "-c", NO_RECORDING, *PLAN[2:], *files], {}),
        "... numba JIT kernels": ([sys.executable, *PLAN, *files], JIT),
        "floor: numpy + kernels": ([sys.executable, "-c", FLOOR], {}),
        "numpy + numba": ([sys.executable, "-c", "import numpy, numba"], {}),
        "import rerun": ([sys.executable, "-c", "import numpy, rerun"], {}),
        "python": ([sys.executable, "-c", "pass"], {}),
    }


def timed(cmd: tuple[list[str], dict], tree: Path, cwd: Path) -> tuple[float, float]:
    """(wall, CPU) seconds of one run of `cmd` (command, extra environment) in `tree`."""
    cmd, extra = cmd
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run(cmd, env=env_for(tree, extra), cwd=cwd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode != 0:
        sys.exit(f"{' '.join(cmd)} in {tree} failed ({p.returncode}): {p.stderr.strip()}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def import_times(tree: Path, out: Path) -> dict[str, float | None]:
    """Seconds (inclusive) of the first import of each of PACKAGES by `gcs plan`, None if the
    command does not import it."""
    cmd = [sys.executable, "-X", "importtime", *PLAN, "--out", str(out / "p.json"), "--rrd",
           str(out / "p.rrd")]
    err = subprocess.run(cmd, env=env_for(tree), cwd=out, capture_output=True,
                         text=True).stderr
    found: dict[str, float | None] = dict.fromkeys(PACKAGES)
    for m in re.finditer(r"import time:\s+\d+ \|\s+(\d+) \|\s*([\w.]+)", err):
        if m[2] in found and found[m[2]] is None:
            found[m[2]] = int(m[1]) / 1e6
    return found


def timeline(trees: dict[str, Path], out: Path, runs: int) -> dict[str, dict[str, float]]:
    """Per tree, median seconds from the start of `gcs plan` to each event its processes
    trace, and to its end (the parent sees the process exit); the trees' runs interleaved."""
    found: dict[str, dict[str, list[float]]] = {t: {} for t in trees}
    trace = out / "trace"
    cmd = [sys.executable, *PLAN, "--out", str(out / "p.json"), "--rrd", str(out / "p.rrd")]
    for _ in range(runs):
        for t, tree in trees.items():
            trace.unlink(missing_ok=True)
            t0 = time.time()
            subprocess.run(cmd, env=env_for(tree, {"SALPGCS_TRACE": str(trace)}), cwd=out,
                           capture_output=True, check=True)
            end = time.time()
            lines = trace.read_text().splitlines() if trace.exists() else []
            for at, _, event in (line.partition(" ") for line in lines):
                found[t].setdefault(event, []).append(float(at) - t0)
            found[t].setdefault("(the command ends)", []).append(end - t0)
    return {t: dict(sorted(((k, statistics.median(v)) for k, v in events.items()),
                           key=lambda kv: kv[1])) for t, events in found.items()}


def stages(tree: Path, out: Path, runs: int) -> dict[str, tuple[float, float]]:
    """Median (wall, CPU) seconds of each stage of STAGES over `runs` runs; the exit's wall
    time (from the last line to the end of the process) with and without gc.freeze()."""
    found: dict[str, list[tuple[float, float]]] = {}
    for _ in range(runs):
        for how in ("", "freeze"):
            t0 = time.perf_counter()
            p = subprocess.run([sys.executable, "-c", STAGES, str(out), how], env=env_for(tree),
                               cwd=out, capture_output=True, text=True, check=True)
            end, wall = time.time(), time.perf_counter() - t0
            rows = [line.split("\t") for line in p.stdout.splitlines()]
            if how:
                found.setdefault("exit after gc.freeze()", []).append((end - float(rows[-1][1]), 0))
                continue
            found.setdefault("exit", []).append((end - float(rows[-1][1]), 0))
            for name, w, c in rows[:-1]:
                found.setdefault(name, []).append((float(w), float(c)))
            found.setdefault("whole process", []).append((wall, 0))
    return {k: (statistics.median(w for w, _ in v), statistics.median(c for _, c in v))
            for k, v in found.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=7, help="runs of each command (default 7)")
    ap.add_argument("--rev", help="also time the tree at this git revision, side by side")
    ap.add_argument("--short", action="store_true",
                    help="only `gcs plan` with and without the recording, and the timeline")
    args = ap.parse_args()
    TMP.mkdir(exist_ok=True)
    trees = {"this tree": ROOT}
    if args.rev:
        trees[args.rev] = tree_at(args.rev)
    out = Path(tempfile.mkdtemp(prefix="run-", dir=TMP))
    cmds = commands(out)
    if args.short:
        cmds = dict(list(cmds.items())[:2])
    for name, tree in trees.items():  # warm: numba's cache, the .pyc files
        print(f"warming {name} ({tree}) ...", file=sys.stderr, flush=True)
        for cmd in cmds.values():
            timed(cmd, tree, out)
    samples = {(c, t): [] for c in cmds for t in trees}
    loads = []
    for i in range(args.runs):
        print(f"run {i + 1}/{args.runs}", file=sys.stderr, flush=True)
        loads.append(os.getloadavg()[0])
        for c, cmd in cmds.items():
            for t, tree in trees.items():  # interleaved: the load is shared alike
                samples[c, t].append(timed(cmd, tree, out))
    print(f"median of {args.runs} runs, wall / CPU seconds (python {sys.version.split()[0]},"
          f" {os.cpu_count()} cores, load {statistics.median(loads):.1f}: 1-minute average at"
          f" each run's start, {min(loads):.1f}-{max(loads):.1f})")
    head = f"{'':28}" + "".join(f"{t:>22}" for t in trees)
    if args.rev:
        head += f"{'wall ratio':>12}"
    print(head)
    for c in cmds:
        row = f"{c:28}"
        med = {}
        for t in trees:
            wall = statistics.median(s[0] for s in samples[c, t])
            cpu = statistics.median(s[1] for s in samples[c, t])
            med[t] = wall
            row += f"{wall:>13.2f} / {cpu:5.2f}"
        if args.rev:
            row += f"{med['this tree'] / med[args.rev]:>12.2f}"
        print(row)
    print(f"\ntimeline of `gcs plan` (both processes), median s from its start over {args.runs}"
          " runs")
    lines = timeline(trees, out, args.runs)
    print(f"{'':42}" + "".join(f"{t:>22}" for t in trees))
    for event in {e: None for t in trees for e in lines[t]}:
        print(f"{event:42}" + "".join(
            f"{lines[t][event]:>22.3f}" if event in lines[t] else f"{'-':>22}" for t in trees))
    if args.short:
        return
    print(f"\nstages of one `gcs plan` in one process, median of {args.runs}, wall / CPU s"
          " (the exit: wall only)")
    split = {t: stages(tree, out, args.runs) for t, tree in trees.items()}
    print(f"{'':42}" + "".join(f"{t:>22}" for t in trees))
    for name in split["this tree"]:
        cells = (split[t].get(name, (0.0, 0.0)) for t in trees)
        print(f"{name:42}" + "".join(f"{w:>13.3f} / {c:5.3f}" for w, c in cells))
    print("\nimport time of each package in `gcs plan` (inclusive, s; - not imported)")
    imports = {t: import_times(tree, out) for t, tree in trees.items()}
    print(f"{'':28}" + "".join(f"{t:>22}" for t in trees))
    for pkg in PACKAGES:
        print(f"{pkg:28}" + "".join(
            f"{'-' if imports[t][pkg] is None else format(imports[t][pkg], '.2f'):>22}"
            for t in trees))


if __name__ == "__main__":
    main()
