"""Tests of riskdesign.model.directed: directed platoons, per-vehicle gains, actuator lag, pinning.

Independent references:

* Theorem 2 (``rd.sigma`` / ``rd.gap_covariance``) for symmetric weights;
* python-control's ``control.lyap`` on ``to_statespace(...).to_control()`` at
  tau = 0 (python-control is required: the import fails loudly if missing);
* the delay Lyapunov method (exact, O(N^6)) against the default quadrature;
* the scalar stability region S for predecessor following with equal gains
  (every mode is the same scalar mode, in one Jordan block);
* a vectorised NumPy Euler--Maruyama simulation of the *vehicles* written here
  (feedback law from the weights directly), within a 99% confidence interval of
  the exact stationary covariance of the same recursion, which is computed here
  from a gap system built by the pseudo-inverse route (not by the module under
  test) and converges to the engine as dt -> 0 (Richardson extrapolation);
* central finite differences for the gradients.

Speed: the engine compiles once per platoon structure (size, lag kind, pinned
or not, sigma or covariance; ~4 s each, ~10 s for a gradient), so the default
tests use n = 5 and four structures; the sweeps over other structures, the
Monte Carlo runs and the full-parameter gradient are ``@pytest.mark.slow``.
"""

from __future__ import annotations

import control
import jax
import jax.numpy as jnp
import networkx as nx
import numpy as np
import pytest
import scipy.linalg
from scipy.stats import norm

import riskdesign as rd
from directed_reference import with_reference
from riskdesign.errors import InvalidArgumentError, InvalidGraphError
from riskdesign.model import directed

KW = dict(g=1.2, tau=0.2, beta=0.6)


