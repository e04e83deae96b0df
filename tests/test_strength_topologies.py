"""Strength tests of riskdesign.model.topologies (issue 16: mutation testing), against independent references.

References: matrices built here from the definitions in the docstrings (loops over i, j), networkx's
generators (circulant_graph, path_graph), exact binomial/uniform statistics of the seeded random
constructors, NumPy eigh of Laplacians built here, and Theorem 2 evaluated here with NumPy eigenvectors
and scipy.integrate.quad of the kernel f (tests/quad_reference.py, nothing from riskdesign).
"""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest
import scipy.stats

from riskdesign.errors import InvalidArgumentError
from riskdesign.model import topologies as T
from quad_reference import scipy_reference


def _lap(w):
    w = np.asarray(w, dtype=float)
    return np.diag(w.sum(1)) - w


def reference_sigma(w, *, g, tau, beta):
    """Theorem 2 here: sigma_i^2 = g^2 tau^3 / (2 pi) sum_{j >= 2} ((e_{i+1} - e_i)^T q_j)^2 f(lam_j tau, beta tau)."""
    lam, q = np.linalg.eigh(_lap(w))
    dq2 = (q[1:, 1:] - q[:-1, 1:]) ** 2                       # gaps x non-zero modes
    fv = np.array([scipy_reference(float(x * tau), float(beta * tau))[0] for x in lam[1:]])
    return np.sqrt(g * g * tau**3 / (2 * math.pi) * (dq2 @ fv))


# --------------------------------------------------------------------------- constructors


def test_complete_and_path_equal_matrices_built_from_the_definition():
    """complete: k off the diagonal; path: k on |i - j| = 1 (loops here and networkx.path_graph)."""
    n, k = 5, 0.7
    full = np.array([[0.0 if i == j else k for j in range(n)] for i in range(n)])
    chain = np.array([[k if abs(i - j) == 1 else 0.0 for j in range(n)] for i in range(n)])
    assert np.array_equal(np.asarray(T.complete(n, k)), full)
    assert np.array_equal(np.asarray(T.path(n, k)), chain)
    assert np.array_equal(np.asarray(T.path(n, k)), k * nx.to_numpy_array(nx.path_graph(n)))


@pytest.mark.parametrize("r", [1, 2, 3, 6])
def test_communication_range_is_the_mask_of_distances_one_to_r(r):
    """Mask 0 < |i - j| <= r built by a loop here (r = 6 = n - 1: all pairs)."""
    n = 7
    want = np.array([[0 < abs(i - j) <= r for j in range(n)] for i in range(n)])
    got = T.communication_range(n, r)
    assert got.dtype == bool and np.array_equal(got, want)


@pytest.mark.parametrize("n, p", [(6, 1), (7, 2), (8, 3), (9, 2), (7, 3)])
def test_p_cycle_equals_networkx_circulant_graph(n, p):
    """p-cycle = circulant graph C_n(1..p) (networkx), times k."""
    k = 0.6
    want = k * nx.to_numpy_array(nx.circulant_graph(n, range(1, p + 1)), nodelist=range(n))
    assert np.array_equal(np.asarray(T.p_cycle(n, p, k)), want)


def test_spatial_decay_equals_the_definition_entrywise():
    """k_ij = k0 exp(-gamma |i - j|) off the diagonal, 0 on it (math.exp in a loop)."""
    n, k0, gamma = 6, 1.5, 0.4
    want = np.array([[0.0 if i == j else k0 * math.exp(-gamma * abs(i - j)) for j in range(n)] for i in range(n)])
    got = np.asarray(T.spatial_decay(n, k0, gamma))
    assert np.array_equal(np.diag(got), np.zeros(n))
    np.testing.assert_allclose(got, want, rtol=1e-15, atol=0)


# --------------------------------------------------------------------------- random graphs


def test_random_connected_p_one_is_complete_and_p_zero_a_spanning_tree():
    """p = 1: every pair is an Erdos-Renyi edge; p = 0: n - 1 edges, connected (networkx)."""
    for seed in range(5):
        w = np.asarray(T.random_connected(9, p=1.0, weight=1.25, seed=seed))
        assert np.array_equal(w, 1.25 * (1 - np.eye(9)))
        tree = np.asarray(T.random_connected(9, p=0.0, seed=seed))
        assert np.count_nonzero(np.triu(tree)) == 8 and nx.is_tree(nx.from_numpy_array(tree))


def test_random_connected_edge_count_is_n_minus_one_plus_a_binomial():
    """Edges = (n - 1) tree edges + Binomial(N - (n - 1), p) others (the tree is drawn independently of them)."""
    n, p, seeds = 40, 0.3, 20
    pairs = n * (n - 1) // 2 - (n - 1)
    extra = sum(np.count_nonzero(np.triu(np.asarray(T.random_connected(n, p=p, seed=s)))) - (n - 1)
                for s in range(seeds))
    mean, sd = seeds * pairs * p, math.sqrt(seeds * pairs * p * (1 - p))
    assert abs(extra - mean) <= 4.5 * sd, (extra, mean, sd)


