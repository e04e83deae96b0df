"""Strength tests for the kernel mutants that survived tests/test_strength_delay_system.py (issue 16).

Each test checks a value against an independent reference: a bracketing root finder (scipy brentq)
on det(sI - A0 - A1 e^{-s tau}) for real s, or the Lambert W roots of two decoupled scalar equations.
"""

import numpy as np
import pytest
import scipy.optimize
import scipy.special

import riskdesign as rd
from riskdesign.kernel.delay_system import delay_rightmost_roots

# Two 3-state systems with a large delay: their rightmost root is real and large after scaling by tau
# (|tau s| = 269 and 254), where the refined root carries an imaginary rounding residue of ~1e-16 |s|
# (6e-15 and -2e-14 in the scaled variable) that must be snapped to exactly zero.
_LARGE_TAU_REAL = {
    "unstable_3x3_a": (
        [[0.11844989736327001, 2.2949857629281545, 2.8932718593068283],
         [-0.7283561253997533, 6.9790393764405, -0.06704535627490242],
         [-0.7420386330379406, 1.0563335747096665, 1.3527713473851952]],
        [[-1.0417591589439295, 2.212953648268047, 0.039580949830185855],
         [2.3151393660901234, 2.0945671298748025, -1.9907913036694787],
         [-1.5393384836895505, -1.5698704348511918, 0.34804805237268277]],
        40.28910509055355),
    "unstable_3x3_b": (
        [[3.4294287960553542, 3.8549788364839808, -3.5121051636340335],
         [1.6733951045987396, 3.5351463089773607, 2.406307750785868],
         [-2.5943677619426952, -3.738918941485444, -0.22147096063964844]],
        [[0.040302062885017344, -0.10939897163267519, 0.8779796800720584],
         [-0.8286915886564705, -0.20434685474365538, 4.701944050496122],
         [-0.15588898932561077, 1.201366694511678, 0.4978721993501566]],
        42.76765969412359),
}


def _real_roots(a0, a1, tau, lo, hi, grid=4001):
    """Real roots of det(sI - A0 - A1 e^{-s tau}) in [lo, hi]: sign changes on a grid, then brentq."""
    def det(s):
        return np.linalg.det(s * np.eye(a0.shape[0]) - a0 - a1 * np.exp(-s * tau))

    s = np.linspace(lo, hi, grid)
    d = np.array([det(x) for x in s])
    return [scipy.optimize.brentq(det, s[i], s[i + 1], xtol=1e-15, rtol=1e-15)
            for i in np.flatnonzero(np.sign(d[:-1]) != np.sign(d[1:]))]


@pytest.mark.parametrize("name", sorted(_LARGE_TAU_REAL))
@pytest.mark.parametrize("k", [1, 3])
def test_large_real_root_at_a_long_delay_is_listed_once_and_real(name, k):
    """Rightmost root = the largest real root of det(sI - A0 - A1 e^{-s tau}) from brentq (listed once, Im = 0)."""
    a0, a1, tau = (np.array(x, dtype=float) for x in _LARGE_TAU_REAL[name])
    ref = max(_real_roots(a0, a1, float(tau), 0.5, 12.0))
    roots = delay_rightmost_roots(a0, a1, float(tau), k=k)
    assert roots[0].imag == 0.0
    assert abs(roots[0].real - ref) <= 1e-12 * abs(ref)
    assert np.sum(np.abs(roots - ref) < 1e-6) == 1          # not duplicated as a +-0j "pair"
    assert len(roots) in (k, k + 1)
    # every real root of det in the returned range is present
    lowest = roots.real.min()
    for r in _real_roots(a0, a1, float(tau), max(lowest, 0.5), 12.0):
        assert np.min(np.abs(roots - r)) <= 1e-10 * max(1.0, abs(r))


def _lambert_w_chains(a, b, tau, count):
    """Roots a_i + W_m(b_i tau e^{-a_i tau}) / tau of x_i' = a_i x_i + b_i x_i(t - tau), sorted rightmost first."""
    out = np.array([ai + scipy.special.lambertw(bi * tau * np.exp(-ai * tau), m) / tau
                    for ai, bi in zip(a, b) for m in range(-count, count + 1)])
    return out[np.lexsort((-out.imag, -out.real))]


