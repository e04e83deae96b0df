"""Tests of riskdesign.simulate (Euler-Maruyama Monte Carlo of eq: sys0).

Independent references: Theorem 2 assembled here from ``rd.mode_variance``
and NumPy ``eigh`` (continuous theory), the exact discrete-time Lyapunov
covariance (checked itself against the continuous theory as dt -> 0), a
plain NumPy loop of the recursion (deterministic part), and the Gaussian
stationary law for the time fractions.  Few shapes: every long run uses
n = 10, the same n_paths and t_end, so only three scans are compiled
(m = tau/dt = 0, 7 and 14).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.stats

import riskdesign as rd
from riskdesign.errors import DivergenceError, InvalidArgumentError, InvalidGraphError, InvalidTypeError

N = 10
N_PATHS = 256
T_END = 160.0
BURN_IN = 10.0
# 99 % simultaneously over every fixed-seed interval of this module (Bonferroni over the
# 5 configurations x 3 quantities x 9 gaps): a wrong simulator fails, a correct one passes
# for 99 % of the seeds (per-gap 99 % intervals failed for 1 seed in ~10)
LEVEL = 1 - 0.01 / (5 * 3 * (N - 1))


def laplacian_of(w):
    """L = diag(W 1) - W, built here independently of riskdesign.model.graph."""
    w = np.asarray(w, dtype=float)
    return np.diag(w.sum(axis=1)) - w


def theory_sigma(w, g, tau, beta):
    """Theorem 2 from the eigenpairs of L and the kernel's mode variance."""
    lam, q = np.linalg.eigh(laplacian_of(w))
    coef = (q[1:, :] - q[:-1, :])[:, 1:]
    var = np.asarray(rd.mode_variance(lam[1:], beta, tau))
    return abs(g) * np.sqrt(coef**2 @ var)


def example1_graph(r):
    """Example 1: n = 10, equal gains r on a seeded random connected graph."""
    unit = np.asarray(rd.topologies.random_connected(N, p=0.7, seed=0)) > 0
    return unit.astype(float) * r


def path_graph(k):
    w = np.zeros((N, N))
    idx = np.arange(N - 1)
    w[idx, idx + 1] = w[idx + 1, idx] = k
    return w


def complete_graph(k):
    return k * (np.ones((N, N)) - np.eye(N))


# name: (weights, g, tau, beta, dt)
CONFIGS = {
    "tau0_example1_r1.9": (example1_graph(1.9), 2.0, 0.0, 1 / 3, 0.01),
    "tau0.07_example1_r1.74": (example1_graph(1.74), 2.0, 0.07, 1 / 3, 0.01),
    # largest mode at margin 0.09 from the boundary of S; at dt = 0.005 the
    # time-step bias is up to 5.5 %, so this run is compared with the
    # exact discrete-time covariance (at dt = 0.01 the recursion is unstable)
    "near_boundary_r2.25": (example1_graph(2.25), 2.0, 0.07, 1 / 3, 0.005),
    "complete_k1.5": (complete_graph(1.5), 2.0, 0.07, 1 / 3, 0.01),
    "path_k4": (path_graph(4.0), 1.0, 0.07, 1.0, 0.01),
}


def thresholds(sig, d=1.0):
    """c, a, h that put the collision / detachment sets ~1.6 sigma from d."""
    s = float(np.median(sig))
    c = d / (d - 1.6 * s)
    h = 1.0 / (d - 1.6 * s)  # a = 2: D = (d + 1.6 s, inf)
    return c, 2.0, h


@pytest.fixture(scope="module")
def runs():
    out = {}
    for seed, (name, (w, g, tau, beta, dt)) in enumerate(CONFIGS.items()):
        disc = rd.discrete_stationary_sigma(w, g=g, tau=tau, beta=beta, dt=dt)
        c, a, h = thresholds(disc)
        res = rd.simulate(w, g=g, tau=tau, beta=beta, d=1.0, t_end=T_END, dt=dt, n_paths=N_PATHS,
                          seed=100 + seed, burn_in=BURN_IN, c=c, a=a, h=h)
        out[name] = (res, disc, theory_sigma(w, g, tau, beta))
    return out


# ---------------------------------------------------------------- validation


@pytest.mark.parametrize("name", list(CONFIGS))
def test_sigma_matches_exact_discrete_covariance(runs, name):
    res, disc, _ = runs[name]
    est = rd.empirical_sigma(res, level=LEVEL)
    assert np.all((est.lower <= disc) & (disc <= est.upper)), (est, disc)
    np.testing.assert_allclose(est.estimate, disc, rtol=0.02)


