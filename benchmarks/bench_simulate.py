"""Throughput and memory of :func:`riskdesign.simulate`.

Prints a table: vehicle-steps per second of the jit-compiled, path-batched
``lax.scan`` simulator against a plain NumPy loop of the same recursion
(vectorised over paths, a Python loop over time, NumPy's Gaussian generator)
in the same run, and the peak resident memory of a long streaming run.

Usage::

    python benchmarks/bench_simulate.py                  # default sizes
    python benchmarks/bench_simulate.py --long-steps 1000000 --long-paths 10000

Goal: >= 2e7 vehicle-steps/s for n = 10 and 1000 paths on the 2-core CPU.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import riskdesign as rd

N, TAU, BETA, G, D, DT = 10, 0.07, 1 / 3, 2.0, 1.0, 0.01


def example1_weights(r=1.74):
    unit = np.asarray(rd.topologies.random_connected(N, p=0.7, seed=0)) > 0
    return unit.astype(float) * r


def numpy_loop(w, n_paths, steps, seed=0):
    """Reference Euler-Maruyama with the same streaming statistics: NumPy, Python loop over time."""
    lap = np.diag(w.sum(axis=1)) - w
    m = int(round(TAU / DT))
    rng = np.random.default_rng(seed)
    e = np.zeros((n_paths, N))
    v = np.zeros((n_paths, N))
    history = [np.zeros((n_paths, N))] * m  # L (v + beta e) of the last m steps
    acc = [np.zeros((n_paths, N - 1)) for _ in range(6)]
    prev_c = prev_d = np.zeros((n_paths, N - 1), dtype=bool)
    for _ in range(steps):
        dev = e[:, 1:] - e[:, :-1]
        in_c, in_d = dev < -0.5, dev > 0.5
        for a, x in zip(acc, (dev, dev * dev, in_c, in_d, in_c & ~prev_c, in_d & ~prev_d)):
            a += x
        prev_c, prev_d = in_c, in_d
        now = (v + BETA * e) @ lap
        history.append(now)
        force = history.pop(0) if m else now
        e, v = e + DT * v, v - DT * force + G * np.sqrt(DT) * rng.standard_normal((n_paths, N))
    return acc


def _timed(fn):
    """(wall seconds, CPU seconds of this process, all threads) of ``fn()``."""
    wall, cpu = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - wall, time.process_time() - cpu


def time_simulator(w, n_paths, steps, seed):
    return _timed(lambda: rd.simulate(w, g=G, tau=TAU, beta=BETA, d=D, t_end=steps * DT, dt=DT,
                                      n_paths=n_paths, seed=seed))


def throughput(n_paths, steps, numpy_steps):
    """Vehicle-steps per wall second and per CPU second, simulator and NumPy loop."""
    w = example1_weights()
    first, _ = time_simulator(w, n_paths, steps, seed=0)  # includes compilation
    wall, cpu = min(time_simulator(w, n_paths, steps, seed=s) for s in (1, 2))
    np_wall, np_cpu = _timed(lambda: numpy_loop(w, n_paths, numpy_steps))
    work, np_work = n_paths * N * steps, n_paths * N * numpy_steps
    return dict(jax=work / wall, jax_cpu=work / cpu, numpy=np_work / np_wall, numpy_cpu=np_work / np_cpu,
                compile=first - wall, seconds=wall)


def long_run_child(n_paths, steps):
    """Run in a fresh process so that ru_maxrss measures this run only."""
    w = example1_weights()
    t0 = time.perf_counter()
    res = rd.simulate(w, g=G, tau=TAU, beta=BETA, d=D, t_end=steps * DT, dt=DT, n_paths=n_paths,
                      seed=7, save_every=None, n_batches=20)
    took = time.perf_counter() - t0
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # MiB on Linux
    print(f"{took:.3f} {rss:.1f} {np.sqrt(res.gap_var).max():.4f}")


def long_run(n_paths, steps):
    """(seconds, peak RSS MiB, import-baseline RSS MiB, max sigma_i) of a streaming run."""
    here = Path(__file__).resolve().parent
    code = f"from bench_simulate import long_run_child; long_run_child({n_paths}, {steps})"
    out = subprocess.run([sys.executable, "-c", code], cwd=here, capture_output=True, text=True,
                         check=True).stdout.split()
    code = ("import resource, riskdesign, jax.numpy as jnp; jnp.zeros(1).block_until_ready(); "
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)")
    base = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    return float(out[0]), float(out[1]), float(base[0]), float(out[2])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--paths", type=int, default=1000)
    parser.add_argument("--steps", type=int, default=8000)
    parser.add_argument("--numpy-steps", type=int, default=1000)
    parser.add_argument("--long-paths", type=int, default=1000)
    parser.add_argument("--long-steps", type=int, default=40000)
    args = parser.parse_args(argv)
    load = os.getloadavg()[0]
    print(f"n = {N}, dt = {DT}, tau = {TAU} (m = 7), streaming statistics; {os.cpu_count()} CPUs, "
          f"load average {load:.1f}")
    print(f"{'paths':>6}  {'implementation':<32}{'veh-steps/s (wall)':>20}{'ratio':>7}{'veh-steps/CPU-s':>18}{'ratio':>7}")
    for paths, steps, np_steps in ((args.paths, args.steps, args.numpy_steps), (100, 4 * args.steps, 4 * args.numpy_steps)):
        r = throughput(paths, steps, np_steps)
        print(f"{paths:>6}  {'riskdesign.simulate (jit scan)':<32}{r['jax']:>20.3e}{r['jax'] / r['numpy']:>7.2f}"
              f"{r['jax_cpu']:>18.3e}{r['jax_cpu'] / r['numpy_cpu']:>7.2f}")
        print(f"{paths:>6}  {'plain NumPy loop':<32}{r['numpy']:>20.3e}{1.0:>7.2f}{r['numpy_cpu']:>18.3e}{1.0:>7.2f}")
        if paths == args.paths:
            print(f"        goal 2e7 vehicle-steps/s (wall): {'met' if r['jax'] >= 2e7 else 'NOT met'} "
                  f"(compile ~{r['compile']:.1f} s excluded; {steps} steps in {r['seconds']:.2f} s)")
    took, rss, base, smax = long_run(args.long_paths, args.long_steps)
    saved = args.long_paths * args.long_steps * (N - 1) * 8 / 2**30
    print(f"long streaming run: {args.long_paths} paths x {args.long_steps} steps in {took:.1f} s "
          f"({args.long_paths * N * args.long_steps / took:.3e} vehicle-steps/s), peak RSS {rss:.0f} MiB "
          f"(import baseline {base:.0f} MiB); storing all gaps would need {saved:.2f} GiB; max sigma_i = {smax}")


if __name__ == "__main__":
    main()
