"""The build step that pyproject.toml cannot say: `pip install` (editable or not) compiles the
planner's kernels ahead of time (planner/compiled.py: numba.pycc, the machine's C compiler;
about 35 s of one core), as any package with native code is built at install, so that neither
the first `gcs plan` nor the test suite compiles them. numba comes from the build's own
environment (build-system.requires); the module is named by a hash of the sources, Python,
numpy, numba and the CPU, so if the installed versions differ from the build's, the first run
builds it again (as without this step). No compiler, or a failed build: a warning, and the
install goes on (the first run then compiles, ahead of time or with numba's JIT)."""

import os
import subprocess
import sys
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py


class BuildPyAndKernels(build_py):
    def run(self):
        super().run()
        # editable: the source tree is what is imported; otherwise the tree being packaged
        root = Path(__file__).resolve().parent if self.editable_mode else Path(self.build_lib)
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(
            [str(root), *filter(None, [os.environ.get("PYTHONPATH")])]))
        env.pop("SALPGCS_KERNELS", None)
        print("compiling the planner's kernels ahead of time (about 35 s)", flush=True)
        p = subprocess.run([sys.executable, "-m", "planner.compiled"], cwd=root, env=env,
                           stdin=subprocess.DEVNULL, capture_output=True, text=True)
        print((p.stdout + p.stderr).strip(), file=sys.stderr if p.returncode else sys.stdout,
              flush=True)


setup(cmdclass={"build_py": BuildPyAndKernels})