@pytest.mark.parametrize("name", [k for k in CONFIGS if not k.startswith("near")])
def test_sigma_matches_theorem2_within_2_percent(runs, name):
    """At dt = 0.01 the time-step bias is below 1 % for these points."""
    res, _, theory = runs[name]
    est = rd.empirical_sigma(res, level=LEVEL)
    np.testing.assert_allclose(est.estimate, theory, rtol=0.02)
    assert np.all((est.lower <= theory) & (theory <= est.upper)), (est, theory)


def test_near_boundary_bias_is_resolved_by_discrete_theory(runs):
    """The simulator sees the time-step bias: continuous theory is off by up to 5 %."""
    res, disc, theory = runs["near_boundary_r2.25"]
    bias = disc / theory - 1
    assert 0.03 < bias.max() < 0.08
    est = rd.empirical_sigma(res, level=LEVEL)
    assert np.any((theory < est.lower) | (theory > est.upper))


@pytest.mark.parametrize("name", list(CONFIGS))
def test_time_fractions_match_gaussian_law(runs, name):
    res, disc, _ = runs[name]
    p = res.params
    p_col = scipy.stats.norm.cdf((p["d"] / p["c"] - p["d"]) / disc)
    p_det = scipy.stats.norm.sf((p["a"] * p["d"] - 1 / p["h"] - p["d"]) / disc)
    col = rd.empirical_fraction(res, event="collision", level=LEVEL)
    det = rd.empirical_fraction(res, event="detachment", level=LEVEL)
    assert np.all((col.lower <= p_col) & (p_col <= col.upper)), (col, p_col)
    assert np.all((det.lower <= p_det) & (p_det <= det.upper)), (det, p_det)
    assert 0.01 < p_col.mean() < 0.15


@pytest.mark.parametrize("name", ["tau0.07_example1_r1.74", "path_k4"])
def test_gap_mean_is_d(runs, name):
    res, disc, _ = runs[name]
    assert np.all(np.abs(res.gap_mean - 1.0) < 0.05 * disc)


def test_discrete_sigma_converges_to_theorem2_at_order_one():
    w, g, tau, beta, _ = CONFIGS["tau0.07_example1_r1.74"]
    theory = theory_sigma(w, g, tau, beta)
    dts = [0.01, 0.005, 0.0025]
    bias = [np.max(np.abs(rd.discrete_stationary_sigma(w, g=g, tau=tau, beta=beta, dt=h) / theory - 1)) for h in dts]
    order = np.polyfit(np.log(dts), np.log(bias), 1)[0]
    assert 0.85 < order < 1.15
    assert bias[-1] < 2e-3


def test_discrete_sigma_tau0_closed_form():
    """Complete graph at tau = 0: per mode 1/(2 lambda^2 beta), lambda = k n."""
    k, beta = 0.5, 2.0
    sig = rd.discrete_stationary_sigma(complete_graph(k), g=1.0, tau=0.0, beta=beta, dt=1e-4)
    exact = math.sqrt(2 / (2 * (k * N) ** 2 * beta))  # ((e_{i+1}-e_i)^T q)^2 summed = 2
    np.testing.assert_allclose(sig, exact, rtol=2e-3)


def test_discrete_sigma_inf_for_unstable_step():
    w, g, tau, beta, _ = CONFIGS["near_boundary_r2.25"]
    assert np.all(np.isinf(rd.discrete_stationary_sigma(w, g=g, tau=tau, beta=beta, dt=0.01)))


def test_module_is_callable_and_exports():
    from riskdesign.simulation import monte_carlo as simulation

    assert rd.simulate is simulation.simulate
    assert rd.discrete_stationary_sigma is simulation.discrete_stationary_sigma
    assert rd.SimulationResult is simulation.SimulationResult


# -------------------------------------------------- deterministic / mechanics

SMALL = dict(g=1e-9, beta=0.5, d=1.0, n_paths=2, seed=3, save_every=1, burn_in=0.0)


def numpy_recursion(w, *, tau, dt, steps, beta, d, x_hist, v_hist):
    """Plain NumPy Euler-Maruyama without noise, delays taken literally."""
    lap = laplacian_of(w)
    m = int(round(tau / dt))
    n = lap.shape[0]
    dvec = d * np.arange(1, n + 1)
    xs, vs = list(x_hist), list(v_hist)  # index j <-> time (j - m) dt
    for k in range(steps):
        xd, vd = xs[k], vs[k]  # state at time (k - m) dt
        x, v = xs[-1], vs[-1]
        xs.append(x + dt * v)
        vs.append(v - dt * lap @ vd - dt * beta * lap @ (xd - dvec))
    return np.array(xs[m:])


