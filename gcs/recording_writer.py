"""The process that writes `gcs plan`'s Rerun recording (RecordingWriter): importing rerun is
most of a recording's cost, so it is done on the other core while this process plans. gcs
plan forks the writer once its own imports are done (numpy, the planner: the writer has them
too, and imports only rerun); this module imports nothing heavy."""

from __future__ import annotations

import contextlib
import gc
import os
import pickle
import signal
import sys
import threading
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from missions import World
    from planner import Plan

WRITTEN = b"written"  # the writer's word once the recording is closed and in place
TRACE = os.environ.get("SALPGCS_TRACE")  # a file: benchmarks/gcs_startup.py's timeline


def trace(event: str) -> None:
    """With SALPGCS_TRACE=FILE, append the wall-clock time and `event` to FILE (the
    benchmark's timeline of the program and its writer)."""
    if TRACE:
        import time

        with open(TRACE, "a") as f:
            f.write(f"{time.time():.6f} {event}\n")


class RecordingWriter:
    """A process that writes the Rerun recording: forked before planning, it imports rerun
    (about 0.3 s of CPU, most of the recording's cost) on the other core while this process
    plans, then writes the recording of the world and plan it is sent, says "written" once
    the file is closed and in place, and ends at once (os._exit: no finalization). It is in a
    session of its own (Ctrl-C reaches only this process, which decides) and writes nothing
    unless sent a whole job: closing the job's pipe early, or this process dying, ends it
    with no file."""

    def __init__(self):
        job_r, self._job = os.pipe()
        self._said, said_w = os.pipe()
        with contextlib.suppress(AttributeError, OSError):  # Linux: the job fits at once
            import fcntl

            fcntl.fcntl(self._job, fcntl.F_SETPIPE_SZ, 1 << 20)
        trace("program: forks the writer")
        self.pid = os.fork()
        if self.pid == 0:
            os.close(self._job)
            os.close(self._said)
            _serve(job_r, said_w)  # never returns
        os.close(job_r)
        os.close(said_w)
        self.sent = False
        self.returncode: int | None = None

    @staticmethod
    def worth_it() -> bool:
        """Only with a second core to import rerun on, and where the process may fork: on
        Linux (macOS's system libraries are not safe in a forked child), with no other
        thread (one could hold a lock the copy would wait for forever)."""
        return (sys.platform == "linux" and len(os.sched_getaffinity(0)) > 1
                and threading.active_count() == 1)

    def write(self, rrd: str, world: World, plan: Plan) -> bool:
        """Have the recording written and wait for the writer's word: True once written
        (closed and in place), False if the writer failed for a reason of its own (the caller
        then writes it itself); OSError if the file cannot be written."""
        self.sent = True
        job = pickle.dumps((rrd, world, plan), protocol=5)
        with contextlib.suppress(BrokenPipeError), open(self._job, "wb") as f:
            self._job = None
            f.write(job)  # the writer reads it whole once rerun is imported
        trace("program: job sent")
        said = os.read(self._said, 4096)  # one write, just before the writer's os._exit
        trace("program: heard the writer")
        if said.startswith(b"E"):
            code, _, message = said[1:].decode(errors="replace").partition(" ")
            raise OSError(int(code) if code.isdigit() else None, message, rrd)
        return said == WRITTEN

    def close(self) -> None:
        """End the writer: killed if it has no job (it has written nothing), else waited for
        (a recording is never cut short; once written, the writer is only exiting)."""
        if not self.sent and self.returncode is None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.pid, signal.SIGKILL)
        for fd in (self._job, self._said):  # EOF: a job cut short (Ctrl-C) is not written
            if fd is not None:
                os.close(fd)
        self._job = self._said = None
        if self.returncode is None:
            self.returncode = os.waitstatus_to_exitcode(os.waitpid(self.pid, 0)[1])
        trace("program: writer ended")


def _serve(job_fd: int, said_fd: int) -> None:
    """The forked writer: import rerun, read the whole job, write it, say so, os._exit (no
    finalization, no atexit handler or `finally` of the program it was forked from)."""
    ok = False
    try:
        os.setsid()
        gc.disable()  # rerun's imports build objects that live to the end: no collections
        null = os.open(os.devnull, os.O_RDWR)
        for fd in (0, 1, 2):  # rerun's warnings not on the program's terminal
            os.dup2(null, fd)
        trace("writer: started")
        import rerun  # noqa: F401  the slow part, while the program plans

        trace("writer: rerun imported")
        from gcs.recording import write_plan_recording

        trace("writer: gcs.recording imported")

        chunks = []
        while chunk := os.read(job_fd, 1 << 20):
            chunks.append(chunk)
        if chunks:
            trace("writer: job read")
            try:
                write_plan_recording(*pickle.loads(b"".join(chunks)))
                said = WRITTEN
                trace("writer: recording written and closed")
            except OSError as e:
                said = f"E{e.errno} {e.strerror or e}".encode()
            os.write(said_fd, said)  # the program may return on this word: exit at once
        ok = True
    finally:
        os._exit(0 if ok else 1)
