"""One picture of a plan-only recording, rendered by Rerun's web viewer in headless Chromium:
the .rrd served over HTTP to the viewer that `rerun --serve-web` hosts, Chromium driven over
its DevTools pipe, a picture every second until the route and its clearance plot are drawn
(`drawn`, the test's own criteria; at most 60 s). 6-9 s of CPU on 2 cores at load 4 (the
route drawn after 5-15 s), ~12 s at load 9 (after ~18 s); the former fixed waits of
../shared/tools/rrd-screenshot (20 s, then 40 s more) cost 27 s at load 4, 15 s of it a
thread of `rerun --serve-web FILE` polling the file.

Under pytest-xdist the main process starts it in the background (`start`) when the picture
test is collected, so the suite goes on while Chromium renders; the test then reads the result
(`result`). Run alone (`-n 0`) the test renders in the foreground."""

import base64
import contextlib
import fcntl
import io
import json
import os
import re
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import urllib.parse
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
ENV = "SALPGCS_TEST_PICTURE"  # the directory the background job writes into
BUDGET_S = 60  # [s] of real time the viewer gets to draw the route
LOOK_S = 1.0  # [s] between pictures
WINDOW = (1600, 1000)  # [px]
CHROMIUM_FLAGS = ("--use-angle=swiftshader", "--enable-unsafe-swiftshader",  # no GPU here
                  "--ignore-gpu-blocklist",
                  "--js-flags=--liftoff-only",  # the viewer's wasm not re-compiled optimised: -30 % CPU
                  # the page composited in software: only the viewer's WebGL goes through
                  # SwiftShader (its JIT'd shaders: 80-90 % of the gpu-process's CPU, the
                  # largest part of Chromium's); at load 6-18 Chromium 10.9 -> 8.3 s of CPU
                  # a render, at load 3 no change (9.5 / 9.3 s)
                  "--disable-gpu-compositing")


def available() -> bool:
    """Chromium, bash and Pillow are here (else the picture test is skipped)."""
    import importlib.util

    return (shutil.which("chromium") is not None and shutil.which("bash") is not None
            and importlib.util.find_spec("PIL") is not None)


def plan_map2d(d: Path):
    """`gcs plan --map map2d` in-process into d: (printed table, plan document)."""
    from gcs.cli import Env, ExitStatus, main

    out, err = io.StringIO(), io.StringIO()
    code = main(["plan", "--map", "map2d", "--out", str(d / "p.json"), "--rrd",
                 str(d / "p.rrd")], Env(stdout=out, stderr=err))
    assert code == ExitStatus.OK, err.getvalue()
    return out.getvalue(), json.loads((d / "p.json").read_text())


