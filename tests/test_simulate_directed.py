"""Tests of riskdesign.simulate on directed platoons (issue 13, point 3).

Independent reference: the exact stationary covariance of the
Euler--Maruyama recursion, built here from the vehicle model alone (NumPy
Laplacian of the directed weights, gap coordinates by the difference and
cumulative-sum matrices, ``scipy.linalg.solve_discrete_lyapunov`` on the
delay-line state).  Nothing of riskdesign is used to build it; it is then
checked to converge to the continuous engine ``rd.directed_sigma`` as
dt -> 0 with order 1 (the known Euler--Maruyama bias), and the simulation
is checked to lie inside 99 % confidence intervals of it.
"""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest
import scipy.linalg

import riskdesign as rd
from riskdesign.errors import DivergenceError, InvalidArgumentError, InvalidGraphError

TAU, DT, G, D = 0.1, 0.01, 1.0, 1.0
T_END, N_PATHS = 100.0, 64


def pf_matrix(n, k=1.0):
    """Predecessor following: vehicle i (0-based) uses vehicle i + 1."""
    w = np.zeros((n, n))
    w[np.arange(n - 1), np.arange(1, n)] = k
    return w


def tpf_matrix(n, k=1.0, k2=1.0):
    """Two-predecessor following: vehicle i uses i + 1 (k) and i + 2 (k2)."""
    w = pf_matrix(n, k)
    w[np.arange(n - 2), np.arange(2, n)] = k2
    return w


def discrete_gap_sigma(w, *, g, tau, beta, dt, pin=None, eta=None):
    """Exact stationary gap sigma of the EM recursion of the vehicle model (NumPy/SciPy only).

    Vehicles: e = x - d (1..n), force F = (L v + diag(beta) L e)(t - tau), L = diag(W 1) - W;
    double integrators v' = -F + g xi, or with actuator lags eta a' = -a - F, v' = a + g xi.
    A pin p_i adds p_i (0 - v_i), p_i beta_i (0 - e_i): a reference vehicle n + 1 at rest, no
    noise, a zero row.  Gap coordinates y = D e (D the difference matrix); since the augmented
    L annihilates 1, L e = L S y with S the cumulative sum (e_i - e_1 = sum_{l < i} y_l), so the
    recursion closes on (y, w = D v) (and the absolute accelerations a with a lag).
    """
    w = np.asarray(w, dtype=float)
    n = w.shape[0]
    beta = np.broadcast_to(np.asarray(beta, dtype=float), (n,))
    if pin is not None:
        p = np.asarray(pin, dtype=float)
        p = np.eye(n)[n - 1] * p if p.ndim == 0 else p
        w = np.block([[w, p[:, None]], [np.zeros((1, n + 1))]])
        beta = np.concatenate([beta, [1.0]])
    size = w.shape[0]
    lap = np.diag(w.sum(axis=1)) - w
    diff = np.diff(np.eye(size), axis=0)                      # (gaps, size)
    cum = np.tril(np.ones((size, size - 1)), -1)              # e = e_1 1 + cum y
    f_w, f_y = (lap @ cum)[:n], ((beta[:, None] * lap) @ cum)[:n]   # F = f_w w + f_y y (real vehicles)
    d_n = diff[:, :n]
    gaps = size - 1
    eye, zero = np.eye(gaps), np.zeros((gaps, gaps))
    if eta is None:
        a0 = np.block([[eye, dt * eye], [zero, eye]])
        a1 = np.block([[zero, zero], [-dt * d_n @ f_y, -dt * d_n @ f_w]])
    else:
        rate = dt / np.broadcast_to(np.asarray(eta, dtype=float), (n,))[:, None]
        a0 = np.block([[eye, dt * eye, np.zeros((gaps, n))], [zero, eye, dt * d_n],
                       [np.zeros((n, 2 * gaps)), np.eye(n) - np.diag(rate[:, 0])]])
        a1 = np.zeros_like(a0)
        a1[2 * gaps:, :gaps], a1[2 * gaps:, gaps:2 * gaps] = -rate * f_y, -rate * f_w
    nx_ = a0.shape[0]
    m = int(round(tau / dt))
    if m == 0:
        big = a0 + a1
    else:
        big = np.zeros((nx_ * (m + 1), nx_ * (m + 1)))
        big[:nx_, :nx_] = a0
        big[:nx_, m * nx_:] = a1
        big[nx_:, :-nx_] = np.eye(nx_ * m)
    assert np.max(np.abs(np.linalg.eigvals(big))) < 1
    noise_in = np.zeros((big.shape[0], n))
    noise_in[gaps:2 * gaps] = g * np.sqrt(dt) * d_n
    cov = scipy.linalg.solve_discrete_lyapunov(big, noise_in @ noise_in.T)
    return np.sqrt(np.diag(cov)[: n - 1])


