"""Tests of riskdesign.risk.rates (Rice crossing rates, event-probability bounds, hard limits).

Independent references: Monte Carlo of ``rd.simulate`` (which counts entries
into the paper's collision and detachment sets) against the *exact* expected
count of the Euler-Maruyama recursion it runs (``tests/em_exact.py``: discrete
Lyapunov per mode and Owen's T), and that exact discrete rate against Rice's
formula as dt -> 0 (the time-step bias, order 1); finite differences for the
gradients; closed-form monotonicity; Lemma 2 and the f_v infimum for the hard
limit.  The slow study of the simulated rate for several dt is
``benchmarks/bench_rates.py`` (and ``test_simulated_rate_converges_in_dt``,
run with ``python -m pytest -m slow``).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.stats
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import em_exact
import riskdesign as rd
from riskdesign.errors import InvalidArgumentError, InvalidTypeError
from riskdesign.model import topologies

W = np.asarray(topologies.path(4, 2.0))
P = dict(g=1.0, tau=0.1, beta=1.2, d=1.0)
C = 1.7148270543927342          # collision level d/c = 0.583: 1.38 sigma below the mean of pair 2
A, H = 2.0, 1.0 / 0.7           # detachment level ad - 1/h = 1.3: 0.86 sigma above it
LEVEL = 1 - 0.01 / 6            # 99 %, Bonferroni over 3 pairs x 2 events
RUNS, N_PATHS, T_END, BURN = 8, 48, 170.0, 20.0


def _theory():
    sigma = np.asarray(rd.sigma(W, g=P["g"], tau=P["tau"], beta=P["beta"]))
    sigma_v = np.asarray(rd.velocity_sigma(W, g=P["g"], tau=P["tau"], beta=P["beta"]))
    return sigma, sigma_v


def _distances():
    return {"collision": 1.0 / C - 1.0, "detachment": A - 1.0 / H - 1.0}


def _discrete_rate(dt):
    """Exact expected entries per unit time of the sampled EM process, per event."""
    sigma, sigma_v, _ = em_exact.gap_statistics(W, g=P["g"], tau=P["tau"], beta=P["beta"], dt=dt)
    return {event: em_exact.entry_probability(sigma, sigma_v, dist, dt) / dt for event, dist in _distances().items()}


def _rice_rate():
    sigma, sigma_v = _theory()
    # time_unit = 3600 s makes "per hour" = per model time unit
    return {"collision": np.asarray(rd.crossing_rate(sigma, sigma_v, d=1.0, c=C, time_unit=3600.0)),
            "detachment": np.asarray(rd.crossing_rate(sigma, sigma_v, event="detachment", d=1.0, a=A, h=H,
                                                      time_unit=3600.0))}


def _simulated_rates(dt, runs=RUNS, n_paths=N_PATHS, t_end=T_END):
    """Crossings per unit time per pair, one row per independent seeded run."""
    out = {"collision": [], "detachment": []}
    for seed in range(runs):
        res = rd.simulate(W, **P, t_end=t_end, dt=dt, n_paths=n_paths, seed=seed, burn_in=BURN, c=C, a=A, h=H)
        exposure = res.n_samples * dt  # path-time after the burn-in
        out["collision"].append(res.collision_crossings / exposure)
        out["detachment"].append(res.detachment_crossings / exposure)
    return {k: np.array(v) for k, v in out.items()}


def _interval(rows):
    mean = rows.mean(axis=0)
    half = scipy.stats.t.ppf(0.5 + LEVEL / 2, rows.shape[0] - 1) * rows.std(axis=0, ddof=1) / math.sqrt(rows.shape[0])
    return mean, half


# --- against simulation ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def simulated_rates_dt002():
    return _simulated_rates(0.02)


def test_simulated_crossings_match_the_exact_discrete_rate(simulated_rates_dt002):
    """Sampling error only: the simulated count is the discrete process's, within the 99 % CI."""
    exact = _discrete_rate(0.02)
    for event, rows in simulated_rates_dt002.items():
        mean, half = _interval(rows)
        assert np.all(np.abs(mean - exact[event]) <= half), (event, mean, exact[event], half)


