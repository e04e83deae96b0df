"""Tests of riskdesign.optimize against independent references.

References: scipy's SLSQP on the epigraph form (finite-difference gradients
or JAX gradients of the public rd.sigma) and brute-force uniform designs
(tests/design_reference.py, which never touches riskdesign.design); the
hard limit σ* of Lemma 2 (rd.sigma_star, rd.f_min); dense scans; central
finite differences.  Few shapes are used: each new problem shape compiles
the solver once.
"""

from __future__ import annotations

import dataclasses
import warnings

import jax
import jax.numpy as jnp
import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import riskdesign as rd
from riskdesign.design import optimizer as D
from riskdesign.design import uniform as U
from riskdesign.errors import (InvalidArgumentError, InvalidGraphError, InvalidTypeError, RiskDesignWarning,
                               UnstableError)
from design_reference import best_uniform, slsqp_log_rate, slsqp_max_sigma

P = rd.Platoon(g=1.5, tau=0.1, d=0.5)
COLLISION = rd.Collision(c=1.5, eps=0.05)


def _margins(w, beta, tau):
    lam = np.linalg.eigvalsh(np.diag(w.sum(1)) - w)[1:]
    return np.asarray(rd.stability_margin(lam * tau, np.full_like(lam, beta * tau)))


def _path_mask(n):
    return rd.topologies.communication_range(n, 1)


# ------------------------------------------------------------------------ the main case
@pytest.fixture(scope="module")
def path8():
    n = 8
    start = 0.5 * _path_mask(n)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RiskDesignWarning)
        res = rd.optimize(start, P, beta0=2.0, allowed=_path_mask(n))
    ref = slsqp_max_sigma(_path_mask(n), P, start[_path_mask(n) & np.triu(np.ones((n, n), bool), 1)], 2.0)
    uniform = best_uniform(_path_mask(n), P, 2.0)
    return res, ref, uniform


def test_path_mask_reaches_the_independent_optimum(path8):
    """The issue's case: n = 8, links i–i+1 only, start 0.5, β0 = 2 (SLSQP-FD reaches 0.33116)."""
    res, (ref_value, _, ref_beta, ref_res), _ = path8
    assert res.converged and res.stop_reason == "converged" and res.kkt_residual <= 1e-8
    assert ref_res.success
    assert abs(res.sigma.max() / ref_value - 1) <= 1e-6
    assert res.sigma.max() <= ref_value * (1 + 1e-9)          # never worse than the reference
    assert res.beta == pytest.approx(ref_beta, rel=1e-4)
    assert res.sigma.max() == pytest.approx(0.33116, abs=5e-6)


def test_path_design_is_never_worse_than_the_best_uniform_path(path8):
    res, _, (uniform_value, r, beta) = path8
    assert res.sigma.max() < uniform_value
    assert res.uniform_objective == pytest.approx(uniform_value, rel=1e-8)   # the guard found it too
    assert res.n_edges == 7 and np.all(res.weights[~_path_mask(8)] == 0)
    assert np.min(_margins(res.weights, res.beta, 0.1)) >= 1e-3


def test_the_design_equalises_the_gaps_at_the_minimax_optimum(path8):
    res = path8[0]
    assert np.ptp(res.sigma) / res.sigma.max() < 1e-6     # every pair is active
    assert np.all(res.multipliers > 0) and res.multipliers.sum() == pytest.approx(1.0, rel=1e-6)


# ---------------------------------------------------------------------- restricted masks
def _mask_case(kind, n, seed):
    rng = np.random.default_rng(seed)
    if kind.startswith("range"):
        mask = rd.topologies.communication_range(n, int(kind[-1]))
    else:
        mask = np.asarray(rd.topologies.random_connected(n, p=0.25, seed=seed)) > 0
    start = np.where(mask, rng.uniform(0.2, 1.5, (n, n)), 0.0)
    start = np.triu(start, 1) + np.triu(start, 1).T
    return mask, start, float(rng.uniform(1.5, 3.0))


CASES = [("range1", 6, 1), pytest.param("range2", 12, 2, marks=pytest.mark.slow),
         pytest.param("range3", 14, 3, marks=pytest.mark.slow), pytest.param("random", 10, 4, marks=pytest.mark.slow)]
SLOW_CASES = [("range1", 20, 5), ("range2", 24, 6), ("range3", 30, 7), ("random", 18, 8), ("random", 30, 9),
              ("range2", 9, 10), ("range3", 6, 11)]


def _check_against_reference(kind, n, seed):
    mask, start, beta0 = _mask_case(kind, n, seed)
    res = rd.optimize(start, P, beta0=beta0, allowed=mask)
    rows, cols = np.nonzero(np.triu(mask, 1))
    ref_value, _, _, ref = slsqp_max_sigma(mask, P, np.maximum(start[rows, cols], 0.05), beta0, jac="jax")
    assert res.converged, res.kkt_residual
    assert np.min(_margins(res.weights, res.beta, P.tau)) >= 1e-3
    assert res.min_margin >= 1e-3
    # within 1e-5 of the independent optimiser, and never worse than it by more than that
    assert res.sigma.max() <= ref_value * (1 + 1e-5), (res.sigma.max(), ref_value, ref.message)
    if ref.success:
        assert abs(res.sigma.max() / ref_value - 1) <= 1e-5
    assert res.sigma.max() <= res.uniform_objective * (1 + 1e-12)


@pytest.mark.parametrize("kind, n, seed", CASES)
def test_random_masks_match_an_independent_optimiser(kind, n, seed):
    _check_against_reference(kind, n, seed)


@pytest.mark.slow
@pytest.mark.parametrize("kind, n, seed", SLOW_CASES)
def test_more_masks_match_an_independent_optimiser(kind, n, seed):
    _check_against_reference(kind, n, seed)


