"""Benchmark of riskdesign.optimize against the strong peers, side by side in one run.

Peers (what a user with JAX would write): scipy's SLSQP on the epigraph form
``min t s.t. σ_i(k, β) <= t, stability margin >= m_min`` with the exact
Jacobian of ``rd.sigma`` by ``jax.jacrev`` (jitted), and scipy's L-BFGS-B on
the same objective ``max_i σ_i`` with ``jax.value_and_grad`` (jitted).  All
three start from the same point; the peers' functions (and the clock's own jitted evaluation of each iterate) are compiled before
the clock starts.  Each peer runs three times and the run with the median
time is reported, as ours is the median of five warm runs.  "Time to 1e-6" is the wall time until the objective is
within 1e-6 (relative) of the reference value: σ* (Lemma 2, closed form)
for all pairs, otherwise the best value any method reached.

Usage::

    python benchmarks/bench_design.py            # the n = 20 table, n = 100 and n = 300 runs, cold start
    python benchmarks/bench_design.py --quick    # the n = 20 table only
    python benchmarks/bench_design.py --cold     # the cold start only (import + one optimize at n = 10)
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import scipy.optimize as so

import riskdesign as rd

G, TAU, D_GAP = 1.5, 0.1, 0.5
PLATOON = rd.Platoon(g=G, tau=TAU, d=D_GAP)
TARGET = 1e-6


def problem(n, r, seed=0):
    """Mask (all pairs or range r), a seeded start on it and β0."""
    mask = ~np.eye(n, dtype=bool) if r is None else rd.topologies.communication_range(n, r)
    rng = np.random.default_rng(seed)
    w = np.where(mask, rng.uniform(0.2, 1.0, (n, n)), 0.0)
    w = np.triu(w, 1) + np.triu(w, 1).T
    # a stable start: scale so that λ_max τ = 0.5 at β0 = 2
    lam_max = np.linalg.eigvalsh(np.diag(w.sum(1)) - w)[-1]
    return mask, w * 0.5 / (lam_max * TAU), 2.0


class Clock:
    """Records (seconds, objective) after every call of the objective of a peer."""

    def __init__(self):
        self.start = time.perf_counter()
        self.trace = []

    def record(self, value):
        self.trace.append((time.perf_counter() - self.start, float(value)))

    def time_to(self, reference):
        for seconds, value in self.trace:
            if value <= reference * (1 + TARGET):
                return seconds
        return None

    def best(self):
        return min((v for _, v in self.trace), default=np.inf)


def peers(mask, w0, beta0):
    n = mask.shape[0]
    rows, cols = np.nonzero(np.triu(mask, 1))
    m = rows.size
    k0 = w0[rows, cols]

    def weights(x):
        w = jnp.zeros((n, n)).at[rows, cols].set(x[:m])
        return w + w.T

    def sig(x):
        return rd.sigma(weights(x), PLATOON, beta=x[m])

    def margin(x):
        lam = jnp.linalg.eigvalsh(rd.laplacian(weights(x)))
        return rd.max_stable_s1(x[m] * TAU) - lam[-1] * TAU - 1e-3

    cons_f = jax.jit(lambda x: jnp.concatenate([x[m + 1] - sig(x), margin(x)[None]]))
    cons_j = jax.jit(jax.jacrev(lambda x: jnp.concatenate([x[m + 1] - sig(x), margin(x)[None]])))
    max_vg = jax.jit(jax.value_and_grad(lambda x: jnp.max(sig(x))))
    x0 = np.concatenate([k0, [beta0]])
    z0 = np.concatenate([x0, [float(jnp.max(sig(jnp.asarray(x0)))) * 1.001]])
    cons_f(z0).block_until_ready(), cons_j(z0).block_until_ready(), max_vg(x0)[0].block_until_ready()

    # the clock's own evaluation (max σ of the iterate, inside S?) jitted and compiled too: it is not the peer's work
    progress = jax.jit(lambda z: (jnp.max(sig(z)), margin(z)))
    jax.block_until_ready(progress(jnp.asarray(z0)))
    runs = [_peer_runs(m, z0, x0, cons_f, cons_j, max_vg, progress) for _ in range(_PEER_RUNS)]
    return [r[0] for r in runs], [r[1] for r in runs]


#: runs of each peer per row (the median is reported, like ours; review 2026-12-24: single peer runs in a later
#: time window than ours swung the range-2 ratio between 3.8x and 20x on the loaded machine)
_PEER_RUNS = 3


def _median_clock(clocks, reference):
    """The run whose time to the reference is the median (``never`` counts as the longest)."""
    order = sorted(clocks, key=lambda c: (c.time_to(reference) is None, c.time_to(reference) or 0.0))
    return order[len(order) // 2]


def _peer_runs(m, z0, x0, cons_f, cons_j, max_vg, progress):
    """One run of SLSQP (epigraph) and one of L-BFGS-B (max σ) from the same start, each with its own clock."""
    slsqp = Clock()

    def slsqp_cb(z):
        value, slack = progress(jnp.asarray(z))
        slsqp.record(float(value) if float(slack) > -1e-3 else np.inf)

    so.minimize(lambda z: z[-1], z0, jac=lambda z: np.eye(1, m + 2, m + 1)[0], method="SLSQP", callback=slsqp_cb,
                constraints=[{"type": "ineq", "fun": lambda z: np.asarray(cons_f(z)),
                              "jac": lambda z: np.asarray(cons_j(z))}],
                bounds=[(0, None)] * m + [(1e-3, None), (None, None)], options={"maxiter": 1000, "ftol": 1e-15})
    lbfgsb = Clock()

    def fun(x):
        value, grad = max_vg(jnp.asarray(x))
        value = float(value)
        lbfgsb.record(value)
        return (value, np.asarray(grad)) if np.isfinite(value) else (1e10, np.zeros_like(x))

    so.minimize(fun, x0, jac=True, method="L-BFGS-B", bounds=[(0, None)] * m + [(1e-3, None)],
                options={"maxiter": 5000, "maxfun": 20000, "ftol": 1e-16, "gtol": 1e-14})
    return slsqp, lbfgsb


#: warm runs of rd.optimize per row; the median is reported (single runs varied 4x on the loaded machine)
_WARM_RUNS = 5


def ours(mask, w0, beta0, tol=1e-8, guard=True):
    """Median warm wall time (of ``_WARM_RUNS``) and result of rd.optimize; ``guard=False``: no uniform-gain guard, so the interior-point
    solver runs from the given start even where the uniform design would be certified without a solve."""
    allowed = None if mask.all(where=~np.eye(mask.shape[0], dtype=bool)) else mask
    options = rd.DesignOptions(tol=tol, uniform_guard=guard)
    rd.optimize(w0, PLATOON, beta0=beta0, allowed=allowed, options=options)   # compile
    times = []
    for _ in range(_WARM_RUNS):
        start = time.perf_counter()
        res = rd.optimize(w0, PLATOON, beta0=beta0, allowed=allowed, options=options)
        times.append(time.perf_counter() - start)
    return float(np.median(times)), res


def fmt_time(t):
    return "never" if t is None else f"{t * 1e3:9.1f} ms"


def table_n20():
    rows = []
    for label, r in (("all pairs", None), ("range 2", 2)):
        mask, w0, beta0 = problem(20, r)
        t_ours, res = ours(mask, w0, beta0)
        t_solver, res_solver = ours(mask, w0, beta0, guard=False)
        slsqp_runs, lbfgsb_runs = peers(mask, w0, beta0)
        reference = float(rd.sigma_star(G, TAU)) if r is None else \
            min(res.sigma.max(), *(c.best() for c in slsqp_runs + lbfgsb_runs))
        slsqp, lbfgsb = _median_clock(slsqp_runs, reference), _median_clock(lbfgsb_runs, reference)
        ours_gap = res.sigma.max() / reference - 1
        t_ours_to = t_ours if ours_gap <= TARGET else None
        rows.append((label, reference, res, t_ours_to, slsqp, lbfgsb))
        print(f"\nn = 20, {label}: reference max σ = {reference:.12f}"
              f"{' (σ*, Lemma 2)' if r is None else ' (best of all methods)'}")
        print(f"  {'method':<52}{'time to 1e-6':>14}{'best max σ / ref - 1':>24}{'evals':>8}{'ratio':>9}")
        print(f"  {'riskdesign.optimize (warm, median of 5)':<52}{fmt_time(t_ours_to):>14}{ours_gap:>24.2e}"
              f"{res.n_evaluations:>8}{'1.0':>9}")
        solver_gap = res_solver.sigma.max() / reference - 1
        t_solver_to = t_solver if solver_gap <= TARGET else None
        print(f"  {'  the same, solver only (uniform_guard=False)':<52}{fmt_time(t_solver_to):>14}"
              f"{solver_gap:>24.2e}{res_solver.n_evaluations:>8}"
              f"{'never' if t_solver_to is None else f'{t_solver / t_ours:.1f}':>9}")
        for name, clock in ((f"scipy SLSQP + jax.jacrev (epigraph, median of {_PEER_RUNS})", slsqp),
                            (f"scipy L-BFGS-B + jax.value_and_grad (median of {_PEER_RUNS})", lbfgsb)):
            t = clock.time_to(reference)
            ratio = "inf" if t is None else f"{t / t_ours:.1f}"
            print(f"  {name:<52}{fmt_time(t):>14}{clock.best() / reference - 1:>24.2e}{len(clock.trace):>8}"
                  f"{ratio:>9}")
        print(f"  ours: {_how(res)}, KKT residual {res.kkt_residual:.1e}, "
              f"converged = {res.converged}, total wall {t_ours * 1e3:.1f} ms")
        t_slsqp = slsqp.time_to(reference)
        print(f"  solver only: {_how(res_solver)}, KKT residual {res_solver.kkt_residual:.1e}, converged = "
              f"{res_solver.converged}; SLSQP / solver only = "
              f"{'n/a' if t_slsqp is None or t_solver_to is None else f'{t_slsqp / t_solver:.1f}'}")
    return rows


def _how(res) -> str:
    """How the design was found: interior-point iterations, or the certified uniform design (no solve)."""
    if res.start == "uniform" and res.converged and len(res.history) == 0:
        return f"the uniform design, certified as a KKT point (no solve; {res.n_iter} uniform-search iterations)"
    return f"{res.n_iter} interior-point iterations from the {res.start} start"


def large(n, r):
    mask, w0, beta0 = problem(n, r)
    allowed = None if r is None else mask
    start = time.perf_counter()
    res = rd.optimize(w0, PLATOON, beta0=beta0, allowed=allowed)
    cold = time.perf_counter() - start
    start = time.perf_counter()
    rd.optimize(w0, PLATOON, beta0=beta0, allowed=allowed)
    warm = time.perf_counter() - start
    ref = float(rd.sigma_star(G, TAU)) if r is None else res.uniform_objective
    print(f"\nn = {n}, {'all pairs' if r is None else f'range {r}'} ({int(mask.sum() // 2)} links): "
          f"cold {cold:.1f} s (including compilation), warm {warm:.1f} s; {_how(res)}, KKT residual "
          f"{res.kkt_residual:.1e}, converged = {res.converged}; max σ = {res.sigma.max():.10f}"
          + (f" (σ* = {ref:.10f}, gap {res.sigma.max() / ref - 1:.1e})" if r is None else
             f" (best uniform {ref:.10f}, {100 * (1 - res.sigma.max() / ref):.2f}% lower)"))


_COLD = """
import sys, time
start = time.perf_counter()
import numpy as np, riskdesign as rd
imported = time.perf_counter()
n = 10
mask = (np.ones((n, n)) - np.eye(n)) if sys.argv[1] == "all" else np.asarray(rd.topologies.communication_range(n, 2), float)
res = rd.optimize(0.5 * mask, rd.Platoon(g=1.5, tau=0.1, d=0.5), beta0=2.0, allowed=mask)
done = time.perf_counter()
print(imported - start, done - imported, res.converged)
"""


def cold_start():
    """Fresh processes without a compilation cache: import riskdesign, then one optimize at n = 10.

    Two masks: all pairs (the uniform design is certified: σ and the
    certificate's program are compiled, not the solver) and range 2 (the
    solver is compiled and runs).
    """
    env = {**os.environ, "JAX_ENABLE_COMPILATION_CACHE": "false", "RISKDESIGN_JAX_CACHE": "0"}
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    for mask, name in (("all", "all pairs"), ("range", "range 2")):
        out = subprocess.run([sys.executable, "-c", _COLD, mask], capture_output=True, text=True, env=env, check=True)
        imported, solved, converged = out.stdout.split()
        print(f"cold optimize at n = 10, {name}, in a fresh process (no compilation cache): optimize "
              f"{float(solved):.2f} s (compilation and solve; goal 3 s) + import {float(imported):.2f} s = "
              f"{float(imported) + float(solved):.2f} s, converged = {converged}")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="only the n = 20 table")
    parser.add_argument("--cold", action="store_true", help="only the cold start (run it twice or more: it varies)")
    args = parser.parse_args(argv)
    print(f"riskdesign {rd.__version__}, jax {jax.__version__}, load average {os.getloadavg()[0]:.2f}")
    if args.cold:
        cold_start()
        return
    table_n20()
    if not args.quick:
        cold_start()
        large(100, None)
        large(300, 3)


if __name__ == "__main__":
    main()
