"""Tests of riskdesign.design.directed: design of directed platoons through the delay engine.

Independent references:

* SciPy's L-BFGS-B on the same bound-constrained problem, with values and
  gradients built here from ``jax.value_and_grad`` of ``rd.directed_sigma``
  (a different optimiser, its own objective code);
* the first-order (KKT) condition re-evaluated with that gradient;
* the rightmost roots (``rd.delay_rightmost_roots``) and a recomputation of
  sigma at the returned design.

Speed: one platoon structure (n = 4, no lag) is compiled for the default
tests (~30 s on the shared machine); other objectives/structures are slow.
"""

from __future__ import annotations

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize

import riskdesign as rd
from riskdesign.design.directed import DirectedDesign, directed_objective, is_directed_request, optimize_directed
from riskdesign.errors import InvalidArgumentError, InvalidGraphError, RiskDesignWarning
from riskdesign.model import directed

N, G, TAU = 4, 1.0, 0.2
K_MAX, BETA_BOUNDS = 4.0, (0.05, 2.0)


def scipy_design(mask, w_start, beta_start, objective, p=16.0, eta=0.0):
    """L-BFGS-B on (weights on mask, per-vehicle beta) with jax.value_and_grad of rd.directed_sigma."""
    m = int(mask.sum())

    def fun(x):
        k = jnp.zeros((N, N)).at[np.nonzero(mask)].set(x[:m])
        s = rd.directed_sigma(k, g=G, tau=TAU, beta=x[m:], eta=eta)
        if objective == "sum_var":
            return jnp.sum(s**2)
        return jnp.sum(s**p) ** (1.0 / p)
    value_grad = jax.jit(jax.value_and_grad(fun))

    def wrapped(x):
        v, g = value_grad(jnp.asarray(x))
        v = float(v)
        return (v, np.asarray(g)) if np.isfinite(v) else (1e10, np.zeros_like(x))
    x0 = np.concatenate([w_start[mask], beta_start])
    bounds = [(0.0, K_MAX)] * m + [BETA_BOUNDS] * N
    res = scipy.optimize.minimize(wrapped, x0, jac=True, method="L-BFGS-B", bounds=bounds,
                                  options=dict(maxiter=500, ftol=1e-15, gtol=1e-10))
    return res, wrapped, bounds


@pytest.fixture(scope="module")
def pf_sum_var():
    w0 = np.asarray(directed.as_directed_weights(rd.topologies.pf(N, 1.0)))
    beta0 = np.full(N, 0.5)
    res = optimize_directed(w0, g=G, tau=TAU, beta0=beta0, objective="sum_var", k_max=K_MAX,
                            beta_bounds=BETA_BOUNDS)
    return w0, beta0, res


@pytest.mark.slow  # > 30 s (compiles per structure); CI job 4 runs it
def test_design_equals_scipy_lbfgsb_and_satisfies_kkt(pf_sum_var):
    w0, beta0, res = pf_sum_var
    mask = w0 > 0
    ref, wrapped, bounds = scipy_design(mask, w0, beta0, "sum_var")
    assert ref.success, ref.message
    assert res.converged and res.message == "kkt"
    # same optimum value (never worse than the independent optimiser beyond its own tolerance)
    assert res.value <= ref.fun * (1 + 1e-7), (res.value, ref.fun)
    assert abs(res.value - ref.fun) <= 1e-6 * ref.fun
    # first-order condition with the independent gradient: projected gradient ~ 0
    x = np.concatenate([res.weights[mask], res.beta])
    value, grad = wrapped(x)
    assert abs(value - res.value) <= 1e-10 * value
    lo, hi = np.array(bounds).T
    projected = np.clip(x - grad, lo, hi) - x
    assert np.max(np.abs(projected)) <= 1e-4 * (1 + value)


def test_design_is_stable_no_worse_than_start_and_uniform(pf_sum_var):
    w0, beta0, res = pf_sum_var
    assert res.stable and res.abscissa < 0
    ss = rd.to_statespace(res.weights, g=G, tau=TAU, beta=res.beta)
    assert float(np.max(rd.delay_rightmost_roots(ss.A0, ss.A1, TAU, k=2).real)) == pytest.approx(res.abscissa)
    sigma = np.asarray(rd.directed_sigma(res.weights, g=G, tau=TAU, beta=res.beta))
    assert np.allclose(sigma, res.sigma, rtol=1e-12, atol=0)
    assert res.value == pytest.approx(float(np.sum(sigma**2)), rel=1e-12)
    assert res.value <= res.uniform_value <= res.start_value
    assert np.all(res.weights[w0 == 0] == 0)                   # only allowed (here: the start's) links
    assert np.all((res.weights >= 0) & (res.weights <= K_MAX))
    assert np.all((res.beta >= BETA_BOUNDS[0]) & (res.beta <= BETA_BOUNDS[1]))