# ------------------------------------------------------------------------------ all pairs
@pytest.mark.parametrize("n", [4, 5, 6, 8, 10, 30])
def test_all_pairs_reach_the_hard_limit_to_1e8(n):
    start = np.asarray(rd.topologies.random_connected(n, p=0.4, seed=n))
    res = rd.optimize(start, P, beta0=2.2)
    star = float(rd.sigma_star(P.g, P.tau))
    _, s1, s2 = rd.f_min()
    # the best uniform design is the optimum (Lemma 2): certified as a KKT point, no solve needed
    assert res.converged and res.start == "uniform" and res.kkt_residual <= 1e-8
    assert res.stop_reason == "converged"
    assert np.max(np.abs(res.sigma / star - 1)) <= 1e-8
    assert res.beta * P.tau == pytest.approx(s2, rel=1e-6)
    lam_tau = np.linalg.eigvalsh(np.diag(res.weights.sum(1)) - res.weights)[1:] * P.tau
    assert np.allclose(lam_tau, s1, rtol=1e-5)


def test_a_ring_mask_matches_an_independent_optimiser():
    # symmetric (every σ_i ties for a uniform design), so the certificate is tried first: whether it holds or
    # the solver runs, the answer must be the independent optimum
    n = 6
    mask = np.asarray(rd.topologies.p_cycle(n, 1, 1.0)) > 0
    start = np.where(mask, 1.0, 0.0)
    res = rd.optimize(start, P, beta0=2.0, allowed=mask)
    rows, cols = np.nonzero(np.triu(mask, 1))
    ref_value = slsqp_max_sigma(mask, P, start[rows, cols], 2.0, jac="jax")[0]
    assert res.converged, res.kkt_residual
    assert res.sigma.max() <= ref_value * (1 + 1e-6)
    assert abs(res.sigma.max() / ref_value - 1) <= 1e-6


def test_the_uniform_path_design_is_not_certified():
    # the uniform path is 5 % above the optimum (path8 fixture): its KKT residual must say so
    n = 8
    prob, _ = D._setup(0.5 * _path_mask(n), P, 2.0, "max_sigma", _path_mask(n), None, None, None, None,
                       g=None, tau=None, d=None)
    uniform = D._certified(prob, U.best_uniform(prob))
    assert uniform.status == "uniform" and uniform.kkt > 1e-3


@pytest.mark.parametrize("mask, tie", [
    (~np.eye(7, dtype=bool), True), (np.asarray(rd.topologies.p_cycle(7, 1, 1.0)) > 0, True), (np.asarray(rd.topologies.p_cycle(7, 2, 1.0)) > 0, True),
   
    (rd.topologies.communication_range(7, 1), False), (rd.topologies.communication_range(7, 2), False)])
def test_gaps_tie_exactly_when_uniform_designs_have_equal_sigma(mask, tie):
    lam, q = np.linalg.eigh(np.diag(mask.sum(1)) - mask.astype(float))
    assert U.gaps_tie(lam, q) is tie
    # independent: σ of uniform designs through the public rd.sigma at several gains and β
    for r, beta in [(0.3, 1.5), (1.1, 2.5), (2.0, 4.0)]:
        sig = np.asarray(rd.sigma(r * mask.astype(float), g=1.0, tau=0.05, beta=beta))
        assert bool(np.ptp(sig) <= 1e-12 * sig.max()) is tie


def test_certify_finds_the_multipliers_of_an_active_bound_and_rejects_other_points():
    from riskdesign.design.solver import NLP, certify

    def values(z, p):   # min (z0 - 2)^2 + z1^2  on 0 <= z0 <= 1: optimum z = (1, 0), z_u = (2, 0)
        return (z[0] - 2.0) ** 2 + z[1] ** 2, jnp.zeros(0), jnp.array(True), None

    def derivatives(z, p, cache):
        return jnp.array([2.0 * (z[0] - 2.0), 2.0 * z[1]]), jnp.zeros((0, 2)), None

    nlp = NLP(values, derivatives)
    lower, upper = np.array([0.0, -np.inf]), np.array([1.0, np.inf])
    at = certify(nlp, np.array([1.0, 0.0]), lower, upper, None)
    assert at.kkt <= 1e-14 and at.zu[0] == pytest.approx(2.0, abs=1e-14)
    # off the optimum by 1e-3 in z1, and off the bound (so no multiplier may help): E_0 is the gradient
    assert certify(nlp, np.array([1.0, 1e-3]), lower, upper, None).kkt == pytest.approx(2e-3, rel=1e-9)
    assert certify(nlp, np.array([0.9, 0.0]), lower, upper, None).kkt == pytest.approx(2.2, rel=1e-9)


def test_risk_objectives_have_the_argmin_of_sigma():
    n = 10
    start = np.asarray(rd.topologies.random_connected(n, p=0.3, seed=0))
    by_sigma = rd.optimize(start, P, beta0=2.2)
    by_risk = rd.optimize(start, P, beta0=2.2, objective="max_collision", collision=COLLISION)
    assert by_risk.converged
    assert np.allclose(by_risk.sigma, by_sigma.sigma, rtol=1e-7)
    assert np.max(by_risk.collision_risk) == pytest.approx(float(COLLISION.risk(by_sigma.sigma.max(), d=P.d)),
                                                           rel=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("reduction", ["max", "mean"])
def test_event_rate_objectives_match_an_independent_optimiser(reduction):
    """min max (mean) events per hour, against SLSQP on rd.event_rates with JAX gradients."""
    n, platoon = 6, rd.Platoon(g=1.0, tau=0.1, d=1.0)
    collision, detachment = rd.Collision(c=2.0, eps=0.05), rd.Detachment(a=2.0, h=2.0, eps=0.05)
    mask = rd.topologies.communication_range(n, 2)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RiskDesignWarning)
        res = rd.optimize(mask * 1.0, platoon, beta0=2.0, objective=f"{reduction}_rate", allowed=mask,
                          collision=collision, detachment=detachment)
    ref, *_ = slsqp_log_rate(mask, platoon, np.ones(int(np.triu(mask, 1).sum())), 2.0, c=2.0, a=2.0, h=2.0,
                             reduction=reduction)
    rates = rd.event_rates(res.weights, g=1.0, tau=0.1, beta=res.beta, d=1.0, c=2.0, a=2.0, h=2.0)
    total = np.asarray(rates.collision_rate + rates.detachment_rate)
    achieved = np.log(total.max() if reduction == "max" else total.mean())
    assert res.converged and achieved == pytest.approx(res.objective, abs=1e-9)
    assert achieved <= ref + 1e-7
    assert achieved == pytest.approx(ref, abs=1e-5)


