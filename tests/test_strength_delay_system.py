"""Strength tests of riskdesign.kernel.delay_system and riskdesign.kernel._delay_frequency (issue 16).

Written to kill mutants of tools/cosmic-ray/kernel_delay_system.toml and kernel_delay_frequency.toml.
Every value is compared against a reference independent of riskdesign:

* the delay Lyapunov boundary-value problem solved here with scipy's ``expm`` (U' = A0 U + A1 W,
  W' = -W A0^T - U A1^T on [0, tau], W(tau) = U(0)^T and the algebraic condition
  A0 U0 + U0 A0^T + A1 W0 + W0^T A1^T + B B^T = 0), checked against the closed forms below;
* Kuechler & Mensch (1992): x' = -a x(t - tau) + w has variance (1 + sin a tau) / (2 a cos a tau);
* scipy.linalg.solve_continuous_lyapunov at tau = 0;
* the characteristic roots of a scalar (or simultaneously diagonalisable) system from the Lambert W
  function, s = a + W_k(b tau e^{-a tau}) / tau (scipy.special.lambertw);
* mpmath quadrature of the spectral density (1/2 pi) int |G(i w)|^2 dw for one scalar case;
* central finite differences of the BVP reference for derivatives.
"""

from __future__ import annotations

import warnings

import jax
import jax.numpy as jnp
import mpmath as mp
import numpy as np
import pytest
import scipy.linalg
import scipy.optimize
import scipy.special

import riskdesign as rd
from riskdesign.kernel.delay_system import companion_delay_covariance, delay_is_stable, delay_rightmost_roots

# --- independent references -----------------------------------------------------------------------


def bvp_covariance(a0, a1, b, tau):
    """State covariance U(0) from the delay Lyapunov boundary-value problem (scipy expm, float64)."""
    a0, a1, b = (np.asarray(x, dtype=float) for x in (a0, a1, b))
    n = a0.shape[0]
    eye = np.eye(n)
    big = np.block([[np.kron(eye, a0), np.kron(eye, a1)], [-np.kron(a1, eye), -np.kron(a0, eye)]])
    phi = scipy.linalg.expm(big * tau)
    n2 = n * n
    perm = np.zeros((n2, n2))          # vec(X^T) = perm vec(X), column-major vec
    for i in range(n):
        for j in range(n):
            perm[i * n + j, j * n + i] = 1.0
    rows = np.vstack([np.hstack([phi[n2:, :n2] - perm, phi[n2:, n2:]]),
                      np.hstack([np.kron(eye, a0) + np.kron(a0, eye), np.kron(eye, a1) + np.kron(a1, eye) @ perm])])
    rhs = np.concatenate([np.zeros(n2), -(b @ b.T).reshape(-1, order="F")])
    return np.linalg.solve(rows, rhs)[:n2].reshape(n, n, order="F")


def kuechler_mensch(a, tau):
    """Variance of x' = -a x(t - tau) + w, 0 < a tau < pi/2."""
    return (1.0 + np.sin(a * tau)) / (2.0 * a * np.cos(a * tau))


def lambert_roots(a, b, tau, branches=12):
    """Distinct roots of s = a + b e^{-s tau} (closed under conjugation), by decreasing real part."""
    z = b * tau * np.exp(-a * tau)
    r = np.array([a + scipy.special.lambertw(z, k) / tau for k in range(-branches, branches + 1)])
    r = r[np.isfinite(r)]                 # scipy gives NaN at z = -1/e exactly (the double root)
    r = np.concatenate([r, r.conj()])     # z on the branch cut (z < -1/e) makes W_k, W_-k ambiguous
    r = np.array(list({(round(x.real, 9), round(x.imag, 9)): x for x in r}.values()))
    return r[np.lexsort((-r.imag, -np.round(r.real, 10)))]   # a pair's members: equal real parts