def test_discrete_rate_converges_to_rice_at_order_one():
    """Time-step bias only: the exact discrete rate tends to Rice's formula like dt."""
    rice = _rice_rate()
    steps = (0.02, 0.01, 0.005, 0.0025)
    for event in rice:
        bias = np.array([np.max(np.abs(_discrete_rate(dt)[event] / rice[event] - 1)) for dt in steps])
        orders = np.log2(bias[:-1] / bias[1:])
        assert np.all(np.abs(orders - 1) < 0.1), (event, bias, orders)
        assert bias[-1] < 0.01


def test_simulated_crossings_differ_from_rice_by_the_em_bias(simulated_rates_dt002):
    """At dt = 0.02 the EM bias (~6 %) is resolved by the simulation: Rice times (1 + bias) lies in the CI."""
    rice, exact = _rice_rate(), _discrete_rate(0.02)
    for event, rows in simulated_rates_dt002.items():
        mean, half = _interval(rows)
        corrected = rice[event] * (exact[event] / rice[event])
        assert np.all(np.abs(mean - corrected) <= half)
        assert np.all(exact[event] / rice[event] - 1 > 0.04)  # the bias is real, not hidden in the noise


@pytest.mark.slow  # about a minute: python -m pytest -m slow tests/test_rates.py
def test_simulated_rate_converges_in_dt():
    """The simulated rate itself approaches Rice as dt -> 0 (a slow study; table in docs/rates.md)."""
    rice = _rice_rate()
    for dt in (0.02, 0.01, 0.005):
        rates = _simulated_rates(dt, runs=8, n_paths=64, t_end=220.0)
        exact = _discrete_rate(dt)
        for event, rows in rates.items():
            mean, half = _interval(rows)
            assert np.all(np.abs(mean - exact[event]) <= half)
            assert np.all(np.abs(mean / rice[event] - 1) <= 3 * dt + half / rice[event])


def test_probability_of_an_event_within_a_horizon_is_bounded_by_rice():
    """MC: the fraction of paths that are in the set at some step of [burn_in, burn_in + T].

    The bound P(y(0) in C) + nu T holds for any stationary process with these statistics, so the
    simulated (Euler-Maruyama) fraction is compared with the bound built from the discrete
    process's sigma and rate (tests/em_exact.py); that bound tends to Rice's as dt -> 0.
    """
    horizon, n_paths, dt = 1.0, 4000, 0.02
    res = rd.simulate(W, **P, t_end=BURN + horizon, dt=dt, n_paths=n_paths, seed=7, burn_in=BURN, c=C, a=A, h=H)
    sigma_disc, _, _ = em_exact.gap_statistics(W, g=P["g"], tau=P["tau"], beta=P["beta"], dt=dt)
    rate_disc = _discrete_rate(dt)
    sigma, sigma_v = _theory()
    for event, counts, sign in (("collision", res.path_collision, 1.0), ("detachment", res.path_detachment, -1.0)):
        hit = np.mean(counts > 0, axis=0)
        half = scipy.stats.norm.ppf(0.5 + LEVEL / 2) * np.sqrt(hit * (1 - hit) / n_paths)
        discrete_bound = scipy.stats.norm.cdf(sign * _distances()[event] / sigma_disc) + rate_disc[event] * horizon
        assert np.all(hit <= discrete_bound + half), (event, hit, discrete_bound)
        assert np.all(hit >= 0.7 * discrete_bound)  # and not vacuous at these levels (nu T ~ 0.1-0.3)
        level = dict(c=C) if event == "collision" else dict(a=A, h=H)
        rice_bound = np.asarray(rd.event_probability_bound(sigma, sigma_v, horizon=horizon / 3600.0, event=event,
                                                           d=1.0, **level))
        assert np.all(np.abs(discrete_bound / rice_bound - 1) < 0.06)  # the EM bias at dt = 0.02


# --- formula, units, conventions, derivatives -------------------------------------------------


