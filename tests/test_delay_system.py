"""Tests of riskdesign.kernel.delay_system: the delay H2 / stationary covariance engine.

Independent references, never the code checked against itself:

* Theorem 2 (``rd.gap_covariance``: eigen-decomposition of a symmetric L and the
  scalar Lyapunov kernel f) for platoons whose gap system is built here from
  L by the pseudo-inverse route (not by riskdesign.model.directed);
* python-control's ``control.lyap`` at tau = 0 (a hard dependency of this file:
  if it is missing the import fails loudly, nothing is skipped);
* the two engine methods against each other (frequency quadrature versus the
  delay Lyapunov boundary-value problem) on random systems, one with a
  defective (Jordan block) A1;
* the scalar mode (rd.mode_variance, rd.rightmost_roots);
* central finite differences for gradients in every matrix entry and tau;
* the rightmost characteristic roots (spectral discretisation) for the +inf
  decision of the quadrature (argument principle).

Speed: the engine is jit-compiled per shape and option set (~4 s each on this
machine, ~10 s for a gradient; conftest clears the cache after each file), so
the default tests share two system shapes (the paper mode N = 2, the random
N = 4 system) and one compiled gradient; the checks needing other shapes or
options (Theorem 2 on n = 5 gap systems -- also checked through the platoon
builders in ``test_directed.py`` -- the companion form -- also in its doctest
-- jit/vmap, max_panels, the Lyapunov gradient) are ``@pytest.mark.slow``.
"""

from __future__ import annotations

import control  # noqa: F401  (required: the tau = 0 cross-check must not be skipped)
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import riskdesign as rd
from riskdesign.errors import InvalidArgumentError, InvalidTypeError
from riskdesign.kernel.delay_system import (
    companion_delay_covariance, companion_to_statespace, delay_is_stable, delay_rightmost_roots,
)

# --- systems built here -----------------------------------------------------------


def gap_system(weights, g, beta):
    """(A0, A1, B, C) of the gap system from L by y = D x and L_g = D L D^+ (pseudo-inverse)."""
    w = np.asarray(weights, dtype=float)
    n = w.shape[0]
    lap = np.diag(w.sum(axis=1)) - w
    diff = np.diff(np.eye(n), axis=0)
    lap_gap = diff @ lap @ np.linalg.pinv(diff)
    m = n - 1
    a0 = np.block([[np.zeros((m, m)), np.eye(m)], [np.zeros((m, m)), np.zeros((m, m))]])
    a1 = np.block([[np.zeros((m, m)), np.zeros((m, m))], [-beta * lap_gap, -lap_gap]])
    b = np.vstack([np.zeros((m, n)), g * diff])
    c = np.hstack([np.eye(m), np.zeros((m, m))])
    return a0, a1, b, c


def mode_system(lam, beta):
    """One Laplacian mode z'' = -lam (beta z + z')(t - tau) + w (paper eq: sys3)."""
    a0 = np.array([[0.0, 1.0], [0.0, 0.0]])
    a1 = -lam * np.array([[0.0, 0.0], [beta, 1.0]])
    return a0, a1, np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]])


def random_system(seed, *, defective=False):
    """A random 4-state system (m = 2 inputs, p = 2 outputs), stable at tau = 0.5."""
    rng = np.random.default_rng(seed)
    a0 = -1.5 * np.eye(4) + 0.4 * rng.standard_normal((4, 4))
    if defective:  # A1 = V J V^{-1}, J a 3x3 Jordan block (eigenvalue -0.4) and -0.2
        jordan = np.diag([-0.4, -0.4, -0.4, -0.2]) + np.diag([1.0, 1.0, 0.0], 1)
        v = np.eye(4) + 0.3 * rng.standard_normal((4, 4))
        a1 = v @ jordan @ np.linalg.inv(v)
    else:
        a1 = 0.5 * rng.standard_normal((4, 4))
    return a0, a1, rng.standard_normal((4, 2)), rng.standard_normal((2, 4))


