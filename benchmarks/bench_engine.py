"""Benchmark of the delay H2 engine on directed platoons (issue 13).

Run:  python benchmarks/bench_engine.py [--sizes 20 100] [--topologies pf tpf] [--repeats 7]
                                        [--lyapunov-max-n 0]

For each n and information-flow topology (predecessor following PF with k = 1,
two-predecessor following TPF with k = k2 = 0.5; tau = 0.1, beta = 0.5,
g = 1, double integrators, leaderless) prints

* ``sigma``:      ``jit(directed_sigma)(W, beta)``, per-vehicle beta (n,)
                  -- compile time (first call minus warm) and warm time
                  (median of ``--repeats`` calls);
* ``value+grad``: ``jit(value_and_grad(sum sigma^2, (W, beta)))``;
* ``quad_vec``:   the plain baseline, the same variances
                  :math:`\\sigma_i^2 = \\frac1\\pi\\int_0^\\infty |G_i(i\\omega)|^2 d\\omega`
                  by ``scipy.integrate.quad_vec`` (adaptive Gauss--Kronrod
                  on all n - 1 entries at once, epsrel 1e-10, the infinite
                  interval mapped by SciPy), each frequency one
                  (n - 1)-sized complex LU of the same companion-form
                  characteristic matrix :math:`P(s) = s^2 I - (H_0 + sH_1)e^{-s\\tau}`
                  the engine uses (so the baseline gets the same reduction);
* ``quad``:       ``scipy.integrate.quad`` on each variance separately
                  (n - 1 integrals), n <= 20 only;
* accuracy:      max relative difference of sigma between the baseline and
                  the engine, and (n <= ``--lyapunov-max-n``) between the
                  engine and the exact delay-Lyapunov method.

Each (n, topology) case runs in its own subprocess with a time limit
(``--timeout``, default 600 s), so a slow case is reported as ``timeout``
instead of stalling the table.  (Before the fix in
``riskdesign/kernel/_delay_frequency.py`` (``_lapack_batch``) the n = 100
value+grad deadlocked in jaxlib's batched LAPACK kernels; see
``docs/directed.md``.)

Targets (issue 13): n = 20 sigma <= 50 ms warm, value+grad <= 200 ms warm;
n = 100 <= 5 s.  No BLAS environment variable is set here: the engine runs
SciPy's OpenBLAS single-threaded
(importing riskdesign sets one BLAS thread: :mod:`riskdesign._config`); XLA's Eigen
threads default to 1 (the shared 2-core machine; see bench_model.py).
"""

from __future__ import annotations

import os

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import scipy.integrate  # noqa: E402

import riskdesign as rd  # noqa: E402
from riskdesign.model import directed  # noqa: E402

TAU, BETA, G = 0.1, 0.5, 1.0
TOPOLOGIES = {"pf": lambda n: rd.topologies.pf(n, 1.0), "tpf": lambda n: rd.topologies.tpf(n, 0.5, 0.5),
              "bd": lambda n: rd.topologies.bd(n, 1.0), "plf": lambda n: rd.topologies.plf(n, 1.0, 0.5)}


def timed(fun, repeats):
    """(first call seconds, median warm seconds) with results blocked on."""
    t0 = time.perf_counter()
    jax.block_until_ready(fun())
    first = time.perf_counter() - t0
    warm = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fun())
        warm.append(time.perf_counter() - t0)
    return first, statistics.median(warm)


def baseline_system(weights, beta):
    """(H0, H1, B1) of the gap system in companion form, from the exported state space."""
    ss = rd.to_statespace(weights, g=G, tau=TAU, beta=beta)
    m = ss.C.shape[0]
    a1, b = np.asarray(ss.A1), np.asarray(ss.B)
    assert np.array_equal(np.asarray(ss.A0), np.eye(2 * m, k=m))     # x0' = x1, x1' = delayed feedback
    return a1[m:, :m], a1[m:, m:], b[m:]


def integrand(h0, h1, b1):
    """omega -> |G_i(i omega)|^2 / pi for every gap i (the engine's Parseval integrand)."""
    eye = np.eye(h0.shape[0])

    def f(omega):
        s = 1j * omega
        p = s * s * eye - (h0 + s * h1) * np.exp(-s * TAU)
        g = np.linalg.solve(p, b1)
        return np.sum(g.real**2 + g.imag**2, axis=1) / np.pi
    return f


def quad_vec_sigma(h0, h1, b1):
    value, _ = scipy.integrate.quad_vec(integrand(h0, h1, b1), 0.0, np.inf, epsrel=1e-10, epsabs=0.0, limit=4000)
    return np.sqrt(value)


def quad_sigma(h0, h1, b1):
    f = integrand(h0, h1, b1)
    out = []
    for i in range(h0.shape[0]):
        value, _ = scipy.integrate.quad(lambda w: f(w)[i], 0.0, np.inf, epsrel=1e-10, epsabs=0.0, limit=4000)
        out.append(value)
    return np.sqrt(out)


