"""Strength tests of riskdesign/simulation/monte_carlo.py (issue 16: mutation testing, tools/mutation.sh).

References written out here, independent of riskdesign: the Euler-Maruyama recursion of one mode
stepped as scalars (its stationary variance is g^2 dt times the sum of the squared impulse response),
the path graph's Laplacian eigenvectors in closed form, and the replicate formulas of the docstring
(weighted mean, t-interval with scipy's quantile) on hand-made replicate sums.
"""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest
import scipy.stats

import riskdesign as rd
from riskdesign.errors import InvalidArgumentError
from riskdesign.simulation.monte_carlo import SimulationResult


def exact(message: str) -> str:
    return "^" + re.escape(message) + "$"


def em_mode_variance(lam, beta, dt, m, g, steps=20000):
    """Stationary Var(z) of z' = w, w' = -lam (w + beta z)(t - m dt) + g xi under Euler-Maruyama, by the
    impulse response: a unit kick in w at step 0, stepped as scalars (no matrix)."""
    z, w = 0.0, 1.0
    u = [0.0] * (m + 1)          # u_{k-m}, ..., u_k with u = w + beta z (delay line)
    total = 0.0
    for _ in range(steps):
        u = u[1:] + [w + beta * z]
        z, w = z + dt * w, w - dt * lam * u[0]
        total += z * z
    return g * g * dt * total


PATH3 = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 1.0], [0.0, 1.0, 0.0]])


@pytest.mark.parametrize(("tau", "dt", "beta"), [(0.0, 0.05, 1.0), (0.1, 0.05, 1.0), (0.15, 0.05, 0.7)])
def test_discrete_sigma_path3_against_scalar_recursion(tau, dt, beta):
    # path of 3: lambda = 1, 3; q2 = (1, 0, -1)/sqrt 2, q3 = (1, -2, 1)/sqrt 6, so for both gaps
    # c^2 = 1/2 (mode 2) and 3/2 (mode 3)
    g = 1.3
    m = round(tau / dt)
    v1, v3 = em_mode_variance(1.0, beta, dt, m, g), em_mode_variance(3.0, beta, dt, m, g)
    expected = math.sqrt(v1 / 2 + 3 * v3 / 2)
    got = rd.discrete_stationary_sigma(PATH3, g=g, tau=tau, beta=beta, dt=dt)
    np.testing.assert_allclose(got, [expected, expected], rtol=1e-9)


def test_discrete_sigma_weighted_two_vehicles():
    # n = 2, weight k: lambda_2 = 2k, q2 = (1, -1)/sqrt 2, c^2 = 2
    k, g, beta, dt, tau = 0.8, 0.5, 1.5, 0.02, 0.06
    expected = math.sqrt(2 * em_mode_variance(2 * k, beta, dt, 3, g))
    got = rd.discrete_stationary_sigma(np.array([[0.0, k], [k, 0.0]]), g=g, tau=tau, beta=beta, dt=dt)
    np.testing.assert_allclose(got, [expected], rtol=1e-9)


def test_discrete_sigma_unstable_recursion_is_inf_for_every_gap():
    # m = 0: A = [[1, dt], [-dt lam beta, 1 - dt lam]] has det = 1 - dt lam + dt^2 lam beta > 1 when dt beta > 1
    got = rd.discrete_stationary_sigma(PATH3, g=1.0, tau=0.0, beta=2.0, dt=0.6)
    assert got.shape == (2,) and np.all(np.isinf(got))
    # only mode 3 (lambda = 3) unstable: det = 1 - 3 dt + 3 dt^2 beta > 1 iff dt beta > 1, so use the trace:
    # dt = 0.7, beta = 1: mode 1 det = 1.19 > 1 too -- a case with mode 2 stable and mode 3 unstable:
    # beta = 0.1, dt = 1.0: mode 1 eigenvalues of [[1, 1], [-0.1, 0]] (|.| < 1), mode 3 of [[1, 1], [-0.3, -2]]
    a3 = np.array([[1.0, 1.0], [-0.3, -2.0]])
    assert np.max(np.abs(np.linalg.eigvals(a3))) > 1 > np.max(np.abs(np.linalg.eigvals([[1.0, 1.0], [-0.1, 0.0]])))
    got = rd.discrete_stationary_sigma(PATH3, g=1.0, tau=0.0, beta=0.1, dt=1.0)
    assert np.all(np.isinf(got))


