"""Each test's wall time and CPU (setup to teardown: this process, its threads, and the child
processes it waited for, e.g. a `sim serve` it stopped), summed by module. Background
processes that are not waited for escape it (benchmarks/suite_cpu.py counts those).

    PYTHONPATH=benchmarks python -m pytest -q -p per_test_cpu tests/sim tests/missions
    python benchmarks/per_test_cpu.py [N]      (the N costliest tests; default 30)

Each xdist worker writes its rows to $PER_TEST_CPU.WORKER.json (default
/tmp/per_test_cpu.gw0.json, ...; a run removes the last run's first)."""

from __future__ import annotations

import collections
import glob
import json
import os
import resource
import sys
import time

import pytest

OUT = os.environ.get("PER_TEST_CPU", "/tmp/per_test_cpu")
_rows: dict[str, tuple[float, float, float]] = {}  # test id -> (wall, own CPU, children's CPU)


def _cpu() -> tuple[float, float]:
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime, children.ru_utime + children.ru_stime


def pytest_configure(config):
    if "PYTEST_XDIST_WORKER" not in os.environ:  # the main process, before any worker starts
        for old in glob.glob(f"{OUT}.*.json"):
            os.remove(old)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    wall, (own, children) = time.monotonic(), _cpu()
    yield
    own1, children1 = _cpu()
    _rows[item.nodeid] = (time.monotonic() - wall, own1 - own, children1 - children)


def pytest_sessionfinish(session):
    if _rows:
        with open(f"{OUT}.{os.environ.get('PYTEST_XDIST_WORKER', 'main')}.json", "w") as f:
            json.dump(_rows, f)


def main(argv: list[str]) -> int:
    rows: dict[str, list[float]] = {}
    for path in glob.glob(f"{OUT}.*.json"):
        rows.update(json.load(open(path)))
    if not rows:
        print(f"no rows in {OUT}.*.json: run pytest with -p per_test_cpu first", file=sys.stderr)
        return 1
    by_module = collections.defaultdict(lambda: [0.0, 0.0, 0.0, 0])
    for test, (wall, own, children) in rows.items():
        m = by_module[test.split("::")[0]]
        m[0], m[1], m[2], m[3] = m[0] + wall, m[1] + own, m[2] + children, m[3] + 1
    own = sum(r[1] for r in rows.values())
    children = sum(r[2] for r in rows.values())
    print(f"{len(rows)} tests: wall {sum(r[0] for r in rows.values()):.1f} s, CPU {own:.1f} s"
          f" in the test processes + {children:.1f} s in their children = {own + children:.1f} s")
    print(f"{'wall':>6} {'own':>6} {'child':>6} {'tests':>5}  module")
    for module, (wall, o, c, n) in sorted(by_module.items(), key=lambda kv: -kv[1][1] - kv[1][2]):
        print(f"{wall:6.1f} {o:6.1f} {c:6.1f} {n:5d}  {module}")
    print(f"\n{'wall':>6} {'own':>6} {'child':>6}  test")
    for test, (wall, o, c) in sorted(rows.items(), key=lambda kv: -kv[1][1] - kv[1][2])[
            :int(argv[0]) if argv else 30]:
        print(f"{wall:6.2f} {o:6.2f} {c:6.2f}  {test}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