@pytest.mark.slow
def test_tail_objectives_are_tail_factors_of_the_sigma_optimum():
    """AVaR and EVaR of a Gaussian shortfall are σ times a constant (rd.avar, rd.evar): same argmin as max σ."""
    n = 6
    mask = rd.topologies.communication_range(n, 2)
    by_sigma = rd.optimize(mask * 1.0, P, beta0=2.0, allowed=mask)
    for name, measure in (("max_avar", rd.avar), ("max_evar", rd.evar)):
        res = rd.optimize(mask * 1.0, P, beta0=2.0, objective=name, allowed=mask, collision=COLLISION)
        assert res.converged
        assert np.allclose(res.sigma, by_sigma.sigma, rtol=1e-7)
        assert res.objective == pytest.approx(float(measure(by_sigma.sigma.max(), eps=COLLISION.eps)), rel=1e-7)


# ----------------------------------------------------------------------- delay intervals
@pytest.mark.slow
def test_mode_variance_increases_along_every_ray_of_s():
    """σ_i(τ) is increasing: checked on a grid of rays through S (the worst case of an interval is its top)."""
    from riskdesign.model.sensitivity import mode_values

    angles = np.linspace(1e-3, np.pi / 2 - 1e-3, 60)
    dv = jax.vmap(jax.grad(lambda c, a: c**3 * mode_values(jax.numpy.cos(a), jax.numpy.sin(a), c, delayed=True)))
    for a in angles:
        # distance to the boundary along the ray by bisection on the margin
        lo, hi = 0.0, 3.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if float(rd.stability_margin(mid * np.cos(a), mid * np.sin(a))) > 0 else (lo, mid)
        c = np.linspace(1e-3, 0.999 * lo, 40)
        assert np.all(np.asarray(dv(c, np.full_like(c, a))) > 0)


def test_delay_interval_design_is_stable_on_the_interval_and_beats_the_nominal_design():
    n = 10
    mask = rd.topologies.communication_range(n, 2)
    start = 0.5 * mask
    robust = rd.optimize(start, rd.Platoon(g=1.5, tau=(0.05, 0.15), d=0.5), beta0=2.0, allowed=mask)
    nominal = rd.optimize(start, P, beta0=2.0, allowed=mask)
    assert robust.converged and robust.tau_worst == 0.15
    grid = np.linspace(0.05, 0.15, 201)
    worst = {}
    for name, res in (("robust", robust), ("nominal", nominal)):
        values = []
        for tau in grid:
            sig = np.asarray(rd.sigma(res.weights, g=1.5, tau=tau, beta=res.beta))
            values.append(sig.max())
        worst[name] = max(values)
    robust_margins = [np.min(_margins(robust.weights, robust.beta, tau)) for tau in grid]
    assert min(robust_margins) >= 1e-3                      # stable, with margin, at every delay
    assert np.isfinite(worst["robust"])
    assert worst["robust"] == pytest.approx(robust.worst_objective, rel=1e-12)
    assert worst["robust"] < worst["nominal"]               # the nominal design is worse (or unstable) at 0.15


def test_delay_interval_design_beats_a_nominal_design_that_stays_stable():
    """The nominal τ = 0.1 design with margin m_min = 0.6 is stable on all of [0.05, 0.15] (checked on a grid by
    rd.sigma, finite) and feasible for the robust problem: the robust optimum's worst case must be lower.

    (m_min was 0.5 while the solver's margin was loose: that design had a margin of ~0.75 at τ = 0.1.)"""
    n = 10
    mask = rd.topologies.communication_range(n, 2)
    robust = rd.optimize(0.5 * mask, rd.Platoon(g=1.5, tau=(0.05, 0.15), d=0.5), beta0=2.0, allowed=mask)
    nominal = rd.optimize(0.5 * mask, P, beta0=2.0, allowed=mask, constraints=rd.DesignConstraints(m_min=0.6))
    grid = np.linspace(0.05, 0.15, 101)
    worst_nominal = max(float(np.max(rd.sigma(nominal.weights, g=1.5, tau=t, beta=nominal.beta))) for t in grid)
    assert robust.converged and nominal.converged and np.isfinite(worst_nominal)
    assert min(np.min(_margins(nominal.weights, nominal.beta, t)) for t in grid) > 1e-3
    assert robust.worst_objective < worst_nominal * (1 - 1e-3)   # 0.3284 against 0.3778


def test_the_compiled_solver_is_reused_across_starts_platoons_and_frontier_points():
    """After one optimize on a mask, other starts, g, τ, β0, n_starts = 3 and frontier points on the same mask
    compile nothing (jax's compile events counted)."""
    import jax.monitoring

    n = 8
    mask = np.asarray(rd.topologies.communication_range(n, 2), float)
    rd.optimize(0.5 * mask, P, beta0=2.0, allowed=mask)
    compiled, listening = [], [True]

    def listener(event, duration, **kwargs):
        if listening[0] and event.endswith("backend_compile_duration"):
            compiled.append(event)

    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        rd.optimize(0.7 * mask, rd.Platoon(g=1.2, tau=0.12, d=0.5), beta0=2.5, allowed=mask)
        rd.optimize(0.5 * mask, P, beta0=2.0, allowed=mask, options=rd.DesignOptions(n_starts=3, seed=1))
        front = rd.frontier(0.5 * mask, P, beta0=2.0, allowed=mask, values=[0.0, 1e-3, 1e-2])
    finally:
        listening[0] = False
    assert compiled == []
    assert len(front.designs) == 3 and bool(np.all(front.converged))