def test_discrete_sigma_spectral_radius_exactly_one_is_unstable():
    # path of 3, mode lambda = 3, m = 0, dt = 1, beta = 2/3: A = [[1, 1], [-2, -2]] (exact in float),
    # eigenvalues 0 and -1: spectral radius exactly 1, not asymptotically stable -> inf
    a = np.array([[1.0, 1.0], [-2.0, -2.0]])
    assert np.max(np.abs(np.linalg.eigvals(a))) == 1.0
    got = rd.discrete_stationary_sigma(PATH3, g=1.0, tau=0.0, beta=2.0 / 3.0, dt=1.0)
    assert got.shape == (2,) and np.all(np.isinf(got))


def test_discrete_sigma_marginal_recursion_is_inf():
    # n = 2, k = 1/2: lambda = 1; m = 0, dt = 1, beta = 1: A = [[1, 1], [-1, 0]], eigenvalues exp(+-i pi/3)
    # (radius 1 exactly; 0.9999999999999999 in float: solve_discrete_lyapunov raised LinAlgError before)
    w = np.array([[0.0, 0.5], [0.5, 0.0]])
    got = rd.discrete_stationary_sigma(w, g=1.0, tau=0.0, beta=1.0, dt=1.0)
    assert np.all(np.isinf(got))


def test_delay_steps_tolerance_both_sides():
    w = np.array([[0.0, 1.0], [1.0, 0.0]])
    kw = dict(g=1.0, beta=1.0)
    # tau/dt = 10 within 1e-9 relative: accepted as m = 10
    ref = rd.discrete_stationary_sigma(w, tau=0.1, dt=0.01, **kw)
    np.testing.assert_allclose(ref, [math.sqrt(2 * em_mode_variance(2.0, 1.0, 0.01, 10, 1.0))], rtol=1e-9)
    ok = rd.discrete_stationary_sigma(w, tau=0.1 * (1 + 5e-10), dt=0.01, **kw)
    np.testing.assert_allclose(ok, ref, rtol=1e-12)
    tau = 0.1 * (1 + 3e-9)
    with pytest.raises(InvalidArgumentError, match=exact(
            f"tau: expected an integer multiple of dt = 0.01, got tau = {tau!r} (tau/dt = {tau / 0.01!r})")):
        rd.discrete_stationary_sigma(w, tau=tau, dt=0.01, **kw)
    # below one step the tolerance is absolute (1e-9 of a step)
    rd.discrete_stationary_sigma(w, tau=2.5e-10, dt=0.5, **kw)
    with pytest.raises(InvalidArgumentError, match=exact(
            "tau: expected an integer multiple of dt = 0.5, got tau = 1e-09 (tau/dt = 2e-09)")):
        rd.discrete_stationary_sigma(w, tau=1e-9, dt=0.5, **kw)
    # exactly at the tolerance (|tau/dt - m| = 1e-9 * max(1, tau/dt), exact in float): accepted
    w2 = np.array([[0.0, 1.0], [1.0, 0.0]])
    got = rd.discrete_stationary_sigma(w2, g=1.0, tau=1e-9, beta=0.25, dt=1.0)
    np.testing.assert_allclose(got, [math.sqrt(2 * em_mode_variance(2.0, 0.25, 1.0, 0, 1.0))], rtol=1e-9)
    with pytest.raises(InvalidArgumentError, match=exact(
            "tau: expected an integer multiple of dt = 0.02, got tau = 0.05 (tau/dt = 2.5)")):
        rd.discrete_stationary_sigma(w, tau=0.05, dt=0.02, **kw)


# ----------------------------------------------------------------- estimates from replicates
def fake_result(*, n_paths, burn_in, path_sum, path_sumsq, path_col, n_samples,
                batch_start, batch_count, batch_sum, batch_sumsq, batch_col):
    k = path_sum.shape[1]
    z = np.zeros(k)
    return SimulationResult(
        times=None, gaps=None, gap_mean=z, gap_var=z, collision_fraction=z, detachment_fraction=z,
        collision_crossings=z, detachment_crossings=z, batch_start=np.asarray(batch_start, float),
        batch_stop=np.asarray(batch_start, float) + 1.0, batch_count=np.asarray(batch_count, float),
        batch_sum=batch_sum, batch_sumsq=batch_sumsq, batch_collision=batch_col, batch_detachment=batch_col / 2,
        path_sum=path_sum, path_sumsq=path_sumsq, path_collision=path_col, path_detachment=path_col / 2,
        n_samples=n_samples, seed=0, params={"burn_in": burn_in, "n_paths": n_paths})