def parts(png: Path) -> dict[str, int]:
    """What the picture shows, by the recording's layout (gcs.recording's blueprint: the 3D
    view the top left 3/5 x 3/5, the clearance plot at the top of the right 2/5): its
    distinct colours, and the pixels of vehicle 1's pale colour in the 3D view (its planned
    route's dots) and in the clearance plot (its planned clearance's line)."""
    import numpy as np
    from PIL import Image

    from gcs.recording import pale, vehicle_color

    im = np.asarray(Image.open(png).convert("RGB"), int)
    h, w, _ = im.shape
    mine = np.abs(im - np.array(pale(vehicle_color(1)))).sum(axis=2) < 40
    return {"colours": colours(im.reshape(-1, 3)),
            "route": int(mine[: 3 * h // 5, : 3 * w // 5].sum()),
            "clearance": int(mine[: 9 * h // 20, 3 * w // 5:].sum())}


def drawn(png: Path) -> bool:
    """The picture shows vehicle 1's planned route and its clearance plot (the test's own
    criteria, asserted there: a picture taken before the plot's line was drawn passed before,
    with the route's dots alone)."""
    p = parts(png)
    return p["colours"] > 500 and p["route"] > 400 and p["clearance"] > 500


def colours(px) -> int:
    """How many distinct colours among pixels px (n, 3): one integer per colour, as np.unique
    over rows (axis=0) takes 40 times longer on a 1600 x 1000 picture."""
    import numpy as np

    return len(np.unique(px @ np.array([1 << 16, 1 << 8, 1])))


def render(rrd: Path, png: Path) -> tuple[int, str]:
    """(0, "") once png shows the route and its plot (`drawn`), else (1, why): the recording
    served over HTTP to Rerun's web viewer (`rerun --serve-web URL` only hosts the viewer
    then) in headless Chromium, driven over its DevTools pipe; a picture every LOOK_S until
    they are drawn, at most BUDGET_S of real time."""
    with contextlib.ExitStack() as stack:
        tmp = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="picture-")))
        rrd_url = stack.enter_context(_serve_file(rrd))
        web = _web_viewer(stack, rrd_url, tmp / "rerun.log")
        browser = _Chromium(stack, tmp / "profile")
        page = browser.page()
        browser.call("Page.enable", page)
        browser.call("Emulation.setDeviceMetricsOverride", page, width=WINDOW[0],
                     height=WINDOW[1], deviceScaleFactor=1, mobile=False)
        browser.call("Page.navigate", page,
                     url=f"{web}/?url={urllib.parse.quote(rrd_url, safe='')}&persist=0")
        deadline = time.monotonic() + BUDGET_S
        while time.monotonic() < deadline:
            time.sleep(LOOK_S)
            shot = browser.call("Page.captureScreenshot", page, format="png")["data"]
            png.write_bytes(base64.b64decode(shot))
            if drawn(png):
                return 0, ""
        return 1, f"the route was not drawn within {BUDGET_S} s (last picture: {png})"


@contextlib.contextmanager
def _serve_file(path: Path):
    """An HTTP URL of `path` (CORS open: the viewer's page has another port) while inside."""
    import http.server
    import threading
    from functools import partial

    class Handler(http.server.SimpleHTTPRequestHandler):
        def end_headers(self):
            self.send_header("Access-Control-Allow-Origin", "*")
            super().end_headers()

        def log_message(self, *args):
            pass

    server = http.server.ThreadingHTTPServer(
        ("127.0.0.1", 0), partial(Handler, directory=str(path.parent)))
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}/{urllib.parse.quote(path.name)}"
    finally:
        server.shutdown()
        server.server_close()


def _web_viewer(stack: contextlib.ExitStack, rrd_url: str, log: Path) -> str:
    """`rerun --serve-web` hosting the web viewer (given the recording's URL it serves nothing
    else: with a file instead, one of its threads polls the file at ~0.8 core); its address."""
    import rerun_cli

    exe = Path(rerun_cli.__file__).with_name("rerun")
    with open(log, "w") as out:
        proc = subprocess.Popen([str(exe), "--serve-web", "--bind", "127.0.0.1",
                                 "--web-viewer-port", "0", rrd_url],
                                stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT,
                                env=dict(os.environ, BROWSER="true"))
    stack.callback(_end, proc)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and proc.poll() is None:
        found = re.search(r"Hosting a web-viewer at (http://127\.0\.0\.1:\d+)", log.read_text())
        if found:
            return found.group(1)
        time.sleep(0.05)
    raise RuntimeError(f"rerun --serve-web did not start: {log.read_text()[-500:]}")


class _Chromium:
    """Headless Chromium driven over --remote-debugging-pipe (fd 3 in, fd 4 out; messages
    end with NUL): the DevTools protocol with no websocket client."""

    def __init__(self, stack: contextlib.ExitStack, profile: Path):
        to_browser, self._to = os.pipe()
        self._from, from_browser = os.pipe()
        low = to_browser, from_browser  # renumbered above 4, which the shell then fills
        to_browser, from_browser = (fcntl.fcntl(fd, fcntl.F_DUPFD_CLOEXEC, 10) for fd in low)
        for fd in low:
            os.close(fd)
        argv = [shutil.which("chromium"), "--headless=new", "--no-sandbox",
                f"--user-data-dir={profile}", "--remote-debugging-pipe", *CHROMIUM_FLAGS,
                f"--window-size={WINDOW[0]},{WINDOW[1]}", "about:blank"]
        # its ends of the pipes as fds 3 and 4, by the bash it is exec'd from (no preexec_fn:
        # the caller may run threads, e.g. _serve_file's)
        shell = (f'exec "$@" 3<&{to_browser} 4>&{from_browser} {to_browser}<&-'
                 f' {from_browser}>&-')
        self.proc = subprocess.Popen(
            ["bash", "-c", shell, "bash", *argv], pass_fds=(to_browser, from_browser),
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            start_new_session=True)  # its own group, with its renderers: _end
        os.close(to_browser)
        os.close(from_browser)
        stack.callback(os.close, self._from)
        stack.callback(os.close, self._to)
        stack.callback(_end, self.proc, group=True)
        self._n, self._buf = 0, b""

    def call(self, method: str, session: str | None = None, timeout: float = 60, **params):
        self._n += 1
        msg = {"id": self._n, "method": method, "params": params}
        if session:
            msg["sessionId"] = session
        os.write(self._to, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while True:
            while b"\0" not in self._buf:
                left = deadline - time.monotonic()
                if left <= 0 or not select.select([self._from], [], [], left)[0]:
                    raise TimeoutError(f"Chromium did not answer {method}")
                chunk = os.read(self._from, 1 << 20)
                if not chunk:
                    raise RuntimeError(f"Chromium exited ({self.proc.poll()}) during {method}")
                self._buf += chunk
            raw, _, self._buf = self._buf.partition(b"\0")
            reply = json.loads(raw)
            if reply.get("id") == self._n:
                if "error" in reply:
                    raise RuntimeError(f"Chromium: {method}: {reply['error']}")
                return reply.get("result", {})

    def page(self) -> str:
        """A session on the page it opened with."""
        target = next(t["targetId"] for t in self.call("Target.getTargets")["targetInfos"]
                      if t["type"] == "page")
        return self.call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]


def _end(proc: subprocess.Popen, group: bool = False) -> None:
    """Stop proc (with group=True its whole process group: Chromium's renderers too)."""
    kill = (lambda sig: os.killpg(proc.pid, sig)) if group else proc.send_signal
    with contextlib.suppress(ProcessLookupError):
        kill(signal.SIGTERM)
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            kill(signal.SIGKILL)
        proc.wait()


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
