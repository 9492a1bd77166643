"""The CPU of the whole test suite by process kind, background processes included: `time`
counts only the processes that were waited for, and the picture's Chromium and `rerun`, or
setsid'd helpers, escape it. Samples /proc every 0.2 s over the process tree of the command
and keeps each process's last utime + stime (a process living less than a sample is missed).

    python benchmarks/suite_cpu.py [COMMAND ...]      (default: python -m pytest -q)

Prints the command's own output, then the wall time, the total, and one row per kind
(xdist workers, `sim serve --map M`, `gcs SUBCOMMAND`, chromium, rerun, ...)."""

from __future__ import annotations

import collections
import os
import subprocess
import sys
import time

TICK = os.sysconf("SC_CLK_TCK")


def kind(pid: int) -> str:
    try:
        argv = [a.decode(errors="replace")
                for a in open(f"/proc/{pid}/cmdline", "rb").read().split(b"\0") if a]
    except OSError:
        return "?"
    text = " ".join(argv)
    if "serve" in argv and "--map" in argv:
        return "sim serve --map " + argv[argv.index("--map") + 1].rsplit("/", 1)[-1]
    if "-m" in argv:  # gcs SUBCOMMAND, planner.compiled (the ahead-of-time build), pytest
        return " ".join(argv[argv.index("-m") + 1:][:2 if "gcs" in argv else 1])
    if "exec(eval(sys.stdin.readline()))" in text:
        return "xdist worker"
    for name in ("pytest", "mavsdk_server", "chromium", "rerun", "recording_picture"):
        if name in text:
            return name
    return (argv[0].rsplit("/", 1)[-1] + " " + " ".join(argv[1:2]))[:60] if argv else "?"


def tree(root: int) -> dict[tuple[int, int], float]:
    """(pid, start tick) -> CPU [s] of root and its descendants now."""
    procs = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                fields = open(f"/proc/{d}/stat").read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            procs[int(d)] = (int(fields[1]), (int(fields[11]) + int(fields[12])) / TICK,
                             int(fields[19]))
    members, grew = {root}, True
    while grew:
        new = {pid for pid, (ppid, _, _) in procs.items() if ppid in members} - members
        members |= new
        grew = bool(new)
    return {(pid, procs[pid][2]): procs[pid][1] for pid in members if pid in procs}


def main(argv: list[str]) -> int:
    cmd = argv or [sys.executable, "-m", "pytest", "-q"]
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd)
    cpu: dict[tuple[int, int], float] = {}
    kinds: dict[tuple[int, int], str] = {}
    while proc.poll() is None:
        for key, c in tree(proc.pid).items():
            cpu[key] = c
            seen = kind(key[0])  # each time: a child is first seen with its parent's argv
            kinds[key] = kinds.get(key, "?") if seen == "?" else seen
        time.sleep(0.2)
    wall = time.monotonic() - t0
    by = collections.defaultdict(lambda: [0.0, 0])
    for key, c in cpu.items():
        by[kinds[key]][0] += c
        by[kinds[key]][1] += 1
    print(f"wall {wall:.1f} s, CPU {sum(c for c, _ in by.values()):.1f} s (sampled)\n"
          f"{'CPU s':>7} {'procs':>5}  kind")
    for k, (c, n) in sorted(by.items(), key=lambda kv: -kv[1][0]):
        if c >= 0.05:
            print(f"{c:7.1f} {n:5d}  {k}")
    return proc.returncode


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
