r"""Feasibility in the stability region S: allowed links, restoration of a start, margins, starts.

Stability of a mode with eigenvalue λ, gain β and delay τ is membership of
:math:`(\lambda\tau, \beta\tau)` in S (Theorem 1).  Two facts used here and
in :func:`riskdesign.optimize`:

* **Scaling.**  Multiplying all weights by s multiplies every λ_j by s.  For
  βτ < 1 the largest stable :math:`s_1` is positive, so a small enough s puts
  every mode inside S with any margin below ``max_stable_s1(βτ)``;
  connectivity keeps λ_2 > 0.
* **Delay intervals.**  The curved boundary of S is the graph of a strictly
  decreasing function (:func:`riskdesign.max_stable_s2`), and for fixed
  (λ, β) the point :math:`(\lambda\tau, \beta\tau)` moves along a ray from
  the origin as τ grows, on which :math:`\beta\tau` increases while
  ``max_stable_s2(λτ)`` decreases: the ray crosses the boundary exactly once.
  So a mode stable at τ_max is stable for every τ in (0, τ_max], and the
  margin at τ_max certifies the whole interval.  (The mode variance also
  increases along the ray — checked numerically over S, see ``docs/design.md``
  and ``tests/test_design.py`` — so every σ_i, and every objective, is worst at τ_max.)
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InvalidArgumentError, InvalidGraphError, InvalidTypeError, UnstableError
from ..kernel.stability import max_stable_s1
from ..model.graph import unchecked_laplacian

__all__ = ["allowed_mask", "is_connected", "exact_margin", "restore_into_s", "random_start"]


def allowed_mask(allowed, n: int) -> np.ndarray:
    """Boolean (n, n) mask of the links that may carry weight (default: all pairs).

    ``allowed`` is None, a symmetric boolean (or 0/1) array, or a networkx
    graph on the n vehicles (vehicle order as in :func:`riskdesign.as_weights`).
    """
    if allowed is None:
        mask = ~np.eye(n, dtype=bool)
    elif hasattr(allowed, "nodes") and hasattr(allowed, "edges"):
        from ..model.graph import as_weights

        if allowed.number_of_nodes() != n:
            raise InvalidGraphError(f"allowed: expected a graph on the {n} vehicles, got {allowed.number_of_nodes()} nodes")
        unit = allowed.copy()
        for _, _, data in unit.edges(data=True):
            data["weight"] = 1.0
        if unit.number_of_edges() == 0 or not _connected_graph(unit):
            raise InvalidGraphError("allowed: expected a connected set of allowed links, got a disconnected one")
        mask = np.asarray(as_weights(unit)) > 0
    else:
        mask = np.asarray(allowed)
        if mask.dtype != bool:
            if not np.issubdtype(mask.dtype, np.number) or not np.all(np.isin(mask, (0, 1))):
                raise InvalidTypeError(f"allowed: expected a boolean mask or a networkx graph, got dtype {mask.dtype}")
            mask = mask.astype(bool)
        if mask.shape != (n, n):
            raise InvalidGraphError(f"allowed: expected shape {(n, n)}, got {mask.shape}")
        if not np.array_equal(mask, mask.T):
            raise InvalidGraphError("allowed: expected a symmetric mask, got an asymmetric one")
    mask = mask & ~np.eye(n, dtype=bool)
    if not is_connected(mask.astype(np.float64)):
        raise InvalidGraphError("allowed: expected a connected set of allowed links, got a disconnected one")
    return mask


def _connected_graph(graph) -> bool:
    import networkx as nx

    return nx.is_connected(graph)


def is_connected(w: np.ndarray) -> bool:
    """λ_2 > 0 (relative to λ_max) for the weights ``w``."""
    lam = np.linalg.eigvalsh(unchecked_laplacian(np.asarray(w, dtype=np.float64)))
    return bool(lam[1] > 1e-10 * max(lam[-1], 1e-300))


def exact_margin(w: np.ndarray, beta: float, tau: float) -> float:
    """Smallest stability margin ``max_stable_s1(βτ) − λ_j τ`` over the modes (``inf`` at τ = 0)."""
    if tau == 0.0:
        return float("inf")
    lam_max = float(np.linalg.eigvalsh(unchecked_laplacian(np.asarray(w, dtype=np.float64)))[-1])
    return float(max_stable_s1(beta * tau)) - lam_max * tau


def restore_into_s(w, beta: float, tau: float, m_min: float, *, free_beta: bool, beta_max: float):
    r"""Scale a start into S with margin ≥ 2·m_min for every mode; returns (w, beta, restored).

    With β free and :math:`\max\_stable\_s_1(\beta\tau) \le 4 m_{min}`, β is
    first reset to :math:`\min(s/\tau, \beta_{max})` with s = 0.5, or the
    lower βτ that leaves room for the margin (``_room_for``) where m_min > 0.27.

    Raises
    ------
    UnstableError
        With β fixed and :math:`\max\_stable\_s_1(\beta\tau) \le 4 m_{min}`.
    InvalidArgumentError
        If :math:`m_{min} \ge \pi/4` (τ > 0).
    """
    restored = False
    if tau == 0.0:
        return w, beta, restored
    if not m_min < math.pi / 4:
        raise InvalidArgumentError(f"constraints.m_min: expected a value < pi/4 = {math.pi / 4:.6g} (a start is "
                                   "scaled to the margin 2*m_min, and no design has a margin of pi/2 or more), "
                                   f"got {m_min!r}")
    bound = float(max_stable_s1(beta * tau))
    if bound <= 4 * m_min:
        if not free_beta:
            raise UnstableError(
                f"beta0: expected beta0*tau < 1 with max_stable_s1(beta0*tau) > 4*m_min so that the start can be "
                f"restored into S by scaling the weights, got beta0*tau = {beta * tau:.6g}; "
                "set constraints=DesignConstraints(fix_beta=False) or a smaller beta0")
        beta, restored = min(_room_for(m_min) / tau, beta_max), True
        bound = float(max_stable_s1(beta * tau))
    lam_max = float(np.linalg.eigvalsh(unchecked_laplacian(w))[-1])
    target = bound - max(2 * m_min, 0.1 * bound)
    if lam_max * tau > bound - 2 * m_min:
        w, restored = w * (target / (lam_max * tau)), True
    return w, beta, restored


def _room_for(m_min: float) -> float:
    """βτ of a start reset for the margin m_min: 0.5, or lower where max_stable_s1(0.5) <= 4 m_min.

    max_stable_s1 falls from π/2 (βτ → 0) to 0 (βτ = 1), so the stable range
    needs a lower βτ for a larger margin: the one with max_stable_s1 = 4 m_min
    (or halfway between 2 m_min and π/2 where 4 m_min is out of reach), by
    bisection.  Until 2026-12-24 the reset was always βτ = 0.5, which with
    m_min > 0.27 *raised* βτ from a stable β0 into a range where no weights
    were stable (m_min = 0.55 ended in NumPy's ``LinAlgError``).
    """
    if float(max_stable_s1(0.5)) > 4 * m_min:
        return 0.5
    need = 4 * m_min if 4 * m_min < 0.95 * math.pi / 2 else 0.5 * (math.pi / 2 + 2 * m_min)
    lo, hi = 0.0, 0.5   # max_stable_s1(lo) = π/2 > need >= max_stable_s1(hi)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if float(max_stable_s1(mid)) > need else (lo, mid)
    return lo


def random_start(mask: np.ndarray, mean: float, rng: np.random.Generator) -> np.ndarray:
    """Uniform random weights in [0.1, 1.9]·mean on the allowed links."""
    rows, cols = np.nonzero(np.triu(mask, 1))
    w = np.zeros(mask.shape)
    w[rows, cols] = mean * rng.uniform(0.1, 1.9, rows.size)
    return w + w.T
