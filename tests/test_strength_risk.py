"""Strength tests of riskdesign.risk (issue 16: mutation testing).

Each test checks a value against an independent reference (closed forms,
scipy's erfinv, root-finding on the definition of the stability boundary,
the minimum of f recomputed in tests/test_limits.py by Nelder-Mead on scipy
quadrature), chosen to kill a mutant that the rest of the suite let survive.
"""

from __future__ import annotations

import math

import jax
import numpy as np
import pytest
import scipy.integrate
import scipy.optimize
import scipy.special
import scipy.stats

import riskdesign as rd
from riskdesign.risk.limits import tradeoff_bound
from riskdesign.errors import InvalidArgumentError
from riskdesign.risk.limits import f_min, inevitability_threshold, optimal_design, xi_infimum, xi_lower_bound

#: min over S of f and its argmin (tests/test_limits.py recomputes it by Nelder-Mead on scipy quadrature)
F_MIN, S1_MIN, S2_MIN = 25.458860376, 1.1112778, 0.2178378


def _vartheta(s2):
    """Largest stable s1 at s2: the boundary root w cot w = s2 on (0, pi/2), s1 = w sin w."""
    if s2 == 0:
        return math.pi / 2
    w = scipy.optimize.brentq(lambda w: w / math.tan(w) - s2, 1e-12, math.pi / 2 - 1e-15, xtol=1e-15, rtol=1e-15)
    return w * math.sin(w)


def _kappa(eps):
    return float(scipy.special.erfinv(1 - 2 * eps))


def _ratio(g, tau, d, eps):
    """x* = sqrt(2) kappa_eps sigma*/d, sigma* = sqrt(f_min/pi) |g| tau^1.5."""
    return math.sqrt(2) * _kappa(eps) * math.sqrt(F_MIN / math.pi) * abs(g) * tau**1.5 / d


# ----------------------------------------------------------------- Theorem 7 (tradeoff_bound)


@pytest.mark.parametrize("n", [2, 3, 7])
def test_theorem7_leading_term_printed(n):
    # tiny noise: alpha_m ~ x*^m with x* ~ 1e-7, c = 1: E^C = x*^2, so the bound is
    # x* sqrt(n tau 2 (n - 1)/pi) to ~1e-7 (x* in closed form)
    tau, g, d, eps = 0.1, 1e-6, 1.0, 0.05
    x = _ratio(g, tau, d, eps)
    b = tradeoff_bound(n=n, g=g, tau=tau, d=d, c=1.0, eps=eps)
    assert b.lead == pytest.approx(2 * (n - 1) / math.pi, rel=1e-15)
    assert b.value == pytest.approx(x * math.sqrt(n * tau * 2 * (n - 1) / math.pi), rel=1e-5)
    assert not b.sharpened


@pytest.mark.parametrize("n, beta", [(2, 1.0), (4, 3.0)])
def test_theorem7_leading_term_sharpened(n, beta):
    # with beta: lead = (n - 1)/vartheta(beta tau), vartheta from the boundary of S by root-finding
    tau, g, d, eps = 0.1, 1e-6, 1.0, 0.05
    b = tradeoff_bound(n=n, g=g, tau=tau, d=d, c=1.0, eps=eps, beta=beta)
    lead = (n - 1) / _vartheta(beta * tau)
    assert b.lead == pytest.approx(lead, rel=1e-12)
    # the sharpened ratio uses min_{s1} f at s2 = beta tau >= f_min: x* only bounded below here
    assert b.ratio >= _ratio(g, tau, d, eps) * (1 - 1e-9)
    assert b.value == pytest.approx(b.ratio * math.sqrt(n * tau * lead), rel=1e-5)
    assert b.sharpened


