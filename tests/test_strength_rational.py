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
import math
import pathlib

import jax
import numpy as np
import pytest
import scipy.optimize

import riskdesign as rd
from quad_reference import scipy_reference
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


def _scipy_reference(s1, s2):
    """(f, df/ds1) by scipy.integrate.quad (tests/quad_reference.py)."""
    return scipy_reference(s1, s2)[:2]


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
