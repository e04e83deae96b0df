r"""The kernel function f of Lemma 1 and the variance of one Laplacian mode.

.. math::

    f(s_1, s_2) = \int_{\mathbb R} \frac{dr}{(s_1 s_2 - r^2\cos r)^2
                  + r^2 (s_1 - r\sin r)^2}
    \qquad\text{(paper label ``eq: functionf``)}

is finite only on the stability region S (:mod:`riskdesign.kernel.stability`).
Three evaluation methods share one interface:

``"lyapunov"`` (default)
    exact, through the delay Lyapunov equation collapsed to a 4×4 linear
    ODE with a closed-form exponential (:mod:`riskdesign.kernel._lyapunov`).
    Relative error ~1e-11 at boundary margin 1e-5, ~7e7 evaluations/s.
``"quadrature"``
    fixed-node quadrature whose nodes are placed around the dominant
    characteristic root (:mod:`riskdesign.kernel._quadrature`).
``"rational"``
    the paper's Appendix A rational approximation with the pole corrected
    to the true boundary of S (:mod:`riskdesign.kernel.rational`): measured
    max relative error 3.2e-7 on the corrected compact set
    :math:`\bar S` (between table nodes near s2 = 0.1; 1.2e-8 for
    0.2 <= s2 <= 0.5); elsewhere inside S it falls back to the exact value.
"""

from __future__ import annotations

import importlib

import jax.numpy as jnp

from .._config import ensure_float64
from ._lyapunov import f_lyapunov_raw
from .._validation import as_float, check_option
from .stability import delay_power_times, in_stability_region

__all__ = ["f", "mode_variance", "METHODS"]

METHODS = ("lyapunov", "quadrature", "rational")
DEFAULT_METHOD = "lyapunov"

# a point well inside S, substituted where the input is outside S so that the
# unused branch of ``jnp.where`` has finite values and finite gradients
_SAFE_S1, _SAFE_S2 = 1.0, 0.2
# below this value of max(lam*tau, beta*tau) the delay is resolved by the
# second-order Taylor expansion in tau (relative error < 1e-17)
_SMALL_DELAY = 1e-6


def raw_function(method: str):
    """The unmasked implementation of f for ``method`` (imported lazily)."""
    if method == "lyapunov":
        return f_lyapunov_raw
    if method == "quadrature":
        return importlib.import_module("riskdesign.kernel._quadrature").f_quadrature_raw
    return importlib.import_module("riskdesign.kernel.rational").f_rational_raw


def f(s1, s2, *, method: str = DEFAULT_METHOD):
    r"""Evaluate :math:`f(s_1, s_2)` (paper label ``eq: functionf``).

    Parameters
    ----------
    s1, s2 : array_like
        :math:`\lambda\tau` and :math:`\beta\tau`; broadcast like NumPy.
    method : {"lyapunov", "quadrature", "rational"}, keyword-only
        Evaluation method, see :mod:`riskdesign.kernel.core`.

    Returns
    -------
    jax.Array
        float64 values of f; ``+inf`` where :math:`(s_1, s_2) \notin S`,
        including on the boundary of S (the integral is finite there but is
        not a variance: the mode is not asymptotically stable); NaN where
        ``s1`` or ``s2`` is NaN (eagerly and under ``jit``; gradient 0 there).

    Raises
    ------
    InvalidArgumentError
        If ``method`` is unknown.
    InvalidTypeError
        If ``s1`` or ``s2`` is not a real number or array.

    Examples
    --------
    >>> import riskdesign as rd
    >>> round(float(rd.f(1.111, 0.22)), 4)
    25.4608
    >>> float(rd.f(1.6, 0.2))
    inf
    >>> float(rd.f(float("nan"), 0.2))
    nan

    Notes
    -----
    Works under ``jit``, ``vmap``, ``grad`` and ``jacfwd`` in both arguments.
    Outside S the value is ``inf`` and the gradient is exactly ``0`` (the
    inputs are replaced by a safe interior point in the unused branch); use
    :func:`riskdesign.stability_margin` as a barrier to stay inside.
    """
    ensure_float64()
    check_option(method, "method", METHODS)
    s1 = as_float(s1, "s1")
    s2 = as_float(s2, "s2")
    s1, s2 = jnp.broadcast_arrays(s1, s2)
    inside = in_stability_region(s1, s2)
    value = raw_function(method)(jnp.where(inside, s1, _SAFE_S1), jnp.where(inside, s2, _SAFE_S2))
    # NaN is not "outside S": an unknown point must not read as a (finite or infinite) answer
    return jnp.where(jnp.isnan(s1) | jnp.isnan(s2), jnp.nan, jnp.where(inside, value, jnp.inf))


