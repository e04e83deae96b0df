"""Tests of riskdesign.kernel.core (f, mode_variance) and riskdesign.kernel._quadrature.

Correctness is checked against independent values only: the shared mpmath
reference file, the extra mpmath references of ``tests/data`` (made by
``tests/data/make_f_reference.py``), closed forms and asymptotic laws.
All evaluations go through a few module-level jitted functions on arrays
padded to one fixed length, so the whole file compiles each method a handful
of times.
"""

from __future__ import annotations

import csv
import math
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import riskdesign as rd
from riskdesign.errors import InvalidArgumentError, InvalidTypeError

METHODS = ("lyapunov", "quadrature")
PAD = 128  # every batch is padded to this length: one compile per function
SAFE = (1.0, 0.2)  # a point well inside S used as padding
HERE = pathlib.Path(__file__).resolve()
EXTRA_CSV = HERE.parent / "data" / "f_reference_extra.csv"
# accuracy targets (relative), by margin band
TOL_MARGIN_1E4 = 1e-10
TOL_MARGIN_1E6 = 1e-8
TOL_GRAD = 1e-6


def _f(method):
    return lambda a, b: rd.f(a, b, method=method)


VALUE = {m: jax.jit(_f(m)) for m in METHODS}
GRAD = {m: jax.jit(jax.vmap(jax.grad(_f(m), argnums=(0, 1)))) for m in METHODS}


def _padded(fn, s1, s2):
    """Evaluate ``fn`` on float64 arrays padded to a multiple of PAD."""
    s1, s2 = np.atleast_1d(np.asarray(s1, float)), np.atleast_1d(np.asarray(s2, float))
    n = s1.size
    size = PAD * max(1, math.ceil(n / PAD))
    a = np.full(size, SAFE[0])
    b = np.full(size, SAFE[1])
    a[:n], b[:n] = s1, s2
    out = fn(jnp.asarray(a), jnp.asarray(b))
    if isinstance(out, tuple):
        return tuple(np.asarray(x)[:n] for x in out)
    return np.asarray(out)[:n]


def _relative_error(value, reference):
    return np.abs(np.asarray(value) - reference) / np.abs(reference)


# --- reference data -------------------------------------------------------------


def _shared_reference_path():
    # the project's shared/ beside the checkout first; else the verbatim copy
    # committed in tests/data (checked equal to shared/ by test_data_copy_is_verbatim)
    for level in (2, 1):
        path = HERE.parents[level] / "shared/reference/f_reference.csv"
        if path.exists():
            return path
    copy = HERE.parent / "data/f_reference_shared.csv"
    return copy if copy.exists() else None


def test_data_copy_is_verbatim():
    shared = [HERE.parents[level] / "shared/reference/f_reference.csv" for level in (2, 1)]
    shared = [path for path in shared if path.exists()]
    copy = HERE.parent / "data/f_reference_shared.csv"
    assert copy.exists()
    if shared:
        assert copy.read_bytes() == shared[0].read_bytes()


def _read_csv(path):
    with open(path, newline="") as handle:
        lines = [line for line in handle if not line.startswith("#")]
    return list(csv.DictReader(lines))


@pytest.fixture(scope="module")
def shared_reference():
    path = _shared_reference_path()
    # never skip: the verbatim copy in tests/data is committed
    assert path is not None, "f_reference.csv missing from shared/ and tests/data"
    rows = _read_csv(path)
    return {key: np.array([float(r[key]) for r in rows]) for key in ("s1", "s2", "f", "margin_s1")}


@pytest.fixture(scope="module")
def extra_reference():
    assert EXTRA_CSV.exists(), "tests/data/f_reference_extra.csv missing: run tests/data/make_f_reference.py"
    rows = _read_csv(EXTRA_CSV)
    data = {key: np.array([float(r[key]) for r in rows])
            for key in ("s1", "s2", "margin_s1", "f", "df_ds1", "df_ds2", "est_rel_err")}
    data["kind"] = np.array([r["kind"] for r in rows])
    return data


