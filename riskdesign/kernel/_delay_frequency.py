r"""Stationary covariance of a delay system by adaptive frequency-domain quadrature.

The system is a retarded delay differential equation in *companion form*:
the state is :math:`x = (x_0, \dots, x_{q-1})` (``q`` blocks of size
:math:`n_b`, :math:`N = q n_b`) with

.. math::

    \dot x_j = x_{j+1} + B_j w \quad (j < q-1), \qquad
    \dot x_{q-1} = \sum_{j<q} \big(F_j x_j(t) + H_j x_j(t-\tau)\big) + B_{q-1} w,

:math:`w` unit white noise, output :math:`z = \sum_j C_j x_j`.  ``q = 1`` is
the general state-space system :math:`\dot x = A_0 x + A_1 x(t-\tau) + Bw`
(:math:`F = A_0`, :math:`H = A_1`).  With :math:`s = i\omega`,
:math:`E = e^{-s\tau}` and :math:`R_j = F_j + E H_j`, eliminating
:math:`x_1, \dots, x_{q-1}` gives the :math:`n_b\times n_b` characteristic
matrix and the transfer function

.. math::

    P(s) = s^q I - \sum_j s^j R_j, \qquad
    N(s) = \sum_l s^{q-1-l} B_l - \sum_{j}\sum_{l<j} s^{j-1-l} R_j B_l,

    G(s) = \sum_j s^j C_j P(s)^{-1} N(s) - \sum_j\sum_{l<j} s^{j-1-l} C_j B_l,

with :math:`\det P(s) = \det(sI - A_0 - A_1 e^{-s\tau})` (so each frequency
costs one :math:`n_b`-sized LU instead of an :math:`N`-sized one).  For an
exponentially stable system the stationary covariance of :math:`z` is
(Parseval)

.. math::

    \Sigma = \frac{1}{2\pi}\int_{\mathbb R} G(i\omega)G(i\omega)^*\,d\omega
           = \frac1\pi\,\mathrm{Re}\int_0^\infty G G^*\,d\omega .

**Tail: a reference with an exact integral.**  :math:`G G^*` decays only
like :math:`\omega^{-2}` and oscillates with period :math:`2\pi/\tau`.  With
:math:`\tilde N(s) = A_0 + cI + A_1 E` the identity
:math:`(sI - A_0 - A_1E)^{-1} = \sum_{k<K}\tilde N^k/(s+c)^{k+1}
+ (sI - A_0 - A_1 E)^{-1}\tilde N^K/(s+c)^K` gives the reference
:math:`G_K(s) = \sum_{k<K}\sum_{m\le k} E^m P_{km}/(s+c)^{k+1}`,
:math:`P_{km} = C W_{km} B` (:math:`W_{km}` the sum of the words of length k
in :math:`A_0 + cI` and :math:`A_1` with m letters :math:`A_1`).  Then
:math:`GG^* - G_KG_K^* = O(\omega^{-K-2})`, and
:math:`\frac1{2\pi}\int G_KG_K^*` is a finite sum of
:math:`I(p, q, \mu) = \frac1{2\pi}\int e^{-i\mu\omega\tau}(i\omega+c)^{-p}
(-i\omega+c)^{-q}\,d\omega`, which the residue theorem gives in closed form
(:func:`_residue_integrals`).  The quadrature only sees the remainder.

**Nodes: adaptive, refined where the integrand peaks.**  The half line is
mapped to :math:`t\in[0,1)` by :math:`\omega = c\,t/(1-t)` and covered by
Gauss–Kronrod (7, 15) panels; each round splits the panels with the
largest error estimate (QUADPACK's heuristic on :math:`|K_{15}-G_7|`,
normalised by :math:`\sigma_i\sigma_j`).  A characteristic root
:math:`\sigma + i\omega_0` close to the axis makes a peak of width
:math:`|\sigma|` at :math:`\omega_0`; however narrow, it is found because
the phase of :math:`\det P(i\omega)` turns by :math:`\pi` across it, and
every panel in which the phase moves by more than :math:`\pi/2` between
neighbouring nodes is split too.

**Stability: the argument principle on the same nodes.**  For a retarded
system :math:`\det P(s)\sim s^N` on large right half circles, so the number
of characteristic roots with :math:`\mathrm{Re}\, s > 0` is
:math:`Z = N/2 - \Phi/\pi`, :math:`\Phi` the continuous change of
:math:`\arg\det P(i\omega)` from :math:`\omega = 0` to :math:`\infty`
(accumulated from the LU factors at the nodes, phase-resolved as above).
The covariance is returned only when :math:`Z = 0` and
:math:`\det P(0) > 0`; ``+inf`` when the system is certainly unstable.

**Derivatives.**  The node layout is a change of variables (no gradient);
the derivative is that of the quadrature sum on the final nodes
(``custom_jvp``), recomputed in one differentiable pass over the active
panels only.
"""