TAU = 0.5
SYMMETRIC_GRAPHS = {                                     # n = 5: one compiled shape (N = 8)
    "complete": rd.topologies.complete(5, 0.4),          # eigenvalue 2.0 four times
    "path": rd.topologies.path(5, 1.0),
    "p_cycle": rd.topologies.p_cycle(5, 1, 0.7),         # double eigenvalues
    "random": 0.4 * rd.topologies.random_connected(5, seed=3),
}


def rel(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


# --- accuracy: Theorem 2, python-control, the other method --------------------------


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(SYMMETRIC_GRAPHS))
@pytest.mark.parametrize("tau", [0.0, 0.1, 0.3])
def test_symmetric_platoon_equals_theorem_2(name, tau):
    w = SYMMETRIC_GRAPHS[name]
    reference = rd.gap_covariance(w, g=1.3, tau=tau, beta=0.6)
    cov = rd.delay_covariance(*gap_system(w, 1.3, 0.6), tau)
    assert rel(cov, reference) < 1e-10
    sigma = np.sqrt(np.diag(np.asarray(cov)))
    assert np.max(np.abs(sigma / np.asarray(rd.sigma(w, g=1.3, tau=tau, beta=0.6)) - 1)) < 1e-10


@pytest.mark.slow
@pytest.mark.parametrize("name", ["complete", "random"])
def test_lyapunov_method_equals_theorem_2(name):
    w = SYMMETRIC_GRAPHS[name]
    cov = rd.delay_covariance(*gap_system(w, 1.3, 0.6), 0.3, method="lyapunov")
    assert rel(cov, rd.gap_covariance(w, g=1.3, tau=0.3, beta=0.6)) < 1e-10


@pytest.mark.parametrize("lam, beta, tau", [(1.0, 0.5, 1.0), (0.2, 0.9, 1.0), (1.4, 0.2, 1.0),
                                            (3.0, 0.1, 0.1), (1.0, 0.5, 0.0)])
def test_single_mode_equals_mode_variance(lam, beta, tau):
    v = rd.delay_covariance(*mode_system(lam, beta), tau)
    assert abs(float(v[0, 0]) / float(rd.mode_variance(lam, beta, tau)) - 1) < 1e-10


def test_tau_zero_equals_control_lyap():
    for seed in range(3):
        a0, a1, b, c = random_system(seed)
        state = control.lyap(a0 + a1, b @ b.T)
        expected = c @ state @ c.T
        for method in ("quadrature", "lyapunov"):
            assert rel(rd.delay_covariance(a0, a1, b, c, 0.0, method=method), expected) < 1e-10


def test_tau_to_zero_is_continuous():
    a0, a1, b, c = random_system(0)
    at_zero = np.asarray(rd.delay_covariance(a0, a1, b, c, 0.0))
    gaps = [rel(rd.delay_covariance(a0, a1, b, c, t), at_zero) for t in (1e-2, 1e-4, 1e-6)]
    assert gaps[1] < 2e-2 * gaps[0] and gaps[2] < 2e-2 * gaps[1]   # O(tau)


@pytest.mark.parametrize("seed, defective", [(0, False), (1, False), (2, True), (5, True)])
def test_quadrature_equals_lyapunov_on_random_systems(seed, defective):
    a0, a1, b, c = random_system(seed, defective=defective)
    assert delay_is_stable(a0, a1, TAU)
    quad = rd.delay_covariance(a0, a1, b, c, TAU)
    exact = rd.delay_covariance(a0, a1, b, c, TAU, method="lyapunov")
    assert rel(quad, exact) < 1e-10
    assert np.all(np.linalg.eigvalsh(np.asarray(quad)) > -1e-12)   # a covariance


def test_defective_a1_is_defective():
    _, a1, _, _ = random_system(2, defective=True)
    eigenvalues, vectors = np.linalg.eig(a1)
    assert np.linalg.matrix_rank(vectors, tol=1e-6) < 4     # not diagonalisable