def test_sixteen_rightmost_roots_of_two_coupled_chains_are_the_lambert_w_ones():
    """k = 16 rightmost roots of a diagonalisable 2-state system equal its two Lambert W chains.

    Failed with k + 8 collocation points (bug 3 of issue 16: a root between the returned ones was missing); the
    mutant k * 8 passed it, which revealed the bug.  Fixed with 2k + 8 points (2026-12-24)."""
    a = np.array([-0.7987269931970333, -0.7703644796363598])
    b = np.array([-0.006081286157910704, -0.45321849220753485])
    tau, k = 1.8119744489494758, 16
    v = np.array([[1.0, 0.46666239538783827], [-0.0419204395138808, 1.0]])
    vi = np.linalg.inv(v)
    ref = _lambert_w_chains(a, b, tau, k + 40)
    roots = delay_rightmost_roots(v @ np.diag(a) @ vi, v @ np.diag(b) @ vi, tau, k=k)
    np.testing.assert_allclose(np.sort(roots.real)[::-1][:k], ref.real[:k], rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("seed", [1, 2])
def test_many_rightmost_roots_match_the_lambert_w_chains(seed):
    """k = 16-48 rightmost roots of random diagonalisable 2-state systems against their Lambert W chains (scipy):
    the systems of the search that found bug 3 (with k + 8 points 7 and 8 of 150 per seed missed a root)."""
    rng = np.random.default_rng(seed)
    for _ in range(6):
        a, b, tau = rng.uniform(-3, 1, 2), rng.uniform(-3, 3, 2), rng.uniform(0.2, 3)
        k = int(rng.integers(16, 49))
        v = np.array([[1.0, rng.uniform(-0.5, 0.5)], [rng.uniform(-0.5, 0.5), 1.0]])
        vi = np.linalg.inv(v)
        ref = _lambert_w_chains(a, b, tau, k + 40)
        roots = delay_rightmost_roots(v @ np.diag(a) @ vi, v @ np.diag(b) @ vi, tau, k=k)
        np.testing.assert_allclose(np.sort(roots.real)[::-1][:k], ref.real[:k], rtol=1e-7, atol=1e-7)


# Gauss-Kronrod (7, 15) nodes and weights as published (Piessens et al., QUADPACK 1983, qk15: xgk, wgk, wg)
_XGK = np.array([0.991455371120812639206854697526329, 0.949107912342758524526189684047851,
                 0.864864423359769072789712788640926, 0.741531185599394439863864773280788,
                 0.586087235467691130294144845693013, 0.405845151377397166906606412076961,
                 0.207784955007898467600689403773245, 0.0])
_WGK = np.array([0.022935322010529224963732008058970, 0.063092092629978553290700663189204,
                 0.104790010322250183839876322541518, 0.140653259715525918745189590510238,
                 0.169004726639267902826583426598550, 0.190350578064785409913256402421014,
                 0.204432940075298892414161999234649, 0.209482141084727828012999174891714])
_WG = np.array([0.129484966168869693270611432679082, 0.279705391489276667901467771423780,
                0.381830050505118944950369775488975, 0.417959183673469387755102040816327])


def _initial_grid_error_estimate(a, tau, order=6, panels=8):
    """QUADPACK error estimate sum_i |K|_i min(1, (200 |K_i - G_i| / |K|_i)^1.5) of the first round.

    Recomputed from the module's documented definitions for x' = -a x(t - tau) + w (A0 = 0, A1 = -a,
    B = C = 1): integrand |G|^2 - |G_K|^2 with G = 1/(s + a e^{-s tau}) and the reference
    G_K = sum_{k<K} (c - a e^{-s tau})^k / (s + c)^(k+1) (the Neumann series of (s + c - M)^{-1},
    M = A0 + cI + A1 e^{-s tau}, c = RMS entry size = a), on the map omega = d (t / (1 - t))^3 with
    d = |det P(0)| = a, 8 equal panels of t in [0, 1], normalised by the Kuechler-Mensch variance
    (1 + sin a tau) / (2 a cos a tau).  The published qk15 uses resasc where the module uses |K_15|.
    """
    x = np.concatenate([-_XGK, _XGK[-2::-1]])
    wk = np.concatenate([_WGK, _WGK[-2::-1]])
    wg = np.zeros(15)
    wg[1::2] = np.concatenate([_WG, _WG[2::-1]])
    var = (1.0 + np.sin(a * tau)) / (2.0 * a * np.cos(a * tau))
    edges = np.linspace(0.0, 1.0, panels + 1)
    total = 0.0
    for lo, hi in zip(edges[:-1], edges[1:]):
        t = (lo + hi) / 2 + (hi - lo) / 2 * x
        ratio = t / (1.0 - t)
        s = 1j * a * ratio**3
        jac = a * 3.0 * ratio**2 / (1.0 - t) ** 2 * (hi - lo) / 2 / np.pi
        e = np.exp(-s * tau)
        f = np.abs(1.0 / (s + a * e)) ** 2 - np.abs(sum((a - a * e) ** k / (s + a) ** (k + 1)
                                                          for k in range(order))) ** 2
        k15, g7 = np.sum(wk * jac * f), np.sum(wg * jac * f)
        size, raw = abs(k15) / var, abs(k15 - g7) / var
        total += size * min(1.0, (200.0 * raw / size) ** 1.5)
    return total


@pytest.mark.parametrize("a, tau", [(1.0, 0.5), (2.0, 0.3)])
def test_first_round_error_estimate_is_the_quadpack_formula(a, tau):
    """info.error_estimate after the initial 8 panels = QUADPACK's formula recomputed with numpy (rtol 1e-6)."""
    one = np.ones((1, 1))
    info = rd.delay_covariance(np.zeros((1, 1)), -a * one, one, one, tau, tol=1e-3, full_output=True)
    assert float(info.status) == 0.0 and float(info.nodes) == 120.0     # stopped after the initial grid
    ref = _initial_grid_error_estimate(a, tau)
    assert abs(float(info.error_estimate) / ref - 1.0) <= 1e-6
