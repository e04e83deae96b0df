"""Strength tests of riskdesign/design/feasibility.py and design/objective.py (issue 16, tools/mutation.sh).

References written out here: the boundary of the stability region S by root-finding on its definition
(the mode's characteristic equation mu^2 + s1 e^{-mu} (mu + s2) = 0 has the roots mu = +-i omega with
omega = atan(omega / s2) and s1 = omega^2 / |s2 + i omega|), closed-form Laplacian spectra (complete and
path graphs), the normal quantile / tail of scipy for the risk cuts, and the risk load 1/(1 - u) with its
linear continuation written out.
"""

from __future__ import annotations

import math
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize
import scipy.stats

from riskdesign.design.feasibility import exact_margin, is_connected, restore_into_s
from riskdesign.design.objective import CUTOFF_FRACTION, risk_cuts
from riskdesign.errors import UnstableError


def s1_max(s2: float) -> float:
    """The largest stable lambda tau at beta tau = s2 (0 for s2 >= 1), by root-finding on the definition."""
    if s2 >= 1.0:
        return 0.0
    if s2 == 0.0:
        return math.pi / 2
    omega = scipy.optimize.brentq(lambda w: math.atan(w / s2) - w, 1e-12, math.pi / 2, xtol=1e-16, rtol=1e-15)
    return omega ** 2 / math.hypot(s2, omega)


def complete(n, k=1.0):
    return k * (np.ones((n, n)) - np.eye(n))   # Laplacian spectrum 0, n k (n - 1 times)


def lam_max(w):
    """Largest Laplacian eigenvalue, computed here with numpy."""
    return float(np.linalg.eigvalsh(np.diag(w.sum(axis=1)) - w)[-1])


# ------------------------------------------------------------------------------ feasibility
def test_feasibility_reference_boundary_of_s():
    # the reference itself: s2 = 0 gives pi/2 (the delayed integrator), and the root is a boundary root
    assert s1_max(0.0) == math.pi / 2
    for s2 in (0.1, 0.5, 0.9):
        s1 = s1_max(s2)
        mu = 1j * scipy.optimize.brentq(lambda w: math.atan(w / s2) - w, 1e-12, math.pi / 2)
        assert abs(mu ** 2 + s1 * np.exp(-mu) * (mu + s2)) < 1e-12


@pytest.mark.parametrize(("n", "k", "beta", "tau"), [(4, 0.3, 1.0, 0.2), (3, 2.0, 4.0, 0.1), (5, 0.05, 0.5, 1.0)])
def test_feasibility_exact_margin(n, k, beta, tau):
    expected = s1_max(beta * tau) - n * k * tau
    assert exact_margin(complete(n, k), beta, tau) == pytest.approx(expected, rel=1e-10, abs=1e-12)


def test_feasibility_exact_margin_uses_the_largest_eigenvalue():
    # path 1-2-3 with unit weights: Laplacian spectrum 0, 1, 3 (only lambda_max = 3 sets the margin)
    path = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 1.0], [0.0, 1.0, 0.0]])
    assert exact_margin(path, 2.0, 0.1) == pytest.approx(s1_max(0.2) - 0.3, rel=1e-10)
    assert exact_margin(0.5 * path, 2.0, 0.1) == pytest.approx(s1_max(0.2) - 0.15, rel=1e-10)


def test_feasibility_exact_margin_delay_free_and_unstable():
    assert exact_margin(complete(3), 2.0, 0.0) == math.inf
    # beta tau >= 1: no stable mode, margin = -lambda_max tau
    assert exact_margin(complete(3), 5.0, 0.2) == pytest.approx(-3 * 0.2, rel=1e-12)


def test_feasibility_is_connected_relative_threshold():
    # path 1-2-3 with weights 1 and eps: lambda = 1 + eps -+ sqrt(1 - eps + eps^2), so lambda_2 / lambda_max
    # ~ 0.75 eps; the threshold is lambda_2 > 1e-10 lambda_max
    def path(eps):
        return np.array([[0.0, 1.0, 0.0], [1.0, 0.0, eps], [0.0, eps, 0.0]])
    assert is_connected(path(2e-10))
    assert not is_connected(path(1e-10))
    assert is_connected(path(1.0))
    # relative, not absolute: a uniformly tiny graph is connected
    assert is_connected(complete(3, 1e-12))
    assert is_connected(np.array([[0.0, 1e-200], [1e-200, 0.0]]))
    two_parts = np.zeros((4, 4))
    two_parts[0, 1] = two_parts[1, 0] = two_parts[2, 3] = two_parts[3, 2] = 1.0
    assert not is_connected(two_parts)
    assert not is_connected(np.zeros((3, 3)))


