"""`gcs`: the operator's command line. Each subcommand lives in its own module with
`add_arguments(parser)` and `run(args, env) -> ExitStatus`; this file only wires them."""

from __future__ import annotations

import argparse
import contextlib
import gc
import importlib
import logging
import re
import signal
import sys
import threading
from dataclasses import dataclass, field
from enum import IntEnum
from pathlib import Path
from typing import TextIO


class ExitStatus(IntEnum):
    OK = 0
    ERROR = 1  # the job ran and failed (unsafe plan, upload failed, collision in flight)
    BAD_INPUT = 2  # unusable input: map, plan file, arguments
    INTERRUPTED = 130  # Ctrl-C


@dataclass
class Env:
    """What a command may touch; tests pass their own streams to run the CLI in-process."""

    stdout: TextIO = field(default_factory=lambda: sys.stdout)
    stderr: TextIO = field(default_factory=lambda: sys.stderr)
    # the `gcs` program itself, not a test calling main() in its own process: a command may
    # then start helper processes (gcs plan's recording writer)
    program: bool = False

    def error(self, message: str) -> None:
        print(f"gcs: error: {message}", file=self.stderr, flush=True)


# subcommand name -> module in gcs/ providing add_arguments(parser) and run(args, env)
COMMANDS = {
    "plan": ("gcs.cmd_plan", "plan routes for every vehicle of a map and write a plan file"),
    "plan-and-upload": (
        "gcs.cmd_plan_and_upload",
        "plan, build missions, upload them to the vehicles (embedded simulator by default)",
    ),
    "upload": ("gcs.cmd_upload", "upload a mission file (.plan, .waypoints) to a vehicle"),
    "download": ("gcs.cmd_download", "read a vehicle's mission into a .plan or .waypoints file"),
    "clear": ("gcs.cmd_clear", "clear a vehicle's mission"),
    "status": ("gcs.cmd_status", "show each vehicle's autopilot, mode, position and mission"),
    "export": ("gcs.cmd_export", "export a plan's missions as QGC .plan and .waypoints files"),
    "compare": (
        "gcs.cmd_compare",
        "run SSA and the paper's peers on its maps; tables, figures, statistics",
    ),
}


class UsageError(Exception):
    """A command line argparse rejected; the message is one line."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        # "argument --speed: must be > 0, got nan" -> "--speed must be > 0, got nan"
        message = re.sub(r"^argument (-[\w-]+)(?:/[\w-]+)*: (?=must be)", r"\1 ", message)
        raise UsageError(f"{self.prog}: {message} (see {self.prog} --help)")


DESCRIPTION = ("gcs: the operator's ground station. Plan collision-free routes for a map's"
               " vehicles, turn them into MAVLink missions, export, upload and fly them, and"
               " compare the optimizers. Exit status: 0 ok, 1 the job failed, 2 bad input,"
               " 130 interrupted.")


def version() -> str:
    import importlib.metadata

    try:
        return importlib.metadata.version("salpgcs")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


class _Version(argparse.Action):
    """argparse's "version" action, with the version looked up only when asked for
    (importlib.metadata is slow to import)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS,
                 help="show program's version number and exit"):
        super().__init__(option_strings, dest, nargs=0, default=default, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        parser._print_message(f"{parser.prog} {version()}\n", sys.stdout)
        parser.exit()


def build_parser(argv: list[str] | None = None) -> tuple[argparse.ArgumentParser, dict]:
    """The parser and each command's module. With `argv` naming a command, only that
    command's module is imported (the others are listed in --help all the same): a command
    does not pay for the imports of the others (rerun, pymavlink, scipy, matplotlib)."""
    parser = _Parser(prog="gcs", description=DESCRIPTION)
    parser.add_argument("--version", action=_Version)
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    chosen = _command_of(argv)
    modules = {}
    for name, (modname, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if chosen is not None and name != chosen:
            continue
        try:
            mod = importlib.import_module(modname)
        except ModuleNotFoundError as e:
            if e.name is None or _is_ours(e.name):
                raise  # a bug of ours (a misspelt module): never silently drop a command
            mod = _MissingDependency(name, e.name)
        mod.add_arguments(p)
        modules[name] = mod
    return parser, modules


def _command_of(argv: list[str] | None) -> str | None:
    """The command `argv` runs (its first word that is not an option), if it is one of ours;
    None otherwise (then every command's module is imported, as `gcs --help` needs)."""
    if argv is None:
        return None
    word = next((a for a in argv if not a.startswith("-")), None)
    return word if word in COMMANDS else None


def _is_ours(module: str) -> bool:
    """Whether `module` would live in this project's tree (gcs/, planner/, ...)."""
    top = module.partition(".")[0]
    root = Path(__file__).resolve().parents[1]
    return (root / top).is_dir() or (root / f"{top}.py").is_file()


class _MissingDependency:
    """A command whose third-party dependency is not installed: it still shows in --help,
    and running it is a one-line error naming the module (the other commands work)."""

    def __init__(self, command: str, module: str):
        self.command, self.module = command, module

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        pass  # its options are unknown: main() lets any through to the error

    def run(self, args: argparse.Namespace, env: Env) -> ExitStatus:
        env.error(f"gcs {self.command} needs the Python module {self.module!r}, which is not"
                  " installed here (python -m pip install -e . installs it)")
        return ExitStatus.ERROR


def main(argv: list[str] | None = None, env: Env | None = None) -> int:
    """Run one command. Ctrl-C, and SIGTERM once its handler is in place, end it with one
    line and exit status 130 wherever they come, start-up and clean-up included."""
    env = env or Env(program=argv is None)
    try:
        return _main(argv, env)
    except KeyboardInterrupt:
        env.error("interrupted")
        return ExitStatus.INTERRUPTED
    finally:
        if argv is None:  # the program itself (tests pass argv and keep their collector)
            gc.freeze()  # the exit's collections skip what the command built: 0.3-0.7 s


def _main(argv: list[str] | None, env: Env) -> int:
    if argv is None:
        gc.disable()  # the imports build ~100 000 objects that live to the end: no collections
    parser, modules = build_parser(sys.argv[1:] if argv is None else argv)
    if argv is None:
        gc.freeze()  # ... and later collections skip them
        gc.enable()
    try:
        with contextlib.redirect_stdout(env.stdout):  # --help goes to the injected stdout
            args, rest = parser.parse_known_args(argv)
            if rest and not isinstance(modules.get(args.command), _MissingDependency):
                parser.error(f"unrecognized arguments: {' '.join(rest)}")  # as parse_args
    except UsageError as e:
        env.error(str(e))
        return ExitStatus.BAD_INPUT
    except SystemExit as e:  # --help
        return ExitStatus.OK if not e.code else ExitStatus.BAD_INPUT
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
        stream=env.stderr,
    )
    with _sigterm_as_ctrl_c():
        return int(modules[args.command].run(args, env))


@contextlib.contextmanager
def _sigterm_as_ctrl_c():
    """SIGTERM takes the Ctrl-C path in every command (files closed, exit status 130);
    plan-and-upload refines this with its own handlers while it talks to vehicles."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    saved = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, saved)


if __name__ == "__main__":
    sys.exit(main())
