"""Strength tests of riskdesign.model.spectral (issue 16: mutation testing).

Each test checks a value against an independent reference (closed forms of divided differences and of
matrix derivatives, NumPy's eigh / pinv / expm-free identities), chosen to kill a mutant that
tests/test_spectral.py let survive.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

from riskdesign.model.spectral import divided_differences, laplacian_function, laplacian_gap_function, matrix_function


def _path_laplacian(n, k=1.0):
    w = np.zeros((n, n))
    i = np.arange(n - 1)
    w[i, i + 1] = w[i + 1, i] = k
    return np.diag(w.sum(1)) - w


def test_divided_differences_threshold_is_relative_to_the_larger_eigenvalue():
    # documented: |mu_i - mu_j| <= 1e-6 max(|mu_i|, |mu_j|) uses the mean slope, else the quotient; the values
    # and slopes below are arbitrary (not one function) so that the two forms differ by O(1)
    for scale in (1e-4, 1.0, 1e4):
        for rel, close in ((0.9e-6, True), (1.1e-6, False)):
            a = scale
            b = scale * (1 + rel)
            mu = jnp.array([a, b])
            big = np.asarray(divided_differences(mu, jnp.array([0.0, 1.0]), jnp.array([5.0, 7.0])))
            expected = 6.0 if close else 1.0 / (b - a)
            assert big[0, 1] == pytest.approx(expected, rel=1e-12)
            assert big[0, 0] == 5.0 and big[1, 1] == 7.0


def test_divided_differences_at_a_repeated_zero_eigenvalue():
    # mu_i = mu_j = 0: the gap 0 is within the (zero) tolerance: phi'(0), not 0/0
    big = np.asarray(divided_differences(jnp.array([0.0, 0.0, 2.0]), jnp.array([1.0, 1.0, 3.0]),
                                         jnp.array([4.0, 4.0, 9.0])))
    np.testing.assert_array_equal(big, [[4.0, 4.0, 1.0], [4.0, 4.0, 1.0], [1.0, 1.0, 9.0]])


def test_jvp_primal_output_is_the_matrix_function():
    # jax.jvp returns the primal from the custom rule: Q diag(log mu) Q^T (NumPy eigh), and tangent A^{-1} E... for
    # trace: d tr log A [E] = tr(A^{-1} E)
    rng = np.random.default_rng(7)
    q, _ = np.linalg.qr(rng.standard_normal((4, 4)))
    a = q @ np.diag([0.5, 2.0, 2.0, 3.0]) @ q.T
    e = rng.standard_normal((4, 4))
    e = e + e.T
    out, tangent = jax.jvp(lambda m: matrix_function(jnp.log, m), (jnp.asarray(a),), (jnp.asarray(e),))
    np.testing.assert_allclose(out, q @ np.diag(np.log([0.5, 2.0, 2.0, 3.0])) @ q.T, rtol=1e-12, atol=1e-13)
    assert float(jnp.trace(tangent)) == pytest.approx(float(np.trace(np.linalg.solve(a, e))), rel=1e-12)


def _second_derivative(a, e2):
    """grad_A <grad tr exp(A), E'> by reverse over reverse: D exp(A)*[E'] = D exp(A)[E'] (A, E' symmetric)."""
    f = lambda m: jnp.trace(matrix_function(jnp.exp, m))
    return np.asarray(jax.jit(jax.grad(lambda m, e: jnp.vdot(jax.grad(f)(m), e)))(jnp.asarray(a), jnp.asarray(e2)))


def test_second_derivative_matches_scipy_frechet_derivative_of_expm():
    # scipy.linalg.expm_frechet (block-triangular Pade, independent of eigh) is the reference
    rng = np.random.default_rng(8)
    a = rng.standard_normal((3, 3))
    a = (a + a.T) / 2
    e2 = rng.standard_normal((3, 3))
    e2 = e2 + e2.T
    np.testing.assert_allclose(_second_derivative(a, e2), scipy.linalg.expm_frechet(a, e2)[1], rtol=1e-10, atol=1e-12)


@pytest.mark.xfail(strict=True, reason="second derivatives differentiate eigh inside the custom JVP rule, "
                                       "which divides by mu_i - mu_j: NaN at repeated eigenvalues")
def test_second_derivative_at_a_repeated_eigenvalue():
    # at A = 2 I: D exp(A)[E'] = e^2 E' (closed form)
    e2 = np.random.default_rng(8).standard_normal((3, 3))
    e2 = e2 + e2.T
    np.testing.assert_allclose(_second_derivative(2.0 * np.eye(3), e2), math.exp(2.0) * e2, rtol=1e-10, atol=1e-12)


def _path_pinv(n, k):
    """Closed form: the path's eigenvectors are sqrt(2/n) cos(pi j (i + 1/2)/n), eigenvalues 2k(1 - cos(pi j/n))."""
    j, i = np.arange(1, n), np.arange(n)
    lam = 2 * k * (1 - np.cos(np.pi * j / n))
    q = np.sqrt(2 / n) * np.cos(np.pi * np.outer(i + 0.5, j) / n)
    return (q / lam) @ q.T, np.r_[0.0, lam]


