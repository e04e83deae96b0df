"""Strength tests of riskdesign.kernel._quadrature (issue 16: mutation testing).

The module is reached through ``rd.f(s1, s2, method="quadrature")`` (core.raw_function) and its
``f_quadrature_raw``.  Each test checks a value against an independent reference: the mpmath values of
tests/data (f_reference_shared.csv, f_reference_extra.csv: 30-digit quadrature with breakpoints at the
peaks), or scipy.integrate.quad of the defining integral and of the s1, s2 derivatives of its integrand,
with breakpoints at the peaks (the characteristic roots, found by mpmath.findroot on
s^2 e^s + s1 (s2 + s) = 0) and the far tail in closed form; chosen to kill mutants that the rest of the
suite let survive.
"""

from __future__ import annotations

import csv
import functools
import math
import pathlib
import warnings

import jax
import mpmath as mp
import numpy as np
import pytest
from scipy.integrate import IntegrationWarning, quad

import riskdesign as rd

DATA = pathlib.Path(__file__).resolve().parent / "data"


def _read(name):
    with open(DATA / name, newline="") as handle:
        return list(csv.DictReader(line for line in handle if not line.startswith("#")))


def _f(a, b):
    return rd.f(a, b, method="quadrature")


_F = jax.jit(_f)
_GRAD = jax.jit(jax.vmap(jax.grad(_f, argnums=(0, 1))))


# --- an independent reference: scipy.integrate.quad with breakpoints at the peaks ----------------------

_R_OSC, _PERIODS = 40.0, 40
_R_FAR = _R_OSC + 2 * math.pi * _PERIODS


def _peaks(s1, s2):
    """(Im, |Re|) of the roots of s^2 e^s + s1 (s2 + s) with Re > -2, 0 < Im < 40 (mpmath.findroot)."""
    def g(s):
        return s * s * mp.exp(s) + s1 * (s2 + s)

    starts = [mp.mpc(-s1 * (1 - s2) / 2, math.sqrt(s1 * s2))] + [mp.mpc(-0.01, a / 10) for a in range(1, 16, 2)]
    starts += [mp.mpc(-math.log(y * y / s1) if y > 2 else -0.5, y) for y in np.arange(2, _R_OSC, math.pi / 2)]
    found = []
    with mp.workdps(30):
        for z in starts:
            try:
                s = mp.findroot(g, z)
            except (ValueError, ZeroDivisionError):
                continue
            if s.real > -2 and 0 < abs(s.imag) < _R_OSC and all(abs(s - t) > 1e-12 for t in found):
                found.append(s)
    return [(float(abs(s.imag)), float(abs(s.real))) for s in found]


@functools.lru_cache(maxsize=None)
def _scipy_reference(s1, s2):
    """(f, df/ds1, df/ds2) = 2 int_0^inf (1/D, d(1/D)/ds1, d(1/D)/ds2) dr by scipy.integrate.quad.

    Breakpoints at the peaks (roots) +- k |Re|, at k s2 and k sqrt(s1 s2) (the peak at 0), one per period
    from 40 to 40 + 80 pi; beyond, the leading terms of 1/D = r^-4 (1 + 2 s1 sin r / r + s1^2 / r^2 + ...)
    in closed form (remainder < 1e-15 of f).  The naive formula of D loses digits only near the boundary
    of S; the points used here are at margin >= 0.05 (measured agreement with the mpmath references of
    tests/data: <= 4e-15 at their generic points).
    """
    points = {0.0, _R_OSC}
    for width in (s2, math.sqrt(s1 * s2)):
        points.update(k * width for k in (1, 3, 10, 30, 100, 300) if k * width < _R_OSC)
    for omega, gamma in _peaks(s1, s2):
        points.add(omega)
        points.update(x for k in (1, 3, 10, 30, 100) for x in (omega - k * gamma, omega + k * gamma) if 0 < x < _R_OSC)
    points = sorted(points) + [_R_OSC + 2 * math.pi * k for k in range(1, _PERIODS + 1)]

    def integrand(r, kind):
        re, im = s1 * s2 - r * r * math.cos(r), r * (s1 - r * math.sin(r))
        d = re * re + im * im
        return (1 / d, -2 * (re * s2 + im * r) / d**2, -2 * re * s1 / d**2)[kind]

    big = _R_FAR
    tails = (1 / (3 * big**3) + s1**2 / (5 * big**5) + 2 * s1 * math.cos(big) / big**5,
             2 * s1 / (5 * big**5) + 2 * math.cos(big) / big**5, 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IntegrationWarning)  # "roundoff detected": asked for 1.2e-14
        return tuple(
            2 * (math.fsum(quad(integrand, a, b, args=(kind,), epsabs=0, epsrel=1.2e-14, limit=500)[0]
                           for a, b in zip(points[:-1], points[1:])) + tails[kind])
            for kind in range(3))