# tau = 0 (no delay line), 0.07 (chunks are whole delay passes), 0.2 and 0.13 (chunks are
# parts of one pass: 5 of m = 20, and 1 of the prime m = 13)
@pytest.mark.parametrize("tau", [0.0, 0.07, 0.2, 0.13])
def test_delay_and_history_match_numpy_loop(tau):
    w = path_graph(1.0)[:4, :4]
    dt, steps = 0.01, 160
    m = int(round(tau / dt))
    times = -tau + dt * np.arange(m + 1)
    x0 = lambda t: np.arange(1, 5) * 1.0 + np.array([0.0, 0.3, -0.2, 0.1]) * (1 + t)  # noqa: E731
    v_hist = np.outer(np.cos(3 * times), [0.2, -0.1, 0.0, 0.4])
    res = rd.simulate(w, tau=tau, dt=dt, t_end=steps * dt, x0=x0, v0=v_hist, **SMALL)
    ref = numpy_recursion(w, tau=tau, dt=dt, steps=steps, beta=0.5, d=1.0,
                          x_hist=[x0(t) for t in times], v_hist=list(v_hist))
    np.testing.assert_allclose(res.gaps[0], np.diff(ref, axis=1), atol=1e-7)
    np.testing.assert_allclose(res.times, dt * np.arange(steps + 1))


def test_streaming_statistics_equal_saved_path():
    w = path_graph(1.0)[:4, :4]
    res = rd.simulate(w, g=1.0, tau=0.07, beta=0.5, d=1.0, t_end=1.6, dt=0.01, n_paths=2, seed=5,
                      save_every=1, burn_in=0.4, c=1.1, a=1.2, h=2.0)
    y = res.gaps[:, 40:-1]  # steps 40 .. n_steps-1 (the last state is not counted)
    np.testing.assert_allclose(res.gap_mean, y.mean(axis=(0, 1)), rtol=1e-10)
    np.testing.assert_allclose(res.gap_var, y.var(axis=(0, 1)), rtol=1e-9)
    np.testing.assert_allclose(res.collision_fraction, (y < 1 / 1.1).mean(axis=(0, 1)))
    np.testing.assert_allclose(res.detachment_fraction, (y > 1.2 - 1 / 2.0).mean(axis=(0, 1)))
    inside = res.gaps[:, :-1] < 1 / 1.1
    entries = (inside[:, 1:] & ~inside[:, :-1])[:, 39:]
    assert np.array_equal(res.collision_crossings, entries.sum(axis=(0, 1)))
    assert res.n_samples == 2 * 120


def test_offset_initial_condition_and_seed_reproducible():
    w = complete_graph(1.0)[:6, :6]
    x0 = np.arange(1, 7) * 1.0
    x0[5] -= 0.4  # gap between vehicles 6 and 5 starts at 0.6 (paper's figure)
    kw = dict(g=1.0, tau=0.05, beta=0.5, d=1.0, t_end=2.0, dt=0.01, n_paths=3, save_every=50, x0=x0)
    a = rd.simulate(w, seed=11, **kw)
    b = rd.simulate(w, seed=11, **kw)
    c = rd.simulate(w, seed=12, **kw)
    assert a.gaps[0, 0, 4] == pytest.approx(0.6)
    np.testing.assert_array_equal(a.gaps, b.gaps)
    assert not np.array_equal(a.gaps, c.gaps)
    assert a.seed == 11 and a.params["tau"] == 0.05 and a.params["delay_steps"] == 5
    assert a.gaps.shape == (3, 5, 5) and np.all(np.isfinite(a.gaps))


def test_streaming_only_has_no_saved_arrays():
    w = complete_graph(1.0)[:3, :3]
    res = rd.simulate(w, g=1.0, tau=0.0, beta=1.0, d=1.0, t_end=1.0, dt=0.01, n_paths=2, seed=0)
    assert res.times is None and res.gaps is None
    assert res.batch_sum.shape[1] == 2 and res.path_sum.shape == (2, 2)


# ------------------------------------------------------------------ errors

BASE = dict(g=1.0, tau=0.07, beta=0.5, d=1.0, t_end=1.0, dt=0.01, n_paths=2, seed=0)


def run_small(**over):
    kw = dict(BASE, **over)
    w = kw.pop("weights", complete_graph(1.0)[:3, :3])
    return rd.simulate(w, **kw)


