r"""Rational approximation of f (paper Appendix A, ``eq: equationsimpler``).

For fixed :math:`s_2` the paper projects :math:`f(\cdot, s_2)` in
:math:`L^2([0.1, u(s_2)])` onto

.. math::

    \mathcal T_{s_2} = \{1, s_1, s_1^{-1}, s_1^2, s_1^{-2}, s_1^3,
                        (s_1 - p)^{-1}, s_1^4\},

which is the same space as :math:`\{s_1^k / (s_1^2 (s_1 - p))\}_{k=0}^{7}`, so
the projection is written

.. math::

    \tilde f(s_1, s_2) = \frac{\sum_{k=0}^{7} \alpha_k(s_2)\, s_1^k}
                              {s_1^2\,(s_1 - p(s_2))}.

Variants (``variant=``)

``"paper"``
    pole :math:`p = s^*(s_2)`, the root of :math:`s^*\cot s^* = s_2`, as
    printed.  :math:`s^*` is **not** on the boundary of S: the boundary is
    :math:`\vartheta(s_2) = a\sin a < a = s^*` (``max_stable_s1``), so the
    paper's pole lies outside S and its set
    :math:`\bar S = [0.1, s^* - 0.05]\times[0.1, 0.9]` leaves S for
    :math:`s_2 > 0.37023` (see :func:`paper_domain_excess`).  The fit and
    the error are therefore taken on the corrected interval
    :math:`[0.1, \vartheta(s_2) - 0.05]` (where f is finite).
``"corrected"`` (default)
    pole :math:`p = \vartheta(s_2)` (the true simple pole of f) on
    :math:`[0.1, \vartheta(s_2) - 0.05]`.
``"simplified_paper"``, ``"simplified_corrected"``
    the paper's simplified form: :math:`\alpha_2, \alpha_3, \alpha_4 =
    -0.0742, 0.0198, -0.0036` fixed, :math:`\alpha_5..\alpha_7 = 0`, only
    :math:`\alpha_0(s_2), \alpha_1(s_2)` fitted, with either pole.

The projection uses the paper's unweighted inner product
(``weight="uniform"``) evaluated by Gauss–Legendre quadrature with exact f
(:func:`riskdesign.f`); ``weight="relative"`` (weight :math:`1/f^2`) is an
improvement that minimises the relative error instead.  Measured errors are
in ``docs/limits.md`` and :func:`rational_error`.

:func:`f_rational_raw` (what ``riskdesign.f(..., method="rational")`` calls)
uses the ``"corrected"`` variant with ``weight="relative"`` through a
coefficient table on an :math:`s_2` grid with cubic interpolation.
"""

from __future__ import annotations

import functools
import threading

import jax
import jax.numpy as jnp
import numpy as np

from .._config import ensure_float64
from ._lyapunov import f_lyapunov_raw
from .._validation import as_float, check_option
from ..errors import InvalidArgumentError
from .stability import _a_from_s2, max_stable_s1

__all__ = [
    "VARIANTS",
    "PAPER_ALPHAS",
    "pole_location",
    "paper_domain_excess",
    "fit_interval",
    "rational_coefficients",
    "rational_eval",
    "rational_error",
    "rational_valid",
    "f_rational_raw",
]

VARIANTS = ("corrected", "paper", "simplified_corrected", "simplified_paper")
WEIGHTS = ("uniform", "relative")
# alpha_2 .. alpha_7 as printed in Appendix A
PAPER_ALPHAS = (-0.0742, 0.0198, -0.0036, 0.0008, -1e-4, 1e-6)
S1_MIN, S2_MIN, S2_MAX, EDGE_GAP = 0.1, 0.1, 0.9, 0.05
_N_NODES = 160  # Gauss-Legendre nodes of the projection
_N_TABLE = 321  # s2 grid of the f_rational_raw table (step 0.0025)
_exact = jax.jit(f_lyapunov_raw)  # one compile per grid size, reused by every fit


def _exact_f(s1, s2) -> np.ndarray:
    s1, s2 = np.broadcast_arrays(np.asarray(s1, dtype=float), np.asarray(s2, dtype=float))
    return np.asarray(_exact(jnp.asarray(s1), jnp.asarray(s2)))


