r"""Stationary covariance, H2 norm and stability of linear systems with one delay.

The system (no graphs here: the platoon builders live in
:mod:`riskdesign.model.directed`) is

.. math::

    \dot x(t) = A_0 x(t) + A_1 x(t-\tau) + B w(t), \qquad z = C x,

:math:`x\in\mathbb R^N`, :math:`w` unit white noise (:math:`dW` of a
standard Brownian motion), :math:`\tau \ge 0`, any real :math:`A_0, A_1`.
If all characteristic roots (zeros of
:math:`\det(sI - A_0 - A_1e^{-s\tau})`) have negative real parts the state
has a stationary distribution and

.. math::

    \Sigma_z = C\,U(0)\,C^T = \frac{1}{2\pi}\int_{\mathbb R}
      G(i\omega)G(i\omega)^*\,d\omega, \qquad
      G(s) = C(sI - A_0 - A_1e^{-s\tau})^{-1}B,

with :math:`U(0)` the delay Lyapunov matrix; :math:`\mathrm{tr}\,\Sigma_z`
is the squared H2 norm of :math:`G`.  This is the matrix generalisation of
the paper's Lemma 1 (``eq: functionf``): a single Laplacian mode is
:math:`N = 2`, :math:`A_1 = -\lambda\begin{pmatrix}0&0\\ \beta&1\end{pmatrix}`.

Two independent methods (``method=``):

``"quadrature"`` (default)
    adaptive Gauss–Kronrod quadrature of the frequency integral, panels
    refined where the integrand peaks (at the characteristic roots near the
    axis) and where the phase of the characteristic function turns fast;
    the tail through a reference with a closed-form integral; stability by
    the argument principle on the same nodes
    (:mod:`riskdesign.kernel._delay_frequency`).  Cost
    :math:`O(K n_b^3)` for K nodes (a few hundred) and blocks of size
    :math:`n_b` (:math:`n_b = N` here, :math:`N/q` for
    :func:`companion_delay_covariance`).
``"lyapunov"``
    exact: the delay Lyapunov equation as a boundary-value problem
    (Jarlebring, Vanbiervliet & Michiels, IEEE TAC 2011;
    :mod:`riskdesign.kernel._delay_lyapunov`), stability from the
    rightmost roots.  Cost :math:`O(N^6)`: small systems only.

Why quadrature is the default: both agree to ~1e-12 where both run
(``docs/directed.md``), but only quadrature scales to platoons (at
:math:`N = 38`, n = 20 vehicles, the Lyapunov system has
:math:`2N^2 = 2888` unknowns and an :math:`e^{M\tau}` of that size, about
a minute; the quadrature takes tens of milliseconds).

Conventions: ``+inf`` in every entry when the system is not exponentially
stable (gradient 0); ``NaN`` when the quadrature could not reach ``tol``
within ``max_panels`` (a characteristic root within ~1e-9 of the imaginary
axis) or an input is NaN under ``jit``; named errors for bad input
(checked eagerly, before any work).
"""

from __future__ import annotations

import warnings
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg

from .._config import ensure_float64
from .._validation import as_float, check_integer, check_option, check_scalar, check_value, is_concrete
from ..errors import InvalidArgumentError
from ._delay_frequency import STATUS, CompanionSystem, QuadratureConfig, covariance_quadrature
from ._delay_lyapunov import covariance_lyapunov

__all__ = [
    "delay_covariance", "delay_h2", "companion_delay_covariance", "companion_to_statespace",
    "delay_rightmost_roots", "delay_is_stable", "DelayCovarianceInfo", "DELAY_METHODS",
]

DELAY_METHODS = ("quadrature", "lyapunov")
_STATUS_NAMES = {int(v): k for k, v in STATUS.items()}


class DelayCovarianceInfo(NamedTuple):
    r"""Result of ``delay_covariance(..., full_output=True)`` (a pytree of arrays).

    Attributes
    ----------
    covariance : jax.Array (p, p)
        As returned by :func:`delay_covariance`.
    status : jax.Array
        0 stable, 1 unstable (``+inf``), 2 not converged (``NaN``), 3 invalid
        input (``NaN``); :meth:`status_name` spells it.
    error_estimate : jax.Array
        Estimated quadrature error, relative to :math:`\sigma_i\sigma_j`
        (0 for ``method="lyapunov"``).
    unstable_roots : jax.Array
        Number of characteristic roots in the open right half-plane by the
        argument principle (quadrature) or by the rightmost roots (lyapunov,
        1 if any); meaningful when the phase was resolved.
    nodes : jax.Array
        Frequencies used (0 for ``method="lyapunov"``).
    """

    covariance: jax.Array
    status: jax.Array
    error_estimate: jax.Array
    unstable_roots: jax.Array
    nodes: jax.Array

    def status_name(self) -> str:
        """``"stable"``, ``"unstable"``, ``"not_converged"`` or ``"invalid"`` (concrete only)."""
        return _STATUS_NAMES[int(self.status)]