def test_rice_formula_value_and_units():
    sigma, sigma_v, dist = 0.3, 0.7, -0.4
    expected = 3600 * sigma_v / (2 * math.pi * sigma) * math.exp(-dist**2 / (2 * sigma**2))
    assert float(rd.crossing_rate(sigma, sigma_v, d=1.0, level=1.0 + dist)) == pytest.approx(expected, rel=1e-14)
    # time in minutes: 60 events per model unit per hour fewer
    assert float(rd.crossing_rate(sigma, sigma_v, d=1.0, level=0.6, time_unit=60.0)) == pytest.approx(expected / 60,
                                                                                                      rel=1e-14)
    # detachment level and collision level at the same distance give the same rate (symmetry of the Gaussian)
    up = float(rd.crossing_rate(sigma, sigma_v, event="detachment", d=1.0, a=2.0, h=1 / 0.6))
    down = float(rd.crossing_rate(sigma, sigma_v, d=1.0, c=1 / 0.6))
    assert up == pytest.approx(down, rel=1e-14)
    assert float(rd.mean_time_between_events(rd.crossing_rate(sigma, sigma_v, d=1.0, level=0.6))) == pytest.approx(
        1 / expected, rel=1e-14)


def test_alarm_level_delta_moves_the_level():
    assert float(rd.crossing_level(d=1.0, c=2.0, delta=2.0)) == 0.25
    assert float(rd.crossing_level(event="detachment", d=1.0, a=2.0, h=1.0, delta=1.0)) == 1.5


def test_platoon_totals_and_bounds():
    sigma, sigma_v = _theory()
    per_pair = np.asarray(rd.crossing_rate(sigma, sigma_v, d=1.0, c=C))
    assert float(rd.platoon_crossing_rate(sigma, sigma_v, d=1.0, c=C)) == pytest.approx(per_pair.sum(), rel=1e-14)
    t = 1e-4
    single = np.asarray(rd.event_probability_bound(sigma, sigma_v, horizon=t, d=1.0, c=C, count_initial=False))
    np.testing.assert_allclose(single, per_pair * t, rtol=1e-14)
    total = float(rd.platoon_event_probability_bound(sigma, sigma_v, horizon=t, d=1.0, c=C))
    p0 = scipy.stats.norm.cdf((1 / C - 1) / sigma)
    assert total == pytest.approx(min(1.0, np.sum(p0 + per_pair * t)), rel=1e-12)
    assert float(rd.platoon_event_probability_bound(sigma, sigma_v, horizon=10.0, d=1.0, c=C)) == 1.0


def test_event_rates_from_the_graph():
    r = rd.event_rates(W, **P, c=C, a=A, h=H)
    sigma, sigma_v = _theory()
    np.testing.assert_allclose(np.asarray(r.collision_rate), np.asarray(rd.crossing_rate(sigma, sigma_v, d=1.0, c=C)),
                               rtol=1e-13)
    np.testing.assert_allclose(np.asarray(r.detachment_mtbe) * np.asarray(r.detachment_rate), 1.0, rtol=1e-14)
    assert float(r.platoon_collision_rate) == pytest.approx(float(np.sum(r.collision_rate)), rel=1e-14)


def test_event_rates_of_one_event_only():
    both = rd.event_rates(W, **P, c=C, a=A, h=H)
    col = rd.event_rates(W, **P, collision=rd.Collision(c=C, eps=0.05))
    det = rd.event_rates(W, **P, a=A, h=H)
    np.testing.assert_array_equal(np.asarray(col.collision_rate), np.asarray(both.collision_rate))
    np.testing.assert_array_equal(np.asarray(det.detachment_mtbe), np.asarray(both.detachment_mtbe))
    assert col.detachment_rate is None and col.platoon_detachment_rate is None and col.detachment_level is None
    assert det.collision_rate is None and det.collision_mtbe is None
    assert jax.tree_util.tree_leaves(col)   # still a pytree (None fields are empty subtrees)


@pytest.mark.parametrize("kwargs, match", [
    ({}, r"collision: expected collision= \(or c=\) and/or detachment= \(or a=, h=\), got neither"),
    ({"a": A}, r"h: expected a value with a= \(or detachment=rd.Detachment\(...\)\), got None"),
    ({"c": C, "h": H}, r"a: expected a value with h= \(or detachment=rd.Detachment\(...\)\), got None"),
])
def test_event_rates_needs_one_complete_event(kwargs, match):
    with pytest.raises(rd.InvalidArgumentError, match=match):
        rd.event_rates(W, **P, **kwargs)


