"""Strength tests of riskdesign.kernel (issue 16: mutation testing).

Each test checks a value against an independent reference (mpmath quadrature
of the defining integral, closed forms), chosen to kill a mutant that the rest
of the suite let survive.
"""

from __future__ import annotations

import csv
import functools
import math
import pathlib

import jax
import mpmath as mp
import numpy as np
import pytest

import riskdesign as rd


def _variance_by_quadrature(lam, beta, tau, dps=40):
    r"""(1/2pi) int_R dw / |(iw)^2 + lam e^{-iw tau} (iw + beta)|^2 by mpmath (even integrand: 2 x [0, inf))."""
    with mp.workdps(dps):
        lam, beta, tau = mp.mpf(lam), mp.mpf(beta), mp.mpf(tau)

        def integrand(w):
            p = -w**2 + lam * mp.expj(-w * tau) * (1j * w + beta)
            return 1 / abs(p) ** 2

        points = [0, mp.sqrt(lam * beta) / 2, mp.sqrt(lam * beta), 2 * mp.sqrt(lam * beta), lam, 4 * lam, mp.inf]
        points = sorted(set(points))
        return float(2 * mp.quad(integrand, points) / (2 * mp.pi))


def test_small_delay_series_value_at_the_edge_of_its_branch():
    # lam = beta = 1, tau just below the 1e-6 switch: the tau^2 term is 1.5e-12 of the value
    lam, beta, tau = 1.0, 1.0, 0.99e-6
    reference = _variance_by_quadrature(lam, beta, tau)
    value = float(rd.mode_variance(lam, beta, tau))
    assert value == pytest.approx(reference, rel=2e-14, abs=0)


def test_small_delay_series_second_tau_derivative_at_zero():
    # d^2 v / d tau^2 at tau = 0 from mpmath integrals at tau = 0, h, 2h (second difference, error O(h))
    lam, beta, h = 2.0, 0.5, 1e-4
    v = [_variance_by_quadrature(lam, beta, k * h, dps=30) for k in range(3)]
    second = (v[2] - 2 * v[1] + v[0]) / h**2
    hess = float(jax.grad(jax.grad(lambda t: rd.mode_variance(lam, beta, t)))(0.0))
    assert hess == pytest.approx(second, rel=1e-3)


def _shared_reference(min_margin=1e-4):
    path = pathlib.Path(__file__).resolve().parent / "data" / "f_reference_shared.csv"
    with open(path, newline="") as handle:
        rows = list(csv.DictReader(line for line in handle if not line.startswith("#")))
    s1, s2, ref, margin = (np.array([float(r[k]) for r in rows]) for k in ("s1", "s2", "f", "margin_s1"))
    keep = (margin >= min_margin) & (s1 >= 1e-6)
    return s1[keep], s2[keep], ref[keep]


@pytest.mark.parametrize("method, tol", [("lyapunov", 1e-10), ("rational", 1e-7), ("quad", 1e-10)],
                         ids=["m-lyapunov", "m-rational", "m-quad"])   # ids avoid the -k 'not quadrature' of tools/
def test_each_method_dispatches_to_its_own_evaluator(method, tol):
    # the shared mpmath references: the rational approximation is 1e-8-accurate there, the
    # exact methods 1e-10, so a dispatch that sends "quadrature" to "rational" (or back) is caught
    method = "quadrature" if method == "quad" else method
    s1, s2, ref = _shared_reference()
    value = np.asarray(rd.f(s1, s2, method=method))
    err = np.abs(value - ref) / ref
    assert err.max() <= tol
    if method == "rational":   # it is an approximation: not exact everywhere
        assert err.max() > 1e-10


@pytest.mark.parametrize("method", ["lyapunov", "rational", "quad"], ids=["m-lyapunov", "m-rational", "m-quad"])
def test_outside_s_value_inf_and_gradient_zero_for_every_method(method):
    # (2, 0.2): s1 beyond vartheta(0.2) ~ 1.39; (1, 1.2), (1, -0.8): s2 outside (0, 1); (0, 0.2): boundary.
    # The masked branch must be evaluated at a point where every method is finite with a finite gradient.
    method = "quadrature" if method == "quad" else method
    grad = jax.jit(jax.vmap(jax.grad(lambda a, b: rd.f(a, b, method=method), argnums=(0, 1))))
    s1 = np.array([2.0, 1.0, 1.0, 0.0, 3.0])
    s2 = np.array([0.2, 1.2, -0.8, 0.2, -0.5])
    assert np.all(np.isposinf(np.asarray(rd.f(s1, s2, method=method))))
    d1, d2 = (np.asarray(x) for x in grad(s1, s2))
    assert np.all(d1 == 0.0) and np.all(d2 == 0.0)