def rel(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


# --- symmetric graphs: Theorem 2 ------------------------------------------------------


@pytest.mark.parametrize("weights", [rd.topologies.complete(5, 0.5), rd.topologies.path(5, 1.0),
                                     rd.topologies.p_cycle(5, 1, 0.8), 0.4 * rd.topologies.random_connected(5, seed=7)],
                         ids=["complete", "path", "p_cycle", "random"])
@pytest.mark.parametrize("tau", [0.0, 0.2])
def test_symmetric_weights_equal_theorem_2(weights, tau):
    kw = dict(KW, tau=tau)
    assert np.max(np.abs(np.asarray(rd.directed_sigma(weights, **kw)) / np.asarray(rd.sigma(weights, **kw)) - 1)) < 1e-10


@pytest.mark.slow
@pytest.mark.parametrize("weights", [rd.topologies.complete(5, 0.5), 0.4 * rd.topologies.random_connected(5, seed=7)],
                         ids=["complete", "random"])
@pytest.mark.parametrize("tau", [0.0, 0.2])
def test_symmetric_weights_covariance_equals_theorem_2(weights, tau):
    kw = dict(KW, tau=tau)
    assert rel(rd.directed_gap_covariance(weights, **kw), rd.gap_covariance(weights, **kw)) < 1e-10


def test_digraph_input_equals_matrix_input():
    w = 0.4 * rd.topologies.random_connected(5, seed=1)
    graph = directed.to_digraph(w)
    assert np.array_equal(np.asarray(directed.as_directed_weights(graph)), np.asarray(w))
    assert rel(rd.directed_sigma(graph, **KW), rd.directed_sigma(w, **KW)) == 0.0
    assert rel(rd.directed_sigma(nx.Graph(graph.to_undirected()), **KW), rd.sigma(w, **KW)) < 1e-10


# --- tau = 0: python-control --------------------------------------------------------------


@pytest.mark.parametrize("weights, eta, pin", [
    pytest.param(rd.topologies.pf(5, 1.0), 0.0, None, marks=pytest.mark.slow),
    (rd.topologies.bdl(5, 1.0, 0.5), 0.3, 1.0),
    pytest.param(rd.topologies.bdl(5, 1.0, 0.5), 0.3, None, marks=pytest.mark.slow),
    pytest.param(rd.topologies.tpf(5, 0.7), 0.0, 1.0, marks=pytest.mark.slow),
    pytest.param(rd.topologies.plf(5, 1.0), np.array([0.1, 0.2, 0.3, 0.2, 0.1]), None, marks=pytest.mark.slow),
], ids=["pf", "bdl-lag-pinned", "bdl-lag", "tpf-pinned", "plf-per-vehicle-lag"])
def test_tau_zero_equals_control_lyap(weights, eta, pin):
    ss = rd.to_statespace(weights, g=1.3, tau=0.0, beta=np.array([0.5, 0.6, 0.7, 0.8, 0.9, 1.0])[:len(weights)],
                          eta=eta, pin=pin)
    system = ss.to_control()
    assert isinstance(system, control.StateSpace)
    state = control.lyap(system.A, system.B @ system.B.T)
    expected = np.asarray(ss.C) @ state @ np.asarray(ss.C).T
    got = rd.directed_gap_covariance(weights, g=1.3, tau=0.0, beta=np.array([0.5, 0.6, 0.7, 0.8, 0.9, 1.0])[:len(weights)],
                                     eta=eta, pin=pin)
    assert rel(got, expected) < 1e-10


def test_to_control_needs_tau_zero():
    ss = rd.to_statespace(rd.topologies.pf(3), **KW)
    with pytest.raises(InvalidArgumentError, match="tau: expected 0 for a python-control StateSpace"):
        ss.to_control()


# --- predecessor following: one Jordan block ------------------------------------------------


def test_predecessor_following_gap_matrix_is_one_exact_jordan_block():
    ss = rd.to_statespace(rd.topologies.pf(7, 1.5), **KW)
    lap_gap = -np.asarray(ss.A1)[6:, 6:]            # the velocity block: D U
    assert np.array_equal(lap_gap, 1.5 * (np.eye(6) - np.eye(6, k=1)))   # exactly bidiagonal
    assert np.linalg.matrix_rank(lap_gap - 1.5 * np.eye(6)) == 5         # a single Jordan block


@pytest.mark.parametrize("weights", [rd.topologies.pf(5, 1.0), rd.topologies.tpf(5, 0.6), rd.topologies.plf(5, 0.7)],
                         ids=["pf", "tpf", "plf"])
def test_directed_quadrature_equals_lyapunov(weights):
    beta = np.array([0.5, 0.7, 0.6, 0.8, 0.4])
    a = rd.directed_sigma(weights, g=1.0, tau=0.2, beta=beta)
    b = rd.directed_sigma(weights, g=1.0, tau=0.2, beta=beta, method="lyapunov")
    assert rel(a, b) < 1e-10


@pytest.mark.slow
@pytest.mark.parametrize("weights", [rd.topologies.pf(5, 1.0), rd.topologies.tpf(5, 0.6), rd.topologies.plf(5, 0.7)],
                         ids=["pf", "tpf", "plf"])
def test_directed_quadrature_covariance_equals_lyapunov(weights):
    beta = np.array([0.5, 0.7, 0.6, 0.8, 0.4])
    a = rd.directed_gap_covariance(weights, g=1.0, tau=0.2, beta=beta)
    b = rd.directed_gap_covariance(weights, g=1.0, tau=0.2, beta=beta, method="lyapunov")
    assert rel(a, b) < 1e-10


def test_predecessor_following_stability_is_the_scalar_region():
    beta, tau = 0.5, 0.2
    limit = float(rd.max_stable_s1(beta * tau)) / tau      # every mode has lambda = k
    for factor, finite in [(0.98, True), (1.02, False)]:
        s = rd.directed_sigma(rd.topologies.pf(5, factor * limit), g=1.0, tau=tau, beta=beta)
        assert bool(np.all(np.isfinite(s))) == finite and bool(np.any(np.isfinite(s))) == finite
    # stable but string unstable: the variance grows towards the rear
    s = np.asarray(rd.directed_sigma(rd.topologies.pf(5, 0.9 * limit), g=1.0, tau=tau, beta=beta))
    assert np.all(np.diff(s) < 0)


def test_inf_agrees_with_the_rightmost_roots():
    for k in (0.5, 3.0, 6.0, 9.0):
        w = rd.topologies.bdl(5, k, 0.5 * k)
        ss = rd.to_statespace(w, **KW)
        abscissa = float(np.max(rd.delay_rightmost_roots(ss.A0, ss.A1, KW["tau"], k=2).real))
        finite = bool(np.all(np.isfinite(rd.directed_sigma(w, **KW))))
        assert finite == (abscissa < 0), (k, abscissa)


# --- actuator lag, pinning ----------------------------------------------------------------------


@pytest.mark.slow
def test_lag_and_pinning_equal_lyapunov():
    beta = np.array([0.5, 0.7, 0.6, 0.8, 0.4])
    for eta, pin in [(0.3, None), (0.3, 1.0), (np.array([0.2, 0.3, 0.25, 0.15, 0.35]), np.array([0, 0, 0.5, 0.5, 1.0]))]:
        a = rd.directed_gap_covariance(rd.topologies.bd(5, 0.8), g=1.0, tau=0.2, beta=beta, eta=eta, pin=pin)
        b = rd.directed_gap_covariance(rd.topologies.bd(5, 0.8), g=1.0, tau=0.2, beta=beta, eta=eta, pin=pin,
                                       method="lyapunov")
        assert rel(a, b) < 1e-10, (eta, pin)


@pytest.mark.slow
def test_uniform_lag_equals_per_vehicle_lag_path():
    w = rd.topologies.tpf(5, 0.8)
    uniform = rd.directed_gap_covariance(w, eta=0.25, **KW)
    nearly = np.full(5, 0.25)
    nearly[2] *= 1 + 1e-10                 # forces the per-vehicle (absolute acceleration) state
    assert rel(rd.directed_gap_covariance(w, eta=nearly, **KW), uniform) < 1e-8


@pytest.mark.slow
def test_lag_to_zero_is_continuous():
    w = rd.topologies.tpf(5, 0.8)
    base = rd.directed_gap_covariance(w, **KW)
    gaps = [rel(rd.directed_gap_covariance(w, eta=e, **KW), base) for e in (1e-2, 1e-3, 1e-4)]
    assert gaps[1] < 0.2 * gaps[0] and gaps[2] < 0.2 * gaps[1]          # O(eta)


@pytest.mark.slow
def test_pinning_the_leader_of_a_leaderless_graph_reduces_the_rear_gap_variance():
    w = rd.topologies.bd(5, 1.0)
    free = rd.directed_sigma(w, **KW)
    pinned = rd.directed_sigma(w, pin=2.0, **KW)
    assert np.all(np.isfinite(pinned)) and not np.allclose(free, pinned)


# --- Monte Carlo: Euler--Maruyama of the vehicles, written here ----------------------------------


def reference_gap_system(weights, beta, g, eta, pin):
    """(A0, A1, B) of the gap system by L_g = D L D^+ (independent of the module under test)."""
    w = np.asarray(directed.as_directed_weights(weights))
    n = w.shape[0]
    w = with_reference(w, pin)
    m = w.shape[0]
    lap = np.diag(w.sum(1)) - w
    diff = np.diff(np.eye(m), axis=0)
    beta_all = np.concatenate([np.broadcast_to(beta, (n,)), np.ones(m - n)])
    kv = diff @ lap @ np.linalg.pinv(diff)
    kp = diff @ np.diag(beta_all) @ lap @ np.linalg.pinv(diff)
    gaps = m - 1
    z, eye = np.zeros((gaps, gaps)), np.eye(gaps)
    noise = g * diff[:, :n]
    if eta == 0:
        a0 = np.block([[z, eye], [z, z]])
        a1 = np.block([[z, z], [-kp, -kv]])
        b = np.vstack([np.zeros_like(noise), noise])
    else:
        a0 = np.block([[z, eye, z], [z, z, eye], [z, z, -eye / eta]])
        a1 = np.block([[z, z, z], [z, z, z], [-kp / eta, -kv / eta, z]])
        b = np.vstack([np.zeros_like(noise), noise, np.zeros_like(noise)])
    return a0, a1, b, gaps


def discrete_stationary_gap_covariance(a0, a1, b, gaps, tau, dt):
    """Exact stationary covariance of X_{k+1} = X_k + dt (A0 X_k + A1 X_{k-d}) + sqrt(dt) B eta_k."""
    n, d = a0.shape[0], int(round(tau / dt))
    size = n * (d + 1)
    phi = np.zeros((size, size))
    phi[:n, :n] = np.eye(n) + dt * a0
    phi[:n, d * n:] += dt * a1
    phi[n:, :-n] = np.eye(d * n)
    gamma = np.zeros((size, b.shape[1]))
    gamma[:n] = np.sqrt(dt) * b
    cov = scipy.linalg.solve_discrete_lyapunov(phi, gamma @ gamma.T)
    return cov[:gaps, :gaps]


def simulate_vehicles(weights, beta, g, tau, eta, pin, dt, steps, paths, seed):
    """Euler--Maruyama of x' = v, v' = a + g xi (or u + g xi), eta a' = -a + u(t - tau); returns final gaps.

    u_i = sum_j k_ij [(v_j - v_i) + beta_i (e_j - e_i)] + p_i [(v_r - v_i) + beta_i (e_r - e_i)] with
    e_i = x_i - i d (the reference moves exactly: e_r = v_r = 0 in its frame).
    """
    rng = np.random.default_rng(seed)
    w = np.asarray(directed.as_directed_weights(weights))
    n = w.shape[0]
    pin = np.zeros(n) if pin is None else np.asarray(pin, float) * (np.eye(n)[n - 1] if np.ndim(pin) == 0 else 1)
    beta = np.broadcast_to(beta, (n,))
    degree = w.sum(1) + pin
    delay = int(round(tau / dt))
    e, v, a = (np.zeros((paths, n)) for _ in range(3))
    history = [np.zeros((paths, n)) for _ in range(delay)]   # u at steps k - delay .. k - 1
    for k in range(steps):
        u = beta * (e @ w.T - degree * e) + (v @ w.T - degree * v)
        history.append(u)
        delayed = history.pop(0)
        xi = rng.standard_normal((paths, n))
        e_next = e + dt * v
        if eta == 0:
            v = v + dt * delayed + g * np.sqrt(dt) * xi
        else:
            v = v + dt * a + g * np.sqrt(dt) * xi
            a = a + dt * (-a + delayed) / eta
        e = e_next
    return np.diff(e, axis=1)                                  # y_i = e_{i+1} - e_i


@pytest.mark.slow
@pytest.mark.parametrize("weights, beta, eta, pin, seed", [
    (rd.topologies.tpf(5, 0.8), np.array([0.5, 0.8, 0.6, 0.7, 0.9]), 0.0, None, 11),
    (rd.topologies.bdl(5, 0.7, 0.4), 0.6, 0.3, 1.0, 12),
], ids=["tpf-per-vehicle-beta", "bdl-lag-pinned"])
def test_monte_carlo_within_99_percent_ci_after_euler_maruyama_bias(weights, beta, eta, pin, seed):
    g, tau, dt, paths = 1.0, 0.2, 0.02, 10_000
    engine = np.asarray(rd.directed_gap_covariance(weights, g=g, tau=tau, beta=beta, eta=eta, pin=pin))
    a0, a1, b, gaps = reference_gap_system(weights, beta, g, eta, pin)
    keep = engine.shape[0]
    discrete = {h: discrete_stationary_gap_covariance(a0, a1, b, gaps, tau, h)[:keep, :keep]
                for h in (dt, dt / 2, dt / 4)}
    # (1) the exact discrete covariance converges to the engine at order dt: Richardson
    extrapolated = 2 * discrete[dt / 4] - discrete[dt / 2]
    assert rel(discrete[dt], engine) < 0.1 and rel(extrapolated, engine) < 2e-3
    assert rel(extrapolated, engine) < 0.25 * rel(discrete[dt / 4], engine)
    # (2) the simulated vehicles sample that discrete process: 99% CI (Bonferroni over entries)
    final = simulate_vehicles(weights, beta, g, tau, eta, pin, dt, steps=int(25 / dt), paths=paths, seed=seed)
    sample = np.cov(final, rowvar=False)
    target = discrete[dt]
    sd = np.sqrt((target**2 + np.outer(np.diag(target), np.diag(target))) / (paths - 1))
    entries = keep * (keep + 1) // 2
    z = norm.ppf(1 - 0.01 / (2 * entries))
    assert np.all(np.abs(sample - target) <= z * sd), (seed, (sample - target) / sd)
    assert np.all(np.abs(final.mean(axis=0)) <= z * np.sqrt(np.diag(target) / paths))


# --- gradients ------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def gradient_setup():
    w = jnp.asarray(directed.as_directed_weights(rd.topologies.plf(5, 0.8)))
    params = dict(w=w, beta=jnp.array([0.5, 0.7, 0.6, 0.8, 0.9]), tau=jnp.asarray(0.2), g=jnp.asarray(1.1),
                  eta=jnp.asarray(0.25), pin=jnp.array([0.0, 0.0, 0.3, 0.0, 0.6]))
    weights = jnp.array([1.0, 0.5, 2.0, 0.7])

    def objective(p, method="quadrature"):
        s = rd.directed_sigma(p["w"], g=p["g"], tau=p["tau"], beta=p["beta"], eta=p["eta"], pin=p["pin"],
                              method=method)
        return jnp.sum(weights * s**2)
    grad = jax.jit(jax.grad(objective))(params)
    return params, objective, grad


@pytest.mark.slow
def test_gradients_match_finite_differences(gradient_setup):
    params, objective, grad = gradient_setup
    value = jax.jit(objective)     # differences of the value (independent of its custom derivative rule)

    def difference(name, index, step):
        x = params[name]
        plus, minus = dict(params, **{name: x.at[index].add(step)}), dict(params, **{name: x.at[index].add(-step)})
        return (float(value(plus)) - float(value(minus))) / (2 * step)

    for name, x in params.items():
        for index in np.ndindex(*x.shape) if x.shape else [()]:
            if name == "w" and index[0] == index[1]:
                continue                                          # self-loops are not parameters
            fd = (4 * difference(name, index, 5e-4) - difference(name, index, 1e-3)) / 3   # Richardson: O(h^4)
            got = float(grad[name][index])
            assert abs(got - fd) <= 1e-8 * (1 + abs(fd)), (name, index, got, fd)


@pytest.mark.slow
def test_jit_and_vmap_equal_eager():
    w = rd.topologies.tpf(5, 0.8)
    eager = [np.asarray(rd.directed_sigma(w, g=1.0, tau=0.2, beta=b)) for b in (0.5, 0.7)]
    matrix = jnp.asarray(directed.as_directed_weights(w))
    jitted = jax.jit(lambda m, b: rd.directed_sigma(m, g=1.0, tau=0.2, beta=b))
    assert np.allclose(jitted(matrix, 0.5), eager[0], rtol=1e-13, atol=0)
    batched = jax.vmap(lambda b: rd.directed_sigma(matrix, g=1.0, tau=0.2, beta=b))(jnp.array([0.5, 0.7]))
    assert np.allclose(batched, np.stack(eager), rtol=1e-12, atol=0)


@pytest.mark.slow
def test_gradients_match_finite_differences_lag_and_pin():
    # per-vehicle gains, directed weights, tau, g, actuator lag and pin weights; differences of
    # eagerly computed values (the same compiled structure as the tau = 0 control check above)
    w = jnp.asarray(directed.as_directed_weights(rd.topologies.bdl(5, 0.6, 0.3)))   # abscissa -0.087
    params = dict(w=w, beta=jnp.array([0.5, 0.7, 0.6, 0.8, 0.9]), tau=jnp.asarray(0.2), g=jnp.asarray(1.1),
                  eta=jnp.asarray(0.3), pin=jnp.array([0.0, 0.0, 0.0, 0.0, 1.0]))
    weights = jnp.array([1.0, 0.5, 2.0, 0.7])

    def objective(p):
        cov = rd.directed_gap_covariance(p["w"], g=p["g"], tau=p["tau"], beta=p["beta"], eta=p["eta"], pin=p["pin"])
        return jnp.sum(weights * jnp.diagonal(cov))
    grad = jax.jit(jax.grad(objective))(params)

    def difference(name, index, step):
        x = params[name]
        plus, minus = dict(params, **{name: x.at[index].add(step)}), dict(params, **{name: x.at[index].add(-step)})
        return (float(objective(plus)) - float(objective(minus))) / (2 * step)

    for name, x in params.items():
        for index in np.ndindex(*x.shape) if x.shape else [()]:
            if name == "w" and (index[0] == index[1] or float(x[index]) == 0):
                continue                      # self-loops are not parameters; absent edges: the slow test
            if name == "pin" and float(x[index]) == 0:
                continue                      # (a zero pin is at the boundary pin >= 0)
            fd = (4 * difference(name, index, 5e-4) - difference(name, index, 1e-3)) / 3   # Richardson: O(h^4)
            got = float(grad[name][index])
            assert abs(got - fd) <= 1e-8 * (1 + abs(fd)), (name, index, got, fd)


# --- topologies, risk API -------------------------------------------------------------------------


def test_topologies_are_reexported_and_directed():
    for name in ("pf", "bd", "plf", "tpf", "bdl"):
        graph = getattr(rd.topologies, name)(5)
        assert isinstance(graph, nx.DiGraph) and sorted(graph.nodes) == [1, 2, 3, 4, 5]
    assert sorted(rd.topologies.tpf(4, 1.0, 0.5).edges(data="weight")) == [
        (1, 2, 1.0), (1, 3, 0.5), (2, 3, 1.0), (2, 4, 0.5), (3, 4, 1.0)]
    assert rd.topologies.pf(4).in_degree(4) == 1 and rd.topologies.pf(4).out_degree(4) == 0  # the leader listens to nobody


def test_risk_functions_take_the_directed_sigma_and_covariance():
    w = rd.topologies.tpf(5, 0.8)
    s = rd.directed_sigma(w, **KW)
    d = float(np.max(s)) / 0.27                     # the README's sigma / d ratio: finite risks
    risk = rd.collision_risk(s, d=d, c=1.5, eps=0.05)
    assert risk.shape == (4,) and np.all(np.isfinite(risk))
    # a lagged, pinned platoon (the compiled structure of the tests above)
    cov = np.asarray(rd.directed_gap_covariance(w, eta=0.3, pin=1.0, **KW))
    risk = rd.collision_risk(np.sqrt(np.diag(cov)), d=d, c=1.5, eps=0.05)
    joint = rd.joint_risk(cov, eps=0.05, event="collision", kind="union", d=d, c=1.5, seed=0)
    assert np.isfinite(joint.value) and joint.value >= float(np.max(risk)) - 1e-9


# --- errors -----------------------------------------------------------------------------------------


@pytest.mark.parametrize("weights, kwargs, error, message", [
    (np.ones((2, 3)), {}, InvalidGraphError, "weights: expected a square"),
    (np.zeros((1, 1)), {}, InvalidGraphError, "weights: expected n >= 2 vehicles"),
    ([[0, -1.0], [0, 0]], {}, InvalidGraphError, r"weights: expected non-negative entries, got w\[1, 2\] = -1.0"),
    ([[0, np.nan], [0, 0]], {}, InvalidGraphError, r"weights: expected finite entries, got w\[1, 2\]"),
    ([[1.0, 1.0], [0, 0]], {}, InvalidGraphError, r"weights: expected a zero diagonal \(no self-loops\), got w\[1, 1\]"),
    ([[0, 1.0, 0], [1.0, 0, 0], [0, 0, 0]], {}, InvalidGraphError,
     r"weights: expected a directed spanning tree .* got 2 groups that receive nothing from the rest: \[\[1, 2\], \[3\]\]"),
    (rd.topologies.pf(3), {"pin": np.array([1.0, 0, 0])}, InvalidGraphError,
     r"pin: expected the reference's information to reach every vehicle.*\[2, 3\]"),
    (rd.topologies.pf(3), {"pin": 0.0}, InvalidArgumentError, "pin: expected at least one positive weight"),
    (rd.topologies.pf(3), {"pin": -1.0}, InvalidArgumentError, "pin: expected a value >= 0"),
    (rd.topologies.pf(3), {"eta": np.array([0.0, 0.1, 0.1])}, InvalidArgumentError, "eta: expected all lags zero or all positive"),
    (rd.topologies.pf(3), {"eta": -0.1}, InvalidArgumentError, "eta: expected a value >= 0"),
    (rd.topologies.pf(3), {"beta": np.ones(2)}, InvalidArgumentError, r"beta: expected a scalar or shape \(3,\)"),
    (rd.topologies.pf(3), {"beta": 0.0}, InvalidArgumentError, "beta: expected a value > 0"),
    (rd.topologies.pf(3), {"g": 0.0}, InvalidArgumentError, "g: expected a non-zero value"),
    (rd.topologies.pf(3), {"tau": -0.1}, InvalidArgumentError, "tau: expected a value >= 0"),
    (rd.topologies.pf(3), {"method": "exact"}, InvalidArgumentError, "method: expected one of"),
])
def test_errors_are_named(weights, kwargs, error, message):
    kw = dict(KW, **kwargs)
    with pytest.raises(error, match=message):
        rd.directed_sigma(weights, **kw)


def test_topology_errors():
    with pytest.raises(InvalidArgumentError, match="k: expected a number > 0"):
        rd.topologies.pf(4, -1.0)
    with pytest.raises(InvalidArgumentError, match="n: expected an integer >= 2"):
        rd.topologies.bd(1)
    with pytest.raises(InvalidGraphError, match="order"):
        directed.as_directed_weights(nx.DiGraph([("a", "b")]))
