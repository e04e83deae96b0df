"""Strength tests of riskdesign.kernel (issue 16: mutation testing).

Each test checks a value against an independent reference (mpmath quadrature
of the defining integral, closed forms), chosen to kill a mutant that the rest
of the suite let survive.
"""

from __future__ import annotations

import csv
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
