"""The planner's compiled kernels (kernels.py, seed_kernels.py): compiled ahead of time into an
extension module where a C compiler is at hand, numba's JIT (and its cache) otherwise.

The kernel modules decorate their kernels with `njit(...)` from here (numba.njit's options).
On the first `load()` on a machine with a C compiler (and setuptools and Python's headers), a
separate process (`python -m planner.compiled OUT_DIR`) compiles every kernel, in the types of
its modules' `warm_calls()` (the types the planner calls them with), with numba.pycc into one
extension module in planner/__pycache__/aot/, named by a hash of the kernels' sources, Python,
numba and the CPU: like numba's cache, built once (about as long as numba's first compile) and
rebuilt when a kernel changes. Later processes import that module (1 ms) instead of numba
(0.2 s to import, then 0.3 s of set-up and cache loading on the first call): a warm
`gcs plan` never imports numba.

Each call of an ahead-of-time kernel checks the types of its arguments (dtype, dimensions,
layout, writeable and aligned flags of each array, NamedTuple fields, scalars: what numba's
typeof looks at) against the ones compiled; a call in other types (or with a keyword
argument) goes to that kernel's numba dispatcher (`jit`; numba's cache, as without a
compiler), the other calls stay ahead of time. The compiled code is numba's own (same flags:
nogil, no fastmath), so plans are the same either way. SALPGCS_KERNELS=jit in the environment:
numba's JIT only (nothing built or loaded ahead of time). A failed build is remembered
(`<hash>.failed`, its error) and not tried again for those sources.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.machinery
import importlib.util
import json
import logging
import os
import platform
import sys
import threading
import time
from pathlib import Path

ENV = "SALPGCS_KERNELS"  # "jit": numba's JIT only
KERNEL_MODULES = ("planner.kernels", "planner.seed_kernels")  # the modules decorated by njit
ROOT = Path(__file__).resolve().parents[1]
# what the compiled code depends on: the kernels, the NamedTuple they take (geometry.packed), this
SOURCES = ("planner/kernels.py", "planner/seed_kernels.py", "geometry/packed.py", "planner/compiled.py")
AOT_DIR = ROOT / "planner" / "__pycache__" / "aot"

log = logging.getLogger(__name__)
_kernels: dict[str, list[_Kernel]] = {}  # module -> its kernels, in definition order
_lock = threading.RLock()
_state = {"mode": None, "table": None}  # mode: "aot" or "jit"


class _Kernel:
    """A kernel bound to the ahead-of-time module: dispatches on its arguments' types to the
    function compiled for them, or (types not compiled) to numba's JIT for every kernel."""

    __slots__ = ("py_func", "options", "module", "name", "exports", "jit")

    def __init__(self, py_func, options: dict):
        self.py_func, self.options = py_func, options
        self.module, self.name = py_func.__module__, py_func.__name__
        self.exports: dict = {}
        self.jit = None  # its numba dispatcher, made on the first call in other types

    def __call__(self, *args, **kwargs):
        fn = None if kwargs else self.exports.get(tuple(map(_key, args)))
        if fn is None:
            return jit(self)(*args, **kwargs)
        return fn(*args)

    def __repr__(self) -> str:
        return f"<ahead-of-time kernel {self.module}.{self.name}>"


def _key(x):
    """What numba's typeof tells apart, for the argument types the kernels take; None for any
    other (never compiled ahead of time)."""
    t = type(x)
    if t is _ndarray:
        f = x.flags
        return (x.dtype.str, x.ndim, "C" if f.c_contiguous else "F" if f.f_contiguous else "A",
                f.writeable, f.aligned)
    scalar = _SCALARS.get(t)
    if scalar is not None:
        return scalar
    if isinstance(x, tuple):
        return (f"{t.__module__}.{t.__qualname__}", *map(_key, x))
    return None


def _numpy_types():
    import numpy as np

    return np.ndarray, {float: "f8", np.float64: "f8", int: "i8", np.int64: "i8", bool: "?",
                        np.bool_: "?"}


