r"""Risk-aware design of platoon communication graphs: :func:`optimize`.

:func:`optimize` chooses the weights of the allowed links (and β) that
minimise an :class:`~riskdesign.Objective` of the gap standard deviations
(Theorem 2), the collision risks (``eq: riskcolformula``) or the detachment
risks (``eq: riskampformula``), optionally traded against Ξ (``eq: graphr``)
and Σk, under :class:`~riskdesign.DesignConstraints`, with every mode inside
the stability region S with margin ``m_min``.

How
---
1. The start is restricted to the allowed links and scaled into S
   (:func:`riskdesign.design.feasibility.restore_into_s`).
2. The **best uniform-gain design** on the same links (one common weight r
   and β, :mod:`riskdesign.design.uniform`) is computed first: it is the natural start and the guard — the
   returned design is never worse than it (a warning says so when the
   solver's design was, and the uniform one is returned).  On a symmetric
   mask (every uniform design has equal σ_i: all pairs, rings) it is first
   *certified* (:func:`riskdesign.design.solver.certify`): a KKT residual of
   the full problem at most ``options.tol`` returns it as converged without
   a solve (on all pairs it is the optimum, Lemma 2).
3. The design problem is solved as a smooth nonlinear program
   (:mod:`riskdesign.design.objective`: epigraph form for ``max_*`` terms,
   smooth stability and connectivity constraints, bounds, budgets) by the
   primal-dual interior-point method of :mod:`riskdesign.design.solver`, with
   the exact Hessian of the Lagrangian (second-order Daleckii–Krein,
   :func:`riskdesign.model.sensitivity.lagrangian_hessian`) where it is
   affordable and BFGS beyond.
4. The result is re-evaluated by the public :func:`riskdesign.sigma`; a
   delay interval's design is certified on a grid of delays; ``converged``
   means the KKT residual is below ``options.tol``, and anything else emits a
   :class:`~riskdesign.RiskDesignWarning` that says what to change.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
import warnings
from typing import Callable

import jax.numpy as jnp
import numpy as np

from .._config import ensure_float64
from .._validation import check_scalar
from ..errors import InvalidArgumentError, InvalidGraphError, RiskDesignWarning
from ..kernel.stability import max_stable_s1
from ..model.graph import as_weights, unchecked_laplacian
from ..model.parameters import Platoon, resolve_platoon
from ..risk.specs import Collision, Detachment
from ..risk.tail import gaussian_shortfall_factors
from . import feasibility
from .instance import HISTORY_COLUMNS, Instance, Run, true_values, xi_of
from .objective import Layout, build_nlp, objective_value, risk_cuts, risk_loads, unpack
from .problem import DesignConstraints, DesignOptions, Objective, as_objective
from .result import DesignResult
from .uniform import best_uniform, gaps_tie, mask_modes
from .solver import (STATUS, SolverOptions, certify, in_background, phase_one, point_program, prepare, solve)

__all__ = ["optimize", "design_objective"]

#: the same for one common gain (2-3 variables, where BFGS is cheap): ~0.3 s per Hessian at most
_SCALE_EXACT_HESSIAN_FLOPS = 1e9
_SAFE_EPS = 0.25  # stand-in ε of an unused risk term (keeps the unused branch finite)


# ---------------------------------------------------------------------------- inputs
def _risk_params(objective: Objective, collision, detachment, platoon: Platoon) -> dict:
    """Risk constants of the surrogates; errors name what a risk term is missing."""
    needs = set(objective.quantities)
    for quantity, spec, cls in (("collision", collision, Collision), ("detachment", detachment, Detachment)):
        if spec is not None and not isinstance(spec, cls):
            raise InvalidArgumentError(f"{quantity}: expected a riskdesign.{cls.__name__}, got {type(spec).__name__}")
        used = quantity in needs or (quantity == "collision" and needs & {"avar", "evar"})
        if used:
            if spec is None:
                raise InvalidArgumentError(f"{quantity}: expected a riskdesign.{cls.__name__}(...) for a *_{quantity} "
                                           f"objective, got None" if quantity in needs else
                                           f"{quantity}: expected a riskdesign.{cls.__name__}(...) (its eps) for a "
                                           "*_avar or *_evar objective, got None")
            if not spec.eps < 0.5:
                raise InvalidArgumentError(f"{quantity}.eps: expected a value < 0.5 for a *_{quantity} objective "
                                           f"(at eps >= 0.5 the risk is 0 for every design), got {spec.eps!r}")
            platoon.require_d(f"a *_{quantity} objective")
    d = platoon.d if platoon.d is not None else 1.0
    c = collision if collision is not None else Collision(c=1.0, eps=_SAFE_EPS)
    h = detachment if detachment is not None else Detachment(a=2.0, h=1.0, eps=_SAFE_EPS)
    # an unused detachment spec with a = 1 has no finite branch: a stand-in keeps the constants finite
    a = h.a if h.a > 1.0 else 2.0
    par = {"d": d, "c": c.c, "eps_c": c.eps if c.eps < 0.5 else _SAFE_EPS, "a": a, "h": h.h,
           "eps_d": h.eps if h.eps < 0.5 else _SAFE_EPS}
    par.update(risk_cuts(par), **_tail_factors(c.eps), **_rate_constants(needs, collision, detachment, platoon))
    return par


def _tail_factors(eps: float) -> dict:
    """AVaR and EVaR of a N(0, 1) shortfall at level ε (:mod:`riskdesign.risk.tail`): σ times these."""
    factors = gaussian_shortfall_factors(eps)
    return {"avar_factor": factors["avar"], "evar_factor": factors["evar"]}


def _rate_constants(needs, collision, detachment, platoon) -> dict:
    """Rice-formula constants: distances Δ = |u - d| of the event levels (:func:`riskdesign.crossing_level`)."""
    if "rate" not in needs:
        return {"rate_log_k": 0.0, "rate_distance": np.ones(2), "rate_log_use": np.zeros(2), "rate_cap": 1.0}
    from ..risk.rates import crossing_level

    if collision is None and detachment is None:
        raise InvalidArgumentError("collision: expected a riskdesign.Collision(...) or detachment= for a *_rate "
                                   "objective (the events to count), got neither")
    d = platoon.require_d("a *_rate objective")
    distance, use = np.ones(2), np.full(2, -np.inf)
    if collision is not None:
        distance[0], use[0] = d - float(crossing_level(event="collision", d=d, c=collision.c)), 0.0
        if not distance[0] > 0:
            raise InvalidArgumentError(f"collision.c: expected c > 1 for a *_rate objective (the collision level "
                                       f"d/c below the target gap), got {collision.c!r}")
    if detachment is not None:
        level = float(crossing_level(event="detachment", d=d, a=detachment.a, h=detachment.h))
        distance[1], use[1] = level - d, 0.0
        if not distance[1] > 0:
            raise InvalidArgumentError(f"detachment: expected a*d - 1/h > d for a *_rate objective (the detachment "
                                       f"level above the target gap), got a={detachment.a!r}, h={detachment.h!r}, "
                                       f"d={d!r}")
    cap = float(np.min(distance[np.isfinite(use)]))
    return {"rate_log_k": math.log(3600.0 / (2.0 * math.pi)), "rate_distance": distance,
            "rate_log_use": np.where(np.isfinite(use), 0.0, -1e300), "rate_cap": cap}


def _start_matrix(weights0) -> np.ndarray:
    w = np.asarray(as_weights(weights0), dtype=np.float64)
    return w


def _pair_index(objective: Objective, n: int) -> int:
    if objective.pair is None:
        return 0
    lo, hi = objective.pair
    if hi > n:
        raise InvalidArgumentError(f"pair: expected successive vehicles (i, i+1) with 1 <= i < {n}, "
                                   f"got {objective.pair!r}")
    return lo - 1


#: the largest over-estimate 2 T log(n - 1) τ of λ_max τ by the solver's smooth bound Λ_T (the default m_min)
_LSE_SLACK = 1e-3


def _beta_bounds(constraints: DesignConstraints, beta0: float):
    lo = constraints.beta_min if constraints.beta_min is not None else 1e-9 * beta0
    hi = constraints.beta_max if constraints.beta_max is not None else math.inf
    if not lo <= beta0 <= hi:
        raise InvalidArgumentError(f"beta0: expected a value in [beta_min, beta_max] = [{lo!r}, {hi!r}], got {beta0!r}")
    return lo, hi


# --------------------------------------------------------------------------- problem
def _params(prob: Instance, k_start: np.ndarray, beta: float, lay: Layout, k_scale: float) -> dict:
    """The NLP's data for a start (scales chosen so that every variable and row is O(1))."""
    tau = prob.tau
    n = prob.n
    m_min = prob.constraints.m_min
    p = dict(prob.risk, rows=jnp.asarray(prob.rows), cols=jnp.asarray(prob.cols), k_scale=k_scale,
             k0=jnp.asarray(k_start), beta_scale=beta, beta_fixed=beta, g=float(prob.platoon.g), tau=tau,
             temperature=prob.objective.temperature, mu=prob.objective.mu, rho=prob.objective.rho,
             xi_max=prob.constraints.xi_max or 1.0, budget=jnp.asarray(prob.budget_vector()),
             total_budget=prob.constraints.total_budget or 1.0, m_min=m_min,
             m_min_ip=m_min * (1 + 1e-6) + 1e-7,
             # Λ_T over-estimates λ_max by at most T log(n-1): keep that below m_min/2 and below _LSE_SLACK/2 (in
             # units of λτ).  Tied to m_min alone, a large margin made a loose bound: m_min = 0.3 (n = 12, range 3)
             # gave margin 0.376 and max σ 4.3 % above the optimum with margin 0.3 (independent review)
             lse_temperature=(min(m_min, _LSE_SLACK) / (2.0 * tau * math.log(max(n - 1, 2)))) if tau > 0 else 1.0,
             f_scale=1.0, load_scale=jnp.ones(len(lay.max_terms)), load_shift=jnp.zeros(len(lay.max_terms)),
             rho_links=jnp.asarray(prob.rho_links if prob.rho_links is not None else np.zeros(prob.rows.size)))
    return p


