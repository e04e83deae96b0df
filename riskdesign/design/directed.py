r"""Design of directed platoons: link weights and per-vehicle gains through the delay H2 engine.

:func:`optimize_directed` chooses the weights :math:`k_{ij} \ge 0` of the
allowed directed links and the position gains :math:`\beta_i` (per vehicle,
or one common gain) of the general platoon of
:mod:`riskdesign.model.directed` (directed graph, delay, optional actuator
lag and pinned reference) to minimise a function of the gap standard
deviations :math:`\sigma_i`:

``"max_sigma"``
    the worst gap :math:`\max_i\sigma_i`, through the smooth surrogate
    :math:`\|\sigma\|_p = (\sum_i\sigma_i^p)^{1/p}` (``p``, default 16;
    :math:`\max_i\sigma_i \le \|\sigma\|_p \le (n-1)^{1/p}\max_i\sigma_i`).
    The optimiser works on the surrogate; the reported value and the
    "never worse" guarantee are on the true maximum.
``"sum_var"``
    :math:`\sum_i\sigma_i^2` (smooth as it stands).

**Method.**  Box-constrained spectral projected gradient (Birgin, Martínez &
Raydan 2000: Barzilai–Borwein steps, a non-monotone Armijo search along the
projected direction) on scaled variables (weights divided by their start
mean, gains by theirs), bounds :math:`0 \le k_{ij} \le k_{\max}` on the
allowed links and :math:`\beta_{\min} \le \beta_i \le \beta_{\max}`.
Values and gradients are those of the engine (one compiled
``value_and_grad`` per platoon structure).  Outside the stability region
the engine returns ``+inf``, which the line search rejects, so every
accepted iterate is exponentially stable.

**Certificate.**  The returned design is re-checked by the full-system
rightmost roots (:func:`riskdesign.delay_is_stable`, spectral
discretisation of the delay system) and the engine's argument-principle
count; ``result.abscissa`` is the rightmost root's real part.

**Convergence, honestly.**  ``converged`` is the first-order (KKT)
condition of the bound-constrained problem: the scaled projected gradient
:math:`\|x - P(x - \nabla f(x))\|_\infty \le` ``gtol`` :math:`\cdot(1+|f|)`
at the returned point (f the surrogate).  Otherwise a
:class:`~riskdesign.errors.RiskDesignWarning` says why it stopped.

**Never worse than the start.**  The search starts from the better of the
given start and the best *uniform* design (every allowed link the same
weight k, one common gain β, a log-grid search over k and β), and returns
the final KKT point if it is no worse than that start, otherwise the best
design seen by the true objective; so the result is never worse than either
(``result.start_value``, ``result.uniform_value``), and ``kkt`` is always
measured at the returned design.

May import: the shared primitives, kernel, model (layering).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
import warnings
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._config import ensure_float64
from .._validation import check_integer, check_option, check_scalar
from ..errors import InvalidArgumentError, InvalidGraphError, RiskDesignWarning
from ..kernel.delay_system import delay_is_stable, delay_rightmost_roots
from ..model.directed import as_directed_weights, directed_sigma, to_statespace

__all__ = ["optimize_directed", "DirectedDesignResult", "DIRECTED_OBJECTIVES", "directed_objective",
           "DirectedDesign", "is_directed_request", "optimize_directed_request", "DIRECTED_OPTIMIZE_OBJECTIVES"]

DIRECTED_OBJECTIVES = ("max_sigma", "sum_var")


class DirectedDesignResult(NamedTuple):
    """Result of :func:`optimize_directed`.

    Attributes
    ----------
    weights : numpy.ndarray (n, n)
        Designed directed weights (zero outside ``allowed``).
    beta : numpy.ndarray (n,)
        Designed position gains.
    sigma : numpy.ndarray (n - 1,)
        Gap standard deviations of the design.
    value : float
        True objective (``max sigma`` or ``sum sigma^2``) of the design.
    start_value, uniform_value : float
        True objective of the given start and of the best uniform design.
    surrogate : float
        The smooth objective the optimiser minimised, at the design.
    kkt : float
        Scaled projected-gradient norm at the design, relative to ``1 + |surrogate|``.
    converged : bool
        ``kkt <= gtol``.
    stable : bool
        Certified by the rightmost characteristic roots (and the engine's finite value).
    abscissa : float
        Real part of the rightmost characteristic root of the design.
    iterations : int
        Projected-gradient iterations.
    evaluations : int
        Engine value-and-gradient evaluations (line search included).
    message : str
        Why the iteration stopped.
    seconds : float
        Wall time.
    """

    weights: np.ndarray
    beta: np.ndarray
    sigma: np.ndarray
    value: float
    start_value: float
    uniform_value: float
    surrogate: float
    kkt: float
    converged: bool
    stable: bool
    abscissa: float
    iterations: int
    evaluations: int
    message: str
    seconds: float


def _true_value(sigma: np.ndarray, objective: str) -> float:
    sigma = np.asarray(sigma, dtype=float)
    if not np.all(np.isfinite(sigma)):
        return math.inf
    return float(np.max(sigma)) if objective == "max_sigma" else float(np.sum(sigma**2))


def directed_objective(weights, beta, *, g, tau, objective: str = "max_sigma", p: float = 16.0, eta=0.0,
                       pin=None):
    r"""The smooth design objective of :func:`optimize_directed` (jit/grad-safe).

    Parameters
    ----------
    weights : array_like (n, n)
        Directed weights (as :func:`riskdesign.directed_sigma`).
    beta : float or array_like (n,)
        Position gains.
    g, tau, eta, pin
        As in :func:`riskdesign.directed_sigma`.
    objective : {"max_sigma", "sum_var"}
        ``"max_sigma"``: :math:`\|\sigma\|_p`; ``"sum_var"``: :math:`\sum\sigma_i^2`.
    p : float
        Exponent of the ``"max_sigma"`` surrogate (>= 2).

    Returns
    -------
    jax.Array
        Scalar; ``+inf`` outside the stability region.

    Examples
    --------
    >>> import numpy as np
    >>> import riskdesign as rd
    >>> from riskdesign.design.directed import directed_objective
    >>> w = rd.topologies.pf(4, 1.0)
    >>> s = np.asarray(rd.directed_sigma(w, g=1.0, tau=0.1, beta=0.5))
    >>> v = directed_objective(w, 0.5, g=1.0, tau=0.1, objective="sum_var")
    >>> bool(abs(float(v) - float(np.sum(s**2))) < 1e-12)
    True
    """
    check_option(objective, "objective", DIRECTED_OBJECTIVES)
    sigma = directed_sigma(weights, g=g, tau=tau, beta=beta, eta=eta, pin=pin)
    return _surrogate(sigma, objective, p)


def _surrogate(sigma, objective, p):
    if objective == "sum_var":
        return jnp.sum(sigma**2)
    top = jax.lax.stop_gradient(jnp.max(sigma))
    top = jnp.where(jnp.isfinite(top) & (top > 0), top, 1.0)
    return top * jnp.sum((sigma / top) ** p) ** (1.0 / p)


@functools.lru_cache(maxsize=16)
def _compiled(objective: str, p: float, has_pin: bool, eta: float | tuple):
    """One jitted value_and_grad (with sigma as aux) per objective and lag; shapes are cached by jit.

    The lag is a constant of the closure: its concrete value decides the state (no lag, uniform or
    per-vehicle lag), which a traced argument could not.
    """
    eta_value = np.asarray(eta, dtype=float)

    def fun(k, beta, g, tau, pin):
        sigma = directed_sigma(k, g=g, tau=tau, beta=beta, eta=eta_value, pin=pin if has_pin else None)
        return _surrogate(sigma, objective, p), sigma

    return jax.jit(jax.value_and_grad(fun, argnums=(0, 1), has_aux=True))


class _Problem(NamedTuple):
    mask: np.ndarray          # (n, n) allowed links
    per_vehicle: bool
    k_bounds: tuple
    b_bounds: tuple
    k_scale: float
    b_scale: float
    g: float
    tau: float
    eta: object
    pin: object
    objective: str
    p: float


def _unpack(x, prob: _Problem):
    n = prob.mask.shape[0]
    m = int(prob.mask.sum())
    k = np.zeros((n, n))
    k[prob.mask] = x[:m] * prob.k_scale
    beta = x[m:] * prob.b_scale
    return k, (beta if prob.per_vehicle else np.full(n, beta[0]))


def _pack(k, beta, prob: _Problem):
    b = np.asarray(beta, dtype=float)
    b = b if prob.per_vehicle else np.array([float(np.mean(b))])
    return np.concatenate([k[prob.mask] / prob.k_scale, b / prob.b_scale])


def _bounds(prob: _Problem):
    m = int(prob.mask.sum())
    nb = prob.mask.shape[0] if prob.per_vehicle else 1
    lo = np.concatenate([np.full(m, prob.k_bounds[0] / prob.k_scale), np.full(nb, prob.b_bounds[0] / prob.b_scale)])
    hi = np.concatenate([np.full(m, prob.k_bounds[1] / prob.k_scale), np.full(nb, prob.b_bounds[1] / prob.b_scale)])
    return lo, hi


class _Evaluator:
    """Surrogate, scaled gradient and sigma at scaled variables x (counts calls)."""

    def __init__(self, prob: _Problem):
        self.prob = prob
        eta = np.asarray(prob.eta, dtype=float)
        self.fun = _compiled(prob.objective, float(prob.p), prob.pin is not None,
                             float(eta) if eta.ndim == 0 else tuple(eta.tolist()))
        self.calls = 0

    def __call__(self, x):
        prob = self.prob
        k, beta = _unpack(x, prob)
        self.calls += 1
        pin = jnp.zeros(k.shape[0]) if prob.pin is None else prob.pin
        (value, sigma), (dk, db) = self.fun(jnp.asarray(k), jnp.asarray(beta), prob.g, prob.tau, pin)
        value, sigma = float(value), np.asarray(sigma)
        if not np.isfinite(value):
            return math.inf, None, sigma
        dk, db = np.asarray(dk), np.asarray(db)
        grad_b = db * prob.b_scale if prob.per_vehicle else np.array([np.sum(db) * prob.b_scale])
        grad = np.concatenate([dk[prob.mask] * prob.k_scale, grad_b])
        if not np.all(np.isfinite(grad)):
            return math.inf, None, sigma
        return value, grad, sigma


def _kkt(x, grad, lo, hi, value):
    step = np.clip(x - grad, lo, hi) - x
    return float(np.max(np.abs(step)) / (1.0 + abs(value)))


def _spg(evaluate: _Evaluator, x0, lo, hi, *, gtol, max_iter, objective, memory=10):
    """Spectral projected gradient (non-monotone); returns the best point by the true objective."""
    x = np.clip(x0, lo, hi)
    f, grad, sigma = evaluate(x)
    if grad is None:
        raise InvalidArgumentError("weights0: expected a start in the stability region (sigma finite), got +inf")
    history = [f]
    best = (_true_value(sigma, objective), x.copy(), f, grad.copy(), sigma)
    initial_true, last_sigma = best[0], sigma
    step_len = 1.0 / max(np.max(np.abs(np.clip(x - grad, lo, hi) - x)), 1e-12)
    step_len = min(step_len, 1.0)
    message, it = "max_iter", 0
    for it in range(1, max_iter + 1):
        if _kkt(x, grad, lo, hi, f) <= gtol:
            message = "kkt"
            it -= 1
            break
        d = np.clip(x - step_len * grad, lo, hi) - x
        slope = float(grad @ d)
        if slope >= 0:
            message = "no_descent"
            break
        f_ref = max(history[-memory:])
        alpha, accepted = 1.0, False
        for _ in range(40):
            x_new = x + alpha * d
            f_new, g_new, s_new = evaluate(x_new)
            if g_new is not None and f_new <= f_ref + 1e-4 * alpha * slope:
                accepted = True
                break
            alpha *= 0.5 if g_new is not None else 0.25     # outside S: shrink faster
        if not accepted:
            message = "line_search"
            break
        s_vec, y_vec = x_new - x, g_new - grad
        x, f, grad, last_sigma = x_new, f_new, g_new, s_new
        history.append(f)
        true = _true_value(s_new, objective)
        if true < best[0] or (true == best[0] and f < best[2]):
            best = (true, x.copy(), f, grad.copy(), s_new)
        sy = float(s_vec @ y_vec)
        step_len = float(s_vec @ s_vec) / sy if sy > 0 else 1e3
        step_len = min(max(step_len, 1e-10), 1e10)
    else:
        if _kkt(x, grad, lo, hi, f) <= gtol:
            message = "kkt"
    # a KKT point of the surrogate is returned if it is no worse than the start (the best iterate by the
    # true objective may be another point, whose KKT measure would then not certify anything)
    last_true = _true_value(last_sigma, objective)
    if message == "kkt" and last_true <= initial_true:
        best = (last_true, x.copy(), f, grad.copy(), last_sigma)
    return best, it, message


def _uniform_best(prob: _Problem, n_grid: int):
    """Best uniform design (common k on the allowed links, common beta) on a log grid, by the true objective."""
    ks = prob.k_scale * np.geomspace(1 / 8, 8, n_grid)
    betas = prob.b_scale * np.geomspace(1 / 4, 4, max(3, n_grid // 3))
    ks = ks[(ks >= prob.k_bounds[0]) & (ks <= prob.k_bounds[1])]
    betas = betas[(betas >= prob.b_bounds[0]) & (betas <= prob.b_bounds[1])]
    best = (math.inf, None, None)
    n = prob.mask.shape[0]
    for beta in betas:
        for k in ks:
            s = directed_sigma(jnp.asarray(k * prob.mask.astype(float)), g=prob.g, tau=prob.tau, beta=jnp.full(n, beta),
                               eta=prob.eta, pin=prob.pin)
            value = _true_value(np.asarray(s), prob.objective)
            if value < best[0]:
                best = (value, k * prob.mask.astype(float), np.full(n, beta))
    return best


def _mask(allowed, w0: np.ndarray, order) -> np.ndarray:
    n = w0.shape[0]
    if allowed is None:
        return w0 > 0
    if hasattr(allowed, "nodes") and hasattr(allowed, "edges"):
        a = np.asarray(as_directed_weights(allowed, order=order))
    else:
        a = np.asarray(allowed, dtype=float) if not isinstance(allowed, str) else None
        if a is None or a.shape != (n, n):
            raise InvalidGraphError(f"allowed: expected an ({n}, {n}) mask or a DiGraph, got {allowed!r:.60}")
    mask = (a > 0) & ~np.eye(n, dtype=bool)
    if np.any((w0 > 0) & ~mask):
        i, j = np.argwhere((w0 > 0) & ~mask)[0]
        raise InvalidGraphError(f"allowed: expected to contain the start's links, got w0[{i + 1}, {j + 1}] > 0 "
                                "on a link that is not allowed (a non-symmetric allowed mask asks for a directed "
                                "design; give a symmetric mask for an undirected one)")
    return mask


def optimize_directed(weights0, *, g, tau, beta0, allowed=None, objective: str = "max_sigma", eta=0.0, pin=None,
                      per_vehicle_beta: bool = True, k_max=None, beta_bounds=None, p: float = 16.0,
                      gtol: float = 1e-6, max_iter: int = 200, uniform_grid: int = 12, order=None,
                      warn: bool = True) -> DirectedDesignResult:
    r"""Risk-aware design of a directed platoon: weights of allowed directed links and per-vehicle gains.

    Parameters
    ----------
    weights0 : array_like (n, n) or networkx.DiGraph
        Start weights (``weights0[i, j]``: vehicle i + 1 uses vehicle j + 1,
        as :func:`riskdesign.directed_sigma`); must be stable.
    g, tau : float, keyword-only
        Noise intensity and delay (as :func:`riskdesign.directed_sigma`).
    beta0 : float or array_like (n,), keyword-only
        Start gains.
    allowed : array_like (n, n), networkx.DiGraph or None, keyword-only
        Directed links that may carry weight (non-zero entries); default: the
        start's links.  Need not be symmetric.
    objective : {"max_sigma", "sum_var"}, keyword-only
        See the module docstring.
    eta, pin : keyword-only
        Actuator lag and reference pinning (fixed, not designed).
    per_vehicle_beta : bool, keyword-only
        Design one gain per vehicle (default) or one common gain.
    k_max : float, optional, keyword-only
        Upper bound of each weight (default ``8 * max(weights0)``).
    beta_bounds : (float, float), optional, keyword-only
        Bounds of the gains (default ``(min(beta0) / 8, 8 * max(beta0))``).
    p : float, keyword-only
        Exponent of the ``"max_sigma"`` surrogate (2 <= p <= 128).
    gtol : float, keyword-only
        KKT tolerance (scaled projected gradient relative to 1 + |f|).
    max_iter : int, keyword-only
        Projected-gradient iterations.
    uniform_grid : int, keyword-only
        Grid size of the uniform-design search over k (β gets a third of it);
        0 skips it.
    order : sequence, optional, keyword-only
        Node order of graph inputs.
    warn : bool, keyword-only
        Warn when not converged.

    Returns
    -------
    DirectedDesignResult

    Raises
    ------
    InvalidArgumentError
        Bad parameters (named), an unstable start.
    InvalidGraphError
        Bad weights or ``allowed`` (shape; a start link that is not allowed).

    Warns
    -----
    RiskDesignWarning
        Not converged (the KKT measure and the stop reason), or a design the
        roots could not certify (never returned silently).

    Examples
    --------
    >>> import numpy as np
    >>> import riskdesign as rd
    >>> from riskdesign.design.directed import optimize_directed
    >>> res = optimize_directed(rd.topologies.pf(4, 1.0), g=1.0, tau=0.2, beta0=0.5, objective="sum_var")
    >>> bool(res.converged and res.stable and res.value <= min(res.start_value, res.uniform_value))
    True

    Notes
    -----
    Exact gradients of the engine (:func:`riskdesign.directed_sigma`);
    cost per iteration one value-and-gradient (a few for the line search).
    The problem is not convex: the result is a KKT point from the better
    start, not a certified global optimum.
    """
    ensure_float64()
    start_time = time.perf_counter()
    check_option(objective, "objective", DIRECTED_OBJECTIVES)
    p = check_scalar(p, "p", ">0")
    if not 2 <= p <= 128:
        raise InvalidArgumentError(f"p: expected a value in [2, 128], got {p!r}")
    gtol = check_scalar(gtol, "gtol", ">0")
    max_iter = check_integer(max_iter, "max_iter", low=0)
    uniform_grid = check_integer(uniform_grid, "uniform_grid", low=0)
    w0 = np.asarray(as_directed_weights(weights0, order=order))
    n = w0.shape[0]
    mask = _mask(allowed, w0, order)
    beta0_arr = np.broadcast_to(np.asarray(beta0, dtype=float), (n,)) if np.ndim(beta0) == 0 else np.asarray(beta0, float)
    if not isinstance(per_vehicle_beta, (bool, np.bool_)):
        raise InvalidArgumentError(f"per_vehicle_beta: expected True or False, got {per_vehicle_beta!r}")
    if not per_vehicle_beta and beta0_arr.ndim == 1 and beta0_arr.size and np.ptp(beta0_arr) > 0:
        raise InvalidArgumentError("beta0: expected a common gain with per_vehicle_beta=False, got "
                                   f"{np.round(beta0_arr, 6).tolist()[:8]}")
    s0 = np.asarray(directed_sigma(w0, g=g, tau=tau, beta=beta0_arr, eta=eta, pin=pin))   # validates everything
    start_value = _true_value(s0, objective)
    if not math.isfinite(start_value):
        raise InvalidArgumentError("weights0: expected a start in the stability region (sigma finite), got +inf")
    k_scale = float(np.mean(w0[mask])) if np.any(w0[mask] > 0) else 1.0
    b_scale = float(np.mean(beta0_arr))
    k_hi = 8.0 * float(np.max(w0)) if k_max is None else check_scalar(k_max, "k_max", ">0")
    if beta_bounds is None:
        b_lo, b_hi = float(np.min(beta0_arr)) / 8, 8.0 * float(np.max(beta0_arr))
    else:
        if np.ndim(beta_bounds) != 1 or len(beta_bounds) != 2:
            raise InvalidArgumentError(f"beta_bounds: expected (low, high), got {beta_bounds!r}")
        b_lo, b_hi = (check_scalar(b, "beta_bounds", ">0") for b in beta_bounds)
        if not b_lo < b_hi:
            raise InvalidArgumentError(f"beta_bounds: expected low < high, got {beta_bounds!r}")
        if not (b_lo <= float(np.min(beta0_arr)) and float(np.max(beta0_arr)) <= b_hi):
            raise InvalidArgumentError(f"beta_bounds: expected to contain beta0, got {beta_bounds!r}")
    if k_hi < float(np.max(w0)):
        raise InvalidArgumentError(f"k_max: expected at least the largest start weight {float(np.max(w0))!r}, "
                                   f"got {k_hi!r}")
    pin_arr = None
    if pin is not None:
        pin_arr = jnp.asarray(np.zeros(n) + (np.eye(n)[n - 1] * float(pin) if np.ndim(pin) == 0 else np.asarray(pin)))
    prob = _Problem(mask, bool(per_vehicle_beta), (0.0, k_hi), (b_lo, b_hi), k_scale, b_scale, float(g), float(tau),
                    np.asarray(eta, dtype=float), pin_arr, objective, float(p))

    uniform_value, k_u, b_u = _uniform_best(prob, uniform_grid) if uniform_grid else (math.inf, None, None)
    if uniform_value < start_value:
        x0 = _pack(k_u, b_u, prob)
    else:
        x0 = _pack(np.where(mask, w0, 0.0), beta0_arr, prob)
    lo, hi = _bounds(prob)
    evaluate = _Evaluator(prob)
    (value, x, f, grad, sigma), iterations, message = _spg(evaluate, x0, lo, hi, gtol=gtol, max_iter=max_iter,
                                                           objective=objective)
    kkt = _kkt(x, grad, lo, hi, f)
    k, beta = _unpack(x, prob)
    ss = to_statespace(k, g=g, tau=tau, beta=beta, eta=eta, pin=pin)
    abscissa = float(np.max(delay_rightmost_roots(ss.A0, ss.A1, tau, k=2).real))
    stable = bool(delay_is_stable(ss.A0, ss.A1, tau)) and math.isfinite(value)
    converged = kkt <= gtol
    if warn and not converged:
        warnings.warn(f"optimize_directed: not converged (KKT measure {kkt:.2e} > gtol {gtol:.0e}, stop: {message} "
                      f"after {iterations} iterations); the design is stable and no worse than the start, but may "
                      "not be optimal: raise max_iter or gtol", RiskDesignWarning, stacklevel=2)
    if not stable:
        warnings.warn(f"optimize_directed: the rightmost roots do not certify the design (abscissa {abscissa:.3g}); "
                      "treat it as unverified", RiskDesignWarning, stacklevel=2)
    return DirectedDesignResult(k, beta, np.asarray(sigma), value, start_value, uniform_value, float(f), kkt,
                                converged, stable, abscissa, iterations, evaluate.calls, message,
                                time.perf_counter() - start_time)


# --- rd.optimize on directed input -----------------------------------------------------------------

#: objectives of :func:`riskdesign.optimize` that a directed design supports
DIRECTED_OPTIMIZE_OBJECTIVES = ("max_sigma", "max_collision", "max_detachment", "sum_var")


def _is_directed_graph(x) -> bool:
    return hasattr(x, "is_directed") and hasattr(x, "edges") and bool(x.is_directed())


def _non_symmetric_matrix(x) -> bool:
    if x is None or isinstance(x, str) or hasattr(x, "edges"):
        return False
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        return False
    # the symmetric path accepts round-off asymmetry (relative 1e-12, riskdesign.model.graph.as_weights)
    return a.ndim == 2 and a.shape[0] == a.shape[1] and not np.all(np.isclose(a, a.T, rtol=1e-12, atol=0.0))


def implicit_direction(weights0, allowed=None, beta0=None) -> float | None:
    """max |w − wᵀ| where only unequal weights on symmetric links make the request directed, else None.

    A DiGraph, a non-symmetric ``allowed``, per-vehicle gains or a one-way
    link (an asymmetric pattern, e.g. predecessor following) ask for a
    directed platoon explicitly; a matrix whose links all go both ways with
    different weights usually means a start that was not symmetrised.

    Examples
    --------
    >>> import numpy as np, riskdesign as rd
    >>> from riskdesign.design.directed import implicit_direction
    >>> w = np.array([[0.0, 1.0], [2.0, 0.0]])
    >>> implicit_direction(w), implicit_direction(rd.topologies.pf(3, 1.0))
    (1.0, None)
    """
    explicit = (_is_directed_graph(weights0) or _is_directed_graph(allowed) or _non_symmetric_matrix(allowed)
                or (beta0 is not None and np.ndim(beta0) >= 1))
    if explicit or not _non_symmetric_matrix(weights0):
        return None
    a = np.asarray(weights0, dtype=float)
    if not np.array_equal(a != 0, (a != 0).T):
        return None
    return float(np.max(np.abs(a - a.T)))


def is_directed_request(weights0, allowed=None, beta0=None) -> bool:
    """Whether :func:`riskdesign.optimize` should use the directed (delay-engine) design.

    True when ``weights0`` or ``allowed`` is a directed graph (``networkx.DiGraph``)
    or a non-symmetric square matrix, or ``beta0`` has one gain per vehicle (an
    array).  Everything else (the paper's symmetric problem) is False and keeps the
    Theorem-2 path unchanged.

    Examples
    --------
    >>> import numpy as np, riskdesign as rd
    >>> from riskdesign.design.directed import is_directed_request
    >>> is_directed_request(rd.topologies.pf(4, 1.0)), is_directed_request(rd.topologies.path(4, 1.0))
    (True, False)
    >>> is_directed_request(rd.topologies.path(4, 1.0), beta0=np.full(4, 0.5))
    True
    """
    return (_is_directed_graph(weights0) or _is_directed_graph(allowed) or _non_symmetric_matrix(weights0)
            or _non_symmetric_matrix(allowed) or (beta0 is not None and np.ndim(beta0) >= 1))


@dataclasses.dataclass(frozen=True, eq=False)
class DirectedDesign:
    r"""Result of :func:`riskdesign.optimize` for a directed platoon (arrays are NumPy float64).

    The attribute names are those of :class:`riskdesign.DesignResult` where
    the quantity exists for a directed platoon; ``beta`` is per vehicle.

    Attributes
    ----------
    weights : ndarray (n, n)
        Designed directed weights (``weights[i, j]``: vehicle i + 1 uses vehicle
        j + 1; 0 off the allowed links).
    beta : ndarray (n,)
        Designed position gains (all equal to ``beta0`` with ``constraints.fix_beta``).
    sigma : ndarray (n-1,)
        Gap standard deviations (delay engine).
    collision_risk, detachment_risk : ndarray (n-1,) or None
        Value-at-risk per pair (None without the specification or ``d``).
    objective : float
        The objective at the design (``max_*`` as plain maxima; ``sum_var``: Σσ²).
    kkt_residual : float
        Scaled projected-gradient norm (first-order condition of the box-constrained problem).
    converged : bool
        ``kkt_residual <= options.tol`` (or the tolerance given).
    stop_reason : str
        ``"converged"``, ``"max_iter"``, ``"line_search"`` or ``"no_descent"``.
    n_iter, n_evaluations : int
        Projected-gradient iterations; engine value-and-gradient evaluations.
    wall_time : float
        Seconds, including compilation.
    start : str
        ``"given"`` or ``"uniform"`` (the better of the two started the search).
    start_objectives : ndarray (2,)
        Objective (the optimiser's measure: max σ or Σσ²) of the given and of the best uniform start.
    uniform_objective : float
        That of the best uniform design (common weight, common gain).
    stable : bool
        Certified by the rightmost characteristic roots of the full delay system.
    abscissa : float
        Real part of the rightmost characteristic root.
    n_edges, n_allowed : int
        Directed links with weight > 0; allowed directed links.
    settings : dict
        ``platoon``, ``objective`` (the name), ``constraints``, ``options``,
        ``collision``, ``detachment``, ``beta0``, ``allowed_edges`` (1-based ``[i, j]``).
    """

    weights: np.ndarray
    beta: np.ndarray
    sigma: np.ndarray
    collision_risk: np.ndarray | None
    detachment_risk: np.ndarray | None
    objective: float
    kkt_residual: float
    converged: bool
    stop_reason: str
    n_iter: int
    n_evaluations: int
    wall_time: float
    start: str
    start_objectives: np.ndarray
    uniform_objective: float
    stable: bool
    abscissa: float
    n_edges: int
    n_allowed: int
    settings: dict

    @property
    def sparsity(self) -> float:
        """Share of the allowed directed links that carry no weight."""
        return 1.0 - self.n_edges / self.n_allowed if self.n_allowed else 0.0

    def to_networkx(self):
        """The design as a ``networkx.DiGraph`` on vehicles 1..n (edge i -> j: i uses j, attribute ``weight``)."""
        import networkx as nx

        n = self.weights.shape[0]
        graph = nx.DiGraph()
        graph.add_nodes_from(range(1, n + 1))
        for i, j in zip(*np.nonzero(self.weights)):
            graph.add_edge(int(i) + 1, int(j) + 1, weight=float(self.weights[i, j]))
        return graph

    def summary(self) -> dict:
        """Headline numbers (plain Python types)."""
        return {"n": int(self.weights.shape[0]), "objective": self.objective, "max_sigma": float(np.max(self.sigma)),
                "converged": self.converged, "stop_reason": self.stop_reason, "kkt_residual": self.kkt_residual,
                "stable": self.stable, "abscissa": self.abscissa, "n_edges": self.n_edges,
                "n_allowed": self.n_allowed, "start": self.start, "wall_time": self.wall_time}


def _objective_name(objective) -> str:
    if isinstance(objective, str):
        name = objective
    else:
        terms = getattr(objective, "terms", None)
        simple = (terms is not None and len(terms) == 1 and terms[0][1] == 1.0 and getattr(objective, "mu", 0) == 0
                  and getattr(objective, "rho", 0) == 0)
        name = terms[0][0] if simple else None
    if name not in DIRECTED_OPTIMIZE_OBJECTIVES:
        raise InvalidArgumentError(f"objective: expected one of {list(DIRECTED_OPTIMIZE_OBJECTIVES)} for a directed "
                                   f"platoon (directed graph or per-vehicle beta0), got {objective!r:.80}")
    return name


def _directed_settings(constraints, options):
    """(k_max, beta_bounds, fix_beta, gtol, max_iter) from DesignConstraints / DesignOptions (supported fields only)."""
    from .problem import DesignConstraints, DesignOptions

    c = constraints if constraints is not None else DesignConstraints()
    o = options if options is not None else DesignOptions()
    for name, value, cls in (("constraints", c, DesignConstraints), ("options", o, DesignOptions)):
        if not isinstance(value, cls):
            raise InvalidArgumentError(f"{name}: expected a riskdesign.{cls.__name__}, got {type(value).__name__}")
    default = DesignConstraints()
    supported = {"k_max", "beta_min", "beta_max", "fix_beta"}
    for field in dataclasses.fields(DesignConstraints):
        if field.name not in supported and getattr(c, field.name) != getattr(default, field.name):
            raise InvalidArgumentError(f"constraints.{field.name}: not supported for a directed platoon (supported: "
                                       f"{sorted(supported)}), got {getattr(c, field.name)!r}")
    k_max = None if math.isinf(c.k_max) else float(c.k_max)
    return k_max, (c.beta_min, c.beta_max), bool(c.fix_beta), float(o.tol), int(o.max_iter), c, o


def optimize_directed_request(weights0, platoon=None, *, beta0, objective="max_sigma", allowed=None, collision=None,
                              detachment=None, constraints=None, options=None, g=None, tau=None, d=None,
                              eta=0.0, pin=None) -> DirectedDesign:
    r""":func:`riskdesign.optimize` for directed graphs and per-vehicle gains (through :func:`optimize_directed`).

    Called by :func:`riskdesign.optimize` when :func:`is_directed_request`;
    the arguments are those of :func:`riskdesign.optimize`:

    * ``objective``: ``"max_sigma"``, ``"sum_var"`` (Σσ²), or
      ``"max_collision"`` / ``"max_detachment"`` (the value-at-risk of every pair
      is increasing in its σ with one ``d``, ``c``, ``ε`` for all pairs, so these
      have the same minimiser as ``"max_sigma"``; the result reports the risks);
    * ``constraints``: ``k_max``, ``beta_min``, ``beta_max`` and ``fix_beta``;
      other fields must keep their defaults (a named error otherwise);
    * ``options``: ``tol`` (KKT tolerance) and ``max_iter``;
    * ``platoon.tau`` must be one delay (no interval);
    * ``allowed``: default the start's links (not all pairs: the complete
      digraph has n(n - 1) links); a DiGraph or any 0/1 matrix otherwise.

    Gains: one gain per vehicle is designed (from a scalar or an array
    ``beta0``); ``constraints.fix_beta`` keeps one common gain ``beta0``
    fixed and designs the weights only.  ``eta`` (actuator lag) and ``pin``
    (reference pinning) are fixed model parameters, as in
    :func:`optimize_directed`.

    Examples
    --------
    >>> import riskdesign as rd
    >>> res = rd.optimize(rd.topologies.pf(4, 1.0), g=1.0, tau=0.2, beta0=0.5, objective="sum_var")
    >>> type(res).__name__, res.converged, res.stable, res.beta.shape
    ('DirectedDesign', True, True, (4,))
    """
    from ..model.parameters import resolve_platoon

    ensure_float64()
    start_time = time.perf_counter()
    platoon = resolve_platoon(platoon, g=g, tau=tau, d=d, what="optimize")
    tau_value = float(platoon.scalar_tau("optimize (directed platoon)"))
    name = _objective_name(objective)
    k_max, (b_lo, b_hi), fix_beta, gtol, max_iter, c, o = _directed_settings(constraints, options)
    if collision is None and name == "max_collision":
        raise InvalidArgumentError("collision: expected a riskdesign.Collision for objective 'max_collision', got None")
    if detachment is None and name == "max_detachment":
        raise InvalidArgumentError("detachment: expected a riskdesign.Detachment for objective 'max_detachment', "
                                   "got None")
    beta_arr = np.asarray(beta0, dtype=float)
    if fix_beta:
        if beta_arr.ndim and np.ptp(beta_arr) > 0:
            raise InvalidArgumentError("constraints.fix_beta: expected one common beta0 with fixed gains, got "
                                       f"{np.round(beta_arr, 6).tolist()[:8]}")
        b = float(beta_arr.ravel()[0])
        bounds = (b * (1 - 1e-12), b * (1 + 1e-12))
    elif b_lo is None and b_hi is None:
        bounds = None
    else:
        lo = b_lo if b_lo is not None else float(np.min(beta_arr)) / 8
        hi = b_hi if b_hi is not None and math.isfinite(b_hi) else max(8.0 * float(np.max(beta_arr)), lo * 64)
        bounds = (lo, hi)
    inner = "sum_var" if name == "sum_var" else "max_sigma"
    res = optimize_directed(weights0, g=platoon.g, tau=tau_value, beta0=beta0, allowed=allowed, objective=inner,
                            eta=eta, pin=pin, per_vehicle_beta=not fix_beta, k_max=k_max, beta_bounds=bounds,
                            gtol=gtol, max_iter=max_iter, warn=True)
    sig = np.asarray(res.sigma, dtype=float)
    coll = collision.risk(sig, d=platoon.d) if collision is not None and platoon.d else None
    det = detachment.risk(sig, d=platoon.d) if detachment is not None and platoon.d else None
    value = {"max_sigma": res.value, "sum_var": res.value,
             "max_collision": float(np.max(coll)) if coll is not None else math.nan,
             "max_detachment": float(np.max(det)) if det is not None else math.nan}[name]
    w0 = np.asarray(as_directed_weights(weights0))
    mask = _mask(allowed, w0, None)
    reason = {"kkt": "converged"}.get(res.message, res.message)
    settings = {"platoon": platoon, "objective": name, "constraints": c, "options": o, "collision": collision,
                "detachment": detachment, "beta0": beta_arr.tolist() if beta_arr.ndim else float(beta_arr),
                "allowed_edges": [[int(i) + 1, int(j) + 1] for i, j in zip(*np.nonzero(mask))]}
    return DirectedDesign(
        weights=np.asarray(res.weights, dtype=float), beta=np.asarray(res.beta, dtype=float), sigma=sig,
        collision_risk=None if coll is None else np.asarray(coll, dtype=float),
        detachment_risk=None if det is None else np.asarray(det, dtype=float), objective=float(value),
        kkt_residual=float(res.kkt), converged=bool(res.converged), stop_reason=reason, n_iter=int(res.iterations),
        n_evaluations=int(res.evaluations), wall_time=time.perf_counter() - start_time,
        start="uniform" if res.uniform_value < res.start_value else "given",
        start_objectives=np.array([res.start_value, res.uniform_value]), uniform_objective=float(res.uniform_value),
        stable=bool(res.stable), abscissa=float(res.abscissa), n_edges=int(np.count_nonzero(res.weights)),
        n_allowed=int(mask.sum()), settings=settings)
