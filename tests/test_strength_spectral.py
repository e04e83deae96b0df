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

from riskdesign.model.spectral import divided_differences, laplacian_function, matrix_function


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