def _check_bands(data, method):
    """Assert the accuracy targets per margin band; return the measured maxima."""
    value = _padded(VALUE[method], data["s1"], data["s2"])
    err = _relative_error(value, data["f"])
    margin, s1 = data["margin_s1"], data["s1"]
    measured = {}
    for low, high, tol in ((1e-4, np.inf, TOL_MARGIN_1E4), (0.99e-6, 1e-4, TOL_MARGIN_1E6)):
        band = (margin >= low) & (margin < high) & (s1 >= 1e-6)
        if band.any():
            measured[low] = float(err[band].max())
            assert measured[low] <= tol, (method, low, measured[low], data["s1"][band][np.argmax(err[band])])
    return measured


@pytest.mark.parametrize("method", METHODS)
def test_shared_reference_by_margin_band(shared_reference, method):
    _check_bands(shared_reference, method)


@pytest.mark.parametrize("method", METHODS)
def test_extra_reference_by_margin_band(extra_reference, method):
    assert np.all(extra_reference["est_rel_err"] < 1e-14)  # the references themselves
    _check_bands(extra_reference, method)


def test_extra_reference_covers_the_requested_regimes(extra_reference):
    kinds = set(extra_reference["kind"])
    assert {"margin1e-05", "margin1e-06", "tiny_s1", "tiny_s2", "corner"} <= kinds
    assert extra_reference["s1"].min() <= 1e-6
    assert extra_reference["margin_s1"].min() <= 1.01e-6


def _gradient_errors(data, method):
    d1, d2 = _padded(GRAD[method], data["s1"], data["s2"])
    return _relative_error(d1, data["df_ds1"]), _relative_error(d2, data["df_ds2"])


def _extreme_corner(data):
    """s1 <= 1e-5 with margin <= 1e-6: the known weak spot of the quadrature gradient."""
    return (data["s1"] <= 1e-5) & (data["margin_s1"] <= 1.01e-6)


@pytest.mark.parametrize("method", METHODS)
def test_gradients_match_mpmath_derivative_integrals(extra_reference, method):
    err1, err2 = _gradient_errors(extra_reference, method)
    keep = ~_extreme_corner(extra_reference) if method == "quadrature" else slice(None)
    assert err1[keep].max() <= TOL_GRAD, (method, err1[keep].max())
    assert err2[keep].max() <= TOL_GRAD, (method, err2[keep].max())


@pytest.mark.xfail(strict=True, reason="quadrature d f/d s1 at s1 = 1e-5, margin 1e-6 is ~2.5e-6 (docs/kernel.md)")
def test_quadrature_gradient_at_the_extreme_corner(extra_reference):
    err1, err2 = _gradient_errors(extra_reference, "quadrature")
    corner = _extreme_corner(extra_reference)
    assert corner.any()
    assert max(err1[corner].max(), err2[corner].max()) <= TOL_GRAD


def test_lyapunov_and_quadrature_agree_on_random_points():
    rng = np.random.default_rng(20261213)
    s2 = rng.uniform(1e-3, 0.999, PAD)
    s1_max = np.asarray(rd.max_stable_s1(s2))
    s1 = np.maximum(rng.uniform(0.0, 1.0, PAD) * (s1_max - 1e-4), 1e-6)
    lyapunov = _padded(VALUE["lyapunov"], s1, s2)
    quadrature = _padded(VALUE["quadrature"], s1, s2)
    assert np.max(_relative_error(quadrature, lyapunov)) <= 2 * TOL_MARGIN_1E4


# --- tau -> 0 ---------------------------------------------------------------


def test_mode_variance_delay_free_limit():
    lam, beta = 2.0, 0.5
    v0 = 1.0 / (2 * lam**2 * beta)
    assert float(rd.mode_variance(lam, beta, 0.0)) == v0
    for method in METHODS:
        assert abs(float(rd.mode_variance(lam, beta, 1e-6, method=method)) / v0 - 1) <= 1e-6