@pytest.mark.parametrize(
    "over, error, match",
    [
        (dict(tau=0.075), InvalidArgumentError, r"tau: expected an integer multiple of dt = 0.01, got tau = 0.075"),
        (dict(dt=0.0), InvalidArgumentError, r"dt: expected a value > 0, got 0.0"),
        (dict(t_end=-1.0), InvalidArgumentError, r"t_end: expected a value > 0"),
        (dict(n_paths=2.5), InvalidTypeError, r"n_paths: expected an integer >= 1, got 2.5"),
        (dict(n_paths=0), InvalidArgumentError, r"n_paths: expected an integer >= 1, got 0"),
        (dict(seed="a"), InvalidTypeError, r"seed: expected a non-negative integer, got 'a'"),
        (dict(seed=-1), InvalidArgumentError, r"^seed: expected a non-negative integer, got -1$"),
        (dict(progress="yes"), InvalidTypeError, r"progress: expected True, False or None, got 'yes'"),
        (dict(max_seconds=0), InvalidArgumentError, r"max_seconds: expected a time > 0 or None, got 0"),
        (dict(save_every=0), InvalidArgumentError, r"save_every: expected an integer >= 1"),
        (dict(burn_in=1.0), InvalidArgumentError, r"burn_in: expected a time in \[0, t_end = 1.0\), got 1.0"),
        (dict(beta=-1.0), InvalidArgumentError, r"beta: expected a value > 0"),
        (dict(c=0.5), InvalidArgumentError, r"c: expected a value >= 1"),
        (dict(x0=np.zeros(2)), InvalidArgumentError, r"x0: expected a scalar, an \(n,\) = \(3,\) array"),
        (dict(v0=np.full(3, np.nan)), InvalidArgumentError, r"v0: expected finite initial values"),
        (dict(x0=lambda t: np.zeros(5)), InvalidArgumentError,
         r"x0: expected a callable returning a scalar or an \(3,\) array, got shape \(5,\)"),
        (dict(n_batches=0), InvalidArgumentError, r"n_batches: expected an integer >= 1, got 0"),
        (dict(weights=[[0, 1], [-1, 0]]), InvalidGraphError, r"weights: expected"),
        (dict(save_every=1, max_saved_bytes=100), InvalidArgumentError,
         r"save_every: expected a value keeping the saved gaps below max_saved_bytes = 100"),
    ],
)
def test_argument_errors(over, error, match):
    with pytest.raises(error, match=match):
        run_small(**over)


@pytest.mark.parametrize(
    "over, error, match",
    [
        (dict(t_final=2.0), InvalidTypeError, r"simulate: unexpected keyword argument\(s\) \['t_final'\] \(the run "
                                               r"options are \['t_end', 'dt', 'n_paths', 'seed'"),
        (dict(options=rd.SimulationOptions(t_end=1.0, dt=0.01, n_paths=2, seed=0)), InvalidArgumentError,
         r"simulate: expected the run options either as options= or as keywords, got both \(options and "
         r"\['dt', 'n_paths', 'seed', 't_end'\]\)"),
        (dict(check_stability="no"), InvalidTypeError, r"check_stability: expected True or False, got 'no'"),
        (dict(divergence_bound=-1.0), InvalidArgumentError, r"divergence_bound: expected a value > 0, got -1.0"),
        (dict(max_saved_bytes=0), InvalidArgumentError, r"max_saved_bytes: expected a value > 0, got 0.0"),
        (dict(max_seconds=float("nan")), InvalidArgumentError, r"max_seconds: expected a time > 0 or None, got nan"),
    ],
)
def test_run_option_errors(over, error, match):
    """The run keywords are one thin layer over SimulationOptions: its checks, named, before any work."""
    with pytest.raises(error, match=match):
        run_small(**over)


def test_options_object_and_keywords_are_the_same_run():
    """options=SimulationOptions(...) and the same fields as keywords give bitwise the same result."""
    w = complete_graph(1.0)[:3, :3]
    platoon = rd.Platoon(g=1.0, tau=0.07, d=1.0)
    opts = rd.SimulationOptions(t_end=2.0, dt=0.01, n_paths=4, seed=3, save_every=10)
    a = rd.simulate(w, platoon, beta=0.5, options=opts)
    b = rd.simulate(w, platoon, beta=0.5, t_end=2.0, dt=0.01, n_paths=4, seed=3, save_every=10)
    assert np.array_equal(a.gaps, b.gaps) and np.array_equal(a.path_sum, b.path_sum)
    assert a.seed == 3 and opts.burn_in == pytest.approx(0.2)
    with pytest.raises(InvalidTypeError, match=r"options: expected a SimulationOptions, got dict"):
        rd.simulate(w, platoon, beta=0.5, options=dict(t_end=2.0))
    with pytest.raises(InvalidTypeError, match=r"simulate: missing keyword argument\(s\) \['seed'\] \(or give "
                                              r"options=SimulationOptions\(...\)\)"):
        rd.simulate(w, platoon, beta=0.5, t_end=2.0, dt=0.01, n_paths=4)


def test_outside_S_refused_before_running_names_modes():
    # complete graph n = 3, k = 10: lambda = 30, lambda*tau = 2.1 > pi/2
    with pytest.raises(DivergenceError, match=r"unstable modes .*mode j=2: lambda_j\*tau=2\.1, beta\*tau=0\.035, margin=-0\.5"):
        run_small(weights=complete_graph(10.0)[:3, :3])


