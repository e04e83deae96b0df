"""Independent references for the design tests: scipy's SLSQP on the epigraph form, brute-force uniform designs.

Nothing here uses riskdesign.design: σ comes from the public ``rd.sigma``,
the stability margin from eigenvalues and ``rd.max_stable_s1``, and the
optimiser is scipy's SLSQP (an active-set SQP) with its own finite-difference
gradients, or gradients of ``rd.sigma`` by JAX autodiff (``jac="jax"``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import scipy.optimize as so

import riskdesign as rd


def _weights(x, rows, cols, n):
    w = np.zeros((n, n))
    w[rows, cols] = x
    return w + w.T


def slsqp_max_sigma(mask, platoon, start_k, beta0, *, fix_beta=False, m_min=1e-3, jac="fd", xi_max=None,
                    k_max=None, k_min=0.0, vehicle_budget=None, maxiter=1000):
    """min t  s.t. σ_i(k, β) <= t, margin >= m_min (every mode), [Ξ <= xi_max], k_min <= k [<= k_max], [Σ_j k_ij <= K_i].

    Returns (max σ, weights, β, scipy result).  Variables are scaled by the start.
    """
    n = mask.shape[0]
    rows, cols = np.nonzero(np.triu(mask, 1))
    m = rows.size
    g, tau = platoon.g, platoon.tau_max
    k_scale = float(np.mean(start_k))

    def unpack(x):
        k = x[:m] * k_scale
        beta = beta0 if fix_beta else x[m] * beta0
        return k, beta

    def sig(x):
        k, beta = unpack(x)
        try:
            return np.asarray(rd.sigma(_weights(k, rows, cols, n), g=g, tau=tau, beta=beta))
        except rd.InvalidGraphError:   # a trial point of SLSQP's line search with every link at 0: rejected
            return np.full(n - 1, 1e6)

    def margin(x):
        k, beta = unpack(x)
        w = _weights(k, rows, cols, n)
        lam = np.linalg.eigvalsh(np.diag(w.sum(1)) - w)
        return float(rd.max_stable_s1(beta * tau)) - lam[-1] * tau - m_min

    cons = [{"type": "ineq", "fun": lambda x: x[-1] - sig(x) / s0}, {"type": "ineq", "fun": margin}]
    if xi_max is not None:
        cons.append({"type": "ineq", "fun": lambda x: 1.0 - float(rd.effective_resistance(
            _weights(unpack(x)[0], rows, cols, n))) / xi_max})
    if vehicle_budget is not None:
        incidence = np.zeros((n, m))   # vehicle i's links: Σ_j k_ij = (incidence k)_i
        incidence[rows, np.arange(m)] = incidence[cols, np.arange(m)] = 1.0
        budget = np.broadcast_to(np.asarray(vehicle_budget, dtype=float), (n,))
        extra = 0 if fix_beta else 1
        cons.append({"type": "ineq", "fun": lambda x: 1.0 - incidence @ (x[:m] * k_scale) / budget,
                     "jac": lambda x: np.concatenate([-incidence * k_scale / budget[:, None],
                                                      np.zeros((n, extra + 1))], axis=1)})
    if jac == "jax":
        w_of = lambda x: jnp.zeros((n, n)).at[rows, cols].set(x[:m] * k_scale)   # noqa: E731
        sig_jax = lambda x: rd.sigma(w_of(x) + w_of(x).T, g=g, tau=tau,        # noqa: E731
                                     beta=beta0 if fix_beta else x[m] * beta0)
        jacobian = jax.jit(jax.jacrev(sig_jax))
        cons[0]["jac"] = lambda x: np.concatenate(
            [-np.asarray(jacobian(jnp.asarray(x)))[:, :-1] / s0, np.ones((n - 1, 1))], axis=1)
    x0 = np.concatenate([start_k / k_scale, [] if fix_beta else [1.0], [0.0]])
    s0 = float(np.max(sig(x0)))
    x0[-1] = 1.001
    upper = None if k_max is None else k_max / k_scale
    bounds = [(k_min / k_scale, upper)] * m + ([] if fix_beta else [(1e-6, None)]) + [(None, None)]
    res = so.minimize(lambda x: x[-1], x0, jac=lambda x: np.eye(1, x.size, x.size - 1)[0], method="SLSQP",
                      constraints=cons, bounds=bounds, options={"ftol": 1e-14, "maxiter": maxiter})
    k, beta = unpack(res.x)
    w = _weights(k, rows, cols, n)
    return float(np.max(sig(res.x))), w, float(beta), res


def best_uniform(mask, platoon, beta0, *, fix_beta=False, m_min=1e-3):
    """min over (r, β) of max σ(r·mask, β) by a grid and a Nelder–Mead refinement (rd.sigma only)."""
    g, tau = platoon.g, platoon.tau_max
    unit = mask.astype(float)
    lam_max = np.linalg.eigvalsh(np.diag(unit.sum(1)) - unit)[-1]

    def value(r, beta):
        if r <= 0 or beta <= 0:
            return np.inf
        if tau > 0 and float(rd.max_stable_s1(beta * tau)) - lam_max * r * tau < m_min:
            return np.inf
        return float(np.max(np.asarray(rd.sigma(r * unit, g=g, tau=tau, beta=beta))))

    betas = [beta0] if fix_beta else beta0 * np.geomspace(0.3, 3.0, 25)
    best = (np.inf, None, None)
    for beta in betas:
        r_top = (float(rd.max_stable_s1(beta * tau)) - m_min) / (lam_max * tau) if tau > 0 else 100.0
        for r in np.linspace(0.02, 1.0, 40) * r_top:
            v = value(r, beta)
            if v < best[0]:
                best = (v, r, beta)
    _, r, beta = best
    if fix_beta:
        res = so.minimize_scalar(lambda r: value(r, beta0), bracket=(0.8 * r, r, min(1.2 * r, 0.999 * r_top)))
        return float(res.fun), float(res.x), beta0
    res = so.minimize(lambda x: value(x[0], x[1]), [r, beta], method="Nelder-Mead",
                      options={"xatol": 1e-11, "fatol": 1e-15, "maxiter": 4000})
    return float(res.fun), float(res.x[0]), float(res.x[1])


def slsqp_log_rate(mask, platoon, start_k, beta0, *, c, a, h, reduction="max", m_min=1e-3, maxiter=1000):
    """min over (k, β) of the max (or mean) events per hour of every pair (collision + detachment crossings).

    Rates come from the public ``rd.event_rates`` (Rice's formula on ``rd.sigma`` and
    ``rd.velocity_sigma``), gradients by JAX autodiff of it; ``max``: epigraph of the
    log-rates.  Returns (value = log of the max or mean rate, weights, β, scipy result).
    """
    n = mask.shape[0]
    rows, cols = np.nonzero(np.triu(mask, 1))
    m = rows.size
    g, tau, d = platoon.g, platoon.tau_max, platoon.d
    k_scale = float(np.mean(start_k))

    def w_of(x):
        half = jnp.zeros((n, n)).at[rows, cols].set(x[:m] * k_scale)
        return half + half.T

    def log_rates(x):
        r = rd.event_rates(w_of(x), g=g, tau=tau, beta=x[m] * beta0, d=d, c=c, a=a, h=h)
        return jnp.log(r.collision_rate + r.detachment_rate)

    def margin(x):
        w = np.asarray(w_of(jnp.asarray(x)))
        lam = np.linalg.eigvalsh(np.diag(w.sum(1)) - w)
        return float(rd.max_stable_s1(x[m] * beta0 * tau)) - lam[-1] * tau - m_min

    jac = jax.jit(jax.jacrev(log_rates))
    lr = jax.jit(log_rates)
    x0 = np.concatenate([start_k / k_scale, [1.0]])
    bounds = [(0.0, None)] * m + [(1e-6, None)]
    cons = [{"type": "ineq", "fun": margin}]
    if reduction == "max":
        x0 = np.concatenate([x0, [float(np.max(lr(jnp.asarray(x0))) + 1e-3)]])
        cons.append({"type": "ineq", "fun": lambda x: x[-1] - np.asarray(lr(jnp.asarray(x[:-1]))),
                     "jac": lambda x: np.concatenate([-np.asarray(jac(jnp.asarray(x[:-1]))), np.ones((n - 1, 1))],
                                                     axis=1)})
        res = so.minimize(lambda x: x[-1], x0, jac=lambda x: np.eye(1, x.size, x.size - 1)[0], method="SLSQP",
                          constraints=cons, bounds=bounds + [(None, None)],
                          options={"ftol": 1e-14, "maxiter": maxiter})
        x = res.x[:-1]
        value = float(np.max(lr(jnp.asarray(x))))
    else:
        mean = jax.jit(lambda x: jax.scipy.special.logsumexp(log_rates(x)) - jnp.log(n - 1))
        grad = jax.jit(jax.grad(lambda x: jax.scipy.special.logsumexp(log_rates(x)) - jnp.log(n - 1)))
        res = so.minimize(lambda x: float(mean(jnp.asarray(x))), x0, jac=lambda x: np.asarray(grad(jnp.asarray(x))),
                          method="SLSQP", constraints=cons, bounds=bounds, options={"ftol": 1e-14, "maxiter": maxiter})
        x = res.x
        value = float(mean(jnp.asarray(x)))
    return value, np.asarray(w_of(jnp.asarray(x))), float(x[m] * beta0), res