@pytest.mark.parametrize("method", METHODS)
def test_mode_variance_slope_at_zero_delay(method):
    lam, beta = 2.0, 0.5
    v0, v1 = 1 / (2 * lam**2 * beta), 1 / (2 * lam**2)
    slope = jax.grad(lambda t: rd.mode_variance(lam, beta, t, method=method))(0.0)
    assert abs(float(slope) / v1 - 1) <= 1e-12
    # the same slope from f itself (tau above the expansion threshold)
    tau = 1e-4
    v = float(rd.mode_variance(lam, beta, tau, method=method))
    assert abs((v - v0) / tau / v1 - 1) <= 1e-3  # O(tau) curvature term


# --- transformations ----------------------------------------------------------


@pytest.mark.parametrize("method", METHODS)
def test_jit_and_vmap_equal_eager(method):
    s1 = jnp.array([0.3, 1.111, 1e-5, 1.5])
    s2 = jnp.array([0.5, 0.22, 0.9, 0.05])
    eager = np.asarray(rd.f(s1, s2, method=method))
    jitted = np.asarray(jax.jit(_f(method))(s1, s2))
    mapped = np.asarray(jax.vmap(_f(method))(s1, s2))
    np.testing.assert_allclose(jitted, eager, rtol=1e-13)
    np.testing.assert_allclose(mapped, eager, rtol=1e-13)


def test_quadrature_jacfwd_equals_grad():
    forward = jax.jit(jax.vmap(jax.jacfwd(_f("quadrature"), argnums=(0, 1))))
    s1, s2 = np.array([0.7, 1e-4, 1.5]), np.array([0.4, 0.9, 0.05])
    np.testing.assert_allclose(np.array(_padded(forward, s1, s2)),
                               np.array(_padded(GRAD["quadrature"], s1, s2)), rtol=1e-13)


# --- region behaviour -----------------------------------------------------------


OUTSIDE = [(1.6, 0.2), (1.0, 0.9), (0.0, 0.5), (-0.3, 0.5), (0.5, 0.0), (0.5, -0.1), (1.0, 1.5)]


@pytest.mark.parametrize("method", METHODS)
def test_outside_and_on_boundary_is_inf_with_zero_gradient(method):
    s2 = np.array([0.5, 0.2])
    boundary = np.asarray(rd.max_stable_s1(s2))
    on_boundary = boundary[np.asarray(rd.stability_margin(boundary, s2)) <= 0]
    s1 = np.concatenate([[p[0] for p in OUTSIDE], on_boundary])
    s2 = np.concatenate([[p[1] for p in OUTSIDE], s2[: on_boundary.size]])
    value = _padded(VALUE[method], s1, s2)
    d1, d2 = _padded(GRAD[method], s1, s2)
    assert np.all(value == np.inf)
    assert np.all(d1 == 0) and np.all(d2 == 0)


@pytest.mark.parametrize("method", METHODS)
def test_near_boundary_inside_is_finite_and_never_nan(method):
    s2 = np.linspace(0.01, 0.99, 50)
    s1 = np.asarray(rd.max_stable_s1(s2)) - 1e-7
    value = _padded(VALUE[method], s1, s2)
    d1, d2 = _padded(GRAD[method], s1, s2)
    assert np.all(np.isfinite(value)) and np.all(value > 0)
    assert np.all(np.isfinite(d1)) and np.all(np.isfinite(d2))


# --- properties ----------------------------------------------------------------


@st.composite
def points_in_s(draw):
    s2 = draw(st.floats(1e-4, 0.999))
    fraction = draw(st.floats(1e-4, 0.999))
    s1 = fraction * float(rd.max_stable_s1(s2))
    return s1, s2


@settings(max_examples=30, deadline=None)
@given(points_in_s())
def test_f_positive_inside_s(point):
    s1, s2 = point
    for method in METHODS:
        value = _padded(VALUE[method], s1, s2)[0]
        assert math.isfinite(value) and value > 0


def _slope(values, args):
    return np.diff(np.log(values)) / np.diff(np.log(args))


