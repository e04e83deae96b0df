"""Peak memory of a command and all its child processes (Linux), for the numbers in CONTRIBUTING.md.

Usage::

    python tools/peak_memory.py [--every SECONDS] -- COMMAND [ARG ...]

Runs COMMAND, samples its process tree every ``--every`` seconds (default
0.5) and prints, at the end, the peak over the samples of

* the sum of the processes' resident sets (RSS; counts pages shared by
  several processes -- the libraries of jaxlib, say -- once per process),
* the sum of their proportional sets (PSS, from ``/proc/PID/smaps_rollup``:
  a shared page counts 1/k in each of its k processes, so the sum is the
  memory the tree really holds), and
* the largest single process's RSS,

then exits with COMMAND's exit code.  Threads are not processes here: a
process is counted once however many threads it has (summing
``/proc/*/task`` entries counts a process once per thread).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time


def _children(pid: int) -> list[int]:
    """Direct children of ``pid`` (all its threads' children)."""
    out = []
    try:
        for task in os.listdir(f"/proc/{pid}/task"):
            try:
                with open(f"/proc/{pid}/task/{task}/children") as fh:
                    out += [int(c) for c in fh.read().split()]
            except OSError:
                continue
    except OSError:
        pass
    return out


def _tree(pid: int) -> set[int]:
    seen, todo = set(), [pid]
    while todo:
        p = todo.pop()
        if p not in seen:
            seen.add(p)
            todo += _children(p)
    return seen


def _kib(path: str, field: str) -> int:
    """A ``field:  N kB`` line of a /proc file, in KiB (0 if the process is gone)."""
    try:
        with open(path) as fh:
            for line in fh:
                if line.startswith(field + ":"):
                    return int(line.split()[1])
    except OSError:
        pass
    return 0


def sample(pid: int) -> tuple[int, int, int]:
    """(sum of RSS, sum of PSS, largest RSS) of the tree of ``pid``, in KiB."""
    tree = _tree(pid)
    rss = [_kib(f"/proc/{p}/status", "VmRSS") for p in tree]
    pss = [_kib(f"/proc/{p}/smaps_rollup", "Pss") for p in tree]
    return sum(rss), sum(pss), max(rss, default=0)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--every", type=float, default=0.5, help="seconds between samples")
    parser.add_argument("command", nargs=argparse.REMAINDER, help="the command (after --)")
    args = parser.parse_args(argv)
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not command:
        parser.error("no command given (put it after --)")
    start = time.perf_counter()
    proc = subprocess.Popen(command)
    peak = [0, 0, 0]
    while proc.poll() is None:
        peak = [max(a, b) for a, b in zip(peak, sample(proc.pid))]
        time.sleep(args.every)
    gib = 1024.0**2
    print(f"peak_memory: {time.perf_counter() - start:.0f} s; peak over the process tree: RSS sum "
          f"{peak[0] / gib:.2f} GiB, PSS sum {peak[1] / gib:.2f} GiB, largest process {peak[2] / gib:.2f} GiB "
          f"(sampled every {args.every} s)", file=sys.stderr)
    return proc.returncode


if __name__ == "__main__":
    sys.exit(main())