def test_random_connected_weights_are_uniform_on_low_high():
    """Edge weights ~ U[0.5, 2.0): range and Kolmogorov-Smirnov test against scipy.stats.uniform."""
    w = np.asarray(T.random_connected(40, p=0.5, weight=(0.5, 2.0), seed=3))
    assert np.array_equal(w, w.T)
    x = w[np.triu(w, 1) > 0]
    assert x.size > 300 and np.all((x >= 0.5) & (x < 2.0))
    assert scipy.stats.kstest(x, scipy.stats.uniform(0.5, 1.5).cdf).pvalue > 1e-4


@pytest.mark.parametrize("base_k", [0.5, 1.0, 2.0])
def test_perturbed_adds_b_times_uniform_noise_to_every_edge(base_k):
    """Each edge gets b u, u ~ U(0, 1) (strictly > 0 here), symmetric; non-edges stay 0; KS test of u."""
    b = 0.5
    base = np.asarray(T.complete(30, base_k)) * np.asarray(T.communication_range(30, 12))
    w = np.asarray(T.perturbed(base, b, seed=11))
    assert np.array_equal(w, w.T)
    assert np.array_equal(w[base == 0], np.zeros(np.count_nonzero(base == 0)))
    u = ((w - base) / b)[np.triu(base, 1) > 0]
    assert u.size == 30 * 29 // 2 - 18 * 17 // 2
    assert np.all((u > 0) & (u < 1))
    assert scipy.stats.kstest(u, "uniform").pvalue > 1e-4


def test_perturbed_with_b_zero_is_the_base_graph():
    """b = 0: no noise at all (definition k_ij + 0 u_ij)."""
    base = np.asarray(T.path(6, 0.8))
    assert np.array_equal(np.asarray(T.perturbed(base, 0.0, seed=2)), base)


# --------------------------------------------------------------------------- closed forms


def test_complete_closed_form_equals_theorem_2_with_scipy_quad():
    """sigma_complete_closed_form against eigh + scipy quad of f; |g| (g < 0), tau != 1, shape (n - 1,)."""
    args = dict(g=-1.3, tau=0.4, beta=0.5)
    s = np.asarray(T.sigma_complete_closed_form(5, 0.3, **args))
    assert s.shape == (4,)
    np.testing.assert_allclose(s, reference_sigma(T.complete(5, 0.3), g=1.3, tau=0.4, beta=0.5), rtol=1e-11)
    # the same value from the one-mode formula |g| tau^1.5 sqrt(f(k n tau, beta tau) / pi)
    one = 1.3 * 0.4**1.5 * math.sqrt(scipy_reference(0.3 * 5 * 0.4, 0.5 * 0.4)[0] / math.pi)
    np.testing.assert_allclose(s, one, rtol=1e-12)


@pytest.mark.parametrize("n, p, k", [(7, 2, 0.15), (8, 1, 0.4), (9, 3, 0.1)])
def test_p_cycle_eigenvalues_equal_the_sum_of_cosines_in_order(n, p, k):
    """lam_j = sum_{m=1}^p 2k (1 - cos(2 pi m (j - 1) / n)), j = 2..n (unsorted), and NumPy eigvalsh."""
    j = np.arange(2, n + 1)
    want = sum(2 * k * (1 - np.cos(2 * np.pi * m * (j - 1) / n)) for m in range(1, p + 1))
    got = np.asarray(T.p_cycle_eigenvalues(n, p, k))
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(np.sort(got), np.linalg.eigvalsh(_lap(T.p_cycle(n, p, k)))[1:], rtol=1e-12)


def test_p_cycle_eigenvalues_smallest_n():
    """n = 2 (one mode, the Dirichlet form 2k(1 - cos(pi)) = 4k for p = 1); n = 1 is refused."""
    np.testing.assert_allclose(np.asarray(T.p_cycle_eigenvalues(2, 1, 0.3)), [1.2], rtol=1e-14)
    with pytest.raises(InvalidArgumentError, match="n: expected an integer >= 2, got 1"):
        T.p_cycle_eigenvalues(1, 1, 0.3)


@pytest.mark.parametrize("n, p, k", [(7, 2, 0.15), (8, 3, 0.12)])
def test_p_cycle_closed_form_equals_theorem_2_with_scipy_quad(n, p, k):
    """sigma_p_cycle_closed_form against eigh of the circulant Laplacian + scipy quad of f (g < 0, tau != 1)."""
    args = dict(tau=0.5, beta=0.6)
    s = np.asarray(T.sigma_p_cycle_closed_form(n, p, k, g=-0.9, **args))
    assert s.shape == (n - 1,)
    np.testing.assert_allclose(s, reference_sigma(T.p_cycle(n, p, k), g=0.9, **args), rtol=1e-11)


@pytest.mark.parametrize("n, k", [(5, 0.3), (6, 0.45)])
def test_path_closed_form_equals_theorem_2_with_scipy_quad(n, k):
    """sigma_path_closed_form against eigh of the path Laplacian + scipy quad of f (g < 0, tau != 1)."""
    args = dict(tau=0.5, beta=0.3)
    s = np.asarray(T.sigma_path_closed_form(n, k, g=-1.1, **args))
    assert s.shape == (n - 1,)
    np.testing.assert_allclose(s, reference_sigma(T.path(n, k), g=1.1, **args), rtol=1e-11)