def rel(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def random_system(seed, n=3, m=2, p=2, delayed=0.5):
    rng = np.random.default_rng(seed)
    a0 = -1.5 * np.eye(n) + 0.4 * rng.standard_normal((n, n))
    a1 = delayed * rng.standard_normal((n, n))
    return a0, a1, rng.standard_normal((n, m)), rng.standard_normal((p, n))


def one(x):
    return np.array([[float(x)]])


# --- covariance values ----------------------------------------------------------------------------


# Shapes and static options are shared between tests so that the jit caches serve them: the scalar
# system (N = m = p = 1) with the default options, the 3-state system (m = p = 2), a few others.

KM_CASES = [(1.0, 0.3), (1.0, 1.2), (2.0, 0.75), (0.8, 1.9), (0.5, 3.0)]


def test_pure_delay_scalar_variance_is_kuechler_mensch():
    """x' = -a x(t - tau) + w against Kuechler & Mensch's closed form (info fields, delay_h2 with B = 2)."""
    for a, tau in KM_CASES:
        ref = kuechler_mensch(a, tau)
        info = rd.delay_covariance(one(0), one(-a), one(1), one(1), tau, full_output=True)
        assert info.status_name() == "stable"
        assert abs(float(info.covariance[0, 0]) / ref - 1) < 1e-10, (a, tau)
        assert 0.0 < float(info.error_estimate) <= 1e-10
        assert int(info.unstable_roots) == 0 and float(info.nodes) % 15 == 0 and float(info.nodes) >= 120
        assert abs(float(rd.delay_h2(one(0), one(-a), one(2), one(1), tau)) / (4 * ref) - 1) < 1e-10
    for g in (1e-3, 1e3):      # Var scales as B^2; the error control is relative to sigma^2
        for a, tau in KM_CASES[:2]:
            v = float(rd.delay_covariance(one(0), one(-a), one(g), one(1), tau)[0, 0])
            assert abs(v / (g * g * kuechler_mensch(a, tau)) - 1) < 1e-10, (g, a, tau)


def test_scalar_with_undelayed_feedback_equals_bvp_diagonal_and_lyapunov():
    """x' = a x + d x(t - tau) + w against the scipy BVP, also diagonal=True and method='lyapunov'."""
    for a, d, tau in [(-1.0, -0.6, 0.4), (0.3, -1.1, 0.5), (-0.2, 0.1, 2.0), (-3.0, 2.5, 1.0)]:
        ref = bvp_covariance(one(a), one(d), one(1), tau)[0, 0]
        assert abs(float(rd.delay_covariance(one(a), one(d), one(1), one(1), tau)[0, 0]) / ref - 1) < 1e-10
        diag = rd.delay_covariance(one(a), one(d), one(1), one(1), tau, diagonal=True)
        assert diag.shape == (1,) and abs(float(diag[0]) / ref - 1) < 1e-10
        lyap = rd.delay_covariance(one(a), one(d), one(1), one(1), tau, method="lyapunov", full_output=True)
        assert lyap.status_name() == "stable" and abs(float(lyap.covariance[0, 0]) / ref - 1) < 1e-10


def test_random_system_covariance_equals_bvp():
    """Full (off-diagonal) output covariance of 3-state systems against the scipy BVP; tau = 0 against scipy Lyapunov."""
    for seed, tau in [(0, 0.5), (1, 1.3), (2, 0.2), (7, 0.9)]:
        a0, a1, b, c = random_system(seed)
        ref = c @ bvp_covariance(a0, a1, b, tau) @ c.T
        cov = np.asarray(rd.delay_covariance(a0, a1, b, c, tau))
        assert rel(cov, ref) < 1e-9, seed
        assert np.max(np.abs(cov - cov.T)) == 0.0
    a0, a1, b, c = random_system(8)
    ref = c @ scipy.linalg.solve_continuous_lyapunov(a0 + a1, -b @ b.T) @ c.T
    assert rel(rd.delay_covariance(a0, a1, b, c, 0.0), ref) < 1e-10
    diag = np.asarray(rd.delay_covariance(a0, a1, b, c, 0.0, diagonal=True))
    assert rel(diag, np.diag(ref)) < 1e-10


def test_tight_and_loose_tolerances_meet_their_targets():
    """The achieved error against Kuechler-Mensch is below tol, and a looser tol uses fewer nodes."""
    a, tau = 1.4, 1.0
    ref = kuechler_mensch(a, tau)
    nodes = []
    for tol in (1e-10, 1e-12):          # 1e-10: the default options (compiled once for the whole file)
        info = rd.delay_covariance(one(0), one(-a), one(1), one(1), tau, tol=tol, full_output=True)
        assert info.status_name() == "stable"
        assert float(info.error_estimate) <= tol
        assert abs(float(info.covariance[0, 0]) / ref - 1) < tol
        nodes.append(int(info.nodes))
    assert nodes[0] < nodes[1]
    # efficiency of the error control (QUADPACK's (200 |K15 - G7| / size)^1.5): 64 panels reach tol = 1e-12
    # for this system (the docstring's "a few hundred nodes"; a pessimistic estimate needs 76)
    info = rd.delay_covariance(one(0), one(-a), one(1), one(1), tau, tol=1e-12, max_panels=64, full_output=True)
    assert info.status_name() == "stable" and abs(float(info.covariance[0, 0]) / ref - 1) < 1e-12
    # the whole capacity is used: 16 panels (8 + 4 + 4) reach tol = 1e-8 here, 12 do not
    info = rd.delay_covariance(one(0), one(-1.0), one(1), one(1), 0.3, tol=1e-8, max_panels=16, full_output=True)
    assert info.status_name() == "stable" and int(info.nodes) == 16 * 15
    assert abs(float(info.covariance[0, 0]) / kuechler_mensch(1.0, 0.3) - 1) < 1e-8


def test_companion_forms_equal_bvp():
    """q = 2 (nb = 2) and q = 3 (nb = 1) companion systems, matrix and integer C, against the BVP on A0, A1."""
    rng = np.random.default_rng(7)
    # q = 2, nb = 2: y'' = F0 y + F1 y' + H0 y(t - tau) + H1 y'(t - tau) + noise (on both blocks)
    f = np.hstack([-1.0 * np.eye(2) + 0.2 * rng.standard_normal((2, 2)), -1.2 * np.eye(2)])
    h = np.hstack([-0.3 * np.eye(2) + 0.1 * rng.standard_normal((2, 2)), 0.2 * rng.standard_normal((2, 2))])
    b = rng.standard_normal((4, 3))
    a0 = np.block([[np.zeros((2, 2)), np.eye(2)], [f]])
    a1 = np.vstack([np.zeros((2, 4)), h])
    tau = 0.6
    u = bvp_covariance(a0, a1, b, tau)
    c = rng.standard_normal((2, 4))
    assert rel(companion_delay_covariance(f, h, b, c, tau), c @ u @ c.T) < 1e-9
    assert rel(companion_delay_covariance(f, h, b, 2, tau), u[:2, :2]) < 1e-9
    # q = 3, nb = 1: y''' = -0.5 y - 2 y' - 2 y'' + (-0.5 y - 0.3 y' + 0.1 y'')(t - tau) + noise on the last block
    # (noise on block 0 with C on block 2 does not converge, a library bug: see /work/notes/mut_delay_system.md)
    f3, h3 = np.array([[-0.5, -2.0, -2.0]]), np.array([[-0.5, -0.3, 0.1]])
    a0 = np.vstack([np.eye(2, 3, k=1), f3])
    a1 = np.vstack([np.zeros((2, 3)), h3])
    b3, c3 = np.array([[0.0], [0.0], [1.0]]), np.array([[1.0, 0.5, -0.2], [0.0, 1.0, 0.3]])
    u = bvp_covariance(a0, a1, b3, 0.4)
    assert rel(companion_delay_covariance(f3, h3, b3, c3, 0.4), c3 @ u @ c3.T) < 1e-9


def test_gradient_equals_finite_differences_of_the_closed_form():
    """d Var / d a1 and d Var / d tau of x' = a1 x(t - tau) + w against central differences of Kuechler-Mensch."""
    a, tau, h = 1.1, 0.8, 1e-6
    g1, gt = jax.grad(lambda x, t: rd.delay_covariance(jnp.zeros((1, 1)), x, jnp.ones((1, 1)), jnp.ones((1, 1)), t)[0, 0],
                      argnums=(0, 1))(jnp.array([[-a]]), jnp.asarray(tau))
    fd_a1 = -(kuechler_mensch(a + h, tau) - kuechler_mensch(a - h, tau)) / (2 * h)
    fd_tau = (kuechler_mensch(a, tau + h) - kuechler_mensch(a, tau - h)) / (2 * h)
    assert abs(float(g1[0, 0]) / fd_a1 - 1) < 1e-7 and abs(float(gt) / fd_tau - 1) < 1e-7
    # at tau = 0: Var = 1 / (2 a), d Var / d a1 = 1 / (2 a^2), d Var / d tau = a / (2 a) = 1/2 (closed form)
    g1, gt = jax.grad(lambda x, t: rd.delay_covariance(jnp.zeros((1, 1)), x, jnp.ones((1, 1)), jnp.ones((1, 1)), t)[0, 0],
                      argnums=(0, 1))(jnp.array([[-a]]), jnp.asarray(0.0))
    assert abs(float(g1[0, 0]) * 2 * a * a - 1) < 1e-10 and abs(float(gt) - 0.5) < 1e-10


# --- status: unstable, not converged, invalid -------------------------------------------------------


@pytest.mark.parametrize("a0, a1, tau, unstable", [
    (0.5, -0.1, 1.0, 1),      # a real root 0.435 > 0: det P(0) = -0.4 < 0
    (0.0, -2.0, 1.0, 2),      # a tau = 2 > pi/2: one complex pair in the right half-plane
    (0.0, -5.0, 1.0, 2),      # 5 in (pi/2, 5 pi/2): one pair (Lambert W)
    (0.0, -9.0, 1.0, 4),      # 9 in (5 pi/2, 9 pi/2): two pairs
    (1.0, -1.0, 0.5, 0),      # a root exactly at s = 0 (det P(0) = 0): marginal, +inf
])
def test_unstable_scalar_is_inf_with_the_lambert_w_root_count(a0, a1, tau, unstable):
    """+inf, status unstable, and (when the phase is resolved) the number of RHP roots from Lambert W."""
    roots = lambert_roots(a0, a1, tau)
    assert int(np.sum(roots.real > 1e-12)) == unstable
    info = rd.delay_covariance(one(a0), one(a1), one(1), one(1), tau, full_output=True)
    assert info.status_name() == "unstable"
    assert bool(np.isinf(info.covariance[0, 0])) and float(info.covariance[0, 0]) > 0
    if unstable:
        assert int(info.unstable_roots) == unstable
    lyap = rd.delay_covariance(one(a0), one(a1), one(1), one(1), tau, method="lyapunov", full_output=True)
    assert np.isinf(float(lyap.covariance[0, 0])) and lyap.status_name() == "unstable"
    assert float(lyap.unstable_roots) == 1.0


def test_stability_boundary_of_the_pure_delay_equation():
    """a tau = pi/2 +- 1e-3 (the Lambert W boundary): finite and Kuechler-Mensch below, +inf above."""
    tau = 1.0
    below, above = (np.pi / 2 - 1e-3) / tau, (np.pi / 2 + 1e-3) / tau
    v = rd.delay_covariance(one(0), one(-below), one(1), one(1), tau, max_panels=2048)
    assert abs(float(v[0, 0]) / kuechler_mensch(below, tau) - 1) < 1e-8
    assert np.isinf(float(rd.delay_covariance(one(0), one(-above), one(1), one(1), tau)[0, 0]))
    assert delay_is_stable(one(0), one(-below), tau) and not delay_is_stable(one(0), one(-above), tau)


def test_root_near_the_axis_with_few_panels_is_not_converged_nan():
    """A root 1e-7 left of the axis with max_panels = 16: NaN, status not_converged, RuntimeWarning."""
    tau = 1.0
    a = (np.pi / 2 - 1e-7) / tau
    with pytest.warns(RuntimeWarning, match="did not reach tol"):
        info = rd.delay_covariance(one(0), one(-a), one(1), one(1), tau, max_panels=16, full_output=True)
    assert info.status_name() == "not_converged" and bool(np.isnan(info.covariance[0, 0]))


def test_status_comes_from_det_p_not_from_g():
    """A mode that the noise does not excite (B = e1, C = e1): x1 is an OU process (variance 1/2, closed form),
    x2' = -b x2(t - 1) decides stability alone (Lambert W: b = pi/2 -+ d stable / two roots in the RHP)."""
    a0, b_in, c_out = np.diag([-1.0, 0.0]), np.array([[1.0], [0.0]]), np.array([[1.0, 0.0]])

    def run(b, max_panels=512):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return rd.delay_covariance(a0, np.diag([0.0, -b]), b_in, c_out, 1.0, max_panels=max_panels,
                                       full_output=True)

    assert np.sum(lambert_roots(0.0, -(np.pi / 2 + 1e-3), 1.0).real > 0) == 2
    info = run(np.pi / 2 - 1e-4)                 # a root 1e-4 left of the axis: the phase must be resolved
    assert info.status_name() == "stable" and abs(float(info.covariance[0, 0]) - 0.5) < 1e-12
    info = run(np.pi / 2 + 1e-3)                 # unstable although G = 1 / (s + 1)
    assert info.status_name() == "unstable" and np.isinf(float(info.covariance[0, 0]))
    assert int(info.unstable_roots) == 2
    info = run(np.pi / 2 - 1e-4, max_panels=16)  # G converged at once, the phase not resolved: NaN
    assert float(info.error_estimate) < 1e-10
    assert info.status_name() == "not_converged" and np.isnan(float(info.covariance[0, 0]))
    info = run(np.pi / 2 - 0.05, max_panels=16)
    assert info.status_name() == "stable" and abs(float(info.covariance[0, 0]) - 0.5) < 1e-12
    # a real root 0.3 > 0 (det P(0) < 0) next to a root 1e-7 from the axis, 16 panels: unstable all the same
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        info = rd.delay_covariance(np.diag([0.3, 0.0]), np.diag([0.0, -(np.pi / 2 - 1e-7)]), b_in + 1, c_out + 1,
                                   1.0, max_panels=16, full_output=True)
    assert info.status_name() == "unstable" and np.isinf(float(info.covariance[0, 0]))


def test_nan_under_jit_is_invalid_nan():
    """A NaN entry under jit: status invalid (3) and NaN covariance (no reference needed: the convention)."""
    fun = jax.jit(lambda x: rd.delay_covariance(x, one(-1.0), one(1), one(1), 0.5, full_output=True))
    info = fun(jnp.array([[jnp.nan]]))
    assert info.status_name() == "invalid" and bool(np.isnan(info.covariance[0, 0]))
    ok = fun(jnp.array([[-0.5]]))
    assert ok.status_name() == "stable"
    assert abs(float(ok.covariance[0, 0]) / bvp_covariance(one(-0.5), one(-1.0), one(1), 0.5)[0, 0] - 1) < 1e-10


# --- characteristic roots ---------------------------------------------------------------------------


@pytest.mark.parametrize("a, b, tau", [(0.0, -1.0, 1.0), (-0.3, -1.2, 0.8), (0.2, -2.0, 1.0),
                                       (0.5, -0.1, 1.0), (-1.0, 0.5, 2.0), (-2.0, -0.05, 3.0),
                                       (-0.4, -0.15, 1.0)])
def test_scalar_rightmost_roots_are_lambert_w(a, b, tau):
    """The k rightmost roots of s = a + b e^{-s tau} equal the Lambert W branches, same order."""
    ref = lambert_roots(a, b, tau, branches=40)
    for k in (1, 4, 5, 13):
        got = delay_rightmost_roots(one(a), one(b), tau, k=k)
        want = ref[:len(got)]
        assert len(got) == k + int(ref[k - 1].imag > 1e-9)   # k, or k + 1 to complete a pair
        assert np.max(np.abs(got - want)) < 1e-10 * max(1.0, np.max(np.abs(want)))
        # conjugate pairs complete, upper member first
        assert np.all(np.isin(np.round(got.conj(), 8), np.round(got, 8)))
    if a == 0.0 or tau == 0.8:      # many roots: the collocation must start large enough (k + 8 points)
        got = delay_rightmost_roots(one(a), one(b), tau, k=30)
        assert len(got) == 30 and np.max(np.abs(got - ref[:30]) / np.abs(ref[:30])) < 1e-12
    assert delay_is_stable(one(a), one(b), tau) == bool(ref[0].real < 0)


def test_roots_of_a_weakly_delayed_scalar_are_all_roots():
    """b tau e^{-a tau} ~ 1e-5 (far-left Lambert W chain): every returned value solves s = a + b e^{-s tau}."""
    a, b, tau = -2.784745557977855, -0.00047934702124509, 2.5067272485127594
    got = delay_rightmost_roots(one(a), one(b), tau, k=9)
    assert np.max(np.abs(got - a - b * np.exp(-got * tau)) / np.abs(got)) < 1e-12
    ref = lambert_roots(a, b, tau, 40)
    assert len(got) == 10 and np.max(np.abs(got - ref[:10])) < 1e-9   # the 9th root is the upper member of a pair
    # (k = 7 returns a wrong set here: bug 3 of /work/notes/mut_delay_system.md; not asserted)


def test_diagonalisable_system_roots_are_the_union_of_scalar_roots():
    """A0 = V diag(a) V^-1, A1 = V diag(b) V^-1: the roots are the union of the scalar Lambert W roots."""
    a, b, tau = np.array([-0.2, -1.0, 0.3]), np.array([-1.0, -0.4, -1.5]), 0.9
    v = np.array([[1.0, 0.3, -0.2], [0.1, 1.0, 0.4], [-0.3, 0.2, 1.0]])
    vi = np.linalg.inv(v)
    a0, a1 = v @ np.diag(a) @ vi, v @ np.diag(b) @ vi
    ref = np.concatenate([lambert_roots(x, y, tau, branches=6) for x, y in zip(a, b)])
    ref = ref[np.lexsort((-ref.imag, -np.round(ref.real, 10)))]
    got = delay_rightmost_roots(a0, a1, tau, k=7)
    assert np.max(np.abs(got - ref[:len(got)])) < 1e-9
    assert delay_is_stable(a0, a1, tau) == bool(ref[0].real < 0)
    assert delay_is_stable(a0, a1 - 0.5 * np.eye(3), tau) == bool(
        np.max([lambert_roots(x, y - 0.5, tau, 3)[0].real for x, y in zip(a, b)]) < 0)


@pytest.mark.parametrize("a, b, tau, k", [((-1.27, -0.63), (-1.76, 0.22), 1.18, 11),
                                          ((0.32, -1.69), (1.52, -0.33), 1.43, 38)])
def test_two_chains_of_roots_interleave_by_real_part(a, b, tau, k):
    """A0, A1 = V diag V^-1 (N = 2): the k rightmost roots mix two Lambert W chains (high and low frequency)."""
    v = np.array([[1.0, 0.4], [-0.3, 1.0]])
    vi = np.linalg.inv(v)
    ref = np.concatenate([lambert_roots(x, y, tau, 40) for x, y in zip(a, b)])
    ref = ref[np.lexsort((-ref.imag, -np.round(ref.real, 10)))]
    got = delay_rightmost_roots(v @ np.diag(a) @ vi, v @ np.diag(b) @ vi, tau, k=k)
    assert len(got) == k + int(ref[k - 1].imag > 1e-9) and np.max(np.abs(got - ref[:len(got)])) < 1e-9


def test_roots_list_a_real_root_once_with_zero_imaginary_part():
    """A real root (brentq on det(sI - A0 - A1 e^{-s}), real for real s) is returned once, with Im = 0."""
    rng = np.random.default_rng(0)
    a0, a1 = rng.standard_normal((4, 4)) - 0.5 * np.eye(4), 0.8 * rng.standard_normal((4, 4))
    real_root = scipy.optimize.brentq(lambda x: np.linalg.det(x * np.eye(4) - a0 - a1 * np.exp(-x)), 0.6, 0.8,
                                      xtol=1e-15)
    got = delay_rightmost_roots(a0, a1, 1.0, k=4)
    near = got[np.abs(got - real_root) < 1e-9]
    assert len(near) == 1 and near[0].imag == 0.0
    for z in got:   # every entry is a root (smallest singular value) and the list is closed under conjugation
        sv = np.linalg.svd(z * np.eye(4) - a0 - a1 * np.exp(-z), compute_uv=False)
        assert sv[-1] < 1e-12 * sv[0]
    assert np.all(np.isin(np.round(got.conj(), 8), np.round(got, 8)))


def test_roots_next_to_zero_of_a_pure_delay_system_are_found():
    """A0 = 0, A1 = V diag(-1e-8, -1) V^-1: the root -1e-8 (and the next ones) from Lambert W."""
    v = np.array([[1.0, 0.6], [-0.4, 1.0]])
    a1 = v @ np.diag([-1e-8, -1.0]) @ np.linalg.inv(v)
    ref = np.concatenate([lambert_roots(0.0, -1e-8, 1.0, 6), lambert_roots(0.0, -1.0, 1.0, 6)])
    ref = ref[np.lexsort((-ref.imag, -np.round(ref.real, 10)))]
    got = delay_rightmost_roots(np.zeros((2, 2)), a1, 1.0, k=3)
    assert len(got) == 3 and np.max(np.abs(got - ref[:3])) < 1e-12


def test_tau_zero_roots_are_eigenvalues():
    """tau = 0: the roots are the eigenvalues of A0 + A1 (numpy), sorted, k capped at N."""
    a0 = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, -2.0, -2.5]])
    a1 = np.diag([0.1, -0.2, 0.0])
    ev = np.linalg.eigvals(a0 + a1)
    ev = ev[np.lexsort((-ev.imag, -ev.real))]
    got = delay_rightmost_roots(a0, a1, 0.0, k=5)
    assert len(got) == 3 and np.max(np.abs(got - ev)) < 1e-12
    assert len(delay_rightmost_roots(a0, a1, 0.0, k=1)) in (1, 2)
    assert delay_is_stable(a0, a1, 0.0) == bool(ev[0].real < 0)
    assert not delay_is_stable(a0, a1 + 0.1 * np.eye(3) * 10, 0.0)
    # a root exactly at 0 (A0 + A1 = 0): not every root has a negative real part
    assert not delay_is_stable(one(1.0), one(-1.0), 0.0)
    assert not delay_is_stable(np.array([[0.0, 1.0], [0.0, 0.0]]), np.zeros((2, 2)), 0.0)