BETA5 = np.array([0.5, 0.6, 0.7, 0.8, 0.9])
ETA5 = np.array([0.1, 0.15, 0.2, 0.25, 0.3])
CASES = {  # name: (weights, beta, pin, eta)
    "pf4": (nx.DiGraph(pf_matrix(4)), 0.5, None, None),
    "tpf6": (tpf_matrix(6, 1.0, 0.5), 0.5, None, None),
    "pf5_beta": (pf_matrix(5), BETA5, None, None),
    "tpf5_pinned": (tpf_matrix(5), BETA5, 1.0, None),
    "pf4_lag": (pf_matrix(4), 0.5, None, 0.2),
    "tpf5_pinned_lags": (tpf_matrix(5), BETA5, 1.0, ETA5),
}
# 99 % simultaneously over every gap of every case (Bonferroni): with a correct simulator this
# module's fixed-seed intervals fail for at most 1 % of the seeds
N_INTERVALS = sum(w.number_of_nodes() if isinstance(w, nx.DiGraph) else w.shape[0] for w, *_ in CASES.values()) \
    - len(CASES)
LEVEL = 1 - 0.01 / N_INTERVALS


def as_matrix(w):
    return nx.to_numpy_array(w, nodelist=sorted(w.nodes)) if isinstance(w, nx.DiGraph) else np.asarray(w)


@pytest.mark.parametrize("name", list(CASES))
def test_simulation_inside_ci_of_exact_discrete_covariance(name):
    w, beta, pin, eta = CASES[name]
    res = rd.simulate(w, g=G, tau=TAU, beta=beta, pin=pin, eta=0.0 if eta is None else eta, d=D, t_end=T_END,
                      dt=DT, n_paths=N_PATHS, seed=17, burn_in=10.0)
    exact = discrete_gap_sigma(as_matrix(w), g=G, tau=TAU, beta=beta, dt=DT, pin=pin, eta=eta)
    est = rd.empirical_sigma(res, level=LEVEL)
    assert est.method == "paths"
    assert np.all((est.lower < exact) & (exact < est.upper)), (est.lower, exact, est.upper)
    # the interval is informative: at most 15 % wide at this (simultaneous, 99.94 % per gap) level
    assert np.all((est.upper - est.lower) / exact < 0.15)
    assert res.params["directed"] is True and res.params["delay_steps"] == 10
    np.testing.assert_array_equal(res.params["weights"], as_matrix(w))


@pytest.mark.parametrize("w, beta, pin, eta", [(pf_matrix(5), 0.5, None, None), (tpf_matrix(5), BETA5, 1.0, ETA5)],
                         ids=["pf5", "tpf5_beta_pinned_lags"])
