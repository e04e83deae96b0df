"""Strength tests of riskdesign.risk.joint (issue 16: mutation testing).

Each test checks a value against an independent reference: scipy's normal cdf and
quantile in the closed forms of the single-gap probabilities and risks, the
Boole-Frechet inequalities written from their definitions and solved by brentq in
delta, and the exact probability of a joint event for equicorrelated Gaussian gaps,
a one-dimensional integral (the gaps are independent given the common factor)
computed by Gauss-Legendre quadrature.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.optimize
from scipy.stats import norm

import riskdesign as rd

EPS = 0.05
FAST = dict(n_points=2, n_randomizations=2, seed=0)  # exact for independent gaps (no shift)
RQMC = dict(n_points=1024, n_randomizations=8, seed=5)
COL = dict(event="collision", d=1.3, c=1.2)  # d != 1 and (a - 1) d != 1: a factor d cannot hide
DET = dict(event="detachment", d=0.8, a=2.2, h=1.5)
KINDS = ("union", "intersection", "intersection_of_unions", "union_of_intersections")


# ----------------------------------------------------------------------------- references
def _limit(spec, delta):
    """L with alarm <=> s (y - d) < L, s = +1 (collision, y < d/(delta + c)) or -1 (detachment, y > ad - 1/(delta + h))."""
    delta = np.asarray(delta, dtype=float)
    with np.errstate(divide="ignore"):
        if spec["event"] == "collision":
            return np.where(np.isinf(delta), 0.0, spec["d"] / (delta + spec["c"])) - spec["d"]
        return spec["d"] - spec["a"] * spec["d"] + np.where(np.isinf(delta), 0.0, 1.0 / (delta + spec["h"]))


def _marginal(sigma, delta, spec):
    return norm.cdf(_limit(spec, delta) / np.asarray(sigma, dtype=float))


def _single_risk(sigma, spec, eps):
    """inf{delta >= 0 : P(alarm) < eps} in closed form: the alarm limit must fall below norm.ppf(eps) sigma."""
    z = norm.isf(eps)
    if spec["event"] == "collision":  # d/(delta + c) < d - z sigma
        margin = spec["d"] - z * sigma
        return math.inf if margin <= 0 else max(0.0, spec["d"] / margin - spec["c"])
    margin = (spec["a"] - 1) * spec["d"] - z * sigma  # 1/(delta + h) < (a - 1) d - z sigma
    return math.inf if margin <= 0 else max(0.0, 1.0 / margin - spec["h"])


def _event(p, kind, groups):
    """P(event) for independent alarms with probabilities p (last axis)."""
    if kind == "union":
        return 1 - np.prod(1 - p, axis=-1)
    if kind == "intersection":
        return np.prod(p, axis=-1)
    per_group = [(1 - np.prod(1 - p[..., g], axis=-1)) if kind == "intersection_of_unions" else np.prod(p[..., g], axis=-1)
                 for g in groups]
    if kind == "intersection_of_unions":
        return np.prod(per_group, axis=0)
    return 1 - np.prod([1 - x for x in per_group], axis=0)


def _equicorrelated(sigma, rho):
    sigma = np.asarray(sigma, dtype=float)
    return np.outer(sigma, sigma) * (rho + (1 - rho) * np.eye(sigma.size))


#: Gauss-Legendre nodes on [-12, 12] in four panels (phi(12) ~ 1e-32); agrees with adaptive
#: scipy.integrate.quad (epsrel 1e-13) to 2e-15 on these integrands, 300 times faster
_PANELS = [(-12.0, -4.0), (-4.0, 0.0), (0.0, 4.0), (4.0, 12.0)]
_X, _W = np.polynomial.legendre.leggauss(200)
_T = np.concatenate([a + (b - a) * (_X + 1) / 2 for a, b in _PANELS])
_WT = np.concatenate([(b - a) / 2 * _W for a, b in _PANELS]) * norm.pdf(_T)


def _exact_equicorrelated(sigma, rho, limits, kind, groups=None):
    """P(event) for z_i = sigma_i (sqrt(rho) t + sqrt(1 - rho) w_i): given t the alarms z_i < L_i are independent."""
    sigma, limits = np.asarray(sigma, dtype=float), np.asarray(limits, dtype=float)
    p = norm.cdf((limits / sigma - math.sqrt(rho) * _T[:, None]) / math.sqrt(1 - rho))
    return float(np.sum(_WT * _event(p, kind, groups)))


def _root_in_delta(prob, eps):
    """inf{delta >= 0 : prob(delta) < eps} for prob non-increasing in delta (brentq on the definition)."""
    if prob(0.0) <= eps:
        return 0.0
    if prob(math.inf) >= eps:
        return math.inf
    hi = 1.0
    while prob(hi) >= eps:
        hi *= 2.0
    return scipy.optimize.brentq(lambda x: prob(x) - eps, 0.0, hi, xtol=1e-15, rtol=1e-15, maxiter=500)


def _boole_frechet(p, kind, groups):
    """(lower, upper) bounds on P(event) from marginals p, written from the Boole and Frechet inequalities."""
    q = p.size
    if kind == "union":
        return max(p), min(1.0, p.sum())
    if kind == "intersection":
        return max(0.0, p.sum() - (q - 1)), min(p)
    if kind == "union_of_intersections":
        return max(max(0.0, p[g].sum() - (len(g) - 1)) for g in groups), min(1.0, sum(min(p[g]) for g in groups))
    return max(0.0, sum(max(p[g]) for g in groups) - (len(groups) - 1)), min(min(1.0, p[g].sum()) for g in groups)


# ----------------------------------------------------------------------------- independent gaps: exact
@pytest.mark.parametrize("spec", [COL, DET], ids=["C", "D"])
@pytest.mark.parametrize("kind", ["union", "intersection"])
def test_independent_gaps_per_pair_levels_exact(spec, kind):
    # per-pair levels including 0 and inf: Genz is exact for a diagonal covariance
    sigma = np.array([0.3, 0.55, 0.4, 0.45])
    delta = np.array([0.0, 0.7, np.inf, 2.5])
    p = rd.joint_probability(np.diag(sigma**2), delta, kind=kind, **spec, **FAST)
    exact = _event(_marginal(sigma, delta, spec), kind, None)
    assert p.value == pytest.approx(exact, rel=1e-13, abs=1e-300)
    assert p.error <= 1e-15 and p.method == "genz-rqmc" and p.n_samples == 4


def test_one_gap_is_its_marginal():
    for spec in (COL, DET):
        for kind in KINDS:
            partition = [[0]] if "_of_" in kind else None
            p = rd.joint_probability([[0.16]], 0.3, kind=kind, partition=partition, **spec, **FAST)
            assert p.value == pytest.approx(float(_marginal(0.4, 0.3, spec)), rel=1e-14), (spec, kind)


def test_underflowing_first_conditional_gives_zero_not_nan():
    # the largest-variance gap has P(alarm) = 0 in float64: its quantile is clipped, the product is exactly 0
    sigma = np.array([0.02, 0.01])
    p = rd.joint_probability(np.diag(sigma**2), np.inf, kind="intersection", **COL, **FAST)
    assert p.value == 0.0 and p.error == 0.0


@pytest.mark.parametrize("spec", [COL, DET], ids=["C", "D"])
def test_partitions_equal_to_union_or_intersection_use_genz_exactly(spec):
    sigma = np.array([0.3, 0.5, 0.4])
    cov, delta = np.diag(sigma**2), 0.6
    p = _marginal(sigma, delta, spec)
    cases = [("intersection_of_unions", [[0], [1], [2]], "intersection"),
             ("union_of_intersections", [[0], [1], [2]], "union"),
             ("intersection_of_unions", [[0, 1, 2]], "union"),
             ("union_of_intersections", [[2, 0, 1]], "intersection")]
    for kind, partition, same in cases:
        r = rd.joint_probability(cov, delta, kind=kind, partition=partition, **spec, **FAST)
        assert r.method == "genz-rqmc" and r.value == pytest.approx(_event(p, same, None), rel=1e-13), (kind, partition)


@pytest.mark.parametrize("spec", [COL, DET], ids=["C", "D"])
@pytest.mark.parametrize("kind, eps", [("union", 0.05), ("intersection", 0.002)])
def test_independent_gaps_joint_risk_is_the_root_of_the_product(spec, kind, eps):
    sigma = np.array([0.3, 0.5, 0.4])
    r = rd.joint_risk(np.diag(sigma**2), eps=eps, kind=kind, **spec, **FAST)
    reference = _root_in_delta(lambda dl: float(_event(_marginal(sigma, dl, spec), kind, None)), eps)
    assert 0 < reference < math.inf
    assert r.value == pytest.approx(reference, rel=1e-10)
    assert r.error == 0.0 and r.n_samples == 4


@pytest.mark.parametrize("spec", [COL, DET], ids=["C", "D"])
def test_joint_risk_zero_and_infinite_branches(spec):
    sigma = np.array([0.3, 0.5])
    big = rd.joint_risk(np.diag((10 * sigma) ** 2), eps=EPS, kind="union", **spec, **FAST)
    assert big.value == math.inf and big.error == 0.0
    # detachment risk is 0 when 1/h already leaves the margin: P(alarm at delta = 0) <= eps
    small = rd.joint_risk(np.diag((0.01 * sigma) ** 2), eps=EPS, kind="union", **spec, **FAST)
    assert small.value == 0.0 and small.error == 0.0


# ----------------------------------------------------------------------------- correlated gaps: 1-d quadrature
@pytest.mark.parametrize("spec", [COL, DET], ids=["C", "D"])
@pytest.mark.parametrize("kind", ["union", "intersection"])
def test_genz_equicorrelated_matches_quadrature(spec, kind):
    sigma, rho = np.array([0.35, 0.5, 0.3, 0.45]), 0.6   # unsorted variances: the reordering is used
    delta = np.array([0.2, 0.9, 0.4, 0.1])
    p = rd.joint_probability(_equicorrelated(sigma, rho), delta, kind=kind, **spec, **RQMC)
    exact = _exact_equicorrelated(sigma, rho, _limit(spec, delta), kind)
    assert 0.0 < p.error < 2e-4
    assert abs(p.value - exact) <= 5 * p.error + 1e-12, (p, exact)


def test_genz_bivariate_is_accurate_and_error_is_plausible():
    # two gaps: a one-dimensional smooth RQMC integral, error far below 1e-5
    sigma, rho, spec = np.array([0.3, 0.5]), 0.8, COL
    p = rd.joint_probability(_equicorrelated(sigma, rho), 0.3, kind="intersection", **spec, **RQMC)
    exact = _exact_equicorrelated(sigma, rho, _limit(spec, [0.3, 0.3]), "intersection")
    assert abs(p.value - exact) <= 5 * p.error + 1e-12 and 0 < p.error < 1e-5


@pytest.mark.parametrize("spec", [COL, DET], ids=["C", "D"])
def test_perfectly_correlated_unequal_sigmas(spec):
    # rank 1: the second pivot is 0, its conditional is an indicator; P(all) = P(z1 < min(L_i/sigma_i) sigma1)
    sigma = np.array([0.3, 0.5])
    cov = np.outer(sigma, sigma)
    delta = 0.4
    lim = _limit(spec, [delta, delta]) / sigma
    p_all = rd.joint_probability(cov, delta, kind="intersection", **spec, **RQMC)
    p_any = rd.joint_probability(cov, delta, kind="union", **spec, **RQMC)
    assert abs(p_all.value - norm.cdf(lim.min())) <= 5 * p_all.error + 2.0 / 1024
    assert abs(p_any.value - norm.cdf(lim.max())) <= 5 * p_any.error + 2.0 / 1024


@pytest.mark.parametrize("spec", [COL, DET], ids=["C", "D"])
@pytest.mark.parametrize("kind, partition", [("intersection_of_unions", [[0, 2], [1, 3]]),
                                             ("union_of_intersections", [[3, 0], [1, 2]])])
def test_indicator_estimator_equicorrelated_matches_quadrature(spec, kind, partition):
    sigma, rho = np.array([0.35, 0.5, 0.3, 0.45]), 0.5
    delta = np.array([0.0, 0.2, 0.1, 0.05])
    p = rd.joint_probability(_equicorrelated(sigma, rho), delta, kind=kind, partition=partition, **spec, **RQMC)
    exact = _exact_equicorrelated(sigma, rho, _limit(spec, delta), kind, partition)
    assert p.method == "indicator-rqmc" and p.n_samples == 1024 * 8 and 0 < p.error < 0.01
    assert 0.05 < exact < 0.95 and abs(p.value - exact) <= 5 * p.error, (p, exact)


@pytest.mark.parametrize("spec", [COL, DET], ids=["C", "D"])
def test_joint_risk_correlated_is_the_root_of_the_quadrature(spec):
    sigma, rho = np.array([0.3, 0.45, 0.4]), 0.5
    cov = _equicorrelated(sigma, rho)
    r = rd.joint_risk(cov, eps=EPS, kind="union", **spec, **RQMC)
    reference = _root_in_delta(lambda dl: _exact_equicorrelated(sigma, rho, _limit(spec, [dl] * 3), "union"), EPS)
    assert 0 < r.error < 1e-3 * reference
    assert abs(r.value - reference) <= 5 * r.error, (r, reference)


# ----------------------------------------------------------------------------- Theorem 4: bounds and boxes
@pytest.mark.parametrize("spec", [COL, DET], ids=["C", "D"])
@pytest.mark.parametrize("kind, partition", [("union", None), ("intersection", None),
                                             ("intersection_of_unions", [[0, 2], [1, 3, 4]]),
                                             ("union_of_intersections", [[4, 0], [1], [2, 3]])])
def test_risk_bounds_are_the_roots_of_the_boole_frechet_bounds(spec, kind, partition):
    sigma = np.array([0.3, 0.5, 0.4, 0.35, 0.45])
    b = rd.joint_risk_bounds(sigma, eps=EPS, kind=kind, partition=partition, **spec)
    lower = _root_in_delta(lambda dl: _boole_frechet(_marginal(sigma, dl, spec), kind, partition)[0], EPS)
    upper = _root_in_delta(lambda dl: _boole_frechet(_marginal(sigma, dl, spec), kind, partition)[1], EPS)
    assert b.lower == pytest.approx(lower, rel=1e-10, abs=1e-14)
    assert b.upper == pytest.approx(upper, rel=1e-10, abs=1e-14)
    groups = partition or ([[i] for i in range(5)] if kind == "union" else [list(range(5))])
    if kind != "intersection_of_unions":  # a union of intersections (union: singletons; intersection: one group)
        bonf = max(min(_single_risk(sigma[i], spec, EPS / len(groups)) for i in g) for g in groups)
    else:
        bonf = min(max(_single_risk(sigma[i], spec, EPS / len(g)) for i in g) for g in groups)
    assert b.bonferroni == pytest.approx(bonf, rel=1e-12)
    assert (b.kind, b.event) == (kind, spec["event"])


@pytest.mark.parametrize("kind, partition", [("intersection", None), ("intersection_of_unions", [[0, 2], [1, 3]]),
                                             ("union_of_intersections", [[0, 1], [2, 3]])])
def test_frechet_lower_bounds_positive_for_detachment_at_a_equal_one(kind, partition):
    # a = 1: the detachment zone contains the mean, every marginal is near 1 at small sigma (1/2 at delta = inf),
    # so the Frechet lower bounds (sums minus counts) are positive and their roots finite
    spec = dict(event="detachment", d=1.3, a=1.0, h=1.0)
    sigma = np.array([0.02, 0.03, 0.025, 0.035])
    b = rd.joint_risk_bounds(sigma, eps=EPS, kind=kind, partition=partition, **spec)
    lower = _root_in_delta(lambda dl: _boole_frechet(_marginal(sigma, dl, spec), kind, partition)[0], EPS)
    upper = _root_in_delta(lambda dl: _boole_frechet(_marginal(sigma, dl, spec), kind, partition)[1], EPS)
    assert 0 < lower < math.inf
    assert b.lower == pytest.approx(lower, rel=1e-10) and b.upper == pytest.approx(upper, rel=1e-10)


def test_detachment_offset_below_one():
    # h < 1: x = 1/(delta + h) runs over [0, 1/h] with 1/h > h; risks in (0, 1/h - h) need the whole interval
    h = 0.5
    spec = dict(event="detachment", d=0.8, a=2.2, h=h)
    sigma = np.array([0.15, 0.12, 0.1])
    b = rd.joint_risk_bounds(sigma, eps=EPS, kind="union", **spec)
    lower = _root_in_delta(lambda dl: _boole_frechet(_marginal(sigma, dl, spec), "union", None)[0], EPS)
    upper = _root_in_delta(lambda dl: _boole_frechet(_marginal(sigma, dl, spec), "union", None)[1], EPS)
    assert 0 < lower < upper < 1 / h - h
    assert b.lower == pytest.approx(lower, rel=1e-10) and b.upper == pytest.approx(upper, rel=1e-10)
    r = rd.joint_risk(np.diag(sigma**2), eps=EPS, kind="union", **spec, **FAST)
    exact = _root_in_delta(lambda dl: float(_event(_marginal(sigma, dl, spec), "union", None)), EPS)
    assert r.value == pytest.approx(exact, rel=1e-10)


def test_risk_bounds_zero_and_infinite():
    tiny = rd.joint_risk_bounds([1e-3, 2e-3], eps=EPS, kind="union", **COL)
    assert (tiny.lower, tiny.upper, tiny.bonferroni) == (0.0, 0.0, 0.0)
    huge = rd.joint_risk_bounds([5.0, 6.0], eps=EPS, kind="intersection", **COL)
    # Frechet's lower bound of P(all) is 0 for collision (every p_i <= 1/2): lower risk 0
    assert (huge.lower, huge.upper, huge.bonferroni) == (0.0, math.inf, math.inf)


@pytest.mark.parametrize("spec", [COL, DET], ids=["C", "D"])
def test_boxes_are_the_single_risks(spec):
    sigma = np.array([0.3, 0.5, 0.4])
    lo, up = rd.intersection_box(sigma, eps=EPS, **spec)
    np.testing.assert_array_equal(lo, 0.0)
    np.testing.assert_allclose(up, [_single_risk(s, spec, EPS) for s in sigma], rtol=1e-12)
    lo, up = rd.union_box(sigma, eps=EPS, **spec)
    np.testing.assert_allclose(lo, [_single_risk(s, spec, EPS) for s in sigma], rtol=1e-12)
    np.testing.assert_allclose(up, [_single_risk(s, spec, EPS / 3) for s in sigma], rtol=1e-12)
    split = np.array([0.01, 0.015, 0.025])
    lo, up = rd.union_box(sigma, eps=EPS, eps_split=split, **spec)
    np.testing.assert_allclose(up, [_single_risk(s, spec, e) for s, e in zip(sigma, split)], rtol=1e-12)


@pytest.mark.parametrize("spec", [COL, DET], ids=["C", "D"])
def test_risk_bounds_below_one(spec):
    # risks in (0, 1): the clip max(1/x - offset, 0) and every constant near it are visible
    sigma = np.array([0.2, 0.18]) if spec["event"] == "collision" else np.array([0.25, 0.22])
    b = rd.joint_risk_bounds(sigma, eps=EPS, kind="union", **spec)
    lower = _root_in_delta(lambda dl: _boole_frechet(_marginal(sigma, dl, spec), "union", None)[0], EPS)
    upper = _root_in_delta(lambda dl: _boole_frechet(_marginal(sigma, dl, spec), "union", None)[1], EPS)
    assert 0 < lower < upper < 1
    assert b.lower == pytest.approx(lower, rel=1e-10) and b.upper == pytest.approx(upper, rel=1e-10)


@pytest.mark.parametrize("spec", [COL, DET], ids=["C", "D"])
def test_infinite_risk_when_the_limiting_event_is_just_above_eps(spec):
    # P(alarm at delta = inf) = norm.sf(m/sigma) with m = d (collision) or (a - 1) d: 1 % above the
    # threshold sigma = m/norm.isf(eps) it is just above eps (and far below at any more extreme limit)
    m = spec["d"] if spec["event"] == "collision" else (spec["a"] - 1) * spec["d"]
    sigma = np.array([1.01, 0.5]) * m / norm.isf(EPS)
    assert EPS < _marginal(sigma[0], math.inf, spec) < 1.1 * EPS
    b = rd.joint_risk_bounds(sigma, eps=EPS, kind="union", **spec)
    assert (b.lower, b.upper) == (math.inf, math.inf)
    r = rd.joint_risk(np.diag(sigma**2), eps=EPS, kind="union", **spec, **FAST)
    assert r.value == math.inf and r.error == 0.0