# points inside S at margin >= 0.05: generic, both root regimes (complex principal root; only real ones
# found, e.g. (0.6, 0.1), where the nodes fall back to the scale gamma0), small s1, small s2, s2 near 1
_GRID = [(0.6, 0.1), (0.5, 0.01), (0.3, 1e-3), (0.05, 1e-3), (1e-3, 1e-4), (0.45, 0.2), (0.69, 0.22),
         (1.2, 0.05), (1.0, 0.3), (0.2, 0.6), (0.02, 0.9), (1e-3, 0.5), (0.8, 0.5), (0.4, 0.8), (1.45, 0.1),
         (1e-2, 1e-2), (3e-3, 2e-2)]


def test_quadrature_values_and_gradients_match_scipy_on_a_grid():
    """scipy.integrate.quad of 1/D and of its s1, s2 derivatives with breakpoints at the peaks (measured <= 4e-14)."""
    s1, s2 = (np.array(x) for x in zip(*_GRID))
    value = np.asarray(_F(s1, s2))
    d1, d2 = (np.asarray(x) for x in _GRAD(s1, s2))
    for i, point in enumerate(_GRID):
        f_ref, d1_ref, d2_ref = _scipy_reference(*point)
        norm = math.hypot(d1_ref, d2_ref)
        assert value[i] == pytest.approx(f_ref, rel=2e-13, abs=0), point
        assert abs(d1[i] - d1_ref) <= 1e-12 * norm, point
        assert abs(d2[i] - d2_ref) <= 1e-12 * norm, point


def test_quadrature_shared_reference_to_near_float_resolution_away_from_the_boundary():
    """The 30-digit mpmath values of tests/data/f_reference_shared.csv at margin >= 0.1 (measured max 5.1e-14)."""
    rows = [r for r in _read("f_reference_shared.csv") if float(r["margin_s1"]) >= 0.1]
    s1, s2, ref = (np.array([float(r[k]) for r in rows]) for k in ("s1", "s2", "f"))
    assert len(rows) >= 50
    np.testing.assert_allclose(np.asarray(_F(s1, s2)), ref, rtol=2e-13, atol=0)


def test_quadrature_generic_gradients_match_mpmath_derivative_integrals():
    """The generic rows of tests/data/f_reference_extra.csv (mpmath integrals of the derivative of 1/D)."""
    rows = [r for r in _read("f_reference_extra.csv") if r["kind"] == "generic"]
    s1, s2 = (np.array([float(r[k]) for r in rows]) for k in ("s1", "s2"))
    d1, d2 = (np.asarray(x) for x in _GRAD(s1, s2))
    np.testing.assert_allclose(np.asarray(_F(s1, s2)), [float(r["f"]) for r in rows], rtol=1e-13)
    np.testing.assert_allclose(d1, [float(r["df_ds1"]) for r in rows], rtol=1e-13)
    np.testing.assert_allclose(d2, [float(r["df_ds2"]) for r in rows], rtol=1e-13)