def test_not_converged_warns_and_is_still_no_worse():
    w0 = rd.topologies.pf(N, 1.0)
    with pytest.warns(RiskDesignWarning, match="optimize_directed: not converged"):
        res = optimize_directed(w0, g=G, tau=TAU, beta0=np.full(N, 0.5), objective="sum_var", k_max=K_MAX,
                                beta_bounds=BETA_BOUNDS, max_iter=2, uniform_grid=0)
    assert not res.converged and res.message == "max_iter" and res.kkt > 1e-6
    assert res.stable and res.value <= res.start_value


def test_objective_function_is_the_documented_surrogate():
    w = rd.topologies.tpf(N, 0.8)
    s = np.asarray(rd.directed_sigma(w, g=G, tau=TAU, beta=0.5))
    v = float(directed_objective(w, 0.5, g=G, tau=TAU, objective="max_sigma", p=16.0))
    assert v == pytest.approx(float(np.sum(s**16) ** (1 / 16)), rel=1e-12)
    assert np.max(s) <= v <= (N - 1) ** (1 / 16) * np.max(s)


@pytest.mark.slow
@pytest.mark.parametrize("objective, eta", [("max_sigma", 0.0), ("sum_var", 0.2)])
def test_directed_mask_design_equals_scipy(objective, eta):
    # allowed: two-predecessor links (directed), start predecessor following
    allowed = np.asarray(directed.as_directed_weights(rd.topologies.tpf(N, 1.0))) > 0
    w0 = np.asarray(directed.as_directed_weights(rd.topologies.pf(N, 1.0)))
    beta0 = np.full(N, 0.5)
    res = optimize_directed(w0, g=G, tau=TAU, beta0=beta0, allowed=allowed, objective=objective, eta=eta,
                            k_max=K_MAX, beta_bounds=BETA_BOUNDS, max_iter=400)
    ref, _, _ = scipy_design(allowed, np.where(allowed, np.maximum(w0, 0.5), 0.0), beta0, objective, eta=eta)
    assert res.converged and res.stable
    assert res.surrogate <= ref.fun * (1 + 1e-6), (res.surrogate, ref.fun)


@pytest.mark.parametrize("kwargs, error, message", [
    (dict(objective="mean"), InvalidArgumentError, "objective: expected one of"),
    (dict(p=1.0), InvalidArgumentError, r"p: expected a value in \[2, 128\]"),
    (dict(gtol=0.0), InvalidArgumentError, "gtol: expected a value > 0"),
    (dict(max_iter=-1), InvalidArgumentError, "max_iter: expected an integer >= 0"),
    (dict(per_vehicle_beta="yes"), InvalidArgumentError, "per_vehicle_beta: expected True or False"),
    (dict(per_vehicle_beta=False, beta0=np.array([0.5, 0.6, 0.5, 0.5])), InvalidArgumentError,
     "beta0: expected a common gain"),
    (dict(allowed=np.eye(N)), InvalidGraphError, "allowed: expected to contain the start's links"),
    (dict(allowed=np.ones((3, 3))), InvalidGraphError, r"allowed: expected an \(4, 4\) mask"),
    (dict(beta_bounds=(0.1,)), InvalidArgumentError, r"beta_bounds: expected \(low, high\)"),
    (dict(beta_bounds=(1.0, 0.5)), InvalidArgumentError, "beta_bounds: expected low < high"),
    (dict(beta_bounds=(0.6, 1.0)), InvalidArgumentError, "beta_bounds: expected to contain beta0"),
    (dict(k_max=0.5), InvalidArgumentError, "k_max: expected at least the largest start weight"),
    (dict(beta0=-1.0), InvalidArgumentError, "beta: expected a value > 0"),
])
def test_errors_are_named(kwargs, error, message):
    kw = dict(g=G, tau=TAU, beta0=0.5, **kwargs) if "beta0" not in kwargs else dict(g=G, tau=TAU, **kwargs)
    with pytest.raises(error, match=message):
        optimize_directed(rd.topologies.pf(N, 1.0), **kw)


def test_unstable_start_is_an_error():
    with pytest.raises(InvalidArgumentError, match="weights0: expected a start in the stability region"):
        optimize_directed(rd.topologies.pf(N, 20.0), g=G, tau=TAU, beta0=0.5)


# --- rd.optimize dispatches directed requests to the engine design ------------------------------------------

def test_optimize_dispatch_equals_scipy_and_is_certified(pf_sum_var):
    w0, beta0, direct = pf_sum_var
    res = rd.optimize(rd.topologies.pf(N, 1.0), g=G, tau=TAU, beta0=beta0, objective="sum_var",
                      constraints=rd.DesignConstraints(k_max=K_MAX, beta_min=BETA_BOUNDS[0], beta_max=BETA_BOUNDS[1]))
    assert isinstance(res, DirectedDesign)
    assert res.converged and res.stop_reason == "converged" and res.kkt_residual <= 1e-8
    assert res.beta.shape == (N,) and res.sigma.shape == (N - 1,)
    # the same problem as the direct call, and the independent L-BFGS-B optimum
    ref, _, _ = scipy_design(w0 > 0, w0, beta0, "sum_var")
    assert abs(res.objective - ref.fun) <= 1e-6 * ref.fun
    assert res.objective == pytest.approx(direct.value, rel=1e-9)   # tighter default tol here (1e-8 vs 1e-6)
    # stability certified independently by the full-system rightmost roots
    ss = rd.to_statespace(res.weights, g=G, tau=TAU, beta=res.beta)
    assert res.stable and bool(rd.delay_is_stable(ss.A0, ss.A1, TAU))
    assert res.n_edges == res.n_allowed == N - 1 and res.settings["allowed_edges"] == [[1, 2], [2, 3], [3, 4]]
    graph = res.to_networkx()
    assert graph.is_directed() and sorted(graph.edges) == [(1, 2), (2, 3), (3, 4)]
    assert res.summary()["stable"] is True


