"""Strength tests of riskdesign.design.uniform (issue 16): the best uniform-gain design, the guard of rd.optimize.

References, never uniform.py itself: brute-force searches over (r, β) of the
uniform designs r·A on the public functions (rd.sigma, rd.max_stable_s1,
rd.effective_resistance, rd.collision_risk, rd.event_rates) with scipy's
bounded Brent (a grid first, then both interval ends); the hard limit of
Lemma 2 (rd.sigma_star, rd.f_min) on all pairs; closed forms for Newton's
method on polynomials; σ of uniform designs through rd.sigma for gaps_tie.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize as so

import riskdesign as rd
from riskdesign.design import optimizer as D
from riskdesign.design import uniform as U

P = rd.Platoon(g=1.5, tau=0.1, d=0.5)
COLLISION = rd.Collision(c=1.5, eps=0.05)
N = 6
RANGE2 = rd.topologies.communication_range(N, 2)
ALL = ~np.eye(N, dtype=bool)


def _prob(mask, objective="max_sigma", constraints=None, platoon=P, beta0=2.0, collision=None, detachment=None):
    prob, _ = D._setup(mask * 1.0, platoon, beta0, objective, mask, collision, detachment, constraints, None,
                       g=None, tau=None, d=None)
    return prob


def _lam(w):
    return np.linalg.eigvalsh(np.diag(w.sum(1)) - w)


_SIGMA = {}


def _sigma_fn(mask, platoon=P):
    """A jitted σ(r, β) of the uniform design r·mask through the public rd.sigma."""
    key = (mask.tobytes(), mask.shape, platoon.g, platoon.tau_max)
    if key not in _SIGMA:
        unit = jnp.asarray(mask, dtype=jnp.float64)
        fn = jax.jit(lambda r, b: rd.sigma(r * unit, g=platoon.g, tau=platoon.tau_max, beta=b))
        _SIGMA[key] = lambda r, b: np.asarray(fn(float(r), float(b)))
    return _SIGMA[key]


def _margin(w, beta, tau):
    return float(rd.max_stable_s1(beta * tau)) - _lam(w)[-1] * tau


def _golden(fun, a, b):
    """Golden-section search on [a, b] down to adjacent floats: exact at kinks (a max of smooth σ_i), where
    Brent's relative tolerance sqrt(eps) leaves ~1e-8 in the value; returns (value, x)."""
    g = (math.sqrt(5.0) - 1.0) / 2.0
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = fun(c), fun(d)
    for _ in range(200):
        if b - a <= 4e-16 * max(abs(a), abs(b)):
            break
        if fc <= fd:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            fc = fun(c)
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            fd = fun(d)
    return min((fc, c), (fd, d))


def _reference(value, r_range, betas, *, grid=10):
    """min over β of min over r in r_range(β) of value(r, β): grids, then golden sections in the best cells.

    ``betas``: one β (fixed) or a grid of β (free; the inner minimum is smooth in β, refined by Brent on
    log β).  Interval ends are evaluated exactly.
    """
    def inner(beta):
        lo, hi = r_range(beta)
        if not hi > lo:
            return math.inf, None
        rs = np.linspace(lo, hi, grid)
        vals = [value(r, beta) for r in rs]
        k = int(np.argmin(vals))
        best = _golden(lambda r: value(r, beta), rs[max(k - 1, 0)], rs[min(k + 1, grid - 1)])
        return min(best, (vals[0], lo), (vals[-1], hi))

    if np.ndim(betas) == 0:
        v, r = inner(float(betas))
        return v, r, float(betas)
    betas = np.asarray(betas, dtype=float)
    outs = [inner(b)[0] for b in betas]
    k = int(np.argmin(outs))
    lo_b, hi_b = np.log(betas[max(k - 1, 0)]), np.log(betas[min(k + 1, betas.size - 1)])
    res = so.minimize_scalar(lambda lb: inner(math.exp(lb))[0], bounds=(lo_b, hi_b), method="bounded",
                             options={"xatol": 1e-10, "maxiter": 200})
    v, beta = min((inner(math.exp(res.x))[0], math.exp(res.x)), (outs[k], betas[k]))
    return v, inner(beta)[1], beta


