"""Strength tests of riskdesign.model (issue 16: mutation testing).

Each test checks a value against an independent reference (mpmath quadrature
of the mode variance integral, closed-form eigenvectors of small graphs), chosen
to kill a mutant that the rest of the suite let survive.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import mpmath as mp
import numpy as np
import pytest

import riskdesign as rd
from riskdesign.model.covariance import sigma_unchecked


def _mode_variance_by_quadrature(lam, beta, tau, dps=25):
    r"""(1/2pi) int_R dw / |(iw)^2 + lam e^{-iw tau} (iw + beta)|^2 by mpmath; 1/(2 lam^2 beta) at tau = 0."""
    with mp.workdps(dps):
        lam, beta, tau = mp.mpf(lam), mp.mpf(beta), mp.mpf(tau)

        def integrand(w):
            return 1 / abs(-w**2 + lam * mp.expj(-w * tau) * (1j * w + beta)) ** 2

        scale = mp.sqrt(lam * beta)
        points = sorted({mp.mpf(0), scale / 2, scale, 2 * scale, lam / 2, lam, 2 * lam, 4 * lam})
        if tau > 0:   # the oscillation of e^{-iw tau}: one piece per period up to 40 periods
            points = sorted(set(points) | {k * mp.pi / tau for k in range(1, 41)})
        return float(2 * mp.quad(integrand, points + [mp.inf]) / (2 * mp.pi))


# ------------------------------------------------------------- covariance: n = 2, 2 components


@pytest.mark.parametrize("k, tau, beta", [(1.0, 0.1, 2.0), (3.0, 0.2, 1.5), (0.7, 0.0, 0.8)])
def test_two_vehicle_sigma_and_covariance_closed_form(k, tau, beta):
    # n = 2: lambda_2 = 2k, q_2 = (1, -1)/sqrt(2), so Sigma_y = sigma^2 = 2 g^2 v(2k, beta, tau)
    g = 1.3
    w = np.array([[0.0, k], [k, 0.0]])
    v = _mode_variance_by_quadrature(2 * k, beta, tau)
    expected = g * np.sqrt(2 * v)
    assert float(rd.sigma(w, g=g, tau=tau, beta=beta)[0]) == pytest.approx(expected, rel=1e-9)
    cov = np.asarray(rd.gap_covariance(w, g=g, tau=tau, beta=beta))
    assert cov.shape == (1, 1) and cov[0, 0] == pytest.approx(expected**2, rel=1e-9)


def test_two_vehicle_platoon_outside_s_is_inf():
    # lambda_2 tau = 2 * 10 * 0.1 = 2 > pi/2: the only mode is unstable
    w = np.array([[0.0, 10.0], [10.0, 0.0]])
    assert np.all(np.isinf(np.asarray(rd.sigma(w, g=1.0, tau=0.1, beta=1.0))))
    assert np.all(np.isinf(np.asarray(rd.gap_covariance(w, g=1.0, tau=0.1, beta=1.0))))


def test_exactly_two_components_traced_is_inf():
    # blocks {0,1} and {2,3}: lambda_2 = 0, lambda_3 = lambda_4 = 2 (a flag that skips lambda_2 reads it as connected)
    w = np.zeros((4, 4))
    w[0, 1] = w[1, 0] = w[2, 3] = w[3, 2] = 1.0
    out = jax.jit(sigma_unchecked)(jnp.asarray(w), 1.0, 0.1, 1.0)
    assert np.all(np.isposinf(np.asarray(out)))
    # the same with a tiny bridge is connected and finite
    w[1, 2] = w[2, 1] = 1e-3
    assert np.all(np.isfinite(np.asarray(jax.jit(sigma_unchecked)(jnp.asarray(w), 1.0, 0.1, 1.0))))


def test_three_vehicle_path_full_covariance_closed_form():
    # path 0-1-2, unit weights: lambda = 0, 1, 3; D q_2 = -(1, 1)/sqrt(2), D q_3 = (-3, 3)/sqrt(6)
    g, tau, beta = 0.9, 0.15, 1.2
    w = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 1.0], [0.0, 1.0, 0.0]])
    v2 = _mode_variance_by_quadrature(1.0, beta, tau)
    v3 = _mode_variance_by_quadrature(3.0, beta, tau)
    expected = g**2 * (v2 * 0.5 * np.ones((2, 2)) + v3 * 1.5 * np.array([[1.0, -1.0], [-1.0, 1.0]]))
    np.testing.assert_allclose(np.asarray(rd.gap_covariance(w, g=g, tau=tau, beta=beta)), expected, rtol=1e-9)
    np.testing.assert_allclose(np.asarray(rd.sigma(w, g=g, tau=tau, beta=beta)),
                               np.sqrt(np.diag(expected)), rtol=1e-9)


@pytest.mark.parametrize("ratio, disconnected", [(0.85e-12, True), (1.2e-12, False)])
def test_zero_eigenvalue_threshold_is_1e12_of_the_mean_eigenvalue(ratio, disconnected):
    # documented: traced weights are disconnected when lambda_2 <= 1e-12 tr(L)/(n - 1).  A path 0-1-2 with
    # weights 1 and eps has lambda_2 ~ 1.5 eps; lambda_2/mean is measured with numpy (abs. error ~1e-16)
    eps = ratio / 1.5
    w = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, eps], [0.0, eps, 0.0]])
    lap = np.diag(w.sum(axis=1)) - w
    measured = np.linalg.eigvalsh(lap)[1] / (np.trace(lap) / 2)
    assert (measured <= 0.9e-12) if disconnected else (measured >= 1.1e-12)
    out = np.asarray(jax.jit(sigma_unchecked)(jnp.asarray(w), 1.0, 0.1, 1.0))
    if disconnected:
        assert np.all(np.isposinf(out))
    else:   # flag not set: no +inf; the weak gap is finite and huge (sigma_1: the weak-link test below)
        assert not np.any(np.isposinf(out)) and np.isfinite(out[1]) and out[1] > 1e10


def test_sigma_of_a_weakly_connected_graph_is_never_nan():
    # connected path, weights 1 and 1e-10/1.5: sigma_1 (the strong link) is O(1), but
    # d_i + d_{i+1} - 2 offdiag of phi(L) (entries ~ v_2 ~ 1e19) rounded to a negative number (NaN)
    # before sigma was summed from the modes' differences (laplacian_gap_function)
    eps = 1e-10 / 1.5
    w = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, eps], [0.0, eps, 0.0]])
    out = np.asarray(rd.sigma(w, g=1.0, tau=0.1, beta=1.0))
    assert np.all(np.isfinite(out))
    # independent reference: the same modal sum written out with mpmath at 50 digits (eigenpairs
    # of the 3x3 Laplacian, mode variances of the project's tested kernel at each eigenvalue)
    import mpmath

    mpmath.mp.dps = 50
    lap = mpmath.matrix([[1, -1, 0], [-1, 1 + mpmath.mpf(eps), -mpmath.mpf(eps)], [0, -mpmath.mpf(eps), mpmath.mpf(eps)]])
    lam, q = mpmath.eigsy(lap)
    ref = []
    for i in range(2):
        total = mpmath.mpf(0)
        for j in range(3):
            if abs(lam[j]) < 1e-30:
                continue
            phi = mpmath.mpf(float(rd.mode_variance(float(lam[j]), 1.0, 0.1)))
            total += (q[i + 1, j] - q[i, j]) ** 2 * phi
        ref.append(float(mpmath.sqrt(total)))
    # float64 eigh knows lambda_2 ~ 1e-10 only to eps ||L|| / lambda_2 ~ 1e-5 (relative): the
    # attainable accuracy; measured 4e-7 and 8e-7
    assert np.allclose(out, ref, rtol=1e-5)


@pytest.mark.parametrize("which", ["g", "tau", "beta"])
def test_a_single_nan_parameter_gives_nan_under_jit(which):
    # an unknown input is never "unstable" (+inf) nor a value: NaN in g, tau or beta alone -> all NaN
    w = jnp.asarray(np.array([[0.0, 1.0, 0.5], [1.0, 0.0, 1.0], [0.5, 1.0, 0.0]]))
    args = {"g": 1.0, "tau": 0.1, "beta": 1.0}
    args[which] = math.nan
    out = jax.jit(sigma_unchecked)(w, args["g"], args["tau"], args["beta"])
    assert np.all(np.isnan(np.asarray(out)))
    cov = jax.jit(lambda g, tau, beta: rd.gap_covariance(w, g=g, tau=tau, beta=beta))(**args)
    assert np.all(np.isnan(np.asarray(cov)))


def test_a_single_nan_weight_gives_nan_under_jit():
    # a NaN weight (traced, unchecked) is unknown input: NaN everywhere, not +inf ("unstable": eigh of a NaN matrix
    # gives NaN eigenvalues, whose mode variances are not finite, which alone would set the stability flag)
    w = np.array([[0.0, 1.0, 0.5], [1.0, 0.0, 1.0], [0.5, 1.0, 0.0]])
    w[0, 2] = w[2, 0] = math.nan
    out = jax.jit(sigma_unchecked)(jnp.asarray(w), 1.0, 0.1, 1.0)
    assert out.shape == (2,) and np.all(np.isnan(np.asarray(out)))
    cov = jax.jit(lambda w: rd.gap_covariance(w, g=1.0, tau=0.1, beta=1.0))(jnp.asarray(w))
    assert cov.shape == (2, 2) and np.all(np.isnan(np.asarray(cov)))


# ------------------------------------------------------------- kernel/velocity.py
# (mutation testing, issue 16: tools/cosmic-ray/kernel_velocity.toml; every test named test_kernel_velocity_*)

# V(tau) = tau f_v(lam tau, beta tau) / (2 pi) at lam = 1.3, beta = 0.7 (unit noise), f_v by mpmath.quad
# (30 digits) of its defining integral 2 * int_0^A r^2 / D dr, breakpoints at s1 * 10^k (k = -3..3) and k pi
# up to A = 400 pi, tail 1/A (the next term of r^2/D - 1/r^2 integrates to < s1 / A^3); same values to
# 1e-17 with A = 200 pi
_VELOCITY_LAM, _VELOCITY_BETA = 1.3, 0.7
_VELOCITY_MPMATH = {1e-4: 0.3846923163280426397784197, 1e-3: 0.3853854799670176710750299,
                    2e-3: 0.3861573089784597539567321}


@pytest.mark.parametrize("lam, beta", [(1.3, 0.7), (0.25, 3.0), (5.0, 0.1)])
def test_kernel_velocity_delay_free_variance_is_the_lyapunov_solution(lam, beta):
    # tau = 0: z'' = -lam z' - lam beta z + W', state (z, v); Var v from A P + P A^T + B B^T = 0
    # (lam != 2: at lam = 2, 2 lam = 2 + lam would hide a factor turned into a sum)
    import scipy.linalg

    a = np.array([[0.0, 1.0], [-lam * beta, -lam]])
    p = scipy.linalg.solve_continuous_lyapunov(a, -np.array([[0.0, 0.0], [0.0, 1.0]]))
    assert float(rd.velocity_mode_variance(lam, beta, 0.0)) == pytest.approx(p[1, 1], rel=1e-13)


@pytest.mark.parametrize("tau", sorted(_VELOCITY_MPMATH))
def test_kernel_velocity_small_delay_expansion_is_second_order_accurate(tau):
    # the expansion used for max(lam, beta) tau < 1e-6 is exact to O(tau^3): measured residual 1.12 tau^3
    # against the mpmath values, so every coefficient (v0, v1, v2) is checked at tau = 1e-4 .. 2e-3, where
    # a wrong v2 moves the value by >= ~1e-2 tau^2 >> 1.2 tau^3
    from riskdesign.kernel.velocity import _delay_free_expansion

    value = float(_delay_free_expansion(_VELOCITY_LAM, _VELOCITY_BETA, tau))
    assert abs(value - _VELOCITY_MPMATH[tau]) < 1.2 * tau**3
