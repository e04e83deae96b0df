r"""The design problem as a smooth nonlinear program: variables, objective and constraints.

Variables (scaled to O(1)): the allowed links' weights :math:`k_e = k_s z_e`
(or one common gain :math:`r`, :math:`k = r k^0`), the gain :math:`\beta =
\beta_s z_\beta` (unless fixed) and one epigraph variable :math:`t_a` per
``max_*`` term.  With the *loads* :math:`\ell_q(\sigma_i)` of a quantity q
(``sigma``: σ itself; ``collision``/``detachment``: the finite branch of the
value-at-risk plus its offset, see below), the problem is

.. math::

    \min\ \frac1{F_0}\Big(\sum_{a\in\max} w_a(\ell_{s,a} t_a - o_a)
          + \sum_{b} w_b R_b(\sigma) + \mu\,\Xi + \rho\sum_e k_e\Big)

subject to

* epigraph: :math:`\ell_{q_a}(\sigma_i)/\ell_{s,a} - t_a \le 0` for every gap i
  and ``max_*`` term a — so :math:`\min t_a = \max_i \ell(\sigma_i)` exactly,
  without the non-smooth ``max`` (at a minimax optimum several σ_i are equal);
* stability (τ > 0): :math:`\tau\,\Lambda_T(\lambda) - \max\_stable\_s_1(\beta\tau) +
  m_{min} \le 0` with the smooth bound :math:`\Lambda_T \ge \lambda_{max}`
  (:func:`riskdesign.model.sensitivity.lambda_max_bound`), so every mode keeps
  margin ≥ m_min; the line search also rejects every trial point whose *exact*
  margin is below m_min (iterates never leave S);
* :math:`\Xi/\Xi_{max} - 1 \le 0`; per-vehicle and total budgets
  :math:`\sum_j k_{ij}/K_i - 1 \le 0`, :math:`\sum_e k_e/K - 1 \le 0`;
* bounds :math:`k_{min} \le k \le k_{max}`, :math:`\beta_{min} \le \beta \le \beta_{max}`.

Smooth surrogates of the value-at-risk
--------------------------------------
The value-at-risk (``eq: riskcolformula``, ``eq: riskampformula``) is 0 below
a threshold, +∞ beyond a cut-off and a smooth increasing function of σ in
between.  ``max_*`` and ``pair_*`` terms are monotone in σ with the same
function for every pair, so their argmin is that of the surrogate
(:math:`\ell_q`, the finite-branch formula continued linearly (C¹) beyond 95 %
of the cut-off): minimising max σ and max risk give the same design.  For
``mean_*`` and ``softmax_*`` the surrogate is not a monotone transform of one
σ statistic; on the 0 branch the true risk is flat while the surrogate keeps
decreasing, so the surrogate optimum is a valid design whose true mean risk is
at most that of any design on the same branch.  Results always report the
true risks.

Derivatives: σ and its exact Jacobian come from one eigendecomposition
(:mod:`riskdesign.model.sensitivity`); the objective and constraints are
small functions of the *features* (σ, Λ_T, Ξ, vehicle sums, Σk, β, t), whose
Jacobians JAX forms by forward mode and chains with the feature Jacobian.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..kernel.stability import max_stable_s1, max_stable_s1_derivatives
from ..model.sensitivity import (effective_resistance_and_gradient, gap_sigma, gap_sigma_derivatives,
                                 gap_sigma_directional,
                                 gap_sigma_from, lagrangian_hessian, lambda_max_bound, mode_functions,
                                 mode_functions2, mode_values, modes)
from .solver import NLP

__all__ = ["Layout", "build_nlp", "risk_loads", "objective_value", "evaluate_design", "unpack", "CUTOFF_FRACTION"]

CUTOFF_FRACTION = 0.95  # where the risk surrogate switches to its linear continuation


# ------------------------------------------------------------------ loads and reductions
# These work on JAX arrays (inside the solver, differentiated) and on NumPy arrays (``xp=np``: the
# driver's host-side evaluations, which then cost no compilation).
def _pole_load(u, xp=jnp):
    """1/(1-u) for u < 0.95, continued linearly (C¹) beyond: the risk 'load'."""
    u0 = CUTOFF_FRACTION
    inner = 1.0 / (1.0 - xp.minimum(u, u0))
    outer = 1.0 / (1.0 - u0) + (u - u0) / (1.0 - u0) ** 2
    return xp.where(u < u0, inner, outer)


def _kappa(eps, xp=jnp):
    if xp is jnp:
        return jax.scipy.special.erfinv(1.0 - 2.0 * eps)
    from scipy.special import erfinv

    return erfinv(1.0 - 2.0 * eps)


def risk_loads(sigma, quantity: str, p, xp=jnp, sigma_v=None):
    """Smooth loads ℓ_i and offset o with surrogate term ``ℓ_i - o`` (module notes).

    ``rate`` loads are the natural logarithm of the pair's events per hour
    (Rice's formula, :mod:`riskdesign.risk.rates`; they need ``sigma_v``), the
    others are positive.
    """
    if quantity == "sigma":
        return sigma, 0.0
    if quantity == "collision":
        return _pole_load(sigma / p["cut_c"], xp), p["c"]
    if quantity == "detachment":
        return _pole_load(sigma / p["cut_d"], xp) / ((p["a"] - 1.0) * p["d"]), p["h"]
    if quantity == "avar":
        return p["avar_factor"] * sigma, 0.0
    if quantity == "evar":
        return p["evar_factor"] * sigma, 0.0
    # log of Σ_events (per hour) σ_v/(2π σ) exp(-Δ_e²/(2σ²)), over the specified events (log weights 0 or -inf)
    exponents = -0.5 * (p["rate_distance"][:, None] / sigma[None, :]) ** 2 + p["rate_log_use"][:, None]
    peak = xp.max(exponents, axis=0)
    log_sum = peak + xp.log(xp.sum(xp.exp(exponents - peak[None, :]), axis=0))
    return p["rate_log_k"] + xp.log(sigma_v) - xp.log(sigma) + log_sum, 0.0


def risk_cuts(p) -> dict:
    """The σ at which each value-at-risk becomes infinite (``cut_c``, ``cut_d``), computed on the host once."""
    return {"cut_c": float(p["d"] / (_kappa(p["eps_c"], np) * np.sqrt(2.0))),
            "cut_d": float((p["a"] - 1.0) * p["d"] / (_kappa(p["eps_d"], np) * np.sqrt(2.0)))}


def _logsumexp(x, xp):
    if xp is jnp:
        return jax.scipy.special.logsumexp(x)
    from scipy.special import logsumexp

    return logsumexp(x)


def _smooth_term(sigma, reduction: str, quantity: str, p, pair_index: int, xp=jnp, sigma_v=None):
    load, offset = risk_loads(sigma, quantity, p, xp, sigma_v)
    if reduction == "pair":
        return load[pair_index] - offset
    count = xp.log(load.shape[0])
    t = p["temperature"]
    if quantity == "rate":
        # rates are combined as rates (events per hour), then logged: log mean, log power mean
        if reduction == "mean":
            return _logsumexp(load, xp) - count
        return t * (_logsumexp(load / t, xp) - count)
    if reduction == "mean":
        return xp.mean(load) - offset
    # power mean of order 1/T: between the mean (T = 1) and the max (T -> 0)
    return xp.exp(t * (_logsumexp(xp.log(load) / t, xp) - count)) - offset


def objective_value(sigma, xi, total_k, terms, p, pair_index: int = 0, xp=jnp, sigma_v=None):
    """The true (un-scaled) objective: ``max_*`` terms as plain maxima, plus μΞ + ρΣk."""
    value = 0.0
    for name, weight in terms:
        reduction, quantity = name.split("_", 1)
        if reduction == "max":
            load, offset = risk_loads(sigma, quantity, p, xp, sigma_v)
            value = value + weight * (xp.max(load) - offset)
        else:
            value = value + weight * _smooth_term(sigma, reduction, quantity, p, pair_index, xp, sigma_v)
    return value + p["mu"] * xi + p["rho"] * total_k


# ----------------------------------------------------------------------------- layout
class Layout(NamedTuple):
    """Static structure of one design problem (hashable: selects the compiled solver)."""

    n: int
    m: int                 # allowed links
    scale: bool            # one common gain instead of one weight per link
    free_beta: bool
    delayed: bool          # tau > 0: stability constraint and the delayed kernel
    method: str
    terms: tuple           # (name, weight) pairs
    pair_index: int
    has_xi: bool
    vehicle_budget: bool
    total_budget: bool
    exact_hessian: bool = True
    velocity: bool = False   # rate terms: gap-rate σ_v features, and σ_i <= Δ rows

    @property
    def n_k(self) -> int:
        return 1 if self.scale else self.m

    @property
    def max_terms(self) -> tuple:
        return tuple(i for i, (name, _) in enumerate(self.terms) if name.startswith("max_"))

    @property
    def n_vars(self) -> int:
        return self.n_k + int(self.free_beta) + len(self.max_terms)

    @property
    def n_constraints(self) -> int:
        return ((self.n - 1) * len(self.max_terms) + int(self.delayed) + int(self.has_xi)
                + (self.n if self.vehicle_budget else 0) + int(self.total_budget)
                + ((self.n - 1) if self.velocity else 0))

    @property
    def feature_sizes(self) -> tuple:
        """Sizes of the features σ, Λ_T, Ξ, vehicle sums, Σk, Σρ_e k_e, β, max_stable_s1(βτ), σ_v, t (in this order)."""
        return (self.n - 1, 1, 1, self.n, 1, 1, 1, 1, (self.n - 1) if self.velocity else 0, len(self.max_terms))


def unpack(z, lay: Layout, p):
    """(k, beta, t) from the scaled variable vector."""
    zk = z[:lay.n_k]
    k = zk[0] * p["k0"] if lay.scale else zk * p["k_scale"]
    beta = z[lay.n_k] * p["beta_scale"] if lay.free_beta else p["beta_fixed"]
    t = z[lay.n_k + int(lay.free_beta):]
    return k, beta, t


def _vehicle_sums(k, p, n):
    """Σ_j k_ij for every vehicle i (each link counts for both ends)."""
    return jax.ops.segment_sum(k, p["rows"], n) + jax.ops.segment_sum(k, p["cols"], n)


# ------------------------------------------------------------------------- features
def _split(x, lay: Layout):
    """The flat feature vector as (σ, Λ_T, Ξ, vehicle sums, Σk, Σρ_e k_e, β, bound, t)."""
    out, start = [], 0
    for size in lay.feature_sizes:
        out.append(x[start:start + size])
        start += size
    sigma, lam_bound, xi, sums, total, cost, beta, bound, sigma_v, t = out
    return sigma, lam_bound[0], xi[0], sums, total[0], cost[0], beta[0], bound[0], sigma_v, t


def _outer(x, lay: Layout, p):
    """(F, c) from the flat features: small, differentiated by JAX (to second order for the Hessian)."""
    sigma, lam_bound, xi, sums, total, cost, beta, bound, sigma_v, t = _split(x, lay)
    value = 0.0
    rows = []
    for slot, index in enumerate(lay.max_terms):
        name, weight = lay.terms[index]
        load, offset = risk_loads(sigma, name.split("_", 1)[1], p, sigma_v=sigma_v)
        scale, shift = p["load_scale"][slot], p["load_shift"][slot]
        value = value + weight * (scale * t[slot] + shift - offset)
        rows.append((load - shift) / scale - t[slot])
    for name, weight in lay.terms:
        reduction, quantity = name.split("_", 1)
        if reduction != "max":
            value = value + weight * _smooth_term(sigma, reduction, quantity, p, lay.pair_index, sigma_v=sigma_v)
    value = (value + p["mu"] * xi + p["rho"] * total + cost) / p["f_scale"]
    if lay.delayed:
        # the largest stable λτ at this βτ is a feature: its Newton solve stays out of the derivatives here
        rows.append(jnp.atleast_1d(p["tau"] * lam_bound - bound + p["m_min_ip"]))
    if lay.has_xi:
        rows.append(jnp.atleast_1d(xi / p["xi_max"] - 1.0))
    if lay.vehicle_budget:
        rows.append(sums / p["budget"] - 1.0)
    if lay.total_budget:
        rows.append(jnp.atleast_1d(total / p["total_budget"] - 1.0))
    if lay.velocity:
        # Rice rates fall again once a gap wanders further than its level: keep σ_i <= Δ (see docs)
        rows.append(sigma / p["rate_cap"] - 1.0)
    c = jnp.concatenate(rows) if rows else jnp.zeros((0,))
    return value, c


class _Cache(NamedTuple):
    """Intermediate results of one evaluation, reused by the derivatives and the Hessian."""

    md: object
    beta: jax.Array
    phi: jax.Array         # mode variances φ(λ_j)
    bound: tuple           # max_stable_s1(βτ) and its first two derivatives in βτ
    phi_v: jax.Array       # velocity mode variances (rate terms), else an empty array
    features: jax.Array    # flat features
    dlam_bound: jax.Array
    dxi: jax.Array


def _features(z, lay: Layout, p) -> _Cache:
    """Features (σ, Λ, Ξ, vehicle sums, Σk, β, t) of a design and what their derivatives need."""
    k, beta, t = unpack(z, lay, p)
    md = modes(k, p["rows"], p["cols"], lay.n)
    # values only here (every trial point); the kernel's derivatives are taken at accepted points
    phi = mode_values(md.lam, beta, p["tau"], method=lay.method, delayed=lay.delayed)
    sigma = gap_sigma_from(md, phi, p["g"])
    lam_bound, dlam_bound = lambda_max_bound(md, p["lse_temperature"])
    xi, dxi = effective_resistance_and_gradient(md)
    bound = max_stable_s1_derivatives(beta * p["tau"]) if lay.delayed else (jnp.inf, 0.0, 0.0)
    if lay.velocity:
        phi_v = mode_values(md.lam, beta, p["tau"], method=lay.method, delayed=lay.delayed, kind="velocity")
        sigma_v = gap_sigma_from(md, phi_v, p["g"])
    else:
        phi_v = sigma_v = jnp.zeros((0,))
    scalars = jnp.stack([lam_bound, xi])
    flat = jnp.concatenate([sigma, scalars, _vehicle_sums(k, p, lay.n), jnp.sum(k)[None],
                            (p["rho_links"] @ k)[None], jnp.atleast_1d(beta),
                            jnp.atleast_1d(jnp.where(lay.delayed, bound[0], 0.0)), sigma_v, t])
    return _Cache(md, beta, phi, bound, phi_v, flat, dlam_bound, dxi)


def _through_link_map(x, lay: Layout, p):
    """``x @ ∂(k, β)/∂z`` for x (r, m+1): the link map applied by columns, never formed.

    The map is diagonal on the links (``k = k_scale z_k``; with ``scale`` one
    column ``k0``), one entry for β and zero on the epigraph variables t:
    forming it as an (m+1, N) matrix made the Jacobian's product O(r m²) --
    at n = 100 all pairs (m = 4950) 5e9 flops per accepted step, ten times the
    Jacobian of σ itself.
    """
    n_b, n_t = int(lay.free_beta), len(lay.max_terms)
    on_k = x[:, :lay.m] @ p["k0"][:, None] if lay.scale else x[:, :lay.m] * p["k_scale"]
    on_beta = x[:, lay.m:] * p["beta_scale"] if n_b else jnp.zeros((x.shape[0], 0))
    return jnp.concatenate([on_k, on_beta, jnp.zeros((x.shape[0], n_t))], axis=1)


def _one_gain_jacobian(cache: _Cache, lay: Layout, p, kernel):
    """:func:`_feature_jacobian` of the one-gain layout: every link derivative along k0 only (O(n³), not O(n⁴)).

    ``k = z_k k0``, so each feature's derivative in z_k is its link gradient
    dotted with k0; σ's comes from :func:`gap_sigma_directional` without the
    full (n-1, m) Jacobian.
    """
    k0, sigma = p["k0"], cache.features[:lay.n - 1]
    dsig_dz = gap_sigma_directional(cache.md, p["rows"], p["cols"], k0, p["g"], sigma, cache.phi, kernel[1])
    dsig_dbeta = p["g"]**2 / (2.0 * sigma) * (cache.md.u**2 @ kernel[2])
    vehicle = jax.ops.segment_sum(k0, p["rows"], lay.n) + jax.ops.segment_sum(k0, p["cols"], lay.n)
    zero_n = jnp.zeros((lay.n, 1))
    on_zb = jnp.concatenate([                                             # columns: z_k, β
        jnp.stack([dsig_dz, dsig_dbeta], axis=1),
        jnp.array([[cache.dlam_bound @ k0, 0.0], [cache.dxi @ k0, 0.0]]),
        jnp.concatenate([vehicle[:, None], zero_n], axis=1),
        jnp.array([[jnp.sum(k0), 0.0], [p["rho_links"] @ k0, 0.0], [0.0, 1.0],
                   [0.0, p["tau"] * cache.bound[1]]]),
    ], axis=0)
    n_t = len(lay.max_terms)
    to_z = jnp.zeros((2, lay.n_vars)).at[0, 0].set(1.0)
    if lay.free_beta:
        to_z = to_z.at[1, 1].set(p["beta_scale"])
    dt = jnp.zeros((n_t, lay.n_vars)).at[:, lay.n_vars - n_t:].set(jnp.eye(n_t))
    return jnp.concatenate([on_zb @ to_z, dt], axis=0), (None, dsig_dbeta, kernel, None)


def _feature_jacobian(cache: _Cache, lay: Layout, p):
    """∂(flat features)/∂z, ∂σ/∂(k, β) and the kernel's derivatives (both reused by the Hessian)."""
    functions = mode_functions2 if lay.exact_hessian else mode_functions
    kernel = functions(cache.md.lam, cache.beta, p["tau"], method=lay.method, delayed=lay.delayed)
    if lay.scale and not lay.exact_hessian and not lay.velocity:
        return _one_gain_jacobian(cache, lay, p, kernel)
    phi, dphi_dlam, dphi_dbeta = cache.phi, kernel[1], kernel[2]
    sigma = cache.features[:lay.n - 1]
    dsig_dk, dsig_dbeta = gap_sigma_derivatives(cache.md, p["rows"], p["cols"], p["g"], sigma,
                                                phi, dphi_dlam, dphi_dbeta)
    incidence = jax.nn.one_hot(p["rows"], lay.n).T + jax.nn.one_hot(p["cols"], lay.n).T   # (n, m)
    zero = jnp.zeros((1,))
    on_kb = jnp.concatenate([
        jnp.concatenate([dsig_dk, dsig_dbeta[:, None]], axis=1),
        jnp.concatenate([cache.dlam_bound, zero])[None, :],
        jnp.concatenate([cache.dxi, zero])[None, :],
        jnp.concatenate([incidence, jnp.zeros((lay.n, 1))], axis=1),
        jnp.concatenate([jnp.ones(lay.m), zero])[None, :],
        jnp.concatenate([p["rho_links"], zero])[None, :],
        jnp.concatenate([jnp.zeros(lay.m), jnp.ones(1)])[None, :],
        jnp.concatenate([jnp.zeros(lay.m), jnp.atleast_1d(p["tau"] * cache.bound[1])])[None, :],
    ], axis=0)
    velocity = None
    if lay.velocity:
        kernel_v = functions(cache.md.lam, cache.beta, p["tau"], method=lay.method, delayed=lay.delayed,
                             kind="velocity")
        sigma_v = cache.features[sum(lay.feature_sizes[:8]):sum(lay.feature_sizes[:9])]
        dsv_dk, dsv_dbeta = gap_sigma_derivatives(cache.md, p["rows"], p["cols"], p["g"], sigma_v, cache.phi_v,
                                                  kernel_v[1], kernel_v[2])
        on_kb = jnp.concatenate([on_kb, jnp.concatenate([dsv_dk, dsv_dbeta[:, None]], axis=1)], axis=0)
        velocity = (sigma_v, dsv_dk, dsv_dbeta, kernel_v)
    n_t = len(lay.max_terms)
    dt = jnp.zeros((n_t, lay.n_vars)).at[:, lay.n_vars - n_t:].set(jnp.eye(n_t))
    return jnp.concatenate([_through_link_map(on_kb, lay, p), dt], axis=0), (dsig_dk, dsig_dbeta, kernel, velocity)


def _admissible(md, beta, bound, lay: Layout, p):
    """Inside S with the exact margin ≥ m_min (τ > 0), connected, finite."""
    connected = md.lam[0] > 1e-12 * jnp.mean(md.lam)
    if not lay.delayed:
        return connected & (beta > 0)
    margin = bound - md.lam[-1] * p["tau"]
    return connected & (beta > 0) & (beta * p["tau"] < 1.0) & (margin >= p["m_min"])


@functools.lru_cache(maxsize=32)
def build_nlp(lay: Layout) -> NLP:
    """The problem's :class:`~riskdesign.design.solver.NLP` for a layout (cached: one per layout)."""

    def values(z, p):
        cache = _features(z, lay, p)
        f, c = _outer(cache.features, lay, p)
        ok = _admissible(cache.md, cache.beta, cache.bound[0], lay, p) & jnp.isfinite(f) & jnp.all(jnp.isfinite(c))
        return f, c, ok, cache

    def derivatives(z, p, cache):
        feature_jac, aux = _feature_jacobian(cache, lay, p)
        grad = jax.grad(lambda x: _outer(x, lay, p)[0])(cache.features) @ feature_jac
        if lay.n_constraints:
            jac = jax.jacfwd(lambda x: _outer(x, lay, p)[1])(cache.features) @ feature_jac
        else:
            jac = jnp.zeros((0, lay.n_vars))
        return grad, jac, (feature_jac, aux)

    def hessian(z, p, cache, aux, y):
        feature_jac, (dsig_dk, dsig_dbeta, kernel, velocity) = aux

        def lagrangian(x):
            f, c = _outer(x, lay, p)
            return f + (y @ c if lay.n_constraints else 0.0)

        weights = jax.grad(lagrangian)(cache.features)
        outer = jax.hessian(lagrangian)(cache.features)
        sigma, lam_w, xi_w = _split(weights, lay)[:3]
        h_kb = lagrangian_hessian(cache.md, p["rows"], p["cols"], p["g"], cache.features[:lay.n - 1], dsig_dk,
                                  dsig_dbeta, kernel, sigma, psi_xi=xi_w, psi_lam=lam_w,
                                  lse_temperature=p["lse_temperature"],
                                  dlam_dk=cache.dlam_bound)
        if velocity is not None:
            sigma_v, dsv_dk, dsv_dbeta, kernel_v = velocity
            h_kb = h_kb + lagrangian_hessian(cache.md, p["rows"], p["cols"], p["g"], sigma_v, dsv_dk, dsv_dbeta,
                                             kernel_v, _split(weights, lay)[8])
        if lay.delayed:
            # the bound's own curvature in β (its Jacobian row is in feature_jac)
            bound_weight = _split(weights, lay)[7]
            h_kb = h_kb.at[-1, -1].add(bound_weight * p["tau"] ** 2 * cache.bound[2])
        on_z = _through_link_map(_through_link_map(h_kb, lay, p).T, lay, p)   # linkᵀ H link
        return on_z + feature_jac.T @ outer @ feature_jac

    def lift(z, f, c, c_old, p):
        # raise each epigraph variable t_a until its rows keep 1 % of their old slack: an exact move
        # along t (F and c are affine in t), so a step that reduced t too much is corrected, not rejected
        n_rows = lay.n - 1
        offset = lay.n_k + int(lay.free_beta)
        for slot, index in enumerate(lay.max_terms):
            rows = slice(slot * n_rows, (slot + 1) * n_rows)
            need = jnp.max(c[rows] - 0.01 * c_old[rows])
            delta = jnp.where(jnp.isfinite(need), jnp.maximum(need, 0.0), 0.0)
            z = z.at[offset + slot].add(delta)
            c = c.at[rows].add(-delta)
            f = f + lay.terms[index][1] * p["load_scale"][slot] / p["f_scale"] * delta
        return z, f, c

    return NLP(values, derivatives, lift if lay.max_terms else None, hessian if lay.exact_hessian else None)


def evaluate_design(k, beta, lay: Layout, p):
    """(σ, Ξ, exact min margin, λ) of a design (values only): for reports and guards."""
    md = modes(k, p["rows"], p["cols"], lay.n)
    sigma = gap_sigma(md, p["g"], beta, p["tau"], method=lay.method, delayed=lay.delayed)
    xi, _ = effective_resistance_and_gradient(md)
    margin = max_stable_s1(beta * p["tau"]) - md.lam[-1] * p["tau"] if lay.delayed else jnp.inf
    return sigma, xi, margin, md.lam