def test_unstable_gives_inf_with_zero_gradient_and_jit_vmap_equal_eager():
    rate = lambda s, v: rd.crossing_rate(s, v, d=1.0, c=1.5)  # noqa: E731
    assert float(rate(jnp.inf, 1.0)) == math.inf and float(rate(0.2, jnp.inf)) == math.inf
    g_s, g_v = jax.grad(rate, argnums=(0, 1))(jnp.inf, 1.0)
    assert float(g_s) == 0.0 and float(g_v) == 0.0
    s, v = jnp.array([0.1, 0.2, 0.4]), jnp.array([0.3, 0.5, 0.2])
    eager = np.asarray(rate(s, v))
    np.testing.assert_allclose(np.asarray(jax.jit(rate)(s, v)), eager, rtol=1e-14)
    np.testing.assert_allclose(np.asarray(jax.vmap(rate)(s, v)), eager, rtol=1e-14)


def test_log_rate_is_the_log_of_the_rate_and_does_not_underflow():
    sigma, sigma_v = jnp.array([0.3, 0.05, 0.01]), jnp.array([0.7, 0.7, 0.7])
    log_rate = np.asarray(rd.log_crossing_rate(sigma, sigma_v, d=1.0, c=2.0))
    rate = np.asarray(rd.crossing_rate(sigma, sigma_v, d=1.0, c=2.0))
    np.testing.assert_allclose(log_rate[:2], np.log(rate[:2]), rtol=1e-13)
    assert rate[2] == 0.0 and log_rate[2] == pytest.approx(
        math.log(3600 / (2 * math.pi) * 0.7 / 0.01) - 0.5 * (0.5 / 0.01) ** 2, rel=1e-14)
    g_s, g_v = (float(x) for x in jax.grad(lambda a, b: rd.log_crossing_rate(a, b, d=1.0, c=2.0), (0, 1))(0.01, 0.7))
    assert g_v == pytest.approx(1 / 0.7) and g_s == pytest.approx((0.25 / 0.01**2 - 1) / 0.01)
    assert float(rd.log_crossing_rate(jnp.inf, 0.7, d=1.0, c=2.0)) == math.inf
    assert float(rd.log_crossing_rate(0.3, 0.0, d=1.0, c=2.0)) == -math.inf


def test_gradients_match_finite_differences_and_closed_form():
    s, v, dist, h = 0.25, 0.6, -0.4, 1e-6
    rate = lambda a, b: rd.crossing_rate(a, b, d=1.0, level=1.0 + dist)  # noqa: E731
    g_s, g_v = (float(x) for x in jax.grad(rate, argnums=(0, 1))(s, v))
    nu = float(rate(s, v))
    assert g_v == pytest.approx(nu / v, rel=1e-13)
    assert g_s == pytest.approx(nu * (dist**2 / s**2 - 1) / s, rel=1e-13)
    assert g_s == pytest.approx((float(rate(s + h, v)) - float(rate(s - h, v))) / (2 * h), rel=1e-7)


@settings(max_examples=40, deadline=None)
@given(st.floats(0.01, 2.0), st.floats(0.01, 2.0), st.floats(0.05, 1.0), st.floats(1.01, 1.5))
def test_monotonicity_in_sigma_and_sigma_v(sigma, sigma_v, dist, factor):
    # in log space: the rate itself underflows to 0 for dist/sigma > 38 (then its log still orders)
    rate = lambda a, b: float(rd.log_crossing_rate(a, b, d=2.0, level=2.0 - dist))  # noqa: E731
    assert rate(sigma, sigma_v * factor) > rate(sigma, sigma_v)
    if sigma * factor <= dist:
        assert rate(sigma * factor, sigma_v) > rate(sigma, sigma_v)
    if sigma >= dist:
        assert rate(sigma * factor, sigma_v) < rate(sigma, sigma_v)


# --- hard limits ------------------------------------------------------------------------------------