@settings(max_examples=15, deadline=None)
@given(st.floats(0.05, 0.95))
def test_pole_of_order_two_at_s1_zero(s2):
    # Appendix A claims order 4; f s1^2 s2 (1 - s2) -> pi instead
    s1 = np.array([1e-4, 1e-5, 1e-6])
    value = _padded(VALUE["quadrature"], s1, np.full(3, s2))
    assert np.all(np.abs(_slope(value, s1) + 2) < 0.02)
    assert abs(value[-1] * s1[-1] ** 2 * s2 * (1 - s2) / math.pi - 1) < 1e-2


@settings(max_examples=15, deadline=None)
@given(st.floats(0.02, 0.98))
def test_pole_of_order_one_at_the_curved_boundary(s2):
    margin = np.array([1e-4, 1e-5, 1e-6])
    s1 = float(rd.max_stable_s1(s2)) - margin
    value = _padded(VALUE["lyapunov"], s1, np.full(3, s2))
    assert np.all(np.abs(_slope(value, margin) + 1) < 0.01)


@settings(max_examples=15, deadline=None)
@given(st.floats(0.05, 1.5))
def test_pole_of_order_one_at_s2_zero(s1):
    # the paper says f is finite on s2 = 0; in fact f ~ pi / (s1^2 s2)
    s2 = np.array([1e-5, 1e-6, 1e-7])
    value = _padded(VALUE["quadrature"], np.full(3, s1), s2)
    assert np.all(np.abs(_slope(value, s2) + 1) < 0.01)
    assert abs(value[-1] * s1**2 * s2[-1] / math.pi - 1) < 1e-3


# --- errors ------------------------------------------------------------------------


def test_f_rejects_unknown_method():
    with pytest.raises(InvalidArgumentError, match=r"method: expected one of \['lyapunov', 'quadrature', 'rational'\], got 'simpson'"):
        rd.f(1.0, 0.2, method="simpson")


def test_mode_variance_rejects_unknown_method():
    with pytest.raises(InvalidArgumentError, match=r"method: expected one of .*, got 'exact'"):
        rd.mode_variance(1.0, 0.2, 0.1, method="exact")


@pytest.mark.parametrize("name, args", [("s1", ("x", 0.2)), ("s2", (1.0, None))])
def test_f_rejects_non_real_input(name, args):
    with pytest.raises(InvalidTypeError, match=rf"{name}: expected a real number or array, got"):
        rd.f(*args)


def test_f_rejects_complex_input():
    with pytest.raises(InvalidTypeError, match=r"s1: expected a real number or array, got complex"):
        rd.f(1.0 + 0.5j, 0.2)


@pytest.mark.parametrize("position, name", [(0, "lam"), (1, "beta"), (2, "tau")])
def test_mode_variance_rejects_non_real_input(position, name):
    args = [1.0, 0.2, 0.1]
    args[position] = "bad"
    with pytest.raises(InvalidTypeError, match=rf"{name}: expected a real number or array, got 'bad'"):
        rd.mode_variance(*args)


# ------------------------------------------------------------ NaN in -> NaN out (issue 11)

NAN = math.nan
# NaN paired with points inside S, outside S, on its axes and at inf (padded to PAD: no new compile)
_NAN_S1 = np.array([NAN, NAN, NAN, NAN, NAN, 1.0, 1.6, -1.0, np.inf, NAN, 1.111])
_NAN_S2 = np.array([0.2, 1.5, -0.5, np.inf, NAN, NAN, NAN, NAN, NAN, 0.0, 0.22])
_SCALAR_F = {m: jax.jit(_f(m)) for m in ("lyapunov", "quadrature", "rational")}
_SCALAR_MODE = {m: jax.jit(lambda lam, beta, tau, m=m: rd.mode_variance(lam, beta, tau, method=m))
                for m in ("lyapunov", "quadrature", "rational")}


@pytest.mark.parametrize("method", METHODS)
def test_f_is_nan_for_nan_input_under_jit(method):
    # rd.f(nan, 0.2) used to be inf ("outside S"): an unknown point is not an answer
    out = _padded(VALUE[method], _NAN_S1, _NAN_S2)
    np.testing.assert_array_equal(np.isnan(out), np.isnan(_NAN_S1) | np.isnan(_NAN_S2))
    assert out[-1] == pytest.approx(25.4608064803, rel=1e-9)  # the valid point is untouched
    grads = np.asarray(GRAD[method](*(np.resize(x, PAD) for x in (_NAN_S1, _NAN_S2)))[0])
    assert np.isfinite(grads[-1])  # gradients elsewhere unchanged


