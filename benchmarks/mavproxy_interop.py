"""MAVProxy (a benchmark-only dependency: `pip install MAVProxy`) against `sim serve`: the
seconds until MAVProxy has all parameters (target < 2 s; the sim NAKs MAVFTP so MAVProxy falls
back to PARAM_REQUEST_LIST at once), then `wp load` of a QGC WPL 110 file exported from the
survey fixture (tests/sim/fixtures/survey_camera.plan), `arm throttle`, `mode AUTO`, `rc 3
1500` (ArduCopter starts an AUTO mission on the ground when the throttle is raised) and the
wall seconds until "Mission complete". Prints medians of --runs runs.

    python benchmarks/mavproxy_interop.py [--runs 3] [--speedup 20]
"""

from __future__ import annotations

import argparse
import math
import queue
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "sim"))
sys.path.insert(0, str(REPO / "tests" / "peers"))
from ports import HeldPorts  # noqa: E402
from qgc_plan import plan_items  # noqa: E402

PLAN = REPO / "tests" / "sim" / "fixtures" / "survey_camera.plan"


def write_wpl(path: Path) -> int:
    """The fixture as QGC WPL 110 (row 0 home; lat/lon in degrees); how many rows."""
    rows = ["QGC WPL 110"]
    positional = (0, 3, 5, 6, 10, 11)
    for it in plan_items(PLAN):
        k = 1e7 if it["frame"] in positional else 1.0
        p = [it[f"param{i}"] for i in range(1, 5)]
        vals = [*p, it["x"] / k, it["y"] / k, it["z"]]
        cells = ["0" if isinstance(x, float) and math.isnan(x) else f"{x:.8f}" for x in vals]
        rows.append("\t".join([str(it["seq"]), "1" if it["seq"] == 0 else "0", str(it["frame"]),
                               str(it["command"]), *cells, str(it["autocontinue"])]))
    path.write_text("\n".join(rows) + "\n")
    return len(rows) - 1


class Lines:
    """A process's stdout lines with their arrival time, read on a thread."""

    def __init__(self, proc: subprocess.Popen):
        self.q: queue.Queue = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=self._read, args=(proc,), daemon=True).start()

    def _read(self, proc) -> None:
        for line in proc.stdout:
            self.q.put((time.monotonic(), line.rstrip()))

    def wait(self, pattern: str, timeout: float) -> float:
        """Wall time of the first line matching `pattern` (regex)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                t, line = self.q.get(timeout=0.1)
            except queue.Empty:
                continue
            self.seen.append(line)
            if re.search(pattern, line):
                return t
        tail = "\n".join(self.seen[-15:])
        raise TimeoutError(f"no line matching {pattern!r} in {timeout} s; last lines:\n{tail}")


def run_once(tmp: Path, speedup: float) -> dict:
    wpl = tmp / "survey.waypoints"
    n = write_wpl(wpl)
    held = HeldPorts(1)  # MAVProxy binds it: held until it starts
    port = held.ports[0]
    sim = subprocess.Popen([sys.executable, "-m", "sim", "serve", "--map", "map1", "--vehicles",
                            "1", "--out-ports", str(port), "--speedup", str(speedup), "--quiet"],
                           cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    held.release()
    mp = subprocess.Popen([shutil.which("mavproxy.py") or "mavproxy.py",
                           f"--master=udpin:127.0.0.1:{port}", f"--state-basedir={tmp}"],
                          cwd=tmp, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT, text=True, bufsize=1)
    out = Lines(mp)

    def say(cmd: str) -> None:
        mp.stdin.write(cmd + "\n")
        mp.stdin.flush()

    try:
        t_seen = out.wait(r"Detected vehicle|online system", 30)
        t_params = out.wait(r"Received \d+ parameters", 30)
        say(f"wp load {wpl}")
        out.wait(rf"Sent all {n} waypoints", 30)
        say("arm throttle")
        out.wait(r"ARMED", 30)
        say("mode AUTO")
        out.wait(r"DO_SET_MODE: ACCEPTED|Mode AUTO", 30)
        t_go = time.monotonic()
        say("rc 3 1500")
        t_done = out.wait(r"Mission complete", 120)
    finally:
        for p in (mp, sim):
            p.terminate()
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
    return {"params": t_params - t_seen, "mission": t_done - t_go}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--speedup", type=float, default=20.0)
    args = ap.parse_args()
    if shutil.which("mavproxy.py") is None:
        sys.exit("mavproxy.py not found: pip install MAVProxy")
    runs = []
    for k in range(args.runs):
        with tempfile.TemporaryDirectory() as d:
            runs.append(run_once(Path(d), args.speedup))
        print(f"run {k + 1}: parameters after {runs[-1]['params']:.2f} s, mission complete "
              f"{runs[-1]['mission']:.1f} s wall after the throttle", flush=True)
    print(f"median: MAVProxy had its parameters {statistics.median(r['params'] for r in runs):.2f}"
          f" s after detecting the vehicle (target < 2 s); survey flown in "
          f"{statistics.median(r['mission'] for r in runs):.1f} s wall at speedup "
          f"{args.speedup:g}")


if __name__ == "__main__":
    main()
