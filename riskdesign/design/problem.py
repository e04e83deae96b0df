r"""The design problem's typed objects: what to minimise, under which constraints, how.

* :class:`Objective` — the named terms ``<reduction>_<quantity>`` (a single
  name or weighted sum), the pair of ``pair_*`` terms, the soft-max
  temperature, and the trade-off weights μ (on Ξ) and ρ (on Σk);
* :class:`DesignConstraints` — link-weight and gain bounds (or a fixed gain),
  per-vehicle and total gain budgets, Ξ ≤ Ξ_max, a link budget, the stability
  margin, and the parametrisation (free link weights or one common gain);
* :class:`DesignOptions` — the solver's options (tolerance, iteration limit,
  starts, seed, kernel method, Hessian model, ...).

Each is a frozen dataclass registered as a pytree whose fields are static
(hashable: they select the compiled solver); validation runs when an object
is built, with the field name in the message.  The ``design`` section of a
config file is generated from these three definitions
(:mod:`riskdesign.app.config`), so a config accepts exactly what
:func:`riskdesign.optimize` accepts.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping

import numpy as np

from .._validation import check_integer, param, pytree_dataclass, validate_fields
from ..errors import InvalidArgumentError, InvalidTypeError

__all__ = ["Objective", "DesignConstraints", "DesignOptions", "OBJECTIVES", "REDUCTIONS", "QUANTITIES",
           "as_objective"]

REDUCTIONS = ("max", "mean", "softmax", "pair")
QUANTITIES = ("sigma", "collision", "detachment", "rate", "avar", "evar")
OBJECTIVES = tuple(f"{r}_{q}" for r in REDUCTIONS for q in QUANTITIES)


def _normalise_terms(terms) -> tuple:
    """``"max_sigma"`` or ``{"max_collision": 1, "mean_sigma": 0.1}`` → ``(("max_collision", 1.0), ...)``."""
    if isinstance(terms, str):
        terms = {terms: 1.0}
    elif isinstance(terms, tuple) and all(isinstance(t, tuple) and len(t) == 2 for t in terms):
        terms = dict(terms)
    if not isinstance(terms, Mapping) or not terms:
        raise InvalidTypeError(f"objective: expected a name or a non-empty mapping name -> weight, got {terms!r}")
    out = []
    for name, weight in terms.items():
        if name not in OBJECTIVES:
            raise InvalidArgumentError(f"objective: expected one of {list(OBJECTIVES)}, got {name!r}")
        if isinstance(weight, bool) or not isinstance(weight, (int, float, np.number)) or \
                not (math.isfinite(float(weight)) and float(weight) > 0):
            raise InvalidArgumentError(f"objective[{name!r}]: expected a weight > 0, got {weight!r}")
        out.append((name, float(weight)))
    return tuple(out)


@pytree_dataclass
@dataclasses.dataclass(frozen=True)
class Objective:
    r"""What :func:`riskdesign.optimize` minimises.

    Parameters
    ----------
    terms : str or mapping
        ``"<reduction>_<quantity>"`` with reduction ∈ {``max``, ``mean``,
        ``softmax``, ``pair``} and quantity ∈ {``sigma``, ``collision``,
        ``detachment`` (value-at-risk, Theorem 3), ``rate`` (the natural log of
        events per hour by Rice's formula: collision down-crossings plus
        detachment up-crossings of the specified events), ``avar``, ``evar``
        (AVaR/EVaR of the collision gap shortfall at the collision ε, in metres)}
        (:data:`OBJECTIVES`), or a mapping name → weight (weighted sum).
        ``max_*`` terms are solved in epigraph form (:math:`\min t` s.t. every
        pair's term ≤ t), exactly.
    pair : (int, int), optional
        Successive vehicles ``(i, i+1)``, 1-based, for ``pair_*`` terms.
    temperature : float
        Soft-max temperature T > 0 (``softmax_*`` is the power mean of order 1/T).
    mu : float
        Weight μ ≥ 0 of the total effective resistance Ξ (the risk–connectivity trade-off).
    rho : float
        Weight ρ ≥ 0 of the communication cost :math:`\sum_{i<j} k_{ij}`.

    Examples
    --------
    >>> import riskdesign as rd
    >>> rd.Objective("max_collision").terms
    (('max_collision', 1.0),)
    >>> rd.Objective({"max_sigma": 1, "mean_sigma": 0.1}, mu=1e-3).mu
    0.001
    >>> rd.Objective("pair_sigma")
    Traceback (most recent call last):
    ...
    riskdesign.errors.InvalidArgumentError: pair: expected vehicles (i, i+1) for a pair_* objective, got None
    """

    terms: Any = param("max_sigma", kind="objective", static=True,
                       doc="objective name (<reduction>_<quantity>) or a mapping name -> weight")
    pair: Any = param(None, kind="pair", static=True, nullable=True,
                      doc="successive vehicles [i, i+1] (1-based) for pair_* objectives")
    temperature: float = param(0.05, low=0.0, low_open=True, static=True,
                               doc="soft-max temperature T: softmax_* is the power mean of order 1/T")
    mu: float = param(0.0, low=0.0, static=True, doc="weight mu >= 0 of the effective resistance Xi")
    rho: float = param(0.0, low=0.0, static=True, doc="weight rho >= 0 of the communication cost sum k_ij")

    def __post_init__(self):
        object.__setattr__(self, "terms", _normalise_terms(self.terms))
        object.__setattr__(self, "pair", self._pair(self.pair))
        for name in ("temperature", "mu", "rho"):
            object.__setattr__(self, name, type(self).__dataclass_fields__[name].metadata["param"].check(
                getattr(self, name), name))

    def _pair(self, pair):
        if pair is None:
            if self.needs("pair"):
                raise InvalidArgumentError("pair: expected vehicles (i, i+1) for a pair_* objective, got None")
            return None
        try:
            i, j = (check_integer(v, "pair") for v in pair)
        except TypeError as exc:
            raise InvalidTypeError(f"pair: expected two vehicle numbers (i, i+1), got {pair!r}") from exc
        if abs(i - j) != 1 or min(i, j) < 1:
            raise InvalidArgumentError(f"pair: expected successive vehicles (i, i+1), got {tuple(pair)!r}")
        return (min(i, j), max(i, j))

    def needs(self, part: str) -> bool:
        """Whether a term uses ``part``: a reduction (``"max"``, ``"pair"``, ...) or a quantity."""
        return any(part in name.split("_") for name, _ in self.terms)

    @property
    def quantities(self) -> tuple:
        """The quantities used by the terms, e.g. ``("sigma", "collision")``."""
        return tuple(sorted({name.split("_", 1)[1] for name, _ in self.terms}))


def as_objective(objective) -> Objective:
    """An :class:`Objective` from an Objective, a name or a mapping name -> weight."""
    return objective if isinstance(objective, Objective) else Objective(objective)


@pytree_dataclass
@dataclasses.dataclass(frozen=True)
class DesignConstraints:
    r"""Constraints of the design problem (all optional but the stability margin).

    Parameters
    ----------
    k_min, k_max : float
        Bounds :math:`k_{min} \le k_{ij} \le k_{max}` of every allowed link's
        weight (default 0 and ∞).  Links outside ``allowed`` stay exactly 0.
    beta_min, beta_max : float, optional
        Bounds of β (default (0, ∞)).
    fix_beta : bool
        Keep β equal to ``beta0`` (optimise the links only).
    parametrization : {"edges", "scale"}
        ``"edges"``: one free weight per allowed link; ``"scale"``: one
        common gain r with :math:`W = rW_0` (the start's pattern; Example 1).
    vehicle_budget : float or array (n,), optional
        Per-vehicle gain budget :math:`\sum_j k_{ij} \le K_i` (the sum of the
        weights vehicle i applies).
    total_budget : float, optional
        Total budget :math:`\sum_{i<j} k_{ij} \le K`.
    xi_max : float, optional
        Connectivity requirement :math:`\Xi \le \Xi_{max}` (``eq: graphr``), a
        hard constraint.
    max_links : int, optional
        Link budget: at most this many links carry weight (reweighted ℓ1,
        then a polish on the chosen support; the gap to the relaxation with
        every allowed link is reported).
    m_min : float
        Stability margin: every mode keeps :math:`\max\_stable\_s_1(\beta\tau) -
        \lambda_j\tau \ge m_{min}` (at the largest delay of an interval).

    Examples
    --------
    >>> import riskdesign as rd
    >>> rd.DesignConstraints(k_max=5.0, fix_beta=True).k_max
    5.0
    >>> rd.DesignConstraints(m_min=0.0)
    Traceback (most recent call last):
    ...
    riskdesign.errors.InvalidArgumentError: m_min: expected a value > 0, got 0.0
    """

    k_min: float = param(0.0, low=0.0, static=True, doc="lower bound of every allowed link weight")
    k_max: float = param(math.inf, low=0.0, low_open=True, allow_inf=True, static=True,
                         doc="upper bound of every link weight (inf: none)")
    beta_min: float | None = param(None, low=0.0, low_open=True, nullable=True, static=True,
                                   doc="lower bound of beta (null: none)")
    beta_max: float | None = param(None, low=0.0, low_open=True, allow_inf=True, nullable=True, static=True,
                                   doc="upper bound of beta (null: none)")
    fix_beta: bool = param(False, kind="bool", static=True, doc="keep beta = beta0 (design the links only)")
    parametrization: str = param("edges", kind="choice", choices=("edges", "scale"), static=True,
                                 doc="edges: a weight per allowed link; scale: one common gain W = r W0")
    vehicle_budget: Any = param(None, low=0.0, low_open=True, vector=True, nullable=True, static=True,
                                doc="per-vehicle budget sum_j k_ij <= K_i (a number or n numbers)")
    total_budget: float | None = param(None, low=0.0, low_open=True, nullable=True, static=True,
                                       doc="total budget sum_{i<j} k_ij <= K")
    xi_max: float | None = param(None, low=0.0, low_open=True, nullable=True, static=True,
                                 doc="hard connectivity constraint Xi <= xi_max")
    max_links: int | None = param(None, kind="int", low=1, nullable=True, static=True,
                                  doc="at most this many links carry weight (link budget)")
    m_min: float = param(1e-3, low=0.0, low_open=True, static=True,
                         doc="stability margin of every mode (in units of lambda tau)")

    def __post_init__(self):
        validate_fields(self)
        if isinstance(self.vehicle_budget, np.ndarray):
            object.__setattr__(self, "vehicle_budget", tuple(float(v) for v in self.vehicle_budget))
        if self.k_min >= self.k_max:
            raise InvalidArgumentError(f"k_min: expected a value < k_max = {self.k_max!r}, got {self.k_min!r}")
        if self.beta_min is not None and self.beta_max is not None and self.beta_min >= self.beta_max:
            raise InvalidArgumentError(
                f"beta_min: expected a value < beta_max = {self.beta_max!r}, got {self.beta_min!r}")


@pytree_dataclass
@dataclasses.dataclass(frozen=True)
class DesignOptions:
    r"""Options of the design solver.

    Parameters
    ----------
    tol : float
        Tolerance of the scaled KKT residual (first-order optimality,
        feasibility, complementarity and duality gap); ``converged`` means the
        residual is below it.
    max_iter : int
        Interior-point iterations per start.
    n_starts : int
        Starts: the given design, then (if ``uniform_guard``) the best
        uniform-gain design, then seeded random designs.
    seed : int
        Seed of the random starts (recorded in the result).
    method : {"lyapunov", "quadrature", "rational"}
        Method for f (:func:`riskdesign.f`).
    hessian : {"auto", "exact", "dense", "lbfgs"}
        Hessian of the Lagrangian: exact (second-order Daleckii–Krein, cost
        :math:`O(n(mn^2 + m^2n))` per iteration for m links), dense BFGS,
        limited-memory BFGS, or ``auto``: exact where one Hessian costs at
        most ~1e11 flops, else dense BFGS up to ``dense_limit`` variables, else L-BFGS.
    memory : int
        Pairs kept by limited-memory BFGS.
    dense_limit : int
        Largest number of variables for the dense BFGS model under ``auto``.
    tau_grid : int
        Points of the grid on which a delay interval's design is certified
        (stability and worst case at every τ).
    uniform_guard : bool
        Compare with the best uniform-gain design on the same links and never
        return a worse design (a warning says so if the solver's is worse).
    reweight_iters : int
        Rounds of ℓ1 reweighting for ``max_links``.
    progress : bool
        Show a progress bar over the starts (stderr, tqdm) when there are two or more and stderr is a terminal.

    Examples
    --------
    >>> import riskdesign as rd
    >>> rd.DesignOptions(tol=1e-10, n_starts=3).n_starts
    3
    """

    tol: float = param(1e-8, low=0.0, low_open=True, static=True, doc="tolerance of the scaled KKT residual")
    max_iter: int = param(500, kind="int", low=1, static=True, doc="interior-point iterations per start")
    n_starts: int = param(1, kind="int", low=1, static=True, doc="number of starts (given, uniform, random)")
    seed: int = param(0, kind="int", low=0, static=True, doc="seed of the random starts")
    method: str = param("lyapunov", kind="choice", choices=("lyapunov", "quadrature", "rational"), static=True,
                        doc="method for f")
    hessian: str = param("auto", kind="choice", choices=("auto", "exact", "dense", "lbfgs"), static=True,
                         doc="Hessian of the Lagrangian: exact, dense BFGS, limited-memory BFGS, or auto")
    memory: int = param(30, kind="int", low=2, static=True, doc="pairs kept by limited-memory BFGS")
    dense_limit: int = param(1500, kind="int", low=1, static=True,
                             doc="largest number of variables for dense BFGS under hessian: auto")
    tau_grid: int = param(65, kind="int", low=3, static=True,
                          doc="grid points certifying a delay interval's design")
    uniform_guard: bool = param(True, kind="bool", static=True,
                                doc="never return a design worse than the best uniform-gain design")
    reweight_iters: int = param(8, kind="int", low=1, static=True, doc="l1 reweighting rounds for max_links")
    progress: bool = param(True, kind="bool", static=True, doc="progress bar over the starts (n_starts >= 2)")

    def __post_init__(self):
        validate_fields(self)