def pole_location(s2):
    r"""The paper's pole :math:`s^*(s_2)` and the true boundary :math:`\vartheta(s_2)`.

    Parameters
    ----------
    s2 : array_like
        Values in (0, 1).

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        ``s_star`` with :math:`s^*\cot s^* = s_2` and
        ``boundary = max_stable_s1(s2)`` :math:`= s^*\sin s^*`.  Always
        ``boundary < s_star``: the paper's pole is outside S.

    Examples
    --------
    >>> s_star, boundary = pole_location(0.5)
    >>> round(float(s_star), 4), round(float(boundary), 4)
    (1.1656, 1.0712)
    """
    ensure_float64()
    s2 = as_float(s2, "s2")
    return np.asarray(_a_from_s2(s2)), np.asarray(max_stable_s1(s2))


def paper_domain_excess(s2):
    r"""How far the paper's :math:`\bar S` reaches beyond S at :math:`s_2`.

    Returns :math:`(s^*(s_2) - 0.05) - \vartheta(s_2)`; positive values mean
    that part of :math:`[0.1, s^* - 0.05]` lies outside S (f is infinite
    there as a variance).

    Examples
    --------
    >>> float(paper_domain_excess(0.1)) < 0 < float(paper_domain_excess(0.5))
    True
    """
    s_star, boundary = pole_location(s2)
    return s_star - EDGE_GAP - boundary


def fit_interval(s2: float) -> tuple[float, float]:
    r"""The :math:`s_1` interval :math:`[0.1, \vartheta(s_2) - 0.05]` used by every variant."""
    return S1_MIN, float(max_stable_s1(s2)) - EDGE_GAP


def _basis(s1, pole):
    """Columns s1^k / (s1^2 (s1 - pole)), k = 0..7."""
    s1 = np.asarray(s1, dtype=float)[:, None]
    return s1 ** np.arange(8) / (s1**2 * (s1 - pole))


def _check_s2(s2) -> float:
    s2 = float(s2)
    if not S2_MIN - 1e-12 <= s2 <= S2_MAX + 1e-12:
        raise InvalidArgumentError(f"s2: expected a value in [0.1, 0.9], got {s2!r}")
    return s2


def _fit_batch(s2_values, variant: str, weight: str, n_nodes: int) -> tuple:
    """Projections at many s2 at once: one exact-f call, then 8x8 least squares each."""
    s2_values = np.asarray(s2_values, dtype=float)
    s_star, boundary = pole_location(s2_values)
    poles = s_star if variant.endswith("paper") else boundary
    x, w0 = np.polynomial.legendre.leggauss(n_nodes)
    lo, hi = S1_MIN, boundary - EDGE_GAP
    s1 = lo + (hi - lo)[:, None] * (x + 1) / 2
    weights = w0 * (hi - lo)[:, None] / 2
    exact = _exact_f(s1, s2_values[:, None])
    alphas = np.array([
        _project(s1[i], exact[i], weights[i], poles[i], variant, weight)
        for i in range(s2_values.size)
    ])
    return alphas, poles


def _project(s1, exact, w, pole, variant, weight):
    """Weighted least squares = L2 projection on the Gauss-Legendre nodes."""
    if weight == "relative":
        w = w / exact**2
    basis = _basis(s1, pole)
    target = exact.copy()
    if variant.startswith("simplified"):
        target -= basis[:, 2:5] @ np.asarray(PAPER_ALPHAS[:3])
        basis = basis[:, :2]
    sw = np.sqrt(w)[:, None]
    scale = np.linalg.norm(basis * sw, axis=0)  # column scaling: well-posed lstsq
    coef = np.linalg.lstsq(basis * sw / scale, target * sw[:, 0], rcond=None)[0] / scale
    if variant.startswith("simplified"):
        coef = np.concatenate([coef, PAPER_ALPHAS[:3], np.zeros(3)])
    return coef