def test_h2_is_the_trace():
    a0, a1, b, c = random_system(1)
    assert abs(float(rd.delay_h2(a0, a1, b, c, TAU)) - float(np.trace(rd.delay_covariance(a0, a1, b, c, TAU)))) < 1e-12
    exact = rd.delay_h2(a0, a1, b, c, TAU, method="lyapunov")
    assert rel(rd.delay_h2(a0, a1, b, c, TAU), exact) < 1e-10


@pytest.mark.slow
def test_h2_of_the_state_is_the_state_covariance_trace():
    a0, a1, _, _ = random_system(1)
    h2 = rd.delay_h2(a0, a1, np.eye(4), np.eye(4), TAU, method="lyapunov")
    assert rel(rd.delay_h2(a0, a1, np.eye(4), np.eye(4), TAU), h2) < 1e-10


@pytest.mark.slow
def test_companion_form_of_a_mode_equals_state_space():   # the default run checks it in the doctest
    lam, beta, tau = 1.4, 0.2, 1.0                  # y'' = -lam (beta y + y')(t - tau) + w
    a0, a1, b, c = mode_system(lam, beta)
    full_a0, full_a1 = companion_to_statespace(a0[1:], a1[1:])
    assert np.array_equal(np.asarray(full_a0), a0) and np.array_equal(np.asarray(full_a1), a1)
    companion = companion_delay_covariance(a0[1:], a1[1:], b, c, tau)
    assert rel(companion, rd.delay_covariance(a0, a1, b, c, tau)) < 1e-11
    assert abs(float(companion[0, 0]) / float(rd.mode_variance(lam, beta, tau)) - 1) < 1e-10


@pytest.mark.parametrize("f", [[[-0.5, -2.0, -2.0]], [[-1.0, -3.0, -3.0]]])
@pytest.mark.parametrize("b", [[[1.0], [0.0], [0.0]], [[1.0], [0.0], [1.0]], [[0.3, 1.0], [1.0, 0.0], [-0.5, 2.0]]])
def test_companion_form_with_noise_below_the_output_block(f, b):
    """q = 3, noise on block 0 and output on block 2 (G strictly proper only after cancellation): against
    scipy's Lyapunov solution at tau = 0.  Was NaN / "not_converged": the response built up from x_0 subtracted
    two terms of size |omega| in the tail."""
    import scipy.linalg

    f, b = np.asarray(f), np.asarray(b)
    h, c = np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0], [1.0, -1.0, 0.5]])
    a0, _ = companion_to_statespace(f, h)
    ref = c @ scipy.linalg.solve_continuous_lyapunov(np.asarray(a0), -b @ b.T) @ c.T
    info = companion_delay_covariance(f, h, b, c, 0.0, full_output=True)
    assert float(info.status) == 0.0
    assert rel(info.covariance, ref) < 1e-12


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_companion_form_with_delayed_feedback_and_noise_on_every_block(seed):
    """q = 3 with a delayed term in every block and noise and output on every block, at tau = 0.2: equal to the
    same system in state-space form (q = 1, the route without the downward recursion) and, at tau = 0, to
    scipy's Lyapunov solution of A0 + A1."""
    import scipy.linalg

    rng = np.random.default_rng(seed)
    f, h = np.array([[-0.5, -2.0, -2.0]]), np.array([[-0.05, -0.1, -0.08]])
    b, c = rng.normal(size=(3, 2)), rng.normal(size=(2, 3))
    a0, a1 = companion_to_statespace(f, h)
    for tau in (0.0, 0.2):
        got = companion_delay_covariance(f, h, b, c, tau)
        assert rel(got, rd.delay_covariance(a0, a1, b, c, tau)) < 1e-12
    ref = c @ scipy.linalg.solve_continuous_lyapunov(np.asarray(a0) + np.asarray(a1), -b @ b.T) @ c.T
    assert rel(companion_delay_covariance(f, h, b, c, 0.0), ref) < 1e-12