# ------------------------------------------------------------------------------ solve
def _build(prob: Instance, w_start: np.ndarray, beta_start: float, scale: bool, *, scaled: bool = True):
    """The NLP, scaled start, bounds, data and solver options of one solve.

    ``scaled=False`` leaves the objective and load scales at 1: the same
    shapes (and compiled programs), without evaluating σ — enough for
    :func:`~riskdesign.design.solver.prepare`.
    """
    hessian = _hessian_kind(prob, scale)
    lay = prob.layout(scale=scale, exact=hessian == "exact")
    k_start = w_start[prob.rows, prob.cols]
    positive = k_start[k_start > 0]
    k_scale = float(positive.mean()) if positive.size else 1.0
    if not scale:
        # strictly inside k >= k_min: zero weights on allowed links start at a small positive value
        k_start = np.maximum(k_start, prob.constraints.k_min + 1e-3 * k_scale)
    p = _params(prob, k_start, beta_start, lay, k_scale)
    z0, lower, upper = _variables(prob, lay, k_start, k_scale, beta_start)
    if scaled:
        p = _scale_objective(prob, lay, p, z0)
    opts = SolverOptions(tol=prob.options.tol, max_iter=prob.options.max_iter, hessian=hessian,
                         memory=prob.options.memory, mu0=_initial_mu(lay))
    return build_nlp(lay), z0, lower, upper, p, lay, opts


def _initial_mu(lay: Layout) -> float:
    """The first barrier parameter: 0.1 shared by the epigraph rows (0.1 / their number).

    On the central path each epigraph row keeps a slack μ / y_i and the
    multipliers of one term sum to its weight, so the variable t sits about
    μ·(rows) above the largest load: with IPOPT's default μ0 = 0.1 and 299
    rows (n = 300) t first rose from 1 to 30 (scaled), and the solver spent
    140 of its iterations getting back.  Measured on six masks (n = 8-50):
    20-35 % fewer iterations, the same optima to 1e-9.
    """
    return 0.1 / max(1, (lay.n - 1) * len(lay.max_terms))