def rational_coefficients(s2, *, variant: str = "corrected", weight: str = "uniform",
                          n_nodes: int = _N_NODES):
    r"""Coefficients :math:`\alpha_0..\alpha_7` and pole of the projection.

    Parameters
    ----------
    s2 : float or 1-D array_like
        Values in [0.1, 0.9].
    variant : {"corrected", "paper", "simplified_corrected", "simplified_paper"}
    weight : {"uniform", "relative"}
        ``"uniform"`` is the paper's :math:`L^2` inner product; ``"relative"``
        weights by :math:`1/f^2`.
    n_nodes : int
        Gauss–Legendre nodes on :func:`fit_interval`.

    Returns
    -------
    (numpy.ndarray, float or numpy.ndarray)
        ``alpha`` of shape (8,) (or (len(s2), 8)) and the pole ``p``, with
        :math:`\tilde f = \sum_k \alpha_k s_1^k / (s_1^2 (s_1 - p))`.

    Raises
    ------
    InvalidArgumentError
        If an ``s2`` is outside [0.1, 0.9] or an option is unknown.

    Examples
    --------
    >>> alpha, p = rational_coefficients(0.5, variant="simplified_paper")
    >>> alpha[2:5].tolist(), round(p, 4)
    ([-0.0742, 0.0198, -0.0036], 1.1656)
    >>> rational_coefficients([0.2, 0.8])[0][:, 2].round(4).tolist()   # ~ -0.0742 (paper)
    [-0.0748, -0.068]
    """
    ensure_float64()
    check_option(variant, "variant", VARIANTS)
    check_option(weight, "weight", WEIGHTS)
    scalar = np.ndim(s2) == 0
    values = np.array([_check_s2(v) for v in np.atleast_1d(s2)])
    alphas, poles = _fit_batch(values, variant, weight, int(n_nodes))
    return (alphas[0], float(poles[0])) if scalar else (alphas, poles)


def rational_eval(s1, alpha, pole):
    r""":math:`\sum_k \alpha_k s_1^k / (s_1^2 (s_1 - p))` (numpy, elementwise in ``s1``)."""
    s1 = np.asarray(s1, dtype=float)
    return np.polynomial.polynomial.polyval(s1, np.asarray(alpha)) / (s1**2 * (s1 - pole))


def rational_error(s2_values=None, *, variant: str = "corrected", weight: str = "uniform",
                   n_s1: int = 400):
    r"""Maximum relative error :math:`\eta = |1 - \tilde f/f|` over :math:`\bar S`.

    Parameters
    ----------
    s2_values : array_like, optional
        :math:`s_2` values (default: 81 points spanning [0.1, 0.9]).
    variant, weight : str
        See :func:`rational_coefficients`.
    n_s1 : int
        Uniform evaluation points per :math:`s_2` on :func:`fit_interval`
        (different from the fit nodes).

    Returns
    -------
    dict
        ``max_eta``, ``argmax`` (s1, s2) and ``per_s2`` (array of maxima).

    Examples
    --------
    >>> rational_error([0.5], variant="corrected")["max_eta"] < 1e-3
    True
    """
    ensure_float64()
    check_option(variant, "variant", VARIANTS)
    check_option(weight, "weight", WEIGHTS)
    s2_values = np.linspace(S2_MIN, S2_MAX, 81) if s2_values is None else np.atleast_1d(s2_values)
    s2_values = np.array([_check_s2(v) for v in s2_values])
    alphas, poles = _fit_batch(s2_values, variant, weight, _N_NODES)
    hi = np.asarray(max_stable_s1(s2_values)) - EDGE_GAP
    s1 = S1_MIN + (hi - S1_MIN)[:, None] * np.linspace(0, 1, n_s1)
    exact = _exact_f(s1, s2_values[:, None])
    approx = np.array([rational_eval(s1[i], alphas[i], poles[i]) for i in range(s2_values.size)])
    eta = np.abs(1 - approx / exact)
    i, j = np.unravel_index(np.argmax(eta), eta.shape)
    return {"max_eta": float(eta[i, j]), "argmax": (float(s1[i, j]), float(s2_values[i])),
            "per_s2": eta.max(axis=1)}


@functools.cache
def _table():
    """alpha_k(s2) of the corrected/relative fit on a uniform s2 grid (numpy)."""
    grid = np.linspace(S2_MIN, S2_MAX, _N_TABLE)
    return grid, _fit_batch(grid, "corrected", "relative", _N_NODES)[0]


