r"""Steady-state statistics of the gap rates :math:`\dot y_i = v_{i+1} - v_i`.

The velocity analogue of Theorem 2 (label ``cor: main1``): with the mode
velocity variance :math:`\psi(\lambda) = \tau f_v(\lambda\tau, \beta\tau)/(2\pi)`
(:func:`riskdesign.velocity_mode_variance`, :math:`1/(2\lambda)` at
:math:`\tau = 0`),

.. math::

    \Sigma_{\dot y} = g^2\, D\, \psi(L)\, D^T, \qquad
    \sigma_{v,i}^2 = g^2\frac{\tau}{2\pi}\sum_{j\ge2}
        \big((e_{i+1}-e_i)^Tq_j\big)^2 f_v(\lambda_j\tau, \beta\tau),

where :math:`D` is the difference matrix and the consensus mode is left out
(the mean velocity does not move the gap rates).  :math:`\psi(L)` is a
spectral function of L (:math:`D\psi(L)D^T` by
:func:`riskdesign.model.spectral.laplacian_gap_function`, from the modes'
differences) with exact Daleckii–Krein derivatives, so gradients are right at repeated
eigenvalues.

**Gap and gap rate are uncorrelated at the same instant.**  In the modal
coordinates :math:`z = Q^T x` the modes are independent (the noise is white
with identity covariance and Q is orthogonal) and each is stationary, so
:math:`E[z_j(t)\dot z_j(t)] = \tfrac12 \frac{d}{dt}E[z_j^2] = R_j'(0) = 0`
(the autocovariance :math:`R_j` is even and differentiable).  Hence
:math:`E[y\,\dot y^T] = D Q\,\mathrm{diag}(R_j'(0))\,Q^T D^T = 0`: not only
:math:`E[y_i\dot y_i] = 0` (true for any stationary process) but also
:math:`E[y_i\dot y_k] = 0` for :math:`i \ne k` (which needs the modal
structure: for a general stationary vector process this matrix is only
antisymmetric).  The joint stationary law of :math:`(y, \dot y)` is
:math:`\mathcal N\big((d\mathbb 1, 0), \mathrm{diag}(\Sigma_y, \Sigma_{\dot y})\big)`
(:func:`joint_gap_covariance`); in particular :math:`y_i(t)` and
:math:`\dot y_i(t)` are independent, which is what Rice's formula
(:mod:`riskdesign.risk.rates`) uses.

Outside S (any mode), or for a disconnected graph under ``jit``, every entry
is ``+inf`` with gradient 0; NaN in the parameters under ``jit`` gives NaN
(concrete NaN is rejected with a named error).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from .._config import ensure_float64
from ..kernel.velocity import DEFAULT_METHOD, METHODS, velocity_mode_variance
from .covariance import gap_covariance, modal_gap_moments
from .parameters import Platoon, check_model_inputs

__all__ = ["velocity_sigma_unchecked", "velocity_gap_covariance", "velocity_sigma", "joint_gap_covariance"]

@functools.partial(jax.jit, static_argnames="method")
def _velocity_covariance_core(w, g, tau, beta, method):
    return modal_gap_moments(w, g, tau, beta, variance=velocity_mode_variance, method=method, output="covariance")


@functools.partial(jax.jit, static_argnames="method")
def _velocity_sigma_core(w, g, tau, beta, method):
    return modal_gap_moments(w, g, tau, beta, variance=velocity_mode_variance, method=method, output="sigma")


def velocity_sigma_unchecked(weights, g, tau, beta, method: str = DEFAULT_METHOD) -> jax.Array:
    """:func:`velocity_sigma` without input validation, for inner loops on inputs already checked."""
    g, tau, beta = (jnp.asarray(x, dtype=jnp.float64) for x in (g, tau, beta))
    return _velocity_sigma_core(jnp.asarray(weights, dtype=jnp.float64), g, tau, beta, method)


def velocity_gap_covariance(weights, platoon: Platoon | None = None, *, beta, g=None, tau=None,
                            method: str = DEFAULT_METHOD) -> jax.Array:
    r"""Steady-state covariance :math:`\Sigma_{\dot y}` of the n−1 gap rates.

    Parameters
    ----------
    weights : array_like (n, n) or networkx.Graph
        Communication weights, see :func:`riskdesign.model.graph.as_weights`.
    platoon : Platoon, optional
        Noise g and a single delay τ (``d`` is not used); or give ``g`` and ``tau``.
    beta : float, keyword-only
        Position gain :math:`\beta > 0`.
    g : float, keyword-only
        Noise intensity, :math:`g \ne 0` (instead of ``platoon``).
    tau : float, keyword-only
        Delay :math:`\tau \ge 0` (``0`` = delay-free limit; instead of ``platoon``).
    method : {"lyapunov", "quadrature"}, keyword-only
        Method for :func:`riskdesign.f_v`.

    Returns
    -------
    jax.Array (n-1, n-1)
        :math:`g^2 D\psi(L)D^T` (units: (m/s)² if positions are in metres
        and time in seconds); all ``+inf`` if some mode is outside S.

    Raises
    ------
    InvalidGraphError
        If ``weights`` violates Assumption 1 (concrete input).
    InvalidArgumentError
        If ``g = 0``, ``tau < 0``, ``beta <= 0``, a parameter is NaN or
        not a scalar, or ``method`` is unknown.

    Examples
    --------
    >>> import riskdesign as rd
    >>> from riskdesign.model import topologies
    >>> cov = rd.velocity_gap_covariance(topologies.complete(3, 1.0), g=1.0, tau=0.0, beta=1.0)
    >>> cov.round(6).tolist()   # g^2/(2 kn) * D P D^T, kn = 3
    [[0.333333, -0.166667], [-0.166667, 0.333333]]

    Notes
    -----
    Differentiable (``grad``/``jvp``/``vmap``/``jit``) in every argument;
    the gradient with respect to ``weights`` is that of the symmetrised
    matrix (as for :func:`riskdesign.gap_covariance`).
    """
    ensure_float64()
    w, g, tau, beta = check_model_inputs(weights, platoon, g=g, tau=tau, beta=beta, method=method, methods=METHODS,
                                         what="velocity_gap_covariance")
    return _velocity_covariance_core(w, g, tau, beta, method)


def velocity_sigma(weights, platoon: Platoon | None = None, *, beta, g=None, tau=None,
                   method: str = DEFAULT_METHOD) -> jax.Array:
    r"""Standard deviations :math:`\sigma_{v,i}` of the gap rates :math:`\dot y_i`.

    Parameters
    ----------
    weights, platoon, beta, g, tau, method
        As in :func:`velocity_gap_covariance` (the arguments of
        :func:`riskdesign.sigma`).

    Returns
    -------
    jax.Array (n-1,)
        :math:`\sigma_{v,i} = \sqrt{(\Sigma_{\dot y})_{ii}}`; all ``+inf``
        if some mode is outside S.

    Raises
    ------
    InvalidGraphError, InvalidArgumentError
        As in :func:`velocity_gap_covariance`.

    Examples
    --------
    >>> import riskdesign as rd
    >>> from riskdesign.model import topologies
    >>> n, tau = 10, 0.1
    >>> w = topologies.complete(n, 1.111 / (n * tau))
    >>> s_v = rd.velocity_sigma(w, g=1.0, tau=tau, beta=2.2)
    >>> [round(float(x), 5) for x in s_v[:3]]   # sqrt(tau f_v(1.111, 0.22) / pi)
    [0.82095, 0.82095, 0.82095]

    Notes
    -----
    Only three diagonals of :math:`\psi(L)` are formed.  For the complete
    graph :math:`\sigma_{v,i}^2 = g^2\tau f_v(kn\tau, \beta\tau)/\pi`.
    """
    ensure_float64()
    w, g, tau, beta = check_model_inputs(weights, platoon, g=g, tau=tau, beta=beta, method=method, methods=METHODS,
                                         what="velocity_sigma")
    return _velocity_sigma_core(w, g, tau, beta, method)


def joint_gap_covariance(weights, platoon: Platoon | None = None, *, beta, g=None, tau=None,
                         method: str = DEFAULT_METHOD) -> jax.Array:
    r"""Joint stationary covariance of the gaps and gap rates :math:`(y, \dot y)`.

    Parameters
    ----------
    weights, platoon, beta, g, tau, method
        As in :func:`velocity_gap_covariance`; ``method`` is used for both
        f and :math:`f_v`.

    Returns
    -------
    jax.Array (2(n-1), 2(n-1))
        :math:`\begin{pmatrix}\Sigma_y & 0\\ 0 & \Sigma_{\dot y}\end{pmatrix}`,
        rows ordered :math:`y_1, \dots, y_{n-1}, \dot y_1, \dots, \dot y_{n-1}`;
        every entry ``+inf`` if some mode is outside S.

    Raises
    ------
    InvalidGraphError, InvalidArgumentError
        As in :func:`velocity_gap_covariance`.

    Examples
    --------
    >>> import riskdesign as rd
    >>> from riskdesign.model import topologies
    >>> cov = rd.joint_gap_covariance(topologies.path(3, 1.0), g=1.0, tau=0.1, beta=1.0)
    >>> cov.shape, float(abs(cov[:2, 2:]).max())
    ((4, 4), 0.0)

    Notes
    -----
    The off-diagonal block is exactly zero: same-instant gap and gap rate
    are uncorrelated for every pair combination (proof in
    :mod:`riskdesign.model.velocity`; checked against simulation in
    ``tests/test_velocity.py``).
    """
    ensure_float64()
    w, g, tau, beta = check_model_inputs(weights, platoon, g=g, tau=tau, beta=beta, method=method, methods=METHODS,
                                         what="joint_gap_covariance")
    gaps = gap_covariance(w, g=g, tau=tau, beta=beta, method=method)
    rates = _velocity_covariance_core(w, g, tau, beta, method)
    joint = jnp.block([[gaps, jnp.zeros_like(gaps)], [jnp.zeros_like(gaps), rates]])
    # one convention for the whole matrix: inf (unstable) or NaN (NaN input) everywhere
    return jnp.where(jnp.all(jnp.isfinite(rates)), joint, rates[0, 0])