def _r_range(mask, platoon=P, *, m_min=1e-3, k_min=0.0, k_max=math.inf, xi_max=None, vehicle_budget=None,
             total_budget=None):
    """The feasible r of r·mask at β from the constraints' definitions (Ξ by rd.effective_resistance)."""
    unit = mask.astype(float)
    lam_max = _lam(unit)[-1]
    tau = platoon.tau_max
    lo = k_min
    if xi_max is not None:   # Ξ(r A) = Ξ(A)/r <= xi_max
        lo = max(lo, float(rd.effective_resistance(unit)) / xi_max)
    hi = k_max
    if vehicle_budget is not None:   # r Σ_j A_ij <= K_i
        hi = min(hi, float(np.min(np.broadcast_to(vehicle_budget, (unit.shape[0],)) / unit.sum(1))))
    if total_budget is not None:     # r · (number of links) <= K
        hi = min(hi, total_budget / float(np.triu(unit, 1).sum()))

    def r_range(beta):
        top = hi if tau == 0 else min(hi, (float(rd.max_stable_s1(beta * tau)) - m_min) / (lam_max * tau))
        return max(lo, 1e-12), top
    return r_range


def _max_sigma(mask, platoon=P):
    sig = _sigma_fn(mask, platoon)
    return lambda r, b: float(np.max(sig(r, b)))


BETAS = 2.0 * np.geomspace(0.4, 3.0, 9)


@pytest.fixture(scope="module")
def range2_max_sigma():
    """Reference: min over (r, β) of max rd.sigma on the range-2 mask (n = 6), m_min = 1e-3."""
    return _reference(_max_sigma(RANGE2), _r_range(RANGE2), BETAS)


def _check_design(run, mask, beta, *, platoon=P, m_min=1e-3, beta_rel=1e-4):
    """The run's design is r·mask with β near the reference's, inside S with the margin.

    At a kink of max σ (two gaps tie) the minimum is flat along the kink: β is
    resolved to ~3e-5 only (the value to 1e-8)."""
    r = run.w[mask][0]
    assert np.all(run.w[mask] == r) and np.all(run.w[~mask] == 0) and r > 0
    assert run.beta == pytest.approx(beta, rel=beta_rel)
    if platoon.tau_max > 0:
        assert _margin(run.w, run.beta, platoon.tau_max) >= m_min
    return r


# ------------------------------------------------------------------ Newton's polish on closed forms
def test_newton_polish_reaches_the_minimum_of_a_smooth_function():
    """f = cosh(x0 - 0.3) + (x1 - 2)²(1 + x1²/10) + x0 x1/50: Newton from 1e-2 away reaches the root of the
    analytic gradient (scipy.optimize.root) to 1e-9."""
    def fun(x):
        return math.cosh(x[0] - 0.3) + (x[1] - 2) ** 2 * (1 + x[1] ** 2 / 10) + x[0] * x[1] / 50

    def grad(x):   # analytic
        return [math.sinh(x[0] - 0.3) + x[1] / 50,
                2 * (x[1] - 2) * (1 + x[1] ** 2 / 10) + (x[1] - 2) ** 2 * x[1] / 5 + x[0] / 50]

    ref = so.root(grad, [1.0, 2.0], tol=1e-15).x
    x, used = U._newton_polish(fun, ref + np.array([0.01, -0.01]))
    assert np.max(np.abs(x - ref)) <= 1e-9 and used > 5
    x1, _ = U._newton_polish(lambda v: math.cosh(v[0] - 0.3) + v[0] ** 4 / 7, np.array([0.45]))
    ref1 = so.brentq(lambda t: math.sinh(t - 0.3) + 4 * t ** 3 / 7, 0.0, 1.0, xtol=1e-15)
    assert abs(x1[0] - ref1) <= 1e-9