def reference_interval(values, counts, level):
    """Docstring: weighted mean of the replicate values and the t half-width of its standard error."""
    r = len(counts)
    wts = counts / counts.sum()
    mean = np.sum(wts[:, None] * values, axis=0)
    var = np.sum(wts[:, None] ** 2 * (values - mean) ** 2, axis=0) * r / (r - 1)
    return mean, scipy.stats.t.ppf(0.5 + level / 2, r - 1) * np.sqrt(var)


def make(n_paths=24, n_batches=6, seed=3):
    rng = np.random.default_rng(seed)
    per_path = 50.0
    y = rng.normal(0.1, [0.8, 1.3], size=(n_paths, int(per_path), 2))
    counts_b = rng.integers(20, 90, size=n_batches).astype(float)
    yb = [rng.normal(-0.2, [0.5, 2.0], size=(int(c), 2)) for c in counts_b]
    return fake_result(
        n_paths=n_paths, burn_in=10.0, path_sum=y.sum(axis=1), path_sumsq=(y ** 2).sum(axis=1),
        path_col=(y < -0.5).sum(axis=1).astype(float), n_samples=int(n_paths * per_path),
        batch_start=10.0 + np.arange(n_batches), batch_count=counts_b,
        batch_sum=np.array([b.sum(axis=0) for b in yb]), batch_sumsq=np.array([(b ** 2).sum(axis=0) for b in yb]),
        batch_col=np.array([(b < -0.5).sum(axis=0) for b in yb], dtype=float))


def reference_sigma(counts, sums, sumsq, level):
    mu = sums.sum(axis=0) / counts.sum()
    mean, half = reference_interval(sumsq / counts[:, None] - mu ** 2, counts, level)
    return np.sqrt(np.maximum(mean, 0)), np.sqrt(np.maximum(mean - half, 0)), np.sqrt(np.maximum(mean + half, 0))


@pytest.mark.parametrize("level", [0.99, 0.5])
def test_empirical_sigma_paths_and_batches(level):
    res = make()
    counts = np.full(24, res.n_samples / 24)
    est = rd.empirical_sigma(res, level=level)
    assert est.method == "paths" and est.n_replicates == 24 and est.level == level
    for got, want in zip((est.estimate, est.lower, est.upper),
                         reference_sigma(counts, res.path_sum, res.path_sumsq, level)):
        np.testing.assert_allclose(got, want, rtol=1e-12)
    est = rd.empirical_sigma(res, level=level, method="batches")
    assert est.method == "batches" and est.n_replicates == 6
    for got, want in zip((est.estimate, est.lower, est.upper),
                         reference_sigma(res.batch_count, res.batch_sum, res.batch_sumsq, level)):
        np.testing.assert_allclose(got, want, rtol=1e-12)
    # a later burn-in keeps the batches starting at or after it (starts 10, ..., 15)
    est = rd.empirical_sigma(res, level=level, burn_in=12.0)
    keep = slice(2, None)
    assert est.method == "batches" and est.n_replicates == 4
    for got, want in zip((est.estimate, est.lower, est.upper),
                         reference_sigma(res.batch_count[keep], res.batch_sum[keep], res.batch_sumsq[keep], level)):
        np.testing.assert_allclose(got, want, rtol=1e-12)


def test_empirical_sigma_clips_a_negative_variance_at_zero():
    # replicate variances near 0 and a wide interval: the lower end is clipped at 0
    res = make(n_paths=24)
    tiny = dataclasses.replace(res, path_sumsq=res.path_sum ** 2 / 50.0 + 1e-6 * np.arange(24)[:, None])
    est = rd.empirical_sigma(tiny, level=0.999)
    e, lo, hi = reference_sigma(np.full(24, 50.0), tiny.path_sum, tiny.path_sumsq, 0.999)
    np.testing.assert_allclose(est.estimate, e, rtol=1e-9)
    np.testing.assert_allclose(est.upper, hi, rtol=1e-9)
    np.testing.assert_array_equal(est.lower, lo)