# ------------------------------------------------------------------- flags and warnings
def test_converged_is_false_with_a_warning_that_says_what_to_change():
    n = 8
    start = 0.5 * _path_mask(n)
    opts = rd.DesignOptions(max_iter=2, uniform_guard=False)
    with pytest.warns(RiskDesignWarning, match=r"not converged \(KKT residual .* > tol 1e-08, stop: max_iter\).*"
                                               r"raise options.max_iter \(now 2\)"):
        res = rd.optimize(start, P, beta0=2.0, allowed=_path_mask(n), options=opts)
    assert not res.converged and res.stop_reason == "max_iter" and res.kkt_residual > 1e-8


def test_the_uniform_guard_replaces_a_worse_design(monkeypatch):
    n = 8
    start = 0.5 * _path_mask(n)
    real = D._solve_from

    def worse(prob, w, beta, *, scale=False):
        run = real(prob, w, beta, scale=scale)
        return dataclasses.replace(run, w=run.w * 0.2, value=run.value * 10)   # a deliberately bad design

    monkeypatch.setattr(D, "_solve_from", worse)
    with pytest.warns(RiskDesignWarning, match=r"worse than the best uniform-gain design.*returning the uniform"):
        res = rd.optimize(start, P, beta0=2.0, allowed=_path_mask(n))
    assert res.stop_reason == "uniform" and res.start == "uniform"
    assert res.objective == pytest.approx(res.uniform_objective, rel=1e-12)


# ---------------------------------------------------------------------------- constraints
@pytest.fixture(scope="module")
def base10():
    return np.asarray(rd.topologies.random_connected(10, p=0.3, seed=0))


def test_k_max_and_fixed_beta_match_the_independent_optimiser(base10):
    mask = rd.topologies.communication_range(10, 2)
    start = np.where(mask, base10 + 0.5, 0.0)
    c = rd.DesignConstraints(k_max=2.0, fix_beta=True)
    res = rd.optimize(start, P, beta0=2.4, allowed=mask, constraints=c)
    rows, cols = np.nonzero(np.triu(mask, 1))
    ref_value, _, _, _ = slsqp_max_sigma(mask, P, np.minimum(start[rows, cols], 1.9), 2.4, fix_beta=True, k_max=2.0,
                                         jac="jax")
    assert res.converged and res.beta == 2.4
    assert res.weights.max() <= 2.0 + 1e-9
    assert abs(res.sigma.max() / ref_value - 1) <= 1e-5


@pytest.mark.slow
def test_xi_max_is_a_hard_constraint(base10):
    free = rd.optimize(base10, P, beta0=2.2)
    budget = 1.3 * free.xi
    res = rd.optimize(base10, P, beta0=2.2, objective=rd.Objective("max_sigma", mu=0.0),
                      constraints=rd.DesignConstraints(xi_max=budget))
    assert res.converged and res.xi <= budget * (1 + 1e-8)
    # a tighter budget than the free optimum's Ξ raises max σ, and the constraint is active
    tight = rd.optimize(base10, P, beta0=2.2, constraints=rd.DesignConstraints(xi_max=0.9 * free.xi))
    assert tight.converged and tight.xi == pytest.approx(0.9 * free.xi, rel=1e-6)
    assert tight.sigma.max() > free.sigma.max()


@pytest.mark.parametrize("n, r, m_min, rel", [(8, 2, 0.2, 1e-6), pytest.param(12, 3, 0.3, 1e-5, marks=pytest.mark.slow)])
def test_a_large_margin_binds_exactly(n, r, m_min, rel):
    """m_min = 0.2-0.3 on range masks: the exact margin of the design is m_min; independent: SLSQP on the epigraph
    with the exact margin max_stable_s1(βτ) − λ_max τ (NumPy eigenvalues) and JAX gradients, from the same start.

    The solver's row bounds a smooth over-estimate of λ_max whose slack grew with m_min: the designs had margins
    0.235 and 0.376 and max σ 1.0 % and 4.3 % above the optimum (independent review, 2026-12-24).
    """
    mask = np.asarray(rd.topologies.communication_range(n, r))
    res = rd.optimize(0.5 * mask, P, beta0=2.0, allowed=mask, constraints=rd.DesignConstraints(m_min=m_min))
    assert res.converged and m_min <= res.min_margin <= m_min * (1 + 1e-5)
    rows, cols = np.nonzero(np.triu(mask, 1))
    ref = slsqp_max_sigma(mask, P, np.full(rows.size, 0.5), 2.0, jac="jax", m_min=m_min)[0]
    assert res.sigma.max() <= ref * (1 + rel)


def test_margins_above_a_quarter_reset_beta_downwards():
    """m_min = 0.55 from β0 = 2 (τ = 0.1): max_stable_s1(0.2) = 1.418 <= 4 m_min.  Independent: the exact margin
    from NumPy's eigenvalues, and SLSQP on the epigraph with that margin.  The start's reset used to raise βτ to 0.5
    (max_stable_s1 = 1.071 < 2 m_min): no weights were stable and NumPy's eigh failed on NaN weights."""
    mask = np.asarray(rd.topologies.communication_range(8, 2))
    res = rd.optimize(0.5 * mask, P, beta0=2.0, allowed=mask, constraints=rd.DesignConstraints(m_min=0.55))
    lam_max = np.linalg.eigvalsh(np.diag(res.weights.sum(1)) - res.weights)[-1]
    margin = float(rd.max_stable_s1(res.beta * P.tau)) - lam_max * P.tau
    assert res.converged and 0.55 <= margin <= 0.55 * (1 + 1e-5)
    rows, cols = np.nonzero(np.triu(mask, 1))
    ref = slsqp_max_sigma(mask, P, np.full(rows.size, 0.5), 1.0, jac="jax", m_min=0.55)[0]
    # 5.7e-6 above: the row bounds a smooth Λ_T, whose gradient is not λ_max's where the top modes are close
    assert res.sigma.max() <= ref * (1 + 1e-5)
    with pytest.raises(InvalidArgumentError, match=r"constraints.m_min: expected a value < pi/4 = 0.785398 .*got 0.8"):
        rd.optimize(0.5 * mask, P, beta0=2.0, allowed=mask, constraints=rd.DesignConstraints(m_min=0.8))