@pytest.mark.parametrize("lam, beta, tau", [(-1.0, 1.0, 0.1), (1.0, -1.0, 0.1), (1.0, 1.0, -0.1),
                                            (0.0, 1.0, 0.0), (1.0, 0.0, 0.0), (-2.0, 0.5, 0.0),
                                            (-0.5, 1.0, 0.0), (1.0, -0.5, 0.0), (1.0, 1.0, -0.5),
                                            (2.0, 0.5, -2.0), (1.0, -0.5, 0.01), (-0.5, 1.0, 0.01)])
def test_mode_variance_invalid_input_is_inf_with_zero_gradient(lam, beta, tau):
    # lam <= 0, beta <= 0 or tau < 0: +inf, and the safe substitutes keep every gradient exactly 0
    assert float(rd.mode_variance(lam, beta, tau)) == math.inf
    grads = jax.grad(lambda a, b, c: rd.mode_variance(a, b, c), argnums=(0, 1, 2))(lam, beta, tau)
    assert [float(x) for x in grads] == [0.0, 0.0, 0.0]


def test_method_is_keyword_only():
    # documented "keyword-only": a third positional argument is a TypeError, not a method name
    with pytest.raises(TypeError):
        rd.f(1.0, 0.2, "lyapunov")
    with pytest.raises(TypeError):
        rd.mode_variance(1.0, 0.2, 0.1, "lyapunov")


@pytest.mark.parametrize("lam, beta, tau", [(2.0, 0.5, 0.1), (1.0, 1.0, 0.5), (1.0, 1.0, 1.01e-6), (3.0, 0.2, 1e-3)])
def test_mode_variance_with_delay_matches_mpmath(lam, beta, tau):
    # above the 1e-6 switch the exact tau^3 f / (2 pi) is used (the Taylor series is wrong there)
    reference = _variance_by_quadrature(lam, beta, tau, dps=30)
    assert float(rd.mode_variance(lam, beta, tau)) == pytest.approx(reference, rel=1e-10)


# ---------------------------------------------------------------------------------------------------
# kernel/stability.py
#
# Reference: the curved boundary of S is where the normalised characteristic function
# Delta(z) = z^2 + s1 (s2 + z) e^{-z} (tau = 1; paper, proof of Theorem 1) has a root pair +-i w,
# 0 < w < pi/2.  Both unknowns (w and the other coordinate) are found by mpmath.findroot on the
# real and imaginary parts of Delta(i w) = 0; derivatives by mpmath.diff of that solve (60 digits,
# central differences with a step 1e-15 of the distance to the nearest end).  Every test name has
# "stability" in it (tools/cosmic-ray/kernel_stability.toml selects them with -k stability).

def _stability_delta_on_axis(s1, s2, w):
    d = -w**2 + s1 * (s2 + 1j * w) * mp.exp(-1j * w)
    return mp.re(d), mp.im(d)


def _stability_s2_on_boundary(s1):
    """The s2 at which Delta has roots +-i w, 0 < w < pi/2, for this s1 (current mp precision)."""
    s1 = mp.mpf(s1)
    w0 = mp.sqrt(s1) if s1 < 1 else mp.mpf(1.4)   # start: w^2 ~ s1 for small s1
    w, s2 = mp.findroot(lambda w, b: _stability_delta_on_axis(s1, b, w), (w0, mp.cos(w0)))
    assert 0 < w < mp.pi / 2
    return s2


def _stability_s1_on_boundary(s2):
    """The s1 at which Delta has roots +-i w, 0 < w < pi/2, for this s2 (current mp precision)."""
    s2 = mp.mpf(s2)
    w0 = mp.sqrt(3 * (1 - s2)) if s2 > 0.5 else mp.pi / 2 - 2 * s2 / mp.pi
    w, s1 = mp.findroot(lambda w, c: _stability_delta_on_axis(c, s2, w), (w0, w0 * mp.sin(w0)))
    assert 0 < w < mp.pi / 2
    return s1


