"""Strength tests of riskdesign.kernel.rational (issue 16: mutation testing).

``rd.f(s1, s2, method="rational")`` calls ``f_rational_raw``: the corrected Appendix A form
sum_k alpha_k(s2) s1^k / (s1^2 (s1 - p(s2))) with the alphas of a fitted table on the s2 grid
0.1 + 0.0025 j (j = 0..320), cubic Lagrange interpolation in s2 between grid nodes.  References: scipy.integrate.quad
of the defining integral of f with breakpoints at the peaks (roots of the characteristic equation found by
mpmath.findroot), the 30-digit mpmath values of tests/data, the boundary of S by brentq on a cot a = s2, and a
numpy Lagrange interpolation of the table (the definition of the interpolation step).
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
import scipy.optimize
from scipy.integrate import IntegrationWarning, quad

import riskdesign as rd
from riskdesign.kernel import rational

DATA = pathlib.Path(__file__).resolve().parent / "data"
GRID = np.linspace(0.1, 0.9, 321)  # the documented table grid (step 0.0025)


def _f(a, b):
    return rd.f(a, b, method="rational")


_F = jax.jit(_f)
_GRAD = jax.jit(jax.vmap(jax.grad(_f, argnums=(0, 1))))


def _boundary(s2):
    """a sin a with a cot a = s2 (brentq): the pole of the corrected form."""
    a = scipy.optimize.brentq(lambda x: x / math.tan(x) - s2, 1e-12, math.pi / 2 - 1e-15, xtol=1e-16, rtol=1e-15)
    return a * math.sin(a)


def _fit_interval(s2):
    return 0.1, _boundary(s2) - 0.05


# --- scipy.integrate.quad reference of f and df/ds1 (as in tests/test_strength_quadrature.py) ------------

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
    """(f, df/ds1) = 2 int_0^inf (1/D, d(1/D)/ds1) dr, breakpoints at the peaks, far tail in closed form.

    Measured against the mpmath values of tests/data/f_reference_extra.csv: <= 4e-15 at its generic points.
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
        return 1 / d if kind == 0 else -2 * (re * s2 + im * r) / d**2

    big = _R_FAR
    tails = (1 / (3 * big**3) + s1**2 / (5 * big**5) + 2 * s1 * math.cos(big) / big**5,
             2 * s1 / (5 * big**5) + 2 * math.cos(big) / big**5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IntegrationWarning)  # "roundoff detected": asked for 1.2e-14
        return tuple(
            2 * (math.fsum(quad(integrand, a, b, args=(kind,), epsabs=0, epsrel=1.2e-14, limit=500)[0]
                           for a, b in zip(points[:-1], points[1:])) + tails[kind])
            for kind in range(2))


def _points(s2_values, fractions=(0.0, 0.3, 0.7, 0.98)):
    out = []
    for s2 in s2_values:
        lo, hi = _fit_interval(s2)
        out += [(lo + x * (hi - lo), s2) for x in fractions]
    return out


def test_rational_at_table_nodes_matches_scipy_quadrature_to_1e_9():
    """At s2 on the table grid (no interpolation) the projection is ~1e-10-accurate: scipy.integrate.quad of f."""
    points = _points(GRID[[0, 1, 40, 160, 260, 319, 320]])
    s1, s2 = (np.array(x) for x in zip(*points))
    assert np.all(np.asarray(rational.rational_valid(s1, s2)))
    value = np.asarray(_F(s1, s2))
    d1 = np.asarray(_GRAD(s1, s2)[0])
    for i, point in enumerate(points):
        f_ref, d1_ref = _scipy_reference(*point)
        assert value[i] == pytest.approx(f_ref, rel=1e-9, abs=0), point  # measured <= 8e-11
        assert d1[i] == pytest.approx(d1_ref, rel=5e-9, abs=0), point  # measured <= 5e-10


def test_rational_between_table_nodes_within_its_measured_error():
    """Between grid nodes (largest interpolation error near s2 = 0.101): scipy.integrate.quad of f, 4e-7 (measured 3.2e-7)."""
    points = _points([0.10125, 0.10625, 0.2011, 0.37023, 0.55555, 0.8987, 0.89975])
    s1, s2 = (np.array(x) for x in zip(*points))
    value = np.asarray(_F(s1, s2))
    for i, point in enumerate(points):
        assert value[i] == pytest.approx(_scipy_reference(*point)[0], rel=4e-7, abs=0), point


def _lagrange_alphas(s2):
    """The table's alphas at s2 by numpy: the cubic through the 4 grid nodes around s2 (first/last 4 at the ends)."""
    _, alphas = rational._table()
    j = int(math.floor((s2 - 0.1) / 0.0025))
    start = min(max(j - 1, 0), GRID.size - 4)
    nodes = GRID[start:start + 4]
    weights = [np.prod([(s2 - nodes[k]) / (nodes[m] - nodes[k]) for k in range(4) if k != m]) for m in range(4)]
    return np.dot(weights, alphas[start:start + 4])


@pytest.mark.parametrize("s2", [0.1001, 0.10125, 0.1024, 0.33333, 0.5012, 0.7777, 0.89875, 0.8999])
def test_rational_value_is_the_rational_form_with_lagrange_interpolated_coefficients(s2):
    """f_rational_raw = sum alpha_k s1^k / (s1^2 (s1 - p)): numpy Lagrange of the table, pole by brentq (1e-12)."""
    alpha, pole = _lagrange_alphas(s2), _boundary(s2)
    lo, hi = _fit_interval(s2)
    s1 = lo + (hi - lo) * np.array([0.0, 0.25, 0.5, 0.75, 0.98])
    expected = np.polynomial.polynomial.polyval(s1, alpha) / (s1**2 * (s1 - pole))
    np.testing.assert_allclose(np.asarray(_F(s1, np.full_like(s1, s2))), expected, rtol=1e-12, atol=0)


def test_rational_shared_reference_in_the_validity_set():
    """The 30-digit mpmath values of tests/data/f_reference_shared.csv inside the validity set (4e-7)."""
    with open(DATA / "f_reference_shared.csv", newline="") as handle:
        rows = list(csv.DictReader(line for line in handle if not line.startswith("#")))
    s1, s2, ref = (np.array([float(r[k]) for r in rows]) for k in ("s1", "s2", "f"))
    valid = np.asarray(rational.rational_valid(s1, s2))
    assert valid.sum() >= 10
    np.testing.assert_allclose(np.asarray(_F(s1[valid], s2[valid])), ref[valid], rtol=4e-7, atol=0)
