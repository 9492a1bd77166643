"""One picture of a plan-only recording, rendered by Rerun's web viewer in headless Chromium
(../shared/tools/rrd-screenshot). The viewer gets 20 s of real time to load and draw, and 40 s
more only if the route is not drawn in its picture then: Chromium and `rerun --serve-web` cost
about 1 s of CPU a second between them, 42 s with the former single 40 s wait, and the route
was drawn after 12 s even at load 12.

Under pytest-xdist the main process starts it in the background (`start`) when the picture
test is collected, so the suite goes on while Chromium renders; the test then reads the result
(`result`). Run alone (`-n 0`) the test renders in the foreground."""

import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
TOOL = ROOT.parent / "shared" / "tools" / "rrd-screenshot"
ENV = "SALPGCS_TEST_PICTURE"  # the directory the background job writes into
WAITS_S = ("20", "40")  # real seconds the viewer gets to load and render: first, then again


def available() -> bool:
    """Chromium, Pillow and the tool are all here (else the picture test is skipped)."""
    import importlib.util
    import shutil

    return (shutil.which("chromium") is not None and TOOL.exists()
            and importlib.util.find_spec("PIL") is not None)


def plan_map2d(d: Path):
    """`gcs plan --map map2d` in-process into d: (printed table, plan document)."""
    from gcs.cli import Env, ExitStatus, main

    out, err = io.StringIO(), io.StringIO()
    code = main(["plan", "--map", "map2d", "--out", str(d / "p.json"), "--rrd",
                 str(d / "p.rrd")], Env(stdout=out, stderr=err))
    assert code == ExitStatus.OK, err.getvalue()
    return out.getvalue(), json.loads((d / "p.json").read_text())


def drawn(png: Path) -> bool:
    """The picture shows vehicle 1's planned route (the test's own criteria, asserted there)."""
    import numpy as np
    from PIL import Image

    from gcs.recording import pale, vehicle_color

    px = np.asarray(Image.open(png).convert("RGB"), int).reshape(-1, 3)
    route = (np.abs(px - np.array(pale(vehicle_color(1)))).sum(axis=1) < 40).sum()
    return colours(px) > 500 and route > 1000


def colours(px) -> int:
    """How many distinct colours among pixels px (n, 3): one integer per colour, as np.unique
    over rows (axis=0) takes 40 times longer on a 1600 x 1000 picture."""
    import numpy as np

    return len(np.unique(px @ np.array([1 << 16, 1 << 8, 1])))


def render(rrd: Path, png: Path):
    """(exit status, stderr) of rrd-screenshot RRD PNG; the longer wait only when the route
    is not drawn after the first (the test asserts on the last picture)."""
    for wait_s in WAITS_S:
        run = subprocess.run([str(TOOL), str(rrd), str(png), wait_s], capture_output=True,
                             text=True, timeout=300)
        if run.returncode != 0 or drawn(png):
            break
    return run.returncode, run.stderr


def start(d: Path, warm: str | None):
    """The background job: waits for the kernels' warm-up (file `warm`), plans map2d into d
    and renders it to d/shot.png; d/done holds the exit status and stderr when it ends."""
    return subprocess.Popen([sys.executable, __file__, str(d), warm or ""], cwd=ROOT,
                            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            start_new_session=True)  # its own group: stop() ends the tool too


def stop(proc):
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)  # rrd-screenshot's trap ends its viewer and browser
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def result(rrd: Path, png: Path, timeout: float = 300):
    """(exit status, stderr, png): the background job's picture of its own map2d plan when
    one runs, else rrd rendered now into png."""
    d = os.environ.get(ENV)
    if not d:
        return (*render(rrd, png), png)
    done = Path(d) / "done"
    deadline = time.monotonic() + timeout
    while not done.exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert done.exists(), f"the background picture job left nothing in {d}"
    code, _, err = done.read_text().partition("\n")
    return int(code), err, Path(d) / "shot.png"


if __name__ == "__main__":
    d, warm = Path(sys.argv[1]), sys.argv[2]
    code, err = 1, "the picture job failed before rendering"
    try:
        while warm and not os.path.exists(warm):
            time.sleep(0.2)
        sys.path.insert(0, str(ROOT))
        plan_map2d(d)
        code, err = render(d / "p.rrd", d / "shot.png")
    except BaseException as e:  # noqa: BLE001 - the test reports it
        err = f"{type(e).__name__}: {e}"
        raise
    finally:
        tmp = d / "done.tmp"
        tmp.write_text(f"{code}\n{err}")
        tmp.rename(d / "done")