_ndarray, _SCALARS = _numpy_types()


def source_hash() -> str:
    """Names the ahead-of-time module: the sources it is compiled from, Python, numpy, numba,
    the CPU."""
    h = hashlib.sha256()
    for rel in SOURCES:
        h.update((ROOT / rel).read_bytes())
    h.update(f"{sys.version}|{sys.platform}|{platform.machine()}|{_cpu()}".encode())
    for dist, version in (("numba", "_version.py"), ("llvmlite", "_version.py"),
                          ("numpy", "version.py")):  # numpy: the module's C API
        spec = importlib.util.find_spec(dist)
        if spec is None or spec.origin is None:
            return ""  # not installed: no ahead-of-time module either
        with contextlib.suppress(OSError):
            h.update(Path(spec.origin).with_name(version).read_bytes())
    return h.hexdigest()[:16]


def _cpu() -> str:
    """The CPU's model and features (the module is compiled for this CPU, as numba's JIT)."""
    try:
        with open("/proc/cpuinfo") as f:
            head = f.read(8192).split("\n\n")[0]
        return "|".join(line for line in head.splitlines()
                        if line.startswith(("model name", "flags", "Features", "CPU part")))
    except OSError:
        return platform.processor()


def _paths(key: str) -> tuple[Path, Path, Path]:
    name = f"_kernels_{key}"
    suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
    return AOT_DIR / f"{name}{suffix}", AOT_DIR / f"{name}.json", AOT_DIR / f"{key}.failed"


def built() -> bool:
    """The ahead-of-time module for the current sources exists."""
    key = source_hash()
    return bool(key) and _paths(key)[0].exists()


def _jit_only() -> bool:
    return os.environ.get(ENV, "").lower() == "jit"


def _open_module(key: str):
    """The ahead-of-time module for `key` and its table, or None if not built (or unusable)."""
    so, table, _ = _paths(key)
    if not key or not so.exists():
        return None
    try:
        exports = json.loads(table.read_text())["exports"]
        spec = importlib.util.spec_from_file_location(so.name.split(".")[0], so)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
    except (OSError, ImportError, ValueError, KeyError) as e:
        log.warning("cannot load the planner's ahead-of-time kernels %s (%s): numba's JIT", so, e)
        return None
    return mod, exports


def _tuples(v):
    return tuple(map(_tuples, v)) if isinstance(v, list) else v


def njit(**options):
    """numba.njit(**options), or the kernel bound to the ahead-of-time module when there is one
    for these sources (then numba is not imported)."""

    def decorate(py_func):
        with _lock:
            if _state["mode"] is None:
                opened = None if _jit_only() else _open_module(source_hash())
                _state["mode"], _state["table"] = ("aot", opened) if opened else ("jit", None)
        if _state["mode"] == "jit":
            import numba

            kernel = numba.njit(**options)(py_func)
            kernel._salpgcs_options = options
            _kernels.setdefault(py_func.__module__, []).append(kernel)
            return kernel
        kernel = _Kernel(py_func, options)
        _bind(kernel, *_state["table"])
        _kernels.setdefault(py_func.__module__, []).append(kernel)
        return kernel

    return decorate


def _bind(kernel: _Kernel, mod, exports) -> None:
    for module, name, symbol, key in exports:
        if (module, name) == (kernel.module, kernel.name):
            kernel.exports[_tuples(key)] = getattr(mod, symbol)


