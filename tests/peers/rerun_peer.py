"""Rerun's own side, for tests: a viewer's gRPC receiver (`rerun --port P --save FILE`, the
CLI that comes with rerun-sdk) and a reader of .rrd files (recording and blueprint)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import time
from pathlib import Path
from typing import TYPE_CHECKING

from ports import HeldPorts

if TYPE_CHECKING:
    import pyarrow as pa

QUIET = 0.5  # [s] a received file that has not grown for this long is complete
QUIET_WAIT = 10.0  # [s] at most


def _rerun_exe() -> str:
    import rerun_cli

    return str(Path(rerun_cli.__file__).parent / "rerun")


class Receiver:
    """`with Receiver(path) as r:` a Rerun gRPC server on 127.0.0.1 saving what it receives
    to `path`; `r.url` to connect to. The file is complete after the block."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self._held = HeldPorts(1, socket.SOCK_STREAM)
        self.port = self._held.ports[0]
        self.url = f"rerun+http://127.0.0.1:{self.port}/proxy"
        self.proc = None

    def __enter__(self):
        self._held.release()  # rerun binds it now
        self.proc = subprocess.Popen(
            [_rerun_exe(), "--bind", "127.0.0.1", "--port", str(self.port), "--save",
             str(self.path)], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL, start_new_session=True, env=dict(os.environ))
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", self.port)) == 0:
                    return self
            time.sleep(0.05)
        self.__exit__()
        raise RuntimeError("rerun --save did not start")

    def __exit__(self, *exc):
        if self.proc is None:
            return
        p, self.proc = self.proc, None
        # the viewer writes what it received some time after the sender's flush returned:
        # wait until the file stops growing (at most QUIET_WAIT) before stopping it
        deadline, size, still = time.monotonic() + QUIET_WAIT, -1, time.monotonic()
        while time.monotonic() < deadline and time.monotonic() - still < QUIET:
            now = self.path.stat().st_size if self.path.exists() else 0
            if now != size:
                size, still = now, time.monotonic()
            time.sleep(0.05)
        os.killpg(p.pid, signal.SIGINT)  # it finishes the file on Ctrl-C
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()


def RrdReader(path: str):  # noqa: N802 - rerun's class, imported when a test reads a file
    """rerun.chunk.RrdReader(path): rerun (1.2 s to import) is imported by the tests that read a
    recording, not by every worker's collection."""
    from rerun.chunk import RrdReader

    return RrdReader(path)


def _columns(rb: pa.RecordBatch) -> dict:
    """A batch's component columns (and its timelines, as floats / ints)."""
    import pyarrow as pa

    out = {}
    for f in rb.schema:
        if "RowId" in f.name:
            continue
        col = rb.column(f.name)
        if pa.types.is_timestamp(f.type) or pa.types.is_duration(f.type):
            col = col.cast(pa.int64())
        out[f.name] = col.to_pylist()
    return out


def read(path, blueprint: bool = False) -> dict[str, list[dict]]:
    """Entity path -> its chunks' columns, of the recording (or of its blueprint)."""
    reader = RrdReader(str(path))
    store = reader.blueprints()[0] if blueprint else None
    found: dict[str, list[dict]] = {}
    for ch in reader.stream(store=store):
        found.setdefault(str(ch.entity_path), []).append(_columns(ch.to_record_batch()))
    return found


def values(chunks: list[dict], name: str) -> list:
    """Every value of column `name` over the chunks, rows flattened."""
    out = []
    for c in chunks:
        for row in c.get(name, []):
            out.extend(row if isinstance(row, list) else [row])
    return out


def timeline(chunks: list[dict], name: str) -> list:
    return [t for c in chunks for t in c.get(name, [])]