def test_discrete_covariance_tends_to_engine_with_order_one(w, beta, pin, eta):
    exact = np.asarray(rd.directed_sigma(w, g=G, tau=TAU, beta=beta, pin=pin, eta=0.0 if eta is None else eta))
    dts = [0.02, 0.01, 0.005]
    errors = np.array([discrete_gap_sigma(w, g=G, tau=TAU, beta=beta, dt=h, pin=pin, eta=eta) - exact
                       for h in dts])
    # first order: halving dt halves the bias (ratio 2 up to O(dt)); bias / dt settles to a constant
    ratios = np.abs(errors[:-1]) / np.abs(errors[1:])
    assert np.all((ratios > 1.9) & (ratios < 2.1)), ratios
    slopes = errors / np.array(dts)[:, None]
    np.testing.assert_allclose(slopes[-1], slopes[-2], rtol=0.03)
    # Richardson: 2 s(dt/2) - s(dt) removes the O(dt) term and lands on the engine to O(dt^2)
    richardson = 2 * (errors[2] + exact) - (errors[1] + exact)
    np.testing.assert_allclose(richardson, exact, rtol=5e-4)
    assert np.all(np.abs(errors[0]) / exact > 1e-3)  # the bias is real: a simulation at dt = 0.02 sees it


# --- symmetric input: the undirected route, unchanged -------------------------------


SYM = np.ones((4, 4)) - np.eye(4)
SYM[0, 2] = SYM[2, 0] = 0.5
# the layout of the CI runs (n = 4, m = 10, 64 paths): no extra compilation
SYM_KW = dict(g=1.0, tau=TAU, beta=0.7, d=D, t_end=T_END, dt=DT, n_paths=N_PATHS, seed=3, burn_in=10.0)


def test_symmetric_input_bit_identical_to_before():
    # values printed by riskdesign at commit 81ddaca (before directed support), same arguments
    res = rd.simulate(SYM, **SYM_KW)
    assert res.gap_var.tolist() == [0.12130364226451261, 0.1215562176394653, 0.12291294282150557]
    assert res.path_sumsq[5].tolist() == [1228.2303784402993, 1055.3133341144228, 1228.9242615598848]
    assert "directed" not in res.params and isinstance(res.params["beta"], float)


def test_symmetric_digraph_takes_directed_route_and_agrees():
    sym = rd.simulate(SYM, **SYM_KW)
    dig = rd.simulate(nx.DiGraph(SYM), **SYM_KW)
    assert dig.params["directed"] is True
    np.testing.assert_allclose(dig.path_sumsq, sym.path_sumsq, rtol=1e-9)
    # one common gain given as an array of n equal values: the same run
    same = rd.simulate(nx.DiGraph(SYM), **{**SYM_KW, "beta": np.full(4, 0.7)})
    np.testing.assert_array_equal(same.path_sumsq, dig.path_sumsq)


# --- errors ------------------------------------------------------------------------------


KW = dict(g=1.0, tau=0.1, d=1.0, t_end=1.0, dt=0.01, n_paths=2, seed=0)


def test_error_messages():
    pf = pf_matrix(4)
    with pytest.raises(InvalidArgumentError, match=r"eta: expected all lags zero or all positive"):
        rd.simulate(pf, beta=0.5, eta=[0.0, 0.1, 0.1, 0.1], **KW)
    with pytest.raises(InvalidArgumentError, match=r"eta: expected a scalar or shape \(3,\)"):
        rd.simulate(np.ones((3, 3)) - np.eye(3), beta=0.5, eta=[0.1, 0.1], **KW)  # symmetric weights too
    with pytest.raises(InvalidArgumentError, match=r"eta: expected a value >= 0"):
        rd.simulate(pf, beta=0.5, eta=-1.0, **KW)
    with pytest.raises(InvalidArgumentError, match=r"beta: expected a scalar or shape \(4,\), got shape \(3,\)"):
        rd.simulate(pf, beta=[0.5, 0.5, 0.5], **KW)
    with pytest.raises(InvalidArgumentError, match=r"beta: expected a value > 0"):
        rd.simulate(pf, beta=[0.5, 0.5, -0.5, 0.5], **KW)
    bad = pf.copy()
    bad[1, 2] = -1.0
    with pytest.raises(InvalidGraphError, match=r"weights: expected non-negative entries, got w\[2, 3\] = -1.0"):
        rd.simulate(bad, beta=0.5, **KW)
    two_leaders = pf.copy()
    two_leaders[1, 2] = 0.0
    with pytest.raises(InvalidGraphError, match=r"weights: expected a directed spanning tree"):
        rd.simulate(two_leaders, beta=0.5, **KW)
    with pytest.raises(InvalidArgumentError, match=r"pin: expected at least one positive weight"):
        rd.simulate(pf, beta=0.5, pin=np.zeros(4), **KW)
    with pytest.raises(InvalidGraphError, match=r"pin: expected the reference's information to reach every"):
        rd.simulate(pf.T, beta=0.5, pin=1.0, **KW)   # the leader listens to nobody but gets no reference


