r"""The stability region S of one Laplacian mode (paper label ``eq: S``, Theorem 1).

A mode with eigenvalue :math:`\lambda`, gain :math:`\beta` and delay
:math:`\tau` has characteristic function
:math:`\Delta(s) = s^2 + \lambda(\beta + s)e^{-s\tau}`.  With
:math:`s_1 = \lambda\tau` and :math:`s_2 = \beta\tau` it is exponentially
stable iff :math:`(s_1, s_2) \in S`, where

.. math::

    S = \{(s_1, s_2) : 0 < s_1 < \pi/2,\; 0 < s_2 < a\cot a,\;
          a \in (0, \pi/2),\; a \sin a = s_1\}.

The curved boundary is the curve :math:`a \mapsto (a\sin a, a\cot a)`,
:math:`a \in (0, \pi/2)`: on it a root pair :math:`\pm i a` sits on the
imaginary axis.  The curve decreases from :math:`(0, 1)` to
:math:`(\pi/2, 0)`, so it is the graph of :func:`max_stable_s2` and also of
its inverse :func:`max_stable_s1`.

All functions are elementwise, broadcast like NumPy, and are jit-, vmap- and
grad-safe (the Newton solves use a fixed number of iterations and are
differentiated, to any order, through the implicit-function theorem).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .._config import ensure_float64
from .._validation import as_float

__all__ = [
    "in_stability_region",
    "max_stable_s2",
    "max_stable_s1",
    "stability_margin",
    "max_stable_s1_derivatives",
]

_HALF_PI = jnp.pi / 2
_NEWTON_STEPS = 8
# d²s1/ds2² on the boundary near s2 = 1 as a series in x = a² (coefficients by mpmath at 120 digits:
# -21/5, 1251/700, -222/875, ...), used for x < _CURVATURE_SERIES_X: there the AD quotient cancels
# (relative error ~1e-16/x: -4.26 instead of -4.2 at s2 = 1 - 1e-14); the series' error there is < 3e-17
_CURVATURE_SERIES = (-21.0 / 5.0, 1251.0 / 700.0, -222.0 / 875.0, 0.012289888682745826)
_CURVATURE_SERIES_X = 1e-3


def delay_power_times(tau, value, power: int):
    r"""``tau**power * value``, and ``+inf`` with zero derivative where ``value`` is ``+inf``.

    The mode variances are :math:`\tau^p` times a kernel that is ``+inf``
    outside S with zero gradient; a plain product would carry
    :math:`p\tau^{p-1}\cdot\infty` into the :math:`\tau`-derivative there
    (``+inf`` instead of the documented 0).

    Examples
    --------
    >>> import jax
    >>> from riskdesign.kernel.stability import delay_power_times
    >>> float(jax.grad(lambda t: delay_power_times(t, float("inf"), 3))(0.8))
    0.0
    >>> float(jax.grad(lambda t: delay_power_times(t, 2.0, 3))(0.5))
    1.5
    """
    finite = jnp.isfinite(value)
    return jnp.where(finite, tau**power * jnp.where(finite, value, 0.0), value)


def _newton(residual, derivative, target, a0, lo, hi):
    """Clamped Newton iterations for ``residual(a) = target`` on ``(lo, hi)``."""
    # a rolled loop: keeps compiled programs that call this (the optimizer
    # step) small; the trip count is fixed, so it is jit/vmap safe
    def step(_, a):
        return jnp.clip(a - (residual(a) - target) / derivative(a), lo, hi)

    return jax.lax.fori_loop(0, _NEWTON_STEPS, step, a0)


def _residual_s1(a):
    return a * jnp.sin(a)


def _derivative_s1(a):
    return jnp.sin(a) + a * jnp.cos(a)


def _residual_s2(a):
    """1 - a cot a, by its Taylor series for small a (no cancellation near s2 = 1)."""
    a2 = a * a
    series = a2 * (1 / 3 + a2 * (1 / 45 + a2 * (2 / 945 + a2 * (1 / 4725 + a2 * (2 / 93555)))))
    return jnp.where(a < 0.05, series, 1 - a / jnp.tan(jnp.maximum(a, 0.05)))


def _derivative_s2(a):
    """d(1 - a cot a)/da = a / sin^2 a - cot a (series for small a)."""
    a2 = a * a
    series = a * (2 / 3 + a2 * (4 / 45 + a2 * (12 / 945 + a2 * (8 / 4725))))
    big = jnp.maximum(a, 0.05)
    return jnp.where(a < 0.05, series, big / jnp.sin(big) ** 2 - 1 / jnp.tan(big))


@jax.custom_jvp
def _a_from_s1(s1):
    """The a in (0, pi/2) with a sin a = s1 (s1 clipped into (0, pi/2))."""
    s = jnp.clip(s1, 1e-300, _HALF_PI * (1 - 1e-15))
    a0 = jnp.minimum(jnp.sqrt(s), _HALF_PI * 0.999)
    return _newton(_residual_s1, _derivative_s1, s, a0, 1e-300, _HALF_PI)


@_a_from_s1.defjvp
def _a_from_s1_jvp(primals, tangents):
    # implicit-function theorem; the rule calls the primal again, so higher
    # derivatives are exact too (d2a/ds2 = -g''(a) a'^2 / g'(a), etc.)
    (s1,), (s1_dot,) = primals, tangents
    a = _a_from_s1(s1)
    return a, s1_dot / _derivative_s1(a)


@jax.custom_jvp
def _a_from_s2(s2):
    """The a in (0, pi/2) with a cot a = s2 (s2 clipped into (0, 1))."""
    s = jnp.clip(s2, 1e-300, 1 - 1e-300)
    # solve 1 - a cot a = 1 - s2 (exact subtraction for s2 >= 1/2); initial
    # guesses from the two ends: 1 - a cot a ~ a^2/3 and a cot a ~ (pi/2 - a) pi/2
    a_small = jnp.sqrt(3 * (1 - s))
    a_big = _HALF_PI - 2 * s / jnp.pi
    a0 = jnp.clip(jnp.where(s > 0.5, a_small, a_big), 1e-300, _HALF_PI * (1 - 1e-12))
    return _newton(_residual_s2, _derivative_s2, 1 - s, a0, 1e-300, _HALF_PI)


@_a_from_s2.defjvp
def _a_from_s2_jvp(primals, tangents):
    (s2,), (s2_dot,) = primals, tangents
    a = _a_from_s2(s2)
    return a, -s2_dot / _derivative_s2(a)


# the public functions validate, then call these jitted cores: an eager call (a host-side check
# in the design layer) then costs one dispatch instead of re-tracing the Newton loop every time
@jax.jit
def _max_stable_s2(s1):
    inside = (s1 > 0) & (s1 < _HALF_PI)
    a = _a_from_s1(jnp.where(inside, s1, 1.0))
    return jnp.where(jnp.isnan(s1), jnp.nan, jnp.where(inside, a / jnp.tan(a), 0.0))


@jax.jit
def _max_stable_s1(s2):
    inside = (s2 > 0) & (s2 < 1)
    a = _a_from_s2(jnp.where(inside, s2, 0.5))
    value = jnp.where(inside, a * jnp.sin(a), 0.0)
    return jnp.where(jnp.isnan(s2), jnp.nan, jnp.where(s2 <= 0, _HALF_PI, value))


def max_stable_s2(s1):
    r"""Largest stable :math:`s_2` at a given :math:`s_1`: :math:`a\cot a` with :math:`a\sin a = s_1`.

    Parameters
    ----------
    s1 : array_like
        :math:`\lambda\tau`.

    Returns
    -------
    jax.Array
        :math:`a\cot a` for :math:`0 < s_1 < \pi/2`; ``0`` for
        :math:`s_1 \ge \pi/2` and for :math:`s_1 \le 0` (no stable
        :math:`s_2` there).  The limit at :math:`s_1 \to 0^+` is 1.  NaN
        for NaN.

    Raises
    ------
    InvalidTypeError
        If ``s1`` is not a real number or array.

    Examples
    --------
    >>> import riskdesign as rd
    >>> round(float(rd.max_stable_s2(1.0)), 6)
    0.547352
    >>> float(rd.max_stable_s2(2.0))
    0.0

    Notes
    -----
    Paper label ``eq: S``.  Newton on :math:`a\sin a = s_1`, 8 clamped steps (converged to rounding level from the initial guess on the whole range).
    """
    ensure_float64()
    return _max_stable_s2(as_float(s1, "s1"))


def max_stable_s1(s2):
    r"""Largest stable :math:`s_1` at a given :math:`s_2`: :math:`a\sin a` with :math:`a\cot a = s_2`.

    Parameters
    ----------
    s2 : array_like
        :math:`\beta\tau`.

    Returns
    -------
    jax.Array
        :math:`a\sin a` for :math:`0 < s_2 < 1`; ``0`` for :math:`s_2 \ge 1`;
        :math:`\pi/2` (the limit :math:`s_2 \to 0^+`) for :math:`s_2 \le 0`,
        where :func:`in_stability_region` is nevertheless false.  NaN for NaN.

    Raises
    ------
    InvalidTypeError
        If ``s2`` is not a real number or array.

    Examples
    --------
    >>> import riskdesign as rd
    >>> round(float(rd.max_stable_s1(0.5)), 6)
    1.071162
    >>> float(rd.max_stable_s1(1.5))
    0.0

    Notes
    -----
    Paper label ``eq: S`` (the inverse description of the same curve).
    """
    ensure_float64()
    return _max_stable_s1(as_float(s2, "s2"))


def _half_sin_diff(a):
    """sin a cos a - a = (sin 2a - 2a)/2, by its series for small a (no cancellation near s2 = 1)."""
    x = 2.0 * a
    x2 = x * x
    series = -x * x2 / 12.0 * (1.0 - x2 / 20.0 * (1.0 - x2 / 42.0 * (1.0 - x2 / 72.0)))
    return jnp.where(a < 0.05, series, jnp.sin(a) * jnp.cos(a) - a)


def _boundary_slope(a):
    """d s1 / d s2 along the curved boundary, at the parameter a (s1 = a sin a, s2 = a cot a)."""
    s = jnp.sin(a)
    return (s + a * jnp.cos(a)) * s * s / _half_sin_diff(a)


def max_stable_s1_derivatives(s2):
    r"""``max_stable_s1(s2)`` and its first two derivatives, from one Newton solve.

    On the curved boundary :math:`s_1 = a\sin a`, :math:`s_2 = a\cot a`, so
    :math:`ds_1/ds_2 = (\sin a + a\cos a)\sin^2 a/(\sin a\cos a - a)` and the
    second derivative is its derivative in a divided by :math:`ds_2/da =
    (\sin a\cos a - a)/\sin^2 a`.  For ``0 < s2 < 1`` only (the design layer's
    iterates); jit/vmap-safe.

    Examples
    --------
    >>> from riskdesign.kernel.stability import max_stable_s1_derivatives
    >>> [round(float(v), 6) for v in max_stable_s1_derivatives(0.5)]
    [1.071162, -1.449432, -2.209803]
    """
    ensure_float64()
    s2 = as_float(s2, "s2")
    a = _a_from_s2(jnp.clip(s2, 1e-300, 1 - 1e-16))
    slope = _boundary_slope(a)
    x = a * a
    near_one = x < _CURVATURE_SERIES_X
    c0, c1, c2, c3 = _CURVATURE_SERIES
    series = c0 + x * (c1 + x * (c2 + x * c3))
    a_far = jnp.where(near_one, 0.5, a)   # the quotient only where it is accurate (finite gradients elsewhere)
    ds2_da = _half_sin_diff(a_far) / jnp.sin(a_far) ** 2
    quotient = jax.grad(lambda v: jnp.sum(_boundary_slope(v)))(a_far) / ds2_da
    return a * jnp.sin(a), slope, jnp.where(near_one, series, quotient)


def in_stability_region(s1, s2):
    r"""Whether :math:`(s_1, s_2) \in S` (open set; the boundary is outside).

    Parameters
    ----------
    s1, s2 : array_like
        :math:`\lambda\tau` and :math:`\beta\tau`; broadcast together.

    Returns
    -------
    jax.Array of bool
        False where ``s1`` or ``s2`` is NaN (an unknown point is not
        certified stable; :func:`stability_margin` and
        :func:`riskdesign.f` are NaN there).

    Raises
    ------
    InvalidTypeError
        If an argument is not a real number or array.

    Examples
    --------
    >>> import riskdesign as rd
    >>> rd.in_stability_region([1.111, 1.5, 0.5], [0.22, 0.5, 0.0]).tolist()
    [True, False, False]

    Notes
    -----
    Theorem 1: the delayed mode is exponentially stable iff
    :math:`0 < s_2 < \mathrm{max\_stable\_s2}(s_1)`.
    """
    return stability_margin(s1, s2) > 0


def stability_margin(s1, s2):
    r"""Signed distance in :math:`s_1` to the curved boundary of S.

    Parameters
    ----------
    s1, s2 : array_like
        :math:`\lambda\tau` and :math:`\beta\tau`; broadcast together.

    Returns
    -------
    jax.Array
        ``max_stable_s1(s2) - s1`` when ``s1 > 0`` and ``s2 > 0``: positive
        inside S, zero on the curved boundary, negative beyond it (also for
        ``s2 >= 1``, where it equals ``-s1``).  When ``s1 <= 0`` or
        ``s2 <= 0`` it is ``min(s1, s2)`` (not positive).  NaN where
        ``s1`` or ``s2`` is NaN.  Differentiable inside S with
        :math:`\partial m/\partial s_1 = -1`.

    Raises
    ------
    InvalidTypeError
        If an argument is not a real number or array.

    Examples
    --------
    >>> import riskdesign as rd
    >>> round(float(rd.stability_margin(1.0, 0.5)), 6)
    0.071162

    Notes
    -----
    This is the margin quoted in ``shared/reference/f_reference.csv`` and the
    quantity that :func:`riskdesign.optimize` keeps above ``m_min`` for
    every mode.
    """
    ensure_float64()
    s1 = as_float(s1, "s1")
    s2 = as_float(s2, "s2")
    s1, s2 = jnp.broadcast_arrays(s1, s2)
    positive = (s1 > 0) & (s2 > 0)
    curved = max_stable_s1(jnp.where(positive, s2, 0.5)) - s1
    return jnp.where(positive, curved, jnp.minimum(s1, s2))