from __future__ import annotations

import math
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["QuadratureConfig", "CompanionSystem", "covariance_quadrature", "STATUS"]

# --- Gauss–Kronrod (7, 15) on [-1, 1] --------------------------------------
_XK = np.array([0.991455371120812639206854697526329, 0.949107912342758524526189684047851,
                0.864864423359769072789712788640926, 0.741531185599394439863864773280788,
                0.586087235467691130294144845693013, 0.405845151377397166906606412076961,
                0.207784955007898467600689403773245, 0.0])
_WK = np.array([0.022935322010529224963732008058970, 0.063092092629978553290700663189204,
                0.104790010322250183839876322541518, 0.140653259715525918745189590510238,
                0.169004726639267902826583426598550, 0.190350578064785409913256402421014,
                0.204432940075298892414161999234649, 0.209482141084727828012999174891714])
_WG = np.array([0.129484966168869693270611432679082, 0.279705391489276667901467771423780,
                0.381830050505118944950369775488975, 0.417959183673469387755102040816327])
_NODES = np.concatenate([-_XK[:-1], _XK[::-1]])          # ascending, 15 nodes
_W15 = np.concatenate([_WK[:-1], _WK[::-1]])
_W7 = np.zeros(15)
_W7[[1, 3, 5, 9, 11, 13]] = np.concatenate([_WG[:3], _WG[:3][::-1]])
_W7[7] = _WG[3]

#: status codes in the info vector
STATUS = {"stable": 0.0, "unstable": 1.0, "not_converged": 2.0, "invalid": 3.0}

# omega = scale (t / (1 - t))^3: uniform t covers ~8 decades around scale (multi-scale systems)
_MAP_POWER = 3
_PHASE_STEP = math.pi / 2      # largest accepted phase change between neighbouring nodes
_SINGULAR_RTOL = 1e-13         # det P(0) counts as zero below this pivot ratio


class QuadratureConfig(NamedTuple):
    """Static options of the adaptive quadrature (hashable: a jit static argument)."""

    tol: float = 1e-10
    max_panels: int = 512
    splits_per_round: int = 4
    reference_order: int = 6
    chunk_panels: int = 8
    diagonal: bool = False   # only the variances (p,): O(pm) per node instead of O(p^2 m)
    select: bool = False     # C = [I_p, 0]: the output is the first p coordinates of x_0 (no product)


class CompanionSystem(NamedTuple):
    """Arrays of a companion-form delay system (see the module docstring)."""

    F: jax.Array    # (nb, q nb)
    H: jax.Array    # (nb, q nb)
    B: jax.Array    # (q nb, m)
    C: jax.Array    # (p, q nb)
    tau: jax.Array  # ()


def _order(sys: CompanionSystem) -> tuple[int, int]:
    nb = sys.F.shape[0]
    return sys.F.shape[1] // nb, nb


def _split_blocks(sys: CompanionSystem):
    """Blocks F_j, H_j (nb, nb), B_l (nb, m), C_j (p, nb) as tuples."""
    q, nb = _order(sys)
    cols = [slice(j * nb, (j + 1) * nb) for j in range(q)]
    return (tuple(sys.F[:, c] for c in cols), tuple(sys.H[:, c] for c in cols),
            tuple(sys.B[c, :] for c in cols), tuple(sys.C[:, c] for c in cols))


# --- the frequency response ---------------------------------------------------


class _Products(NamedTuple):
    """Constant products used at every frequency.

    ``fb, hb, cb``: F_j B_l, H_j B_l, C_j B_l for l < j (the response built up from x_0);
    ``fb_down, hb_down, cb_down``: the same for j <= l <= q - 2 (built down from x_{q-1}).
    """

    fb: tuple
    hb: tuple
    cb: tuple
    fb_down: tuple
    hb_down: tuple
    cb_down: tuple


def _pairs_up(q: int) -> list:
    return [(j, l) for j in range(q) for l in range(j)]


def _pairs_down(q: int) -> list:
    return [(j, l) for j in range(q) for l in range(j, q - 1)]


def _products(sys: CompanionSystem) -> _Products:
    f, h, b, c = _split_blocks(sys)
    q = len(f)
    up, down = _pairs_up(q), _pairs_down(q)
    return _Products(*(tuple(m[j] @ b[l] for j, l in pairs) for pairs in (up, down) for m in (f, h, c)))