def test_newton_polish_keeps_the_point_where_newton_cannot_help():
    """A concave point, a kink |x| and a non-finite value: x is returned unchanged."""
    x0 = np.array([0.2, -0.1])
    assert np.array_equal(U._newton_polish(lambda v: -(v[0] ** 2) - v[1] ** 2, x0)[0], x0)
    # a saddle with a small negative curvature (-0.1): Newton's step would go to the saddle point (0.3, 0), which
    # is lower than x0 here, but a Hessian that is not positive definite stops the polish
    assert np.array_equal(U._newton_polish(lambda v: (v[0] - 0.3) ** 2 - 0.05 * v[1] ** 2, x0)[0], x0)
    assert np.array_equal(U._newton_polish(lambda v: abs(v[0] - 0.2) + abs(v[1] + 0.1), x0)[0], x0)
    assert np.array_equal(U._newton_polish(lambda v: math.inf, x0)[0], x0)
    # an asymmetric kink with f = 0 there: the difference step (h/6 to the right) raises f, so it is rejected
    assert np.array_equal(U._newton_polish(lambda v: max(v[0], -2.0 * v[0]), np.zeros(1))[0], np.zeros(1))
    # a quadratic with its minimum 0.05 away: one Newton step lands on it (central differences are exact)
    x, _ = U._newton_polish(lambda v: 3 * (v[0] - 0.25) ** 2 + (v[0] - 0.25) * (v[1] + 0.1) + 2 * (v[1] + 0.1) ** 2,
                            x0)
    assert np.max(np.abs(x - np.array([0.25, -0.1]))) <= 1e-9


def test_differences_are_the_derivatives_of_a_polynomial():
    """g and H of f = x0³ + 2 x0 x1 + 3 x1² + x1⁴ (analytic) from central differences (errors h²)."""
    def fun(x):
        return x[0] ** 3 + 2 * x[0] * x[1] + 3 * x[1] ** 2 + x[1] ** 4

    x = np.array([0.7, -0.4])
    grad, hess, used = U._differences(fun, x, fun(x))
    assert np.allclose(grad, [3 * 0.49 + 2 * -0.4, 2 * 0.7 + 6 * -0.4 + 4 * -0.064], atol=1e-9)
    assert np.allclose(hess, [[6 * 0.7, 2.0], [2.0, 6 + 12 * 0.16]], atol=1e-5)
    g1, h1, _ = U._differences(lambda v: v[0] ** 4, np.array([0.5]), 0.0625)
    assert g1 == pytest.approx([0.5], abs=1e-9) and h1[0, 0] == pytest.approx(3.0, abs=1e-5)


# ------------------------------------------------------------------ max σ, free and fixed β
@pytest.mark.parametrize("precise", [True, False])
def test_free_beta_max_sigma_is_the_brute_force_uniform_optimum(range2_max_sigma, precise):
    """Range-2 mask, β free: the value equals the brute-force min over (r, β) of max rd.sigma (rel 1e-8)."""
    ref, r_ref, beta_ref = range2_max_sigma
    run = U.best_uniform(_prob(RANGE2), precise=precise)
    assert run.status == "uniform"
    r = _check_design(run, RANGE2, beta_ref)
    assert r == pytest.approx(r_ref, rel=1e-4)
    assert run.value == pytest.approx(ref, rel=1e-8)
    assert run.value >= ref * (1 - 1e-9)
    # the reported value is max σ of the returned design (independent re-evaluation)
    assert run.value == pytest.approx(float(np.max(rd.sigma(run.w, g=P.g, tau=P.tau_max, beta=run.beta))),
                                      rel=1e-12)


@pytest.mark.parametrize("precise", [True, False])
def test_fixed_beta_max_sigma_is_the_brute_force_optimum_in_r(precise):
    """β fixed at β0 = 2.7: Brent's result equals the brute-force min over r of max rd.sigma (rel 2e-8, and 3e-6
    for precise=False: at a kink the error is linear in Brent's xatol, 1e-5 or 1e-4 in the sigmoid coordinate)."""
    mask, beta0 = RANGE2, 2.7
    ref, r_ref, _ = _reference(_max_sigma(mask), _r_range(mask), beta0)
    run = U.best_uniform(_prob(mask, constraints=rd.DesignConstraints(fix_beta=True), beta0=beta0),
                         precise=precise)
    assert run.beta == beta0
    r = _check_design(run, mask, beta0)
    assert r == pytest.approx(r_ref, rel=1e-4)
    assert run.value == pytest.approx(ref, rel=2e-8 if precise else 3e-6) and run.value >= ref * (1 - 1e-11)


def test_the_loose_search_is_cheaper_than_the_precise_one():
    """precise=False exists to save evaluations (the guard and a start): fewer than precise=True, free and fixed β."""
    for c in (None, rd.DesignConstraints(fix_beta=True)):
        prob = _prob(RANGE2, constraints=c)
        assert U.best_uniform(prob, precise=False).evaluations < U.best_uniform(prob).evaluations