@pytest.mark.parametrize("g, tau, d, eps", [(0.5, 0.1, 1.0, 0.05), (1.3, 0.2, 2.5, 0.01)])
def test_theorem7_ratio_and_e_c(g, tau, d, eps):
    # x* = sqrt(2) kappa sigma*/d, sigma* = sqrt(f_min/pi) |g| tau^1.5; E^C = (1 - c + c max((c-1)/c, x*))^2
    ratio = _ratio(g, tau, d, eps)
    for c in (1.0, 1.05, 2.0):
        b = tradeoff_bound(n=3, g=g, tau=tau, d=d, c=c, eps=eps)
        assert b.ratio == pytest.approx(ratio, rel=1e-8)
        x = max((c - 1) / c, ratio)
        assert b.e_c == pytest.approx((1 - c + c * x) ** 2, rel=1e-8, abs=1e-300)


def test_theorem7_terms_within_their_bracket_and_tail_closed_form():
    # 2(n-1)/pi (m+1) x*^m <= alpha_m <= B(s_min) (m+1) x*^m; the bracketed tail is sum_{m>M} (m+1) x*^m
    n, tau, g, d, eps = 4, 0.1, 0.8, 1.0, 0.05
    b = tradeoff_bound(n=n, g=g, tau=tau, d=d, c=1.0, eps=eps, m_max=6)
    x = b.ratio
    b_low = 2 * (n - 1) / math.pi
    b_high = 1 / S1_MIN + (n - 2) / _vartheta(S2_MIN)
    assert 1 <= len(b.alphas) <= 6
    for m, alpha in enumerate(b.alphas, start=1):
        base = (m + 1) * x**m
        assert b_low * base * (1 - 1e-9) <= alpha <= b_high * base * (1 + 1e-6)
    big_m = len(b.alphas)
    tail = sum((m + 1) * x**m for m in range(big_m + 1, big_m + 400))
    assert b.tail_low == pytest.approx(b_low * tail, rel=1e-9)
    assert b.tail_high == pytest.approx(b_high * tail, rel=1e-6)
    assert b.value == pytest.approx(math.sqrt(n * tau * b.e_c * (b.lead + sum(b.alphas) + b.tail_low)), rel=1e-12)
    assert b.value_upper == pytest.approx(math.sqrt(n * tau * b.e_c * (b.lead + sum(b.alphas) + b.tail_high)),
                                          rel=1e-12)


# ----------------------------------------------------------------- value at risk (collision)


def _collision_risk_by_definition(sigma, d, c, eps):
    """inf{delta > 0 : P(y < d/(delta + c)) < eps}, y ~ N(d, sigma^2), by scipy's normal quantile.

    P(y < t) < eps iff t < d + sigma q_eps (q_eps = norm.ppf(eps)); with t = d/(delta + c) the set of
    admissible delta is (d/(d + sigma q_eps) - c, inf) when d + sigma q_eps > 0, else empty.
    """
    bound = d + sigma * scipy.stats.norm.ppf(eps)
    if bound <= 0:
        return math.inf
    return max(0.0, d / bound - c)


