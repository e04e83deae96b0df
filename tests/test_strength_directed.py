"""Strength tests of riskdesign.model.directed (issue 16: mutation testing), against independent references.

References, nothing of them from the module under test:

* the gap system built here from the vehicle equations by the pseudo-inverse route: with
  L = diag(W 1) - W (the reference, if pinned, is vehicle n + 1 with a zero row) and the difference
  matrix D, L x = L D^+ y for the gaps y = D x (L 1 = 0), so the vehicle law
  s^2 X = -diag(1 / (1 + eta_i s)) e^{-s tau} (s I + diag(beta)) L X + g E Xi closes on the gaps;
* from it, hand-built state-space matrices (A0, A1, B, C) in the documented state order, and the
  stationary gap covariance (1 / pi) int_0^inf Re[H(i w) H(i w)^*] dw of the transfer function
  H(s) = (s^2 I + e^{-s tau} D diag(1 / (1 + eta s)) (s I + diag(beta)) L D^+)^{-1} g D E by
  scipy.integrate.quad_vec (agrees with the engine to ~1e-14 on the cases below).
"""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest
import scipy.integrate

import riskdesign as rd
from directed_reference import with_reference

# a directed, non-symmetric graph with forward and backward edges and a directed spanning tree
W5 = np.array([[0.0, 0.7, 0.2, 0.0, 0.1],
               [0.3, 0.0, 0.8, 0.0, 0.0],
               [0.0, 0.2, 0.0, 0.9, 0.3],
               [0.0, 0.0, 0.4, 0.0, 0.6],
               [0.1, 0.0, 0.0, 0.5, 0.0]])
BETA5 = np.array([0.5, 0.7, 0.6, 0.8, 0.4])