def test_all_pairs_reach_the_hard_limit_at_its_argmin():
    """All pairs (every σ_i ties): max σ = rd.sigma_star(g, τ) to 1e-13 at λτ = s1, βτ = s2 of rd.f_min (1e-7)."""
    run = U.best_uniform(_prob(ALL))
    star = float(rd.sigma_star(P.g, P.tau_max))
    _, s1, s2 = rd.f_min()
    r = _check_design(run, ALL, s2 / P.tau_max)
    assert abs(run.value / star - 1) <= 1e-13
    assert r * N * P.tau_max == pytest.approx(s1, rel=1e-7)   # every non-zero eigenvalue of r·K_n is r n
    assert run.beta * P.tau_max == pytest.approx(s2, rel=1e-7)
    loose = U.best_uniform(_prob(ALL), precise=False)
    assert abs(loose.value / star - 1) <= 1e-9 and loose.value >= star * (1 - 1e-13)
    # m_min = 0.28 just below the optimum's margin max_stable_s1(s2) - s1 = 0.2907: not binding, but the optimum
    # is at 99 % of the interval [0, r_hi(β)], so the search's r_hi and the reported design's must agree
    assert float(rd.max_stable_s1(s2)) - s1 > 0.28
    near = U.best_uniform(_prob(ALL, constraints=rd.DesignConstraints(m_min=0.28)))
    assert abs(near.value / star - 1) <= 1e-13
    assert near.w[ALL][0] * N * P.tau_max == pytest.approx(s1, rel=1e-8)
    assert near.beta * P.tau_max == pytest.approx(s2, rel=1e-8)


def test_all_pairs_with_fixed_beta_is_the_minimum_of_f_in_s1():
    """All pairs, β fixed: σ = g sqrt(2 τ³ f(s1, βτ)/(2π)) minimised over s1 by scipy on rd.f (rel 1e-13)."""
    beta0 = 3.0
    s2 = beta0 * P.tau_max
    top = float(rd.max_stable_s1(s2))
    res = so.minimize_scalar(lambda s: float(rd.f(s, s2)), bounds=(0.2, top - 1e-3), method="bounded",
                             options={"xatol": 1e-12})
    ref = abs(P.g) * math.sqrt(2 * P.tau_max ** 3 * res.fun / (2 * math.pi))
    run = U.best_uniform(_prob(ALL, constraints=rd.DesignConstraints(fix_beta=True), beta0=beta0))
    r = _check_design(run, ALL, beta0)
    assert abs(run.value / ref - 1) <= 1e-13
    assert r * N * P.tau_max == pytest.approx(res.x, rel=1e-6)


# ------------------------------------------------------------------ constraints that bind
CONSTRAINED = {
    "xi_max": dict(xi_max=4.5),             # r >= Ξ(A)/4.5 = 2.47 above the free optimum 2.32
    "k_min": dict(k_min=2.45),
    "k_max": dict(k_max=0.6),                # below 1: the lower end of the interval is 0 without k_min, xi_max
    "vehicle_budget": dict(vehicle_budget=(9.0, 6.0, 7.0, 8.0, 9.0, 9.0)),   # vehicle 2 (degree 3): r <= 2
    "total_budget": dict(total_budget=12.0),   # 9 links: r <= 4/3
    "m_min": dict(m_min=0.9),                 # the optimum on the stability margin (r = 0.9644, β = 2.033)
    # k_min just below that optimum: for β > ~2.04 no r is feasible, while r = 1 is still stable with a
    # margin < m_min and a smaller σ (such points must not be accepted)
    "m_min_and_k_min": dict(m_min=0.9, k_min=0.96),
}