def test_an_unreachable_risk_cutoff_warns():
    """Path n = 9, max_collision with ε = 0.05: the best σ on a path (0.351) is above the cutoff d / Φ⁻¹(1 − ε)
    (scipy's normal quantile: 0.30398), so every pair's risk is infinite (review 2026-12-24: no warning before)."""
    import scipy.stats

    path = np.asarray(rd.topologies.communication_range(9, 1))
    cutoff = P.d / scipy.stats.norm.isf(0.05)
    with pytest.warns(RiskDesignWarning, match=rf"collision risk is infinite for 8 of 8 pairs \(pairs 1, 2, 3, 4, 5, "
                                               rf"\.\.\.: σ_i >= {cutoff:.6g},.*raise collision.eps or platoon.d"):
        res = rd.optimize(0.5 * path, P, beta0=2.0, allowed=path, objective="max_collision",
                          collision=rd.Collision(c=1.5, eps=0.05))
    assert np.all(res.sigma > cutoff) and np.all(np.isinf(res.collision_risk))


def test_a_start_outside_the_link_bounds_is_clipped_into_them():
    """Path n = 12, k_min = 1, start weights spread over [0.2, 2]; independent: SLSQP on the epigraph (JAX gradients).

    Scaling alone cannot bring this start into [k_min, ∞) inside S, and phase one used to end above feasibility,
    so the (feasible) problem was refused (independent review, 2026-12-24: path n = 20).
    """
    n = 12
    path = np.asarray(rd.topologies.communication_range(n, 1))
    rng = np.random.default_rng(105)
    w = np.triu(np.where(path, rng.uniform(0.2, 2.0, (n, n)), 0.0), 1)
    res = rd.optimize(w + w.T, P, beta0=2.0, allowed=path, constraints=rd.DesignConstraints(k_min=1.0))
    assert res.converged and res.weights[path].min() >= 1.0 * (1 - 1e-9)
    rows, cols = np.nonzero(np.triu(path, 1))
    ref = slsqp_max_sigma(path, P, np.full(rows.size, 1.5), 2.5, jac="jax", k_min=1.0)[0]
    assert res.sigma.max() == pytest.approx(ref, rel=1e-6)


def test_no_uniform_design_at_beta0_is_not_an_error():
    """Range 2, n = 10, Ξ <= 18 at β0 = 2: no uniform design is stable there, lower β is; independent: SLSQP.

    The guard raised 'expected constraints that a uniform design ... can meet' (review 2026-12-24); it now looks
    for a lower β and, where no uniform design is feasible at all, the solver runs without the guard.
    """
    mask = np.asarray(rd.topologies.communication_range(10, 2))
    res = rd.optimize(0.5 * mask, P, beta0=2.0, allowed=mask, constraints=rd.DesignConstraints(xi_max=18.0))
    assert res.converged and res.xi <= 18.0 * (1 + 1e-8)
    assert res.uniform_objective is not None and res.sigma.max() <= res.uniform_objective
    rows, cols = np.nonzero(np.triu(mask, 1))
    ref = slsqp_max_sigma(mask, P, 0.5 * np.ones(rows.size), 1.0, jac="jax", xi_max=18.0)[0]
    assert res.sigma.max() == pytest.approx(ref, rel=1e-6)


def test_where_no_uniform_design_is_feasible_the_solver_runs_without_the_guard():
    """A star with two extra links, β fixed, Ξ_max between what uniform and non-uniform stable designs reach.

    Independent: min over uniform designs of Ξ is Ξ(A) λ_max(A) τ / (max_stable_s1(βτ) − m_min) (Ξ(rA) = Ξ(A)/r,
    r capped by the margin), from NumPy's eigenvalues, above Ξ_max; the design against SLSQP on the epigraph.
    """
    n = 7
    a = np.zeros((n, n))
    a[0, 1:] = 1.0
    a[1, 2] = a[3, 4] = 1.0
    a = a + a.T
    lam = np.linalg.eigvalsh(np.diag(a.sum(1)) - a)
    s1 = float(rd.max_stable_s1(2.0 * P.tau))
    m_min = rd.DesignConstraints().m_min
    uniform_xi_min = n * np.sum(1.0 / lam[1:]) * lam[-1] * P.tau / (s1 - m_min)
    xi_max = 0.93 * uniform_xi_min    # the non-uniform stable designs reach 0.87 of it (162.0 against 186.7)
    res = rd.optimize(0.5 * a, P, beta0=2.0, allowed=a, constraints=rd.DesignConstraints(xi_max=xi_max, fix_beta=True))
    assert res.uniform_objective is None and res.converged
    assert float(rd.effective_resistance(res.weights)) <= xi_max * (1 + 1e-8) and res.min_margin >= m_min
    rows, cols = np.nonzero(np.triu(a, 1))
    ref = slsqp_max_sigma(a, P, res.weights[rows, cols], 2.0, fix_beta=True, jac="jax", xi_max=xi_max)[0]
    assert res.sigma.max() <= ref * (1 + 1e-6)


@pytest.mark.slow
def test_gain_budgets_are_respected(base10):
    per_vehicle = rd.optimize(base10, P, beta0=2.2, constraints=rd.DesignConstraints(vehicle_budget=5.0))
    total = rd.optimize(base10, P, beta0=2.2, constraints=rd.DesignConstraints(total_budget=30.0))
    assert per_vehicle.converged and total.converged
    assert per_vehicle.weights.sum(axis=1).max() <= 5.0 * (1 + 1e-8)
    assert np.triu(total.weights, 1).sum() <= 30.0 * (1 + 1e-8)
    assert per_vehicle.sigma.max() > rd.sigma_star(P.g, P.tau)     # the budgets bind


