r"""Spectral functions of symmetric matrices with Daleckii–Krein derivatives.

For a symmetric matrix :math:`A = Q\,\mathrm{diag}(\mu)\,Q^T` and a scalar
function :math:`\varphi` the spectral (primary) matrix function is
:math:`\varphi(A) = Q\,\mathrm{diag}(\varphi(\mu))\,Q^T`.  Its derivative
(Daleckii–Krein theorem) is

.. math::

    d\varphi(A)[E] = Q\,\big(\Phi \circ (Q^T E Q)\big)\,Q^T, \qquad
    \Phi_{ij} = \begin{cases}
        \dfrac{\varphi(\mu_i) - \varphi(\mu_j)}{\mu_i - \mu_j} & \mu_i \ne \mu_j,\\[4pt]
        \varphi'(\mu_i) & \mu_i = \mu_j,
    \end{cases}

which is well defined at repeated eigenvalues, where automatic
differentiation through ``eigh`` is not (it divides by
:math:`\mu_i - \mu_j`).  The optimal platoon design (complete graph) has an
(n−1)-fold Laplacian eigenvalue, so this is the derivative the design layer
needs.

Near-equal eigenvalues (:math:`|\mu_i - \mu_j| \le 10^{-6}\max(|\mu_i|,
|\mu_j|)`) use :math:`(\varphi'(\mu_i) + \varphi'(\mu_j))/2`: it agrees with
the divided difference to :math:`O((\mu_i - \mu_j)^2)` (trapezoid rule) and
avoids the cancellation of the difference quotient.

The scalar function may depend on parameters (``phi(mu, *params)``); the
derivative with respect to them, :math:`Q\,\mathrm{diag}(\partial_p
\varphi(\mu))\,Q^T`, goes through the same custom rule.

:func:`laplacian_function` applies :math:`\varphi` to the non-zero Laplacian
eigenvalues only (the consensus mode :math:`\mathbb 1/\sqrt n` is projected
out), as in Theorem 2 (label ``cor: main1``).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from .._config import ensure_float64

__all__ = ["matrix_function", "matrix_function_eig", "laplacian_function", "laplacian_gap_function", "divided_differences"]

# relative eigenvalue gap below which two eigenvalues count as equal
_RTOL = 1e-6


def divided_differences(mu, values, derivatives, *, rtol: float = _RTOL):
    r"""The Daleckii–Krein matrix :math:`\Phi` of first divided differences.

    Parameters
    ----------
    mu : jax.Array (n,)
        Eigenvalues.
    values, derivatives : jax.Array (n,)
        :math:`\varphi(\mu)` and :math:`\varphi'(\mu)`; must be finite.
    rtol : float, keyword-only
        Relative gap below which eigenvalues are treated as equal.

    Returns
    -------
    jax.Array (n, n)

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> from riskdesign.model.spectral import divided_differences
    >>> mu = jnp.array([1.0, 1.0, 2.0])
    >>> divided_differences(mu, mu**2, 2 * mu).tolist()
    [[2.0, 2.0, 3.0], [2.0, 2.0, 3.0], [3.0, 3.0, 4.0]]
    """
    gap = mu[:, None] - mu[None, :]
    scale = jnp.maximum(jnp.abs(mu[:, None]), jnp.abs(mu[None, :]))
    close = jnp.abs(gap) <= rtol * scale
    quotient = (values[:, None] - values[None, :]) / jnp.where(close, 1.0, gap)
    mean_slope = 0.5 * (derivatives[:, None] + derivatives[None, :])
    return jnp.where(close, mean_slope, quotient)


@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def _matfun(phi, a, params):
    mu, q = jnp.linalg.eigh(a)
    return (q * phi(mu, *params)) @ q.T, mu


@_matfun.defjvp
def _matfun_jvp(phi, primals, tangents):
    a, params = primals
    da, dparams = tangents
    mu, q = jnp.linalg.eigh(a)
    values, dvalues_params = jax.jvp(lambda *p: phi(mu, *p), params, dparams)
    # phi is elementwise in mu, so a unit tangent gives phi'(mu)
    slopes = jax.jvp(lambda m: phi(m, *params), (mu,), (jnp.ones_like(mu),))[1]
    big_phi = divided_differences(mu, values, slopes)
    # eigh reads a symmetric matrix: differentiate its symmetric part
    e = q.T @ (0.5 * (da + da.T)) @ q
    inner = big_phi * e + jnp.diag(jnp.broadcast_to(dvalues_params, mu.shape))
    out = (q * values) @ q.T
    return (out, mu), (q @ inner @ q.T, jnp.diag(e))


def matrix_function_eig(phi, a, *params):
    r"""Spectral function :math:`\varphi(A)` and the eigenvalues of ``a``.

    Parameters
    ----------
    phi : callable
        ``phi(mu, *params) -> values``, elementwise in ``mu`` (an (n,)
        array), finite and differentiable at the eigenvalues.
    a : jax.Array (n, n)
        Symmetric matrix (its symmetric part is used).
    *params : array_like
        Scalar parameters of ``phi``; differentiable.

    Returns
    -------
    F : jax.Array (n, n)
        :math:`Q\,\mathrm{diag}(\varphi(\mu))\,Q^T`.
    mu : jax.Array (n,)
        Eigenvalues of ``a`` in ascending order.

    Examples
    --------
    >>> import jax, jax.numpy as jnp
    >>> from riskdesign.model.spectral import matrix_function_eig
    >>> a = jnp.array([[2.0, 1.0], [1.0, 2.0]])
    >>> F, mu = matrix_function_eig(lambda m: m**2, a)
    >>> jnp.allclose(F, a @ a).item(), mu.tolist()
    (True, [1.0, 3.0])

    Notes
    -----
    First derivatives (``jvp``, ``grad``, ``vmap``) follow the Daleckii–Krein
    formula, see :mod:`riskdesign.model.spectral`; they are exact at repeated
    eigenvalues.  Second derivatives by nesting are not: the rule itself calls
    ``eigh``, whose derivative divides by :math:`\mu_i - \mu_j` (NaN at
    repeated eigenvalues; the design layer's Hessian uses its own second
    divided differences, :mod:`riskdesign.model.sensitivity`).  Eigenvalue tangents are :math:`\mathrm{diag}(Q^T E Q)`,
    which is the derivative of the sorted eigenvalues wherever they are
    simple (and a valid choice of generalized derivative where they are not).
    """
    ensure_float64()
    params = tuple(jnp.asarray(p, dtype=jnp.float64) for p in params)
    return _matfun(phi, jnp.asarray(a, dtype=jnp.float64), params)


def matrix_function(phi, a, *params):
    r"""Spectral function :math:`\varphi(A)`; see :func:`matrix_function_eig`.

    Examples
    --------
    >>> import jax, jax.numpy as jnp
    >>> from riskdesign.model.spectral import matrix_function
    >>> a = jnp.eye(3) * 2.0   # a triple eigenvalue
    >>> g = jax.grad(lambda a: jnp.trace(matrix_function(jnp.log, a)))(a)
    >>> jnp.allclose(g, jnp.eye(3) / 2).item()
    True
    """
    return matrix_function_eig(phi, a, *params)[0]


def _without_zero_mode(phi):
    """phi on the eigenvalues of L - s J/n, with value 0 on the shifted zero mode at -s."""

    def shifted(mu, s, *params):
        zero_mode = mu < -0.5 * s
        values = phi(jnp.where(zero_mode, s, mu), *params)
        return jnp.where(zero_mode, 0.0, values)

    return shifted


def laplacian_function(phi, lap, *params):
    r"""Spectral function of a Laplacian on its non-zero modes, and its spectrum.

    Parameters
    ----------
    phi : callable
        ``phi(lam, *params)``, elementwise, finite at the non-zero
        eigenvalues.
    lap : jax.Array (n, n)
        Laplacian of a connected graph (``lap @ 1 = 0``).
    *params : array_like
        Parameters of ``phi``; differentiable.

    Returns
    -------
    F : jax.Array (n, n)
        :math:`\sum_{j \ge 2} \varphi(\lambda_j)\, q_j q_j^T`.
    lam : jax.Array (n,)
        Laplacian eigenvalues, ``lam[0] = 0`` (the consensus mode), then
        :math:`\lambda_2 \le \dots \le \lambda_n`.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> from riskdesign.model.spectral import laplacian_function
    >>> lap = jnp.array([[1.0, -1.0], [-1.0, 1.0]])
    >>> F, lam = laplacian_function(lambda x: 1 / x, lap)
    >>> F.tolist(), lam.tolist()
    ([[0.25, -0.25], [-0.25, 0.25]], [0.0, 2.0])

    Notes
    -----
    The consensus mode is moved to eigenvalue :math:`-s` with
    :math:`s = \mathrm{tr}(L)/(n-1)` (the mean non-zero eigenvalue, held
    constant under differentiation) by working on :math:`L - sJ/n`, so it is
    separated from the other modes by a gap of order :math:`s`
    whatever :math:`\lambda_2`, and it is the first eigenvalue.  Tangents
    of a Laplacian annihilate :math:`\mathbb 1`, so the shift does not
    change derivatives.  With ``F`` = pseudo-inverse-like functions this is
    the projector form :math:`P\varphi(L)P`, :math:`P = I - \mathbb 1\mathbb 1^T/n`.
    """
    ensure_float64()
    lap = jnp.asarray(lap, dtype=jnp.float64)
    n = lap.shape[0]
    s = jax.lax.stop_gradient(jnp.maximum(jnp.trace(lap) / (n - 1), 1e-300))
    shifted = lap - s / n
    f_mat, mu = matrix_function_eig(_without_zero_mode(phi), shifted, s, *params)
    return f_mat, mu.at[0].set(0.0)


@functools.partial(jax.custom_jvp, nondiff_argnums=(0, 1))
def _gap_matfun(phi, diagonal, a, params):
    mu, q = jnp.linalg.eigh(a)
    dq = q[1:] - q[:-1]  # D Q: the modes' differences between neighbours
    values = phi(mu, *params)
    if diagonal:
        return (dq * dq) @ values, mu
    return (dq * values) @ dq.T, mu


@_gap_matfun.defjvp
def _gap_matfun_jvp(phi, diagonal, primals, tangents):
    a, params = primals
    da, dparams = tangents
    mu, q = jnp.linalg.eigh(a)
    values, dvalues_params = jax.jvp(lambda *p: phi(mu, *p), params, dparams)
    slopes = jax.jvp(lambda m: phi(m, *params), (mu,), (jnp.ones_like(mu),))[1]
    e = q.T @ (0.5 * (da + da.T)) @ q
    inner = divided_differences(mu, values, slopes) * e + jnp.diag(jnp.broadcast_to(dvalues_params, mu.shape))
    dq = q[1:] - q[:-1]
    if diagonal:
        return ((dq * dq) @ values, mu), (jnp.sum((dq @ inner) * dq, axis=1), jnp.diag(e))
    return ((dq * values) @ dq.T, mu), (dq @ inner @ dq.T, jnp.diag(e))


def laplacian_gap_function(phi, lap, *params, diagonal: bool = False):
    r""":math:`D\,\varphi(L)\,D^T` (or its diagonal) on the non-zero modes, and the spectrum.

    ``D`` is the (n−1) × n difference operator of neighbouring vehicles,
    :math:`(Dx)_i = x_{i+1} - x_i`: with :math:`\varphi` a mode variance this
    is the gap covariance of Theorem 2 (``cor: main1``) up to :math:`g^2`.

    Parameters
    ----------
    phi, lap, *params
        As in :func:`laplacian_function`.
    diagonal : bool, keyword-only
        Only the diagonal (the gap variances), in O(n²) after ``eigh``.

    Returns
    -------
    G : jax.Array (n-1, n-1), or (n-1,) with ``diagonal=True``
        :math:`\sum_{j \ge 2} \varphi(\lambda_j)\,(D q_j)(D q_j)^T`.
    lam : jax.Array (n,)
        As in :func:`laplacian_function`.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> from riskdesign.model.spectral import laplacian_gap_function
    >>> lap = jnp.array([[1.0, -1.0], [-1.0, 1.0]])
    >>> G, lam = laplacian_gap_function(lambda x: 1 / x, lap, diagonal=True)
    >>> G.tolist(), lam.tolist()
    ([1.0], [0.0, 2.0])

    Notes
    -----
    Summed from the modes' differences :math:`D q_j`, never by differencing
    the entries of :math:`\varphi(L)`: for a weakly connected graph
    :math:`\varphi(\lambda_2)` is huge, the entries of :math:`\varphi(L)` carry
    it, and :math:`F_{ii} + F_{i+1,i+1} - 2F_{i,i+1}` of a strong link cancels
    to noise (it came out negative: NaN after the square root).  Here every
    term of the diagonal is :math:`\ge 0`.  Derivatives follow Daleckii–Krein
    as in :func:`matrix_function_eig`, projected the same way:
    :math:`dG = (DQ)\,(\Phi \circ Q^T dL\, Q)\,(DQ)^T` (exact at repeated
    eigenvalues).
    """
    ensure_float64()
    lap = jnp.asarray(lap, dtype=jnp.float64)
    n = lap.shape[0]
    s = jax.lax.stop_gradient(jnp.maximum(jnp.trace(lap) / (n - 1), 1e-300))
    params = (s,) + tuple(jnp.asarray(p, dtype=jnp.float64) for p in params)
    out, mu = _gap_matfun(_without_zero_mode(phi), bool(diagonal), lap - s / n, params)
    return out, mu.at[0].set(0.0)