def _table_outside_traces() -> None:
    """Compute the table once, eagerly, whatever trace (jit, vmap, grad) the caller is in.

    JAX's trace state is per thread, so the table is computed in a helper
    thread: ``jax.ensure_compile_time_eval`` only escapes ``jit``, and a first
    call under ``vmap`` failed (a batched tracer reached NumPy).
    """
    if _table.cache_info().currsize:
        return
    failure = []

    def compute():
        try:
            _table()
        except BaseException as exc:  # noqa: BLE001 - re-raised in the caller's thread
            failure.append(exc)

    worker = threading.Thread(target=compute, name="riskdesign-rational-table")
    worker.start()
    worker.join()
    if failure:
        raise failure[0]


def _into_table(s2):
    """s2 clamped to the table [S2_MIN, S2_MAX] with derivative 1 at its ends.

    Not ``jnp.clip``: its derivative is 1/2 at a bound (JAX splits max/min ties), and the ends are inside
    the validity set -- df/ds2 at s2 = 0.1 came out 77 % low.
    """
    return jnp.where(s2 < S2_MIN, S2_MIN, jnp.where(s2 > S2_MAX, S2_MAX, s2))


def _interpolate_alphas(s2):
    """Cubic Lagrange interpolation of the table at s2 (jit-able)."""
    grid, alphas = _table()
    step = grid[1] - grid[0]
    t = (_into_table(s2) - S2_MIN) / step
    i = jnp.clip(jnp.floor(t).astype(int) - 1, 0, _N_TABLE - 4)
    u = t - i  # position relative to node i, in [1, 2] inside the table
    nodes = jnp.arange(4.0)
    out = 0.0
    for m in range(4):
        others = [k for k in range(4) if k != m]
        lm = jnp.prod(jnp.stack([(u - nodes[k]) / (m - k) for k in others]), axis=0)
        out = out + lm[..., None] * jnp.asarray(alphas)[i + m]
    return out


def rational_valid(s1, s2):
    r"""Whether :math:`(s_1, s_2)` is in the validity set of :func:`f_rational_raw`.

    That set is :math:`0.1 \le s_2 \le 0.9`,
    :math:`0.1 \le s_1 \le \vartheta(s_2) - 0.05` (inside S).

    Examples
    --------
    >>> rational_valid([0.5, 1.1], 0.5).tolist()
    [True, False]
    """
    ensure_float64()
    s1, s2 = jnp.broadcast_arrays(as_float(s1, "s1"), as_float(s2, "s2"))
    inside_s2 = (s2 >= S2_MIN) & (s2 <= S2_MAX)
    return inside_s2 & (s1 >= S1_MIN) & (s1 <= max_stable_s1(s2) - EDGE_GAP)


def f_rational_raw(s1, s2):
    r"""f by the corrected rational approximation; exact f outside its validity set.

    Parameters
    ----------
    s1, s2 : jax.Array
        Points inside S (``riskdesign.f`` masks the rest), same shape.

    Returns
    -------
    jax.Array
        :math:`\tilde f` where :func:`rational_valid` holds (measured
        :math:`\max\eta = 3.2\cdot 10^{-7}`, near s2 = 0.1, see ``docs/limits.md``);
        elsewhere the exact value from the Lyapunov method (the rational
        form is not accurate there: it has no :math:`1/s_1^2` blow-up control
        below 0.1 and the pole is too close above).  jit/vmap/grad-safe.

    Examples
    --------
    >>> import riskdesign as rd
    >>> round(float(rd.f(1.111, 0.22, method="rational")), 3)
    25.461

    Notes
    -----
    The first call computes the table (321 projections, ~1 s); it runs
    eagerly even when first called under ``jit``.
    """
    _table_outside_traces()
    valid = rational_valid(s1, s2)
    s2c = _into_table(s2)
    pole = max_stable_s1(s2c)
    s1c = jnp.where(valid, s1, 0.5 * (S1_MIN + pole - EDGE_GAP))
    alpha = _interpolate_alphas(s2c)
    numerator = _horner(alpha, s1c)
    approx = numerator / (s1c**2 * (s1c - pole))
    return jnp.where(valid, approx, f_lyapunov_raw(s1, s2))


def _horner(alpha, s1):
    out = jnp.zeros_like(s1)
    for k in range(7, -1, -1):
        out = out * s1 + alpha[..., k]
    return out