def test_no_positive_minimum_over_s():
    """The rate tends to 0 as lambda tau -> 0 or beta tau -> 0 (sigma -> inf, sigma_v bounded), like sqrt."""
    n, g, tau = 5, 1.0, 0.1

    def complete_rate(k, beta):
        w = topologies.complete(n, k)
        s = rd.sigma(w, g=g, tau=tau, beta=beta)
        v = rd.velocity_sigma(w, g=g, tau=tau, beta=beta)
        return float(rd.crossing_rate(s, v, d=1.0, c=2.0)[0])

    small = np.array([1e-3, 1e-4, 1e-5, 1e-6])
    weak_coupling = np.array([complete_rate(k, 2.0) for k in small])
    weak_gain = np.array([complete_rate(1.0, beta) for beta in small])
    for sequence in (weak_coupling, weak_gain):
        slopes = np.diff(np.log(sequence)) / np.diff(np.log(small))
        assert np.all(np.abs(slopes - 0.5) < 0.01), slopes  # nu ~ C sqrt(k) or C sqrt(beta) -> 0
    # the law as s1 -> 0: f_v / f -> s1 s2, exp -> 1, so nu -> 3600 sqrt(s1 s2) / (2 pi tau)
    s1, s2 = small[-1] * n * tau, 2.0 * tau
    assert weak_coupling[-1] / (3600 * math.sqrt(s1 * s2) / (2 * math.pi * tau)) == pytest.approx(1.0, abs=1e-3)
    # ... so slowly that, for this rare level, the sigma-optimal design (Lemma 2) is far below it
    assert complete_rate(1.1112778 / (n * tau), 2.178378) < 1e-3 * weak_coupling[-1]


def test_sigma_v_star_is_the_velocity_hard_limit():
    value, s_bar, _ = rd.f_v_infimum()
    assert value == pytest.approx(math.pi * (1 + math.sin(s_bar)) / s_bar**2, rel=1e-15)
    n, g, tau = 6, 1.5, 0.1
    near = rd.velocity_sigma(topologies.complete(n, s_bar / (n * tau)), g=g, tau=tau, beta=1e-7 / tau)
    star = float(rd.sigma_v_star(g, tau))
    assert np.all(np.asarray(near) > star) and float(near[0]) / star - 1 < 1e-5  # approached, not attained
    assert float(rd.sigma_v_star(g, 0.0)) == 0.0


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 10_000), st.floats(0.2, 4.0), st.floats(0.2, 8.0))
def test_hard_limits_hold_on_random_designs(seed, scale, beta):
    g, tau, n = 1.0, 0.1, 5
    w = np.asarray(topologies.random_connected(n, p=0.5, seed=seed)) * scale
    sigma = np.asarray(rd.sigma(w, g=g, tau=tau, beta=beta))
    assume(np.all(np.isfinite(sigma)))
    sigma_v = np.asarray(rd.velocity_sigma(w, g=g, tau=tau, beta=beta))
    assert np.all(sigma_v > float(rd.sigma_v_star(g, tau)))
    assert np.all(sigma >= float(rd.sigma_star(g, tau)) * (1 - 1e-12))
    distance = 1.2 * float(np.max(sigma))  # every sigma_i <= distance
    bound = float(rd.rate_lower_bound(g=g, tau=tau, distance=distance))
    rates = np.asarray(rd.crossing_rate(sigma, sigma_v, d=1.0, level=1.0 - distance))
    assert np.all(rates >= bound)  # (the bound underflows to 0 when sigma_i >> sigma*: valid, vacuous)


def test_rate_lower_bound_is_within_a_factor_1_5_of_the_sigma_optimal_design():
    n, g, tau, distance = 6, 1.5, 0.1, 0.5
    value, s1, s2 = rd.f_min()
    w = topologies.complete(n, s1 / (n * tau))
    sigma = rd.sigma(w, g=g, tau=tau, beta=s2 / tau)
    sigma_v = rd.velocity_sigma(w, g=g, tau=tau, beta=s2 / tau)
    rate = float(rd.crossing_rate(sigma, sigma_v, d=1.0, level=1.0 - distance)[0])
    bound = float(rd.rate_lower_bound(g=g, tau=tau, distance=distance))
    # sigma_i = sigma* there, so the ratio is sigma_v / sigma_v* = sqrt(f_v(s*) / inf f_v) = 1.48
    assert 1.0 < rate / bound == pytest.approx(math.sqrt(float(rd.f_v(s1, s2)) / rd.f_v_infimum()[0]), rel=1e-9)


