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
import math
import pathlib

import jax
import numpy as np
import pytest

import riskdesign as rd
from quad_reference import scipy_reference

DATA = pathlib.Path(__file__).resolve().parent / "data"


def _read(name):
    with open(DATA / name, newline="") as handle:
        return list(csv.DictReader(line for line in handle if not line.startswith("#")))


def _f(a, b):
    return rd.f(a, b, method="quadrature")


_F = jax.jit(_f)
_GRAD = jax.jit(jax.vmap(jax.grad(_f, argnums=(0, 1))))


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
        f_ref, d1_ref, d2_ref = scipy_reference(*point)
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