def _delay_free_expansion(lam, beta, tau):
    """Variance to second order in tau: exact at tau = 0, smooth across it."""
    v0 = 1.0 / (2.0 * lam**2 * beta)
    v1 = 1.0 / (2.0 * lam**2)
    v2 = beta / (2.0 * lam**2) + 1.0 / (4.0 * lam)
    return v0 + tau * (v1 + tau * v2)


def mode_variance(lam, beta, tau, *, method: str = DEFAULT_METHOD):
    r"""Steady-state position variance of one Laplacian mode under unit noise.

    Parameters
    ----------
    lam : array_like
        Laplacian eigenvalue :math:`\lambda`.
    beta : array_like
        Position gain :math:`\beta`.
    tau : array_like
        Communication delay :math:`\tau \ge 0`.
    method : str, keyword-only
        Method for f, see :func:`f`.

    Returns
    -------
    jax.Array
        :math:`\tau^3 f(\lambda\tau, \beta\tau)/(2\pi)` (Lemma 1), and
        :math:`1/(2\lambda^2\beta)` at :math:`\tau = 0`; ``+inf`` when
        :math:`\lambda \le 0`, :math:`\beta \le 0`, :math:`\tau < 0` or
        :math:`(\lambda\tau, \beta\tau) \notin S`; NaN where an argument
        is NaN.

    Raises
    ------
    InvalidArgumentError
        If ``method`` is unknown.
    InvalidTypeError
        If an argument is not a real number or array.

    Examples
    --------
    >>> import riskdesign as rd
    >>> float(rd.mode_variance(2.0, 0.5, 0.0))
    0.25
    >>> round(float(rd.mode_variance(2.0, 0.5, 1e-6)), 6)
    0.25

    Notes
    -----
    For :math:`\max(\lambda\tau, \beta\tau) < 10^{-6}` the second-order
    expansion :math:`\frac{1}{2\lambda^2\beta} + \frac{\tau}{2\lambda^2}
    + \tau^2\big(\frac{\beta}{2\lambda^2} + \frac{1}{4\lambda}\big)` is used
    (verified against f at :math:`\tau = 10^{-3} \dots 10^{-6}`), so the
    variance and its :math:`\tau`-derivative are continuous at
    :math:`\tau = 0`.
    """
    ensure_float64()
    check_option(method, "method", METHODS)
    lam, beta, tau = jnp.broadcast_arrays(
        as_float(lam, "lam"), as_float(beta, "beta"), as_float(tau, "tau")
    )
    valid = (lam > 0) & (beta > 0) & (tau >= 0)
    small = valid & (jnp.maximum(lam, beta) * tau < _SMALL_DELAY)
    lam_safe = jnp.where(valid, lam, 1.0)
    beta_safe = jnp.where(valid, beta, 1.0)
    tau_big = jnp.where(small | ~valid, 1.0, tau)
    delayed = delay_power_times(tau_big, f(lam_safe * tau_big, beta_safe * tau_big, method=method), 3) / (2 * jnp.pi)
    expansion = _delay_free_expansion(lam_safe, beta_safe, jnp.where(small, tau, 0.0))
    unknown = jnp.isnan(lam) | jnp.isnan(beta) | jnp.isnan(tau)
    return jnp.where(unknown, jnp.nan, jnp.where(valid, jnp.where(small, expansion, delayed), jnp.inf))
