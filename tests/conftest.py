"""Test helpers that stand for peers we did not write (tests/peers) are importable from
every test module.

Run in parallel (pytest-xdist, `-n` in pyproject's addopts), the planner's numba kernels are
compiled once, by a background process started before the workers, unless the ahead-of-time
module for these sources is built (by `pip install`, setup.py; it holds every type the planner
calls them with): about 35 s of one core where nothing is compiled yet (a tree whose kernels
changed since the install), two seconds from numba's cache. A test that may plan waits for
it before it starts, and while nothing is cached yet the tests that never plan (tests/sim, tests/missions) run
first, instead of each worker compiling the same kernels at once. In the same way the one
picture test's ~8 s of headless Chromium (tests/peers/recording_picture.py) renders in the
background, started once the workers have collected, and that test runs last.

Bytecode: our modules are compiled once, here, before the workers start, and the workers keep
pytest's rewritten test modules, although PYTHONDONTWRITEBYTECODE may be set: otherwise every
worker compiles every module it imports and every `sim`/`gcs` process its own (about 2 s of CPU
a worker, 0.1 s a process; __pycache__ is git-ignored).

Order: tests start longest first, by their durations in tests/durations.json (rewritten by
`python -m pytest --store-durations`), so that the workers finish together rather than one
running a long test alone at the end. Tests not in that file count as longest: a new slow test
must not be the last to start. The tests of a module that share a module-scoped fixture are one
unit (an xdist_group, `--dist loadgroup`), so the fixture is built once, not once per worker;
so are all the tests of a directory in ONE_UNIT, which share what a process caches."""

import compileall
import contextlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).with_name("peers")))

import recording_picture  # noqa: E402 - from tests/peers, on the path just above

ROOT = Path(__file__).resolve().parents[1]
DURATIONS = Path(__file__).with_name("durations.json")  # [s] per test id, setup to teardown
UNKNOWN = 1e9  # [s] the duration of a test not in DURATIONS: it starts first
WARM = "SALPGCS_TEST_KERNELS_WARM"  # the file the background compile creates when done
COLD = "SALPGCS_TEST_KERNELS_COLD"  # "1": no kernels cached when the run started
PLANNING = ("gcs", "geometry", "planner", "study")  # test directories that may compile kernels
ORDER = ("sim", "missions")  # first while the kernels compile: they never plan
# test directories that are one unit: their tests share what a process computes once (tests/study:
# the shortest-path references of maps 1-4, the imports of scipy.stats and matplotlib; spread
# over three workers each paid them, ~1.5 s of CPU a worker)
ONE_UNIT = ("study",)
PICTURE_TEST = "test_the_recording_renders_to_a_picture_that_is_not_blank"  # last
SOURCES = ("geometry", "missions", "planner", "study", "gcs", "sim", "tests")  # compiled once
REWRITTEN = re.compile(r"(^|/)(test_[^/]*|conftest)\.py$")  # pytest compiles these its own way
# kernels.load() and tiny plans of 3D, 2D and convex-obstacle maps: the kernels in every type
# the planner calls them with (kernels.load() alone leaves some to the first real plan)
WARM_UP = """import sys
try:
    from missions import load_map
    from planner import kernels, plan_routes
    kernels.load()
    for name in ("map2", "map2d", "rocks"):
        plan_routes(load_map(name), pop=4, iters=2)
finally:
    open(sys.argv[1], "w").close()
"""
_durations: dict[str, float] = {}  # --store-durations: what this run measured
sys.dont_write_bytecode = False  # pytest's rewritten test modules are kept (see the docstring)
# the `sim` and `gcs` processes the tests start import this tree, whatever is installed
os.environ["PYTHONPATH"] = os.pathsep.join(
    [str(ROOT), *(p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p)])


def pytest_addoption(parser):
    parser.addoption("--store-durations", action="store_true",
                     help="write each test's duration to tests/durations.json, which orders"
                          " the tests (longest first)")


def _kernels_cached() -> bool:
    """The planner's kernels are compiled ahead of time for these sources (planner.compiled),
    or numba has cached them (next to them, or under NUMBA_CACHE_DIR)."""
    from planner import compiled

    if compiled.built():
        return True
    where = os.environ.get("NUMBA_CACHE_DIR")
    found = (Path(where).rglob("kernels.*.nbi") if where else
             (ROOT / "planner" / "__pycache__").glob("kernels.*.nbi"))
    return next(iter(found), None) is not None


def compiled_ahead_of_time() -> bool:
    """The ahead-of-time module for these sources is built (planner.compiled): it holds the
    kernels in every type of their warm_calls, the warm-up's plans would only load it (~1 s
    of CPU, and the planning tests waiting for it)."""
    from planner import compiled

    return compiled.built() and os.environ.get(compiled.ENV, "").lower() != "jit"