# --- errors -------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kwargs, error, message", [
    (dict(sigma=0.0), InvalidArgumentError, r"sigma: expected a value > 0, got 0.0"),
    (dict(sigma=float("nan")), InvalidArgumentError, r"sigma: expected a value > 0, got nan"),
    (dict(sigma_v=-1.0), InvalidArgumentError, r"sigma_v: expected a value >= 0, got -1.0"),
    (dict(sigma="a"), InvalidTypeError, r"sigma: expected a real number or array, got 'a'"),
    (dict(event="crash"), InvalidArgumentError, r"event: expected one of \['collision', 'detachment'\], got 'crash'"),
    (dict(c=None), InvalidArgumentError, r"c: expected a value >= 1 for event='collision' \(or give level\), got None"),
    (dict(c=0.5), InvalidArgumentError, r"c: expected a value >= 1, got 0.5"),
    (dict(d=-1.0), InvalidArgumentError, r"d: expected a value > 0, got -1.0"),
    (dict(delta=-1.0), InvalidArgumentError, r"delta: expected a value >= 0, got -1.0"),
    (dict(level=0.5), InvalidArgumentError, r"level: expected either level or the alarm-set parameters, got level and c"),
    (dict(c=None, level=float("inf")), InvalidArgumentError, r"level: expected a finite value, got inf"),
    (dict(time_unit=0.0), InvalidArgumentError, r"time_unit: expected a value > 0, got 0.0"),
    (dict(event="detachment", c=None, a=2.0), InvalidArgumentError,
     r"h: expected a value for event='detachment' \(or give level\), got None"),
    (dict(event="detachment", c=None, h=1.0), InvalidArgumentError,
     r"a: expected a value for event='detachment' \(or give level\), got None"),
])
def test_crossing_rate_errors(kwargs, error, message):
    args = dict(sigma=0.2, sigma_v=0.5, d=1.0, c=1.5) | kwargs
    sigma, sigma_v = args.pop("sigma"), args.pop("sigma_v")
    with pytest.raises(error, match=message):
        rd.crossing_rate(sigma, sigma_v, **args)


def test_other_errors():
    with pytest.raises(InvalidArgumentError, match=r"horizon: expected a value >= 0, got -1.0"):
        rd.event_probability_bound(0.2, 0.5, horizon=-1.0, d=1.0, c=1.5)
    with pytest.raises(InvalidArgumentError, match=r"rate: expected a value >= 0, got -1.0"):
        rd.mean_time_between_events(-1.0)
    with pytest.raises(InvalidArgumentError, match=r"distance: expected a value > 0, got 0.0"):
        rd.rate_lower_bound(g=1.0, tau=0.1, distance=0.0)
    with pytest.raises(InvalidArgumentError, match=r"tau: expected a value > 0, got 0.0"):
        rd.rate_lower_bound(g=1.0, tau=0.0, distance=1.0)
    with pytest.raises(InvalidArgumentError, match=r"g: expected a non-zero value, got 0.0"):
        rd.sigma_v_star(0.0, 0.1)


def test_nan_in_is_nan_out_under_jit_for_rates_and_probability_bounds():
    rate = jax.jit(lambda s, v: rd.crossing_rate(s, v, d=0.5, c=1.5))
    bound = jax.jit(lambda s, v: rd.event_probability_bound(s, v, horizon=1.0, d=0.5, c=1.5))
    for s, v in ((jnp.nan, 0.5), (0.1, jnp.nan)):
        assert np.isnan(float(rate(s, v))), (s, v)
        assert np.isnan(float(bound(s, v))), (s, v)   # was 1.0: a NaN read as "certain"
    assert float(rate(jnp.inf, 0.5)) == np.inf        # outside S stays inf
    assert np.isfinite(float(bound(0.1, 0.5)))
