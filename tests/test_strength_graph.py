"""Strength tests of riskdesign.model.graph (mutation testing, issue 16: tools/cosmic-ray/model_graph.toml).

Each test compares a value with an independent reference: closed-form Laplacian spectra
(path 2 - 2 cos(pi k/n), cycle 2 - 2 cos(2 pi k/n), complete graph {0, n k}), networkx's
Laplacian, central finite differences, and Assumption 1 written out by hand on small matrices
(which entry is the first violation, in 1-based numbering, which vehicles BFS from vehicle 1
cannot reach); none compares with riskdesign's own earlier output.
"""

from __future__ import annotations

import re

import jax
import jax.numpy as jnp
import networkx as nx
import numpy as np
import pytest

from riskdesign.errors import InvalidGraphError
from riskdesign.model.graph import as_weights, laplacian, unchecked_laplacian
from riskdesign.model import topologies


def _nx_laplacian(w):
    """networkx's Laplacian of the symmetric part of w (nodes 0..n-1 in order)."""
    sym = (np.asarray(w, float) + np.asarray(w, float).T) / 2
    np.fill_diagonal(sym, 0.0)
    return nx.laplacian_matrix(nx.from_numpy_array(sym), nodelist=range(len(sym)), weight="weight").toarray()


# ------------------------------------------------------------------------------------- Laplacian


@pytest.mark.parametrize("n", [2, 5, 9])
def test_graph_laplacian_spectra_closed_forms(n):
    """Eigenvalues: path 2 - 2cos(pi k/n), cycle 2 - 2cos(2 pi k/n), complete {0, n k (n-1 times)}."""
    k = 1.7
    path = np.asarray(laplacian(np.asarray(topologies.path(n, 1.0))))
    np.testing.assert_allclose(np.linalg.eigvalsh(path), np.sort(2 - 2 * np.cos(np.pi * np.arange(n) / n)),
                               atol=1e-13)
    complete = np.asarray(laplacian(np.asarray(topologies.complete(n, k))))
    np.testing.assert_allclose(np.linalg.eigvalsh(complete), [0.0] + [n * k] * (n - 1), atol=1e-12)
    if n >= 3:
        cycle = np.asarray(laplacian(nx.cycle_graph(n)))
        np.testing.assert_allclose(np.linalg.eigvalsh(cycle),
                                   np.sort(2 - 2 * np.cos(2 * np.pi * np.arange(n) / n)), atol=1e-13)