def test_empirical_fraction():
    res = make()
    counts = np.full(24, res.n_samples / 24)
    est = rd.empirical_fraction(res, event="collision", level=0.9)
    mean, half = reference_interval(res.path_collision / counts[:, None], counts, 0.9)
    np.testing.assert_allclose(est.estimate, mean, rtol=1e-12)
    np.testing.assert_allclose(est.lower, np.clip(mean - half, 0, 1), rtol=1e-12)
    np.testing.assert_allclose(est.upper, np.clip(mean + half, 0, 1), rtol=1e-12)
    est = rd.empirical_fraction(res, event="detachment", level=0.9, method="batches")
    mean, half = reference_interval(res.batch_detachment / res.batch_count[:, None], res.batch_count, 0.9)
    np.testing.assert_allclose(est.estimate, mean, rtol=1e-12)
    np.testing.assert_allclose(est.upper, np.clip(mean + half, 0, 1), rtol=1e-12)
    # two replicates at 0.9 and 1.0: t_{0.995, 1} = 63.7, so the interval is clipped to [0, 1]
    two = make(n_paths=2)
    full = dataclasses.replace(two, path_collision=np.array([[45.0, 45.0], [50.0, 50.0]]))
    est = rd.empirical_fraction(full, level=0.99, method="paths")
    np.testing.assert_allclose(est.estimate, [0.95, 0.95], rtol=1e-12)
    assert np.all(est.upper == 1.0) and np.all(est.lower == 0.0)


def test_replicate_choice_boundaries():
    assert rd.empirical_sigma(make(n_paths=20)).method == "paths"
    assert rd.empirical_sigma(make(n_paths=19)).method == "batches"
    res = make()
    assert rd.empirical_sigma(res, burn_in=10.0 * (1 + 5e-10)).method == "paths"     # the same burn-in
    assert rd.empirical_sigma(res, burn_in=10.0 * (1 + 3e-9)).method == "batches"
    assert rd.empirical_sigma(res, burn_in=10.0 - 5e-13).method == "paths"
    with pytest.raises(InvalidArgumentError, match=exact(
            "burn_in: expected a time >= the simulation's burn_in = 10.0, got 9.999999999998")):
        rd.empirical_sigma(res, burn_in=9.999999999998)
    with pytest.raises(InvalidArgumentError, match=exact(
            "burn_in: expected the simulation's burn_in = 10.0 with method='paths', got 12.0")):
        rd.empirical_sigma(res, burn_in=12.0, method="paths")
    one = make(n_paths=1)
    with pytest.raises(InvalidArgumentError, match=exact("method: expected at least 2 paths for method='paths', got 1")):
        rd.empirical_sigma(one, method="paths")
    two = make(n_paths=2)
    assert rd.empirical_sigma(two, method="paths").n_replicates == 2
    # batches start at 10, ..., 15: a burn-in of 14 keeps 2, of 14 + 1e-8 only 1
    assert rd.empirical_sigma(res, burn_in=14.0).n_replicates == 2
    assert rd.empirical_sigma(res, burn_in=14.0 + 5e-9).n_replicates == 2      # within 1e-9 relative of 14
    with pytest.raises(InvalidArgumentError, match=exact(
            "burn_in: expected at least 2 batches after it, got 1 (burn_in = 14.1, batches start at "
            "[10.0, 11.0, 12.0, 13.0, 14.0, 15.0])")):
        rd.empirical_sigma(res, burn_in=14.1)
    small = dataclasses.replace(make(n_paths=19), batch_start=np.array([0.2, 0.4, 0.6, 0.8, 1.0, 1.2]),
                                params={"burn_in": 0.2, "n_paths": 19})
    # below 1 the batch tolerance is absolute (1e-9)
    assert rd.empirical_sigma(small, burn_in=1.0 + 5e-10).n_replicates == 2
    assert rd.empirical_sigma(small, burn_in=0.2).n_replicates == 6


@pytest.mark.parametrize("level", [0.0, 1.0, -0.5, 1.5])
def test_level_outside_the_open_unit_interval(level):
    with pytest.raises(InvalidArgumentError, match=exact(f"level: expected a value in (0, 1), got {level!r}")):
        rd.empirical_sigma(make(), level=level)


def test_level_just_inside_the_unit_interval():
    res = make()
    for level in (1e-12, float(np.nextafter(1.0, 0.0))):
        est = rd.empirical_fraction(res, level=level)
        assert est.level == level and np.all(np.isfinite(est.upper))
