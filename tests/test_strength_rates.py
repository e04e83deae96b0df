"""Strength tests of riskdesign.risk.rates (mutation testing, issue 16).

Independent references: Rice's level-crossing integral int |v| p(u, v) dv computed by mpmath
quadrature (and its closed form for a stationary Gaussian process), scipy.stats.norm for the
initial-state probabilities, the Dottie number by mpmath.findroot, and hand-written closed forms.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import mpmath
import numpy as np
import pytest
import scipy.stats

import riskdesign as rd

mpmath.mp.dps = 30


def _rice_down(sigma, sigma_v, u, d):
    """Down-crossings per unit time of level u by mpmath quadrature: int_{-inf}^0 |v| p_y(u) p_v(v) dv."""
    p_y = mpmath.npdf(u, d, sigma)
    return p_y * mpmath.quad(lambda v: -v * mpmath.npdf(v, 0, sigma_v), [-mpmath.inf, 0])


def test_rate_equals_mpmath_quadrature_of_the_rice_integral():
    """Rice's integral by mpmath quadrature, per hour (3600 / time_unit)."""
    for sigma, sigma_v, level, tu in [(0.3, 0.7, 0.6, 1.0), (0.21, 1.3, 1.45, 60.0), (1.7, 0.05, -0.9, 0.5)]:
        ref = float(_rice_down(sigma, sigma_v, level, 1.0)) * 3600.0 / tu
        got = float(rd.crossing_rate(sigma, sigma_v, d=1.0, level=level, time_unit=tu))
        assert got == pytest.approx(ref, rel=1e-13)
        assert float(rd.log_crossing_rate(sigma, sigma_v, d=1.0, level=level, time_unit=tu)) == pytest.approx(
            math.log(ref), rel=1e-13)


def test_crossing_levels_at_generic_parameters_match_the_alarm_set_boundaries():
    """Closed forms u_C = d/(delta + c), u_D = a d - 1/(delta + h) at d != 1, delta != 0, a != 2."""
    d, c, a, h, delta = 1.3, 1.9, 1.7, 0.8, 0.35
    assert float(rd.crossing_level(d=d, c=c, delta=delta)) == pytest.approx(d / (delta + c), rel=1e-15)
    assert float(rd.crossing_level(event="detachment", d=d, a=a, h=h, delta=delta)) == pytest.approx(
        a * d - 1.0 / (delta + h), rel=1e-15)
    assert float(rd.crossing_level(event="detachment", d=d, a=a, h=h)) == pytest.approx(a * d - 1.0 / h, rel=1e-15)
    # the levels reach the rate: Rice's integral by mpmath at the detachment level
    ref = float(_rice_down(0.4, 0.9, a * d - 1.0 / (delta + h), d)) * 3600.0
    assert float(rd.crossing_rate(0.4, 0.9, event="detachment", d=d, a=a, h=h, delta=delta)) == pytest.approx(
        ref, rel=1e-13)


def test_log_rate_nan_in_is_nan_out_under_jit():
    """IEEE convention (no reference needed): NaN sigma or sigma_v under jit gives NaN, inf gives +inf."""
    log_rate = jax.jit(lambda s, v: rd.log_crossing_rate(s, v, d=0.5, c=1.5))
    for s, v in ((jnp.nan, 0.5), (0.1, jnp.nan)):
        assert np.isnan(float(log_rate(s, v))), (s, v)
    assert float(log_rate(jnp.inf, 0.5)) == math.inf and float(log_rate(0.1, jnp.inf)) == math.inf


def test_mean_time_between_events_is_the_inverse_rate():
    """Closed form 1/rate (Palm): 0.25 -> 4, 3 -> 1/3, inf -> 0."""
    np.testing.assert_allclose(np.asarray(rd.mean_time_between_events(jnp.array([0.25, 3.0, jnp.inf]))),
                               [4.0, 1.0 / 3.0, 0.0], rtol=1e-15)


