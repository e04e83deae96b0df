"""Strength tests of riskdesign.risk.tail (mutation testing, issue 16).

Independent references: mpmath high-precision quadrature of the Gaussian tail (AVaR as
E[X 1{X >= VaR}]/eps, VaR by mpmath.findroot on the survival function, EVaR by mpmath.findroot
on the derivative of the Chernoff objective), closed-form alarm transforms of Theorem 3 written
by hand, scipy.stats.norm for the conditional Gaussian law of a neighbour's gap given an
observed gap (its quantile and tail mean by scipy quadrature), and the degenerate (perfectly
correlated) case where the neighbour's gap equals the observed one.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import mpmath
import numpy as np
import pytest
import scipy.integrate
import scipy.optimize
import scipy.stats

import riskdesign as rd

mpmath.mp.dps = 30


def _var_mp(eps):
    """VaR of N(0, 1): root of P(X > t) = eps (mpmath.findroot)."""
    return mpmath.findroot(lambda t: mpmath.ncdf(-t) - eps, 0.0 if eps > 0.3 else 2.0)


def _avar_mp(eps):
    """AVaR of N(0, 1): E[X 1{X >= VaR}]/eps by mpmath quadrature."""
    v = _var_mp(eps)
    return mpmath.quad(lambda x: x * mpmath.npdf(x), [v, mpmath.inf]) / eps


def _evar_mp(eps):
    """EVaR of N(0, 1): min over theta of (theta^2/2 - log eps)/theta, root of its derivative by findroot."""
    obj = lambda th: (th**2 / 2 - mpmath.log(eps)) / th  # noqa: E731
    th = mpmath.findroot(lambda th: mpmath.diff(obj, th), 1.0)
    return obj(th)


@pytest.mark.parametrize("eps", [1e-6, 0.003, 0.05, 0.31, 0.5, 0.8])
def test_shortfall_measures_against_mpmath(eps):
    """VaR (findroot), AVaR (quadrature), EVaR (Chernoff minimised) of N(0, sigma^2), sigma = 0.43, by mpmath."""
    sigma = np.array([0.43, 1.7])
    for fn, ref in ((rd.shortfall_var, _var_mp), (rd.avar, _avar_mp), (rd.evar, _evar_mp)):
        expected = sigma * float(ref(eps))
        # the quantile is -ndtri(eps) below 1/2: ndtri(1 - eps) lost 1.2e-12 relative at eps = 1e-6 to 1 - eps
        np.testing.assert_allclose(np.asarray(fn(sigma, eps=eps)), expected, rtol=1e-13, atol=1e-15)


def _t_collision(x, d, c):
    """Theorem 3's transform by hand: max(0, d/(d - x) - c), inf for x >= d."""
    return math.inf if x >= d else max(0.0, d / (d - x) - c)


def _t_detachment(x, d, a, h):
    """max(0, 1/((a - 1) d - x) - h), inf for x >= (a - 1) d."""
    cap = (a - 1.0) * d
    return math.inf if x >= cap else max(0.0, 1.0 / (cap - x) - h)


@pytest.mark.parametrize("eps", [0.01, 0.2, 0.7])
def test_risk_transforms_of_all_three_measures_against_hand_closed_forms(eps):
    """Alarm transforms written by hand at d = 1.3, c = 1.2, a = 1.8, h = 1.2, on mpmath's VaR/AVaR/EVaR."""
    d, c, a, h = 1.3, 1.2, 1.8, 1.2
    sigma = np.array([0.0, 0.02, 0.15, 0.31, 0.52, 0.9, 4.0, np.inf])
    for fn, ref in ((rd.shortfall_var, _var_mp), (rd.avar, _avar_mp), (rd.evar, _evar_mp)):
        factor = float(ref(eps))
        col = [_t_collision(s * factor, d, c) if np.isfinite(s) else math.inf for s in sigma]
        det = [_t_detachment(s * factor, d, a, h) if np.isfinite(s) else math.inf for s in sigma]
        np.testing.assert_allclose(np.asarray(fn(sigma, eps=eps, output="risk", d=d, c=c)), col, rtol=1e-11)
        np.testing.assert_allclose(np.asarray(fn(sigma, eps=eps, output="risk", event="detachment", d=d, a=a, h=h)),
                                   det, rtol=1e-11)
    # both branches of max(raw, 0) are exercised, and both infinite regions
    assert 0.0 in col and math.inf in col and any(0 < v < math.inf for v in col)
    assert 0.0 in det and math.inf in det and any(0 < v < math.inf for v in det)