@pytest.mark.slow
def test_companion_form_equals_state_space():
    w = SYMMETRIC_GRAPHS["random"]
    a0, a1, b, c = gap_system(w, 1.0, 0.6)
    m = a0.shape[0] // 2
    f, h = a0[m:], a1[m:]
    full_a0, full_a1 = companion_to_statespace(f, h)
    assert np.array_equal(np.asarray(full_a0), a0) and np.array_equal(np.asarray(full_a1), a1)
    assert rel(companion_delay_covariance(f, h, b, c, 0.3), rd.delay_covariance(a0, a1, b, c, 0.3)) < 1e-11


# --- gradients ------------------------------------------------------------------------


WEIGHTS = np.array([[1.0, 0.3], [0.3, 2.0]])


def _objective(method):
    def objective(a0, a1, b, c, tau):
        return jnp.sum(WEIGHTS * rd.delay_covariance(a0, a1, b, c, tau, method=method))
    return objective


# one compiled gradient of the default method, shared by the tests below
GRAD_QUADRATURE = jax.jit(jax.grad(_objective("quadrature"), argnums=(0, 1, 2, 3, 4)))


def _lyapunov_value(*args):
    """The exact (Lyapunov) objective, eagerly: reuses the compiled Lyapunov solver of the N = 4 tests."""
    return float(jnp.sum(WEIGHTS * rd.delay_covariance(*args, method="lyapunov")))


@pytest.fixture(scope="module")
def gradient_case():
    a0, a1, b, c = random_system(3)
    args = tuple(jnp.asarray(x) for x in (a0, a1, b, c)) + (jnp.asarray(TAU),)
    return args, GRAD_QUADRATURE(*args)


def _central_difference(fun, args, which, index, step):
    plus, minus = list(args), list(args)
    plus[which] = plus[which].at[index].add(step)
    minus[which] = minus[which].at[index].add(-step)
    return (fun(*plus) - fun(*minus)) / (2 * step)


def _entries(args, every):
    """(argument, index) pairs: all entries, or every A1 entry, tau and two of each other matrix."""
    for which, x in enumerate(args):
        indices = list(np.ndindex(*x.shape)) if x.shape else [()]
        yield from ((which, i) for i in (indices if every or which in (1, 4) else indices[::7][:2]))


@pytest.mark.parametrize("every", [False, pytest.param(True, marks=pytest.mark.slow)], ids=["some", "all"])
def test_gradient_entries_and_tau_match_finite_differences(gradient_case, every):
    # differences of the smooth exact value (the other method), not of the code under test
    args, grads = gradient_case
    for which, index in _entries(args, every):
        fd = _central_difference(_lyapunov_value, args, which, index, 1e-5)
        got = float(grads[which][index])
        assert abs(got - fd) <= 1e-7 * (1 + abs(fd)), (which, index, got, fd)


@pytest.mark.slow
def test_lyapunov_gradient_matches_finite_differences_and_quadrature(gradient_case):
    # the quadrature's derivative is that of its sum on nodes chosen for the value: the tau
    # derivative (integrand times i omega) is the least resolved, measured 2e-9 relative
    args, quad = gradient_case
    lyap = jax.jit(jax.grad(_objective("lyapunov"), argnums=(0, 1, 2, 3, 4)))(*args)
    for which, index in _entries(args, True):
        fd = _central_difference(_lyapunov_value, args, which, index, 1e-5)
        assert abs(float(lyap[which][index]) - fd) <= 1e-7 * (1 + abs(fd)), (which, index)
    for q, ly in zip(quad, lyap):
        assert np.max(np.abs(np.asarray(q) - np.asarray(ly))) <= 1e-8 * (1 + np.max(np.abs(np.asarray(ly))))


