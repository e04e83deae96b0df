"""The interior-point solver (riskdesign.design.solver) on problems with known or independent solutions.

References: closed-form KKT points, and scipy's SLSQP (an active-set SQP,
independent of this code) on the same problems.  The three Hessian models
(exact, dense BFGS, limited-memory BFGS) must reach the same point.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize as so

from riskdesign.design.solver import NLP, STATUS, SolverOptions, phase_one, solve

INF = jnp.inf


def _quadratic_nlp():
    """min ½|z - a|² s.t. z0 + z1 <= 1, z1 >= 0.5 (as -z1 + 0.5 <= 0): KKT point (0.5, 0.5)."""
    a = jnp.array([2.0, 1.0])

    def values(z, p):
        return 0.5 * jnp.sum((z - a) ** 2), jnp.array([z[0] + z[1] - 1.0, 0.5 - z[1]]), jnp.array(True), None

    def derivatives(z, p, cache):
        return z - a, jnp.array([[1.0, 1.0], [0.0, -1.0]]), None

    def hessian(z, p, cache, aux, y):
        return jnp.eye(2)

    return NLP(values, derivatives, None, hessian)


QUADRATIC = _quadratic_nlp()


@pytest.mark.parametrize("hessian", ["exact", "dense", "lbfgs"])
def test_quadratic_program_reaches_its_kkt_point(hessian):
    res = solve(QUADRATIC, jnp.array([0.0, 0.6]), jnp.full(2, -INF), jnp.full(2, INF), None,
                SolverOptions(hessian=hessian, tol=1e-10))
    assert STATUS[int(res.status)] == "converged" and float(res.kkt) <= 1e-10
    assert np.allclose(np.asarray(res.z), [0.5, 0.5], atol=1e-9)
    # multipliers: z - a + y0 (1, 1) + y1 (0, -1) = 0 -> y0 = 1.5, y1 = 1.0
    assert np.allclose(np.asarray(res.y), [1.5, 1.0], atol=1e-8)


# a smooth minimax problem with bounds: min t s.t. a_i·x + b_i + q_i |x|²/2 <= t, x >= 0
_RNG = np.random.default_rng(0)
_A = jnp.asarray(_RNG.normal(size=(6, 5)))
_B = jnp.asarray(_RNG.normal(size=6))
_Q = jnp.asarray(_RNG.uniform(0.5, 2.0, 6))


def _minimax_values(z, p):
    x, t = z[:-1], z[-1]
    return t, _A @ x + _B + 0.5 * _Q * (x @ x) - t, jnp.array(True), None


def _minimax_derivatives(z, p, cache):
    x = z[:-1]
    jac = jnp.concatenate([_A + _Q[:, None] * x[None, :], -jnp.ones((6, 1))], axis=1)
    return jnp.zeros(6).at[-1].set(1.0), jac, None


def _minimax_hessian(z, p, cache, aux, y):
    return jnp.zeros((6, 6)).at[:5, :5].set(jnp.eye(5) * (y @ _Q))


MINIMAX = NLP(_minimax_values, _minimax_derivatives, None, _minimax_hessian)


@pytest.fixture(scope="module")
def minimax_reference():
    cons = {"type": "ineq", "fun": lambda z: -np.asarray(_minimax_values(jnp.asarray(z), None)[1])}
    z0 = np.array([1.0] * 5 + [10.0])
    ref = so.minimize(lambda z: z[-1], z0, method="SLSQP", constraints=[cons],
                      bounds=[(0, None)] * 5 + [(None, None)], options={"ftol": 1e-15, "maxiter": 500})
    assert ref.success
    return ref


@pytest.mark.parametrize("hessian", ["exact", "dense", "lbfgs"])
def test_minimax_with_bounds_agrees_with_slsqp(hessian, minimax_reference):
    lower = jnp.array([0.0] * 5 + [-INF])
    # the limited-memory model is for large problems: it reaches 1e-9 here, the others 1e-10
    tol = 1e-9 if hessian == "lbfgs" else 1e-10
    res = solve(MINIMAX, jnp.array([1.0] * 5 + [10.0]), lower, jnp.full(6, INF), None,
                SolverOptions(hessian=hessian, tol=tol))
    assert STATUS[int(res.status)] == "converged"
    assert float(res.f) == pytest.approx(minimax_reference.fun, rel=10 * tol)
    assert np.allclose(np.asarray(res.z), minimax_reference.x, atol=1e-6)
    # variables at their bound have positive bound multipliers (strict complementarity)
    at_bound = minimax_reference.x[:5] < 1e-8
    assert np.all(np.asarray(res.zl)[:5][at_bound] > 1e-6)


def test_converged_means_the_kkt_residual_is_below_tol():
    lower = jnp.array([0.0] * 5 + [-INF])
    short = solve(MINIMAX, jnp.array([1.0] * 5 + [10.0]), lower, jnp.full(6, INF), None,
                  SolverOptions(hessian="dense", tol=1e-12, max_iter=3))
    assert STATUS[int(short.status)] == "max_iter" and float(short.kkt) > 1e-12
    assert int(short.iterations) == 3
    hist = np.asarray(short.history)
    assert np.all(np.isfinite(hist[:4])) and np.all(np.isnan(hist[4:]))


def test_an_infeasible_start_is_reported_and_phase_one_finds_a_feasible_point():
    start = jnp.array([3.0, 0.0])                      # violates both constraints
    res = solve(QUADRATIC, start, jnp.full(2, -INF), jnp.full(2, INF), None, SolverOptions(hessian="exact"))
    assert STATUS[int(res.status)] == "infeasible_start"
    z, worst = phase_one(QUADRATIC, start, jnp.full(2, -INF), jnp.full(2, INF), None)
    assert worst < 0
    assert float(z[0] + z[1]) < 1.0 and float(z[1]) > 0.5


def test_trial_points_where_the_problem_is_undefined_are_rejected():
    """ok = False (like outside the stability region) is never accepted: min -z s.t. nothing, defined for z < 1."""

    def values(z, p):
        return -z[0], jnp.array([z[0] - 2.0]), z[0] < 1.0, None

    def derivatives(z, p, cache):
        return jnp.array([-1.0]), jnp.array([[1.0]]), None

    res = solve(NLP(values, derivatives), jnp.array([0.0]), jnp.array([-INF]), jnp.array([INF]), None,
                SolverOptions(hessian="dense", max_iter=60))
    assert float(res.z[0]) < 1.0        # never stepped into the undefined region
    assert float(res.z[0]) > 0.9        # and pushed towards its edge


def test_clear_caches_forgets_the_compiled_programs_and_changes_no_result():
    import riskdesign as rd
    from riskdesign.design import solver

    args = (QUADRATIC, jnp.array([0.0, 0.6]), jnp.full(2, -INF), jnp.full(2, INF), None, SolverOptions(tol=1e-10))
    first = solve(*args)
    assert solver._COMPILED
    rd.clear_caches()
    assert not solver._COMPILED and not solver._PENDING
    again = solve(*args)
    np.testing.assert_array_equal(np.asarray(again.z), np.asarray(first.z))


# ------------------------------------------------------------------------------------------- stalls
def test_tiny_steps_without_progress_are_a_stall():
    import collections

    from riskdesign.design.solver import _STALL_ITERATIONS, _stalled

    def window(e0s, steps):
        return collections.deque(zip(e0s, steps), maxlen=_STALL_ITERATIONS + 1)

    k = _STALL_ITERATIONS
    frozen = window([2.76e-8] * (k + 1), [1.0] + [5e-7] * k)   # what the frontier at n = 60 did for 480 steps
    assert _stalled(frozen)
    assert not _stalled(window([2.76e-8] * k, [1.0] + [5e-7] * (k - 1)))            # not yet K steps
    assert not _stalled(window([2.76e-8] * (k + 1), [1.0] + [5e-7] * (k - 1) + [0.5]))  # one real step
    assert not _stalled(window([1e-6] + [5e-7] * k, [1.0] + [5e-7] * k))             # short steps, E_0 halves
    assert "stalled" in STATUS.values()


# ------------------------------------------------------------------ second-order correction
def _curved_minimax():
    """min_x max_i f_i(x), f_i = exp(a_i·x / 2) + 0.1|x|² + b_i (40 curved convex rows), in epigraph form."""
    import jax

    rng = np.random.default_rng(0)
    a, b = jnp.asarray(rng.standard_normal((40, 6))), jnp.asarray(rng.standard_normal(40))

    def rows(x):
        return jnp.exp(0.5 * (a @ x)) + 0.1 * jnp.sum(x**2) + b

    def values(z, p):
        return z[-1], rows(z[:-1]) - z[-1], jnp.array(True), None

    def derivatives(z, p, cache):
        jac = jnp.concatenate([jax.jacfwd(rows)(z[:-1]), -jnp.ones((40, 1))], axis=1)
        return jnp.zeros(7).at[-1].set(1.0), jac, None

    def hessian(z, p, cache, aux, y):
        return jnp.zeros((7, 7)).at[:6, :6].set(jax.hessian(lambda x: y @ rows(x))(z[:-1]))

    z0 = jnp.concatenate([jnp.zeros(6), jnp.array([float(jnp.max(rows(jnp.zeros(6)))) + 1.0])])
    return NLP(values, derivatives, hessian=hessian), z0, rows


def test_second_order_corrections_keep_full_steps_on_curved_active_rows(monkeypatch):
    """The minimax optimum against SLSQP on the epigraph; the corrections cut the iterations (41 -> 24 measured)."""
    import riskdesign.design.solver as solver_module

    nlp, z0, rows = _curved_minimax()
    free = jnp.full(7, jnp.inf)
    opts = SolverOptions(hessian="exact", tol=1e-10)
    res = solve(nlp, z0, -free, free, None, opts)
    ref = so.minimize(lambda z: z[-1], np.asarray(z0), method="SLSQP", options={"ftol": 1e-14, "maxiter": 500},
                      constraints=[{"type": "ineq", "fun": lambda z: -np.asarray(rows(jnp.asarray(z[:-1]))) + z[-1]}])
    assert STATUS[int(res.status)] == "converged" and ref.success
    assert float(res.f) == pytest.approx(ref.fun, rel=1e-9)
    monkeypatch.setattr(solver_module, "_CORRECTIONS", 0)   # read by the host loop: no recompilation
    plain = solve(nlp, z0, -free, free, None, opts)
    assert float(plain.f) == pytest.approx(float(res.f), rel=1e-10)
    assert int(res.iterations) <= 30 < int(plain.iterations)
