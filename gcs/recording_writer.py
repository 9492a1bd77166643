"""The process that writes `gcs plan`'s Rerun recording (RecordingWriter): importing rerun is
most of a recording's cost, so it is done on the other core while this process plans. This
module imports nothing heavy: gcs.cli starts the writer (`start_early`) before it imports the
command's module, whose imports (numpy, the planner) then overlap rerun's."""

from __future__ import annotations

import contextlib
import os
import pickle
import subprocess
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from missions import World
    from planner import Plan

WRITER_OSERROR = 3  # the recording writer's exit status when the file cannot be written
# the recording writer (RecordingWriter): imports rerun at once, then writes the job it reads
WRITER = f"""import gc, pickle, sys
gc.disable()
from gcs.recording import write_plan_recording
job = sys.stdin.buffer.read()
if job:
    try:
        write_plan_recording(*pickle.loads(job))
    except OSError as e:
        sys.stderr.write(f"{{e.errno}} {{e.strerror or e}}")
        sys.exit({WRITER_OSERROR})
gc.freeze()
"""


class RecordingWriter:
    """A process that writes the Rerun recording: started before planning, it imports rerun
    (about 0.4 s, most of the recording's cost) on the other core while this process plans,
    then writes the recording of the world and plan it is sent. It is in a session of its
    own (Ctrl-C reaches only this process, which decides) and writes nothing unless sent a
    whole job: closing its stdin early, or this process dying, ends it with no file."""

    def __init__(self):
        root = str(Path(__file__).resolve().parents[1])  # it imports the same gcs
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(
            [root, *filter(None, [os.environ.get("PYTHONPATH")])]))
        self.proc = subprocess.Popen([sys.executable, "-c", WRITER], stdin=subprocess.PIPE,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                     env=env, start_new_session=True)
        self.sent = False

    @staticmethod
    def worth_it() -> bool:
        """Only with a second core to import rerun on."""
        return len(os.sched_getaffinity(0)) > 1 if hasattr(os, "sched_getaffinity") else True

    def write(self, rrd: str, world: World, plan: Plan) -> bool:
        """Have the recording written and wait for it: True once written, False if the writer
        failed for a reason of its own (the caller then writes it itself); OSError if the
        file cannot be written."""
        self.sent = True
        _, err = self.proc.communicate(pickle.dumps((rrd, world, plan), protocol=5))
        if self.proc.returncode == WRITER_OSERROR:
            code, _, message = err.decode(errors="replace").partition(" ")
            raise OSError(int(code) if code.isdigit() else None, message, rrd)
        return self.proc.returncode == 0

    def close(self) -> None:
        """End the writer: waited for if it has its job (a recording is never cut short),
        killed if not (it has written nothing)."""
        if not self.sent and self.proc.poll() is None:
            self.proc.kill()
        with contextlib.suppress(OSError):  # EOF: a job cut short (Ctrl-C) is not written
            self.proc.stdin.close()
        self.proc.wait()
        self.proc.stderr.close()

    _early: RecordingWriter | None = None

    @classmethod
    def start_early(cls) -> None:
        """(gcs.cli, for the program's `gcs plan`) Start the writer now, if worth it."""
        if cls._early is None and cls.worth_it():
            cls._early = cls()

    @classmethod
    def early(cls) -> RecordingWriter | None:
        """The writer start_early started, now the caller's to close."""
        writer, cls._early = cls._early, None
        return writer

    @classmethod
    def close_early(cls) -> None:
        """End a writer started early that no command took (bad arguments, --help)."""
        writer = cls.early()
        if writer is not None:
            writer.close()