@pytest.mark.slow
def test_jit_and_vmap_equal_eager_and_nan_gives_nan():
    a0, a1, b, c = mode_system(1.0, 0.5)
    eager = [float(rd.delay_covariance(a0, a1, b, c, t)[0, 0]) for t in (0.5, 1.0)]
    a0s = jnp.stack([jnp.asarray(a0)] * 2 + [jnp.asarray(a0).at[0, 0].set(jnp.nan)])
    batched = jax.jit(jax.vmap(lambda a, t: rd.delay_covariance(a, a1, b, c, t)))(a0s, jnp.array([0.5, 1.0, 1.0]))
    assert np.allclose(np.asarray(batched)[:2, 0, 0], eager, rtol=1e-13, atol=0)
    assert np.isnan(float(batched[2, 0, 0]))       # NaN input under jit: NaN, no error


# --- stability: +inf outside, checked against the roots -------------------------------


def test_rightmost_roots_of_a_mode_match_the_scalar_roots():
    for lam, beta, tau in [(1.0, 0.5, 1.0), (0.3, 0.2, 2.0), (2.0, 0.1, 0.5)]:
        mine = delay_rightmost_roots(*mode_system(lam, beta)[:2], tau, k=4)
        scalar = rd.rightmost_roots(lam, beta, tau, k=4)
        assert np.max(np.abs(mine[:4] - scalar[:4])) < 1e-10


def test_forty_rightmost_roots_of_the_scalar_delay_equation_are_lambert_w_branches():
    """x' = -x(t - 1): s e^s = -1, roots W_k(-1) (scipy.special.lambertw, k = -20..19).  k = 40 raised a raw
    ValueError: e^{-z} overflowed for far-left collocation candidates inside the Newton refinement."""
    from scipy.special import lambertw

    roots = delay_rightmost_roots(np.array([[0.0]]), np.array([[-1.0]]), 1.0, k=40)
    ref = np.array([lambertw(-1.0, k) for k in range(-20, 20)])
    assert len(roots) == 40
    assert np.max(np.abs(np.sort_complex(np.asarray(roots)) - np.sort_complex(ref))) < 1e-12


def test_no_delayed_term_is_the_ordinary_system():
    """A1 = 0, x' = -20 x + w at tau = 1: the root -20, stable, variance 1/40 by both methods (closed form).
    Raised "0 resolvable roots" (roots, stability) and a JaxRuntimeError (lyapunov) for |A0 tau| >~ 20."""
    a0, a1, b, c = np.array([[-20.0]]), np.zeros((1, 1)), np.ones((1, 1)), np.ones((1, 1))
    assert np.allclose(delay_rightmost_roots(a0, a1, 1.0), [-20.0]) and delay_is_stable(a0, a1, 1.0)
    for method in ("quadrature", "lyapunov"):
        assert abs(float(rd.delay_covariance(a0, a1, b, c, 1.0, method=method)[0, 0]) - 1 / 40) < 1e-12


def test_lyapunov_near_the_boundary_of_a_defective_platoon_is_nan_never_a_wrong_number():
    """Predecessor following (one defective mode) 1e-4 below the boundary: the documented NaN of the Lyapunov
    method, while the quadrature is finite and, at 1e-3, both agree (5e-11) -- never a finite wrong value."""
    beta, tau = 0.5, 0.2
    limit = float(rd.max_stable_s1(beta * tau)) / tau
    for gap, both_finite in ((1e-3, True), (1e-4, False)):
        w = rd.topologies.pf(3, (1 - gap) * limit)
        quad = np.asarray(rd.directed_sigma(w, g=1.0, tau=tau, beta=beta))
        lyap = np.asarray(rd.directed_sigma(w, g=1.0, tau=tau, beta=beta, method="lyapunov"))
        assert np.all(np.isfinite(quad))
        if both_finite:
            assert rel(lyap, quad) < 1e-9
        else:
            assert np.all(np.isnan(lyap) | (np.abs(lyap / quad - 1) < 1e-9))


