"""The embedded simulator: `python -m sim serve` started as a subprocess (never imported:
gcs and sim talk MAVLink over UDP only). The ground station binds its `udpin` sockets on
ephemeral ports first, then tells the simulator where to send (`--out-ports`), so two runs
never race for a port."""

from __future__ import annotations

import collections
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from typing import Self

log = logging.getLogger(__name__)


class SimError(Exception):
    """The simulator did not start (its last output lines are in the message)."""


class EmbeddedSim:
    """`with EmbeddedSim(map, ports, ...) as sim:` runs `sim serve` until the block ends."""

    def __init__(
        self,
        map_name: str,
        ports: list[int],
        *,
        speedup: float = 10.0,
        signing_key: str | None = None,
        log_path: str | None = None,
        scenario: str | None = None,
        extra: list[str] | None = None,
        ready_timeout: float = 20.0,
    ):
        self.argv = [sys.executable, "-m", "sim", "serve", "--map", map_name,
                     "--vehicles", str(len(ports)), "--host", "127.0.0.1",
                     "--out-ports", ",".join(map(str, ports)), "--speedup", f"{speedup:g}",
                     "--quiet"]
        if signing_key:
            self.argv += ["--signing-key", signing_key]
        if log_path:
            self.argv += ["--log", log_path]
        if scenario:
            self.argv += ["--scenario", scenario]
        self.argv += extra or []
        self.ready_timeout = ready_timeout
        self.proc: subprocess.Popen | None = None
        self.output: collections.deque[str] = collections.deque(maxlen=200)  # last lines
        self._ready = threading.Event()

    def __enter__(self) -> Self:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def start(self) -> None:
        log.debug("starting %s", " ".join(self.argv))
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(self.argv, stdin=subprocess.DEVNULL,
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, bufsize=1, env=env,
                                     # its own session: a terminal's Ctrl-C reaches only us,
                                     # so we can still tell the vehicles to hold
                                     start_new_session=True,
                                     preexec_fn=_die_with_parent)
        # A reader thread drains the pipe for the simulator's whole life (a full pipe would
        # block it), keeps its last lines and says when "ready" came (none is lost).
        self._ready.clear()
        reader = threading.Thread(target=self._drain, args=(self.proc.stdout,), daemon=True)
        reader.start()
        deadline = time.monotonic() + self.ready_timeout
        try:
            while not self._ready.wait(0.05):
                if time.monotonic() > deadline or not reader.is_alive():
                    tail = "; ".join(list(self.output)[-5:]) or "no output"
                    raise SimError(f"the embedded simulator did not get ready ({tail})")
        except BaseException:
            self.stop()
            raise

    def _drain(self, stream) -> None:
        try:
            for line in stream:
                self.output.append(line.rstrip())
                if line.strip() == "ready":
                    self._ready.set()
        except (OSError, ValueError):  # closed by stop()
            pass

    def stop(self) -> None:
        if self.proc is None:
            return
        p, self.proc = self.proc, None
        if p.poll() is None:
            p.terminate()
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        if p.stdout:
            p.stdout.close()


def _die_with_parent() -> None:
    """In the child, before exec: on Linux, ask for SIGTERM when the ground station dies
    (even by SIGKILL), so an embedded simulator is never left running on its own."""
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass  # not Linux: stop() in our finally blocks is all there is