def _characteristic(sys: CompanionSystem, s, e):
    """P(s) = s^q I - sum_j s^j (F_j + e H_j)."""
    f, h, _, _ = _split_blocks(sys)
    q, nb = _order(sys)
    p = (s**q) * jnp.eye(nb, dtype=jnp.complex128)
    for j in range(q):
        p = p - (s**j) * (f[j] + e * h[j])
    return p


def _lu_phase(lu, piv):
    """arg det from LU factors: pivot angles plus pi per row swap (wrapped later)."""
    swaps = jnp.sum(piv != jnp.arange(piv.shape[-1]), axis=-1)
    return jnp.sum(jnp.angle(jnp.diagonal(lu, axis1=-2, axis2=-1)), axis=-1) + jnp.pi * swaps


def _response(sys: CompanionSystem, prods: _Products, omega, select: bool, scale):
    r"""G(i omega) (p, m) and arg det P(i omega) at one frequency.

    Up to the system's frequency ``scale`` the blocks are built up from x_0
    (:math:`x_j = s^j x_0 - \sum_{l<j} s^{j-1-l} B_l`), beyond it down from
    x_{q-1} (:math:`x_j = (x_{j+1} + B_j)/s`, with
    :math:`P x_{q-1} = s^{q-1}B_{q-1} + \sum_{j\le l\le q-2} s^{q-2-l+j} R_j B_l`):
    at large ω the upward form subtracts two terms of size |ω| |C_j B_l| whose
    difference decays (G is strictly proper), and its rounding error would
    grow like ε|ω| and never let the tail converge (noise on block 0, output
    on block 2 of a q = 3 system); the downward form only divides by s.
    """
    f, h, b, c = _split_blocks(sys)
    q, _ = _order(sys)
    s = 1j * omega
    e = jnp.exp(-s * sys.tau)
    lu, piv = jax.scipy.linalg.lu_factor(_characteristic(sys, s, e))
    phase = _lu_phase(lu, piv)
    rhs = sum((s ** (q - 1 - l)) * b[l] for l in range(q))
    for k, (j, l) in enumerate(_pairs_up(q)):
        rhs = rhs - (s ** (j - 1 - l)) * (prods.fb[k] + e * prods.hb[k])
    if select or q == 1:
        x0 = jax.scipy.linalg.lu_solve((lu, piv), rhs.astype(jnp.complex128))
        return (x0[: sys.C.shape[0]] if select else sys.C @ x0), phase
    top = (s ** (q - 1)) * b[q - 1]
    for k, (j, l) in enumerate(_pairs_down(q)):
        top = top + (s ** (q - 2 - l + j)) * (prods.fb_down[k] + e * prods.hb_down[k])
    both = jax.scipy.linalg.lu_solve((lu, piv), jnp.concatenate([rhs, top], axis=1).astype(jnp.complex128))
    m = b[0].shape[1]
    x0, x_top = both[:, :m], both[:, m:]
    g_up = sum((s**j) * c[j] for j in range(q)) @ x0
    for k, (j, l) in enumerate(_pairs_up(q)):
        g_up = g_up - (s ** (j - 1 - l)) * prods.cb[k]
    far = jnp.abs(omega) > scale
    u = 1.0 / jnp.where(far, s, 1j * scale)   # the unused branch never divides by zero
    g_down = sum((u ** (q - 1 - j)) * c[j] for j in range(q)) @ x_top
    for k, (j, l) in enumerate(_pairs_down(q)):
        g_down = g_down + (u ** (l - j + 1)) * prods.cb_down[k]
    return jnp.where(far, g_down, g_up), phase


# jaxlib's batched LAPACK kernels (0.10.x: LU, triangular solve) split a batch over XLA's
# intra-op thread pool and *block* a pool thread until the pieces are done
# (``ParallelBatchMap``) when batch * cost >= 200000 (cost = 3 n^2 k for an n x n factor
# and k right-hand sides, 3 n^3 for the LU) and the pool has two or more threads.  Two
# such calls running at once (XLA runs independent ops concurrently, as in a
# value-and-gradient program) can occupy every pool thread while their pieces wait in
# the queue: a deadlock (seen at n = 100 vehicles; docs/directed.md).  Below the
# threshold the kernel runs inline on the calling thread, so the frequencies go through
# the LU in batches that stay below it (lax.map).
_LAPACK_INLINE_COST = 200_000


