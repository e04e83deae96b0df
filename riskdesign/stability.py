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
differentiated through the implicit-function theorem).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ._config import ensure_float64
from ._validation import as_float

__all__ = [
    "in_stability_region",
    "max_stable_s2",
    "max_stable_s1",
    "stability_margin",
]

_HALF_PI = jnp.pi / 2
_NEWTON_STEPS = 40


def _solve_monotone(residual, derivative, target, a0, lo, hi):
    """Clamped Newton for ``residual(a) = target`` on ``(lo, hi)``.

    The iterations run on stop-gradient values; one last Newton step with
    gradients restores the exact implicit derivative ``da/dt = 1/residual'(a)``.
    """
    t = jax.lax.stop_gradient(target)
    a = a0
    for _ in range(_NEWTON_STEPS):
        step = (residual(a) - t) / derivative(a)
        a = jnp.clip(a - step, lo, hi)
    a = jax.lax.stop_gradient(a)
    return a - (residual(a) - target) / derivative(a)


def _a_from_s1(s1):
    """The a in (0, pi/2) with a sin a = s1 (s1 clipped into (0, pi/2))."""
    s = jnp.clip(s1, 1e-300, _HALF_PI * (1 - 1e-15))
    a0 = jnp.minimum(jnp.sqrt(s), _HALF_PI * 0.999)
    return _solve_monotone(
        lambda a: a * jnp.sin(a),
        lambda a: jnp.sin(a) + a * jnp.cos(a),
        s, a0, 1e-300, _HALF_PI,
    )


def _a_from_s2(s2):
    """The a in (0, pi/2) with a cot a = s2 (s2 clipped into (0, 1))."""
    s = jnp.clip(s2, 1e-300, 1 - 1e-16)
    # initial guess from the two ends: a cot a ~ 1 - a^2/3 and ~ (pi/2 - a) pi/2
    a_small = jnp.sqrt(3 * (1 - s))
    a_big = _HALF_PI - 2 * s / jnp.pi
    a0 = jnp.clip(jnp.where(s > 0.5, a_small, a_big), 1e-8, _HALF_PI * (1 - 1e-12))
    return _solve_monotone(
        lambda a: a / jnp.tan(a),
        lambda a: 1 / jnp.tan(a) - a / jnp.sin(a) ** 2,
        s, a0, 1e-300, _HALF_PI,
    )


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
        :math:`s_2` there).  The limit at :math:`s_1 \to 0^+` is 1.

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
    Paper label ``eq: S``.  Newton on :math:`a\sin a = s_1`, 40 clamped steps.
    """
    ensure_float64()
    s1 = as_float(s1, "s1")
    inside = (s1 > 0) & (s1 < _HALF_PI)
    a = _a_from_s1(jnp.where(inside, s1, 1.0))
    return jnp.where(inside, a / jnp.tan(a), 0.0)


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
        where :func:`in_stability_region` is nevertheless false.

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
    s2 = as_float(s2, "s2")
    inside = (s2 > 0) & (s2 < 1)
    a = _a_from_s2(jnp.where(inside, s2, 0.5))
    value = jnp.where(inside, a * jnp.sin(a), 0.0)
    return jnp.where(s2 <= 0, _HALF_PI, value)


def in_stability_region(s1, s2):
    r"""Whether :math:`(s_1, s_2) \in S` (open set; the boundary is outside).

    Parameters
    ----------
    s1, s2 : array_like
        :math:`\lambda\tau` and :math:`\beta\tau`; broadcast together.

    Returns
    -------
    jax.Array of bool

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
        ``s2 <= 0`` it is ``min(s1, s2)`` (not positive).  Differentiable
        inside S with :math:`\partial m/\partial s_1 = -1`.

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