def _host_unpack(z, lay: Layout, p):
    """:func:`~riskdesign.design.objective.unpack` in NumPy (host-side: no device ops to compile)."""
    host = {name: np.asarray(p[name]) for name in ("k0", "k_scale", "beta_scale", "beta_fixed")}
    return unpack(np.asarray(z), lay, host)


def _design_of(prob: Instance, z, lay: Layout, p):
    k, beta, _ = _host_unpack(z, lay, p)
    w = np.zeros((prob.n, prob.n))
    w[prob.rows, prob.cols] = np.asarray(k)
    return w + w.T, float(beta)


#: a solve whose positive objective fell below this fraction of its scale (the start's value), but not below
#: the second, is solved again from its end with the scale of that end
_RESCALE = (0.1, 1e-6)


def _solve_from(prob: Instance, w_start: np.ndarray, beta_start: float, *, scale: bool = False,
                rescaled: bool = False) -> Run:
    """Run the interior-point solver from a start inside S (edges, or one common gain with ``scale``).

    The objective is scaled by its value at the start, so the tolerance on the
    KKT error is relative to that value.  When the design ends far below it
    (a risk objective from a risky start: 700 → 1.25 in a frontier test, where
    E₀ ≤ 1e-8 then allowed 6e-6 relative), the solve is repeated once from its
    end, scaled there: the tolerance is then relative to the optimum.  The
    second solve is kept only if it converges (its start, the first one's end,
    may lie on an active budget or Ξ row, which the interior-point method
    cannot start from); objectives that fell by more than 1e6 or are not
    positive keep the first solve.
    """
    nlp, z0, lower, upper, p, lay, opts = _build(prob, w_start, beta_start, scale)
    res = solve(nlp, z0, lower, upper, p, opts)
    if lay.delayed and STATUS[int(res.status)] == "converged":
        res = _exact_margin_polish(prob, nlp, lower, upper, p, lay, opts, res)
    w, beta = _design_of(prob, res.z, lay, p)
    value = true_values(prob, w, beta).value
    f_scale = float(p["f_scale"])
    if not rescaled and math.isfinite(value) and _RESCALE[1] * f_scale <= value < _RESCALE[0] * f_scale:
        again = _solve_from(prob, w, beta, scale=scale, rescaled=True)
        if again.status == "converged":
            first = np.array(res.history)[: int(res.iterations) + 1]
            first[:, 0] *= f_scale / value   # the history's objective in the new scale
            return dataclasses.replace(again, iterations=again.iterations + int(res.iterations),
                                       evaluations=again.evaluations + int(res.evaluations),
                                       history=np.concatenate([first, again.history[1:]]))
    iters = int(res.iterations)
    n_rows = (prob.n - 1) * len(lay.max_terms)
    kkt, status, y = float(res.kkt), STATUS[int(res.status)], np.asarray(res.y)
    if status in ("max_iter", "stalled", "line_search") and math.isfinite(value):
        # the solver's multipliers lag behind a point that stopped moving; the point itself may be optimal:
        # its KKT error with the best multipliers (least squares on the active rows) decides
        cert = certify(nlp, res.z, lower, upper, p)
        if cert.kkt <= prob.options.tol:
            kkt, status, y = float(cert.kkt), "converged", cert.y
    return Run(w=w, beta=beta, value=value, kkt=kkt, status=status, iterations=iters,
                evaluations=int(res.evaluations), history=np.asarray(res.history)[: iters + 1],
                multipliers=y[:n_rows] if n_rows else None)


#: a margin polish is tried where the multiplier of the stability row times the exact margin's excess (an
#: estimate of the relative decrease of the objective) is above this
_MARGIN_POLISH_GAIN = 1e-7
#: at most this many polishing solves
_MARGIN_POLISHES = 2


def _exact_margin_polish(prob: Instance, nlp, lower, upper, p, lay: Layout, opts, res):
    """Re-solve with the stability row shifted until the *exact* margin of an active row is m_min.

    The row bounds the smooth Λ_T ≥ λ_max (``lambda_max_bound``), so at a
    solution on it the exact margin max_stable_s1(βτ) − λ_max τ exceeds m_min
    by τ(Λ_T − λ_max) ≤ 2 T log(n−1) τ (``_LSE_SLACK`` / 2 at most), and
    where the margin binds the design is that much conservative (n = 12,
    range 3, m_min = 0.3: 1e-4 relative in max σ).  The gap is measured on
    the solution and the row's constant lowered by it; the previous solution
    is strictly feasible for the shifted row and warm-starts the next solve
    (same compiled program: the constant is data).  A polished solve is kept
    only if it converges with exact margin ≥ m_min and a value no higher.
    Returns the solver result to use.
    """
    stability_row = (prob.n - 1) * len(lay.max_terms)
    target, shifted = float(p["m_min_ip"]), p
    best, best_value = res, None
    for _ in range(_MARGIN_POLISHES):
        w, beta = _design_of(prob, best.z, lay, shifted)
        # the row's own constant m_min_ip (a hair above m_min) is the target of the exact margin
        excess = feasibility.exact_margin(w, beta, prob.tau) - target
        # the multiplier (the objective is scaled to O(1), the row is in units of λτ) estimates the relative
        # gain of the shift: polish only where it is above _MARGIN_POLISH_GAIN
        if not float(np.asarray(best.y)[stability_row]) * excess > _MARGIN_POLISH_GAIN:
            break
        if best_value is None:
            best_value = true_values(prob, w, beta).value
        shifted = dict(shifted, m_min_ip=float(shifted["m_min_ip"]) - excess)
        trial = solve(nlp, best.z, lower, upper, shifted, opts)
        if STATUS[int(trial.status)] != "converged":
            # as in _solve_from: a stopped run's point may be optimal with the best multipliers
            cert = certify(nlp, trial.z, lower, upper, shifted)
            if not cert.kkt <= prob.options.tol:
                break
            trial = trial._replace(kkt=cert.kkt, y=cert.y, status=np.int32(1))
        w_t, beta_t = _design_of(prob, trial.z, lay, shifted)
        value_t = true_values(prob, w_t, beta_t).value
        if not (feasibility.exact_margin(w_t, beta_t, prob.tau) >= prob.constraints.m_min and value_t <= best_value):
            break
        best, best_value = trial._replace(iterations=best.iterations + trial.iterations,
                                          evaluations=best.evaluations + trial.evaluations), value_t
    return best