def test_roots_without_delayed_term_are_the_eigenvalues_of_a0():
    """A1 = 0, tau > 0: only the N eigenvalues of A0 are roots (numpy.linalg.eigvals); k > N returns those N."""
    a0 = np.array([[-1.0, 2.0], [0.0, -3.0]])
    got = delay_rightmost_roots(a0, np.zeros((2, 2)), 1.0, k=2)
    assert len(got) == 2 and np.max(np.abs(got - np.array([-1.0, -3.0]))) < 1e-12
    assert delay_is_stable(a0, np.zeros((2, 2)), 1.0) and delay_is_stable(one(-1.0), one(0.0), 1.0)
    assert not delay_is_stable(one(0.5), one(0.0), 2.0)
    # there are only N roots (as at tau = 0): k = 3 returns the 2 (documented)
    assert len(delay_rightmost_roots(a0, np.zeros((2, 2)), 1.0, k=3)) == 2


def test_roots_double_real_root_is_found_once():
    """x' = a x + b x(t - tau) at b tau e^{-a tau} = -1/e: a double real root s = a - 1/tau (Lambert W)."""
    tau, a = 1.0, -0.5
    b = -np.exp(a * tau - 1.0) / tau
    got = delay_rightmost_roots(one(a), one(b), tau, k=3)
    ref = lambert_roots(a, b, tau)
    assert abs(got[0] - (a - 1.0 / tau)) < 1e-6       # W_0(-1/e) = W_-1(-1/e) = -1
    assert np.max(np.abs(got[1:3] - ref[0:2])) < 1e-9 and ref[0].real < a - 1.0 / tau
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert delay_is_stable(one(a), one(b), tau)