@pytest.mark.parametrize("n, k, tol", [(12, 1e-8, 1e-12), (12, 1e-3, 1e-12), (12, 50.0, 1e-12), (60, 1.0, 2e-12)])
def test_laplacian_function_of_a_path_is_the_pseudo_inverse_to_full_accuracy(n, k, tol):
    # a path: lambda_2 ~ (pi/n)^2 k is far below the mean eigenvalue s = tr(L)/(n-1), the shift of the consensus
    # mode; the result must be as accurate as NumPy's pinv (measured: 6e-15 at n = 12, 1.9e-13 at n = 60, relative
    # to the largest entry) at every scale k -- a shift much larger than s (e.g. s >= 1 whatever the scale, or
    # s (n-1)^2) loses digits of lambda_2 (measured: 6e-8, 1.4e-10)
    lap = _path_laplacian(n, k)
    ref, lam_ref = _path_pinv(n, k)
    f_mat, lam = laplacian_function(lambda x: 1 / x, jnp.asarray(lap))
    assert np.max(np.abs(np.asarray(f_mat) - ref)) <= tol * np.max(np.abs(ref))
    np.testing.assert_allclose(lam, lam_ref, rtol=1e-10, atol=1e-13 * k)
    assert float(lam[0]) == 0.0


# ------------------------------------------------------------------ laplacian_gap_function (D phi(L) D^T)


def _weighted_path_laplacian(k):
    k = np.asarray(k, dtype=float)
    n = k.size + 1
    w = np.zeros((n, n))
    i = np.arange(n - 1)
    w[i, i + 1] = w[i + 1, i] = k
    return np.diag(w.sum(1)) - w


def _difference(n):
    """D: (Dx)_i = x_{i+1} - x_i."""
    return np.eye(n)[1:] - np.eye(n)[:-1]


@pytest.mark.parametrize("n, scale, tol", [(12, 1e-8, 1e-12), (12, 50.0, 1e-12), (60, 1.0, 5e-14)])
def test_gap_function_of_a_weighted_path_is_the_inverse_weights(n, scale, tol):
    # a path is L = D^T K D with D of full row rank, so D L^+ D^T = D D^+ K^{-1} (D D^+)^T = K^{-1} (closed form);
    # measured 1e-14 at n = 60 relative to 1/min(k); a shift of the consensus mode much larger than
    # s = tr(L)/(n-1) (s n^2, s (n-1)^2, s >= 1 at k = 1e-8) loses digits (measured 5e-12 .. 4e-8)
    k = scale * np.linspace(0.5, 2.0, n - 1)
    lap = jnp.asarray(_weighted_path_laplacian(k))
    full, lam = laplacian_gap_function(lambda x: 1 / x, lap)
    diag, lam_d = laplacian_gap_function(lambda x: 1 / x, lap, diagonal=True)
    assert full.shape == (n - 1, n - 1) and diag.shape == (n - 1,)
    assert np.max(np.abs(np.asarray(full) - np.diag(1 / k))) <= tol / k.min()
    assert np.max(np.abs(np.asarray(diag) * k - 1)) <= tol * k.max() / k.min()
    ref_lam = np.linalg.eigvalsh(np.asarray(lap))
    for out in (lam, lam_d):
        assert float(out[0]) == 0.0
        np.testing.assert_allclose(out[1:], ref_lam[1:], rtol=1e-10)