def test_unequal_weights_on_two_way_links_warn_that_the_design_is_directed():
    """A path start whose two directions have different weights (not symmetrised) is a directed request: warned.

    Predecessor following (one-way links) and a DiGraph ask for it explicitly and do not warn.
    """
    w = rd.topologies.path(3, 1.0) * np.array([[0.0, 1.0, 0.0], [2.0, 0.0, 1.0], [0.0, 1.5, 0.0]])
    with pytest.warns(RiskDesignWarning, match=r"weights0 is not symmetric .* differ by up to 1\b.* "
                                               r"\(weights0 \+ weights0.T\) / 2"):
        res = rd.optimize(w, g=G, tau=TAU, beta0=0.5, objective="sum_var", options=rd.DesignOptions(max_iter=2))
    assert isinstance(res, DirectedDesign)
    with warnings.catch_warnings():
        warnings.filterwarnings("error", message=".*not symmetric.*")
        warnings.filterwarnings("ignore", message="(?!.*not symmetric).*")
        rd.optimize(rd.topologies.pf(3, 1.0), g=G, tau=TAU, beta0=0.5, objective="sum_var",
                    options=rd.DesignOptions(max_iter=2))


@pytest.mark.slow  # > 30 s (compiles per structure); CI job 4 runs it
def test_optimize_max_collision_reports_risks(pf_sum_var):
    w0, beta0, _ = pf_sum_var
    collision = rd.Collision(c=1.5, eps=0.05)
    res = rd.optimize(w0, g=G, tau=TAU, d=5.0, beta0=beta0, objective="max_collision", collision=collision,
                      constraints=rd.DesignConstraints(k_max=K_MAX, beta_min=BETA_BOUNDS[0], beta_max=BETA_BOUNDS[1]),
                      options=rd.DesignOptions(tol=1e-5))
    expected = np.asarray(rd.collision_risk(res.sigma, d=5.0, c=1.5, eps=0.05))
    assert np.allclose(res.collision_risk, expected, rtol=1e-12)
    assert res.objective == pytest.approx(float(np.max(expected)), rel=1e-12)
    assert res.detachment_risk is None and res.stable


@pytest.mark.parametrize("weights0, allowed, beta0, directed_", [
    (rd.topologies.pf(4, 1.0), None, 0.5, True),                        # DiGraph
    (rd.topologies.path(4, 1.0), None, 0.5, False),                     # undirected Graph
    (np.asarray(rd.topologies.path(4, 1.0)), None, 0.5, False),         # symmetric matrix
    (np.asarray(rd.topologies.path(4, 1.0)), np.triu(np.ones((4, 4)), 1), 0.5, True),   # directed mask
    (np.triu(np.ones((4, 4)), 1), None, 0.5, True),                     # non-symmetric weights
    (rd.topologies.path(4, 1.0), None, np.full(4, 0.5), True),          # per-vehicle gains
    (rd.topologies.path(4, 1.0), np.ones((4, 4)), 2.0, False),
    (np.asarray(rd.topologies.path(4, 1.0)) * (1 + 1e-14 * np.triu(np.ones((4, 4)))), None, 0.5, False),  # round-off
])
def test_directed_request_detection(weights0, allowed, beta0, directed_):
    assert is_directed_request(weights0, allowed, beta0) is directed_


@pytest.mark.parametrize("kwargs, message", [
    (dict(objective="mean_sigma"), "objective: expected one of"),
    (dict(objective="max_collision"), "collision: expected a riskdesign.Collision"),
    (dict(objective="max_detachment"), "detachment: expected a riskdesign.Detachment"),
    (dict(constraints=rd.DesignConstraints(xi_max=3.0)), r"constraints.xi_max: not supported for a directed"),
    (dict(constraints=rd.DesignConstraints(fix_beta=True), beta0=np.array([0.5, 0.6, 0.5, 0.5])),
     "constraints.fix_beta: expected one common beta0"),
    (dict(constraints="tight"), "constraints: expected a riskdesign.DesignConstraints"),
    (dict(tau=(0.1, 0.2)), "tau"),
])
def test_optimize_directed_errors_are_named(kwargs, message):
    kw = dict(g=G, tau=TAU, beta0=0.5)
    kw.update(kwargs)
    with pytest.raises(InvalidArgumentError, match=message):
        rd.optimize(rd.topologies.pf(N, 1.0), **kw)