@functools.lru_cache(maxsize=None)
def _stability_reference(fun, x, end, order=2):
    """[fun(x), fun'(x), ..., fun^(order)(x)] as floats, by mpmath at 60 digits (end: the domain's upper end)."""
    with mp.workdps(60):
        x = mp.mpf(x)
        h = min(x, end - x) * mp.mpf(10) ** -15
        return [float(fun(x))] + [float(mp.diff(fun, x, k, h=h)) for k in range(1, order + 1)]


def _stability_value_and_derivatives(fun):
    first = jax.grad(fun)
    return jax.jit(jax.vmap(lambda x: (fun(x), first(x), jax.grad(first)(x))))


# s1 = 1e-4 ... 2.4e-3: a < 0.05; s2 = 0.9992 ... 1 - 1e-6: a < 0.05 (the Taylor branches)
_STABILITY_S1 = [1e-4, 1e-3, 2.4e-3, 2.6e-3, 0.1, 0.5, 1.0, 1.3, 1.5, 1.57]
_STABILITY_S2 = [1e-12, 1e-6, 0.01, 0.3, 0.5, 0.9, 0.999, 0.9992, 0.9995, 1 - 1e-6]


def test_stability_boundary_s2_and_its_derivatives_match_characteristic_roots():
    # max_stable_s2 is the s2 of the imaginary-axis crossing; second derivatives lose ~1e-8 at
    # s1 = 1e-4 (a / tan a cancels in its derivatives), hence the looser second tolerance there
    ref = np.array([_stability_reference(_stability_s2_on_boundary, s, math.pi / 2) for s in _STABILITY_S1])
    got = np.array(_stability_value_and_derivatives(rd.max_stable_s2)(np.array(_STABILITY_S1))).T
    np.testing.assert_allclose(got[:, 0], ref[:, 0], rtol=2e-14, atol=2e-16)   # s2(1.57) = 1.2e-3 (1e-16 abs)
    np.testing.assert_allclose(got[:, 1], ref[:, 1], rtol=1e-11, atol=0)
    np.testing.assert_allclose(got[:, 2], ref[:, 2], rtol=1e-7, atol=0)
    np.testing.assert_allclose(got[4:, 2], ref[4:, 2], rtol=1e-12, atol=0)


def test_stability_boundary_s1_and_its_derivatives_match_characteristic_roots():
    ref = np.array([_stability_reference(_stability_s1_on_boundary, s, 1.0) for s in _STABILITY_S2])
    got = np.array(_stability_value_and_derivatives(rd.max_stable_s1)(np.array(_STABILITY_S2))).T
    np.testing.assert_allclose(got[:, 0], ref[:, 0], rtol=2e-14, atol=0)
    np.testing.assert_allclose(got[:, 1], ref[:, 1], rtol=1e-13, atol=0)
    np.testing.assert_allclose(got[:, 2], ref[:, 2], rtol=1e-9, atol=0)


def test_stability_max_stable_s1_derivatives_match_characteristic_roots():
    # value, slope and curvature of the boundary from one solve (the design layer's stability constraint)
    from riskdesign.kernel.stability import max_stable_s1_derivatives

    ref = np.array([_stability_reference(_stability_s1_on_boundary, s, 1.0) for s in _STABILITY_S2])
    got = np.array(max_stable_s1_derivatives(np.array(_STABILITY_S2))).T
    np.testing.assert_allclose(got[:, 0], ref[:, 0], rtol=2e-14, atol=0)
    np.testing.assert_allclose(got[:, 1], ref[:, 1], rtol=1e-13, atol=0)
    np.testing.assert_allclose(got[:, 2], ref[:, 2], rtol=1e-9, atol=0)