def jit(kernel):
    """The numba dispatcher of a kernel bound ahead of time (for the calls in types not compiled
    ahead of time): numba.njit of a copy of its function whose globals hold the dispatchers of
    the other kernels, which numba compiles it with; the modules keep the ahead-of-time ones."""
    if not isinstance(kernel, _Kernel):
        return kernel  # numba's already
    with _lock:
        if kernel.jit is None:
            import types

            import numba

            log.info("%s called in types not compiled ahead of time: numba's JIT", kernel.name)
            every = {id(k): k for ks in _kernels.values() for k in ks if isinstance(k, _Kernel)}
            scopes = {}
            for k in every.values():
                scope = scopes.setdefault(k.module, dict(vars(sys.modules[k.module])))
                fn = types.FunctionType(k.py_func.__code__, scope, k.name, k.py_func.__defaults__,
                                        k.py_func.__closure__)
                fn.__qualname__, fn.__doc__ = k.py_func.__qualname__, k.py_func.__doc__
                k.jit = numba.njit(**k.options)(fn)
            for scope in scopes.values():  # the dispatchers in place of the kernels, imports too
                for attr, value in scope.items():
                    if id(value) in every:
                        scope[attr] = every[id(value)].jit
        return kernel.jit


def mode() -> str:
    """"aot" (ahead-of-time kernels) or "jit" (numba's)."""
    return _state["mode"] or "jit"


def _warm_calls():
    import importlib

    for name in KERNEL_MODULES:
        mod = importlib.import_module(name)
        for kernel, args in mod.warm_calls():
            yield mod, kernel, args


def load(progress=None) -> float:
    """Make the kernels ready: the ahead-of-time module if there is one (built now, in a
    separate process, on the first run with a C compiler); otherwise numba's JIT, each kernel
    called once on tiny inputs (loaded from numba's cache, or compiled). Seconds spent."""
    t0 = time.perf_counter()
    for name in KERNEL_MODULES:
        __import__(name)
    if mode() == "jit" and not _jit_only():
        key = source_hash()
        opened = _open_module(key) or _build(key, progress)
        if opened:
            _to_aot(*opened)
    if mode() == "jit":
        for mod, kernel, args in _warm_calls():
            getattr(mod, kernel)(*args)
    return time.perf_counter() - t0


def _to_aot(mod, exports) -> None:
    """A process that started with numba's kernels (before the module was built) moves to the
    ahead-of-time ones (calls in other types: `jit`)."""
    with _lock:
        swap = {}
        for kernels in _kernels.values():
            for i, k in enumerate(kernels):
                if not isinstance(k, _Kernel):
                    ahead = _Kernel(k.py_func, k._salpgcs_options)
                    _bind(ahead, mod, exports)
                    swap[id(k)] = ahead
                    kernels[i] = ahead
        for name in KERNEL_MODULES:
            module = sys.modules.get(name)
            for attr, value in list(vars(module).items()) if module else ():
                if id(value) in swap:
                    setattr(module, attr, swap[id(value)])
        _state["mode"], _state["table"] = "aot", (mod, exports)


def can_build() -> str | None:
    """Why the ahead-of-time module cannot be built here, or None if it can."""
    import shutil
    import sysconfig

    cc = (sysconfig.get_config_var("CC") or "cc").split()[0]
    if shutil.which(cc) is None:
        return f"no C compiler ({cc})"
    if not (Path(sysconfig.get_paths()["include"]) / "Python.h").exists():
        return "no Python headers (Python.h)"
    if importlib.util.find_spec("setuptools") is None:
        return "no setuptools"
    return None


def _build(key: str, progress=None):
    """Build the module for `key` in a separate process (once: a failure is remembered)."""
    import subprocess

    so, _, failed = _paths(key)
    if not key or failed.exists() or can_build():
        return None
    try:
        AOT_DIR.mkdir(parents=True, exist_ok=True)
        lock = open(AOT_DIR / "build.lock", "w")
    except OSError:
        return None  # a read-only tree: numba's JIT (its cache may live elsewhere)
    with lock:
        try:
            import fcntl

            fcntl.flock(lock, fcntl.LOCK_EX)  # one build at a time; the others then load it
        except ImportError:
            pass
        opened = _open_module(key)
        if opened:
            return opened
        if progress:
            progress("compiling the planner ahead of time (first run with these sources: about a"
                     " minute; later runs load it in milliseconds)")
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(
            [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]), **{ENV: "jit"})
        p = subprocess.run([sys.executable, "-m", "planner.compiled", key], env=env,
                           stdin=subprocess.DEVNULL, capture_output=True, text=True)
        if p.returncode != 0 or not so.exists():
            if p.returncode > 0:  # not killed by a signal: the same would fail again
                with contextlib.suppress(OSError):
                    failed.write_text(p.stderr[-4000:])
            log.warning("the planner's ahead-of-time build failed (%s): numba's JIT",
                        (p.stderr.strip().splitlines() or ["?"])[-1])
            return None
        return _open_module(key)