@pytest.mark.slow
def test_uneven_vehicle_budgets_on_all_pairs_converge_to_a_local_optimum():
    """All pairs, n = 20, budgets 3..12 (a degenerate problem: a valley of nearly flat directions); independent
    check: SLSQP on the epigraph with JAX gradients, started at the design, cannot lower it by 1e-7.

    Before the inertia correction was scaled by the Hessian's own diagonal (2026-12-24) the solver stalled
    here for 500 iterations at KKT 9e-6 on a design 5e-4 above this one.
    """
    n = 20
    budget = np.linspace(3.0, 12.0, n)
    mask = ~np.eye(n, dtype=bool)
    res = rd.optimize(0.02 * mask, P, beta0=2.0, constraints=rd.DesignConstraints(vehicle_budget=tuple(budget)))
    assert res.converged and res.kkt_residual <= 1e-8
    assert np.all(res.weights.sum(axis=1) <= budget * (1 + 1e-8))
    rows, cols = np.nonzero(np.triu(mask, 1))
    ref, _, _, sres = slsqp_max_sigma(mask, P, res.weights[rows, cols], res.beta, jac="jax", vehicle_budget=budget)
    assert sres.success
    assert res.sigma.max() <= ref * (1 + 1e-7)


@pytest.mark.slow
def test_link_budget_reports_its_gap_to_the_relaxation(base10):
    res = rd.optimize(base10, P, beta0=2.2, constraints=rd.DesignConstraints(max_links=20))
    assert res.n_edges <= 20 and res.converged
    assert nx.is_connected(nx.from_numpy_array(res.weights))
    assert res.relaxed_objective == pytest.approx(float(rd.sigma_star(P.g, P.tau)), rel=1e-8)
    assert res.link_gap == pytest.approx(res.objective / res.relaxed_objective - 1, rel=1e-12)
    assert res.link_gap >= 0


def _best_support_by_enumeration(mask, m):
    """Exhaustive reference: the best design over every connected support of m allowed links."""
    import itertools

    n = mask.shape[0]
    edges = [(i, j) for i in range(n) for j in range(i + 1, n) if mask[i, j]]
    best = np.inf
    for sub in itertools.combinations(edges, m):
        a = np.zeros((n, n))
        for i, j in sub:
            a[i, j] = a[j, i] = 1.0
        if not nx.is_connected(nx.from_numpy_array(a)):
            continue
        best = min(best, float(rd.optimize(0.5 * a, P, beta0=2.0, allowed=a).sigma.max()))
    return best


@pytest.mark.parametrize("m", [5, 6])
def test_link_budget_finds_the_best_support_of_a_small_platoon(m):
    """n = 6, range 2 (9 allowed links): a tree (m = 5) and one extra link (m = 6) against the best of every
    connected support (enumeration; 126 and 84 supports, each optimised)."""
    mask = np.asarray(rd.topologies.communication_range(6, 2), float)
    res = rd.optimize(0.5 * mask, P, beta0=2.0, allowed=mask, constraints=rd.DesignConstraints(max_links=m))
    assert res.converged and res.n_edges == m
    assert res.sigma.max() <= _best_support_by_enumeration(mask, m) * (1 + 1e-7)


def test_link_budget_is_not_worse_than_the_path_it_may_use():
    """n = 10, range 2, 9 links: the path (allowed, 9 links) reaches 0.3696 (its own optimum); the ℓ1 support
    alone gave a tree with max σ 1.138 (review, 2026-12-24)."""
    n = 10
    mask = np.asarray(rd.topologies.communication_range(n, 2), float)
    path = np.asarray(rd.topologies.path(n, 1.0))
    on_path = rd.optimize(0.5 * path, P, beta0=2.0, allowed=path)
    res = rd.optimize(0.5 * mask, P, beta0=2.0, allowed=mask, constraints=rd.DesignConstraints(max_links=9))
    assert res.converged and res.n_edges == 9
    assert res.sigma.max() <= on_path.sigma.max() * (1 + 1e-9)


@pytest.mark.slow
def test_common_gain_lands_at_the_interior_optimum_of_a_dense_scan():
    """Example 1: W = r W0, β fixed, risk of pair (5, 6): the interior optimum of the scan (old result r = 2.376)."""
    n, tau, g, d, beta = 10, 0.07, 2.0, 1.0, 1.0 / 3.0
    unit = np.asarray(rd.topologies.random_connected(n, p=0.7, seed=0))
    unit = (unit > 0).astype(float)
    platoon = rd.Platoon(g=g, tau=tau, d=d)
    res = rd.optimize(unit, platoon, beta0=beta, objective=rd.Objective("pair_collision", pair=(5, 6)),
                      collision=rd.Collision(c=1.0, eps=0.01),
                      constraints=rd.DesignConstraints(parametrization="scale", fix_beta=True))
    r = res.weights[unit > 0].mean()
    grid = np.linspace(0.5, 4.0, 3501)
    risks = [float(rd.collision_risk(np.asarray(rd.sigma(x * unit, g=g, tau=tau, beta=beta))[4], d=d, c=1.0,
                                     eps=0.01)) for x in grid]
    best = grid[int(np.argmin(risks))]
    assert res.converged and abs(r - best) <= 2e-3


@pytest.mark.parametrize("family", ["path", "range-2"])
def test_one_common_gain_and_beta_match_an_independent_optimiser(family):
    """parametrization="scale" (one gain on the pattern's links, and β; the O(n³) directional Jacobian) against
    scipy Nelder–Mead on max_i rd.sigma(r W0, β) from several starts (inf outside S)."""
    import scipy.optimize

    n, tau, g = 12, 0.1, 1.5
    unit = rd.topologies.communication_range(n, 1 if family == "path" else 2).astype(float)
    res = rd.optimize(0.5 * unit, rd.Platoon(g=g, tau=tau, d=0.5), beta0=2.0, allowed=unit > 0,
                      constraints=rd.DesignConstraints(parametrization="scale"))

    def worst(x):
        value = float(np.max(rd.sigma(np.exp(x[0]) * unit, g=g, tau=tau, beta=float(np.exp(x[1])))))
        return value if np.isfinite(value) else 1e9

    best = min((scipy.optimize.minimize(worst, np.log(x0), method="Nelder-Mead",
                                        options={"xatol": 1e-10, "fatol": 1e-14, "maxiter": 4000})
                for x0 in ([0.5, 2.0], [1.0, 3.0], [0.3, 1.5])), key=lambda r: r.fun)
    assert res.converged
    assert float(res.sigma.max()) <= best.fun * (1 + 1e-7)
    assert float(res.sigma.max()) == pytest.approx(best.fun, rel=1e-6)
    r = res.weights[unit > 0]
    assert np.ptp(r) == 0  # one common gain


