"""Generate ``f_reference_extra.csv``: independent high-precision values of f.

f(s1, s2) = int_R dr / ((s1 s2 - r^2 cos r)^2 + r^2 (s1 - r sin r)^2)
and its partial derivatives (the integrals of the analytic derivatives of the
integrand), by mpmath at ``mp.dps = 30`` (independent of riskdesign: only
mpmath is used, also for the stability boundary and the roots).

Plain adaptive quadrature is wrong near the boundary of S because the
integrand has a Lorentzian peak of width ~ |Re root|.  So the characteristic
roots of Delta(s) = s^2 + s1 (s2 + s) e^{-s} near the imaginary axis are
found with ``mp.findroot`` from several starts, and the integration interval
is split at r = Im(root) and at Im(root) +- k |Re(root)| (tanh-sinh then
clusters its nodes at the peak).  From r = 40 to r = 40 + 120 pi the
integral is split at every period; beyond, the first terms of the expansion
1/D = r^-4 (1 + 2 s1 sin r / r + ...) are integrated analytically (absolute
error < 1e-16).  Each value is computed twice (with and without the extra
breakpoints around the peaks); the relative difference is stored in
``est_rel_err``.

Run from the repository root (a few minutes, two processes)::

    python tests/data/make_f_reference.py

Columns: kind, s1, s2, margin_s1, f, df_ds1, df_ds2, est_rel_err.
"""

from __future__ import annotations

import csv
import multiprocessing
import pathlib
import time

import mpmath as mp

DPS = 30
OUT = pathlib.Path(__file__).with_name("f_reference_extra.csv")
R_OSC = 40
N_PERIODS = 60
R_FAR = R_OSC + 2 * mp.pi * N_PERIODS


def boundary_s1(s2):
    """Largest stable s1 at s2: a sin a with a cot a = s2, a in (0, pi/2)."""
    a = mp.findroot(lambda a: a * mp.cot(a) - s2, mp.sqrt(3 * (1 - s2)) if s2 > 0.5 else mp.pi / 2 * (1 - s2))
    return a * mp.sin(a)


def boundary_s2(s1):
    """Largest stable s2 at s1: a cot a with a sin a = s1."""
    a = mp.findroot(lambda a: a * mp.sin(a) - s1, mp.sqrt(s1) if s1 < 1 else mp.mpf(1.2))
    return a * mp.cot(a)