def pytest_configure(config):
    # pytest's last look for unraisable exceptions collects garbage five times over the whole
    # heap (0.16 s each in a worker: ~2.4 s of CPU a run); once finds what our tests leave
    with contextlib.suppress(ImportError):
        from _pytest.unraisableexception import gc_collect_iterations_key

        config.stash[gc_collect_iterations_key] = 1
    if not hasattr(config, "workerinput"):  # once, in the main process
        for d in SOURCES:
            compileall.compile_dir(ROOT / d, quiet=2, rx=REWRITTEN)
    if getattr(config.option, "numprocesses", None) and not hasattr(config, "workerinput"):
        config._kernels_dir = tempfile.mkdtemp(prefix="salpgcs-kernels-")
        done = Path(config._kernels_dir) / "warm"
        os.environ[WARM] = str(done)  # the workers inherit these
        os.environ[COLD] = "0" if _kernels_cached() else "1"
        os.environ[recording_picture.ENV] = tempfile.mkdtemp(prefix="salpgcs-picture-")
        if compiled_ahead_of_time():  # every type the planner calls them with: no warm-up
            done.touch()
            return
        config._kernels_warmup = subprocess.Popen(  # waited for in pytest_unconfigure
            [sys.executable, "-c", WARM_UP, str(done)],
            cwd=ROOT, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
            start_new_session=True)  # its group: with the ahead-of-time build it starts


def pytest_unconfigure(config):
    job = getattr(config, "_picture_job", None)
    if job is not None:
        recording_picture.stop(job)
    proc = getattr(config, "_kernels_warmup", None)
    if proc is not None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)  # the warm-up and any build it started
        proc.wait()
    if hasattr(config, "_kernels_dir"):
        shutil.rmtree(config._kernels_dir, ignore_errors=True)
        shutil.rmtree(os.environ[recording_picture.ENV], ignore_errors=True)


def _group(item) -> str:
    parts = Path(str(item.path)).relative_to(ROOT / "tests").parts
    return parts[0] if len(parts) > 1 else ""


def _is_picture(item) -> bool:
    return item.name == PICTURE_TEST


def _shares_a_fixture(item) -> bool:
    """The test uses a fixture built once for its module."""
    info = getattr(item, "_fixtureinfo", None)
    return info is not None and any(d and d[-1].scope == "module"
                                    for d in info.name2fixturedefs.values())


def pytest_collection_modifyitems(items):
    """Units (one test, or a module's tests sharing a fixture) longest first; while nothing is
    cached, the tests that never plan first; the picture test last. A stable sort on what every
    worker reads alike: the same order in every worker, as xdist requires."""
    known = json.loads(DURATIONS.read_text()) if DURATIONS.exists() else {}
    units: dict[str, list] = {}
    for item in items:
        if _group(item) in ONE_UNIT and not _is_picture(item):
            where = f"tests/{_group(item)}"
            item.add_marker(pytest.mark.xdist_group(where))
            units.setdefault(where, []).append(item)
        elif _shares_a_fixture(item) and not _is_picture(item):  # (it runs last, alone)
            module = item.nodeid.split("::")[0]
            item.add_marker(pytest.mark.xdist_group(module))
            units.setdefault(module, []).append(item)
        else:
            units[item.nodeid] = [item]
    cold = os.environ.get(COLD) == "1"

    def key(unit):
        tier = ORDER.index(_group(unit[0])) if cold and _group(unit[0]) in ORDER else len(ORDER)
        return (any(map(_is_picture, unit)), tier,
                -sum(known.get(it.nodeid, UNKNOWN) for it in unit))

    items[:] = [it for unit in sorted(units.values(), key=key) for it in unit]


def pytest_runtest_logreport(report):
    """(The main process sees every worker's reports.) Setup, call and teardown summed."""
    nodeid = report.nodeid.split("@")[0]  # loadgroup's "@group" suffix off
    _durations[nodeid] = _durations.get(nodeid, 0.0) + report.duration


def pytest_sessionfinish(session):
    """--store-durations: this run's durations into tests/durations.json (the others kept)."""
    config = session.config
    if config.getoption("store_durations") and not hasattr(config, "workerinput") and _durations:
        known = json.loads(DURATIONS.read_text()) if DURATIONS.exists() else {}
        known.update({k: round(v, 2) for k, v in _durations.items()})
        DURATIONS.write_text(json.dumps(dict(sorted(known.items())), indent=0) + "\n")


def pytest_xdist_node_collection_finished(node, ids):
    """In the main process, when the first worker has collected: the picture job starts if
    the picture test is among the tests (pytest_unconfigure ends it, after every test)."""
    config = node.config
    if getattr(config, "_picture_job", False) is not False:
        return
    config._picture_job = None
    if any(i.endswith(PICTURE_TEST) for i in ids) and recording_picture.available():
        config._picture_job = recording_picture.start(
            Path(os.environ[recording_picture.ENV]), os.environ.get(WARM))


def pytest_runtest_setup(item):
    done = os.environ.get(WARM)
    if done and _group(item) in PLANNING:
        deadline = time.monotonic() + 600  # a compile that never ends fails the tests instead
        while not os.path.exists(done) and time.monotonic() < deadline:
            time.sleep(0.1)