def _feasible(prob: Instance, w: np.ndarray, beta: float, *, scale: bool):
    """A strictly feasible start from (w, β): scaled into S, then into the budgets and Ξ ≤ Ξ_max.

    Scaling all weights by r multiplies the budgets' sums and λ_max by r and
    divides Ξ by r; when no r satisfies everything, a phase-one solve looks
    for a feasible point of the same problem.
    """
    c = prob.constraints
    if c.k_min > 0 or math.isfinite(c.k_max):
        # the link bounds first, link by link: scaling alone cannot bring a start whose weights spread over
        # more than k_max / k_min into them (a path with k_min = 1 and weights in [0.2, 2] went to phase one,
        # which ended 1e-4 above feasibility, and the problem was refused although k = 1 is feasible)
        links = np.zeros_like(w)
        links[prob.rows, prob.cols] = np.clip(w[prob.rows, prob.cols], c.k_min, c.k_max)
        w = links + links.T
    w, beta, _ = feasibility.restore_into_s(w, beta, prob.tau, c.m_min, free_beta=prob.free_beta,
                                            beta_max=prob.beta_hi)
    k = w[prob.rows, prob.cols]
    lo, hi = 0.0, math.inf
    if c.xi_max is not None:
        lo = max(lo, xi_of(w) / c.xi_max)
    if c.k_min > 0:
        lo = max(lo, c.k_min / k.min())
    hi = min(hi, c.k_max / k.max())
    if c.vehicle_budget is not None:
        sums = w.sum(axis=1)
        hi = min(hi, float(np.min(prob.budget_vector() / sums)))
    if c.total_budget is not None:
        hi = min(hi, c.total_budget / float(k.sum()))
    if prob.tau > 0:
        bound = float(max_stable_s1(beta * prob.tau))
        lam_max = float(np.linalg.eigvalsh(unchecked_laplacian(w))[-1])
        hi = min(hi, (bound - 2 * c.m_min) / (lam_max * prob.tau))
    if lo * 1.01 < hi * 0.99:
        return w * float(np.clip(1.0, lo * 1.01, hi * 0.99)), beta
    nlp, z0, lower, upper, p, lay, _ = _build(prob, w * min(max(lo, 1e-300), hi), beta, scale)
    z, worst = phase_one(nlp, z0, lower, upper, p)
    if not worst < 0:
        raise InvalidArgumentError(
            "constraints: expected constraints that some stable design on the allowed links satisfies, got none "
            f"found (phase one ends {worst:.3g} above feasibility): relax xi_max (a stable design has Xi >= "
            "rd.xi_lower_bound(n, tau, beta), Theorem 6), the budgets or m_min, or allow more links")
    return _design_of(prob, z, lay, p)


def _hessian_kind(prob: Instance, scale: bool) -> str:
    """Exact Hessian where one costs at most ~1e11 flops, dense BFGS up to ``dense_limit`` variables, else L-BFGS."""
    kind = prob.options.hessian
    if scale:
        # two or three variables, but the exact Hessian is formed on the links and projected: worth it
        # where cheap.  Dense BFGS stalled on warm-started frontier points (n = 60 range 2: 480 steps of
        # 5e-7 at E_0 = 2.8e-8 until max_iter, 12 s a point); exact, 8-9 iterations, 0.3 s a point
        return "exact" if prob.exact_affordable(_SCALE_EXACT_HESSIAN_FLOPS) else "dense"
    if kind != "auto":
        return kind
    if prob.exact_affordable():
        return "exact"
    return "dense" if _n_vars(prob, scale) <= prob.options.dense_limit else "lbfgs"


def _n_vars(prob: Instance, scale: bool) -> int:
    return (1 if scale else prob.rows.size) + int(prob.free_beta) + sum(
        1 for name, _ in prob.objective.terms if name.startswith("max_"))


def _variables(prob: Instance, lay: Layout, k_start, k_scale, beta):
    """Start and bounds of the scaled variables (k / k_scale or r, β / β0, t)."""
    c = prob.constraints
    if lay.scale:
        z_k = np.ones(1)
        lo_k = np.array([c.k_min / max(k_start.min(), 1e-300)])
        hi_k = np.array([c.k_max / k_start.max()])
    else:
        z_k = k_start / k_scale
        lo_k = np.full(lay.m, c.k_min / k_scale)
        hi_k = np.full(lay.m, c.k_max / k_scale)
    parts = [z_k], [lo_k], [hi_k]
    if lay.free_beta:
        parts[0].append(np.ones(1))
        parts[1].append(np.array([prob.beta_lo / beta]))
        parts[2].append(np.array([prob.beta_hi / beta]))
    n_t = len(lay.max_terms)
    parts[0].append(np.full(n_t, 1.02))
    parts[1].append(np.full(n_t, -np.inf))
    parts[2].append(np.full(n_t, np.inf))
    return tuple(jnp.asarray(np.concatenate(x)) for x in parts)


def _scale_objective(prob: Instance, lay: Layout, p: dict, z0) -> dict:
    """Set the objective scale and the epigraph load scales from the start (so both are O(1))."""
    k, beta, _ = _host_unpack(z0, lay, p)
    w = np.zeros((prob.n, prob.n))
    w[prob.rows, prob.cols] = np.asarray(k)
    w = w + w.T
    sig, xi, value, sig_v = true_values(prob, w, float(beta))
    scales, shifts = [], []
    for index in lay.max_terms:
        quantity = lay.terms[index][0].split("_", 1)[1]
        top = float(np.max(risk_loads(sig, quantity, p, xp=np, sigma_v=sig_v)[0]))
        # positive loads are scaled to 1 at the start; log-rate loads are shifted to 1 there
        scales.append(1.0 if quantity == "rate" else top)
        shifts.append(top - 1.0 if quantity == "rate" else 0.0)
    # through NumPy: jnp.asarray of a list of floats compiles a conversion program (0.1 s cold)
    p = dict(p, load_scale=jnp.asarray(np.asarray(scales, dtype=np.float64)),
             load_shift=jnp.asarray(np.asarray(shifts, dtype=np.float64)),
             f_scale=max(abs(value), 1e-12) if math.isfinite(value) else 1.0)
    return p


