r"""Designs with a link budget: at most ``max_links`` links carry weight.

Choosing the support is combinatorial; the standard convex surrogate is the
weighted ℓ1 norm with iterative reweighting (Candès, Wakin & Boyd, *J.
Fourier Anal. Appl.* 14, 2008): minimise the objective plus
:math:`\rho\sum_e w_e k_e` with :math:`w_e = 1/(k_e + \epsilon)` from the
previous solution, raising ρ until at most ``max_links`` links are
significant.  A support is the ``max_links`` strongest links together with
a maximum-weight spanning tree (so the graph stays connected, Assumption 1),
and each candidate support is **polished**: re-optimised on it without the
ℓ1 term; the best polished design is returned.  The candidates
(:func:`candidate_supports`) are the supports of the reweighted design, of
the relaxed design, and the same two with the links between neighbours in
the platoon (i, i+1) taken first — the ℓ1 support alone can be far from the
best: on n = 10 with range 2 and 9 links it chose a tree with max σ 1.138
where the path (allowed, 9 links) reaches 0.370.  All candidates have
exactly ``max_links`` links, so the polish's compiled solver is shared.  The
result reports the objective of the relaxation with every allowed link (a
lower bound for any support) and the relative gap to it.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from ..errors import InvalidArgumentError

__all__ = ["link_budget_design", "support_of", "candidate_supports"]

_EPS = 1e-3       # reweighting offset, relative to the mean weight
_SIGNIFICANT = 1e-3  # a link counts when its weight exceeds this fraction of the largest


def support_of(w: np.ndarray, mask: np.ndarray, max_links: int) -> np.ndarray:
    """The ``max_links`` strongest allowed links plus a maximum spanning tree (a connected support)."""
    import networkx as nx

    tree = nx.maximum_spanning_tree(nx.from_numpy_array(np.where(mask, w + 1e-300 * mask, 0.0)))
    keep = np.zeros_like(mask)
    for i, j in tree.edges():
        keep[i, j] = keep[j, i] = True
    rows, cols = np.nonzero(np.triu(mask & ~keep, 1))
    budget = max_links - int(np.triu(keep, 1).sum())
    if budget > 0 and rows.size:
        order = np.argsort(-w[rows, cols])[:budget]
        keep[rows[order], cols[order]] = keep[cols[order], rows[order]] = True
    return keep


def candidate_supports(designs, mask: np.ndarray, max_links: int) -> list:
    """Distinct supports of :func:`support_of` for each design, plain and with neighbour links (i, i+1) first.

    The gap between neighbours i and i+1 is what σ_i measures, and on a tree
    it grows with the length of the tree path between them: links between
    neighbours are the natural backbone of a sparse platoon.
    """
    n = mask.shape[0]
    neighbours = np.abs(np.subtract.outer(np.arange(n), np.arange(n))) == 1
    out = []
    for w in designs:
        for first in (False, True):
            # neighbour links above every other weight: they enter the tree and the ranking first
            ranked = np.where(neighbours & mask, w + 2.0 * float(np.max(w)) + 1.0, w) if first else w
            keep = support_of(ranked, mask, max_links)
            if not any(np.array_equal(keep, k) for k in out):
                out.append(keep)
    return out


class _Candidate(NamedTuple):
    """A polished support: its objective, support, problem, solve and uniform guard."""

    value: float
    keep: np.ndarray
    problem: object
    run: object
    uniform: object


#: single-link swaps tried by the local search (the weakest links of the best support against the strongest
#: absent links of the relaxed design) and the largest number of polishes it may spend
_SWAP_WIDTH, _SWAP_BUDGET = 3, 12


def _swap_search(best: _Candidate, tried: list, mask: np.ndarray, relaxed_w: np.ndarray, polished) -> list:
    """Local search: swap one weak link of the best support for one strong absent link while that helps.

    Each swap keeps the number of links (the compiled polish is reused) and
    the connectivity; first improvement is taken; at most ``_SWAP_BUDGET``
    polishes.
    """
    import networkx as nx

    seen = [c.keep for c in tried]
    out = []
    improved = True
    while improved and len(out) < _SWAP_BUDGET:
        improved = False
        w = best.run.w
        inside = np.argwhere(np.triu(best.keep, 1))
        outside = np.argwhere(np.triu(mask & ~best.keep, 1))
        weak = inside[np.argsort(w[inside[:, 0], inside[:, 1]])[:_SWAP_WIDTH]]
        strong = outside[np.argsort(-relaxed_w[outside[:, 0], outside[:, 1]])[:_SWAP_WIDTH]]
        for (i, j), (k, m) in ((a, b) for a in weak for b in strong):
            keep = best.keep.copy()
            keep[i, j] = keep[j, i] = False
            keep[k, m] = keep[m, k] = True
            if any(np.array_equal(keep, s) for s in seen) or not nx.is_connected(nx.from_numpy_array(keep * 1.0)):
                continue
            seen.append(keep)
            start = np.where(keep, np.maximum(w, relaxed_w), 0.0)
            start[k, m] = start[m, k] = max(w[i, j], relaxed_w[k, m])
            candidate = polished(keep, start)
            out.append(candidate)
            if candidate.value < best.value * (1 - 1e-9):
                best, improved = candidate, True
                break
            if len(out) >= _SWAP_BUDGET:
                break
    return out


def link_budget_design(prob, w0, start_time, finish, best_run):
    """Reweighted ℓ1, support selection and polish (see the module notes); returns a DesignResult."""
    n = prob.n
    max_links = prob.constraints.max_links
    if max_links < n - 1:
        raise InvalidArgumentError(
            f"max_links: expected at least n - 1 = {n - 1} (a connected graph on {n} vehicles needs n - 1 links), "
            f"got {max_links}")
    (relaxed, label), runs, uniform = best_run(prob, w0)
    relaxed_value = relaxed.value
    w = relaxed.w
    rho = 1e-3 * abs(relaxed_value) / max(float(np.sum(np.triu(w, 1))), 1e-300)
    sub = prob
    for _ in range(prob.options.reweight_iters):
        k = w[prob.rows, prob.cols]
        count = int(np.sum(k > _SIGNIFICANT * k.max()))
        if count <= max_links:
            break
        weights = 1.0 / (k + _EPS * k.mean())
        weights = weights / weights.mean()
        sub = dataclasses.replace(prob, rho_links=rho * weights,
                                  options=dataclasses.replace(prob.options, uniform_guard=False, n_starts=1))
        (run, _), _, _ = best_run(sub, w)
        w = run.w
        rho *= 2.0
    def polished(keep, start):
        rows, cols = np.nonzero(np.triu(keep, 1))
        sub = dataclasses.replace(prob, mask=keep, rows=rows, cols=cols, rho_links=None,
                                  options=dataclasses.replace(prob.options, n_starts=1))
        (run, _), _, guard = best_run(sub, np.where(keep, start, 0.0))
        return _Candidate(run.value, keep, sub, run, guard)

    start = np.maximum(w, relaxed.w)   # every candidate link gets a positive start weight
    tried = [polished(keep, start) for keep in candidate_supports([w, relaxed.w], prob.mask, max_links)]
    best = min(tried, key=lambda c: c.value)
    tried += _swap_search(best, tried, prob.mask, relaxed.w, polished)
    best = min(tried, key=lambda c: c.value)
    polish, final, polish_uniform = best.problem, best.run, best.uniform
    runs = runs + [c.run for c in tried]
    gap = final.value / relaxed_value - 1.0 if relaxed_value else None
    result = finish(polish, (final, "given"), runs, polish_uniform, start_time,
                    relaxed=(relaxed_value, gap))
    return result