def test_stability_functions_flat_beyond_the_ends():
    # documented constants outside (0, pi/2) and (0, 1) carry a zero derivative (the solves' custom
    # JVP rules do not see the clipping, so a wrong "inside" mask would leak -3 = ds1/ds2 at s2 -> 1)
    s2 = np.array([1.0, 1.2, 1.5, 3.0, 0.0, -0.5])
    value, first, second = _stability_value_and_derivatives(rd.max_stable_s1)(s2)
    np.testing.assert_array_equal(np.asarray(value), [0.0] * 4 + [math.pi / 2] * 2)
    np.testing.assert_array_equal(np.asarray(first), 0.0)
    np.testing.assert_array_equal(np.asarray(second), 0.0)
    s1 = np.array([math.pi / 2, 1.6, 2.0, 10.0, 0.0, -1.0])
    value, first, second = _stability_value_and_derivatives(rd.max_stable_s2)(s1)
    np.testing.assert_array_equal(np.asarray(value), 0.0)
    np.testing.assert_array_equal(np.asarray(first), 0.0)
    np.testing.assert_array_equal(np.asarray(second), 0.0)
    assert np.isnan(float(rd.max_stable_s1(math.nan))) and np.isnan(float(rd.max_stable_s2(math.nan)))


def test_stability_boundary_derivatives_at_s2_one_are_the_limits():
    # near s2 = 1: a^2 = 3u - 3u^2/5 + ..., s1 = a sin a = 3u - 21u^2/10 + ... (u = 1 - s2, from the
    # series of a cot a and a sin a), so s1 -> 0 and ds1/ds2 -> -3 at s2 = 1 and beyond (the input is
    # clipped to just below 1: the design layer may evaluate the constraint there; finite, not NaN).
    # The curvature there is the limit -21/5 (tests below).
    from riskdesign.kernel.stability import max_stable_s1_derivatives

    value, slope, curvature = (np.asarray(x) for x in max_stable_s1_derivatives(np.array([1.0, 1.5])))
    np.testing.assert_allclose(value, 0.0, rtol=0, atol=1e-15)
    np.testing.assert_allclose(slope, -3.0, rtol=1e-12)
    assert np.isfinite(curvature).all()


@pytest.mark.parametrize("u", [1e-14, 1e-9, 1e-5, 3e-4, 4e-4, 1e-3])
def test_stability_curvature_close_to_s2_one(u):
    # the AD quotient cancels as a -> 0 (it gave -4.26 at u = 1e-14, -0.0 at 2^-53): a series in a^2 there,
    # switched at a^2 = 1e-3 (u ~ 3.3e-4); both sides against mpmath
    from riskdesign.kernel.stability import max_stable_s1_derivatives

    ref = _stability_reference(_stability_s1_on_boundary, 1 - u, 1.0)
    assert float(max_stable_s1_derivatives(1 - u)[2]) == pytest.approx(ref[2], rel=1e-9)


def test_stability_curvature_at_s2_one_is_the_limit():
    from riskdesign.kernel.stability import max_stable_s1_derivatives

    curvature = np.asarray(max_stable_s1_derivatives(np.array([1 - 2.0**-53, 1.0, 1.5]))[2])
    np.testing.assert_allclose(curvature, -21 / 5, rtol=1e-14)


_STABILITY_MARGIN_POINTS = [(1.0, 0.5), (0.2, 0.9995), (1.5, 1e-6), (0.001, 0.3), (1.2, 0.5)]


def test_stability_margin_and_its_gradient_match_characteristic_roots():
    # inside the quadrant: margin = s1_boundary(s2) - s1, gradient (-1, s1_boundary'(s2))
    s1, s2 = (np.array(c) for c in zip(*_STABILITY_MARGIN_POINTS))
    ref = np.array([_stability_reference(_stability_s1_on_boundary, b, 1.0, order=1) for b in s2])
    margin = jax.jit(jax.vmap(jax.value_and_grad(rd.stability_margin, argnums=(0, 1))))
    value, (d1, d2) = margin(s1, s2)
    np.testing.assert_allclose(np.asarray(value), ref[:, 0] - s1, rtol=1e-13, atol=1e-16)
    np.testing.assert_array_equal(np.asarray(d1), -1.0)
    np.testing.assert_allclose(np.asarray(d2), ref[:, 1], rtol=1e-12)