def test_rightmost_roots_are_roots():
    a0, a1, _, _ = random_system(4)
    for s in delay_rightmost_roots(a0, a1, TAU, k=5):
        singular = np.linalg.svd(s * np.eye(4) - a0 - a1 * np.exp(-s * TAU), compute_uv=False)
        assert singular[-1] < 1e-9 * singular[0]


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), scale=st.floats(0.3, 4.0))
def test_inf_exactly_when_a_root_is_in_the_right_half_plane(seed, scale):
    a0, a1, b, c = random_system(seed)
    a1 = scale * a1
    abscissa = float(np.max(delay_rightmost_roots(a0, a1, TAU, k=2).real))
    if abs(abscissa) < 1e-3:
        return  # too close to the boundary to call
    info = rd.delay_covariance(a0, a1, b, c, TAU, full_output=True)
    assert bool(np.all(np.isinf(np.asarray(info.covariance)))) == (abscissa > 0)
    exact = rd.delay_covariance(a0, a1, b, c, TAU, method="lyapunov")
    if abscissa < 0:
        assert rel(info.covariance, exact) < 1e-9
    else:
        assert info.status_name() == "unstable" and bool(np.all(np.isinf(np.asarray(exact))))


def test_mode_across_the_boundary_of_s():
    beta, tau = 0.5, 1.0
    limit = float(rd.max_stable_s1(beta * tau)) / tau
    for factor, finite in [(0.99, True), (1.01, False)]:
        v = rd.delay_covariance(*mode_system(factor * limit, beta), tau)
        assert bool(np.isfinite(v[0, 0])) == finite


@pytest.mark.slow
def test_mode_across_the_boundary_of_s_lyapunov():
    beta, tau = 0.5, 1.0
    limit = float(rd.max_stable_s1(beta * tau)) / tau
    for factor, finite in [(0.99, True), (1.01, False)]:
        v2 = rd.delay_covariance(*mode_system(factor * limit, beta), tau, method="lyapunov")
        assert bool(np.isfinite(v2[0, 0])) == finite


def test_gradient_is_zero_outside_stability():
    a0, a1, b, c = random_system(3)
    a1 = 4.0 * a1
    assert not delay_is_stable(a0, a1, TAU)
    args = tuple(jnp.asarray(x) for x in (a0, a1, b, c)) + (jnp.asarray(TAU),)
    assert np.isinf(_objective("quadrature")(*args))
    for grad in GRAD_QUADRATURE(*args):
        assert np.all(np.asarray(grad) == 0)


def test_marginal_consensus_mode_is_inf():
    # vehicle coordinates keep the translation mode (a double root at 0): not exponentially stable
    # (two vehicles: the shape of random_system)
    lap = np.array([[1.0, -1.0], [-1.0, 1.0]])
    zero = np.zeros((2, 2))
    a0 = np.block([[zero, np.eye(2)], [zero, zero]])
    a1 = np.block([[zero, zero], [-0.5 * lap, -lap]])
    b = np.vstack([zero, np.eye(2)])
    c = np.hstack([np.eye(2), zero])                    # the positions
    info = rd.delay_covariance(a0, a1, b, c, 0.1, full_output=True)
    assert np.all(np.isinf(np.asarray(info.covariance))) and info.status_name() == "unstable"


@pytest.mark.slow
def test_unconverged_quadrature_is_nan_with_a_warning():
    beta, tau = 0.5, 1.0
    lam = (1 - 1e-9) * float(rd.max_stable_s1(beta * tau))    # a root ~1e-9 from the axis
    with pytest.warns(RuntimeWarning, match="did not reach tol"):
        info = rd.delay_covariance(*mode_system(lam, beta), tau, max_panels=16, full_output=True)
    assert np.isnan(float(info.covariance[0, 0])) and info.status_name() == "not_converged"