def test_feasibility_restore_keeps_a_start_with_margin():
    # tau = 0: nothing to restore
    w = complete(3, 50.0)
    out, beta, restored = restore_into_s(w, 2.0, 0.0, 1e-3, free_beta=True, beta_max=10.0)
    assert out is w and beta == 2.0 and restored is False
    # lambda_max tau just below the bound minus 2 m_min: kept as is
    beta, tau, m_min = 1.0, 0.1, 1e-3
    bound = s1_max(beta * tau)
    k = (bound - 2 * m_min) * (1 - 1e-6) / (3 * tau)
    out, b, restored = restore_into_s(complete(3, k), beta, tau, m_min, free_beta=False, beta_max=math.inf)
    assert restored is False and b == beta and np.array_equal(out, complete(3, k))


@pytest.mark.parametrize("m_min", [1e-3, 0.1])      # 0.1 bound dominates 2 m_min; then 2 m_min dominates
def test_feasibility_restore_scales_into_s(m_min):
    beta, tau = 1.0, 0.1
    bound = s1_max(beta * tau)
    target = bound - max(2 * m_min, 0.1 * bound)
    k = (bound - 2 * m_min) * (1 + 1e-6) / (3 * tau)      # just outside the margin
    out, b, restored = restore_into_s(complete(3, k), beta, tau, m_min, free_beta=False, beta_max=math.inf)
    assert restored is True and b == beta
    assert lam_max(out) * tau == pytest.approx(target, rel=1e-9)
    np.testing.assert_allclose(out, complete(3, k) * target / (3 * k * tau), rtol=1e-9)


def test_feasibility_restore_resets_beta_when_no_mode_can_be_stable():
    tau, m_min = 0.5, 1e-3
    # beta tau = 0.999: s1_max = 0.0030 <= 4 m_min = 0.004
    beta0 = 0.999 / tau
    assert s1_max(beta0 * tau) <= 4 * m_min
    w = complete(3, 1.0)
    with pytest.raises(UnstableError, match=re.escape("got beta0*tau = 0.999; set constraints=DesignConstraints(")):
        restore_into_s(w, beta0, tau, m_min, free_beta=False, beta_max=math.inf)
    out, b, restored = restore_into_s(w, beta0, tau, m_min, free_beta=True, beta_max=math.inf)
    assert restored is True and b == 0.5 / tau
    bound = s1_max(0.5)
    target = bound - max(2 * m_min, 0.1 * bound)
    assert 3 * 1.0 * tau > bound - 2 * m_min       # lambda_max tau = 1.5 > 1.07 - 0.002: scaled too
    assert lam_max(out) * tau == pytest.approx(target, rel=1e-9)
    # beta_max below 0.5 / tau caps the reset
    out, b, restored = restore_into_s(w, beta0, tau, m_min, free_beta=True, beta_max=0.4)
    assert b == 0.4 and lam_max(out) * tau <= s1_max(0.2) - 2 * m_min


def test_feasibility_restore_threshold_is_four_m_min():
    tau = 0.5
    beta0 = 0.99 / tau
    bound = s1_max(0.99)
    w = complete(3, 1e-3)
    # just above 4 m_min: beta is kept (the weights are small enough)
    out, b, restored = restore_into_s(w, beta0, tau, bound / 4 * (1 - 1e-6), free_beta=True, beta_max=math.inf)
    assert b == beta0
    # just below: beta is reset
    out, b, restored = restore_into_s(w, beta0, tau, bound / 4 * (1 + 1e-6), free_beta=True, beta_max=math.inf)
    assert b == 1.0 / tau * 0.5 and restored is True


