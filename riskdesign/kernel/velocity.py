r"""The velocity kernel :math:`f_v` and the velocity variance of one Laplacian mode.

.. math::

    f_v(s_1, s_2) = \int_{\mathbb R} \frac{r^2\,dr}{(s_1 s_2 - r^2\cos r)^2
                    + r^2 (s_1 - r\sin r)^2},

finite exactly where f is, on the stability region S.  Same interface and
conventions as :func:`riskdesign.f`: ``+inf`` outside S (and on its
boundary) with gradient 0, jit/vmap/grad/jacfwd-safe; and NaN in gives NaN
out (:func:`riskdesign.f` returns ``inf`` for NaN input instead).

Why :math:`g^2\tau f_v(\lambda\tau, \beta\tau)/(2\pi)` is the velocity variance
---------------------------------------------------------------------------------
One Laplacian mode of ``eq: sys0`` is
:math:`\ddot z(t) = -\lambda\dot z(t-\tau) - \lambda\beta z(t-\tau) + g\,\dot W`.
Its transfer function from the noise to :math:`z` is
:math:`G(s) = 1/(s^2 + \lambda(\beta + s)e^{-s\tau})`, to :math:`v = \dot z`
it is :math:`sG(s)`.  The stationary variance of the output of a stable
filter :math:`H` driven by white noise of intensity :math:`g^2` is
:math:`\frac{g^2}{2\pi}\int|H(i\omega)|^2 d\omega`.  In the scaled time
:math:`u = t/\tau`, :math:`\omega = r/\tau`,
:math:`|\tau^2 e^{ir}\Delta(ir/\tau)|^2 = D(r) = (s_1s_2 - r^2\cos r)^2 +
r^2(s_1 - r\sin r)^2`, so

.. math::

    \mathrm{Var}\,z = \frac{g^2}{2\pi}\int\frac{\tau^4}{D}\frac{dr}{\tau}
                    = \frac{g^2\tau^3}{2\pi} f, \qquad
    \mathrm{Var}\,v = \frac{g^2}{2\pi}\int\frac{(r/\tau)^2\tau^4}{D}\frac{dr}{\tau}
                    = \frac{g^2\tau}{2\pi} f_v :

the same transfer function, one extra factor :math:`|i\omega|^2` (Lemma 1
for the derivative).

Exact evaluation (``method="lyapunov"``, the default)
----------------------------------------------------
With :math:`\tau = 1` and unit noise let :math:`R(t) = E[z(s+t)z(s)]`.
:mod:`riskdesign.kernel._lyapunov` reduces the delay Lyapunov equation to
the 4×4 ODE :math:`x' = Mx` for :math:`x = (a, a', b, b')`,
:math:`a(t) = R(t)`, :math:`b(t) = R(1-t)` on :math:`[0, 1]`, and three
linear conditions for the unknowns :math:`a_0 = R(0)`,
:math:`d_0 = R(1) - R(0)`, :math:`c_0 = -R'(1)`; f uses only
:math:`a_0`.  The velocity variance needs the other two:

* :math:`z` is mean-square differentiable and :math:`R` is even and
  :math:`C^2` (its third derivative jumps at 0), so
  :math:`\mathrm{Var}\,v = -R''(0)`;
* for :math:`t > 0` causality gives
  :math:`R''(t) = -s_1R'(t-1) - s_1s_2R(t-1)`; at :math:`t \to 0^+`,
  with :math:`R(-1) = R(1)` and :math:`R'(-1) = -R'(1)`:

.. math::

    \mathrm{Var}\,v = -R''(0) = s_1\big(s_2 R(1) - R'(1)\big)
                   = s_1\big(s_2(a_0 + d_0) + c_0\big), \qquad
    f_v = 2\pi\,s_1\big(s_2(a_0 + d_0) + c_0\big).

The same identity is the Itô balance of :math:`d(zv)` in stationarity,
:math:`E[v^2] = s_1E[z(t)v(t-1)] + s_1s_2E[z(t)z(t-1)]`.  All three
unknowns come from one Cramer solve of the same 3×3 system (cofactors of
its last row).  There is no cancellation: on the boundary of S, where
:math:`R(t) \approx A\cos\omega t`, both terms are positive and sum to
:math:`A\omega^2`; as :math:`s_1 \to 0` the term :math:`s_2 b_0` dominates.

``method="quadrature"``: fixed nodes of f with the weight :math:`r^2`
(:mod:`riskdesign.kernel._velocity_quadrature`); an independent check.

Asymptotics (verified in ``tests/test_velocity.py``):
:math:`f_v \approx \pi/(s_1(1 - s_2))` as :math:`s_1 \to 0` (a simple pole,
one order below f), :math:`f_v` stays finite as :math:`s_2 \to 0` (f has a
simple pole there), and :math:`f_v/f \to \omega^2` at the curved boundary
(both have a simple pole; :math:`\pm i\omega` the boundary roots).
"""