def test_full_output_fields():
    info = rd.delay_covariance(*mode_system(1.0, 0.5), 1.0, full_output=True)
    assert info.status_name() == "stable" and float(info.unstable_roots) == 0
    assert 0 < float(info.error_estimate) <= 1e-10 and float(info.nodes) > 0


# --- errors --------------------------------------------------------------------------------


@pytest.mark.parametrize("args, kwargs, error, message", [
    ((np.eye(2), np.eye(3), np.eye(2), np.eye(2), 0.1), {}, InvalidArgumentError, r"A1: expected shape \(2, 2\)"),
    ((np.ones((2, 3)), np.eye(2), np.eye(2), np.eye(2), 0.1), {}, InvalidArgumentError, "A0: expected a square"),
    ((np.eye(2), np.eye(2), np.ones((3, 1)), np.eye(2), 0.1), {}, InvalidArgumentError, r"B: expected shape \(2, 1\)"),
    ((np.eye(2), np.eye(2), np.eye(2), np.ones((1, 3)), 0.1), {}, InvalidArgumentError, r"C: expected shape \(1, 2\)"),
    ((np.eye(2), np.eye(2), np.eye(2), np.ones(2), 0.1), {}, InvalidArgumentError, "C: expected a 2-D matrix"),
    ((np.array([[np.nan, 0], [0, 1.0]]), np.eye(2), np.eye(2), np.eye(2), 0.1), {}, InvalidArgumentError,
     r"A0: expected finite entries, got A0\[0, 0\] = nan"),
    ((-np.eye(2), np.eye(2), np.eye(2), np.eye(2), -0.1), {}, InvalidArgumentError, "tau: expected a value >= 0"),
    ((-np.eye(2), np.eye(2), np.eye(2), np.eye(2), [0.1, 0.2]), {}, InvalidArgumentError, "tau: expected a scalar"),
    ((-np.eye(2), np.eye(2), np.eye(2), np.eye(2), 0.1), {"method": "euler"}, InvalidArgumentError, "method: expected one of"),
    ((-np.eye(2), np.eye(2), np.eye(2), np.eye(2), 0.1), {"tol": 0.5}, InvalidArgumentError, r"tol: expected a value in \(0, 0.01\)"),
    ((-np.eye(2), np.eye(2), np.eye(2), np.eye(2), 0.1), {"max_panels": 4}, InvalidArgumentError, "max_panels: expected an integer >= 16"),
    (("a", np.eye(2), np.eye(2), np.eye(2), 0.1), {}, InvalidTypeError, "A0: expected a real number or array"),
])
def test_delay_covariance_errors(args, kwargs, error, message):
    with pytest.raises(error, match=message):
        rd.delay_covariance(*args, **kwargs)


def test_companion_errors():
    with pytest.raises(InvalidArgumentError, match=r"F: expected shape \(nb, q\*nb\)"):
        companion_delay_covariance(np.ones((2, 3)), np.ones((2, 3)), np.ones((3, 1)), np.ones((1, 3)), 0.1)
    with pytest.raises(InvalidArgumentError, match=r"H: expected shape \(1, 2\)"):
        companion_delay_covariance(np.ones((1, 2)), np.ones((1, 3)), np.ones((2, 1)), np.ones((1, 2)), 0.1)


def test_roots_errors():
    a0, a1, _, _ = mode_system(1.0, 0.5)
    with pytest.raises(InvalidTypeError, match="k: expected an integer >= 1"):
        delay_rightmost_roots(a0, a1, 1.0, k=1.5)
    with pytest.raises(InvalidArgumentError, match="k: expected an integer >= 1"):
        delay_rightmost_roots(a0, a1, 1.0, k=0)
    with pytest.raises(InvalidArgumentError, match="expected concrete arrays"):
        jax.jit(lambda a: delay_rightmost_roots(a, a1, 1.0))(jnp.asarray(a0))
    with pytest.raises(InvalidArgumentError, match="tau: expected a value >= 0"):
        delay_is_stable(a0, a1, -1.0)
