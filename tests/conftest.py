"""Test helpers that stand for peers we did not write (tests/peers) are importable from
every test module.

Run in parallel (pytest-xdist, the default `-n 2`), the planner's numba kernels are compiled
once, by a background process started before the workers (about 35 s of one core on a fresh
clone, two seconds from the cache): the workers run the tests that never plan first
(tests/sim, tests/missions) and wait for it before the first test that may, instead of each
compiling the same kernels at once. In the same way the one picture test's ~45 s of headless
Chromium (tests/peers/recording_picture.py) renders in the background, started once the workers
have collected, and that test runs last."""

import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).with_name("peers")))

import recording_picture  # noqa: E402 - from tests/peers, on the path just above

ROOT = Path(__file__).resolve().parents[1]
WARM = "SALPGCS_TEST_KERNELS_WARM"  # the file the background compile creates when done
PLANNING = ("gcs", "geometry", "planner", "study")  # test directories that may compile kernels
ORDER = ("sim", "missions")  # first: they never plan
PICTURE_TEST = "test_the_recording_renders_to_a_picture_that_is_not_blank"  # last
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


def pytest_configure(config):
    if getattr(config.option, "numprocesses", None) and not hasattr(config, "workerinput"):
        config._kernels_dir = tempfile.mkdtemp(prefix="salpgcs-kernels-")
        done = Path(config._kernels_dir) / "warm"
        os.environ[WARM] = str(done)  # the workers inherit it
        os.environ[recording_picture.ENV] = tempfile.mkdtemp(prefix="salpgcs-picture-")
        config._kernels_warmup = subprocess.Popen(  # waited for in pytest_unconfigure
            [sys.executable, "-c", WARM_UP, str(done)],
            cwd=ROOT, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL)


def pytest_unconfigure(config):
    job = getattr(config, "_picture_job", None)
    if job is not None:
        recording_picture.stop(job)
    proc = getattr(config, "_kernels_warmup", None)
    if proc is not None:
        proc.kill()
        proc.wait()
        shutil.rmtree(config._kernels_dir, ignore_errors=True)
        shutil.rmtree(os.environ[recording_picture.ENV], ignore_errors=True)


def _group(item) -> str:
    parts = Path(str(item.path)).relative_to(ROOT / "tests").parts
    return parts[0] if len(parts) > 1 else ""


def _is_picture(item) -> bool:
    return item.name == PICTURE_TEST


def pytest_collection_modifyitems(items):
    """The tests that never plan first, the picture test last (a stable sort: the same order in
    every worker)."""
    items.sort(key=lambda it: (_is_picture(it),
                               ORDER.index(_group(it)) if _group(it) in ORDER else len(ORDER)))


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