def test_divergence_detected_during_run():
    with pytest.raises(DivergenceError, match=r"simulate: diverged at t = .*unstable modes: mode j=2: lambda_j\*tau=2\.1"):
        run_small(weights=complete_graph(10.0)[:3, :3], check_stability=False, t_end=20.0)


def test_unstable_time_step_refused_and_detected():
    # tau = 0, lambda = 30: Euler-Maruyama needs lambda*dt < 2 roughly
    with pytest.raises(DivergenceError, match=r"dt: expected a step for which the Euler-Maruyama recursion is stable, got dt = 0.1"):
        run_small(weights=complete_graph(10.0)[:3, :3], tau=0.0, dt=0.1, t_end=5.0)
    with pytest.raises(DivergenceError, match=r"no mode lies outside S: the time step dt is too coarse"):
        run_small(weights=complete_graph(10.0)[:3, :3], tau=0.0, dt=0.1, t_end=200.0, check_stability=False)


def test_estimate_errors():
    res = run_small(t_end=2.0, burn_in=0.5)
    with pytest.raises(InvalidTypeError, match=r"result: expected a SimulationResult, got dict"):
        rd.empirical_sigma({})
    with pytest.raises(InvalidTypeError, match=r"result: expected a SimulationResult, got list"):
        rd.empirical_fraction([])
    with pytest.raises(InvalidArgumentError, match=r"burn_in: expected a time >= the simulation's burn_in = 0.5, got 0.1"):
        rd.empirical_sigma(res, burn_in=0.1)
    with pytest.raises(InvalidArgumentError, match=r"burn_in: expected at least 2 batches after it, got 0"):
        rd.empirical_sigma(res, burn_in=1.99)
    with pytest.raises(InvalidArgumentError, match=r"level: expected a value in \(0, 1\), got 1.5"):
        rd.empirical_sigma(res, level=1.5)
    with pytest.raises(InvalidArgumentError, match=r"event: expected one of \['collision', 'detachment'\], got 'crash'"):
        rd.empirical_fraction(res, event="crash")
    with pytest.raises(InvalidArgumentError, match=r"method: expected one of \['auto', 'paths', 'batches'\], got 'x'"):
        rd.empirical_sigma(res, method="x")
    with pytest.raises(InvalidArgumentError, match=r"burn_in: expected the simulation's burn_in = 0.5 with method='paths', got 1.0"):
        rd.empirical_sigma(res, burn_in=1.0, method="paths")
    with pytest.raises(InvalidArgumentError, match=r"method: expected at least 2 paths for method='paths', got 1"):
        rd.empirical_sigma(run_small(t_end=2.0, n_paths=1), method="paths")
    later = rd.empirical_sigma(res, burn_in=1.0)
    assert later.method == "batches" and later.n_replicates < rd.empirical_sigma(res).n_replicates
    assert rd.empirical_sigma(res, method="paths").n_replicates == 2


def test_paths_and_batches_agree(runs):
    res, disc, _ = runs["tau0.07_example1_r1.74"]
    by_path = rd.empirical_sigma(res)
    by_batch = rd.empirical_sigma(res, method="batches")
    assert by_path.method == "paths" and by_path.n_replicates == N_PATHS
    assert by_batch.n_replicates in (20, 21)
    np.testing.assert_allclose(by_path.estimate, by_batch.estimate, rtol=1e-12)
    width = lambda e: e.upper - e.lower  # noqa: E731
    assert np.all((width(by_batch) > 0.4 * width(by_path)) & (width(by_batch) < 2.5 * width(by_path)))


def test_discrete_sigma_errors():
    with pytest.raises(InvalidArgumentError, match=r"tau: expected an integer multiple of dt = 0.03"):
        rd.discrete_stationary_sigma(complete_graph(1.0), g=1.0, tau=0.07, beta=1.0, dt=0.03)
    with pytest.raises(InvalidArgumentError, match=r"dt: expected a value > 0, got -1.0"):
        rd.discrete_stationary_sigma(complete_graph(1.0), g=1.0, tau=0.07, beta=1.0, dt=-1.0)


def test_example1_config_validates_for_the_runner():
    import pathlib

    from riskdesign.app.config import load_config

    path = pathlib.Path(__file__).resolve().parents[1] / "configs" / "simulate_example1.yaml"
    cfg = load_config(path)
    assert cfg["experiment"] == "simulate" and cfg["simulation"]["r_delay"] == [1.0, 1.74, 1.84]
    from riskdesign.app.kinds.simulate import settings

    flat = settings(cfg)
    assert flat["tau"] == 0.07 and flat["validation"]["n_paths"] == 256
    assert np.array_equal(flat["unit_graph"] > 0, example1_graph(1.0) > 0)


# ------------------------------------------------------- NaN in, error out