@pytest.mark.parametrize("event, level", [("collision", dict(c=1.9)), ("detachment", dict(a=1.7, h=0.8))])
def test_event_probability_bound_matches_scipy_and_mpmath(event, level):
    """P(y(0) in set) from scipy.stats.norm (cdf below u_C, sf above u_D) plus T times Rice's integral (mpmath)."""
    d, sigma, sigma_v, horizon = 1.3, np.array([0.35, 0.5]), np.array([0.8, 1.1]), 2e-4
    u = d / 1.9 if event == "collision" else 1.7 * d - 1.0 / 0.8
    p0 = scipy.stats.norm.cdf(u, d, sigma) if event == "collision" else scipy.stats.norm.sf(u, d, sigma)
    rate = np.array([float(_rice_down(s, v, u, d)) * 3600.0 for s, v in zip(sigma, sigma_v)])
    got = np.asarray(rd.event_probability_bound(sigma, sigma_v, horizon=horizon, event=event, d=d, **level))
    np.testing.assert_allclose(got, p0 + rate * horizon, rtol=1e-13)
    got = np.asarray(rd.event_probability_bound(sigma, sigma_v, horizon=horizon, event=event, d=d, **level,
                                                count_initial=False))
    np.testing.assert_allclose(got, rate * horizon, rtol=1e-13)
    # clipped to exactly 1 (the un-clipped sum is > 1)
    got = np.asarray(rd.event_probability_bound(sigma, sigma_v, horizon=1.0, event=event, d=d, **level))
    assert np.all(p0 + rate > 1.0) and np.all(got == 1.0)
    total = float(rd.platoon_event_probability_bound(sigma, sigma_v, horizon=1.0, event=event, d=d, **level))
    assert total == 1.0


def test_platoon_bound_sums_the_last_axis_of_a_3d_batch():
    """Union bound by hand: sum over the LAST axis of scipy's P(y(0) in C) + T * mpmath Rice rate, clipped at 1."""
    d, c, horizon = 1.0, 1.5, 1e-3
    rng = np.random.default_rng(3)
    sigma = rng.uniform(0.05, 0.12, size=(2, 3, 4))
    sigma_v = rng.uniform(0.2, 0.6, size=(2, 3, 4))
    u = d / c
    p0 = scipy.stats.norm.cdf(u, d, sigma)
    rate = np.vectorize(lambda s, v: float(_rice_down(s, v, u, d)) * 3600.0)(sigma, sigma_v)
    expected = np.minimum((p0 + rate * horizon).sum(axis=-1), 1.0)
    assert np.all(expected < 1.0)
    got = np.asarray(rd.platoon_event_probability_bound(sigma, sigma_v, horizon=horizon, d=d, c=c))
    assert got.shape == (2, 3)
    np.testing.assert_allclose(got, expected, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(rd.platoon_crossing_rate(sigma, sigma_v, d=d, c=c)), rate.sum(axis=-1),
                               rtol=1e-12)


def _dottie():
    return mpmath.findroot(lambda x: mpmath.cos(x) - x, 0.7)


def _f_v_infimum_mp():
    """min over s1 of pi (1 + sin s1)/(s1 cos s1) (Kuechler & Mensch's edge s2 = 0), by mpmath."""
    s = mpmath.findroot(lambda x: mpmath.diff(lambda y: mpmath.log((1 + mpmath.sin(y)) / (y * mpmath.cos(y))), x),
                        0.7)
    return mpmath.pi * (1 + mpmath.sin(s)) / (s * mpmath.cos(s)), s


def test_f_v_infimum_against_mpmath_minimisation_of_the_edge():
    """mpmath.findroot of the log-derivative of pi (1 + sin s)/(s cos s): value, argmin = Dottie, s2 = 0."""
    value, s = _f_v_infimum_mp()
    assert abs(s - _dottie()) < 1e-25
    got_value, got_s1, got_s2 = rd.f_v_infimum()
    assert got_value == pytest.approx(float(value), rel=1e-15)
    assert got_s1 == pytest.approx(float(s), rel=1e-15)
    assert got_s2 == 0.0