@pytest.mark.parametrize("event, params", [("collision", dict(d=1.3, c=1.2)),
                                           ("detachment", dict(d=1.3, a=1.8, h=0.9))])
def test_loss_exactly_at_the_pole_is_inf_with_zero_gradient(event, params):
    """Closed form: the alarm set is unbounded once the loss reaches the pole (d, or (a - 1) d): inf, gradient 0."""
    pole = params["d"] if event == "collision" else (params["a"] - 1.0) * params["d"]
    factor = float(rd.shortfall_var(1.0, eps=0.05))
    sigma = pole / factor
    assert sigma * factor == pole   # the loss is exactly the pole in float64
    fn = lambda s: rd.shortfall_var(s, eps=0.05, output="risk", event=event, **params)  # noqa: E731
    assert float(fn(sigma)) == math.inf
    assert float(jax.grad(fn)(sigma)) == 0.0
    # just below the pole: finite and matching the hand formula
    below = np.nextafter(sigma, 0.0) * 0.999
    ref = (_t_collision(below * factor, **params) if event == "collision"
           else _t_detachment(below * factor, **params))
    assert float(fn(below)) == pytest.approx(ref, rel=1e-10)


@pytest.mark.parametrize("event, params, name", [("collision", dict(c=1.2), "d"),
                                                 ("detachment", dict(a=2.0, h=0.9), "d"),
                                                 ("detachment", dict(d=1.0, h=0.9), "a")])
def test_beyond_the_pole_the_gradient_in_the_parameters_is_zero(event, params, name):
    """Closed form: the risk is +inf on a neighbourhood of the parameter (loss beyond the pole), so d risk / d p = 0."""
    for sigma in (jnp.inf, 25.0):
        def fn(p):
            return rd.avar(sigma, eps=0.05, output="risk", event=event, **params, **{name: p})
        value = 1.0 if name == "d" else 2.0   # d = 1 (a = 2: (a - 1) d = 1 = d)
        assert float(fn(value)) == math.inf
        assert float(jax.grad(fn)(value)) == 0.0


def _conditional_reference(cov, i_cond, i_target, observed, d, u, eps):
    """Given y_c = y*, y_t ~ N(d + cov_tc/cov_cc (y* - d), cov_tt - cov_tc^2/cov_cc) (Gaussian conditioning):
    P(y_t < u) by scipy.stats.norm.cdf, AVaR of d - y_t as the tail mean by scipy quadrature above its quantile."""
    mean = d + cov[i_target, i_cond] / cov[i_cond, i_cond] * (observed - d)
    sd = math.sqrt(cov[i_target, i_target] - cov[i_target, i_cond] ** 2 / cov[i_cond, i_cond])
    loss = scipy.stats.norm(d - mean, sd)
    q = loss.ppf(1 - eps)
    tail = scipy.integrate.quad(lambda x: x * loss.pdf(x), q, q + 40 * sd, epsabs=0, epsrel=1e-13)[0] / eps
    return scipy.stats.norm.cdf(u, mean, sd), tail