@pytest.mark.parametrize("name", sorted(CONSTRAINED))
def test_binding_constraints_give_the_brute_force_optimum_on_the_bound(name, range2_max_sigma):
    """Each constraint active at the optimum: the value is the brute-force min over its feasible (r, β) (1e-8),
    the design meets it (Ξ by rd.effective_resistance, sums of weights, margin), and it is worse than free."""
    kw = CONSTRAINED[name]
    m_min = kw.get("m_min", 1e-3)
    ref, r_ref, beta_ref = _reference(_max_sigma(RANGE2), _r_range(RANGE2, **kw), BETAS)
    run = U.best_uniform(_prob(RANGE2, constraints=rd.DesignConstraints(**kw)))
    r = _check_design(run, RANGE2, beta_ref, m_min=m_min)
    assert ref > range2_max_sigma[0] * (1 + 1e-3)   # the constraint binds
    # the margin is kept with a relative 1e-6 to spare: on the margin the value may be that much above
    tol = 2e-6 if "m_min" in kw else 1e-8
    assert run.value == pytest.approx(ref, rel=tol) and run.value >= ref * (1 - 1e-9)
    assert r == pytest.approx(r_ref, rel=1e-5)
    w = run.w
    if "xi_max" in kw:
        assert float(rd.effective_resistance(w)) <= kw["xi_max"] * (1 + 1e-12)
        assert float(rd.effective_resistance(w)) == pytest.approx(kw["xi_max"], rel=1e-9)
    if "k_min" in kw:
        assert r >= kw["k_min"]
        assert name != "k_min" or r == pytest.approx(kw["k_min"], rel=1e-9)
    if "k_max" in kw:
        assert r <= kw["k_max"] and r == pytest.approx(kw["k_max"], rel=1e-9)
    if "vehicle_budget" in kw:
        assert np.all(w.sum(1) <= np.asarray(kw["vehicle_budget"]) * (1 + 1e-12))
        assert np.min(np.asarray(kw["vehicle_budget"]) - w.sum(1)) == pytest.approx(0.0, abs=1e-8)
    if "total_budget" in kw:
        assert np.triu(w, 1).sum() <= kw["total_budget"] * (1 + 1e-12)
        assert np.triu(w, 1).sum() == pytest.approx(kw["total_budget"], rel=1e-9)
    if "m_min" in kw:
        assert _margin(w, run.beta, P.tau_max) == pytest.approx(m_min, rel=1e-5)


def test_a_lower_beta_bound_binds():
    """β_min = 4.5 above the free optimum β ≈ 2.5: β = β_min and the value is the brute-force min over r there."""
    c = rd.DesignConstraints(beta_min=4.5)
    ref, _, _ = _reference(_max_sigma(RANGE2), _r_range(RANGE2), 4.5)
    run = U.best_uniform(_prob(RANGE2, constraints=c, beta0=5.0))
    _check_design(run, RANGE2, 4.5)
    assert run.beta == pytest.approx(4.5, rel=1e-12)
    assert run.value == pytest.approx(ref, rel=1e-8) and run.value >= ref * (1 - 1e-11)


def test_delay_free_platoon_takes_the_largest_gain_and_beta():
    """τ = 0: σ² = g² Σ u²/(2 r² λ² β) falls in r and β, so the optimum is (k_max, β_max); value by rd.sigma.
    The stability margin m_min (here 2 > max_stable_s1(0)) does not apply without delay."""
    platoon = rd.Platoon(g=1.5, tau=0.0, d=0.5)
    c = rd.DesignConstraints(k_max=1.7, beta_max=3.0, m_min=2.0)
    run = U.best_uniform(_prob(RANGE2, constraints=c, platoon=platoon))
    ref = float(np.max(rd.sigma(1.7 * RANGE2, g=1.5, tau=0.0, beta=3.0)))
    r = _check_design(run, RANGE2, 3.0, platoon=platoon)
    assert r == pytest.approx(1.7, rel=1e-9) and run.beta == pytest.approx(3.0, rel=1e-12)
    assert run.value == pytest.approx(ref, rel=1e-9) and run.value >= ref * (1 - 1e-12)
    fixed = U.best_uniform(_prob(RANGE2, constraints=rd.DesignConstraints(k_max=1.7, fix_beta=True),
                                 platoon=platoon))
    assert fixed.value == pytest.approx(float(np.max(rd.sigma(1.7 * RANGE2, g=1.5, tau=0.0, beta=2.0))), rel=1e-9)


@pytest.mark.parametrize("constraints", [rd.DesignConstraints(xi_max=1.0, vehicle_budget=1.0),
                                         rd.DesignConstraints(m_min=2.5),
                                         rd.DesignConstraints(k_min=3.0),
                                         rd.DesignConstraints(k_min=2.7, fix_beta=True)])
