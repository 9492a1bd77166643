"""`sim serve ARGV` served by a thread of this process: the real command (sim.cli's parser,
serve_config and Server, over real loopback UDP) with no process to start, which costs ~0.3 s
of CPU (imports, the map) each time. Its stdout lines are kept in `stdout_lines`, its log
lines, as the process writes them on stderr, in the file `stderr_path`. For tests whose
subject is the vehicles; signals, exit status and start-up need the `python -m sim` process.

    sim = ServeThread(["serve", "--map", "map1", "--out-ports", "P"], path).start()
    ...
    assert sim.stop() == 0
"""

from __future__ import annotations

import io
import logging
import threading
import time
from pathlib import Path

from sim import cli

LOGGERS = ("sim", "sim.server", "sim.vehicle", "sim.mission")  # the levels `sim serve` sets
_serving = {"threads": 0, "levels": {}}  # threads serving now, the levels before the first
_serving_lock = threading.Lock()


class ServeThread:
    def __init__(self, argv: list[str], stderr_path: Path):
        self.argv, self.stderr_path = list(argv), Path(stderr_path)
        self.stdout_lines: list[str] = []
        self.status: int | None = None  # the exit status, once stopped
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="sim serve", daemon=True)

    def start(self, timeout: float = 15.0) -> ServeThread:
        """Start; return once it has said "ready" (RuntimeError with its log if it stopped
        or did not within `timeout`, a guard against a hang)."""
        self._thread.start()
        deadline = time.monotonic() + timeout
        while "ready" not in self.stdout_lines and self._thread.is_alive() \
                and time.monotonic() < deadline:
            time.sleep(0.005)
        if "ready" not in self.stdout_lines:
            self.stop()
            raise RuntimeError(f"sim did not become ready: {self.stderr_path.read_text()}")
        return self

    def alive(self) -> bool:
        return self._thread.is_alive()

    def stop(self) -> int | None:
        """Stop it as SIGTERM stops the process; its exit status (None: it raised)."""
        self._stop.set()
        self._thread.join(10)
        assert not self._thread.is_alive(), "the simulator thread did not stop"
        return self.status

    def _run(self) -> None:
        _serving_logs(True)
        handler = _ThreadLog(self.stderr_path)
        logging.getLogger("sim").addHandler(handler)
        try:
            args = cli.build_parser().parse_args(self.argv)
            self.status = cli.serve(args, _Lines(self.stdout_lines),
                                    should_stop=self._stop.is_set)
        except cli.UsageError as e:
            handler.file.write(f"sim: error: {e}\n")
            self.status = cli.ExitStatus.BAD_INPUT
        finally:
            logging.getLogger("sim").removeHandler(handler)
            handler.file.close()
            _serving_logs(False)


class _Lines(io.TextIOBase):
    """A text stream keeping complete lines (the thread's stdout)."""

    def __init__(self, lines: list):
        self.lines, self._part = lines, ""

    def write(self, text: str) -> int:
        *done, self._part = (self._part + text).split("\n")
        self.lines += done
        return len(text)


class _ThreadLog(logging.Handler):
    """The `sim` loggers' records of the calling thread into `path`, formatted as `sim serve`
    formats them on its stderr."""

    def __init__(self, path: Path):
        super().__init__(logging.INFO)
        self.file = open(path, "w")  # noqa: SIM115 - closed by ServeThread._run
        self.setFormatter(logging.Formatter("sim: %(message)s"))
        ident = threading.get_ident()
        self.addFilter(lambda record: record.thread == ident)

    def emit(self, record):
        self.file.write(self.format(record) + "\n")
        self.file.flush()


def _serving_logs(on: bool) -> None:
    """`sim serve`'s log levels while any thread serves, this process's own levels again after
    the last (the other tests of a worker see no change)."""
    with _serving_lock:
        if on and _serving["threads"] == 0:
            _serving["levels"] = {n: logging.getLogger(n).level for n in LOGGERS}
            logging.getLogger("sim").setLevel(logging.INFO)  # as `sim serve` without --quiet
        _serving["threads"] += 1 if on else -1
        if not on and _serving["threads"] == 0:
            for name, level in _serving["levels"].items():
                logging.getLogger(name).setLevel(level)