NAN_CASES = [("g", "g: expected a finite value"), ("tau", "tau: expected a finite value"),
             ("beta", "beta: expected a finite value"), ("d", "d: expected a finite value"),
             ("t_end", "t_end: expected a finite value"), ("dt", "dt: expected a finite value"),
             ("c", "c: expected a finite value"), ("a", "a: expected a finite value"),
             ("h", "h: expected a finite value"), ("burn_in", r"burn_in: expected a time in \[0, t_end"),
             ("divergence_bound", "divergence_bound: expected a finite value"),
             ("max_saved_bytes", "max_saved_bytes: expected a finite value"),
             ("max_seconds", "max_seconds: expected a time > 0 or None, got nan"),
             ("x0", "x0: expected finite initial values, got nan"),
             ("v0", "v0: expected finite initial values, got nan")]


@pytest.mark.parametrize("name, match", NAN_CASES)
def test_nan_argument_is_a_named_error(name, match):
    """NaN anywhere never becomes a finite answer: a one-line error naming the argument, before any work."""
    with pytest.raises(rd.errors.RiskDesignError, match=match) as info:
        run_small(**{name: math.nan})
    assert "\n" not in str(info.value)


def test_nan_weight_is_a_named_error():
    w = complete_graph(1.0)[:3, :3]
    w[0, 1] = w[1, 0] = math.nan
    with pytest.raises(InvalidGraphError, match=r"weights: expected finite entries"):
        run_small(weights=w)


# ------------------------------------------- noise: a function of (seed, path)