# --- validation -------------------------------------------------------------


def _matrix(x, name, rows=None, cols=None):
    """A float64 2-D array with the given dimensions (None = any), finite if concrete."""
    arr = as_float(x, name)
    if arr.ndim != 2:
        raise InvalidArgumentError(f"{name}: expected a 2-D matrix, got shape {tuple(arr.shape)}")
    want = (rows if rows is not None else arr.shape[0], cols if cols is not None else arr.shape[1])
    if tuple(arr.shape) != want:
        raise InvalidArgumentError(f"{name}: expected shape {want}, got {tuple(arr.shape)}")
    if is_concrete(arr) and not np.all(np.isfinite(np.asarray(arr))):
        i, j = np.argwhere(~np.isfinite(np.asarray(arr)))[0]
        raise InvalidArgumentError(
            f"{name}: expected finite entries, got {name}[{i}, {j}] = {float(arr[i, j])!r}")
    return arr


def _delay(tau):
    arr = as_float(tau, "tau")
    if arr.ndim != 0:
        raise InvalidArgumentError(f"tau: expected a scalar, got shape {tuple(arr.shape)}")
    check_value(arr, "tau", "finite")
    check_value(arr, "tau", ">=0")
    return arr


def _state_space(a0, a1, b, c, tau):
    a0 = _matrix(a0, "A0")
    n = a0.shape[0]
    if a0.shape[1] != n:
        raise InvalidArgumentError(f"A0: expected a square matrix, got shape {tuple(a0.shape)}")
    return (a0, _matrix(a1, "A1", n, n), _matrix(b, "B", n, None), _matrix(c, "C", None, n), _delay(tau))