# ----------------------------------------------------------------------------- errors
@pytest.mark.parametrize("kwargs, error, match", [
    (dict(objective="max_collision"), InvalidArgumentError, r"collision: expected a riskdesign.Collision\(...\)"),
    (dict(objective="max_collision", collision=rd.Collision(c=1.5, eps=0.6)), InvalidArgumentError,
     r"collision.eps: expected a value < 0.5"),
    (dict(objective="maxx"), InvalidArgumentError, r"objective: expected one of \["),
    (dict(objective=3), InvalidTypeError, r"objective: expected a name or a non-empty mapping"),
    (dict(beta0=-1.0), InvalidArgumentError, r"beta0: expected a value > 0, got -1.0"),
    (dict(allowed=np.ones((3, 3), bool)), InvalidGraphError, r"allowed: expected shape \(6, 6\)"),
    # a non-symmetric mask asks for a directed design (riskdesign.design.directed): the symmetric start does not fit
    (dict(allowed=np.triu(np.ones((6, 6), bool), 1)), InvalidGraphError,
     r"allowed: expected to contain the start's links, got w0\[2, 1\] > 0 .*give a symmetric mask for an "
     r"undirected one"),
    (dict(allowed=np.zeros((6, 6), bool)), InvalidGraphError, r"allowed: expected a connected set"),
    (dict(constraints="tight"), InvalidArgumentError, r"constraints: expected a riskdesign.DesignConstraints"),
    (dict(options={"tol": 1}), InvalidArgumentError, r"options: expected a riskdesign.DesignOptions"),
    (dict(objective=rd.Objective("pair_sigma", pair=(6, 7))), InvalidArgumentError,
     r"pair: expected successive vehicles \(i, i\+1\) with 1 <= i < 6"),
    (dict(constraints=rd.DesignConstraints(max_links=3)), InvalidArgumentError,
     r"max_links: expected at least n - 1 = 5"),
    (dict(constraints=rd.DesignConstraints(beta_min=3.0)), InvalidArgumentError,
     r"beta0: expected a value in \[beta_min, beta_max\]"),
    (dict(beta0=12.0, constraints=rd.DesignConstraints(fix_beta=True)), UnstableError,
     r"beta0: expected beta0\*tau < 1"),
    (dict(constraints=rd.DesignConstraints(xi_max=1.0, vehicle_budget=1.0)), InvalidArgumentError,
     r"constraints: expected constraints that"),
])
def test_errors_name_the_argument(kwargs, error, match):
    base = dict(beta0=2.0)
    base.update(kwargs)
    with pytest.raises(error, match=match):
        rd.optimize(np.asarray(rd.topologies.complete(6, 1.0)), P, **base)


def test_typed_objects_validate_their_fields():
    with pytest.raises(InvalidArgumentError, match=r"tau: expected a value >= 0 or an interval"):
        rd.Platoon(g=1.0, tau=-0.1)
    with pytest.raises(InvalidArgumentError, match=r"tau: expected .* with lo <= hi, got \(0.2, 0.1\)"):
        rd.Platoon(g=1.0, tau=(0.2, 0.1))
    with pytest.raises(InvalidArgumentError, match=r"g: expected a non-zero value, got 0.0"):
        rd.Platoon(g=0.0, tau=0.1)
    with pytest.raises(InvalidArgumentError, match=r"k_min: expected a value < k_max"):
        rd.DesignConstraints(k_min=2.0, k_max=1.0)
    with pytest.raises(InvalidTypeError, match=r"max_iter: expected an integer >= 1, got 2.5"):
        rd.DesignOptions(max_iter=2.5)
    with pytest.raises(InvalidArgumentError, match=r"hessian: expected one of \['auto', 'exact', 'dense', 'lbfgs'\]"):
        rd.DesignOptions(hessian="newton")
    with pytest.raises(InvalidArgumentError, match=r"objective\['max_sigma'\]: expected a weight > 0"):
        rd.Objective({"max_sigma": -1})


def test_keyword_conveniences_are_a_thin_layer_over_the_platoon(base10):
    a = rd.optimize(base10, P, beta0=2.2)
    b = rd.optimize(base10, g=1.5, tau=0.1, d=0.5, beta0=2.2)
    assert np.array_equal(a.weights, b.weights) and a.settings["platoon"] == b.settings["platoon"]
    with pytest.raises(InvalidArgumentError, match=r"g: expected either platoon= or the keywords"):
        rd.optimize(base10, P, g=1.0, beta0=2.2)


# ------------------------------------------------------------------------ results and I/O
def test_result_round_trips_with_typed_settings(tmp_path, path8):
    res = path8[0]
    res.save(tmp_path / "design.json")
    back = rd.DesignResult.load(tmp_path / "design.json")
    assert np.array_equal(back.weights, res.weights) and back.beta == res.beta
    assert back.settings["platoon"] == res.settings["platoon"] == P
    assert back.settings["options"] == res.settings["options"]
    assert back.settings["objective"] == res.settings["objective"]
    assert back.converged == res.converged and back.kkt_residual == res.kkt_residual
    res.write_graphml(tmp_path / "design.graphml")
    graph = nx.read_graphml(tmp_path / "design.graphml")
    assert graph.number_of_edges() == 7
    assert np.allclose(np.asarray(rd.as_weights(graph, order=[str(i) for i in range(1, 9)])), res.weights)


