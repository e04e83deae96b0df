r"""Steady-state gap covariance, gap standard deviations, effective resistance.

Theorem 2 (label ``cor: main1``) gives the marginal variance of the gap
:math:`y_i = \bar x_{i+1} - \bar x_i`.  Its matrix generalisation, the full
steady-state covariance of the gap vector, is

.. math::

    \Sigma_y = g^2\, D\, Q\, \mathrm{diag}(0, v_2, \dots, v_n)\, Q^T D^T
             = g^2\, D\, \varphi(L)\, D^T, \qquad
    v_j = \varphi(\lambda_j) = \frac{\tau^3}{2\pi} f(\lambda_j\tau, \beta\tau),

where :math:`D` is the :math:`(n-1)\times n` difference matrix
(:math:`(Dx)_i = x_{i+1} - x_i`), :math:`v_j` is
:func:`riskdesign.mode_variance` (Lemma 1; :math:`1/(2\lambda^2\beta)` at
:math:`\tau = 0`) and the consensus mode is excluded (it does not move the
gaps).  The modes are independent because the noise is white and
:math:`Q` is orthogonal, so the off-diagonal entries follow from the same
modal decomposition.  :math:`\sigma_i = \sqrt{(\Sigma_y)_{ii}}`.

:math:`D\varphi(L)D^T` is computed by :func:`riskdesign.model.spectral.laplacian_gap_function`
from the modes' differences :math:`Dq_j` (every term of a variance is
:math:`\ge 0`: no cancellation for weakly connected graphs, whose
:math:`\varphi(\lambda_2)` is huge), with a Daleckii–Krein derivative that is
exact at repeated eigenvalues (the complete graph), so gradients with respect to the weights, :math:`\beta`,
:math:`\tau` and :math:`g` are right everywhere inside S.

If any mode leaves S, every entry of :math:`\Sigma_y` and every
:math:`\sigma_i` is ``+inf`` (never NaN) and gradients are 0.  The same
holds for traced (unchecked) weights of a disconnected graph, detected as
:math:`\lambda_2 \le 10^{-12}\,\mathrm{tr}(L)/(n-1)`.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from .._config import ensure_float64
from .._validation import is_concrete
from ..errors import InvalidArgumentError
from .graph import unchecked_laplacian, as_weights
from ..kernel.core import DEFAULT_METHOD, METHODS, mode_variance
from .parameters import Platoon, check_model_inputs, check_platoon_parameters
from .spectral import laplacian_gap_function
from ..kernel.stability import max_stable_s1, stability_margin

__all__ = ["gap_covariance", "sigma", "sigma_unchecked", "modal_gap_moments", "effective_resistance", "mode_report", "ModeReport"]


#: eigenvalues below this fraction of the mean non-zero eigenvalue count as
#: zero: the graph is disconnected (possible for traced, unchecked weights)
ZERO_EIGENVALUE_RTOL = 1e-12


def _finite_variance(lam, beta, tau, zero_tol, *, variance, method):
    """A mode variance with inf (and ~zero modes) replaced by 0: keeps the derivative rule finite."""
    v = variance(jnp.where(lam > zero_tol, lam, 1.0), beta, tau, method=method)
    return jnp.where(jnp.isfinite(v) & (lam > zero_tol), v, 0.0)


def _unknown(w, g, tau, beta):
    """NaN anywhere in (traced, unchecked) input: the answer is unknown, never 'unstable' or 'safe'."""
    return jnp.isnan(g) | jnp.isnan(tau) | jnp.isnan(beta) | jnp.any(jnp.isnan(w))


def modal_gap_moments(w, g, tau, beta, *, variance, method, output):
    r"""The traced core of the gap (or gap-rate) statistics: :math:`g^2 D\varphi(L)D^T` from a mode variance.

    Parameters
    ----------
    w : jax.Array (n, n)
        Symmetric non-negative weights (unchecked).
    g, tau, beta : scalar
    variance : callable
        ``variance(lam, beta, tau, method=...)``: :func:`riskdesign.mode_variance`
        (gaps) or :func:`riskdesign.kernel.velocity.velocity_mode_variance` (gap rates).
    method : str
    output : {"covariance", "sigma"}
        The (n-1, n-1) covariance, or the (n-1,) standard deviations.

    Returns
    -------
    jax.Array
        ``+inf`` everywhere if a mode is outside S or the graph is disconnected
        (:math:`\lambda_2 \le 10^{-12}\,\mathrm{tr}(L)/(n-1)`), NaN for NaN input;
        gradients stay finite in both cases.

    Examples
    --------
    >>> import jax.numpy as jnp, riskdesign as rd
    >>> from riskdesign.model.covariance import modal_gap_moments
    >>> w = rd.topologies.complete(3, 1.0)
    >>> s = modal_gap_moments(jnp.asarray(w), 1.0, 0.1, 2.0, variance=rd.mode_variance, method="lyapunov",
    ...                       output="sigma")
    >>> bool(jnp.allclose(s, rd.sigma(w, g=1.0, tau=0.1, beta=2.0, method="lyapunov")))
    True
    """
    lap = unchecked_laplacian(w)
    n = lap.shape[0]
    zero_tol = jax.lax.stop_gradient(ZERO_EIGENVALUE_RTOL * jnp.abs(jnp.trace(lap)) / (n - 1))
    phi = functools.partial(_finite_variance, variance=variance, method=method)
    # summed from the modes' differences (laplacian_gap_function): no cancellation for weak links
    gap, lam = laplacian_gap_function(phi, lap, beta, tau, zero_tol, diagonal=output == "sigma")
    lam_rest = jax.lax.stop_gradient(lam[1:])
    stable = jnp.all(jnp.isfinite(variance(lam_rest, beta, tau, method=method))) & jnp.all(lam_rest > zero_tol)
    value = g**2 * gap
    if output == "sigma":   # the sqrt sees a positive dummy when unstable, so its gradient stays finite
        value = jnp.where(stable, jnp.sqrt(jnp.where(stable, value, 1.0)), jnp.inf)
    else:
        value = jnp.where(stable, value, jnp.inf)
    return jnp.where(_unknown(w, g, tau, beta), jnp.nan, value)


@functools.partial(jax.jit, static_argnames="method")
def _gap_covariance_core(w, g, tau, beta, method):
    return modal_gap_moments(w, g, tau, beta, variance=mode_variance, method=method, output="covariance")


@functools.partial(jax.jit, static_argnames="method")
def _sigma_core(w, g, tau, beta, method):
    return modal_gap_moments(w, g, tau, beta, variance=mode_variance, method=method, output="sigma")


def sigma_unchecked(weights, g, tau, beta, method: str = DEFAULT_METHOD) -> jax.Array:
    r""":func:`sigma` without input validation, for inner loops on inputs already checked.

    Same values (``+inf`` outside S, NaN for NaN input) and derivatives; the
    caller guarantees a symmetric non-negative (n, n) float64 ``weights``.

    Examples
    --------
    >>> import riskdesign as rd
    >>> from riskdesign.model.covariance import sigma_unchecked
    >>> w = rd.topologies.complete(4, 1.0)
    >>> bool(abs(sigma_unchecked(w, 1.0, 0.1, 2.0) - rd.sigma(w, g=1.0, tau=0.1, beta=2.0)).max() == 0)
    True
    """
    # strongly typed float64 scalars: the same compiled program as the checked sigma()
    g, tau, beta = (jnp.asarray(x, dtype=jnp.float64) for x in (g, tau, beta))
    return _sigma_core(jnp.asarray(weights, dtype=jnp.float64), g, tau, beta, method)


def _check_inputs(weights, platoon, g, tau, beta, method, what):
    return check_model_inputs(weights, platoon, g=g, tau=tau, beta=beta, method=method, methods=METHODS, what=what)


def gap_covariance(weights, platoon: Platoon | None = None, *, beta, g=None, tau=None,
                   method: str = DEFAULT_METHOD) -> jax.Array:
    r"""Steady-state covariance :math:`\Sigma_y` of the n−1 gaps (Theorem 2, generalised).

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
    method : {"lyapunov", "quadrature", "rational"}, keyword-only
        Method for f, see :func:`riskdesign.f`.

    Returns
    -------
    jax.Array (n-1, n-1)
        :math:`g^2 D\varphi(L)D^T`; all ``+inf`` if some
        :math:`(\lambda_j\tau, \beta\tau) \notin S`.

    Raises
    ------
    InvalidGraphError
        If ``weights`` violates Assumption 1 (concrete input).
    InvalidArgumentError
        If ``g = 0``, ``tau < 0``, ``beta <= 0``, a parameter is not a
        scalar, or ``method`` is unknown.

    Examples
    --------
    >>> import riskdesign as rd
    >>> from riskdesign.model import topologies
    >>> cov = rd.gap_covariance(topologies.complete(3, 1.0), g=1.0, tau=0.0, beta=1.0)
    >>> cov.round(6).tolist()   # 2/(2 (kn)^2 beta) on the diagonal
    [[0.111111, -0.055556], [-0.055556, 0.111111]]

    Notes
    -----
    Differentiable (``grad``/``jvp``/``vmap``/``jit``) in ``weights``,
    ``g``, ``tau`` and ``beta``; derivatives are exact at repeated
    eigenvalues (Daleckii–Krein, :mod:`riskdesign.model.spectral`).  The gradient
    with respect to ``weights`` is that of the symmetrised matrix, so the
    derivative with respect to one edge weight :math:`k_{ij}` (both entries
    moving) is ``G[i, j] + G[j, i]``.
    """
    ensure_float64()
    w, g, tau, beta = _check_inputs(weights, platoon, g, tau, beta, method, "gap_covariance")
    return _gap_covariance_core(w, g, tau, beta, method)


def sigma(weights, platoon: Platoon | None = None, *, beta, g=None, tau=None,
          method: str = DEFAULT_METHOD) -> jax.Array:
    r"""Standard deviations :math:`\sigma_i` of the gaps (Theorem 2, label ``cor: main1``).

    Parameters
    ----------
    weights, platoon, beta, g, tau, method
        As in :func:`gap_covariance`: ``rd.sigma(w, rd.Platoon(g=1.5, tau=0.1), beta=2.2)``
        or ``rd.sigma(w, g=1.5, tau=0.1, beta=2.2)``.

    Returns
    -------
    jax.Array (n-1,)
        :math:`\sigma_i = \sqrt{(\Sigma_y)_{ii}}`,
        :math:`\sigma_i^2 = g^2\frac{\tau^3}{2\pi}\sum_{j\ge 2}
        ((e_{i+1}-e_i)^Tq_j)^2 f(\lambda_j\tau, \beta\tau)`; all ``+inf``
        if any mode is outside S.

    Raises
    ------
    InvalidGraphError, InvalidArgumentError
        As in :func:`gap_covariance`.

    Examples
    --------
    >>> import riskdesign as rd
    >>> from riskdesign.model import topologies
    >>> n, tau = 10, 0.1
    >>> w = topologies.complete(n, 1.111 / (n * tau))
    >>> rd.sigma(w, g=1.0, tau=tau, beta=2.2).round(5).tolist()[:3]
    [0.09003, 0.09003, 0.09003]
    >>> rd.sigma(w * 2, g=1.0, tau=tau, beta=2.2).tolist()[:2]   # kn tau = 2.2 > pi/2
    [inf, inf]
    >>> rd.sigma(w, rd.Platoon(g=1.0, tau=tau), beta=2.2).round(5).tolist()[:1]
    [0.09003]

    Notes
    -----
    Only the diagonal is formed (three diagonals of :math:`\varphi(L)`), so
    this is cheaper than :func:`gap_covariance`.
    """
    ensure_float64()
    w, g, tau, beta = _check_inputs(weights, platoon, g, tau, beta, method, "sigma")
    return _sigma_core(w, g, tau, beta, method)


@jax.jit
def _effective_resistance_core(w):
    lap = unchecked_laplacian(w)
    n = lap.shape[0]
    # L + J/n has the same non-zero eigenvalues as L and eigenvalue 1 on 1/sqrt(n)
    chol = jax.scipy.linalg.cho_factor(lap + 1.0 / n)
    inverse = jax.scipy.linalg.cho_solve(chol, jnp.eye(n))
    return n * (jnp.trace(inverse) - 1.0)


def effective_resistance(weights) -> jax.Array:
    r"""Total effective resistance :math:`\Xi = n\sum_{j\ge 2}\lambda_j^{-1}` (label ``eq: graphr``).

    Parameters
    ----------
    weights : array_like (n, n) or networkx.Graph
        See :func:`riskdesign.model.graph.as_weights`.

    Returns
    -------
    jax.Array
        Scalar :math:`n\,\mathrm{tr}\big((L + J/n)^{-1}\big) - n`.

    Raises
    ------
    InvalidGraphError
        If ``weights`` violates Assumption 1.

    Examples
    --------
    >>> import riskdesign as rd
    >>> from riskdesign.model import topologies
    >>> float(rd.effective_resistance(topologies.complete(4, 1.0)))   # n (n-1)/(kn)
    3.0

    Notes
    -----
    Computed by a Cholesky solve, not ``eigh``: differentiable everywhere
    (including repeated eigenvalues) with gradient
    :math:`\partial\Xi/\partial L = -n M^{-2}`, :math:`M = L + J/n`.
    """
    ensure_float64()
    return _effective_resistance_core(as_weights(weights))


@dataclasses.dataclass(frozen=True)
class ModeReport:
    r"""Per-mode diagnostics of a platoon (modes :math:`j = 2, \dots, n`).

    Attributes
    ----------
    mode : numpy.ndarray of int
        Mode numbers j (1-based, 2..n), eigenvalues ascending.
    lam : numpy.ndarray
        :math:`\lambda_j`.
    s1, s2 : numpy.ndarray
        :math:`(\lambda_j\tau, \beta\tau)`.
    margin : numpy.ndarray
        :func:`riskdesign.stability_margin` of each mode (> 0 inside S).
    stable : numpy.ndarray of bool
        Whether each mode is inside S.
    unstable_modes : tuple of int
        Mode numbers j outside S.
    excess : tuple of float
        For each unstable mode, by how much :math:`\lambda_j\tau` exceeds
        the largest stable :math:`s_1` at this :math:`\beta\tau`
        (``inf`` when no :math:`s_1` is stable, i.e. :math:`\beta\tau \ge 1`).
    all_stable : bool
    """

    mode: np.ndarray
    lam: np.ndarray
    s1: np.ndarray
    s2: np.ndarray
    margin: np.ndarray
    stable: np.ndarray
    unstable_modes: tuple
    excess: tuple
    all_stable: bool


def mode_report(weights, *, tau, beta) -> ModeReport:
    r"""Diagnose which Laplacian modes are inside the stability region S.

    Parameters
    ----------
    weights : array_like (n, n) or networkx.Graph
        Concrete weights (not traced).
    tau, beta : float, keyword-only
        Delay and gain.

    Returns
    -------
    ModeReport

    Raises
    ------
    InvalidGraphError, InvalidArgumentError
        As in :func:`gap_covariance`; also if called on traced input.

    Examples
    --------
    >>> from riskdesign.model import topologies
    >>> from riskdesign.model.covariance import mode_report
    >>> r = mode_report(topologies.path(4, 10.0), tau=0.1, beta=1.0)
    >>> r.unstable_modes, [round(e, 4) for e in r.excess]
    ((3, 4), [0.4989, 1.9131])

    Notes
    -----
    Theorem 1: mode j is stable iff :math:`(\lambda_j\tau,\beta\tau)\in S`.
    At :math:`\tau = 0` every mode with :math:`\lambda_j > 0` is stable.
    """
    ensure_float64()
    w = as_weights(weights)
    p = check_platoon_parameters(tau=tau, beta=beta)
    if not (is_concrete(w) and is_concrete(p["tau"]) and is_concrete(p["beta"])):
        raise InvalidArgumentError("weights: expected concrete arrays for mode_report, got tracers")
    tau, beta = float(p["tau"]), float(p["beta"])
    lam = np.linalg.eigvalsh(np.asarray(unchecked_laplacian(w)))[1:]
    s1, s2 = lam * tau, np.full_like(lam, beta * tau)
    if tau == 0.0:
        margin = np.full_like(lam, np.inf)
    else:
        margin = np.asarray(stability_margin(s1, s2))
    stable = margin > 0
    limit = float(max_stable_s1(beta * tau)) if beta * tau < 1 else -np.inf
    excess = tuple(float(x - limit) if limit > 0 else float("inf") for x in s1[~stable])
    return ModeReport(
        mode=np.arange(2, lam.size + 2), lam=lam, s1=s1, s2=s2, margin=margin, stable=stable,
        unstable_modes=tuple(int(j) for j in np.arange(2, lam.size + 2)[~stable]),
        excess=excess, all_stable=bool(np.all(stable)),
    )