def test_path_noise_does_not_depend_on_n_paths_tiles_or_saving():
    """Path p sees the same increments whatever n_paths, the tiling, the chunking or save_every."""
    w = complete_graph(1.0)[:4, :4]
    kw = dict(g=1.0, tau=0.05, beta=0.5, d=1.0, t_end=3.0, dt=0.01, seed=21, burn_in=0.5)
    small = rd.simulate(w, n_paths=5, save_every=10, **kw)
    large = rd.simulate(w, n_paths=9, n_batches=7, **kw)
    np.testing.assert_allclose(large.path_sumsq[:5], small.path_sumsq, rtol=1e-12)
    np.testing.assert_array_equal(large.path_collision[:5], small.path_collision)
    from riskdesign.simulation.monte_carlo import _memory_parts, _workers

    two_paths = sum(_memory_parts(4, 9, 5, 0, 2, large.params["chunk_steps"], None, _workers(5)).values())
    with rd.max_memory(two_paths + 1):  # forces tiles of 2 paths
        tiled = rd.simulate(w, n_paths=9, **kw)
    assert tiled.params["tile_paths"] == 2 and large.params["tile_paths"] == 10
    np.testing.assert_allclose(tiled.path_sum, large.path_sum, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(tiled.gap_var, large.gap_var, rtol=1e-12)


def test_chunk_steps_are_delay_passes_or_parts_of_one():
    from riskdesign.simulation.monte_carlo import _chunk_steps

    assert _chunk_steps(1000, 0) == 1000
    assert _chunk_steps(1000, 7) == 994  # whole passes
    assert _chunk_steps(100, 1000) == 100  # a part of one pass
    assert _chunk_steps(64, 1000) == 50
    assert _chunk_steps(8, 13) == 1  # prime m: single steps (8 x 1 >= 8)
    assert _chunk_steps(100, 10007) == 10007  # prime m, no useful divisor: one whole pass per chunk


# ---------------------------------------------- resources: memory and time

LONG_DELAY = dict(g=0.1, tau=10.0, beta=0.02, d=1.0, t_end=0.05, dt=1e-3, n_paths=4, seed=0)


def test_delay_line_memory_refused_with_the_knob_and_the_override():
    """tau/dt = 10^4 steps: the delay line, not only the saved gaps, counts against the memory limit."""
    w = complete_graph(0.02)[:3, :3]  # lambda tau = 0.6, beta tau = 0.2: inside S
    with rd.max_memory("500kB"):
        with pytest.raises(rd.errors.ResourceError,
                           match=r"^dt: the delay line of one path holds tau/dt = 10000 steps x 3 vehicles "
                                 r"\(≈.*\) > limit 500 kB; lower tau/dt \(raise dt or lower tau\), or n, or raise "
                                 r"the limit: RISKDESIGN_MAX_MEMORY=1GB \(environment\) or "
                                 r"riskdesign.max_memory\(\"1GB\"\) \(Python\)$"):
            rd.simulate(w, **LONG_DELAY)
    with rd.max_memory("unlimited"):
        res = rd.simulate(w, **LONG_DELAY)
    assert res.params["delay_steps"] == 10000 and np.all(np.isfinite(res.gap_var))


def test_saved_gaps_memory_refused_naming_save_every():
    with rd.max_memory("1MB"):
        with pytest.raises(rd.errors.ResourceError, match=r"^save_every: saving 101 times x 1000 paths x 2 gaps .*"
                                                          r"lower save_every \(or n_paths, t_end; save_every=None"):
            run_small(n_paths=1000, save_every=1)


def test_memory_plan_of_the_issue_case_fits_by_tiling():
    """tau = 10, dt = 1e-3, 10 000 paths, n = 10: 8 GB if all paths were held at once; tiles keep it bounded."""
    from riskdesign.simulation.monte_carlo import _memory_parts, _plan_run

    with rd.max_memory("2GB"):
        plan = _plan_run(10, 10_000, 10_000, 100_000, 10_000, None, 20)
        parts = _memory_parts(10, 10_000, 10_000, 0, plan.tile, plan.chunk, None, plan.workers)
        assert sum(parts.values()) <= 2e9 and plan.tile * plan.n_tiles >= 10_000
        assert 3 * 10_000 * 10 * 8 * 10_000 > 8e9  # what one tile of every path would have needed
    with rd.max_memory("1MB"), pytest.raises(rd.errors.ResourceError, match=r"^dt: the delay line"):
        _plan_run(10, 100, 10_000, 100_000, 10_000, None, 20)


def test_time_estimate_refuses_beyond_max_seconds_before_allocating():
    """The issue's simulate(t_end=1e5, n_paths=1e4): hours; refused at once when max_seconds is set."""
    w = example1_graph(1.74)
    kw = dict(g=2.0, tau=0.07, beta=1 / 3, d=1.0, t_end=1e5, dt=0.01, n_paths=10_000, seed=0)
    with pytest.raises(rd.errors.ResourceError, match=r"^simulate: the run is estimated at .* s \(10000 paths x "
                                                      r"10000000 steps x 10 vehicles\) > max_seconds = 600; lower "
                                                      r"n_paths or t_end, or raise dt, or raise max_seconds"):
        rd.simulate(w, max_seconds=600, **kw)
    from riskdesign.simulation.monte_carlo import _plan_run

    assert _plan_run(10, 10_000, 7, 10_000_000, 1_000_000, None, 20).seconds > 3600  # progress bar on


# ----------------------------------------------------------- progress bar


def test_progress_bar_shown_on_request_or_for_long_runs_only(capsys):
    run_small(progress=True)
    assert "simulate" in capsys.readouterr().err
    run_small(progress=False)
    run_small()  # estimated well below 2 s: no bar
    assert capsys.readouterr().err == ""
    from riskdesign.simulation.monte_carlo import _plan_run, _show_progress

    assert _show_progress(None, _plan_run(10, 10_000, 7, 1_000_000, 100_000, None, 20))


# -------------------------------------------------------------- Ctrl-C


def test_ctrl_c_stops_between_chunks_with_one_line(capsys):
    """A real SIGINT during a long run: KeyboardInterrupt raised by simulate itself, short traceback, handler restored."""
    import os
    import signal
    import threading
    import traceback

    # a plain Python program's Ctrl-C handling (simulate keeps a handler that a caller installed on purpose)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    timer = threading.Timer(1.0, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt, match=r"^simulate: interrupted at t = [0-9.e+]+ of t_end = 20000 "
                                                    r"\(0 of [12] tiles of paths finished\); no result returned$") as info:
            rd.simulate(example1_graph(1.74), g=2.0, tau=0.07, beta=1 / 3, d=1.0, t_end=2e4, dt=0.01,
                        n_paths=256, seed=0, progress=False)
    finally:
        timer.cancel()
        restored = signal.getsignal(signal.SIGINT)
        signal.signal(signal.SIGINT, previous)
    frames = traceback.extract_tb(info.tb)
    assert len(frames) <= 6 and not any("jax" in f.filename for f in frames)
    assert restored is signal.default_int_handler


def test_second_ctrl_c_interrupts_at_once():
    from riskdesign.simulation.monte_carlo import _Interrupt

    flag = _Interrupt()
    flag._handler(2, None)
    assert flag.pressed
    with pytest.raises(KeyboardInterrupt, match="second Ctrl-C"):
        flag._handler(2, None)


# ------------------------------------------- parts of one run: path_range and merge_simulations

PART_RUN = dict(g=1.0, tau=0.05, beta=0.5, d=1.0, t_end=4.0, dt=0.01, seed=8, burn_in=0.5, n_paths=600, c=1.2)