def roots_near_axis(s1, s2):
    """Distinct roots of Delta with Re > -1 found from several starting points."""
    delta = lambda s: s * s * mp.exp(s) + s1 * (s2 + s)  # noqa: E731  (= e^s Delta)
    starts = [mp.mpc(-s2, 0), mp.mpc(-s1, 0), mp.mpc(-s1 * (1 - s2) / 2, mp.sqrt(s1 * s2))]
    for a in (mp.mpf(x) / 10 for x in range(1, 16, 2)):
        starts.append(mp.mpc(-0.01, a))
    a = mp.findroot(lambda a: a * mp.sin(a) - s1, mp.sqrt(s1) if s1 < 1 else mp.mpf(1.2))
    starts.append(mp.mpc(0, a))
    found = []
    for s0 in starts:
        try:
            s = mp.findroot(delta, s0, tol=mp.mpf(10) ** (-2 * DPS + 10), maxsteps=200)
        except (ValueError, ZeroDivisionError):
            continue
        if abs(delta(s)) > mp.mpf(10) ** (-DPS) * (1 + abs(s) ** 2) or s.real >= 0 or s.real < -1:
            continue
        if all(abs(s - t) > mp.mpf(10) ** (-DPS // 2) * (1 + abs(s)) for t in found):
            found.append(s)
    return found


def integrands(s1, s2):
    def parts(r):
        re = s1 * s2 - r * r * mp.cos(r)
        im = r * (s1 - r * mp.sin(r))
        return re, im, re * re + im * im

    def value(r):
        return 1 / parts(r)[2]

    def d_s1(r):
        re, im, d = parts(r)
        return -2 * (re * s2 + im * r) / d**2

    def d_s2(r):
        re, im, d = parts(r)
        return -2 * re * s1 / d**2

    return value, d_s1, d_s2


def breakpoints(roots, refine):
    points = {mp.mpf(0), mp.mpf(1), mp.mpf(2), mp.mpf(4), mp.mpf(10), mp.mpf(20), mp.mpf(R_OSC)}
    for s in roots:
        omega, gamma = abs(s.imag), abs(s.real)
        if omega < R_OSC:
            points.add(omega)
        if refine:
            for k in (1, 10, 100, 1000, 10000):
                for x in (omega - k * gamma, omega + k * gamma):
                    if 0 < x < R_OSC:
                        points.add(x)
    return sorted(points)


def far_tails(s1, s2, radius):
    """Integrals over (radius, inf) of 1/D and its derivatives, from
    1/D = r^-4 (1 + 2 s1 sin r / r + s1^2 / r^2 + oscillatory + O(r^-3)):
    the neglected terms are below 1e-16 for radius > 400."""
    c, s = mp.cos(radius), mp.sin(radius)
    sin_r5 = c / radius**5 - 5 * s / radius**6  # int sin r r^-5 (asymptotic)
    value = 1 / (3 * radius**3) + 2 * s1 * sin_r5 + s1**2 / (5 * radius**5)
    d_s1 = 2 * sin_r5 + 2 * s1 / (5 * radius**5)
    return value, d_s1, mp.mpf(0)


def half_line_integral(g, points, far):
    """int_0^inf g: tanh-sinh on the breakpoints, then one period at a time."""
    inner = mp.quad(g, points, maxdegree=10)
    periods = mp.linspace(R_OSC, R_FAR, N_PERIODS + 1)
    return inner + mp.quad(g, periods) + far


def reference_row(task):
    kind, s1, s2 = task
    mp.mp.dps = DPS
    s1m, s2m = mp.mpf(s1), mp.mpf(s2)
    roots = roots_near_axis(s1m, s2m)
    far = far_tails(s1m, s2m, R_FAR)
    functions = integrands(s1m, s2m)
    pts = breakpoints(roots, True)
    f, f1, f2 = (2 * half_line_integral(g, pts, t) for g, t in zip(functions, far))
    g = 2 * half_line_integral(functions[0], breakpoints(roots, False), far[0])
    margin = boundary_s1(s2m) - s1m
    err = abs(f - g) / abs(f)
    return [kind, repr(s1), repr(s2), mp.nstr(margin, 6), mp.nstr(f, 20), mp.nstr(f1, 17),
            mp.nstr(f2, 17), mp.nstr(err, 2)]


def tasks():
    mp.mp.dps = DPS
    out = []
    for margin, s2_list in [
        (1e-4, (0.1, 0.5, 0.9)),
        (1e-5, (0.05, 0.2, 0.4, 0.6, 0.8, 0.95)),
        (1e-6, (0.05, 0.2, 0.4, 0.6, 0.8, 0.95)),
    ]:
        for s2 in s2_list:
            out.append((f"margin{margin:.0e}", float(boundary_s1(mp.mpf(s2)) - margin), s2))
    for s1 in (1e-6, 1e-5, 1e-4):
        for s2 in (0.1, 0.5, 0.9):
            out.append(("tiny_s1", s1, s2))
    # corner (small s1, s2 near 1): margin in s1 equal to s1/10
    for s1 in (1e-4, 1e-5):
        s2 = float(boundary_s2(mp.mpf(s1) * 1.1))
        out.append(("corner", s1, s2))
    for s2 in (1e-6, 1e-4):
        for s1 in (0.3, 1.0, 1.5):
            out.append(("tiny_s2", s1, s2))
    for s1, s2 in [(0.5, 0.3), (1.0, 0.5), (0.2, 0.8), (1.4, 0.15), (0.05, 0.5), (0.8, 0.05)]:
        out.append(("generic", s1, s2))
    return out


def main():
    start = time.time()
    with multiprocessing.Pool(2) as pool:
        rows = pool.map(reference_row, tasks())
    with OUT.open("w", newline="") as handle:
        handle.write("# independent references for f by mpmath (tests/data/make_f_reference.py)\n")
        handle.write(f"# mp.dps={DPS}; breakpoints at Im of roots of Delta found by mp.findroot;\n")
        handle.write("# df_ds1, df_ds2: integrals of the analytic derivatives of the integrand;\n")
        handle.write("# est_rel_err: |f - f'| / f with f' computed without the extra peak breakpoints\n")
        writer = csv.writer(handle)
        writer.writerow(["kind", "s1", "s2", "margin_s1", "f", "df_ds1", "df_ds2", "est_rel_err"])
        writer.writerows(rows)
    print(f"wrote {len(rows)} rows to {OUT} in {time.time() - start:.0f} s")


if __name__ == "__main__":
    main()