# -------------------------------------------------------------------------------- objective
def test_objective_pole_load_and_its_linear_continuation():
    from riskdesign.design.objective import _pole_load   # noqa: PLC2701 - the module's own surrogate

    u0 = 0.95
    assert CUTOFF_FRACTION == u0
    u = np.array([-1.0, 0.0, 0.5, 0.9, u0, 1.0, 2.0])
    inner = 1.0 / (1.0 - np.minimum(u, u0))
    outer = 1.0 / (1.0 - u0) + (u - u0) / (1.0 - u0) ** 2
    expected = np.where(u < u0, inner, outer)
    np.testing.assert_allclose(expected[[0, 1, 2, 4, 5, 6]], [0.5, 1.0, 2.0, 20.0, 40.0, 440.0], rtol=1e-12)
    np.testing.assert_allclose(_pole_load(u, np), expected, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(_pole_load(jnp.asarray(u))), expected, rtol=1e-12)
    # C^1 at the cut-off: slope 1/(1 - u)^2 = 400 on both sides
    grad = jax.vmap(jax.grad(lambda x: _pole_load(x)))(jnp.asarray([0.5, 0.9, 1.0, 2.0]))
    np.testing.assert_allclose(np.asarray(grad), [4.0, 100.0, 400.0, 400.0], rtol=1e-9)
    # exactly at the cut-off the slope is the continuation's 1/(1 - u0)^2 = 400 (the inner branch's
    # minimum(u, u0) would split its derivative at the tie: 200)
    assert float(jax.grad(lambda x: _pole_load(x))(u0)) == pytest.approx(400.0, rel=1e-9)


@pytest.mark.parametrize("eps", [1e-3, 0.05, 0.2, 0.45])
def test_objective_risk_cuts_against_the_normal_tail(eps):
    d, a = 1.7, 2.5
    cuts = risk_cuts({"d": d, "a": a, "eps_c": eps, "eps_d": eps / 2})
    # the sigma at which P(y < 0) = eps_c for y ~ N(d, sigma^2), and P(y > a d) = eps_d
    sig_c = scipy.optimize.brentq(lambda s: scipy.stats.norm.cdf(-d / s) - eps, 1e-6, 1e6, xtol=1e-15, rtol=1e-15)
    sig_d = scipy.optimize.brentq(lambda s: scipy.stats.norm.sf((a - 1) * d / s) - eps / 2, 1e-6, 1e6,
                                  xtol=1e-15, rtol=1e-15)
    assert cuts["cut_c"] == pytest.approx(sig_c, rel=1e-10)
    assert cuts["cut_d"] == pytest.approx(sig_d, rel=1e-10)
    assert cuts["cut_c"] == pytest.approx(d / scipy.stats.norm.isf(eps), rel=1e-12)


def test_objective_kappa_numpy_and_traced():
    from riskdesign.design.objective import _kappa   # noqa: PLC2701

    eps = np.array([1e-4, 0.01, 0.3])
    expected = scipy.stats.norm.isf(eps) / math.sqrt(2.0)
    np.testing.assert_allclose(_kappa(eps, np), expected, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(jax.jit(lambda e: _kappa(e))(jnp.asarray(eps))), expected, rtol=1e-12)


def test_feasibility_restore_exact_boundaries():
    from riskdesign.kernel.stability import max_stable_s1

    # max_stable_s1(beta tau) == 4 m_min exactly (m_min = bound / 4 is exact in float): the documented rule
    # needs max_stable_s1(beta0*tau) > 4*m_min, so a fixed beta is refused
    tau, beta = 0.5, 1.9
    bound = float(max_stable_s1(beta * tau))
    with pytest.raises(UnstableError, match=re.escape("max_stable_s1(beta0*tau) > 4*m_min")):
        restore_into_s(complete(2, 1e-3), beta, tau, bound / 4, free_beta=False, beta_max=math.inf)
    # lambda_max tau == bound - 2 m_min exactly (n = 2, weight k: lambda_max = 2k, tau = 1): margin 2 m_min is
    # enough, the start is kept
    tau, beta, m_min = 1.0, 0.5, 1e-3
    bound = float(max_stable_s1(beta * tau))
    k = (bound - 2 * m_min) / 2
    w = complete(2, k)
    assert lam_max(w) * tau == bound - 2 * m_min
    out, b, restored = restore_into_s(w, beta, tau, m_min, free_beta=False, beta_max=math.inf)
    assert restored is False and np.array_equal(out, w)