def test_no_feasible_uniform_design_gives_none(constraints):
    """Infeasible by the definitions at every allowed β (Ξ >= Ξ(A)/(K_i/deg_i); m_min above max_stable_s1;
    k_min above the stable range (π/2 - m_min)/(λ_max τ) at β -> 0; k_min above r_hi(β0) with β fixed): None."""
    r_range = _r_range(RANGE2, **{k: getattr(constraints, k) for k in ("m_min", "k_min", "k_max", "xi_max")},
                       vehicle_budget=constraints.vehicle_budget)
    betas = [2.0] if constraints.fix_beta else [2e-9, 1e-3, 0.1, 1.0, 2.0]
    assert all(not r_range(b)[1] > r_range(b)[0] for b in betas)
    assert U.best_uniform(_prob(RANGE2, constraints=constraints)) is None


def test_a_problem_feasible_only_below_beta0_finds_the_optimum_there():
    """k_min = 2.7 above r_hi(β0 = 2) = 2.65 but below r_hi(1) = 2.81: the brute-force optimum over the
    feasible (r, β) (1e-8), with r >= k_min and the margin."""
    kw = dict(k_min=2.7)
    assert not _r_range(RANGE2, **kw)(2.0)[1] > 2.7 and _r_range(RANGE2, **kw)(1.0)[1] > 2.7
    ref, r_ref, beta_ref = _reference(_max_sigma(RANGE2), _r_range(RANGE2, **kw), 2.0 * np.geomspace(0.2, 1.0, 9))
    run = U.best_uniform(_prob(RANGE2, constraints=rd.DesignConstraints(**kw)))
    r = _check_design(run, RANGE2, beta_ref)
    assert r >= 2.7 and r == pytest.approx(r_ref, rel=1e-5)
    assert run.value == pytest.approx(ref, rel=1e-8) and run.value >= ref * (1 - 1e-9)


class _Beta:
    """The fields of an Instance that _feasible_start reads."""

    def __init__(self, beta0, beta_lo, free_beta=True):
        self.beta0, self.beta_lo, self.free_beta = beta0, beta_lo, free_beta


@pytest.mark.parametrize("beta_c, beta_lo", [(0.7, 1e-3), (1.5, 1e-3), (0.3, 0.2), (5.0, 1e-3), (1e-4, 1e-3)])
def test_feasible_start_bisects_for_the_largest_feasible_beta(beta_c, beta_lo):
    """A stand-in design feasible for β <= β_c only: the start is log(β_c/β0) - 0.5 (bisection, to 1e-10) or
    log(β_min/β0) if that is nearer; 0 if β0 is feasible; None if β_min is not or β is fixed."""
    beta0 = 2.0
    prob = _Beta(beta0, beta_lo)

    def design(x):
        beta = beta0 * math.exp(x[1])
        return (1.0 if beta <= beta_c else None), beta

    start = U._feasible_start(design, prob)
    if beta_c >= beta0:
        assert np.array_equal(start, np.zeros(2))
    elif beta_c < beta_lo:
        assert start is None
    else:
        expected = max(math.log(beta_lo / beta0), math.log(beta_c / beta0) - 0.5)
        assert start.shape == (2,) and start[0] == 0.0
        assert start[1] == pytest.approx(expected, abs=1e-10)
        assert design(start)[0] is not None
    fixed = U._feasible_start(design, _Beta(beta0, beta_lo, free_beta=False))
    assert fixed is None if beta_c < beta0 else np.array_equal(fixed, np.zeros(2))


def test_a_narrow_feasible_interval_is_accepted():
    """k_min = 1, k_max = 1.0001 (feasible by the definitions): the design is inside [k_min, k_max]."""
    c = rd.DesignConstraints(k_min=1.0, k_max=1.0001, fix_beta=True)
    run = U.best_uniform(_prob(RANGE2, constraints=c))
    r = run.w[RANGE2][0]
    assert 1.0 <= r <= 1.0001
    ref, _, _ = _reference(_max_sigma(RANGE2), _r_range(RANGE2, k_min=1.0, k_max=1.0001), 2.0)
    assert run.value == pytest.approx(ref, rel=1e-9)


# ------------------------------------------------------------------ other objectives
def test_max_collision_has_the_max_sigma_argmin_and_the_value_at_risk(range2_max_sigma):
    """max_collision: rd.collision_risk (finite branch d/(d - κσ√2) - c) of the brute-force max-σ optimum (1e-7)."""
    ref, _, beta_ref = range2_max_sigma
    run = U.best_uniform(_prob(RANGE2, objective="max_collision", collision=COLLISION))
    _check_design(run, RANGE2, beta_ref)
    risk = float(rd.collision_risk(ref, d=P.d, c=COLLISION.c, eps=COLLISION.eps))
    assert risk > 0
    assert run.value == pytest.approx(risk, rel=1e-7)


