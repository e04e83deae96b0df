r"""The outcome of a design, and its JSON / GraphML input and output.

:class:`DesignResult` is what :func:`riskdesign.optimize` returns and what
:func:`riskdesign.frontier` stores per point.  It holds the design (weights
and β), its true σ and risks (evaluated by :func:`riskdesign.sigma`, not by
the solver), the optimality evidence (KKT residual, iterations, stop reason),
the guards (best uniform-gain design, delay-interval certificate, link-budget
relaxation) and the typed settings that produced it.  ``save``/``load``
round-trip all of it, the settings as the typed objects themselves.
"""

from __future__ import annotations

import dataclasses
import io
import json
from typing import Any

import numpy as np

from .._io import atomic_write_text, from_jsonable, to_jsonable
from ..errors import InvalidArgumentError
from ..model.parameters import Platoon
from ..risk.specs import Collision, Detachment
from .problem import DesignConstraints, DesignOptions, Objective

__all__ = ["DesignResult", "settings_to_dict", "settings_from_dict"]

#: the typed settings a result records, by key
_SETTING_TYPES = {"platoon": Platoon, "objective": Objective, "constraints": DesignConstraints,
                  "options": DesignOptions, "collision": Collision, "detachment": Detachment}

_ARRAYS = ("weights", "sigma", "collision_risk", "detachment_risk", "history", "start_objectives",
           "multipliers", "worst_sigma")
_FLOATS = ("beta", "xi", "min_margin", "objective", "kkt_residual", "wall_time", "uniform_objective",
           "worst_objective", "tau_worst", "relaxed_objective", "link_gap")


def _typed_to_dict(obj) -> dict:
    out = {}
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        out[f.name] = [list(t) for t in value] if f.name == "terms" else value
    return out


def _typed_from_dict(cls, data: dict):
    data = dict(data)
    if cls is Objective:
        data["terms"] = {name: weight for name, weight in data["terms"]}
    for key, value in data.items():
        if isinstance(value, list) and key in ("tau", "pair", "vehicle_budget"):
            data[key] = tuple(from_jsonable(value))
        else:
            data[key] = from_jsonable(value)
    return cls(**data)


def settings_to_dict(settings: dict) -> dict:
    """Typed settings (Platoon, Objective, ...) as JSON-ready dicts; other entries unchanged."""
    return {k: (_typed_to_dict(v) if k in _SETTING_TYPES and v is not None else v) for k, v in settings.items()}


def settings_from_dict(data: dict) -> dict:
    """Inverse of :func:`settings_to_dict`: rebuild the typed objects."""
    return {k: (_typed_from_dict(_SETTING_TYPES[k], v) if k in _SETTING_TYPES and v is not None else v)
            for k, v in data.items()}