def test_f_is_nan_for_nan_input_under_vmap():
    # eager: the doctest of rd.f; rational: the property test below
    out = np.asarray(jax.vmap(_f("lyapunov"))(_NAN_S1, _NAN_S2))
    np.testing.assert_array_equal(np.isnan(out), np.isnan(_NAN_S1) | np.isnan(_NAN_S2))


@pytest.mark.parametrize("position", [0, 1, 2])
def test_mode_variance_is_nan_for_nan_input(position):
    jitted = _SCALAR_MODE["lyapunov"]
    args = [2.0, 0.5, 0.1]
    args[position] = NAN
    assert math.isnan(float(rd.mode_variance(*args)))
    assert math.isnan(float(jitted(*args)))
    args_zero_tau = [2.0, 0.5, 0.0]
    args_zero_tau[position] = NAN  # the delay-free branch too
    assert math.isnan(float(jitted(*args_zero_tau)))
    # not confused with the inf conventions of invalid (non-NaN) values
    assert float(jitted(-1.0, 0.5, 0.1)) == math.inf


@pytest.mark.parametrize("fn, args, expected", [
    (rd.max_stable_s2, (NAN,), "nan"), (rd.max_stable_s1, (NAN,), "nan"),
    (rd.stability_margin, (NAN, 0.5), "nan"), (rd.stability_margin, (0.5, NAN), "nan"),
    (rd.stability_margin, (-1.0, NAN), "nan"), (rd.in_stability_region, (NAN, 0.5), False),
    (rd.in_stability_region, (0.5, NAN), False),
])
def test_stability_functions_with_nan(fn, args, expected):
    # max_stable_s2(nan) and max_stable_s1(nan) used to be 0.0; an unknown point is never in S
    for out in (fn(*args), jax.jit(fn)(*args)):
        if expected == "nan":
            assert math.isnan(float(out))
        else:
            assert bool(out) is expected


@settings(max_examples=40, deadline=None)
@given(st.sampled_from(["s1", "s2", "both"]), st.floats(allow_nan=True, allow_infinity=True),
       st.sampled_from(["lyapunov", "quadrature", "rational"]))
def test_nan_in_any_argument_never_gives_a_finite_f(where, other, method):
    s1, s2 = (NAN if where in ("s1", "both") else other), (NAN if where in ("s2", "both") else other)
    assert math.isnan(float(_SCALAR_F[method](s1, s2)))
    lam, beta, tau = (s1, 0.5, 0.1) if where == "s1" else (1.0, s2, 0.1) if where == "s2" else (s1, s2, other)
    assert math.isnan(float(_SCALAR_MODE[method](lam, beta, tau)))


def test_delay_derivative_outside_s_is_zero_not_inf():
    # out of S the variances are +inf with zero gradient in every argument, the delay included (a plain
    # tau**3 * f carried 3 tau^2 * inf into d/dtau)
    for variance in (rd.mode_variance, rd.velocity_mode_variance):
        grads = jax.grad(lambda lam, beta, tau: variance(lam, beta, tau), argnums=(0, 1, 2))(1.0, 2.0, 0.8)
        assert float(variance(1.0, 2.0, 0.8)) == np.inf
        assert [float(g) for g in grads] == [0.0, 0.0, 0.0]
    # inside S the delay derivative is unchanged: central differences of the variance itself
    h = 1e-6
    for variance in (rd.mode_variance, rd.velocity_mode_variance):
        fd = (float(variance(1.0, 2.0, 0.1 + h)) - float(variance(1.0, 2.0, 0.1 - h))) / (2 * h)
        assert float(jax.grad(lambda t: variance(1.0, 2.0, t))(0.1)) == pytest.approx(fd, rel=1e-7)
