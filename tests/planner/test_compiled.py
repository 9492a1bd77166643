"""The kernels compiled ahead of time (planner/compiled.py): what names the module, the type
check that picks a compiled function, the switch to numba's JIT, and the same numbers both ways."""

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from geometry import Box, pack
from planner import compiled
from planner.kernels import RouteSpec

ROOT = Path(__file__).resolve().parents[2]


def test_every_kernel_module_is_compiled_and_hashed():
    """A module with kernels that planner.compiled did not know would be left to the JIT; one
    whose source is not in the hash would keep a stale module after an edit."""
    with_kernels = {f"planner.{p.stem}" for p in (ROOT / "planner").rglob("*.py")
                    if re.search(r"^@njit\(", p.read_text(), re.M)}
    assert with_kernels == set(compiled.KERNEL_MODULES)
    for mod in compiled.KERNEL_MODULES:
        assert mod.replace(".", "/") + ".py" in compiled.SOURCES
    assert "geometry/packed.py" in compiled.SOURCES  # the NamedTuple the kernels take


def test_argument_types_told_apart_as_numba_does():
    """Two arguments get the same key exactly when numba types them alike: a call is never
    sent to a function compiled for other types (which would read the memory wrongly)."""
    import numba

    a = np.zeros((4, 3))
    ro = a.copy()
    ro.flags.writeable = False
    obs = pack([Box(lo=np.ones(3), hi=np.full(3, 2.0))], 3)
    values = [a, a[:, :2], a.T, np.asfortranarray(a), ro, a.astype(np.float32), np.zeros(4),
              np.zeros((4, 3), np.int64), np.zeros((2, 2, 2)), np.ones(2, np.bool_), 1.0,
              np.float64(2.0), 3, np.int64(4), True, np.bool_(False), obs,
              RouteSpec.of(a[0], a[1], 0.7, np.ones(5), 0.0, 0.5, 0.5), (a, 1.0)]
    for x in values:
        for y in values:
            assert (compiled._key(x) == compiled._key(y)) == (numba.typeof(x) == numba.typeof(y)), (x, y)


CHECK = """
import sys
import numpy as np
from planner import compiled, kernels
kernels.load()
assert compiled.mode() == "aot", compiled.mode()
assert "numba" not in sys.modules
rng = np.random.default_rng(5)
X, food = rng.random((6, 3)), rng.random(3)
lb, ub, c2, c3 = np.zeros(3), np.ones(3), rng.random((6, 3)), rng.random((6, 3))
def chain(X, food, lb, ub):
    out = np.empty_like(X)
    kernels.salp_chain(X, food, 0.7, lb, ub, c2.astype(X.dtype), c3.astype(X.dtype), out)
    return out
ahead = chain(X, food, lb, ub)
# float32 was not compiled ahead of time: that call goes to numba's JIT, the others do not
f32 = chain(*(v.astype(np.float32) for v in (X, food, lb, ub)))
assert "numba" in sys.modules and compiled.mode() == "aot"
assert np.allclose(f32, ahead, atol=1e-5)
assert isinstance(kernels.salp_chain, compiled._Kernel)
assert not kernels.route_costs.jit.signatures  # not compiled by numba
out = np.empty_like(X)
compiled.jit(kernels.salp_chain)(X, food, 0.7, lb, ub, c2, c3, out)
assert np.array_equal(out, ahead), (out, ahead)  # the same numbers, bit for bit
print("ok")
"""


@pytest.mark.skipif(compiled.can_build() is not None,
                    reason=f"{compiled.can_build()}: no ahead-of-time kernels here")
def test_ahead_of_time_kernels_without_numba_and_numbas_jit_for_other_types():
    p = subprocess.run([sys.executable, "-c", CHECK], cwd=ROOT, capture_output=True, text=True,
                       env={**__import__("os").environ, compiled.ENV: ""})
    assert p.returncode == 0 and p.stdout.strip() == "ok", p.stderr[-3000:]


def test_the_install_step_builds_once_and_says_why_it_cannot():
    """`python -m planner.compiled`, setup.py's step at `pip install`: with the module built
    (as here, by the install) it only says where it is; without a C compiler it says so and
    exits 1, and the install goes on with numba's JIT."""
    run = dict(cwd=ROOT, capture_output=True, text=True, stdin=subprocess.DEVNULL)
    if compiled.built():
        p = subprocess.run([sys.executable, "-m", "planner.compiled"], **run)
        assert p.returncode == 0, p.stderr
        assert compiled.source_hash() in p.stdout
    env = {k: v for k, v in os.environ.items() if k != "PATH"}
    p = subprocess.run([sys.executable, "-m", "planner.compiled"], env=dict(env, PATH=""), **run)
    assert p.returncode == 1
    assert "not compiled ahead of time: no C compiler" in p.stderr