@pytest.mark.parametrize("observed", [0.3, 1.05, 1.9])
def test_cascade_given_an_observed_gap_against_scipy_conditional_gaussian(observed):
    """Conditional Gaussian law (scipy.stats.norm, quadrature of the tail mean), forward and backward, 3 pairs."""
    cov = np.array([[0.09, 0.04, -0.01], [0.04, 0.16, 0.05], [-0.01, 0.05, 0.04]])
    d, c, eps = 1.2, 1.5, 0.07
    u = d / c
    r = rd.cascade_risk(cov, eps=eps, d=d, c=c, given=observed)
    for i in range(2):
        p, tail = _conditional_reference(cov, i, i + 1, observed, d, u, eps)
        assert r.forward[i] == pytest.approx(p, rel=1e-11, abs=1e-300)
        assert r.avar_forward[i] == pytest.approx(tail, rel=1e-10)
        p, tail = _conditional_reference(cov, i + 1, i, observed, d, u, eps)
        assert r.backward[i] == pytest.approx(p, rel=1e-11, abs=1e-300)
        assert r.avar_backward[i] == pytest.approx(tail, rel=1e-10)


@pytest.mark.parametrize("variance", [1.0, 3.0])
def test_cascade_given_an_observed_gap_with_perfect_correlation(variance):
    """Degenerate law: y_2 = y_1, so given y_1 = y* the neighbour's gap is y*: P = 1{y* < u}, AVaR = d - y*.

    variance 3.0: sqrt(3)^2 < 3 in float64, so the computed correlation is 1 + 2e-16 > 1 (1 - rho^2 < 0).
    """
    cov = np.full((2, 2), variance)
    d, c, eps = 1.0, 1.25, 0.1
    u = d / c
    # at y* = u exactly only with rho = 1 exactly (with rho = 1 + 2e-16, rho b_1 < b_2 by rounding)
    for observed in (0.5, 1.4) + ((u,) if variance == 1.0 else ()):
        r = rd.cascade_risk(cov, eps=eps, d=d, c=c, given=observed)
        expected_p = 1.0 if observed < u else 0.0     # P(y* < u); at y* = u exactly: 0 (strict)
        np.testing.assert_array_equal(r.forward, [expected_p])
        np.testing.assert_array_equal(r.backward, [expected_p])
        np.testing.assert_allclose(r.avar_forward, [d - observed], rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(r.avar_backward, [d - observed], rtol=1e-13, atol=1e-15)


def test_cascade_fields_and_event_conditioning_against_scipy():
    """marginal = scipy norm.cdf, correlation = cov_ij/(s_i s_j), avar = sigma * mpmath AVaR factor, and
    P(y_t < u | y_c < u) = Phi_2(b_c, b_t; rho)/Phi(b_c) by scipy.stats.multivariate_normal, forward and backward."""
    cov = np.array([[0.09, 0.04, -0.01], [0.04, 0.16, 0.05], [-0.01, 0.05, 0.04]])
    d, c, eps = 1.2, 1.5, 0.07
    u = d / c
    r = rd.cascade_risk(cov, eps=eps, d=d, c=c)
    sigma = np.sqrt(np.diag(cov))
    b = (u - d) / sigma
    assert r.level == pytest.approx(u, rel=1e-15)
    np.testing.assert_allclose(r.marginal, scipy.stats.norm.cdf(u, d, sigma), rtol=1e-13)
    rho = np.array([cov[0, 1] / (sigma[0] * sigma[1]), cov[1, 2] / (sigma[1] * sigma[2])])
    np.testing.assert_allclose(r.correlation, rho, rtol=1e-14)
    np.testing.assert_allclose(r.avar, sigma * float(_avar_mp(eps)), rtol=1e-12)
    for i in range(2):
        joint = scipy.stats.multivariate_normal.cdf([b[i], b[i + 1]], mean=[0, 0], cov=[[1, rho[i]], [rho[i], 1]],
                                                    abseps=1e-14, releps=1e-11)
        assert r.forward[i] == pytest.approx(joint / scipy.stats.norm.cdf(b[i]), rel=1e-6)
        assert r.backward[i] == pytest.approx(joint / scipy.stats.norm.cdf(b[i + 1]), rel=1e-6)


def _avar_given_event_ru(b_cond, rho, eps):
    """AVaR_eps(-A | B < b_cond) for standard normals of correlation rho, by Rockafellar-Uryasev:
    min_t t + E[(W - t)_+ | B < b]/eps, the expectation by mpmath quadrature, minimised by scipy."""
    s = math.sqrt(1 - rho * rho)
    mass = mpmath.ncdf(b_cond)

    def excess(t0):  # E[(W - t0)_+ | B < b], W | B = t ~ N(-rho t, s^2)
        def inner(t):
            m = -rho * t
            z = (m - t0) / s
            return mpmath.npdf(t) * ((m - t0) * mpmath.ncdf(z) + s * mpmath.npdf(z))
        return mpmath.quad(inner, [-mpmath.inf, b_cond]) / mass

    res = scipy.optimize.minimize_scalar(lambda t0: float(t0 + excess(t0) / eps), bounds=(-5.0, 8.0),
                                         method="bounded", options={"xatol": 1e-9})
    return res.fun


def test_cascade_avar_given_the_event_against_rockafellar_uryasev():
    """AVaR of the neighbour's shortfall given the event, by the RU minimisation over mpmath quadratures."""
    cov = np.array([[0.09, 0.04, -0.01], [0.04, 0.16, 0.05], [-0.01, 0.05, 0.04]])
    d, c, eps = 1.2, 1.5, 0.07
    r = rd.cascade_risk(cov[:2, :2], eps=eps, d=d, c=c)
    sigma = np.sqrt(np.diag(cov[:2, :2]))
    b = (d / c - d) / sigma
    rho = cov[0, 1] / (sigma[0] * sigma[1])
    assert r.avar_forward[0] == pytest.approx(sigma[1] * _avar_given_event_ru(b[0], rho, eps), rel=1e-8)
    assert r.avar_backward[0] == pytest.approx(sigma[0] * _avar_given_event_ru(b[1], rho, eps), rel=1e-8)


@pytest.mark.parametrize("variance", [1.0, 3.0])
def test_cascade_given_the_event_with_perfect_correlation(variance):
    """Degenerate law y_2 = y_1: P(y_2 < u | y_1 < u) = 1 and the AVaR is the truncated-normal closed form
    (scipy.stats.norm): w_eps = -Phi^{-1}(eps Phi(b)), AVaR = sigma phi(w_eps)/(eps Phi(b)).
    variance 3.0 gives rho = 1 + 2e-16 (1 - rho^2 < 0 by rounding), variance 1.0 rho = 1 exactly."""
    cov = np.full((2, 2), variance)
    d, c, eps = 1.0, 1.25, 0.1
    sigma = math.sqrt(variance)
    b = (d / c - d) / sigma
    r = rd.cascade_risk(cov, eps=eps, d=d, c=c)
    np.testing.assert_allclose(r.forward, [1.0], rtol=1e-9)
    np.testing.assert_allclose(r.backward, [1.0], rtol=1e-9)
    mass = scipy.stats.norm.cdf(b)
    w_eps = -scipy.stats.norm.ppf(eps * mass)
    expected = sigma * scipy.stats.norm.pdf(w_eps) / (eps * mass)
    np.testing.assert_allclose(r.avar_forward, [expected], rtol=1e-7)
    np.testing.assert_allclose(r.avar_backward, [expected], rtol=1e-7)


@pytest.mark.parametrize("eps", [1e-6, 0.003, 0.05, 0.31, 0.8])
def test_gaussian_shortfall_factors_against_mpmath(eps):
    """The host-float factors the optimizer uses: VaR (findroot), AVaR (quadrature), EVaR (Chernoff) by mpmath."""
    from riskdesign.risk.tail import gaussian_shortfall_factors

    got = gaussian_shortfall_factors(eps)
    for key, ref in (("var", _var_mp), ("avar", _avar_mp), ("evar", _evar_mp)):
        assert got[key] == pytest.approx(float(ref(eps)), rel=1e-13), key