def test_graph_unchecked_laplacian_is_that_of_the_symmetric_part_numpy_in_numpy_out():
    """unchecked_laplacian of an asymmetric matrix with a diagonal = networkx's L of (W + W^T)/2 (diag ignored)."""
    rng = np.random.default_rng(16)
    w = rng.uniform(0.1, 3.0, (6, 6)) * (rng.random((6, 6)) < 0.7)
    np.fill_diagonal(w, rng.uniform(1.0, 2.0, 6))     # cancels: diag(W 1) - W on the diagonal
    ref = _nx_laplacian(w)
    out = unchecked_laplacian(w)
    assert type(out) is np.ndarray                         # NumPy in, NumPy out
    np.testing.assert_allclose(out, ref, rtol=1e-14, atol=1e-14)
    out_jax = unchecked_laplacian(jnp.asarray(w))
    assert isinstance(out_jax, jax.Array)
    np.testing.assert_allclose(np.asarray(out_jax), ref, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(np.asarray(jax.jit(unchecked_laplacian)(jnp.asarray(w))), ref, rtol=1e-14,
                               atol=1e-14)


def test_graph_unchecked_laplacian_gradient_matches_central_differences():
    """d/dW of sum(C * L(W)) for a random C: JAX vs central differences of the explicit formula (exact: L is linear)."""
    rng = np.random.default_rng(7)
    w, c = rng.uniform(0, 2, (4, 4)), rng.normal(size=(4, 4))

    def explicit(m):
        s = (m + m.T) / 2
        return float(np.sum(c * (np.diag(s.sum(1)) - s)))

    grad = np.asarray(jax.grad(lambda m: jnp.sum(jnp.asarray(c) * unchecked_laplacian(m)))(jnp.asarray(w)))
    h = 1e-3
    fd = np.zeros_like(w)
    for i in range(4):
        for j in range(4):
            e = np.zeros_like(w)
            e[i, j] = h
            fd[i, j] = (explicit(w + e) - explicit(w - e)) / (2 * h)
    np.testing.assert_allclose(grad, fd, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(grad, grad.T, rtol=0, atol=1e-15)   # symmetric gradient (the docstring's promise)


def test_graph_laplacian_of_networkx_weighted_graph():
    """laplacian(networkx graph) = nx.laplacian_matrix with non-uniform weights."""
    g = nx.gnp_random_graph(7, 0.7, seed=5)
    for u, v in g.edges:
        g[u][v]["weight"] = 0.3 + 0.7 * u + 0.1 * v * v
    assert nx.is_connected(g)
    ref = nx.laplacian_matrix(g, nodelist=range(7), weight="weight").toarray()
    np.testing.assert_allclose(np.asarray(laplacian(g)), ref, rtol=1e-14, atol=1e-14)


# ------------------------------------------------------------------------------ Assumption 1 checks


def _message(w):
    with pytest.raises(InvalidGraphError) as info:
        as_weights(np.asarray(w, float))
    return str(info.value)


def test_graph_first_bad_entry_is_the_first_in_row_major_order_1_based():
    """Which entry is named: the first violation in row-major order, 1-based (read off the matrices by hand)."""
    nan, inf = float("nan"), float("inf")
    assert _message([[0, 1, 0], [1, 0, nan], [0, inf, 0]]).endswith("w[2, 3] = nan")
    assert _message([[0, 1, -2], [1, 0, 1], [-2, 1, 0]]).endswith("w[1, 3] = -2.0")
    assert _message([[0, 1, 1], [1, 0, -3], [1, -5, 0]]).endswith("w[2, 3] = -3.0")
    assert _message([[0, 2, 3], [2, 0, 1], [3, 7, 0]]).endswith("w[2, 3] = 1.0 != w[3, 2] = 7.0")
    assert _message([[0, 2, 3], [4, 0, 1], [5, 6, 0]]).endswith("w[1, 2] = 2.0 != w[2, 1] = 4.0")
    assert _message([[0, 1, 2], [1, 0, 3], [2, 3, 4.5]]).endswith("w[3, 3] = 4.5")
    assert _message([[0, 1, 2], [1, 6.5, 3], [2, 3, 4.5]]).endswith("w[2, 2] = 6.5")
    assert _message([[1.5, 1, 2], [1, 6.5, 3], [2, 3, 4.5]]).endswith("w[1, 1] = 1.5")


def test_graph_checks_run_in_the_documented_order():
    """finite, then non-negative, then zero diagonal, then symmetric (each matrix violates several)."""
    assert "finite entries" in _message([[3, -1, float("nan")], [-1, 0, 1], [2, 1, 0]])
    assert "non-negative entries, got w[1, 2] = -1.0" in _message([[3, -1, 5], [-1, 0, 1], [2, 1, 0]])
    assert "zero diagonal (no self-loops), got w[1, 1] = 3.0" in _message([[3, 1, 5], [1, 0, 1], [2, 1, 0]])


def test_graph_symmetry_tolerance_is_1e12_relative():
    """|w_ij - w_ji| <= 1e-12 |w_ji| passes, 1e-11 relative fails; an absolute difference of 1e-3 fails."""
    for scale in (1e-6, 1.0, 1e6):
        ok = np.array([[0, scale], [scale * (1 + 4e-13), 0]])
        np.testing.assert_array_equal(np.asarray(as_weights(ok)), ok)
        bad = np.array([[0, scale], [scale * (1 + 1e-11), 0]])
        assert "symmetric matrix, got w[1, 2]" in _message(bad)
    assert "symmetric matrix" in _message([[0, 0.5, 1e-3], [0.5, 0, 1], [0, 1, 0]])
    assert "symmetric matrix" in _message([[0, 1.0], [1.5, 0]])   # 0.5 apart: not within any unit tolerance


def test_graph_valid_weights_pass_unchanged():
    """Symmetric non-negative zero-diagonal connected matrices (weights of any magnitude) pass bit for bit."""
    for w in ([[0, 1e-300], [1e-300, 0]], [[0, 3.5, 0], [3.5, 0, 1e300], [0, 1e300, 0]],
              [[0, 0, 2], [0, 0, 1], [2, 1, 0]]):
        a = np.asarray(w, float)
        np.testing.assert_array_equal(np.asarray(as_weights(a)), a)


@pytest.mark.parametrize("w, unreachable", [
    ([[0, 0, 1], [0, 0, 0], [1, 0, 0]], [2]),                    # vehicle 2 isolated, 1-3 linked
    ([[0, 0, 1, 0], [0, 0, 0, 1], [1, 0, 0, 0], [0, 1, 0, 0]], [2, 4]),   # components {1, 3} and {2, 4}
    ([[0, 0, 0], [0, 0, 1], [0, 1, 0]], [2, 3]),                 # vehicle 1 isolated
    ([[0, 1, 0, 0, 0], [1, 0, 0, 0, 0], [0, 0, 0, 1, 0], [0, 0, 1, 0, 1], [0, 0, 0, 1, 0]], [3, 4, 5]),
])
def test_graph_disconnected_lists_the_vehicles_unreachable_from_vehicle_1(w, unreachable):
    """The unreachable set computed by hand (BFS from vehicle 1 over positive weights), 1-based."""
    assert _message(w).endswith(f"got vehicles {unreachable} unreachable from vehicle 1")


def test_graph_disconnected_long_list_shows_exactly_the_first_20():
    """30 vehicles, only 1-2 linked: vehicles 3..22 shown, 8 more counted (28 unreachable)."""
    w = np.zeros((30, 30))
    w[0, 1] = w[1, 0] = 1.0
    expected = f"got vehicles {list(range(3, 23))} (and 8 more) unreachable from vehicle 1"
    assert _message(w).endswith(expected)


def test_graph_tiny_positive_weights_connect():
    """Connectivity is 'weight > 0': a weight of 5e-324 (the smallest subnormal) links two vehicles."""
    w = np.array([[0, 5e-324, 0], [5e-324, 0, 1.0], [0, 1.0, 0]])
    np.testing.assert_array_equal(np.asarray(as_weights(w)), w)
    assert re.search(r"got vehicles \[3\] unreachable", _message([[0, 5e-324, 0], [5e-324, 0, 0], [0, 0, 0]]))


@pytest.mark.parametrize("n, shown, more", [(22, list(range(3, 23)), ""), (23, list(range(3, 23)), " (and 1 more)")])
def test_graph_disconnected_list_truncation_boundary(n, shown, more):
    """n - 2 unreachable vehicles (only 1-2 linked): 20 are listed in full, 21 show 20 and '(and 1 more)'."""
    w = np.zeros((n, n))
    w[0, 1] = w[1, 0] = 1.0
    assert _message(w).endswith(f"got vehicles {shown}{more} unreachable from vehicle 1")


def test_graph_shape_and_permutation_checks():
    """n >= 2 square matrices only (n = 2 passes, 1 x 1 and 3 x 2 fail); order must be a permutation of 0..n-1."""
    np.testing.assert_array_equal(np.asarray(as_weights([[0.0, 2.0], [2.0, 0.0]])), [[0, 2], [2, 0]])
    with pytest.raises(InvalidGraphError, match=r"^weights: expected n >= 2 vehicles, got n = 1$"):
        as_weights([[0.0]])
    with pytest.raises(InvalidGraphError, match=r"^weights: expected a square \(n, n\) matrix, got shape \(3, 2\)$"):
        as_weights(np.zeros((3, 2)))
    with pytest.raises(InvalidGraphError, match=r"^weights: expected a square \(n, n\) matrix, got shape \(2, 2, 2\)$"):
        as_weights(np.zeros((2, 2, 2)))
    w = np.array([[0, 1, 0, 0], [1, 0, 2, 0], [0, 2, 0, 3], [0, 0, 3, 0]], float)
    order = [2, 0, 3, 1]
    np.testing.assert_array_equal(np.asarray(as_weights(w, order=order)), w[np.ix_(order, order)])
    with pytest.raises(InvalidGraphError, match=r"^order: expected a permutation of 0\.\.3, got \[0, 1, 2, 4\]$"):
        as_weights(w, order=[0, 1, 2, 4])


# ------------------------------------------------------------------ vehicle order, memory checks


def test_graph_node_lists_in_messages_show_at_most_6_nodes():
    """6 unordered nodes are listed in full, 7 show the first 6 and ', ...' (the names read off the graph)."""
    six = [f"n{i}" for i in range(6)]
    with pytest.raises(InvalidGraphError, match=re.escape(f"nodes {six} (labels of type str")):
        as_weights(nx.path_graph(six))
    seven = [f"n{i}" for i in range(7)]
    shown = "[" + ", ".join(repr(v) for v in seven[:6]) + ", ...]"
    with pytest.raises(InvalidGraphError, match=re.escape(f"nodes {shown} (labels of type str")):
        as_weights(nx.path_graph(seven))


@pytest.mark.parametrize("shape", [(100000, 3), (3, 100000)])
def test_graph_non_square_huge_array_is_refused_by_its_larger_side(shape):
    """(100000, 3) and (3, 100000): n = max side = 1e5, 4 float64 copies of n x n = 3.2e11 bytes, over any limit."""
    import riskdesign as rd

    view = np.broadcast_to(0.0, shape)
    with rd.max_memory("100GB"):
        with pytest.raises(rd.ResourceError, match=r"^n: validating a \(100000, 100000\) weight matrix needs 4 float64 "
                                                   r"copies \(≈320 GB\) > limit"):
            as_weights(view)


def test_graph_only_objects_with_nodes_and_edges_are_graphs():
    """Duck typing: an object with only .nodes or only .edges is not a graph, so it gets the array type error."""
    from riskdesign.errors import InvalidTypeError

    class OnlyNodes:
        nodes = [0, 1]

    class OnlyEdges:
        edges = [(0, 1)]

    for obj in (OnlyNodes(), OnlyEdges()):
        with pytest.raises(InvalidTypeError, match=r"^weights: expected a real number or array"):
            as_weights(obj)


def test_graph_as_weights_order_is_keyword_only():
    """Documented signature: as_weights(weights, *, order=None) -- order keyword-only, weights by name allowed."""
    import inspect

    params = inspect.signature(as_weights).parameters
    assert params["weights"].kind is inspect.Parameter.POSITIONAL_OR_KEYWORD
    assert params["order"].kind is inspect.Parameter.KEYWORD_ONLY and params["order"].default is None
    w = np.array([[0, 1, 0], [1, 0, 2], [0, 2, 0]], float)
    np.testing.assert_array_equal(np.asarray(as_weights(weights=w, order=[2, 1, 0])), w[::-1, ::-1])
    with pytest.raises(TypeError):
        as_weights(w, [2, 1, 0])
