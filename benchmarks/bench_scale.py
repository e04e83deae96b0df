"""Scale-out: ``riskdesign run --workers 2`` against the in-process run of the same 40-point study, side by side.

The study (written to a temporary folder) designs a 24-vehicle platoon whose
radios reach two vehicles either way (the ``range`` family, 45 links) at 40
delays τ ∈ [0.03, 0.2], each point with its frontier chain — 40 independent
units of work, as in a delay sweep of a design study.  Two unit sizes: the
main row's chains have 16 μ values (≈ 1.5 s of solver work per unit, what a
frontier for a figure needs), the second row's 4 (≈ 0.5 s per unit: there
the fixed costs of a cluster weigh most).  Each worker process pays a one-off
≈ 2 s (start, import) plus, on its first unit, the tracing of the solver
programs (the compiled programs come from the cache), so the speed-up grows
with the work per unit.  Both runs use the command line a user types
(``riskdesign run CONFIG --out DIR [--workers 2]``) in fresh processes, and
share one JAX persistent compilation cache (as a user's repeated runs do):
a warm-up run fills it first, so neither timed run pays the one-off compile.
Then, alternating, ``--repeat`` times: serial, ``--workers 2``.  The speed-up
is serial wall time over worker wall time (median over repeats); "unit s" is
the median of the units' own times (``seconds`` of results.json) in the serial
and the worker runs.  The two runs' point files are compared: the designs must
be identical.

The overhead of ``--workers`` on a 1-point run (which computes in-process,
without starting a cluster) is measured the same way.

Usage::

    python benchmarks/bench_scale.py              # ~7 min on 2 cores
    python benchmarks/bench_scale.py --repeat 2

Goal (issue 14): ≥ 1.6× with 2 workers on a 2-core machine; 1-point overhead < 2 s.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

import yaml


#: the μ values of one frontier chain: 16 (main row) or 4 (short units), geometric from 5e-4
CHAINS = {16: [round(0.0005 * 1.35 ** k, 7) for k in range(16)], 4: [0.0005, 0.001, 0.005, 0.01]}


def study_config(points: int, chain: int = 16) -> dict:
    taus = [round(0.03 + (0.2 - 0.03) * i / max(points - 1, 1), 6) for i in range(points)]
    return {"experiment": "study", "name": "bench-scale", "seed": 0,
            "platoon": {"n": 10, "g": 1.5, "tau": 0.1, "d": 0.5, "beta": 2.0},
            "risk": {"c": 1.5, "eps_collision": 0.05}, "graph": {"k": 0.5},
            "design": {"objective": "max_collision"},
            "study": {"n": [24], "tau": taus, "family": ["range"], "range": 2,
                      "frontier": CHAINS[chain]},
            "output": {"figures": False, "graphml": False}}


def timed_run(config_path, out, env, extra=()) -> float:
    shutil.rmtree(out, ignore_errors=True)
    start = time.perf_counter()
    subprocess.run(["riskdesign", "run", str(config_path), "--out", str(out), "--quiet", *extra], env=env, check=True)
    return time.perf_counter() - start


def unit_seconds(out) -> float:
    """The median of the units' own times in a run's results.json."""
    rows = json.loads((pathlib.Path(out) / "results.json").read_text())["rows"]
    return statistics.median(row["seconds"] for row in rows)


def designs(out) -> list:
    rows = json.loads((pathlib.Path(out) / "results.json").read_text())["rows"]
    return [{k: v for k, v in row.items() if k != "seconds"} for row in rows]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--points", type=int, default=40)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeat", type=int, default=1)
    args = parser.parse_args(argv)
    work = pathlib.Path(tempfile.mkdtemp(prefix="bench_scale_"))
    env = dict(os.environ, RISKDESIGN_JAX_CACHE=str(work / "jax-cache"))
    print(f"# bench_scale: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"python {platform.python_version()}, {args.points} study points, --workers {args.workers}")
    rows = []
    for points, chain in ((args.points, 16), (args.points, 4), (1, 16)):
        config = work / f"study_{points}_{chain}.yaml"
        config.write_text(yaml.safe_dump(study_config(points, chain)))
        warm = timed_run(config, work / "warm", env)  # fills the shared compilation cache
        serial, parallel, units = [], [], []
        for _ in range(args.repeat):
            serial.append(timed_run(config, work / "serial", env))
            parallel.append(timed_run(config, work / "workers", env, ("--workers", str(args.workers))))
            units.append((unit_seconds(work / "serial"), unit_seconds(work / "workers")))
        same = designs(work / "serial") == designs(work / "workers")
        unit = tuple(statistics.median(u[i] for u in units) for i in (0, 1))
        rows.append((points, chain, warm, statistics.median(serial), statistics.median(parallel), unit, same))
    print(f"| points (units) | μ per chain | unit s (serial / workers) | warm-up (compile) s | serial s | "
          f"--workers {args.workers} s | speed-up | overhead s | same designs |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|:---:|")
    for points, chain, warm, s, p, unit, same in rows:
        print(f"| {points} | {chain} | {unit[0]:.2f} / {unit[1]:.2f} | {warm:.1f} | {s:.1f} | {p:.1f} | "
              f"{s / p:.2f}× | {p - s:+.1f} | {'yes' if same else 'NO'} |", flush=True)
    shutil.rmtree(work, ignore_errors=True)
    return 0 if all(row[-1] for row in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