def test_gap_function_inverse_square_of_a_weighted_path():
    # D L^{+2} D^T = K^{-1} (D D^T)^{-1} K^{-1} for L = D^T K D (D^+ = D^T (D D^T)^{-1}); (D D^T)^{-1}, the inverse of
    # tridiag(-1, 2, -1) of size m, is min(i, j) (m + 1 - max(i, j)) / (m + 1) (1-based; closed form)
    k = np.array([0.7, 1.9, 1.1, 3.0])
    m = k.size
    i = np.arange(1, m + 1)
    t_inv = np.minimum.outer(i, i) * (m + 1 - np.maximum.outer(i, i)) / (m + 1)
    ref = t_inv / np.outer(k, k)
    lap = jnp.asarray(_weighted_path_laplacian(k))
    full = laplacian_gap_function(lambda x: x**-2.0, lap)[0]
    diag = laplacian_gap_function(lambda x: x**-2.0, lap, diagonal=True)[0]
    np.testing.assert_allclose(full, ref, rtol=1e-12)
    np.testing.assert_allclose(diag, np.diag(ref), rtol=1e-12)


def _complete_laplacian(n, k):
    return k * (n * np.eye(n) - np.ones((n, n)))


def _laplacian_tangent(rng, n):
    x = np.triu(rng.random((n, n)), 1)
    x = x + x.T
    return np.diag(x.sum(1)) - x