# ------------------------------------------------------------------------------ guards
def _certified(prob: Instance, run: Run) -> Run:
    """A design with its KKT residual as a point of the full problem (every allowed link free).

    :func:`~riskdesign.design.solver.certify` at the design (epigraph
    variables on the largest load, least-squares multipliers).  A residual at
    most ``options.tol`` makes the design as converged as a solve would (the
    uniform design on all pairs is the optimum, Lemma 2) and its status
    becomes ``converged``.  The residual is +inf where the design cannot be
    evaluated as a point of the problem (outside S, or moved inside k_min).
    """
    if not math.isfinite(run.value):
        return dataclasses.replace(run, kkt=math.inf)
    nlp, z, lower, upper, p, lay, _ = _build(prob, run.w, run.beta, False)
    if not np.allclose(_design_of(prob, z, lay, p)[0], run.w, rtol=1e-14, atol=0.0):
        return dataclasses.replace(run, kkt=math.inf)   # _build moved the start inside k_min: another point
    z = np.asarray(z).copy()
    # the epigraph rows' loads are scaled to 1 at exactly this design (_scale_objective): t = 1 is the largest load
    z[lay.n_vars - len(lay.max_terms):] = 1.0
    cert = certify(nlp, z, lower, upper, p)
    if not cert.kkt <= prob.options.tol:
        return dataclasses.replace(run, kkt=cert.kkt)
    n_rows = (prob.n - 1) * len(lay.max_terms)
    return dataclasses.replace(run, kkt=cert.kkt, status="converged",
                               multipliers=cert.y[:n_rows] if n_rows else None)


def _certify_interval(prob: Instance, w: np.ndarray, beta: float):
    """Worst objective over the delay interval's grid, where, and σ there (stability checked on the grid)."""
    lo, hi = prob.platoon.tau_min, prob.platoon.tau_max
    grid = np.linspace(lo, hi, prob.options.tau_grid)
    worst, where, worst_sigma = -math.inf, hi, None
    for tau in grid:
        sub = dataclasses.replace(prob, platoon=prob.platoon.at(float(tau)))
        sig, _, value, _ = true_values(sub, w, beta)
        if not math.isfinite(value) or feasibility.exact_margin(w, beta, float(tau)) < prob.constraints.m_min * 0.999:
            return math.inf, float(tau), sig
        if value > worst:
            worst, where, worst_sigma = value, float(tau), sig
    return worst, where, worst_sigma


def _warn_unconverged(run: Run, options: DesignOptions) -> None:
    advice = {
        "max_iter": f"raise options.max_iter (now {options.max_iter})",
        "line_search": "the line search stalled: try more starts (options.n_starts) or a looser options.tol",
        "stalled": ("the iterates stopped moving (25 steps shorter than 1e-5 without progress): try "
                    "options.hessian='exact', more starts (options.n_starts) or a looser options.tol"),
        "non_finite": "the model returned a non-finite value: check the weights and parameters",
        "infeasible_start": "no strictly feasible start was found: relax xi_max or the budgets",
    }.get(run.status, "see the solver history in result.history")
    warnings.warn(f"optimize: not converged (KKT residual {run.kkt:.2e} > tol {options.tol:.0e}, stop: "
                  f"{run.status}); the design is feasible but may not be optimal: {advice}",
                  RiskDesignWarning, stacklevel=3)