@pytest.mark.parametrize("objective, reduce", [
    (rd.Objective("mean_sigma"), np.mean),
    (rd.Objective("softmax_sigma", temperature=0.2), lambda s: np.mean(s ** 5.0) ** 0.2),   # power mean 1/T = 5
    (rd.Objective("pair_sigma", pair=(3, 4)), lambda s: s[2]),
])
def test_smooth_reductions_of_sigma_are_the_brute_force_optimum(objective, reduce):
    """mean σ, the power mean of order 1/T and one pair's σ (rd.sigma), minimised by brute force (rel 1e-9)."""
    sig = _sigma_fn(RANGE2)
    ref, _, beta_ref = _reference(lambda r, b: float(reduce(sig(r, b))), _r_range(RANGE2), BETAS)
    run = U.best_uniform(_prob(RANGE2, objective=objective))
    _check_design(run, RANGE2, beta_ref)
    assert run.value == pytest.approx(ref, rel=1e-9) and run.value >= ref * (1 - 1e-11)


def test_xi_and_gain_cost_terms_and_link_costs():
    """max σ + μΞ + ρΣk + Σρ_e k_e with Ξ by rd.effective_resistance (Ξ(rA) = Ξ(A)/r), by brute force (1e-9)."""
    mu, rho, rho_links = 0.01, 0.004, np.linspace(0.001, 0.009, 9)
    unit = RANGE2.astype(float)
    xi1, links = float(rd.effective_resistance(unit)), float(np.triu(unit, 1).sum())
    sig = _sigma_fn(RANGE2)

    def value(r, b):
        return float(np.max(sig(r, b))) + mu * xi1 / r + rho * r * links + r * float(np.sum(rho_links))

    ref, r_ref, beta_ref = _reference(value, _r_range(RANGE2), BETAS)
    prob = _prob(RANGE2, objective=rd.Objective("max_sigma", mu=mu, rho=rho))
    prob = dataclasses.replace(prob, rho_links=rho_links)
    run = U.best_uniform(prob)
    r = _check_design(run, RANGE2, beta_ref)
    assert r == pytest.approx(r_ref, rel=1e-4)
    assert run.value == pytest.approx(ref, rel=1e-9) and run.value >= ref * (1 - 1e-11)
    plain, _, _ = _reference(_max_sigma(RANGE2), _r_range(RANGE2), BETAS)
    assert ref > plain * 1.01   # the terms matter


def test_max_rate_with_fixed_beta_is_the_brute_force_optimum():
    """max_rate (log of the largest events per hour, rd.event_rates by Rice's formula), β fixed, by brute force."""
    platoon = rd.Platoon(g=1.0, tau=0.1, d=1.0)
    collision, detachment = rd.Collision(c=2.0, eps=0.05), rd.Detachment(a=2.0, h=2.0, eps=0.05)
    unit = RANGE2.astype(float)
    delta = min(1.0 - 1.0 / 2.0, 2.0 * 1.0 - 1.0 / 2.0 - 1.0)   # distances d - d/c and a d - 1/h - d

    def value(r, b):
        w = r * unit
        if np.max(np.asarray(rd.sigma(w, g=1.0, tau=0.1, beta=b))) > delta:
            return math.inf
        rates = rd.event_rates(w, g=1.0, tau=0.1, beta=b, d=1.0, c=2.0, a=2.0, h=2.0)
        return float(np.log(np.max(np.asarray(rates.collision_rate + rates.detachment_rate))))

    # k bounds keep every σ_i below Δ on the whole interval (see the notes: with β fixed and the rate cap
    # cutting both ends of the interval, Brent on (-30, 30) finds no finite value)
    ref, r_ref, _ = _reference(value, _r_range(RANGE2, platoon, k_min=1.5, k_max=2.55), 2.0)
    assert np.isfinite(value(1.5, 2.0)) and np.isfinite(value(2.55, 2.0))
    run = U.best_uniform(_prob(RANGE2, objective="max_rate",
                               constraints=rd.DesignConstraints(fix_beta=True, k_min=1.5, k_max=2.55),
                               platoon=platoon, collision=collision, detachment=detachment))
    r = _check_design(run, RANGE2, 2.0, platoon=platoon)
    assert r == pytest.approx(r_ref, rel=1e-4)
    assert run.value == pytest.approx(ref, abs=1e-6) and run.value >= ref - 1e-11   # Brent at a kink: linear
    # without the k bounds the rate cap makes both ends of the interval infinite: Brent's first points were
    # both there and the result was +inf (fixed by a coarse grid before Brent); the optimum is the same one
    unbounded = U.best_uniform(_prob(RANGE2, objective="max_rate", constraints=rd.DesignConstraints(fix_beta=True),
                                     platoon=platoon, collision=collision, detachment=detachment))
    ref_free, _, _ = _reference(value, _r_range(RANGE2, platoon), 2.0)
    assert np.isfinite(unbounded.value) and unbounded.value == pytest.approx(ref_free, abs=1e-6)