def test_unstable_directed_platoon_is_refused():
    with pytest.raises(DivergenceError, match=r"simulate: expected a closed loop that is exponentially stable"):
        rd.simulate(pf_matrix(4, 20.0), beta=0.5, **KW)
    # stable in continuous time, but the step is far too coarse
    with pytest.raises(DivergenceError, match=r"dt: expected a step for which the Euler-Maruyama recursion"):
        rd.simulate(pf_matrix(4, 1.0), beta=0.5, **{**KW, "tau": 0.0, "dt": 2.5, "t_end": 10.0})


@pytest.mark.slow
def test_long_pf10_inside_ci():
    w = pf_matrix(10)
    res = rd.simulate(w, g=G, tau=0.2, beta=0.4, d=D, t_end=400.0, dt=0.02, n_paths=128, seed=5, burn_in=40.0)
    exact = discrete_gap_sigma(w, g=G, tau=0.2, beta=0.4, dt=0.02)
    est = rd.empirical_sigma(res, level=1 - 0.01 / 9)
    assert np.all((est.lower < exact) & (exact < est.upper)), (est.lower, exact, est.upper)
    assert np.all((est.upper - est.lower) / exact < 0.08)


def _report():  # pragma: no cover - `python tests/test_simulate_directed.py` prints the table of docs/simulate.md
    import time

    rows = [(name, w, beta, pin, eta, TAU, DT, N_PATHS, T_END) for name, (w, beta, pin, eta) in CASES.items()]
    rows.append(("pf4, coarse dt = 0.04, tau = 0.2", pf_matrix(4), 0.5, None, None, 0.2, 0.04, 256, 400.0))
    print("| case | dt | paths x t_end | sigma_i engine | EM bias max | max |est/sigma(dt) - 1| "
          "| CI half-width max | sigma(dt) in 99 % CI | engine in CI | wall s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name, w, beta, pin, eta, tau, dt, paths, t_end in rows:
        lag = 0.0 if eta is None else eta
        start = time.time()
        res = rd.simulate(w, g=G, tau=tau, beta=beta, pin=pin, eta=lag, d=D, t_end=t_end, dt=dt, n_paths=paths,
                          seed=17, burn_in=10.0)
        wall = time.time() - start
        exact = discrete_gap_sigma(as_matrix(w), g=G, tau=tau, beta=beta, dt=dt, pin=pin, eta=eta)
        cont = np.asarray(rd.directed_sigma(w, g=G, tau=tau, beta=beta, pin=pin, eta=lag))
        est = rd.empirical_sigma(res, level=0.99)
        inside = lambda s: int(np.sum((est.lower < s) & (s < est.upper)))  # noqa: E731
        half = np.max((est.upper - est.lower) / 2 / exact)
        print(f"| {name} | {dt:g} | {paths} x {t_end:g} | {cont.min():.3f}-{cont.max():.3f} "
              f"| {np.max(np.abs(exact / cont - 1)):.2%} | {np.max(np.abs(est.estimate / exact - 1)):.2%} "
              f"| {half:.1%} | {inside(exact)}/{len(exact)} | {inside(cont)}/{len(exact)} | {wall:.1f} |")


if __name__ == "__main__":  # pragma: no cover
    _report()