def test_stability_margin_off_the_quadrant_value_and_gradient():
    # s2 >= 1: -s1 (gradient (-1, 0)); s1 <= 0 or s2 <= 0: min(s1, s2) (gradient of the smaller one)
    s1 = np.array([0.5, 0.5, -0.3, 0.4, -0.2, 0.0])
    s2 = np.array([1.0, 1.5, 0.5, -0.1, -0.4, 0.7])
    margin = jax.jit(jax.vmap(jax.value_and_grad(rd.stability_margin, argnums=(0, 1))))
    value, (d1, d2) = margin(s1, s2)
    np.testing.assert_array_equal(np.asarray(value), [-0.5, -0.5, -0.3, -0.1, -0.4, 0.0])
    np.testing.assert_array_equal(np.asarray(d1), [-1.0, -1.0, 1.0, 0.0, 0.0, 1.0])
    np.testing.assert_array_equal(np.asarray(d2), [0.0, 0.0, 0.0, 1.0, 1.0, 0.0])
    assert np.isnan(np.asarray(rd.stability_margin([math.nan, 0.5], [0.5, math.nan]))).all()


def test_stability_membership_on_either_side_of_the_characteristic_boundary():
    # 1e-12 (relative) inside / outside the crossing curve, also on the series branch and near pi/2
    s2 = np.array([1e-12, 0.01, 0.5, 0.9, 0.9995, 1 - 1e-6])
    with mp.workdps(40):
        edge = np.array([float(_stability_s1_on_boundary(b)) for b in s2])
    assert np.asarray(rd.in_stability_region(edge * (1 - 1e-12), s2)).all()
    assert not np.asarray(rd.in_stability_region(edge * (1 + 1e-12), s2)).any()
    assert rd.in_stability_region([0.0, 0.5, 0.5, math.nan], [0.5, 0.0, 1.0, 0.5]).tolist() == [False] * 4


@pytest.mark.parametrize("power", [0, 1, 3])
def test_stability_delay_power_times_value_and_gradient(power):
    # tau^p v and its gradient (p tau^(p-1) v, tau^p); +inf stays +inf with zero gradient
    from riskdesign.kernel.stability import delay_power_times

    fun = jax.value_and_grad(lambda t, v: delay_power_times(t, v, power), argnums=(0, 1))
    value, (dt, dv) = fun(0.7, 2.5)
    assert float(value) == pytest.approx(0.7**power * 2.5, rel=1e-15)
    assert float(dt) == pytest.approx(power * 0.7 ** (power - 1) * 2.5, rel=1e-15)
    assert float(dv) == pytest.approx(0.7**power, rel=1e-15)
    value, (dt, dv) = fun(0.7, math.inf)
    assert float(value) == math.inf and float(dt) == 0.0   # d/dv is 1 (the value itself is returned)


def test_stability_boundary_s2_at_the_last_floats_below_half_pi():
    # s1 within 7 ulp of pi/2: s2 = a cot a ~ (pi/2)(pi/2 - s1) ~ 1e-15; float64 resolves it only to
    # ~2e-15 absolute (the solve clips s1 to pi/2 (1 - 1e-15) there), and the second derivative
    # (-pi^2/2 + ... = -4.467 by mpmath) to ~1 % -- which the clipping keeps
    s1 = [float(np.pi / 2)]
    for _ in range(6):
        s1.append(float(np.nextafter(s1[-1], 0.0)))
    s1 = np.array(s1[1:])
    with mp.workdps(60):
        ref = [_stability_reference(_stability_s2_on_boundary, x, mp.pi / 2) for x in s1]
    value, _, second = _stability_value_and_derivatives(rd.max_stable_s2)(s1)
    np.testing.assert_allclose(np.asarray(value), [r[0] for r in ref], rtol=0, atol=3e-15)
    np.testing.assert_allclose(np.asarray(second), [r[2] for r in ref], rtol=1e-2)


# ----------------------------------------------------------------------------- kernel/roots.py
# Reference: the roots of the tau-scaled characteristic function g(z) = z^2 + s1 (s2 + z) e^{-z}
# (Delta(s) with z = s tau, s1 = lam tau, s2 = beta tau; paper, proof of Theorem 1) found by
# mpmath.findroot (30 digits) from a coarse grid of starts, never by riskdesign.  Every test name has
# "kernel_roots" in it (tools/cosmic-ray/kernel_roots.toml selects them with -k kernel_roots).