def _lapack_batch(sys: CompanionSystem) -> int:
    """Largest number of frequencies per batched LAPACK call that runs inline."""
    q, nb = _order(sys)
    # q > 1 solves for x_0 and x_{q-1} at once (2 m right-hand sides, _response)
    cols = max(nb, sys.B.shape[1] * (2 if q > 1 else 1), sys.C.shape[0])
    return max(1, (_LAPACK_INLINE_COST - 1) // (3 * nb * nb * cols))


def _responses(sys: CompanionSystem, prods: _Products, omega, select: bool, scale):
    """_response at every entry of a (panels, nodes) frequency array.

    One flat ``vmap`` when the batch is small enough for the LAPACK kernels to run
    inline, otherwise ``lax.map`` over batches of :func:`_lapack_batch` frequencies.
    """
    flat = omega.ravel()
    batch = _lapack_batch(sys)
    fun = partial(_response, sys, prods, select=select, scale=scale)
    if flat.shape[0] <= batch:
        g, phase = jax.vmap(fun)(flat)
    else:
        g, phase = jax.lax.map(fun, flat, batch_size=batch)
    return g.reshape(omega.shape + g.shape[1:]), phase.reshape(omega.shape)


def _phase_at_zero(sys: CompanionSystem):
    r"""(arg det P(0), P(0) numerically singular, |det P(0)|^(1/N)).

    :math:`|\det P(0)|^{1/N}` is the geometric mean of the root magnitudes of
    a delay-free polynomial system: the centre of the frequency map (no
    gradient).
    """
    q, nb = _order(sys)
    lu, piv = jax.scipy.linalg.lu_factor(_characteristic(sys, 0.0 + 0j, 1.0 + 0j))
    pivots = jnp.abs(jnp.diagonal(lu))
    singular = (jnp.min(pivots) <= _SINGULAR_RTOL * jnp.max(pivots)) | ~jnp.all(jnp.isfinite(pivots))
    log_mean = jnp.sum(jnp.log(jnp.where(pivots > 0, pivots, 1.0))) / (q * nb)
    centre = jax.lax.stop_gradient(jnp.exp(jnp.clip(log_mean, -18.0, 18.0)))
    return _lu_phase(lu, piv), singular, jnp.where(jnp.isfinite(centre), centre, 1.0)


# --- the reference G_K and its exact integral -----------------------------------


def _reference_keys(order: int):
    return [(k, m) for k in range(order) for m in range(k + 1)]


def _reference_coefficients(sys: CompanionSystem, c, order: int):
    """P_km = C W_km B stacked (A, p, m): words in A0 + cI and A1, applied blockwise to B."""
    f, h, b, out = _split_blocks(sys)
    q = len(f)

    def shifted_a0(v):
        top = tuple(v[j + 1] + c * v[j] for j in range(q - 1))
        return top + (sum(f[j] @ v[j] for j in range(q)) + c * v[q - 1],)

    def delayed_a1(v):
        return tuple(jnp.zeros_like(x) for x in v[:-1]) + (sum(h[j] @ v[j] for j in range(q)),)

    words = {(0, 0): tuple(b)}
    for k in range(1, order):
        for m in range(k + 1):
            terms = ([shifted_a0(words[(k - 1, m)])] if m < k else []) + (
                [delayed_a1(words[(k - 1, m - 1)])] if m > 0 else [])
            words[(k, m)] = tuple(sum(parts) for parts in zip(*terms))
    return jnp.stack([sum(out[j] @ words[key][j] for j in range(q)) for key in _reference_keys(order)])


def _residue_table(order: int):
    """Static tables for I(p, q, mu) of every pair of reference terms (a, b)."""
    keys = _reference_keys(order)
    rows = []
    for ka, ma in keys:
        for kb, mb in keys:
            p, q, mu = ka + 1, kb + 1, ma - mb
            if mu < 0:
                p, q, mu = q, p, -mu
            rows.append((p, q, mu))
    depth = order  # at most q terms in the sum
    coef = np.zeros((len(rows), depth))
    pow_x = np.zeros((len(rows), depth), dtype=int)
    pow_c = np.zeros((len(rows), depth), dtype=int)
    mus = np.array([r[2] for r in rows], dtype=float)
    for r, (p, q, mu) in enumerate(rows):
        for j in range(q):
            if mu == 0 and q - 1 - j > 0:
                continue  # (mu tau)^(q-1-j) = 0
            rising = math.prod(range(p, p + j))
            coef[r, j] = math.comb(q - 1, j) * rising / math.factorial(q - 1)
            pow_x[r, j] = q - 1 - j
            pow_c[r, j] = p + j
    return coef, pow_x, pow_c, mus


def _residue_integrals(tau, c, order: int):
    r"""I_ab = (1/2pi) int e^{-i mu w tau} (iw + c)^{-p} (-iw + c)^{-q} dw, shape (A, A).

    For mu >= 0 the contour closes below around the pole -ic of order q:
    I = e^{-mu tau c}/(q-1)! sum_j C(q-1, j) (mu tau)^{q-1-j} (p)_j (2c)^{-p-j};
    mu < 0 follows from I(p, q, mu) = I(q, p, -mu).
    """
    coef, pow_x, pow_c, mus = _residue_table(order)
    x = mus[:, None] * tau
    x_safe = jnp.where(mus[:, None] > 0, x, 1.0)  # (mu tau)^0 without 0^0 in the derivative
    powers = jnp.where(pow_x > 0, x_safe ** pow_x, 1.0)
    terms = coef * powers * (2.0 * c) ** (-pow_c.astype(float))
    values = jnp.exp(-mus * tau * c) * jnp.sum(terms, axis=1)
    size = len(_reference_keys(order))
    return values.reshape(size, size)


def _reference_at(omega, tau, c, order: int):
    """c_a(omega) = E^{m_a} / (i omega + c)^{k_a + 1}, shape (..., A)."""
    keys = _reference_keys(order)
    k = np.array([key[0] for key in keys], dtype=float)
    m = np.array([key[1] for key in keys], dtype=float)
    s = 1j * omega[..., None]
    return jnp.exp(-m * s * tau) / (s + c) ** (k + 1)


# --- panels ---------------------------------------------------------------------


def _panel_nodes(a, b, scale):
    """Frequencies and weights (incl. 1/pi and the map) of the 15 nodes of each panel."""
    mid, half = (a + b) / 2, (b - a) / 2
    t = mid[:, None] + half[:, None] * _NODES
    ratio = t / (1.0 - t)
    omega = scale * ratio**_MAP_POWER
    jac = scale * _MAP_POWER * ratio ** (_MAP_POWER - 1) / (1.0 - t) ** 2 * half[:, None] / jnp.pi
    return omega, jac * _W15, jac * _W7


def _weighted_gram(g, w):
    """Re sum_k w_k G_k G_k^* over the last axis pair, g (..., K, p, m), w (..., K)."""
    gw = g * jnp.sqrt(w)[..., None, None].astype(g.dtype)
    gw = jnp.swapaxes(gw, -3, -2).reshape(gw.shape[:-3] + (g.shape[-2], -1))
    return jnp.real(gw @ jnp.conj(jnp.swapaxes(gw, -1, -2)))


def _real_outer(g, diagonal: bool):
    """Re(G G^*) (or its diagonal) over the last two axes, in real arithmetic."""
    re, im = jnp.real(g), jnp.imag(g)
    if diagonal:
        return jnp.sum(re * re + im * im, axis=-1)
    return re @ jnp.swapaxes(re, -1, -2) + im @ jnp.swapaxes(im, -1, -2)


def _wrap(x):
    return jnp.angle(jnp.exp(1j * x))


class _PanelData(NamedTuple):
    value: jax.Array       # (Pb, p, p) or (Pb, p): K15 integral of G G^* - G_K G_K^*
    error: jax.Array       # same shape: K15 - G7
    first: jax.Array       # (Pb,) phase at the first node
    last: jax.Array        # (Pb,) phase at the last node
    turn: jax.Array        # (Pb,) phase change first -> last node
    jump: jax.Array        # (Pb,) largest change between neighbouring nodes


def _evaluate_panels(sys, prods, coeffs, a, b, scale, c, cfg: QuadratureConfig):
    """Integrals, error estimates and phase data of the panels [a, b] (in t)."""
    omega, w15, w7 = _panel_nodes(a, b, scale)
    g, phase = _responses(sys, prods, omega, cfg.select, scale)
    ref = _reference_at(omega, sys.tau, c, cfg.reference_order)
    g_ref = jnp.einsum("kna,apm->knpm", ref, coeffs.astype(jnp.complex128))
    # Re(G G^* - G_K G_K^*) at every node
    outer = _real_outer(g, cfg.diagonal) - _real_outer(g_ref, cfg.diagonal)
    v15 = jnp.einsum("kn,kn...->k...", w15, outer)
    v7 = jnp.einsum("kn,kn...->k...", w7, outer)
    steps = _wrap(jnp.diff(phase, axis=1))
    return _PanelData(v15, v15 - v7, phase[:, 0], phase[:, -1], jnp.sum(steps, axis=1),
                      jnp.max(jnp.abs(steps), axis=1))


# --- the adaptive loop ------------------------------------------------------------------


class _LoopState(NamedTuple):
    a: jax.Array
    b: jax.Array
    value: jax.Array
    error: jax.Array
    first: jax.Array
    last: jax.Array
    turn: jax.Array
    jump: jax.Array
    count: jax.Array        # active panels occupy slots [0, count)
    rounds: jax.Array


class _Summary(NamedTuple):
    total: jax.Array        # covariance estimate (p, p)
    error: jax.Array        # normalised error estimate
    priority: jax.Array     # (P,) split priority (-inf on inactive slots)
    resolved: jax.Array     # phase resolved everywhere
    winding: jax.Array      # Z = N/2 - Phi/pi (number of unstable roots)


def _normalised_errors(state: _LoopState, total):
    """QUADPACK-style panel error estimates relative to sigma_i sigma_j (sigma_i^2 if diagonal)."""
    variances = total if total.ndim == 1 else jnp.diagonal(total)
    d = jnp.sqrt(jnp.maximum(jnp.abs(variances), jnp.finfo(float).tiny))
    scale = d * d if total.ndim == 1 else d[:, None] * d[None, :]
    axes = tuple(range(1, state.error.ndim))
    raw = jnp.sqrt(jnp.sum((state.error / scale) ** 2, axis=axes))
    size = jnp.sqrt(jnp.sum((state.value / scale) ** 2, axis=axes)) + jnp.finfo(float).tiny
    return size * jnp.minimum(1.0, (200.0 * raw / size) ** 1.5)


def _phase_summary(state: _LoopState, phase0, degree):
    """Winding number and per-slot 'phase not resolved' flags (boundaries included)."""
    slots = state.a.shape[0]
    active = jnp.arange(slots) < state.count
    order = jnp.argsort(jnp.where(active, state.a, 2.0))
    first, last = state.first[order], state.last[order]
    sorted_active = active[order]
    nxt = jnp.roll(first, -1)
    is_last = jnp.arange(slots) == state.count - 1
    nxt = jnp.where(is_last, degree * jnp.pi / 2, nxt)
    boundary = jnp.where(sorted_active, _wrap(nxt - last), 0.0)
    start = _wrap(first[0] - phase0)
    total = start + jnp.sum(jnp.where(active, state.turn, 0.0)) + jnp.sum(boundary)
    bad_boundary = jnp.abs(boundary) > _PHASE_STEP
    bad_sorted = bad_boundary | (jnp.roll(bad_boundary, 1) & (jnp.arange(slots) > 0))
    bad_sorted = bad_sorted.at[0].set(bad_sorted[0] | (jnp.abs(start) > _PHASE_STEP))
    bad = jnp.zeros(slots, bool).at[order].set(bad_sorted & sorted_active)
    bad = bad | (active & (state.jump > _PHASE_STEP))
    return degree / 2 - total / jnp.pi, bad


def _summarise(state: _LoopState, reference, phase0, degree) -> _Summary:
    active = jnp.arange(state.a.shape[0]) < state.count
    mask = active.reshape((-1,) + (1,) * (state.value.ndim - 1))
    total = reference + jnp.sum(jnp.where(mask, state.value, 0.0), axis=0)
    errors = jnp.where(active, _normalised_errors(state, total), 0.0)
    winding, bad = _phase_summary(state, phase0, degree)
    priority = jnp.where(active, errors + jnp.where(bad, 1e300 * (state.b - state.a), 0.0), -jnp.inf)
    # a consistent count is a non-negative integer (aliasing shows up as a fraction or a negative)
    consistent = (winding > -0.5) & (jnp.abs(winding - jnp.round(winding)) < 0.25)
    return _Summary(total, jnp.sum(errors), priority, ~jnp.any(bad) & consistent, winding)


def _value_shape(p, cfg: QuadratureConfig):
    return (p,) if cfg.diagonal else (p, p)


def _empty_state(p, cfg: QuadratureConfig) -> _LoopState:
    slots = cfg.max_panels
    zeros = jnp.zeros(slots)
    values = jnp.zeros((slots,) + _value_shape(p, cfg))
    return _LoopState(jnp.full(slots, 2.0), jnp.full(slots, 2.0), values, values,
                      zeros, zeros, zeros, zeros, jnp.asarray(0), jnp.asarray(0))


def _next_panels(state: _LoopState, priority, cfg: QuadratureConfig):
    """Panels to evaluate this round and their slots: the initial grid, then bisections.

    Round 0 evaluates ``2 k`` equal panels of [0, 1]; later rounds bisect the
    ``k = cfg.splits_per_round`` panels of highest priority (the left half
    keeps the slot, the right half takes a new one).
    """
    k = cfg.splits_per_round
    edges = np.linspace(0.0, 1.0, 2 * k + 1)
    _, idx = jax.lax.top_k(priority, k)
    a, b = state.a[idx], state.b[idx]
    mid = (a + b) / 2
    first = state.rounds == 0
    lefts = jnp.where(first, edges[:-1], jnp.concatenate([a, mid]))
    rights = jnp.where(first, edges[1:], jnp.concatenate([mid, b]))
    slots = jnp.where(first, jnp.arange(2 * k), jnp.concatenate([idx, state.count + jnp.arange(k)]))
    return lefts, rights, slots, jnp.where(first, 2 * k, state.count + k)


def _store(state: _LoopState, lefts, rights, slots, count, data: _PanelData) -> _LoopState:
    fields = (lefts, rights) + tuple(data)
    names = ("a", "b", "value", "error", "first", "last", "turn", "jump")
    updates = {n: getattr(state, n).at[slots].set(v) for n, v in zip(names, fields)}
    return state._replace(count=count, rounds=state.rounds + 1, **updates)


def _adaptive(sys: CompanionSystem, cfg: QuadratureConfig):
    """Run the adaptive loop; returns (state, summary, scale, c, phase0, singular0)."""
    q, nb = _order(sys)
    degree = q * nb
    prods = _products(sys)
    c = _frequency_scale(sys)
    phase0, singular0, scale = _phase_at_zero(sys)
    coeffs = _reference_coefficients(sys, c, cfg.reference_order)
    reference = _reference_matrix(coeffs, _residue_integrals(sys.tau, c, cfg.reference_order), cfg.diagonal)
    p = sys.C.shape[0]

    def finished(state, s: _Summary):
        converged = (s.resolved & (s.error <= cfg.tol)) | ~jnp.isfinite(s.error)
        full = state.count + cfg.splits_per_round > cfg.max_panels
        return (state.rounds > 0) & (converged | full)

    def body(carry):
        state, summary = carry
        lefts, rights, slots, count = _next_panels(state, summary.priority, cfg)
        data = _evaluate_panels(sys, prods, coeffs, lefts, rights, scale, c, cfg)
        state = _store(state, lefts, rights, slots, count, data)
        return state, _summarise(state, reference, phase0, degree)

    state = _empty_state(p, cfg)
    dummy = _Summary(jnp.zeros(_value_shape(p, cfg)), jnp.asarray(jnp.inf), jnp.zeros(cfg.max_panels),
                     jnp.asarray(False), jnp.asarray(0.0))
    state, summary = jax.lax.while_loop(lambda c_: ~finished(*c_), body, (state, dummy))
    return state, summary, scale, c, phase0, singular0


def _reference_matrix(coeffs, integrals, diagonal: bool):
    """sum_ab I_ab P_a P_b^T (or its diagonal)."""
    if diagonal:
        return jnp.einsum("apm,ab,bpm->p", coeffs, integrals, coeffs)
    return jnp.einsum("apm,ab,bqm->pq", coeffs, integrals, coeffs)


def _frequency_scale(sys: CompanionSystem):
    """A typical frequency of the system: RMS size of A0 and A1 entries per state (no gradient)."""
    q, nb = _order(sys)
    n_state = q * nb
    a0 = jnp.sqrt((q - 1) * nb + jnp.sum(sys.F**2))
    a1 = jnp.sqrt(jnp.sum(sys.H**2))
    value = jax.lax.stop_gradient((a0 + a1) / math.sqrt(n_state))
    return jnp.where(jnp.isfinite(value) & (value > 0), jnp.clip(value, 1e-8, 1e8), 1.0)


# --- the differentiable pass on fixed nodes ------------------------------------------------


def _fixed_node_covariance(sys: CompanionSystem, a, b, count, scale, c, cfg: QuadratureConfig):
    """The quadrature sum on the given panels as a differentiable function of ``sys``.

    Sigma = Re sum_k w_k G_k G_k^* / pi + sum_ab (I_ab - Re S_ab) P_a P_b^T with
    S_ab = sum_k w_k c_a(w_k) conj(c_b(w_k)) / pi (the reference's own quadrature).
    Panels are processed in chunks; chunks past ``count`` are skipped by ``cond``.
    """
    prods = _products(sys)
    coeffs = _reference_coefficients(sys, c, cfg.reference_order)
    size = coeffs.shape[0]
    p = sys.C.shape[0]
    chunk = cfg.chunk_panels
    a_chunks = a.reshape(-1, chunk)
    b_chunks = b.reshape(-1, chunk)
    starts = jnp.arange(a_chunks.shape[0]) * chunk

    def chunk_sum(ab):
        a_c, b_c, start = ab
        live = (start + jnp.arange(chunk)) < count
        a_c, b_c = jnp.where(live, a_c, 0.0), jnp.where(live, b_c, 0.0)  # dead panels: zero width
        omega, w15, _ = _panel_nodes(a_c, b_c, scale)
        g, _ = _responses(sys, prods, omega, cfg.select, scale)
        if cfg.diagonal:
            gram = jnp.einsum("kn,knp->p", w15, _real_outer(g, True))
        else:
            gram = jnp.sum(_weighted_gram(g, w15), axis=0)
        ref = _reference_at(omega, sys.tau, c, cfg.reference_order)
        s_ab = jnp.einsum("kn,kna,knb->ab", w15, ref, jnp.conj(ref))
        return gram, jnp.real(s_ab)

    def body(carry, ab):
        zero = (jnp.zeros(_value_shape(p, cfg)), jnp.zeros((size, size)))
        out = jax.lax.cond(ab[2] < count, jax.checkpoint(chunk_sum), lambda _: zero, ab)
        return jax.tree_util.tree_map(jnp.add, carry, out), None

    init = (jnp.zeros(_value_shape(p, cfg)), jnp.zeros((size, size)))
    (gram, s_ab), _ = jax.lax.scan(body, init, (a_chunks, b_chunks, starts))
    integrals = _residue_integrals(sys.tau, c, cfg.reference_order)
    return gram + _reference_matrix(coeffs, integrals - s_ab, cfg.diagonal)


# --- the public core ---------------------------------------------------------------------------


def _finite_system(sys: CompanionSystem):
    return jnp.all(jnp.array([jnp.all(jnp.isfinite(x)) for x in sys]))


def _status(summary: _Summary, singular0, phase0, finite, tol):
    """Status code (see STATUS) from the loop summary."""
    negative0 = jnp.cos(phase0) < 0  # det P(0) < 0: a real positive root
    unstable = singular0 | negative0 | (summary.resolved & (jnp.abs(summary.winding) >= 0.5))
    converged = summary.resolved & (summary.error <= tol) & jnp.all(jnp.isfinite(summary.total))
    code = jnp.where(unstable, STATUS["unstable"],
                     jnp.where(converged, STATUS["stable"], STATUS["not_converged"]))
    return jnp.where(finite, code, STATUS["invalid"])


def _symmetric(x):
    return x if x.ndim == 1 else 0.5 * (x + x.T)


def _masked(cov, status):
    fill = jnp.where(status == STATUS["unstable"], jnp.inf, jnp.nan)
    return jnp.where(status == STATUS["stable"], cov, fill)


def _primal(sys: CompanionSystem, cfg: QuadratureConfig):
    """(covariance, info, loop state, scale, c) with every input treated as a constant."""
    sys = jax.tree_util.tree_map(jax.lax.stop_gradient, sys)
    finite = _finite_system(sys)
    safe = jax.tree_util.tree_map(lambda x: jnp.where(finite, x, jnp.zeros_like(x)), sys)
    state, summary, scale, c, phase0, singular0 = _adaptive(safe, cfg)
    status = _status(summary, singular0, phase0, finite, cfg.tol)
    cov = _masked(_symmetric(summary.total), status)
    info = jnp.stack([status, summary.error, summary.winding,
                      15.0 * state.count.astype(float), state.rounds.astype(float)])
    return cov, info, state, scale, c


@partial(jax.custom_jvp, nondiff_argnums=(1,))
def covariance_quadrature(sys: CompanionSystem, cfg: QuadratureConfig):
    """(Sigma, info) of a companion-form system; see the module docstring.

    ``info = (status, error estimate, winding number Z, nodes, rounds)``;
    Sigma is +inf (unstable) or NaN (not converged / invalid) unless
    ``status == STATUS['stable']``.
    """
    cov, info, *_ = _primal(sys, cfg)
    return cov, info


@covariance_quadrature.defjvp
def _covariance_quadrature_jvp(cfg, primals, tangents):
    (sys,), (dsys,) = primals, tangents
    cov, info, state, scale, c = _primal(sys, cfg)

    def on_nodes(system):
        return _fixed_node_covariance(system, state.a, state.b, state.count, scale, c, cfg)

    _, dcov = jax.jvp(on_nodes, (sys,), (dsys,))
    dcov = jnp.where(jnp.isfinite(cov), _symmetric(dcov), 0.0)
    return (cov, info), (dcov, jnp.zeros_like(info))