@dataclasses.dataclass(frozen=True, eq=False)
class DesignResult:
    r"""A designed platoon and the evidence behind it (arrays are NumPy float64).

    Attributes
    ----------
    weights : ndarray (n, n)
        Designed symmetric link weights (0 off the allowed links).
    beta : float
        Designed (or fixed) gain.
    sigma : ndarray (n-1,)
        Gap standard deviations σ_i (Theorem 2) at the (largest) delay.
    collision_risk, detachment_risk : ndarray (n-1,) or None
        True value-at-risk per pair (None without the specification).
    xi : float
        Total effective resistance Ξ (``eq: graphr``).
    min_margin : float
        Smallest exact stability margin over the modes at the largest delay (``inf`` at τ = 0).
    objective : float
        The objective at the design (``max_*`` terms as plain maxima, plus μΞ + ρΣk).
    kkt_residual : float
        Scaled first-order optimality residual (stationarity, feasibility,
        complementarity, duality gap) of the solver at the design.
    converged : bool
        ``kkt_residual <= options.tol``.
    stop_reason : str
        ``"converged"``, ``"max_iter"``, ``"line_search"``, ``"stalled"`` (25
        accepted steps shorter than 1e-5 without reducing the KKT residual),
        ``"non_finite"``, ``"infeasible_start"``, or ``"uniform"`` (the best
        uniform-gain design was better).  An unconverged solve's final point
        is certified (its KKT residual with least-squares multipliers): if that
        is below ``options.tol`` the design is ``"converged"``.
    n_iter, n_evaluations : int
        Interior-point iterations and trial evaluations of the returned design's solve.
    wall_time : float
        Seconds, including compilation.
    seed, n_starts : int
    start : str
        Which start produced the design: ``"given"``, ``"uniform"`` or ``"random <i>"``.
    start_objectives : ndarray (n_starts,)
        Objective reached from each start.
    uniform_objective : float or None
        Objective of the best uniform-gain design on the allowed links (the
        guard); None with ``uniform_guard=False`` or where no uniform design
        meets the constraints.
    multipliers : ndarray or None
        Multipliers of the epigraph rows (pair i is active where it is > 0).
    history : ndarray (iterations + 1, 4)
        Per accepted step: scaled objective, KKT residual, barrier μ, step length.
    worst_objective, tau_worst : float or None
        Delay interval only: the worst objective over the certification grid and where.
    worst_sigma : ndarray or None
        σ at ``tau_worst``.
    relaxed_objective, link_gap : float or None
        Link budget only: the objective with every allowed link, and the
        relative gap of the returned design to it.
    n_edges, n_allowed : int
        Links with weight > 0, allowed links.
    settings : dict
        The typed inputs (``platoon``, ``objective``, ``constraints``,
        ``options``, ``collision``, ``detachment``) and ``beta0``, ``allowed_edges``.
    """

    weights: np.ndarray
    beta: float
    sigma: np.ndarray
    collision_risk: np.ndarray | None
    detachment_risk: np.ndarray | None
    xi: float
    min_margin: float
    objective: float
    kkt_residual: float
    converged: bool
    stop_reason: str
    n_iter: int
    n_evaluations: int
    wall_time: float
    seed: int
    n_starts: int
    start: str
    start_objectives: np.ndarray
    uniform_objective: float | None
    multipliers: np.ndarray | None
    history: np.ndarray
    worst_objective: float | None
    tau_worst: float | None
    worst_sigma: np.ndarray | None
    relaxed_objective: float | None
    link_gap: float | None
    n_edges: int
    n_allowed: int
    settings: dict = dataclasses.field(default_factory=dict)

    # ------------------------------------------------------------------ views
    @property
    def sparsity(self) -> float:
        """Fraction of the allowed links that carry weight."""
        return self.n_edges / self.n_allowed

    @property
    def platoon(self) -> Platoon:
        """The :class:`~riskdesign.Platoon` the design was made for."""
        return self.settings["platoon"]

    def to_networkx(self):
        """Weighted ``networkx.Graph`` (nodes 1..n in vehicle order, graph attributes beta, xi)."""
        import networkx as nx

        graph = nx.Graph(beta=self.beta, xi=self.xi)
        n = self.weights.shape[0]
        graph.add_nodes_from((i + 1, {"vehicle": i + 1}) for i in range(n))
        rows, cols = np.nonzero(np.triu(self.weights, 1))
        graph.add_weighted_edges_from((int(i) + 1, int(j) + 1, float(self.weights[i, j])) for i, j in zip(rows, cols))
        return graph

    # -------------------------------------------------------------------- I/O
    def to_dict(self) -> dict:
        """JSON-ready dict (``inf`` as ``"inf"``; typed settings as dicts)."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out["settings"] = settings_to_dict(self.settings)
        out["sparsity"] = self.sparsity
        return to_jsonable(out)

    @classmethod
    def from_dict(cls, data: dict) -> "DesignResult":
        """Inverse of :meth:`to_dict` (the settings come back as typed objects)."""
        data = dict(data)
        data.pop("sparsity", None)
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise InvalidArgumentError(f"data: expected the fields of a DesignResult, got unknown {unknown}")
        for name in _ARRAYS:
            if data.get(name) is not None:
                data[name] = np.asarray(from_jsonable(data[name]), dtype=np.float64)
        for name in _FLOATS:
            if data.get(name) is not None:
                data[name] = float(from_jsonable(data[name]))
        data["settings"] = settings_from_dict(data.get("settings", {}))
        return cls(**data)

    def save(self, path) -> None:
        """Write the result as JSON (atomic)."""
        atomic_write_text(path, json.dumps(self.to_dict(), indent=1))

    @classmethod
    def load(cls, path) -> "DesignResult":
        """Read a result written by :meth:`save`."""
        with open(path, encoding="utf-8") as fh:
            return cls.from_dict(json.load(fh))

    def write_graphml(self, path) -> None:
        """Write the designed graph as GraphML (nodes carry their vehicle number; edge attribute ``weight``)."""
        import networkx as nx

        buffer = io.BytesIO()
        nx.write_graphml(self.to_networkx(), buffer)
        atomic_write_text(path, buffer.getvalue().decode())

    def summary(self) -> dict[str, Any]:
        """The key numbers as plain Python values (for reports and the CLI)."""
        out = {"max_sigma": float(np.max(self.sigma)), "beta": self.beta, "xi": self.xi,
               "min_margin": self.min_margin, "objective": self.objective, "kkt_residual": self.kkt_residual,
               "converged": self.converged, "stop_reason": self.stop_reason, "n_iter": self.n_iter,
               "start": self.start, "uniform_objective": self.uniform_objective, "n_edges": self.n_edges,
               "wall_time_s": round(self.wall_time, 3), "seed": self.seed}
        for name in ("collision_risk", "detachment_risk"):
            value = getattr(self, name)
            if value is not None:
                out[f"max_{name}"] = float(np.max(value))
        if self.worst_objective is not None:
            out.update(worst_objective=self.worst_objective, tau_worst=self.tau_worst)
        if self.link_gap is not None:
            out.update(relaxed_objective=self.relaxed_objective, link_gap=self.link_gap)
        return out