@functools.cache
def _kernel_roots_reference(s1, s2, imag_max):
    """Roots of g with 0 <= Im z <= imag_max (and conjugates), by decreasing real part, upper first."""
    found = []
    with mp.workdps(30):
        def g(z):
            return z * z + s1 * (s2 + z) * mp.exp(-z)

        for re in (-6.0, -3.0, 0.0):
            for im in np.arange(0.0, imag_max + 0.1, 1.0):
                try:
                    z = complex(mp.findroot(g, mp.mpc(re, im), tol=1e-25, maxsteps=60))
                except (ValueError, ZeroDivisionError):  # no convergence from this start
                    continue
                z = complex(z.real, 0.0) if abs(z.imag) < 1e-20 else z
                if 0 <= z.imag <= imag_max and all(abs(z - r) > 1e-9 * max(1.0, abs(z)) for r in found):
                    found.append(z)
    upper = np.array(found)
    both = np.concatenate([upper, upper[upper.imag > 0].conj()])
    return both[np.lexsort((-both.imag, -both.real))]


def test_kernel_roots_reference_has_the_expected_roots():
    # (1, 0.5): one pair near the axis, one real root, then a pair per 2 pi up to Im 60
    ref = _kernel_roots_reference(1.0, 0.5, 60.0)
    assert len(ref) == 21 and ref[2].imag == 0.0
    np.testing.assert_allclose(ref[:2], [-0.0312202 + 1.11788293j, -0.0312202 - 1.11788293j], atol=1e-8)


@pytest.mark.parametrize("phase", [0.0, 0.5 * np.pi, np.pi, 1.5 * np.pi])
def test_kernel_roots_newton_refine_converges_from_perturbed_starts(phase):
    # starts 3 % (of max(1, |z|)) off every root up to |z| = 58: 30 Newton steps must reach the
    # root to rounding and pass the residual test (|g| <= 1e-10 (|z|^2 + ...) even at |z| = 58)
    from riskdesign.kernel.roots import _newton_refine

    ref = _kernel_roots_reference(1.0, 0.5, 60.0)
    start = ref + 0.03 * np.exp(1j * phase) * np.maximum(1.0, np.abs(ref))
    got = _newton_refine(start, 1.0, 0.5)
    np.testing.assert_allclose(got, ref, rtol=1e-14, atol=1e-14)


def test_kernel_roots_newton_refine_trust_region_scale():
    # accepted iff the root is within 0.05 max(1, |z0|) of the start: the real root -0.778 (|z0| < 1,
    # radius 0.05) from 0.045 and 0.07 to its right, and the root -2.07 + 7.52i (|z0| ~ 7.8, radius 0.39)
    # from 0.3 to its right
    from riskdesign.kernel.roots import _newton_refine

    ref = _kernel_roots_reference(1.0, 0.5, 60.0)
    real_root, pair_root = ref[2], ref[3]
    start = np.array([real_root + 0.045, real_root + 0.07, pair_root + 0.3])
    got = _newton_refine(start, 1.0, 0.5)
    np.testing.assert_allclose(got[[0, 2]], [real_root, pair_root], rtol=1e-14, atol=1e-15)
    assert np.isnan(got[1])


def test_kernel_roots_newton_refine_rejects_a_jump_and_a_failure():
    # midway between the roots at Im 7.5 and 13.9 Newton lands on one of them, 3.2 away (> 0.05 |z0|):
    # NaN; from z0 = -40 (|g| ~ 1e17) it does not converge in 30 steps: NaN
    from riskdesign.kernel.roots import _newton_refine

    ref = _kernel_roots_reference(1.0, 0.5, 60.0)
    got = _newton_refine(np.array([(ref[3] + ref[5]) / 2, -40.0 + 0.0j]), 1.0, 0.5)
    assert np.all(np.isnan(got))


@pytest.mark.parametrize(("k", "length"), [(1, 2), (2, 2), (3, 3), (4, 5), (5, 5)])
def test_kernel_roots_take_rightmost_exact_length_and_values(k, length):
    # (1, 0.5, tau = 1): pair, real root, pair, pair ...: the k-th root's partner is kept, nothing more
    ref = _kernel_roots_reference(1.0, 0.5, 60.0)
    got = rd.rightmost_roots(1.0, 0.5, 1.0, k=k)
    assert got.shape == (length,)
    np.testing.assert_allclose(got, ref[:length], rtol=1e-13, atol=1e-14)