def test_sigma_v_star_against_mpmath_closed_form():
    """|g| sqrt(tau inf f_v / pi) with inf f_v from mpmath; g of either sign, several tau."""
    value, _ = _f_v_infimum_mp()
    for g, tau in [(-1.3, 0.37), (0.4, 2.5), (2.0, 1e-3)]:
        ref = abs(g) * mpmath.sqrt(tau * value / mpmath.pi)
        assert float(rd.sigma_v_star(g, tau)) == pytest.approx(float(ref), rel=1e-14)
    assert float(rd.sigma_v_star(1.0, 1.0)) == pytest.approx(
        float(mpmath.sqrt(1 + mpmath.sin(_dottie())) / _dottie()), rel=1e-14)


def test_rate_lower_bound_against_mpmath_rice_at_the_hard_limits():
    """Rice's integral (mpmath) at (sigma*, sigma_v*); at distance = sigma* exactly it is still the rate, below 0."""
    g, tau, tu = 1.5, 0.1, 60.0
    s = float(rd.sigma_star(g, tau))
    value, _ = _f_v_infimum_mp()
    s_v = float(abs(g) * mpmath.sqrt(tau * value / mpmath.pi))
    for distance in (2.7 * s, s):
        ref = float(_rice_down(s, s_v, 1.0 - distance, 1.0)) * 3600.0 / tu
        assert float(rd.rate_lower_bound(g=g, tau=tau, distance=distance, time_unit=tu)) == pytest.approx(ref,
                                                                                                           rel=1e-13)
    got = np.asarray(rd.rate_lower_bound(g=g, tau=tau, distance=np.array([0.5 * s, 0.999 * s])))
    np.testing.assert_array_equal(got, [0.0, 0.0])


def test_gradient_of_the_probability_bound_in_d_is_closed_form_and_zero_where_unstable():
    """Closed-form d/dd of Phi(Delta/sigma) + nu T (Delta = d/c - d): phi(z)(1/c - 1)/sigma - nu T Delta (1/c - 1)/sigma^2;
    an unstable pair (sigma = inf, bound clipped to 1) contributes exactly 0 (never NaN)."""
    c, d, horizon, s, v = 1.5, 1.1, 1e-4, 0.3, 0.6
    sigma, sigma_v = jnp.array([s, jnp.inf]), jnp.array([v, v])

    def total(dd):
        return jnp.sum(rd.event_probability_bound(sigma, sigma_v, horizon=horizon, d=dd, c=c))

    dist = d / c - d
    nu = 3600.0 * v / (2 * math.pi * s) * math.exp(-dist**2 / (2 * s**2))
    expected = (scipy.stats.norm.pdf(dist / s) * (1 / c - 1) / s - nu * horizon * dist * (1 / c - 1) / s**2)
    got = float(jax.grad(total)(d))
    assert got == pytest.approx(expected, rel=1e-12)
    bound_inf = lambda dd: rd.event_probability_bound(jnp.inf, v, horizon=horizon, d=dd, c=c)  # noqa: E731
    assert float(bound_inf(d)) == 1.0 and float(jax.grad(bound_inf)(d)) == 0.0


def test_an_unstable_pair_at_horizon_zero_has_the_limit_probability_not_nan():
    """sigma = inf at T = 0: P(y(0) in C) -> Phi(0) = 1/2 as sigma -> inf (closed form; scipy's normal cdf for the
    stable pair), nu T = 0; it was inf * 0 = NaN."""
    import scipy.stats

    d, c = 1.0, 1.5
    assert float(rd.event_probability_bound(jnp.inf, 0.5, horizon=0.0, d=d, c=c)) == 0.5
    assert float(rd.event_probability_bound(1e12, 0.5, horizon=0.0, d=d, c=c)) == pytest.approx(0.5, abs=1e-12)
    assert float(rd.event_probability_bound(jnp.inf, 0.5, horizon=0.0, d=d, c=c, count_initial=False)) == 0.0
    both = float(rd.platoon_event_probability_bound([0.3, jnp.inf], [0.5, 0.5], horizon=0.0, d=d, c=c))
    assert both == pytest.approx(scipy.stats.norm.cdf((d / c - d) / 0.3) + 0.5, rel=1e-12)
    assert float(rd.event_probability_bound(jnp.inf, 0.5, horizon=1.0, d=d, c=c)) == 1.0   # the clip