@pytest.mark.parametrize("diagonal", [False, True], ids=["full", "diagonal"])
def test_gap_function_jvp_at_the_complete_graph(diagonal):
    # complete graph: the n-1 non-zero eigenvalues are all kn (repeated), so D phi(L) D^T = phi(kn) D D^T and, by
    # Daleckii-Krein with Phi = phi'(kn) on the non-zero modes and D 1 = 0, E 1 = 0:
    # d[D phi(L) D^T][E] = phi'(kn) D E D^T (closed form); the antisymmetric part of a tangent is ignored (eigh reads
    # the symmetric part), and the parameter derivative is d/dp phi(kn) D D^T
    n, k, p = 5, 0.8, 0.3
    phi = lambda x, p: 1 / (x + p) ** 2
    mu = k * n
    d = _difference(n)
    rng = np.random.default_rng(11)
    e = _laplacian_tangent(rng, n)
    anti = rng.standard_normal((n, n))
    anti = anti - anti.T
    fun = lambda lap, p: laplacian_gap_function(phi, lap, p, diagonal=diagonal)
    (out, lam), (dout, dlam) = jax.jvp(fun, (jnp.asarray(_complete_laplacian(n, k)), jnp.asarray(p)),
                                       (jnp.asarray(e + anti), jnp.asarray(0.0)))
    dp = jax.jvp(fun, (jnp.asarray(_complete_laplacian(n, k)), jnp.asarray(p)),
                 (jnp.zeros((n, n)), jnp.asarray(1.0)))[1][0]
    pick = np.diag if diagonal else (lambda m: m)
    np.testing.assert_allclose(out, pick(d @ d.T / (mu + p) ** 2), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(dout, pick(-2 / (mu + p) ** 3 * d @ e @ d.T), rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(dp, pick(-2 / (mu + p) ** 3 * d @ d.T), rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(lam, np.r_[0.0, np.full(n - 1, mu)], rtol=1e-12, atol=0)
    # the eigenvalue tangents are diag(Q^T E Q): at a repeated eigenvalue only their sum, tr(E) (the zero mode's
    # tangent 1^T E 1 / n = 0), is basis-free
    assert float(dlam[0]) == 0.0
    assert float(jnp.sum(dlam)) == pytest.approx(float(np.trace(e)), rel=1e-12)


@pytest.mark.parametrize("diagonal", [False, True], ids=["full", "diagonal"])
def test_gap_function_jvp_of_a_random_graph(diagonal):
    # distinct eigenvalues: d[D L^+ D^T][E] = -D L^+ E_sym L^+ D^T (pseudo-inverse rule, E 1 = 0; NumPy pinv), and the
    # eigenvalue tangents are q_j^T E q_j (first-order perturbation, NumPy eigh)
    n = 6
    rng = np.random.default_rng(12)
    w = np.triu(rng.random((n, n)) + 0.1, 1)
    w = w + w.T
    lap = np.diag(w.sum(1)) - w
    e = _laplacian_tangent(rng, n)
    anti = rng.standard_normal((n, n))
    anti = anti - anti.T
    (out, lam), (dout, dlam) = jax.jvp(
        lambda m: laplacian_gap_function(lambda x: 1 / x, m, diagonal=diagonal), (jnp.asarray(lap),),
        (jnp.asarray(e + anti),))
    d = _difference(n)
    pinv = np.linalg.pinv(lap)
    pick = np.diag if diagonal else (lambda m: m)
    np.testing.assert_allclose(out, pick(d @ pinv @ d.T), rtol=1e-11)
    np.testing.assert_allclose(dout, pick(-d @ pinv @ e @ pinv @ d.T), rtol=1e-9, atol=1e-13)
    lam_ref, q = np.linalg.eigh(lap)
    np.testing.assert_allclose(lam[1:], lam_ref[1:], rtol=1e-12)
    np.testing.assert_allclose(dlam[1:], np.einsum("ij,ik,kj->j", q, e, q)[1:], rtol=1e-9)
    assert float(lam[0]) == 0.0 and float(dlam[0]) == 0.0


@pytest.mark.parametrize("diagonal", [False, True], ids=["full", "diagonal"])
def test_gap_function_of_a_function_undefined_below_zero(diagonal):
    # phi = sqrt is finite at the non-zero eigenvalues (an accepted phi) but NaN at the shifted zero mode -s: the
    # zero mode must be masked, never evaluated; complete graph: sqrt(kn) D D^T and derivative
    # D E D^T / (2 sqrt(kn)) (closed forms, as above)
    n, k = 4, 1.3
    d = _difference(n)
    e = _laplacian_tangent(np.random.default_rng(13), n)
    (out, lam), (dout, _) = jax.jvp(lambda m: laplacian_gap_function(jnp.sqrt, m, diagonal=diagonal),
                                    (jnp.asarray(_complete_laplacian(n, k)),), (jnp.asarray(e),))
    pick = np.diag if diagonal else (lambda m: m)
    np.testing.assert_allclose(out, pick(math.sqrt(k * n) * d @ d.T), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(dout, pick(d @ e @ d.T / (2 * math.sqrt(k * n))), rtol=1e-10, atol=1e-14)


def test_laplacian_function_of_a_function_undefined_below_zero():
    # the same for laplacian_function: log(L) on the non-zero modes of the complete graph is log(kn) (I - J/n)
    n, k = 4, 1.3
    f_mat, lam = laplacian_function(jnp.log, jnp.asarray(_complete_laplacian(n, k)))
    np.testing.assert_allclose(f_mat, math.log(k * n) * (np.eye(n) - 1 / n), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(lam, np.r_[0.0, np.full(n - 1, k * n)], rtol=1e-12, atol=0)