# ---------------------------------------------------------------------------- driver
def optimize(weights0, platoon: Platoon | None = None, *, beta0, objective="max_sigma", allowed=None,
             collision: Collision | None = None, detachment: Detachment | None = None,
             constraints: DesignConstraints | None = None, options: DesignOptions | None = None,
             g=None, tau=None, d=None, map_starts: Callable | None = None) -> DesignResult:
    r"""Design the allowed links' weights (and β) that minimise a risk objective inside S.

    Parameters
    ----------
    weights0 : array_like (n, n) or networkx.Graph
        Start design (restricted to ``allowed``, scaled into S if needed).
    platoon : Platoon
        Noise g, delay τ (a number, or an interval ``(lo, hi)`` for a
        delay-robust design) and target gap d.  ``g=, tau=, d=`` keywords
        build it instead.
    beta0 : float, keyword-only
        Start (or, with ``fix_beta``, fixed) gain β.
    objective : str, mapping or Objective
        What to minimise (:class:`~riskdesign.Objective`), e.g.
        ``"max_sigma"``, ``"max_collision"``, ``{"max_collision": 1, "mean_sigma": 0.1}``.
    allowed : bool array (n, n) or networkx.Graph, optional
        Links that may carry weight (default all pairs; e.g.
        ``rd.topologies.communication_range(n, r)``); the others stay 0.
    collision, detachment : Collision, Detachment, optional
        Risk specifications; required by ``*_collision`` / ``*_detachment``
        terms (with ε < 0.5) and used to report true risks.
    constraints : DesignConstraints, optional
        Bounds, fixed β, budgets, Ξ_max, link budget, stability margin, parametrisation.
    options : DesignOptions, optional
        Tolerance, iterations, starts, seed, kernel method, Hessian model.
    map_starts : callable, optional, keyword-only
        ``map_starts(function, starts)`` returning ``[function(s) for s in
        starts]`` in order: how the independent solves of the ``n_starts``
        starts run (default: one after the other here).  ``riskdesign run
        --workers N`` passes one that runs them on worker processes; the
        starts (seeded by ``options.seed``) and so the result are the same.

    Returns
    -------
    DesignResult or DirectedDesign
        ``DirectedDesign`` (same attribute names, ``beta`` per vehicle) for a
        directed request, see below.

    Raises
    ------
    InvalidArgumentError, InvalidTypeError
        A bad argument or a risk term without its specification (named).
    InvalidGraphError
        Bad weights or a disconnected set of allowed links.
    UnstableError
        β fixed with βτ too large to restore the start into S.

    Warns
    -----
    RiskDesignWarning
        The solver stopped before its KKT residual reached ``options.tol``
        (the message says what to change), or the best uniform-gain design
        was better than the solver's and is returned.

    Examples
    --------
    >>> import numpy as np, riskdesign as rd
    >>> n = 8
    >>> path = rd.topologies.path(n, 0.5)
    >>> res = rd.optimize(path, rd.Platoon(g=1.5, tau=0.1, d=0.5), beta0=2.0, allowed=np.asarray(path) > 0)
    >>> res.converged, round(float(res.sigma.max()), 6), round(res.beta, 4)
    (True, 0.331157, 2.8365)

    Notes
    -----
    **Directed platoons and per-vehicle gains.**  If ``weights0`` or
    ``allowed`` is a ``networkx.DiGraph`` or a non-symmetric matrix, or
    ``beta0`` is an array (one gain per vehicle), the design goes through the
    delay H2 engine instead of Theorem 2:
    :func:`riskdesign.design.directed.optimize_directed_request` (objectives
    ``max_sigma``, ``max_collision``, ``max_detachment``, ``sum_var``; default
    ``allowed`` the start's links; stability certified by the full-system
    rightmost roots; ``docs/directed.md``).  Symmetric input is unaffected.  A
    matrix whose links all go both ways but with unequal weights (a start that
    was not symmetrised) is such a request too, and warns
    (``RiskDesignWarning``).

    Lemma 2 (``prop: limit``): :math:`\sigma_i \ge \sigma^* = \sqrt{f_{min}/\pi}\,|g|\tau^{3/2}`
    with equality for all i iff every :math:`\lambda_j\tau = s_1^*` and
    :math:`\beta\tau = s_2^*` (the complete graph with :math:`k = s_1^*/(n\tau)`),
    which the all-pairs design reaches.  See :mod:`riskdesign.design.objective`
    for the formulation and :mod:`riskdesign.design.solver` for the method.
    """
    ensure_float64()
    from .directed import implicit_direction, is_directed_request, optimize_directed_request

    if is_directed_request(weights0, allowed, beta0):   # directed links or per-vehicle gains: the delay engine
        asymmetry = implicit_direction(weights0, allowed, beta0)
        if asymmetry is not None:
            warnings.warn(f"optimize: weights0 is not symmetric (every link goes both ways, with weights that differ "
                          f"by up to {asymmetry:.3g}), so this designs a directed platoon with per-direction gains "
                          "(the delay engine); for the undirected problem pass (weights0 + weights0.T) / 2",
                          RiskDesignWarning, stacklevel=2)
        return optimize_directed_request(weights0, platoon, beta0=beta0, objective=objective, allowed=allowed,
                                         collision=collision, detachment=detachment, constraints=constraints,
                                         options=options, g=g, tau=tau, d=d)
    start_time = time.perf_counter()
    prob, w0 = _setup(weights0, platoon, beta0, objective, allowed, collision, detachment, constraints, options,
                      g=g, tau=tau, d=d)
    if prob.constraints.max_links is not None and prob.constraints.max_links < prob.rows.size:
        from .links import link_budget_design

        return link_budget_design(prob, w0, start_time, _finish, _best_run)
    best, runs, uniform = _best_run(prob, w0, map_starts)
    return _finish(prob, best, runs, uniform, start_time)


def _setup(weights0, platoon, beta0, objective, allowed, collision, detachment, constraints, options, *, g, tau, d):
    platoon = resolve_platoon(platoon, g=g, tau=tau, d=d, what="optimize")
    objective = as_objective(objective)
    constraints = constraints if constraints is not None else DesignConstraints()
    options = options if options is not None else DesignOptions()
    for name, value, cls in (("constraints", constraints, DesignConstraints), ("options", options, DesignOptions)):
        if not isinstance(value, cls):
            raise InvalidArgumentError(f"{name}: expected a riskdesign.{cls.__name__}, got {type(value).__name__}")
    beta0 = check_scalar(beta0, "beta0", ">0")
    risk = _risk_params(objective, collision, detachment, platoon)
    w0 = _start_matrix(weights0)
    n = w0.shape[0]
    mask = feasibility.allowed_mask(allowed, n)
    rows, cols = np.nonzero(np.triu(mask, 1))
    beta_lo, beta_hi = _beta_bounds(constraints, beta0)
    prob = Instance(platoon=platoon, objective=objective, constraints=constraints, options=options, risk=risk,
                    mask=mask, rows=rows, cols=cols, beta0=beta0, beta_lo=beta_lo, beta_hi=beta_hi,
                    pair_index=_pair_index(objective, n), collision=collision, detachment=detachment)
    prob.budget_vector()
    return prob, w0


def _prepared_start(prob: Instance, w0: np.ndarray):
    """The given start restricted to the allowed links, reconnected and scaled into S."""
    c = prob.constraints
    w = np.where(prob.mask, np.clip(w0, 0.0, c.k_max), 0.0)
    if prob.constraints.parametrization == "scale":
        if not feasibility.is_connected(w):
            raise InvalidGraphError("weights0: expected a connected start on the allowed links for "
                                    "parametrization='scale' (it fixes the pattern W0)")
    elif not feasibility.is_connected(w):
        positive = w[w > 0]
        fill = positive.mean() if positive.size else min(1.0, c.k_max)
        w = np.where(prob.mask & (w == 0), fill, w)
    return _feasible(prob, w, prob.beta0, scale=prob.constraints.parametrization == "scale")


def _solve_start(prob: Instance, start) -> dict:
    """The record of one start ``(label, w, β)``: the unit of work of a multistart.

    A dict of plain values (see :func:`_start_record`), so that a caller's
    ``map_starts`` may store it as JSON and hand it back after a restart.
    """
    label, w, beta = start
    return _start_record(_solve_from(prob, w, beta), label)