from __future__ import annotations

import importlib

import jax.numpy as jnp

from .._config import ensure_float64
from .._validation import as_float, check_option
from ._lyapunov import _expm_minus_identity_coefficients
from .stability import delay_power_times, in_stability_region

__all__ = ["f_v", "velocity_mode_variance", "raw_velocity_function", "METHODS"]

METHODS = ("lyapunov", "quadrature")
DEFAULT_METHOD = "lyapunov"

# a point well inside S for the unused branch of jnp.where (finite values and gradients)
_SAFE_S1, _SAFE_S2 = 1.0, 0.2
# below this max(lam*tau, beta*tau) the second-order expansion in tau is used (error ~1e-18)
_SMALL_DELAY = 1e-6


def _lyapunov_unknowns(s1, s2):
    """(a0, d0, c0) = (R(0), R(1) - R(0), -R'(1)) of the delay Lyapunov system of f."""
    k = s1 * s2
    u, v, w, z = _expm_minus_identity_coefficients(s1, k)
    s1_sq = s1 * s1
    # entries of D = e^M - I needed by the three conditions (as in _lyapunov.f_lyapunov_raw)
    d20, d22, d23 = -k * w, u - s1 * k * z, v - s1_sq * z
    d30, d32, d33 = -k * v + s1_sq * k * z, -s1 * k * w + k * k * z, u - s1_sq * w
    d10, d12, d13 = s1 * k * w + k * k * z, -k * v + s1_sq * k * z, -s1 * v - k * w + s1_sq * s1 * z
    # rows: b(1) = a0 ; b'(1) = 0 ; s1 a0 + a'(1) = 1/(2k); columns: a0, d0, c0
    a00, a01, a02 = d20 + d22, 1.0 + d22, d23
    a10, a11, a12 = d30 + d32, d32, 1.0 + d33
    a20, a21, a22 = s1 + d10 + d12, d12, d13
    cof0 = a01 * a12 - a02 * a11
    cof1 = a02 * a10 - a00 * a12
    cof2 = a00 * a11 - a01 * a10
    det = a20 * cof0 + a21 * cof1 + a22 * cof2
    scale = 1.0 / (2.0 * k * det)
    return cof0 * scale, cof1 * scale, cof2 * scale


def f_v_lyapunov_raw(s1, s2):
    """f_v(s1, s2) = 2 pi s1 (s2 R(1) - R'(1)), valid inside S only (no region check)."""
    a0, d0, c0 = _lyapunov_unknowns(s1, s2)
    return 2.0 * jnp.pi * s1 * (s2 * (a0 + d0) + c0)


def raw_velocity_function(method: str):
    """The unmasked implementation of f_v for ``method`` (quadrature imported lazily)."""
    if method == "lyapunov":
        return f_v_lyapunov_raw
    return importlib.import_module("riskdesign.kernel._velocity_quadrature").f_v_quadrature_raw


def f_v(s1, s2, *, method: str = DEFAULT_METHOD):
    r"""Evaluate the velocity kernel :math:`f_v(s_1, s_2) = \int r^2/D\,dr`.

    Parameters
    ----------
    s1, s2 : array_like
        :math:`\lambda\tau` and :math:`\beta\tau`; broadcast like NumPy.
    method : {"lyapunov", "quadrature"}, keyword-only
        ``"lyapunov"`` (exact, default) or ``"quadrature"`` (independent
        check), see :mod:`riskdesign.kernel.velocity`.

    Returns
    -------
    jax.Array
        float64 values of :math:`f_v`; ``+inf`` where
        :math:`(s_1, s_2) \notin S` (also on its boundary); NaN where an
        input is NaN.

    Raises
    ------
    InvalidArgumentError
        If ``method`` is unknown.
    InvalidTypeError
        If ``s1`` or ``s2`` is not a real number or array.

    Examples
    --------
    >>> import riskdesign as rd
    >>> round(float(rd.f_v(1.111, 0.22)), 6)
    21.172672
    >>> float(rd.f_v(1.6, 0.2)), float(rd.f_v(float("nan"), 0.2))
    (inf, nan)

    Notes
    -----
    The velocity variance of a mode is :math:`g^2\tau f_v(\lambda\tau,
    \beta\tau)/(2\pi)` (derivation in :mod:`riskdesign.kernel.velocity`).
    Outside S the gradient is exactly 0 (safe-where on an interior point).
    """
    ensure_float64()
    check_option(method, "method", METHODS)
    s1, s2 = jnp.broadcast_arrays(as_float(s1, "s1"), as_float(s2, "s2"))
    inside = in_stability_region(s1, s2)
    raw = raw_velocity_function(method)
    value = raw(jnp.where(inside, s1, _SAFE_S1), jnp.where(inside, s2, _SAFE_S2))
    masked = jnp.where(inside, value, jnp.inf)
    return jnp.where(jnp.isnan(s1) | jnp.isnan(s2), jnp.nan, masked)