@pytest.mark.slow
def test_runs_are_deterministic_for_a_seed(base10):
    opts = rd.DesignOptions(n_starts=3, seed=7)
    mask = rd.topologies.communication_range(10, 3)
    a = rd.optimize(np.where(mask, base10, 0.0) + mask * 0.1, P, beta0=2.2, allowed=mask, options=opts)
    b = rd.optimize(np.where(mask, base10, 0.0) + mask * 0.1, P, beta0=2.2, allowed=mask, options=opts)
    assert np.array_equal(a.weights, b.weights) and a.seed == 7 and a.n_starts == 3
    assert np.array_equal(a.start_objectives, b.start_objectives)
    assert a.objective == min(a.start_objectives)


def test_design_objective_gradient_matches_finite_differences():
    n = 5
    w = np.asarray(rd.topologies.random_connected(n, p=0.6, seed=2)) * 1.2
    objective = rd.Objective({"softmax_collision": 1.0, "mean_detachment": 0.5, "pair_sigma": 2.0,
                              "max_sigma": 1.0, "mean_collision": 0.3}, pair=(2, 3), mu=1e-3, rho=1e-3)
    kw = dict(objective=objective, collision=COLLISION, detachment=rd.Detachment(a=2, h=3, eps=0.1))
    fun = jax.jit(lambda w, b: rd.design_objective(w, b, P, **kw))
    gw, gb = jax.jit(jax.grad(lambda w, b: rd.design_objective(w, b, P, **kw), argnums=(0, 1)))(w, 2.2)
    rows, cols = np.nonzero(np.triu(w, 1))
    for i, j in zip(rows, cols):
        e = np.zeros_like(w)
        e[i, j] = e[j, i] = 1e-6
        fd = (float(fun(w + e, 2.2)) - float(fun(w - e, 2.2))) / 2e-6
        assert float(gw[i, j] + gw[j, i]) == pytest.approx(fd, rel=1e-6, abs=1e-9)
    fd = (float(fun(w, 2.2 + 1e-6)) - float(fun(w, 2.2 - 1e-6))) / 2e-6
    assert float(gb) == pytest.approx(fd, rel=1e-6)
    assert float(rd.design_objective(w * 100, 2.2, P)) == np.inf


@pytest.mark.slow
def test_delay_free_design_with_a_budget():
    n = 6
    res = rd.optimize(np.asarray(rd.topologies.path(n, 1.0)), rd.Platoon(g=1.0, tau=0.0, d=1.0), beta0=1.0,
                      constraints=rd.DesignConstraints(total_budget=15.0, fix_beta=True))
    assert res.converged and res.min_margin == np.inf
    assert np.triu(res.weights, 1).sum() == pytest.approx(15.0, rel=1e-6)   # more gain always helps at τ = 0


@settings(max_examples=10, deadline=None)
@given(st.integers(min_value=0, max_value=2**31 - 1))
def test_a_random_start_never_ends_outside_s(seed):
    n = 6
    w = np.asarray(rd.topologies.random_connected(n, p=0.5, seed=seed)) * 3.0
    res = rd.optimize(w, P, beta0=2.0, allowed=rd.topologies.communication_range(n, 2))
    assert np.all(np.isfinite(res.sigma)) and res.min_margin >= 1e-3
    assert res.sigma.max() <= res.uniform_objective * (1 + 1e-12)



# --------------------------------------------------------------- certificate of unconverged solves
def test_an_unfinished_solve_is_certified_before_it_is_flagged_and_a_poor_point_stays_flagged():
    # an unconverged solve's final point gets the least-squares certificate (optimizer._solve_from); far from
    # the optimum (one iteration) it must fail it: the flag and the warning stay
    n = 6
    mask = np.asarray(rd.topologies.communication_range(n, 1), dtype=float)
    p = rd.Platoon(g=1.5, tau=0.1, d=0.5)
    with pytest.warns(rd.RiskDesignWarning, match="not converged .* raise options.max_iter"):
        early = rd.optimize(0.5 * mask, p, beta0=2.0, allowed=mask,
                            options=rd.DesignOptions(max_iter=1, uniform_guard=False))
    assert not early.converged and early.stop_reason == "max_iter" and early.kkt_residual > 1e-3


def test_one_common_gain_frontier_converges_to_an_independent_optimum():
    # one common gain r on a range-2 mask: a 2-variable problem (r, β), solved independently by Nelder-Mead
    # on the true objective max collision risk + μ Ξ (rd.sigma, rd.collision_risk, rd.effective_resistance)
    n, tau = 12, 0.1
    mask = np.asarray(rd.topologies.communication_range(n, 2), dtype=float)
    p, col = rd.Platoon(g=1.5, tau=tau, d=0.5), rd.Collision(c=1.5, eps=0.05)
    cons = rd.DesignConstraints(parametrization="scale")
    fr = rd.frontier(0.5 * mask, p, beta0=2.0, sweep="mu", values=[0.0005, 0.005], objective="max_collision",
                     allowed=mask, collision=col, constraints=cons)
    for mu, design in zip([0.0005, 0.005], fr.designs):
        assert design.converged and design.n_iter < 40

        def true_objective(x):
            w, beta = np.exp(x[0]) * mask, np.exp(x[1])
            sig = rd.sigma(w, g=1.5, tau=tau, beta=beta)
            risk = np.max(np.asarray(rd.collision_risk(sig, d=0.5, c=1.5, eps=0.05)))
            return risk + mu * float(rd.effective_resistance(w)) if np.isfinite(risk) else 1e300

        r0 = design.weights[mask > 0].mean()
        import scipy.optimize as so

        ref = so.minimize(true_objective, [np.log(r0) + 0.05, np.log(design.beta) - 0.05], method="Nelder-Mead",
                          options={"xatol": 1e-10, "fatol": 1e-13, "maxiter": 4000})
        assert design.objective == pytest.approx(ref.fun, rel=1e-7)


def test_a_stalled_solve_says_what_to_change():
    import types

    from riskdesign.design.optimizer import _warn_unconverged

    with pytest.warns(rd.RiskDesignWarning, match=r"KKT residual 2\.76e-08 > tol 1e-08, stop: stalled.*"
                                                  r"options\.hessian='exact'"):
        _warn_unconverged(types.SimpleNamespace(status="stalled", kkt=2.76e-8), rd.DesignOptions())
