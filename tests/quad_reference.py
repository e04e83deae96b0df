"""An independent reference of f and its gradient: scipy.integrate.quad of the defining integral.

f(s1, s2) = 2 int_0^inf dr / D(r), D = (s1 s2 - r^2 cos r)^2 + r^2 (s1 - r sin r)^2, and the integrals of
the s1, s2 derivatives of 1/D, with breakpoints at the peaks (the characteristic roots, found by
mpmath.findroot on s^2 e^s + s1 (s2 + s) = 0) and the far tail in closed form.  Nothing here uses
riskdesign.  Used by tests/test_strength_quadrature.py and tests/test_strength_rational.py.
"""

from __future__ import annotations

import functools
import math
import warnings

import mpmath as mp
import numpy as np
from scipy.integrate import IntegrationWarning, quad

__all__ = ["scipy_reference"]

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
def scipy_reference(s1, s2):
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