@pytest.mark.parametrize("eps", [0.01, 0.05, 0.3, 0.5, 0.7])
@pytest.mark.parametrize("c", [1.0, 1.5])
def test_collision_risk_matches_the_definition_on_a_grid(eps, c):
    d = 1.3
    sigmas = np.array([0.0, 0.05, 0.2, 0.35, 0.5, 0.9, 2.0, 10.0])
    expected = np.array([_collision_risk_by_definition(s, d, c, eps) for s in sigmas])
    value = np.asarray(rd.collision_risk(sigmas, d=d, c=c, eps=eps))
    finite = np.isfinite(expected)
    assert np.array_equal(np.isfinite(value), finite)
    np.testing.assert_allclose(value[finite], expected[finite], rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("eps", [0.5, 0.7])
@pytest.mark.parametrize("c", [1.0, 2.0])
def test_collision_thresholds_are_inf_when_kappa_is_not_positive(eps, c):
    # eps >= 1/2: the risk is 0 for every finite sigma, no branch point: (inf, inf), never NaN (c = 1: inf * 0)
    s0, s_inf = (float(x) for x in rd.collision_sigma_thresholds(1.0, c, eps))
    assert s0 == math.inf and s_inf == math.inf
    assert float(rd.collision_risk(3.0, d=1.0, c=c, eps=eps)) == 0.0


@pytest.mark.parametrize("c", [1.0, 1.25, 3.0])
def test_collision_thresholds_closed_form(c):
    # sigma_inf = d / (-q_eps), sigma_0 = sigma_inf (c - 1)/c, q_eps = norm.ppf(eps) (scipy)
    d, eps = 0.8, 0.02
    s_inf = d / -scipy.stats.norm.ppf(eps)
    s0, s_i = (float(x) for x in rd.collision_sigma_thresholds(d, c, eps))
    assert s_i == pytest.approx(s_inf, rel=1e-13)
    assert s0 == pytest.approx(s_inf * (c - 1) / c, rel=1e-13, abs=1e-300)


def test_collision_risk_exactly_zero_at_the_zero_threshold_and_never_zero_below_the_infinite_one():
    # at sigma_0 = d (c - 1)/(c sqrt2 kappa) the definition gives 1/m - c = 0 exactly (m = 1/c): the
    # computed risk must be 0.0, not a rounding residue; a few ulps below sigma_inf = d/(sqrt2 kappa)
    # the margin may round to 0: the risk is then +inf or huge, never the "safe" 0
    for d in (0.3, 0.7, 1.0, 1.3, 2.9):
        for c in (1.1, 1.3, 1.7, 2.3, 3.9):
            for eps in (0.003, 0.01, 0.05, 0.2, 0.37):
                s0, s_inf = (float(x) for x in rd.collision_sigma_thresholds(d, c, eps))
                assert float(rd.collision_risk(s0, d=d, c=c, eps=eps)) == 0.0
                below = np.nextafter(s_inf, 0.0) * np.array([1.0, 1 - 2e-16, 1 - 4e-16])
                risk = np.asarray(rd.collision_risk(below, d=d, c=c, eps=eps))
                assert np.all(risk > 1e12)


# ----------------------------------------------------------------- Theorem 7: where the series stops


def test_theorem7_series_stops_at_the_first_m_whose_tail_is_below_1e_17_of_the_sum():
    # documented rule: alpha_1..alpha_M with M the first m such that n sum_{k>m} (k+1) x*^k < 1e-17 sum alpha;
    # alpha_m is bracketed by [2(n-1)/pi, B(s_min)] (m+1) x*^m, so M is pinned without riskdesign's alphas
    # (x* ~ 1.5e-7 here: consecutive tails differ by a factor ~1e7, far more than the bracket's width)
    n, tau, g, d, eps = 3, 0.1, 1e-6, 1.0, 0.05
    x = _ratio(g, tau, d, eps)
    b_low, b_high = 2 * (n - 1) / math.pi, 1 / S1_MIN + (n - 2) / _vartheta(S2_MIN)

    def tail(big_m):
        return math.fsum((m + 1) * x**m for m in range(big_m + 1, big_m + 60))

    def head(big_m):
        return math.fsum((m + 1) * x**m for m in range(1, big_m + 1))

    expected = next(m for m in range(1, 61) if n * tail(m) < 1e-17 * b_low * head(m))
    assert n * tail(expected - 1) >= 1e-17 * b_high * head(expected - 1)  # the bracket cannot move M
    b = tradeoff_bound(n=n, g=g, tau=tau, d=d, c=1.0, eps=eps)
    assert len(b.alphas) == expected == 3


def _tail_sum(x, big_m):
    """sum_{m>M} (m+1) x^m by direct summation (x < 0.2 here: 80 terms are below 1e-50 of the first)."""
    return math.fsum((m + 1) * x**m for m in range(big_m + 1, big_m + 80))


def test_theorem7_series_uses_every_term_when_the_tail_stays_large():
    # n sum_{m>M}(m+1)x*^m >= 1e-17 B(s_min) sum_{m<=M}(m+1)x*^m for M <= 6 at x* ~ 0.12: no early stop
    n, tau, g, d, eps = 4, 0.1, 0.8, 1.0, 0.05
    x = _ratio(g, tau, d, eps)
    b_high = 1 / S1_MIN + (n - 2) / _vartheta(S2_MIN)
    for m_max in (1, 3, 6):
        assert n * _tail_sum(x, m_max) >= 1e-17 * b_high * math.fsum((m + 1) * x**m for m in range(1, m_max + 1))
        b = tradeoff_bound(n=n, g=g, tau=tau, d=d, c=1.0, eps=eps, m_max=m_max)
        assert len(b.alphas) == m_max
        assert b.tail_low == pytest.approx(2 * (n - 1) / math.pi * _tail_sum(x, m_max), rel=1e-9)


@pytest.mark.parametrize("n, beta", [(3, 1.0), (5, 2.5)])
def test_theorem7_sharpened_tail_uses_the_sharpened_lower_constant(n, beta):
    # with beta the lower bracket constant is (n-1)/vartheta(beta tau) (vartheta by root-finding), not 2(n-1)/pi:
    # tail_low = (n-1)/vartheta(beta tau) sum_{m>M}(m+1)x^m at the sharpened ratio x
    tau, g, d, eps = 0.1, 0.5, 1.0, 0.05
    b = tradeoff_bound(n=n, g=g, tau=tau, d=d, c=1.0, eps=eps, beta=beta, m_max=3)
    assert b.sharpened and len(b.alphas) == 3 and 0 < b.ratio < 0.2
    b_low = (n - 1) / _vartheta(beta * tau)
    assert b.tail_low == pytest.approx(b_low * _tail_sum(b.ratio, 3), rel=1e-9)
    assert b.value == pytest.approx(math.sqrt(n * tau * b.e_c * (b_low + sum(b.alphas) + b.tail_low)), rel=1e-12)


@pytest.mark.parametrize("eps", [0.5, 0.7, 0.999])
@pytest.mark.parametrize("beta", [None, 2.0])
def test_theorem7_no_bound_when_eps_is_at_least_one_half(eps, beta):
    # documented: eps >= 1/2 gives kappa_eps <= 0, the risk is 0 for every sigma and the bound is the zero tuple
    b = tradeoff_bound(n=4, g=0.5, tau=0.1, d=1.0, c=1.5, eps=eps, beta=beta, m_max=3)
    assert (b.value, b.value_upper, b.e_c, b.alphas, b.ratio, b.lead, b.tail_low, b.tail_high) == \
        (0.0, 0.0, 0.0, (), 0.0, 0.0, 0.0, 0.0)
    assert b.sharpened == (beta is not None)


def test_collision_risk_is_infinite_at_the_returned_infinite_threshold_and_non_negative_above_zero_one():
    # documented: at the thresholds returned by collision_sigma_thresholds the risk is exactly 0 / +inf despite
    # rounding of the margin 1 - sqrt2 kappa sigma/d; one or two ulps above sigma_0 the definition gives
    # 1/m - c in [0, 1e-15): the computed risk must be >= 0 and that small, although the rounded 1/m - c is a
    # negative residue (-2e-16) for about 1 % of the (d, c, eps) drawn here
    rng = np.random.default_rng(16)
    d, c, eps = rng.uniform(0.1, 5.0, 20000), rng.uniform(1.0001, 5.0, 20000), rng.uniform(0.001, 0.45, 20000)
    s0, s_inf = (np.asarray(x) for x in rd.collision_sigma_thresholds(d, c, eps))
    assert np.all(np.asarray(rd.collision_risk(s_inf, d=d, c=c, eps=eps)) == np.inf)
    for ulps in (1, 2):
        above = s0 * (1 + ulps * 2.2e-16)
        risk = np.asarray(rd.collision_risk(above, d=d, c=c, eps=eps))
        expected = np.maximum(0.0, d / (d + above * scipy.stats.norm.ppf(eps)) - c)  # the definition, scipy
        assert np.all(risk >= 0.0)
        np.testing.assert_allclose(risk, expected, rtol=0, atol=1e-13)


def test_theorem7_bound_is_infinite_when_the_ratio_is_exactly_one():
    # documented: value = inf when x* >= 1 (sum (m+1) x*^m diverges at x* = 1 already); g below was found by
    # bisection on g (tau = 1, d = 1e6: x* is linear in g) so that the computed x* is exactly 1.0
    g0 = 213564.07544713654
    for g in (g0, *np.nextafter(g0, [0.0, np.inf])):
        b = tradeoff_bound(n=3, g=float(g), tau=1.0, d=1e6, c=1.0, eps=0.05, m_max=1)
        if b.ratio == 1.0:
            break
    else:  # pragma: no cover - only if the rounding of x* changes: redo the bisection, never skip
        raise AssertionError("no g near g0 gives x* = 1.0 exactly: find g0 again by bisection on g")
    assert (b.value, b.value_upper, b.tail_low, b.tail_high, b.alphas) == (math.inf, math.inf, math.inf, math.inf, ())


# ----------------------------------------------------------------- hard limits (Lemma 2, Theorems 5 and 6)


def _grad_f_by_quadrature(s1, s2, periods=100):
    """(df/ds1, df/ds2) from eq: functionf differentiated under the integral, by scipy quad.

    f = int_R dr / D with D = a^2 + r^2 b^2, a = s1 s2 - r^2 cos r, b = s1 - r sin r, so
    df/ds = -2 int_0^inf dD/ds / D^2 dr (even integrand).  Eight subintervals in the first period (the
    peak), then one per period of the oscillation; the integrands are O(r^-5) and their tail past
    2 pi * 100 is below 1e-14.  Agrees with jax.grad of the exact-Lyapunov f to ~6e-14.
    """
    def denominator(r):
        a = s1 * s2 - r * r * math.cos(r)
        b = s1 - r * math.sin(r)
        return a, b, a * a + r * r * b * b

    def d_s1(r):
        a, b, big_d = denominator(r)
        return -(2 * s2 * a + 2 * r * r * b) / big_d**2

    def d_s2(r):
        a, _, big_d = denominator(r)
        return -2 * s1 * a / big_d**2

    edges = np.r_[np.linspace(0, 2 * math.pi, 9)[:-1], 2 * math.pi * np.arange(1, periods + 1)]
    return [2 * sum(scipy.integrate.quad(g, lo, hi, epsabs=1e-15, epsrel=1e-13, limit=200)[0]
                    for lo, hi in zip(edges[:-1], edges[1:])) for g in (d_s1, d_s2)]


def test_hard_limit_f_min_argmin_is_stationary_to_1e_12_by_quadrature():
    # documented: Newton until max|grad_(u,v) log f| < 1e-12 (reached 5e-16), so |grad_s f| ~ 1e-14 at the
    # returned argmin (the quadrature here agrees to ~1e-13).  A Newton step of the wrong length stops one
    # step later at |grad_(u,v)| ~ 9e-13, i.e. |grad_s f| ~ 1e-10; the bare BFGS point has 4e-10.
    value, s1, s2 = f_min()
    assert value == pytest.approx(F_MIN, abs=1e-9) and (s1, s2) == pytest.approx((S1_MIN, S2_MIN), abs=1e-7)
    grad = _grad_f_by_quadrature(s1, s2)
    assert max(abs(g) for g in grad) < 1e-12, grad


@pytest.mark.parametrize("d, eps", [(2.5, 0.2), (1.0, 0.3), (0.4, 0.45)])
def test_inevitability_threshold_closed_form_where_kappa_is_below_one(d, eps):
    # d/(K kappa), K = sqrt(2 f_min/pi), for 0 < kappa < 1 (the docs' eps = 0.05 has kappa = 1.16)
    kap = _kappa(eps)
    assert 0 < kap < 1
    expected = d / (math.sqrt(2 * F_MIN / math.pi) * kap)
    assert float(inevitability_threshold(d, eps)) == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize("eps", [0.5, 0.7])
def test_inevitability_threshold_is_infinite_and_flat_in_d_where_kappa_is_not_positive(eps):
    # kappa <= 0 (kappa(0.5) = 0 exactly): +inf for every d, so d/dd is 0 -- not inf (d/(K * 0)) nor
    # NaN (0 * inf from a zero substitute for kappa in the masked branch)
    assert float(inevitability_threshold(1.7, eps)) == math.inf
    assert float(jax.grad(inevitability_threshold)(1.7, eps)) == 0.0


def test_inevitability_threshold_traced_nan_eps_gives_nan():
    # documented: a traced NaN gives NaN, not inf (kappa(NaN) > 0 is False)
    assert math.isnan(float(jax.jit(inevitability_threshold)(1.0, math.nan)))
    assert math.isnan(float(jax.jit(inevitability_threshold)(math.nan, 0.05)))


def test_optimal_design_two_vehicles():
    # n = 2 is accepted: one edge k = s1/(2 tau), beta = s2/tau at the argmin of f
    tau = 0.25
    design = optimal_design(2, tau)
    assert design.k == pytest.approx(S1_MIN / (2 * tau), rel=1e-7)
    assert design.beta == pytest.approx(S2_MIN / tau, rel=1e-6)
    np.testing.assert_allclose(np.asarray(design.weights), [[0.0, design.k], [design.k, 0.0]], rtol=1e-15)


def test_xi_lower_bound_two_vehicles():
    # n(n-1) tau / vartheta(beta tau) at n = 2, vartheta by root-finding on the boundary of S
    tau, beta = 0.3, 1.0
    assert float(xi_lower_bound(2, tau, beta)) == pytest.approx(2 * tau / _vartheta(beta * tau), rel=1e-12)


@pytest.mark.parametrize("tau, beta", [(0.4, 2.0), (0.1, 9.5)])
def test_xi_lower_bound_closed_form_where_vartheta_is_below_one(tau, beta):
    # beta tau = 0.8, 0.95: vartheta < 1, so dividing by 1 instead of vartheta would give a smaller (still
    # valid, hence unnoticed by Theorem 6's inequality) bound
    theta = _vartheta(beta * tau)
    assert 0 < theta < 1
    assert float(xi_lower_bound(5, tau, beta)) == pytest.approx(20 * tau / theta, rel=1e-12)


@pytest.mark.parametrize("beta", [1 / 0.3, 5.0])
def test_xi_lower_bound_is_infinite_and_flat_where_no_graph_is_stable(beta):
    # beta tau >= 1: vartheta = 0 and the bound is +inf for every tau, beta nearby, so both derivatives are
    # 0 (not NaN: the masked branch must not divide by vartheta = 0)
    tau = 0.3
    assert float(xi_lower_bound(4, tau, beta)) == math.inf
    assert float(jax.grad(lambda t: xi_lower_bound(4, t, beta))(tau)) == 0.0
    assert float(jax.grad(lambda b: xi_lower_bound(4, tau, b))(beta)) == 0.0


def test_xi_infimum_two_vehicles_and_n_below_two():
    # 2 n (n-1) tau / pi = 4 tau / pi at n = 2; n = 1 has no effective resistance
    assert float(xi_infimum(2, 0.3)) == pytest.approx(4 * 0.3 / math.pi, rel=1e-15)
    with pytest.raises(InvalidArgumentError, match="n: expected an integer >= 2"):
        xi_infimum(1, 0.3)


# ----------------------------------------------------------------- f_m minimisation (Theorem 7's f_m)
# References: f by scipy quad of its definition (below), the boundary of S by brentq (_vartheta above), and
# argmins found by Nelder-Mead / bounded Brent / brentq on that quadrature (never riskdesign's f).

def _f_by_quadrature(s1, s2, periods=100):
    """f = int_R dr / ((s1 s2 - r^2 cos r)^2 + r^2 (s1 - r sin r)^2), even integrand, by scipy quad.

    Eight subintervals in the first period (the peak), then one per period; past R = 2 pi * periods the
    integrand is r^-4 (1 + 2 s1 sin(r)/r + O(r^-2)), so the tail is 1/(3 R^3) to ~1e-15 relative.
    """
    def integrand(r):
        a = s1 * s2 - r * r * math.cos(r)
        b = s1 - r * math.sin(r)
        return 1.0 / (a * a + r * r * b * b)

    edges = np.r_[np.linspace(0, 2 * math.pi, 9)[:-1], 2 * math.pi * np.arange(1, periods + 1)]
    head = sum(scipy.integrate.quad(integrand, lo, hi, epsabs=0, epsrel=1e-13, limit=200)[0]
               for lo, hi in zip(edges[:-1], edges[1:]))
    return 2 * (head + 1 / (3 * edges[-1] ** 3))


def _sigmoid(x):
    return 1 / (1 + math.exp(-x))


def _logit(p):
    return math.log(p / (1 - p))


def _s_of_uv(u, v, s2_fixed=0.0):
    """The documented coordinates: s2 = sigmoid(u) (or fixed), s1 = vartheta(s2) sigmoid(v)."""
    s2 = s2_fixed if s2_fixed > 0 else _sigmoid(u)
    return _vartheta(s2) * _sigmoid(v), s2


def _log_objective_by_quadrature(s1, s2, n, power):
    """log f + power log B_2, B_2 = 1/s1 + (n - 2)/vartheta(s2)."""
    return math.log(_f_by_quadrature(s1, s2)) + power * math.log(1 / s1 + (n - 2) / _vartheta(s2))


@pytest.mark.parametrize("s1, s2", [(0.5, 0.3), (1.2, 0.1), (0.05, 0.9)])
def test_f_m_start_is_the_logit_of_s2_and_of_s1_over_vartheta(s1, s2):
    from riskdesign.risk.limits import _start
    expected = [_logit(s2), _logit(s1 / _vartheta(s2))]
    assert np.asarray(_start(s1, s2)) == pytest.approx(expected, rel=1e-12, abs=1e-13)


@pytest.mark.parametrize("u, v, s2_fixed", [(-1.5, 0.8, 0.0), (0.4, -2.0, 0.0), (-1.5, 0.8, 0.3), (2.0, 1.5, 0.05)])
def test_f_m_coordinates_to_s_by_brentq(u, v, s2_fixed):
    from riskdesign.risk.limits import _to_s
    s1, s2 = _to_s(jax.numpy.asarray([u, v]), s2_fixed)
    assert (float(s1), float(s2)) == pytest.approx(_s_of_uv(u, v, s2_fixed), rel=1e-13)


@pytest.mark.parametrize("n, power, s2_fixed", [(3.0, 0.7, 0.0), (5.0, 2.0, 0.3), (2.0, 0.0, 0.0)])
def test_f_m_log_objective_by_quadrature(n, power, s2_fixed):
    from riskdesign.risk.limits import _log_objective
    u, v = -1.5, 0.8
    value = float(_log_objective(jax.numpy.asarray([u, v]), n, power, s2_fixed))
    expected = _log_objective_by_quadrature(*_s_of_uv(u, v, s2_fixed), n, power)
    assert value == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("s2_fixed", [0.0, 0.3])
def test_f_m_grad_uv_of_log_f_by_central_differences_of_quadrature(s2_fixed):
    # _grad_uv (f_min's Newton gradient) is the (u, v)-gradient of log f (power 0); central differences
    # with h = 1e-4 of the quadrature are good to ~1e-8 here (rounding 1e-13/h, truncation h^2)
    from riskdesign.risk.limits import _grad_uv
    u, v, h = -1.5, 0.8, 1e-4

    def log_f(uu, vv):
        return math.log(_f_by_quadrature(*_s_of_uv(uu, vv, s2_fixed)))

    expected = [(log_f(u + h, v) - log_f(u - h, v)) / (2 * h), (log_f(u, v + h) - log_f(u, v - h)) / (2 * h)]
    assert np.asarray(_grad_uv(np.array([u, v]), s2_fixed)) == pytest.approx(expected, abs=1e-7)


# (n, m, s2, argmin s1, argmin s2): argmins of log f + (2/m) log B_2 by Nelder-Mead (xatol 1e-11) on the
# quadrature above in the (u, v) coordinates, or by bounded Brent in s1 at a fixed s2 (2026-12-18); the value
# is second-order in the argmin's error, so the quadrature at these points is the minimum to ~1e-15.
F_M_REFERENCES = [
    (3, 1, None, 1.2476142608750693, 0.15654501171360063),  # value 60.404509200568825
    (3, 2, None, 1.1921610320467528, 0.18171002211758283),  # 39.992074324681674
    (3, 3, None, 1.1688274268355512, 0.1921992479335465),  # 34.5843907000436 (warm start from m = 2)
    (2, 1, None, 1.2883001177375553, 0.14805664161758786),  # 17.284049986241087 (n = 2: B_2 = 1/s1)
    (3, 1, 0.3, 1.0869705146097755, 0.3),  # 78.54081908910766
    (3, 3, 0.3, 1.044442108279611, 0.3),  # 38.87837048666811
    (3, 1, 0.7, 0.5695965900890886, 0.7),  # 1478.021521329806 (argmin s1 small: 0.6/s1 > vartheta(0.7))
    (3, 1, 0.9, 0.2137470382600449, 0.9),  # 200339.8782980816 (vartheta(0.9) = 0.28 < 1/sqrt(2): 0.5/vartheta > vartheta)
]


@pytest.mark.parametrize("n, m, s2, s1_ref, s2_ref", F_M_REFERENCES)
def test_f_m_value_is_the_minimum_by_quadrature(n, m, s2, s1_ref, s2_ref):
    from riskdesign.risk.limits import f_m
    expected = math.exp(_log_objective_by_quadrature(s1_ref, s2_ref, n, 2 / m))
    assert f_m(n, m, s2=s2) == pytest.approx(expected, rel=1e-12)


def test_f_m_fixed_s2_start_is_the_argmin_of_f_over_s1_by_root_finding():
    # _f_min_at(s2) = argmin_{s1} f(s1, s2) (the cold start of f_m at a fixed s2; f_min's argmin for s2 = 0).
    # Reference: brentq on df/ds1 by quadrature (_grad_f_by_quadrature above): s1 = 1.0147142010046442 at
    # s2 = 0.3; the BFGS point (gtol 1e-11 in (u, v)) is within 2e-10 of it.
    from riskdesign.risk.limits import _f_min_at
    s1, s2 = _f_min_at(0.3)
    assert (s1, s2) == pytest.approx((1.0147142010046442, 0.3), rel=1e-9)
    assert _f_min_at(0.0) == pytest.approx((S1_MIN, S2_MIN), abs=1e-7)


def test_f_m_rejects_n_below_two_and_m_below_one():
    from riskdesign.risk.limits import f_m
    with pytest.raises(InvalidArgumentError, match="n: expected an integer >= 2"):
        f_m(1, 1)
    with pytest.raises(InvalidArgumentError, match="m: expected an integer >= 1"):
        f_m(3, 0)