def _quadrature_config(tol, max_panels, diagonal=False, select=False):
    tol = check_scalar(tol, "tol", ">0")
    if not tol < 1e-2:
        raise InvalidArgumentError(f"tol: expected a value in (0, 0.01), got {tol!r}")
    max_panels = check_integer(max_panels, "max_panels", low=16)
    if not isinstance(diagonal, (bool, np.bool_)):
        raise InvalidArgumentError(f"diagonal: expected True or False, got {diagonal!r}")
    chunk = QuadratureConfig().chunk_panels
    return QuadratureConfig(tol=tol, max_panels=-(-max_panels // chunk) * chunk, diagonal=bool(diagonal),
                            select=select)


def _companion(f, h, b, c, tau):
    """Validated companion arrays; an integer C selects the first C coordinates of x_0."""
    f = _matrix(f, "F")
    nb, width = f.shape
    if width % nb or width == 0:
        raise InvalidArgumentError(f"F: expected shape (nb, q*nb) for some q >= 1, got {tuple(f.shape)}")
    select = isinstance(c, (int, np.integer)) and not isinstance(c, (bool, np.bool_))
    if select:
        rows = check_integer(c, "C", low=1)
        if rows > nb:
            raise InvalidArgumentError(f"C: expected at most {nb} selected coordinates, got {rows}")
        c = jnp.eye(rows, width)
    return (f, _matrix(h, "H", nb, width), _matrix(b, "B", width, None), _matrix(c, "C", None, width),
            _delay(tau)), select


# --- covariance -------------------------------------------------------------


def _report(info: DelayCovarianceInfo, full_output: bool):
    if is_concrete(info.status) and int(info.status) == int(STATUS["not_converged"]):
        warnings.warn(
            f"delay_covariance: the quadrature did not reach tol (error estimate "
            f"{float(info.error_estimate):.2g} after {int(info.nodes)} nodes); returning NaN. "
            "A characteristic root is very close to the imaginary axis; raise max_panels or tol.",
            RuntimeWarning, stacklevel=3)
    return info if full_output else info.covariance


@partial(jax.jit, static_argnames=("cfg",))
def _quadrature_core(system: CompanionSystem, cfg: QuadratureConfig):
    cov, info = covariance_quadrature(system, cfg)
    return DelayCovarianceInfo(cov, info[0], info[1], jnp.round(info[2]), info[3])


def _lyapunov_status(a0, a1, tau):
    """Status from the rightmost root (a host callback: eager NumPy root finding)."""
    shape = jax.ShapeDtypeStruct((), jnp.float64)
    args = [jax.lax.stop_gradient(x) for x in (a0, a1, tau)]
    abscissa = jax.pure_callback(_abscissa_host, shape, *args, vmap_method="sequential")
    return jnp.where(abscissa < 0, STATUS["stable"], STATUS["unstable"])


@jax.jit
def _lyapunov_core(a0, a1, b, c, tau):
    status = _lyapunov_status(a0, a1, tau)
    stable = status == STATUS["stable"]
    # a stable stand-in keeps the unused branch (and its derivative) finite
    n = a0.shape[0]
    safe = [jnp.where(stable, x, y) for x, y in ((a0, -jnp.eye(n)), (a1, jnp.zeros_like(a1)))]
    cov = covariance_lyapunov(safe[0], safe[1], b, c, tau)
    cov = jnp.where(stable, cov, jnp.inf)
    zero = jnp.zeros(())
    return DelayCovarianceInfo(cov, status, zero, jnp.where(stable, 0.0, 1.0), zero)


def delay_covariance(A0, A1, B, C, tau, *, method: str = "quadrature", tol=1e-10,
                     max_panels: int = 512, diagonal: bool = False, full_output: bool = False):
    r"""Stationary covariance of :math:`z = Cx` for :math:`\dot x = A_0x + A_1x(t-\tau) + Bw`.

    Parameters
    ----------
    A0, A1 : array_like (N, N)
        Undelayed and delayed system matrices (any real matrices).
    B : array_like (N, m)
        Noise input; ``w`` is m-dimensional unit white noise.
    C : array_like (p, N)
        Output matrix.
    tau : float
        Delay :math:`\tau \ge 0` (``0`` is the ordinary Lyapunov equation of
        :math:`A_0 + A_1`, reached continuously).
    method : {"quadrature", "lyapunov"}, keyword-only
        See :mod:`riskdesign.kernel.delay_system`.
    tol : float, keyword-only
        Target of the quadrature's error estimate, relative to
        :math:`\sigma_i\sigma_j` (the achieved error is typically 100–1000×
        smaller).  Ignored by ``"lyapunov"``.
    max_panels : int, keyword-only
        Capacity of the adaptive quadrature (15 nodes per panel).
    diagonal : bool, keyword-only
        Only the variances :math:`(\Sigma_z)_{ii}` (shape (p,)): the
        quadrature then works on them alone (cheaper, and the error control
        is on them).
    full_output : bool, keyword-only
        Return a :class:`DelayCovarianceInfo` instead of the matrix.

    Returns
    -------
    jax.Array (p, p) (or (p,)) or DelayCovarianceInfo
        :math:`\Sigma_z`, symmetric positive semi-definite; every entry
        ``+inf`` if the system is not exponentially stable, ``NaN`` if the
        quadrature did not converge (with a ``RuntimeWarning`` when called
        eagerly).  With ``method="lyapunov"`` also ``NaN`` for a stable
        system within ~1e-4 (relative) of the stability boundary whose
        rightmost root is defective (predecessor following with equal gains):
        its boundary-value problem is singular to rounding there; the
        default quadrature returns the finite value (measured for ``pf(3)``
        at 1e-4 and 1e-6 below the boundary; at 1e-3 the two agree to 5e-11).

    Raises
    ------
    InvalidArgumentError
        Wrong shapes, a non-finite entry (named ``"A0[i, j]"``), ``tau < 0``,
        an unknown ``method``, ``tol`` outside (0, 0.01) or
        ``max_panels < 16``.
    InvalidTypeError
        A non-numeric argument.

    Examples
    --------
    >>> import numpy as np
    >>> import riskdesign as rd
    >>> a0, a1 = -np.eye(2), -0.5 * np.eye(2)        # at tau = 0: x1' = -1.5 x1 + w, variance 1/3
    >>> float(rd.delay_covariance(a0, a1, np.array([[1.0], [0]]), np.array([[1.0, 0]]), 0.0)[0, 0])
    0.333333333333...
    >>> lam, beta, tau = 1.0, 0.5, 1.0                                        # one paper mode
    >>> a0, a1 = np.array([[0, 1.0], [0, 0]]), -lam * np.array([[0, 0], [beta, 1.0]])
    >>> v = rd.delay_covariance(a0, a1, np.array([[0], [1.0]]), np.array([[1.0, 0]]), tau)
    >>> bool(abs(float(v[0, 0]) / float(rd.mode_variance(lam, beta, tau)) - 1) < 1e-10)
    True
    >>> float(rd.delay_covariance(a0, 3 * a1, np.array([[0], [1.0]]), np.array([[1.0, 0]]), tau)[0, 0])
    inf

    Notes
    -----
    Differentiable (``jit``, ``grad``, ``jvp``, ``vmap``) in every entry of
    ``A0, A1, B, C`` and in ``tau``; the derivative is exact (the
    derivative of the quadrature sum on the final nodes, respectively of the
    Lyapunov boundary-value problem).  For a symmetric Laplacian platoon this
    equals Theorem 2 (``rd.gap_covariance``) to ~1e-13 (measured ≤ 2e-14 for n = 5, see ``docs/directed.md``).
    """
    ensure_float64()
    check_option(method, "method", DELAY_METHODS)
    a0, a1, b, c, tau = _state_space(A0, A1, B, C, tau)
    cfg = _quadrature_config(tol, max_panels, diagonal)
    if method == "lyapunov":
        info = _lyapunov_core(a0, a1, b, c, tau)
        if cfg.diagonal:
            info = info._replace(covariance=jnp.diagonal(info.covariance))
        return _report(info, full_output)
    return _report(_quadrature_core(CompanionSystem(a0, a1, b, c, tau), cfg), full_output)


def delay_h2(A0, A1, B, C, tau, *, method: str = "quadrature", tol=1e-10, max_panels: int = 512):
    r"""Squared H2 norm :math:`\mathrm{tr}\,\Sigma_z` of :math:`G(s) = C(sI - A_0 - A_1e^{-s\tau})^{-1}B`.

    Parameters
    ----------
    A0, A1, B, C, tau, method, tol, max_panels
        As in :func:`delay_covariance`.

    Returns
    -------
    jax.Array
        Scalar; ``+inf`` if not exponentially stable, ``NaN`` if not converged.

    Raises
    ------
    InvalidArgumentError, InvalidTypeError
        As in :func:`delay_covariance`.

    Examples
    --------
    >>> import numpy as np
    >>> import riskdesign as rd
    >>> b, c = np.array([[1.0], [1.0]]), np.array([[1.0, 1.0]])   # G(s) = 2 / (s + 1)
    >>> round(float(rd.delay_h2(-np.eye(2), np.zeros((2, 2)), b, c, 0.3)), 12)
    2.0

    Notes
    -----
    :math:`\|G\|_{H_2}^2 = \frac1{2\pi}\int\|G(i\omega)\|_F^2d\omega
    = \mathrm{tr}(CU(0)C^T)`; the definition of Jarlebring et al. (2011).
    """
    cov = delay_covariance(A0, A1, B, C, tau, method=method, tol=tol, max_panels=max_panels)
    return jnp.trace(cov)


def companion_to_statespace(F, H):
    r"""Full :math:`(A_0, A_1)` of a companion-form system (see :func:`companion_delay_covariance`).

    Examples
    --------
    >>> import numpy as np
    >>> from riskdesign.kernel.delay_system import companion_to_statespace
    >>> a0, a1 = companion_to_statespace(np.zeros((1, 2)), np.array([[-0.5, -1.0]]))
    >>> a0.tolist(), a1.tolist()
    ([[0.0, 1.0], [0.0, 0.0]], [[0.0, 0.0], [-0.5, -1.0]])
    """
    ensure_float64()
    f, h = _matrix(F, "F"), _matrix(H, "H")
    nb, width = f.shape
    shift = jnp.eye(width - nb, width, k=nb)
    return (jnp.concatenate([shift, f], axis=0),
            jnp.concatenate([jnp.zeros((width - nb, width)), h], axis=0))


def companion_delay_covariance(F, H, B, C, tau, *, tol=1e-10, max_panels: int = 512,
                               diagonal: bool = False, full_output: bool = False):
    r""":func:`delay_covariance` for a system in companion (higher-order) form, faster.

    The state is :math:`x = (x_0, \dots, x_{q-1})`, q blocks of size
    :math:`n_b`, with :math:`\dot x_j = x_{j+1} + B_jw` for :math:`j < q-1` and

    .. math::

        \dot x_{q-1} = \sum_{j<q}\big(F_jx_j(t) + H_jx_j(t-\tau)\big) + B_{q-1}w,

    i.e. :math:`A_0 = \begin{pmatrix}0 & I & & \\ & \ddots & \ddots & \\
    F_0 & F_1 & \cdots & F_{q-1}\end{pmatrix}`, :math:`A_1` zero but for the
    last block row :math:`H`.  A second-order (mechanical) system
    :math:`\ddot y = F_0y + F_1\dot y + H_0y(t-\tau) + H_1\dot y(t-\tau) + \dots`
    is q = 2.  Each frequency then costs an :math:`n_b`-sized LU instead of
    an :math:`N = qn_b` one (:math:`q^3` times cheaper).

    Parameters
    ----------
    F, H : array_like (nb, q*nb)
        Last block rows of :math:`A_0` and :math:`A_1`, blocks
        :math:`F_0, \dots, F_{q-1}` side by side.
    B : array_like (q*nb, m)
        Noise input (any block may be non-zero).
    C : array_like (p, q*nb) or int
        Output matrix; an integer p means :math:`z = (x_0)_{1..p}`, the
        first p coordinates of the first block (no product formed).
    tau, tol, max_panels, diagonal, full_output
        As in :func:`delay_covariance` (quadrature only).

    Returns
    -------
    jax.Array (p, p) or DelayCovarianceInfo
        As :func:`delay_covariance` on :func:`companion_to_statespace`.

    Raises
    ------
    InvalidArgumentError
        ``F`` not of shape (nb, q nb), mismatched shapes, non-finite entries,
        ``tau < 0``, bad ``tol``/``max_panels``.

    Examples
    --------
    >>> import numpy as np
    >>> import riskdesign as rd
    >>> from riskdesign.kernel.delay_system import companion_delay_covariance
    >>> lam, beta, tau = 1.0, 0.5, 1.0                           # y'' = -lam (beta y + y')(t - tau) + w
    >>> v = companion_delay_covariance(np.zeros((1, 2)), -lam * np.array([[beta, 1.0]]),
    ...                                np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]), tau)
    >>> bool(abs(float(v[0, 0]) / float(rd.mode_variance(lam, beta, tau)) - 1) < 1e-10)
    True

    Notes
    -----
    Differentiable in every entry of ``F, H, B, C`` and in ``tau``.  The
    identity blocks of :math:`A_0` are structural (not parameters).
    """
    ensure_float64()
    (f, h, b, c, tau), select = _companion(F, H, B, C, tau)
    cfg = _quadrature_config(tol, max_panels, diagonal, select)
    return _report(_quadrature_core(CompanionSystem(f, h, b, c, tau), cfg), full_output)


# --- characteristic roots -----------------------------------------------------

_NEWTON_STEPS = 40
_NEWTON_TRUST = 0.05      # a refined root further than this (relative) left its eigenvalue
_RESIDUAL_TOL = 1e-10     # relative smallest singular value accepted as a root
_SAME_ROOT = 1e-8
_MAX_POINTS = 320


def _chebyshev_differentiation(n: int):
    """Chebyshev points cos(j pi / n) and their differentiation matrix (Trefethen, cheb)."""
    x = np.cos(np.pi * np.arange(n + 1) / n)
    c = np.ones(n + 1)
    c[0] = c[-1] = 2.0
    c *= (-1.0) ** np.arange(n + 1)
    d = np.outer(c, 1.0 / c) / (x[:, None] - x[None, :] + np.eye(n + 1))
    d -= np.diag(d.sum(axis=1))
    return x, d


def _generator_eigenvalues(a0, a1, points):
    """Eigenvalues of the collocated DDE generator (tau scaled to 1; a0, a1 already times tau)."""
    n = a0.shape[0]
    _, d = _chebyshev_differentiation(points)
    gen = np.kron(2.0 * d, np.eye(n))
    gen[:n, :] = 0.0
    gen[:n, :n] = a0
    gen[:n, points * n:] = a1
    return scipy.linalg.eigvals(gen)


def _characteristic(a0, a1, z):
    return z * np.eye(a0.shape[0]) - a0 - a1 * np.exp(-z)


def _refine(a0, a1, z0):
    """Successive linear problems (Ruhe 1973): z <- z - mu, Delta(z) v = mu Delta'(z) v; NaN if failed."""
    z = complex(z0)
    eye = np.eye(a0.shape[0])
    with np.errstate(all="ignore"):
        for _ in range(_NEWTON_STEPS):
            delta, slope = _characteristic(a0, a1, z), eye + a1 * np.exp(-z)
            if not (np.all(np.isfinite(delta)) and np.all(np.isfinite(slope))):
                return np.nan   # e^{-z} overflowed: a far-left candidate, not a root we can resolve
            mu = scipy.linalg.eigvals(delta, slope)
            mu = mu[np.isfinite(mu)]
            if mu.size == 0:
                return np.nan
            step = mu[np.argmin(np.abs(mu))]
            z -= step
            if abs(step) <= 1e-15 * max(1.0, abs(z)):
                break
        delta = _characteristic(a0, a1, z)
        if not np.all(np.isfinite(delta)):
            return np.nan
        size = np.linalg.norm(a0, 2) + np.linalg.norm(a1, 2) * abs(np.exp(-z)) + abs(z)
        residual = np.linalg.svd(delta, compute_uv=False)[-1] / max(size, 1e-300)
    ok = np.isfinite(z) and residual <= _RESIDUAL_TOL and abs(z - z0) <= _NEWTON_TRUST * max(1.0, abs(z0))
    return z if ok else np.nan


def _distinct(roots):
    out: list[complex] = []
    for z in roots:
        if not np.isfinite(z):
            continue
        if abs(z.imag) <= 1e-12 * max(1.0, abs(z)):
            z = complex(z.real, 0.0)
        if z.imag >= 0 and all(abs(z - r) > _SAME_ROOT * max(1.0, abs(r)) for r in out):
            out.append(z)
    upper = np.array(out, dtype=np.complex128)
    return np.concatenate([upper, upper[upper.imag > 0].conj()])


def _take(roots, k):
    roots = roots[np.lexsort((-roots.imag, -roots.real))]
    if len(roots) > k and roots[k - 1].imag > 0:
        k += 1
    return roots[:k]


def _scaled_roots(a0, a1, k):
    """k rightmost roots of det(zI - a0 - a1 e^{-z}); collocation doubled until resolved."""
    # 2k + 8, not k + 8: the doubling stops on the *number* of resolved roots, and with k + 8 points a root
    # between the returned ones could be missing (13 of 270 Lambert-W systems at k = 16-48; none of 300 with
    # 2k + 8, which costs ~2x the points only where k > 8)
    points = max(16, 2 * k + 8)
    while True:
        eigs = _generator_eigenvalues(a0, a1, points)
        eigs = eigs[np.argsort(-eigs.real)][: max(3 * k, k + 12)]
        roots = _distinct([_refine(a0, a1, z) for z in eigs])
        if len(roots) > k or points >= _MAX_POINTS:
            break
        points *= 2
    if len(roots) < k:
        raise InvalidArgumentError(f"k: expected at most {len(roots)} resolvable roots, got {k}")
    return _take(roots, k)


def _roots_arrays(A0, A1, tau):
    ensure_float64()
    a0 = _matrix(A0, "A0")
    n = a0.shape[0]
    if a0.shape[1] != n:
        raise InvalidArgumentError(f"A0: expected a square matrix, got shape {tuple(a0.shape)}")
    a1 = _matrix(A1, "A1", n, n)
    tau = _delay(tau)
    if not all(is_concrete(x) for x in (a0, a1, tau)):
        raise InvalidArgumentError("A0: expected concrete arrays (root finding is eager NumPy), got tracers")
    return np.asarray(a0), np.asarray(a1), float(tau)


def delay_rightmost_roots(A0, A1, tau, k: int = 6):
    r"""The k rightmost roots of :math:`\det(sI - A_0 - A_1e^{-s\tau})`.

    Parameters
    ----------
    A0, A1 : array_like (N, N)
        System matrices (concrete; this is an eager NumPy/SciPy tool).
    tau : float
        Delay :math:`\tau \ge 0`.
    k : int, default 6
        Number of roots wanted (at :math:`\tau = 0` at most N: the
        eigenvalues of :math:`A_0 + A_1`).

    Returns
    -------
    numpy.ndarray of complex128
        Distinct roots sorted by decreasing real part (upper member of a
        pair first), closed under conjugation (length k or k + 1).

    Raises
    ------
    InvalidArgumentError
        Bad shapes or values, traced input, or fewer than k roots resolvable.
    InvalidTypeError
        If ``k`` is not an integer or a matrix is not numeric.

    Examples
    --------
    >>> import numpy as np
    >>> import riskdesign as rd
    >>> a0, a1 = np.array([[0, 1.0], [0, 0]]), -np.array([[0, 0], [0.5, 1.0]])
    >>> np.round(rd.delay_rightmost_roots(a0, a1, 1.0, k=2), 6)     # = rd.rightmost_roots(1, 0.5, 1)
    array([-0.03122+1.117883j, -0.03122-1.117883j])

    Notes
    -----
    The DDE generator :math:`\mathcal A\varphi = \varphi'` on
    :math:`C([-\tau, 0], \mathbb R^N)` with domain
    :math:`\varphi'(0) = A_0\varphi(0) + A_1\varphi(-\tau)` has the
    characteristic roots as spectrum; its Chebyshev collocation (Breda, Maset
    & Vermiglio 2005, as in :func:`riskdesign.rightmost_roots`) on
    ``M + 1`` points (``M = max(16, 2k + 8)``, doubled while fewer than k + 1
    roots are resolved) gives candidates, each refined by successive linear
    problems (Ruhe 1973; quadratic also at semi-simple multiple roots) and
    kept if the smallest singular value of the characteristic matrix is
    below 1e-10 of its size.  A *defective* multiple root (a Jordan chain
    of length m, e.g. predecessor following with equal gains) is resolved
    only to ~(1e-16)^(1/m), as any unstructured eigen-solver; the
    argument-principle test in :func:`delay_covariance` does not have this
    limitation.  Without a delayed term (``tau = 0`` or ``A1 = 0``) the roots
    are the N eigenvalues of :math:`A_0 + A_1` (fewer than k if k > N).

    The doubling stops on the *number* of resolved roots.  With ``M = k + 8``
    (until 2026-12-24, found by mutation testing) a root between the
    returned ones could be missing for large k: 13 of 270 diagonalisable
    systems with k = 16–48 against their Lambert W chains; with 2k + 8 none
    of 300 (tests/test_strength_kernel_survivors.py).  The rightmost few
    roots, which :func:`delay_is_stable` and the covariance's status use,
    were not affected in the tests.
    """
    a0, a1, tau = _roots_arrays(A0, A1, tau)
    k = check_integer(k, "k", low=1)
    if tau == 0.0 or not np.any(a1):
        # no delayed term: det(sI - A0 - A1) has exactly N roots (the collocation found none of them for
        # |A0 tau| >~ 20, where e^{-z} overflows at the candidates)
        roots = np.linalg.eigvals(a0 + a1)
        return _take(np.asarray(roots, dtype=np.complex128), min(k, roots.size))
    return _scaled_roots(tau * a0, tau * a1, k) / tau


def _abscissa_host(a0, a1, tau):
    """Largest real part of the characteristic roots (NumPy; used through a callback)."""
    a0, a1, tau = np.asarray(a0), np.asarray(a1), float(tau)
    if tau == 0.0 or not np.any(a1):
        return np.float64(np.max(np.linalg.eigvals(a0 + a1).real))
    return np.float64(np.max(_scaled_roots(tau * a0, tau * a1, 1).real) / tau)


def delay_is_stable(A0, A1, tau) -> bool:
    r"""Whether every characteristic root has a negative real part (from the rightmost roots).

    Parameters
    ----------
    A0, A1, tau
        As in :func:`delay_rightmost_roots`.

    Returns
    -------
    bool

    Raises
    ------
    InvalidArgumentError, InvalidTypeError
        As in :func:`delay_rightmost_roots`.

    Examples
    --------
    >>> import numpy as np
    >>> import riskdesign as rd
    >>> a0, a1 = np.array([[0, 1.0], [0, 0]]), -np.array([[0, 0], [0.5, 1.0]])
    >>> rd.delay_is_stable(a0, a1, 1.0), rd.delay_is_stable(a0, 3 * a1, 1.0)
    (True, False)
    """
    a0, a1, tau = _roots_arrays(A0, A1, tau)
    return bool(_abscissa_host(a0, a1, tau) < 0)