def run_case(name, n, repeats, lyapunov_max_n):
    """Yield (method, compile s, warm s, note) rows as they are measured."""
    w = jnp.asarray(directed.as_directed_weights(TOPOLOGIES[name](n)))
    beta = jnp.full(n, BETA)
    sigma = jax.jit(lambda w_, b_: rd.directed_sigma(w_, g=G, tau=TAU, beta=b_))
    value_grad = jax.jit(jax.value_and_grad(
        lambda w_, b_: jnp.sum(rd.directed_sigma(w_, g=G, tau=TAU, beta=b_) ** 2), argnums=(0, 1)))
    first, warm = timed(lambda: sigma(w, beta), repeats)
    s_engine = np.asarray(sigma(w, beta))
    assert np.all(np.isfinite(s_engine)), (name, n)
    yield (("sigma", first - warm, warm, ""))
    first, warm = timed(lambda: value_grad(w, beta), repeats)
    yield (("value+grad", first - warm, warm, ""))
    h0, h1, b1 = baseline_system(w, np.asarray(beta))
    runs = []
    for _ in range(3 if n <= 20 else 1):
        t0 = time.perf_counter()
        s_base = quad_vec_sigma(h0, h1, b1)
        runs.append(time.perf_counter() - t0)
    warm = statistics.median(runs)
    yield (("quad_vec", 0.0, warm, f"|sigma/engine - 1| = {np.max(np.abs(s_base / s_engine - 1)):.1e}"))
    if n <= 20:
        t0 = time.perf_counter()
        s_quad = quad_sigma(h0, h1, b1)
        yield (("quad (per gap)", 0.0, time.perf_counter() - t0,
                     f"|sigma/engine - 1| = {np.max(np.abs(s_quad / s_engine - 1)):.1e}"))
    if n <= lyapunov_max_n:
        t0 = time.perf_counter()
        s_exact = np.asarray(rd.directed_sigma(w, g=G, tau=TAU, beta=beta, method="lyapunov"))
        yield (("lyapunov (exact)", 0.0, time.perf_counter() - t0,
                     f"|engine/exact - 1| = {np.max(np.abs(s_engine / s_exact - 1)):.1e}"))


def _print_rows(n, name, rows):
    engine = rows[0][2] if rows and rows[0][2] else float("nan")
    for method, compile_s, warm_s, note in rows:
        ratio = f"{warm_s / engine:8.1f}" if warm_s is not None and engine == engine else f"{'':>8}"
        comp = f"{1e3 * compile_s:9.0f}" if compile_s else f"{'':>9}"
        warm = f"{1e3 * warm_s:10.1f}" if warm_s is not None else f"{'timeout':>10}"
        print(f"{n:>4} {name:>5}  {method:<17} {comp} {warm} {ratio}  {note}", flush=True)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[20, 100])
    parser.add_argument("--topologies", nargs="+", default=["pf", "tpf"], choices=sorted(TOPOLOGIES))
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--lyapunov-max-n", type=int, default=0,
                        help="also time the exact delay-Lyapunov method up to this n (O(n^6); n = 10 takes ~10 s)")
    parser.add_argument("--timeout", type=float, default=600.0, help="seconds per (n, topology) case")
    parser.add_argument("--one", nargs=2, metavar=("N", "TOPOLOGY"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    jax.config.update("jax_enable_x64", True)
    if args.one:
        for row in run_case(args.one[1], int(args.one[0]), args.repeats, args.lyapunov_max_n):
            print("ROW " + json.dumps(row), flush=True)
        return
    print(f"jax {jax.__version__}, tau = {TAU}, beta = {BETA}, g = {G}; times in ms (compile = first - warm)")
    header = f"{'n':>4} {'graph':>5}  {'method':<17} {'compile':>9} {'warm':>10} {'ratio':>8}  accuracy"
    print(header)
    print("-" * len(header))
    for n in args.sizes:
        for name in args.topologies:
            command = [sys.executable, __file__, "--one", str(n), name, "--repeats", str(args.repeats),
                       "--lyapunov-max-n", str(args.lyapunov_max_n)]
            process = subprocess.Popen(command, stdout=subprocess.PIPE, text=True)
            rows = []
            try:
                out, _ = process.communicate(timeout=args.timeout)
            except subprocess.TimeoutExpired:
                process.kill()
                out, _ = process.communicate()
                rows_done = [tuple(json.loads(line[4:])) for line in out.splitlines() if line.startswith("ROW ")]
                rows = rows_done or [("sigma", None, None, "")]
                rows.append(("(next row)", None, None, f"timeout after {args.timeout:.0f} s "))
            else:
                rows = [tuple(json.loads(line[4:])) for line in out.splitlines() if line.startswith("ROW ")]
            _print_rows(n, name, rows)


if __name__ == "__main__":
    main()