# --- the reference itself (last: no riskdesign call) ------------------------------------------------


def test_bvp_reference_matches_the_closed_forms():
    """The BVP reference itself: Kuechler-Mensch, scipy Lyapunov at tau = 0, mpmath spectral integral."""
    for a, tau in [(1.0, 0.7), (0.5, 3.0)]:
        assert abs(bvp_covariance(one(0), one(-a), one(1), tau)[0, 0] / kuechler_mensch(a, tau) - 1) < 1e-12
    a0, a1, b, _ = random_system(0)
    assert rel(bvp_covariance(a0, a1, b, 0.0), scipy.linalg.solve_continuous_lyapunov(a0 + a1, -b @ b.T)) < 1e-12
    mp.mp.dps = 15
    a, d, tau = -1.0, -0.6, 0.4      # x' = a x + d x(t - tau) + w; minus 1/(w^2 + 1), whose integral is pi/2
    rest = lambda w: 1 / abs(1j * w - a - d * mp.exp(-1j * w * tau)) ** 2 - 1 / (w**2 + 1)  # noqa: E731
    period = 2 * mp.pi / tau
    val = (mp.quad(rest, mp.linspace(0, 10 * period, 21)) + mp.quadosc(rest, [10 * period, mp.inf], period=period)
           + mp.pi / 2) / mp.pi
    assert abs(bvp_covariance(one(a), one(d), one(1), tau)[0, 0] / float(val) - 1) < 1e-12