def _start_record(run: Run, label: str) -> dict:
    """``run`` and its start's label as a dict of floats, strings and arrays (JSON-safe via ``to_jsonable``)."""
    return {"label": label, **dataclasses.asdict(run)}


def _run_of(record: dict) -> tuple:
    """(run, label) from a :func:`_start_record` record, also one read back from JSON (lists, "inf" strings)."""
    fields = {k: v for k, v in record.items() if k != "label"}
    multipliers = fields["multipliers"]
    run = Run(**{**fields, "w": np.asarray(fields["w"], dtype=float), "beta": float(fields["beta"]),
                  "value": float(fields["value"]), "kkt": float(fields["kkt"]),
                  "iterations": int(fields["iterations"]), "evaluations": int(fields["evaluations"]),
                  "history": np.asarray(fields["history"], dtype=float).reshape(-1, HISTORY_COLUMNS),
                  "multipliers": None if multipliers is None else np.asarray(multipliers, dtype=float)})
    return run, record["label"]


def _best_run(prob: Instance, w0: np.ndarray, map_starts: Callable | None = None):
    """Solve from the starts (given, uniform, random) and keep the best; returns (best, runs, uniform).

    ``map_starts`` (see :func:`optimize`) runs the solves when there are several starts.
    """
    opts = prob.options
    scale_mode = prob.constraints.parametrization == "scale"
    if scale_mode:
        # one common gain on the start's pattern: the problem itself is the uniform design
        w_given, beta_given = _prepared_start(prob, w0)
        run = _solve_from(prob, w_given, beta_given, scale=True)
        return (run, "given"), [run], None
    # the solver's shapes depend on the mask only: start compiling before the start is prepared (on the mask
    # itself as a stand-in start: nothing is evaluated)
    nlp, z0, lower, upper, p, _, solver_options = _build(prob, prob.mask.astype(np.float64), prob.beta0, False,
                                                         scaled=False)
    # on a symmetric mask the uniform design may be the optimum: find it and try to certify it first (and
    # compile the solver only if that fails); elsewhere compile in the background while it is found on the host
    modes = mask_modes(prob) if opts.uniform_guard else None
    symmetric = modes is not None and opts.n_starts == 1 and gaps_tie(*modes)
    if not symmetric:
        prepare(nlp, z0, lower, upper, p, solver_options)
    w_given, beta_given = _prepared_start(prob, w0)
    if symmetric:
        # compile the certificate's program while Nelder–Mead runs
        in_background(lambda: point_program(nlp)(z0, p))
    # None also where no uniform design meets the constraints (then there is no guard: a non-uniform one may)
    uniform = best_uniform(prob, modes, precise=symmetric) if opts.uniform_guard else None
    if symmetric and uniform is not None:
        uniform = _certified(prob, uniform)
        if uniform.status == "converged":
            return (uniform, "uniform"), [uniform], uniform
    starts = [("given", w_given, beta_given)]
    if uniform is not None:
        # the uniform optimum may sit on a budget or Ξ_max: start strictly inside (1 % margins)
        starts.append(("uniform", *_feasible(prob, uniform.w, uniform.beta, scale=False)))
        if opts.n_starts == 1:
            # one start: the better of the given design and the uniform design
            given_value = true_values(prob, w_given, beta_given).value
            starts = [starts[1]] if uniform.value < given_value else [starts[0]]
    rng = np.random.default_rng(opts.seed)
    mean = float(w_given[prob.rows, prob.cols].mean())
    while len(starts) < opts.n_starts:
        w_rand = feasibility.random_start(prob.mask, mean, rng)
        beta_rand = prob.beta0 * rng.uniform(0.7, 1.3) if prob.free_beta else prob.beta0
        beta_rand = float(np.clip(beta_rand, prob.beta_lo, prob.beta_hi))
        w_rand, beta_rand = _feasible(prob, w_rand, beta_rand, scale=False)
        starts.append((f"random {len(starts)}", w_rand, beta_rand))
    if map_starts is not None and len(starts) > 1:
        records = list(map_starts(functools.partial(_solve_start, prob), starts))
    else:
        records = [_solve_start(prob, start) for start in _with_progress(starts, opts.progress)]
    runs = [_run_of(record) for record in records]
    best = min(runs, key=lambda r: (r[0].value, r[0].kkt))
    return best, [r for r, _ in runs], uniform


def _with_progress(starts, progress: bool):
    """The starts, behind a progress bar when ``options.progress``, there are several and stderr is a terminal."""
    import sys

    if not progress or len(starts) < 2 or not sys.stderr.isatty():  # no bars in logs and captured output
        return starts
    from tqdm.auto import tqdm

    return tqdm(starts, desc="optimize", unit="start", leave=False)


def _warn_infinite_risk(prob: Instance, sigma: np.ndarray, collision, detachment) -> None:
    """Warn where a risk the objective minimises is infinite at the design (its surrogate is finite there).

    Beyond σ = d/(κ(ε)√2) the value-at-risk of a pair is infinite; the
    surrogate continues linearly (``CUTOFF_FRACTION``) so that the solver can
    come back, and a design it cannot bring below the cutoff has a finite
    objective but infinite risks.
    """
    quantities = set(prob.objective.quantities)
    for name, risk, cut, what in (("collision", collision, prob.risk["cut_c"], "collision.eps or platoon.d"),
                                  ("detachment", detachment, prob.risk["cut_d"], "detachment.eps, detachment.a or platoon.d")):
        if name in quantities and risk is not None and np.any(np.isinf(risk)):
            pairs = [int(i) + 1 for i in np.flatnonzero(np.isinf(risk))]
            warnings.warn(f"optimize: the design's {name} risk is infinite for {len(pairs)} of {risk.size} pairs "
                          f"(pairs {_shown_pairs(pairs)}: σ_i >= {cut:.6g}, where the value-at-risk has no finite "
                          f"value; the objective reports its surrogate): no design on these links reaches below it, "
                          f"allow more links, raise {what}", RiskDesignWarning, stacklevel=4)