@pytest.mark.parametrize("k", [1, 2])
def test_kernel_roots_take_rightmost_keeps_a_slow_pair_together(k):
    # (0.1, 0.5, tau = 1): the rightmost pair is -0.026 +- 0.231i (Im < 1): k = 1 still returns both
    ref = _kernel_roots_reference(0.1, 0.5, 10.0)
    got = rd.rightmost_roots(0.1, 0.5, 1.0, k=k)
    assert got.shape == (2,)
    np.testing.assert_allclose(got, ref[:2], rtol=1e-13, atol=1e-14)


def test_kernel_roots_newton_refine_rejects_a_stationary_start():
    # s2 = 1: g'(0) = s1 (1 - s2) = 0 exactly, so Newton cannot move from z0 = 0, where g = s1 s2 = 1;
    # the start stays near itself but is no root (|g| = 1 = the scale): NaN
    from riskdesign.kernel.roots import _newton_refine

    assert np.isnan(_newton_refine(np.array([0.0 + 0.0j]), 1.0, 1.0)[0])


def test_kernel_roots_newton_refine_keeps_an_exact_double_root():
    # s1 = 0 (allowed off the positive quadrant): g = z^2, whose double root 0 has g = g' = 0 exactly;
    # the step is skipped where g' = 0 and z0 = 0 is returned as a root (g(0) = 0 <= any tolerance)
    from riskdesign.kernel.roots import _newton_refine

    assert _newton_refine(np.array([0.0 + 0.0j]), 0.0, 0.5)[0] == 0.0


def test_kernel_roots_newton_refine_trust_radius_is_inclusive():
    # s2 = 0: g = z (z + s1 e^{-z}) has the simple root 0, which Newton reaches exactly (0.0) from
    # +-0.05 and 0.05i: a displacement of exactly the radius 0.05 max(1, |z0|) = 0.05 is accepted
    # ("further than" it is a jump), 0.0500001 is not
    from riskdesign.kernel.roots import _newton_refine

    got = _newton_refine(np.array([0.05 + 0.0j, -0.05 + 0.0j, 0.05j, 0.0500001 + 0.0j]), 1.0, 0.0)
    np.testing.assert_array_equal(got[:3], [0.0, 0.0, 0.0])
    assert np.isnan(got[3])


@pytest.mark.parametrize(
    ("candidates", "expected"),
    [
        # |Im z| <= 1e-12 max(1, |z|) is a real root (imaginary part exactly 0), listed once
        ([-0.5 + 1e-14j, -0.5 - 1e-14j], [-0.5]),
        ([-10.0 + 5e-12j, -10.0 - 5e-12j], [-10.0]),  # 5e-12 <= 1e-12 * 10
        # 1.5e-12 > 1e-12 * max(1, 0.5): a pair, rebuilt as exact conjugates
        ([-0.5 + 1.5e-12j, -0.5 - 1.5e-12j], [-0.5 + 1.5e-12j, -0.5 - 1.5e-12j]),
        # repeats within 1e-8 max(1, |r|) of a root already kept are one root; NaN (failures) dropped
        ([-0.5 + 0j, -0.5 + 5e-9, np.nan, -0.5 + 2e-8], [-0.5, -0.5 + 2e-8]),
        ([-20.0 + 0j, -20.0 + 1.5e-7, -20.0 + 3e-7], [-20.0, -20.0 + 3e-7]),
        ([1j, 1e-9 + 1j, -1j], [1j, -1j]),
        # both thresholds are inclusive: |Im z| = 1e-12 is real, |z - r| = 1e-8 (r = 0) a repeat
        ([-0.5 + 1e-12j, -0.5 - 1e-12j], [-0.5]),
        ([0j, 1e-8 + 0j], [0.0]),
    ],
)
def test_kernel_roots_distinct_roots_snaps_merges_and_conjugates(candidates, expected):
    from riskdesign.kernel.roots import _distinct_roots

    got = _distinct_roots(np.array(candidates, dtype=np.complex128))
    np.testing.assert_array_equal(got, np.array(expected, dtype=np.complex128))
    assert np.all(got.imag[np.abs(got.imag) < 1e-12] == 0.0)