def rel(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def reference_parts(w, beta, pin):
    """(L, D, D^+, beta of all m vertices, n, m) with the reference as vertex n + 1 if pinned."""
    n = np.asarray(w).shape[0]
    w = with_reference(w, pin)
    m = w.shape[0]
    lap = np.diag(w.sum(1)) - w
    d = np.diff(np.eye(m), axis=0)
    beta_all = np.concatenate([np.broadcast_to(np.asarray(beta, float), (n,)), np.ones(m - n)])
    return lap, d, np.linalg.pinv(d), beta_all, n, m


def reference_covariance(w, *, g, tau, beta, eta=0.0, pin=None):
    """Stationary covariance of the n - 1 gaps from the transfer function (scipy quad_vec on [0, inf))."""
    lap, d, dp, beta_all, n, m = reference_parts(w, beta, pin)
    eta_all = np.concatenate([np.broadcast_to(np.asarray(eta, float), (n,)), np.zeros(m - n)])
    right, noise = lap @ dp, g * d[:, :n]

    def spectral(omega):
        s = 1j * omega
        mat = s * s * np.eye(m - 1) + np.exp(-s * tau) * d @ (((s + beta_all) / (1 + eta_all * s))[:, None] * right)
        x = np.linalg.solve(mat, noise)
        return (x @ x.conj().T).real / np.pi

    value, _ = scipy.integrate.quad_vec(spectral, 0, np.inf, epsrel=1e-12, epsabs=0, limit=2000)
    return value[:n - 1, :n - 1]


def reference_statespace(w, *, g, beta, eta=0.0, pin=None):
    """(A0, A1, B, C) in the documented state order: y, y', then D a (uniform eta) or a (per-vehicle eta)."""
    lap, d, dp, beta_all, n, m = reference_parts(w, beta, pin)
    gaps = m - 1
    kp, kv = d @ np.diag(beta_all) @ lap @ dp, d @ lap @ dp
    z, eye = np.zeros((gaps, gaps)), np.eye(gaps)
    noise = g * d[:, :n]
    eta = np.asarray(eta, float)
    if np.all(eta == 0):
        a0 = np.block([[z, eye], [z, z]])
        a1 = np.block([[z, z], [-kp, -kv]])
        b = np.vstack([np.zeros_like(noise), noise])
    elif eta.ndim == 0:
        a0 = np.block([[z, eye, z], [z, z, eye], [z, z, -eye / eta]])
        a1 = np.block([[z, z, z], [z, z, z], [-kp / eta, -kv / eta, z]])
        b = np.vstack([np.zeros_like(noise), noise, np.zeros_like(noise)])
    else:                                             # absolute accelerations a (n): eta_i a_i' = -a_i + u_i
        u_y = -(lap @ dp)[:n]                         # u = u_y (beta y + y') per vehicle, rows of the real vehicles
        zn, zgn = np.zeros((n, gaps)), np.zeros((gaps, n))
        a0 = np.block([[z, eye, zgn], [z, z, d[:, :n]], [zn, zn, -np.diag(1 / eta)]])
        a1 = np.block([[z, z, zgn], [z, z, zgn], [(beta_all[:n] / eta)[:, None] * u_y, (1 / eta)[:, None] * u_y,
                                                   np.zeros((n, n))]])
        b = np.vstack([np.zeros_like(noise), noise, np.zeros((n, n))])
    c = np.eye(n - 1, a0.shape[0])
    return a0, a1, b, c


# --------------------------------------------------------------------------- state-space matrices


@pytest.mark.parametrize("weights, kwargs", [
    (W5, dict(beta=BETA5)),
    (W5, dict(beta=BETA5, pin=np.array([0.0, 0.4, 0.0, 0.0, 1.1]))),
    (rd.topologies.bd(4, 0.9, 0.4), dict(beta=0.6, eta=0.3, pin=1.5)),
    (W5, dict(beta=BETA5, eta=0.25)),
    (W5, dict(beta=BETA5, eta=np.array([0.1, 0.2, 0.3, 0.15, 0.25]))),
    (rd.topologies.plf(4, 0.8, 0.3), dict(beta=np.array([0.5, 0.6, 0.7, 0.8]), eta=np.array([0.2, 0.1, 0.3, 0.4]),
                                          pin=np.array([0.0, 0.0, 0.5, 1.0]))),
], ids=["none", "none-pinned", "uniform-lag-pinned-leader", "uniform-lag", "per-vehicle-lag",
        "per-vehicle-lag-pinned"])
def test_statespace_equals_the_gap_system_built_from_the_vehicle_equations(weights, kwargs):
    """(A0, A1, B, C) against the pseudo-inverse route D L D^+ (to 1e-14 of the largest entry), documented state order."""
    ss = rd.to_statespace(weights, g=1.3, tau=0.2, **kwargs)
    want = reference_statespace(nx.to_numpy_array(weights) if isinstance(weights, nx.DiGraph) else weights,
                                g=1.3, **kwargs)
    for got, ref, name in zip(ss[:4], want, ("A0", "A1", "B", "C")):
        assert np.shape(got) == ref.shape, name
        np.testing.assert_allclose(np.asarray(got), ref, rtol=0, atol=1e-14 * max(1.0, np.max(np.abs(ref))), err_msg=name)
    assert float(ss.tau) == 0.2


# --------------------------------------------------------------------------- covariance and sigma


def test_directed_sigma_equals_the_transfer_function_integral():
    """directed_sigma (double integrator, directed weights, per-vehicle beta) against scipy quad_vec."""
    kw = dict(g=1.2, tau=0.2, beta=BETA5)
    s = np.asarray(rd.directed_sigma(W5, **kw))
    assert s.shape == (4,)
    assert rel(s, np.sqrt(np.diag(reference_covariance(W5, **kw)))) < 1e-10


def test_directed_covariance_with_uniform_lag_and_pinned_leader_equals_the_transfer_function_integral():
    """Full (n-1, n-1) covariance, uniform lag, a scalar pin (the leader), against scipy quad_vec."""
    kw = dict(g=1.2, tau=0.2, beta=0.6, eta=0.3, pin=1.0)
    cov = np.asarray(rd.directed_gap_covariance(W5, **kw))
    ref = reference_covariance(W5, **kw)
    assert cov.shape == (4, 4)
    assert rel(cov, ref) < 1e-10
    off = ~np.eye(4, dtype=bool)
    assert np.max(np.abs(cov[off] - ref[off])) < 1e-10 * np.max(np.abs(ref))     # off-diagonal entries too


def test_directed_covariance_with_per_vehicle_lag_and_pin_equals_the_transfer_function_integral():
    """Per-vehicle lags (the absolute-acceleration state) with a pin vector, quadrature, against scipy quad_vec."""
    w = np.array([[0.0, 0.7, 0.2], [0.3, 0.0, 0.8], [0.1, 0.4, 0.0]])
    kw = dict(g=0.8, tau=0.15, beta=np.array([0.5, 0.7, 0.6]), eta=np.array([0.1, 0.2, 0.3]),
              pin=np.array([0.0, 0.3, 0.9]))
    cov = np.asarray(rd.directed_gap_covariance(w, **kw))
    assert cov.shape == (2, 2)
    assert rel(cov, reference_covariance(w, **kw)) < 1e-10


def test_lyapunov_method_is_exact_where_the_quadrature_does_not_converge():
    """method="lyapunov" near the stability boundary (margin 1e-8; the quadrature gives NaN there): Theorem 2.

    Complete graph (symmetric): rd.sigma's eigen path (undirected code, Theorem 2) is the reference; kills a
    route that sends method="lyapunov" to the companion quadrature.
    """
    beta, tau = 0.5, 0.2
    k = (1 - 1e-8) * float(rd.max_stable_s1(beta * tau)) / tau / 3
    w = rd.topologies.complete(3, k)
    got = np.asarray(rd.directed_sigma(w, g=1.0, tau=tau, beta=beta, method="lyapunov"))
    assert np.all(np.isfinite(got))
    assert rel(got, rd.sigma(w, g=1.0, tau=tau, beta=beta)) < 1e-6


# --------------------------------------------------------------------------- reachability decisions


def _networkx_leaderless_ok(w):
    """A directed spanning tree of the information flow j -> i: exactly one source component (networkx)."""
    flow = nx.DiGraph((j, i) for i, j in zip(*np.nonzero(np.asarray(w) > 0)))
    flow.add_nodes_from(range(len(w)))
    dag = nx.condensation(flow)
    return sum(1 for v in dag if dag.in_degree(v) == 0) == 1


def _networkx_unreached(w, pin):
    """1-based vehicles the reference n + 1 does not reach in the flow graph j -> i (networkx descendants)."""
    n = len(w)
    flow = nx.DiGraph((j, i) for i, j in zip(*np.nonzero(np.asarray(w) > 0)))
    flow.add_nodes_from(range(n + 1))
    flow.add_edges_from((n, i) for i in np.flatnonzero(np.asarray(pin) > 0))
    return sorted(set(range(n)) - nx.descendants(flow, n))


REACH = [
    np.array([[0, 0.5, 0, 0], [0, 0, 0.5, 0], [0, 0, 0, 0.5], [0, 0, 0, 0]]),          # pf: leader is the root
    np.array([[0, 0.5, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0.5], [0, 0, 0, 0]]),            # two roots: 2 and 4
    np.array([[0, 0, 0, 0], [0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 0.5, 0]]),          # reversed pf: root 1
    np.array([[0, 0.5, 0, 0], [0.5, 0, 0, 0], [0, 0, 0, 0.5], [0, 0, 0.5, 0]]),        # two closed pairs
    np.array([[0, 0.5, 0, 0], [0.5, 0, 0, 0], [0.5, 0, 0, 0], [0, 0, 0.5, 0]]),        # root pair {1, 2}
]


@pytest.mark.parametrize("index", range(len(REACH)))
def test_leaderless_reachability_decision_equals_networkx_condensation(index):
    """Leaderless: accepted iff the condensation of the information flow has one source (networkx)."""
    w = REACH[index]
    if _networkx_leaderless_ok(w):
        rd.to_statespace(w, g=1.0, tau=0.1, beta=0.5)
    else:
        with pytest.raises(rd.InvalidGraphError, match="expected a directed spanning tree"):
            rd.to_statespace(w, g=1.0, tau=0.1, beta=0.5)


@pytest.mark.parametrize("index, pin", [(0, [0, 0, 0, 0.5]), (0, [0.5, 0, 0, 0]), (2, [0.5, 0, 0, 0]),
                                        (2, [0, 0, 0, 0.5]), (3, [0, 0.5, 0, 0.5]), (3, [0, 0, 0.5, 0]),
                                        (4, [0, 0.5, 0, 0]), (1, [0, 0.5, 0, 0.5])])
def test_pinned_reachability_decision_and_message_equal_networkx_descendants(index, pin):
    """Pinned: accepted iff the reference reaches every vehicle; the message names the unreached (networkx)."""
    w, pin = REACH[index], np.array(pin, dtype=float)
    lost = _networkx_unreached(w, pin)
    if not lost:
        rd.to_statespace(w, g=1.0, tau=0.1, beta=0.5, pin=pin)
    else:
        shown = str([v + 1 for v in lost]).replace("[", r"\[").replace("]", r"\]")
        with pytest.raises(rd.InvalidGraphError, match=rf"got vehicles {shown} it never reaches"):
            rd.to_statespace(w, g=1.0, tau=0.1, beta=0.5, pin=pin)