def _shown_pairs(pairs: list) -> str:
    return ", ".join(map(str, pairs[:5])) + (", ..." if len(pairs) > 5 else "")


def _finish(prob: Instance, best, runs, uniform: Run | None, start_time: float, *, relaxed=None) -> DesignResult:
    run, label = best
    reason = run.status
    converged = reason == "converged"
    if uniform is not None and uniform.value < run.value * (1 - 1e-9) - 1e-15:
        warnings.warn(f"optimize: the solver's design (objective {run.value:.6g}, from the {label} start) is worse "
                      f"than the best uniform-gain design on the same links ({uniform.value:.6g}); returning the "
                      "uniform design: try options.n_starts >= 2", RiskDesignWarning, stacklevel=3)
        if math.isnan(uniform.kkt):
            uniform = _certified(prob, uniform)   # report its KKT residual (it may even be optimal)
        run, label, reason = uniform, "uniform", "uniform"
        converged = uniform.status == "converged"
    elif not converged:
        _warn_unconverged(run, prob.options)
    w, beta = run.w, run.beta
    sig, xi, value, _ = true_values(prob, w, beta, checked=True)
    platoon = prob.platoon
    collision = prob.collision.risk(sig, d=platoon.d) if prob.collision is not None and platoon.d else None
    detachment = prob.detachment.risk(sig, d=platoon.d) if prob.detachment is not None and platoon.d else None
    _warn_infinite_risk(prob, sig, collision, detachment)
    worst = tau_worst = worst_sigma = None
    if platoon.is_interval:
        worst, tau_worst, worst_sigma = _certify_interval(prob, w, beta)
        if tau_worst != platoon.tau_max and math.isfinite(worst) and worst > value * (1 + 1e-9):
            warnings.warn(f"optimize: the worst case over the delay interval is at tau = {tau_worst:.6g}, not at "
                          f"the largest delay {platoon.tau_max:.6g} (objective {worst:.6g} > {value:.6g}): please "
                          "report this, it contradicts the monotonicity of the mode variance", RiskDesignWarning,
                          stacklevel=3)
    settings = {"platoon": platoon, "objective": prob.objective, "constraints": prob.constraints,
                "options": prob.options, "collision": prob.collision, "detachment": prob.detachment,
                "beta0": prob.beta0, "allowed_edges": [[int(i) + 1, int(j) + 1] for i, j in zip(prob.rows, prob.cols)]}
    relaxed_value, gap = (relaxed if relaxed is not None else (None, None))
    return DesignResult(
        weights=w, beta=beta, sigma=sig, collision_risk=None if collision is None else np.asarray(collision),
        detachment_risk=None if detachment is None else np.asarray(detachment), xi=xi,
        min_margin=feasibility.exact_margin(w, beta, prob.tau), objective=value, kkt_residual=run.kkt,
        converged=converged, stop_reason=reason, n_iter=run.iterations, n_evaluations=run.evaluations,
        wall_time=time.perf_counter() - start_time, seed=prob.options.seed, n_starts=len(runs), start=label,
        start_objectives=np.array([r.value for r in runs]),
        uniform_objective=None if uniform is None else uniform.value, multipliers=run.multipliers,
        history=run.history, worst_objective=worst, tau_worst=tau_worst, worst_sigma=worst_sigma,
        relaxed_objective=relaxed_value, link_gap=gap, n_edges=int(np.sum(np.triu(w, 1) > 0)),
        n_allowed=int(prob.rows.size), settings=settings)


# ------------------------------------------------------------------------- objective
def design_objective(weights, beta, platoon: Platoon | None = None, *, objective="max_sigma",
                     collision: Collision | None = None, detachment: Detachment | None = None,
                     g=None, tau=None, d=None, method: str = "lyapunov"):
    r"""The objective of :func:`optimize` at one design (``max_*`` terms as plain maxima).

    Differentiable in ``weights`` and ``beta`` (through :func:`riskdesign.sigma`).

    Parameters
    ----------
    weights : array_like (n, n)
        Symmetric link weights (may be traced).
    beta : float
        Gain β.
    platoon : Platoon
        (or the keywords ``g, tau, d``).  A delay interval is evaluated at its largest delay.
    objective, collision, detachment
        As in :func:`optimize`.
    method : str
        Method for f.

    Returns
    -------
    jax.Array
        Scalar objective (surrogate loads for risk terms, see
        :mod:`riskdesign.design.objective`) plus μΞ + ρΣk; ``+inf`` outside S.

    Examples
    --------
    >>> import numpy as np, riskdesign as rd
    >>> w = np.full((4, 4), 1.111 / 0.4) - np.diag(np.full(4, 1.111 / 0.4))
    >>> round(float(rd.design_objective(w, 2.2, rd.Platoon(g=1.5, tau=0.1, d=0.5))), 6)
    0.135037
    """
    from ..model.covariance import effective_resistance, sigma as checked_sigma

    ensure_float64()
    platoon = resolve_platoon(platoon, g=g, tau=tau, d=d, what="design_objective")
    objective = as_objective(objective)
    risk = _risk_params(objective, collision, detachment, platoon)
    w = as_weights(weights)
    sig = checked_sigma(w, g=platoon.g, tau=platoon.tau_max, beta=beta, method=method)
    par = dict(risk, temperature=objective.temperature, mu=objective.mu, rho=objective.rho)
    xi = effective_resistance(w) if objective.mu else 0.0
    total = jnp.sum(jnp.triu(w, 1))
    sig_v = None
    if "rate" in objective.quantities:
        from ..model.velocity import velocity_sigma

        sig_v = velocity_sigma(w, g=platoon.g, tau=platoon.tau_max, beta=beta,
                               method="quadrature" if method == "quadrature" else "lyapunov")
    value = objective_value(sig, xi, total, objective.terms, par, _pair_index(objective, w.shape[0]),
                            sigma_v=sig_v)
    return jnp.where(jnp.all(jnp.isfinite(sig)), value, jnp.inf)