def test_max_rate_with_free_beta_never_takes_a_point_without_a_feasible_gain():
    """max_rate, β free, m_min = 0.9 and k_min = 0.96 (no r feasible for β > ~2.04, where r = 1 is stable with a
    smaller σ): the design meets both (eigvalsh, rd.max_stable_s1), its value is rd.event_rates' log max rate,
    and it is no worse than the brute-force optimum in r at β0 (fixed β is a restriction)."""
    platoon = rd.Platoon(g=1.0, tau=0.1, d=1.0)
    collision, detachment = rd.Collision(c=2.0, eps=0.05), rd.Detachment(a=2.0, h=2.0, eps=0.05)
    unit = RANGE2.astype(float)

    def value(r, b):
        rates = rd.event_rates(r * unit, g=1.0, tau=0.1, beta=b, d=1.0, c=2.0, a=2.0, h=2.0)
        return float(np.log(np.max(np.asarray(rates.collision_rate + rates.detachment_rate))))

    c = rd.DesignConstraints(m_min=0.9, k_min=0.96)
    run = U.best_uniform(_prob(RANGE2, objective="max_rate", constraints=c, platoon=platoon, collision=collision,
                               detachment=detachment))
    r = run.w[RANGE2][0]
    assert r >= 0.96 and _margin(run.w, run.beta, 0.1) >= 0.9
    assert run.value == pytest.approx(value(r, run.beta), abs=1e-9)
    at_beta0, _, _ = _reference(value, _r_range(RANGE2, platoon, m_min=0.9, k_min=0.96), 2.0, grid=6)
    assert run.value <= at_beta0 + 1e-9


# ------------------------------------------------------------------ gaps_tie
def _links(n, pairs):
    mask = np.zeros((n, n), dtype=bool)
    for i, j in pairs:
        mask[i, j] = mask[j, i] = True
    return mask


def _octahedron(matching):
    mask = ~np.eye(6, dtype=bool)
    for i, j in matching:
        mask[i, j] = mask[j, i] = False
    return mask


@pytest.mark.parametrize("mask", [
    ALL, np.asarray(rd.topologies.p_cycle(7, 1, 1.0)) > 0, np.asarray(rd.topologies.p_cycle(8, 2, 1.0)) > 0,
    _octahedron([(0, 3), (1, 4), (2, 5)]), _octahedron([(0, 1), (2, 3), (4, 5)]),
    rd.topologies.communication_range(7, 1), rd.topologies.communication_range(7, 2), ~np.eye(2, dtype=bool),
    _links(3, [(0, 2), (1, 2)]), _links(3, [(0, 1), (1, 2)]), _links(4, [(0, 1), (0, 2), (0, 3)])])
@pytest.mark.parametrize("scale", [1.0, 1e6, 1e-6])
def test_gaps_tie_iff_uniform_designs_have_equal_sigma(mask, scale):
    """Tie iff rd.sigma of r·A has equal entries at several (r, β); the eigenpairs of any multiple of A."""
    sig = [np.asarray(rd.sigma(r * mask.astype(float), g=1.0, tau=0.05, beta=b)) for r, b in
           [(0.3, 1.5), (1.1, 2.5), (2.0, 4.0)]]
    tie = all(np.ptp(s) <= 1e-12 * s.max() for s in sig)
    assert tie == all(np.ptp(s) <= 1e-12 * s.max() for s in sig[:1])   # a tie at one point is a tie everywhere
    w = scale * mask.astype(float)
    lam, q = np.linalg.eigh(np.diag(w.sum(1)) - w)
    assert U.gaps_tie(lam, q) is tie
