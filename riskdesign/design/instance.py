r"""A design problem as :func:`riskdesign.optimize` holds it, and the host evaluation of its designs.

:class:`Instance` is everything fixed across the starts of one call (the
platoon, objective, constraints, options, risk constants, allowed links and
β bounds); :func:`true_values` evaluates a concrete design exactly as the
result reports it (σ through :mod:`riskdesign.design.evaluation`, Ξ, the
objective with its ``max_*`` terms as plain maxima); :class:`Run` is one
solve (or the uniform design) from one start.  Shared by the solver driver
(:mod:`riskdesign.design.optimizer`) and the uniform-gain guard
(:mod:`riskdesign.design.uniform`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

from ..errors import InvalidArgumentError
from ..model.graph import as_weights, unchecked_laplacian
from ..model.parameters import Platoon
from ..risk.specs import Collision, Detachment
from .evaluation import laplacian_modes, modal_sigmas
from .objective import Layout, objective_value
from .problem import DesignConstraints, DesignOptions, Objective

__all__ = ["Instance", "Values", "Run", "true_values", "modal_values", "xi_of", "HISTORY_COLUMNS",
           "EXACT_HESSIAN_FLOPS"]

#: largest estimated flop count of one exact Hessian, n (m n² + m² n), before BFGS is used instead.  Dense BFGS
#: does not learn the curvature of these problems beyond a few hundred variables: measured (2026-12-18, loaded
#: machine) n = 100 range 2: BFGS 500 iterations unconverged (KKT 2.7e-6) in 23 s, exact 27 iterations in 6.9 s
#: with compilation; range 3: 500 unconverged in 28 s against 28 in 9.1 s; n = 300 range 3 (9.6e10 flops,
#: ~4 s per Hessian): BFGS 500 unconverged (1.8e-5), exact converged in 69 iterations, 300 s, 1.2 GB
EXACT_HESSIAN_FLOPS = 1e11


@dataclasses.dataclass(frozen=True)
class Instance:
    """Everything fixed across the starts of one design problem."""

    platoon: Platoon
    objective: Objective
    constraints: DesignConstraints
    options: DesignOptions
    risk: dict
    mask: np.ndarray
    rows: np.ndarray
    cols: np.ndarray
    beta0: float
    beta_lo: float
    beta_hi: float
    pair_index: int
    collision: Collision | None = None
    detachment: Detachment | None = None
    rho_links: np.ndarray | None = None   # per-link cost weights (link budget reweighting)

    @property
    def n(self) -> int:
        return self.mask.shape[0]

    @property
    def tau(self) -> float:
        return float(self.platoon.tau_max)

    @property
    def free_beta(self) -> bool:
        return not self.constraints.fix_beta

    def layout(self, *, scale: bool, exact: bool) -> Layout:
        c = self.constraints
        return Layout(n=self.n, m=int(self.rows.size), scale=scale, free_beta=self.free_beta,
                      delayed=self.tau > 0, method=self.options.method, terms=self.objective.terms,
                      pair_index=self.pair_index, has_xi=c.xi_max is not None,
                      vehicle_budget=c.vehicle_budget is not None, total_budget=c.total_budget is not None,
                      exact_hessian=exact, velocity="rate" in self.objective.quantities)

    def exact_affordable(self, limit: float = EXACT_HESSIAN_FLOPS) -> bool:
        n, m = self.n, self.rows.size
        return n * (m * n * n + m * m * n) <= limit

    def budget_vector(self) -> np.ndarray:
        b = self.constraints.vehicle_budget
        if b is None:
            return np.ones(self.n)
        vec = np.broadcast_to(np.asarray(b, dtype=np.float64), (self.n,)) if np.ndim(b) == 0 or len(b) == 1 \
            else np.asarray(b, dtype=np.float64)
        if vec.shape != (self.n,):
            raise InvalidArgumentError(f"vehicle_budget: expected a number or {self.n} numbers, got {len(vec)}")
        return vec


class Values(NamedTuple):
    """A concrete design evaluated on the host (:func:`true_values`)."""

    sigma: np.ndarray
    xi: float
    value: float
    sigma_v: np.ndarray | None


def true_values(prob: Instance, w: np.ndarray, beta: float, *, checked: bool = False) -> Values:
    """σ, Ξ and the true objective of a design (``checked``: Assumption 1 validated first, as in :func:`riskdesign.sigma`).

    σ through :func:`riskdesign.design.evaluation.modal_sigmas` (the values of
    :func:`riskdesign.sigma`; one compiled mode-variance program shared with
    the uniform search).
    """
    if checked:
        as_weights(w)   # raises InvalidGraphError for a design that breaks Assumption 1
    lam, u2 = laplacian_modes(w)
    return modal_values(prob, lam, u2, beta, total=float(np.sum(np.triu(w, 1))),
                         link_cost=float(np.sum(prob.rho_links * w[prob.rows, prob.cols]))
                         if prob.rho_links is not None else 0.0)


def modal_values(prob: Instance, lam: np.ndarray, u2: np.ndarray, beta: float, *, total: float,
                  link_cost: float) -> Values:
    """:func:`true_values` from the design's non-zero modes, its Σk and its link cost Σρk."""
    sig, sig_v = modal_sigmas(lam, u2, prob.platoon.g, beta, prob.tau, method=prob.options.method,
                              velocity="rate" in prob.objective.quantities)
    if not np.all(np.isfinite(sig)):
        return Values(sig, math.inf, math.inf, sig_v)
    xi = float(prob.n * np.sum(1.0 / lam))
    if sig_v is not None and np.any(sig > prob.risk["rate_cap"]):
        # the constraint σ_i <= Δ of the rate problem (objective.build_nlp): beyond it a loose platoon has few
        # crossings only because its gaps drift slowly around a mean inside the event set -- no design at all
        return Values(sig, xi, math.inf, sig_v)
    par = dict(prob.risk, temperature=prob.objective.temperature, mu=prob.objective.mu, rho=prob.objective.rho)
    value = float(objective_value(sig, xi, total, prob.objective.terms, par, prob.pair_index, xp=np, sigma_v=sig_v))
    return Values(sig, xi, value + link_cost, sig_v)


def xi_of(w: np.ndarray) -> float:
    lam = np.linalg.eigvalsh(unchecked_laplacian(w))[1:]
    return float(w.shape[0] * np.sum(1.0 / lam))


#: columns of a solve's history: scaled objective, KKT residual, barrier parameter, step length
HISTORY_COLUMNS = 4


@dataclasses.dataclass
class Run:
    """One solve from one start."""

    w: np.ndarray
    beta: float
    value: float
    kkt: float
    status: str
    iterations: int
    evaluations: int
    history: np.ndarray
    multipliers: np.ndarray | None