def _compile(key: str) -> None:
    """(The build process.) Every kernel in the types of its module's warm_calls() into
    AOT_DIR/_kernels_<key><suffix> and its table (export symbol -> kernel, argument types)."""
    import tempfile

    import numba
    import numba.pycc.compiler as pycc_compiler
    from numba.pycc import CC

    assert mode() == "jit", f"the build runs with {ENV}=jit"
    plain = pycc_compiler.compile_extra

    def compile_extra(typingctx, targetctx, func, args, return_type, flags, locals, **kw):
        # pycc compiles every export with one Flags object, which inlining leaves with SSA
        # off (numba's inline pass sets it for the callee): a fresh copy per export, as the
        # JIT has; and the GIL released, as nogil=True kernels have
        flags = flags.copy()
        flags.enable_ssa = True
        flags.release_gil = bool(_options_of(func).get("nogil"))
        return plain(typingctx, targetctx, func, args, return_type, flags, locals, **kw)

    pycc_compiler.compile_extra = compile_extra
    so, table, _ = _paths(key)
    name = so.name.split(".")[0]
    cc = CC(name)
    cc.verbose = False
    cc.target_cpu = "host"
    exports, seen = [], set()
    for mod, kernel, args in _warm_calls():
        d = getattr(mod, kernel)
        k = tuple(map(_key, args))
        if (mod.__name__, kernel, k) in seen:
            continue
        seen.add((mod.__name__, kernel, k))
        symbol = f"{mod.__name__.rpartition('.')[2]}__{kernel}__{len(seen)}"
        cc.export(symbol, tuple(numba.typeof(a) for a in args))(d.py_func)
        exports.append([mod.__name__, kernel, symbol, k])
    AOT_DIR.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=AOT_DIR) as tmp:
        cc.output_dir = tmp
        cc.compile()
        built = Path(tmp) / so.name
        table.write_text(json.dumps({"exports": exports}))  # before the module: its presence says done
        os.replace(built, so)
    for old in [*AOT_DIR.glob("_kernels_*"), *AOT_DIR.glob("*.failed")]:  # older sources'
        if not old.name.startswith(name):
            old.unlink(missing_ok=True)


def _options_of(py_func) -> dict:
    for kernels in _kernels.values():
        for k in kernels:
            if getattr(k, "py_func", None) is py_func:
                return k._salpgcs_options if not isinstance(k, _Kernel) else k.options
    return {}


def main(argv: list[str]) -> int:
    """`python -m planner.compiled`: build the module for these sources unless it is built (the
    install's step, setup.py); 1 if it cannot be. `python -m planner.compiled KEY`: the build
    process itself."""
    from planner import compiled  # the kernel modules register with this module, not __main__

    if argv:
        compiled._compile(argv[0])
        return 0
    why = compiled.can_build() or ("" if compiled.source_hash() else "numba is not installed")
    if why:
        print(f"the planner's kernels are not compiled ahead of time: {why}", file=sys.stderr)
        return 1
    key = compiled.source_hash()
    t0 = time.perf_counter()
    if compiled._open_module(key) is None and compiled._build(key) is None:
        print(f"the planner's ahead-of-time build failed: {compiled._paths(key)[2]}",
              file=sys.stderr)
        return 1
    print(f"planner kernels compiled ahead of time in {time.perf_counter() - t0:.1f} s:"
          f" {compiled._paths(key)[0]}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