def _delay_free_expansion(lam, beta, tau):
    """Velocity variance to second order in tau (unit noise): exact at tau = 0."""
    v0 = 1.0 / (2.0 * lam)
    v1 = 0.5 + beta / (2.0 * lam)
    v2 = lam / 4.0 + beta / 2.0 + beta**2 / (2.0 * lam)
    return v0 + tau * (v1 + tau * v2)


def velocity_mode_variance(lam, beta, tau, *, method: str = DEFAULT_METHOD):
    r"""Steady-state velocity variance of one Laplacian mode under unit noise.

    Parameters
    ----------
    lam : array_like
        Laplacian eigenvalue :math:`\lambda`.
    beta : array_like
        Position gain :math:`\beta`.
    tau : array_like
        Delay :math:`\tau \ge 0`.
    method : {"lyapunov", "quadrature"}, keyword-only
        Method for :func:`f_v`.

    Returns
    -------
    jax.Array
        :math:`\tau f_v(\lambda\tau, \beta\tau)/(2\pi)`, and
        :math:`1/(2\lambda)` at :math:`\tau = 0`; ``+inf`` when
        :math:`\lambda \le 0`, :math:`\beta \le 0`, :math:`\tau < 0` or the
        mode is outside S; NaN where an input is NaN.

    Raises
    ------
    InvalidArgumentError
        If ``method`` is unknown.
    InvalidTypeError
        If an argument is not a real number or array.

    Examples
    --------
    >>> import riskdesign as rd
    >>> float(rd.velocity_mode_variance(2.0, 0.5, 0.0))
    0.25
    >>> round(float(rd.velocity_mode_variance(2.0, 0.5, 0.1)), 6)
    0.322139

    Notes
    -----
    For :math:`\max(\lambda, \beta)\tau < 10^{-6}` the expansion

    .. math::

        \frac{1}{2\lambda} + \tau\Big(\frac12 + \frac{\beta}{2\lambda}\Big)
        + \tau^2\Big(\frac\lambda4 + \frac\beta2 + \frac{\beta^2}{2\lambda}\Big)

    is used, so value and :math:`\tau`-slope are continuous at 0.  It
    follows from the two Itô balances of the mode (unit noise,
    :math:`P = \mathrm{Var}\,z`, :math:`V = \mathrm{Var}\,v`):
    :math:`V = \lambda\beta R(\tau) - \lambda R'(\tau)` with
    :math:`R(\tau) = P - V\tau^2/2 + O(\tau^3)`,
    :math:`R'(\tau) = -V\tau + R'''(0^+)\tau^2/2 + O(\tau^3)`,
    :math:`R'''(0^+) = \lambda V + O(\tau)`, so
    :math:`V(1 - \lambda\tau + (\lambda\beta + \lambda^2)\tau^2/2) = \lambda\beta P
    + O(\tau^3)`, with the expansion of P of :func:`riskdesign.mode_variance`.
    Checked against :func:`f_v` at :math:`\tau = 10^{-2} \dots 10^{-5}` (the
    residual falls like :math:`\tau^3`).
    """
    ensure_float64()
    check_option(method, "method", METHODS)
    lam, beta, tau = jnp.broadcast_arrays(as_float(lam, "lam"), as_float(beta, "beta"), as_float(tau, "tau"))
    valid = (lam > 0) & (beta > 0) & (tau >= 0)
    small = valid & (jnp.maximum(lam, beta) * tau < _SMALL_DELAY)
    lam_safe, beta_safe = jnp.where(valid, lam, 1.0), jnp.where(valid, beta, 1.0)
    tau_big = jnp.where(small | ~valid, 1.0, tau)
    delayed = delay_power_times(tau_big, f_v(lam_safe * tau_big, beta_safe * tau_big, method=method), 1) / (2 * jnp.pi)
    expansion = _delay_free_expansion(lam_safe, beta_safe, jnp.where(small, tau, 0.0))
    value = jnp.where(valid, jnp.where(small, expansion, delayed), jnp.inf)
    return jnp.where(jnp.isnan(lam) | jnp.isnan(beta) | jnp.isnan(tau), jnp.nan, value)