def test_parts_of_a_run_merge_into_the_whole_run():
    """Independent reference: the one-call run over all paths; parts split it at odd sizes and tile boundaries."""
    w = complete_graph(1.0)[:5, :5]
    whole = rd.simulate(w, **PART_RUN, save_every=50)
    parts = [rd.simulate(w, **PART_RUN, save_every=50, path_range=r) for r in [(0, 2), (2, 258), (258, 600)]]
    assert [p.params["n_paths"] for p in parts] == [2, 256, 342]
    merged = rd.merge_simulations(parts)
    # counts exactly; sums to rounding (the 2-path tile's matrix products round differently: ~4e-15 relative)
    for name in ("path_collision", "path_detachment", "collision_fraction", "detachment_fraction",
                 "collision_crossings", "detachment_crossings", "batch_count", "batch_collision", "batch_detachment"):
        np.testing.assert_array_equal(getattr(merged, name), getattr(whole, name), err_msg=name)
    for name in ("path_sum", "path_sumsq", "gaps", "gap_mean", "gap_var", "batch_sum", "batch_sumsq"):
        np.testing.assert_allclose(getattr(merged, name), getattr(whole, name), rtol=1e-13, atol=1e-12, err_msg=name)
    assert merged.n_samples == whole.n_samples and merged.params["path_range"] == (0, 600)
    est, ref = rd.empirical_sigma(merged), rd.empirical_sigma(whole)
    np.testing.assert_allclose(est.estimate, ref.estimate, rtol=1e-13)
    np.testing.assert_allclose(est.upper, ref.upper, rtol=1e-12)
    # a part is a run of its own paths: the same numbers as those paths of the whole run
    np.testing.assert_allclose(parts[1].path_sumsq, whole.path_sumsq[2:258], rtol=1e-13)
    assert rd.merge_simulations(parts[1:]).params["path_range"] == (2, 600)


def test_a_small_part_keeps_the_time_batches_of_its_run():
    """The chunks (and so the batches) follow the whole run's size, not the part's (a 2-path run alone differs)."""
    w = complete_graph(1.0)[:5, :5]
    run = {**PART_RUN, "t_end": 100.0, "burn_in": 5.0, "n_batches": 1}  # chunks limited by their time, not a batch
    alone = rd.simulate(w, **{**run, "n_paths": 2})
    part = rd.simulate(w, **run, path_range=(0, 2))
    assert part.params["chunk_steps"] == rd.simulate(w, **run, path_range=(0, 8)).params["chunk_steps"]
    assert alone.params["chunk_steps"] != part.params["chunk_steps"]  # so merging needs path_range, not n_paths


def test_result_round_trips_through_json():
    import json

    w = complete_graph(1.0)[:3, :3]
    res = rd.simulate(w, **{**PART_RUN, "n_paths": 4}, save_every=100)
    back = rd.SimulationResult.from_dict(json.loads(json.dumps(res.to_dict())))
    for name in ("gaps", "path_sum", "batch_sum", "gap_var", "times"):
        np.testing.assert_array_equal(getattr(back, name), getattr(res, name))
    assert back.params["path_range"] == (0, 4) and back.seed == res.seed
    np.testing.assert_array_equal(back.params["weights"], w)


@pytest.mark.parametrize("path_range, match", [
    ((1, 4), r"path_range: expected \(first, stop\) with an even first .* got \(1, 4\)"),
    ((0, 601), r"stop <= n_paths = 600"),
    ((4, 4), r"got \(4, 4\)"),
    ((-2, 4), r"path_range\[0\]: expected an integer >= 0"),
    (3, r"path_range: expected \(first, stop\) or None, got 3"),
])
def test_bad_path_range_is_named(path_range, match):
    with pytest.raises(rd.errors.RiskDesignError, match=match):
        rd.simulate(complete_graph(1.0)[:3, :3], **PART_RUN, path_range=path_range)


def test_merge_refuses_parts_of_other_runs():
    w = complete_graph(1.0)[:3, :3]
    a = rd.simulate(w, **PART_RUN, path_range=(0, 2))
    b = rd.simulate(w, **PART_RUN, path_range=(2, 4))
    with pytest.raises(InvalidArgumentError, match=r"parts\[1\]: a part of another run \(seed 9 != 8\)"):
        rd.merge_simulations([a, rd.simulate(w, **{**PART_RUN, "seed": 9}, path_range=(2, 4))])
    with pytest.raises(InvalidArgumentError, match=r"parts\[1\]: a part of another run \(params\['g'\] differs"):
        rd.merge_simulations([a, rd.simulate(w, **{**PART_RUN, "g": 2.0}, path_range=(2, 4))])
    with pytest.raises(InvalidArgumentError, match=r"parts\[1\]: path_range \(0, 2\) does not continue"):
        rd.merge_simulations([b, a])
    with pytest.raises(InvalidArgumentError, match=r"parts: expected at least one"):
        rd.merge_simulations([])
    with pytest.raises(InvalidTypeError, match=r"parts\[0\]: expected a SimulationResult, got int"):
        rd.merge_simulations([1])
