r"""σ of concrete designs on the host: NumPy's ``eigh`` and one small compiled program of the mode variances.

:func:`riskdesign.optimize` evaluates many concrete designs outside its
solver: ~200 points of the uniform-gain search, the start, the end of every
solve, the grid of a delay interval and the returned design.  By Theorem 2

.. math:: \sigma_i^2 = g^2 \sum_{j \ge 2} (q_{i+1,j} - q_{ij})^2\, \varphi(\lambda_j),
          \qquad \varphi(\lambda) = \tau^3 f(\lambda\tau, \beta\tau)/(2\pi),

so a design needs its Laplacian's eigendecomposition (done here in NumPy)
and the mode variances φ(λ_j) (one compiled program, :func:`mode_variances`).
A uniform design r·A has the eigenvectors of the mask A and the eigenvalues
r λ(A): one ``eigh`` serves the whole uniform search.  Compiling only the
mode kernel, shared by all of these evaluations, instead of σ of a matrix and
a separate program for the uniform search, takes about 1 s of compilation
off a cold :func:`~riskdesign.optimize` (measured at n = 10 with range 2 on
the 2-core machine, 2026-12-24; ``docs/design.md``).

The values are those of :func:`riskdesign.sigma` and
:func:`riskdesign.velocity_sigma` (the same modal sum of the modes'
differences, :func:`riskdesign.model.spectral.laplacian_gap_function`, to
rounding; ``tests/test_design_evaluation.py`` checks them against an mpmath
reference): ``+inf`` when a mode is outside S or the graph is disconnected,
NaN for NaN input.  Values only: the derivatives the solver needs come from
:mod:`riskdesign.model.sensitivity`.
"""

from __future__ import annotations

import functools

import jax
import numpy as np

from ..kernel.core import mode_variance
from ..kernel.velocity import velocity_mode_variance
from ..model.covariance import ZERO_EIGENVALUE_RTOL
from ..model.graph import unchecked_laplacian
from .solver import quick_compiled

__all__ = ["laplacian_modes", "nonzero_modes", "mode_variances", "modal_sigmas", "design_sigmas", "velocity_method"]


def velocity_method(method: str) -> str:
    """The method of the velocity kernel f_v for a method of f (f_v has no rational fit: Lyapunov instead)."""
    return "quadrature" if method == "quadrature" else "lyapunov"


def laplacian_modes(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The non-zero modes of L(w): eigenvalues λ_2 ≤ … ≤ λ_n and the squared differences of their eigenvectors.

    Parameters
    ----------
    w : numpy.ndarray (n, n)
        Symmetric non-negative weights (not checked).

    Returns
    -------
    lam : numpy.ndarray (n - 1,)
        λ_2, …, λ_n of the Laplacian (the smallest eigenvalue, zero for a
        connected graph, is dropped).
    u2 : numpy.ndarray (n - 1, n - 1)
        :math:`(q_{i+1,j} - q_{ij})^2` for the gaps i and those modes j.

    Examples
    --------
    >>> import numpy as np
    >>> lam, u2 = laplacian_modes(np.ones((3, 3)) - np.eye(3))
    >>> lam.round(12).tolist(), u2.sum(axis=1).round(12).tolist()   # K3: λ = 3, 3; each gap's Σ_j u² = 2
    ([3.0, 3.0], [2.0, 2.0])
    """
    return nonzero_modes(*np.linalg.eigh(np.asarray(unchecked_laplacian(np.asarray(w, dtype=np.float64)))))


def nonzero_modes(lam: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`laplacian_modes` from an ``eigh`` already at hand (ascending eigenvalues, eigenvectors as columns)."""
    return lam[1:], np.diff(q[:, 1:], axis=0) ** 2


@functools.partial(jax.jit, static_argnames=("method", "velocity"))
def _mode_variances(lam, beta, tau, method, velocity):
    phi = mode_variance(lam, beta, tau, method=method)
    phi_v = velocity_mode_variance(lam, beta, tau, method=velocity_method(method)) if velocity else None
    return phi, phi_v


def mode_variances(lam, beta: float, tau: float, *, method: str, velocity: bool = False):
    r"""φ(λ_j) of unit noise (and the velocity variances φ_v(λ_j)) through one compiled program per shape.

    Parameters
    ----------
    lam : array_like (m,)
        Eigenvalues.
    beta, tau : float
        Gain and delay (arguments of the program, not constants: one
        program serves every delay of an interval's grid).
    method : str
        Method for f (:func:`riskdesign.f`).
    velocity : bool
        Also return φ_v (:func:`riskdesign.velocity_mode_variance`).

    Returns
    -------
    phi : numpy.ndarray (m,)
        :func:`riskdesign.mode_variance`: ``+inf`` outside S.
    phi_v : numpy.ndarray (m,) or None

    Notes
    -----
    Compiled without LLVM's optimisations
    (:func:`riskdesign.design.solver.quick_compiled`): its run time is that
    of a few LAPACK-free elementwise kernels either way, and it is compiled
    once per problem shape.

    Examples
    --------
    >>> phi, _ = mode_variances([2.0], 0.5, 0.0, method="lyapunov")
    >>> phi.tolist()   # 1 / (2 λ² β) without delay
    [0.25]
    """
    args = (np.atleast_1d(np.asarray(lam, dtype=np.float64)), np.float64(beta), np.float64(tau))
    program = quick_compiled(_mode_variances, args, {"method": method, "velocity": bool(velocity)})
    # NumPy arguments straight to the executable: no device_put per call (this runs ~100 times in a search)
    phi, phi_v = program(*args)
    return np.asarray(phi), None if phi_v is None else np.asarray(phi_v)


def _sigma_of(u2: np.ndarray, phi: np.ndarray, g: float, valid: bool) -> np.ndarray:
    if not valid or not np.all(np.isfinite(phi)):
        # NaN stays NaN; a mode outside S (φ = inf) or a disconnected graph makes every gap unbounded
        return np.full(u2.shape[0], np.nan if np.isnan(phi).any() else np.inf)
    return abs(g) * np.sqrt(np.maximum(u2 @ phi, 1e-300))


def modal_sigmas(lam, u2, g: float, beta: float, tau: float, *, method: str, velocity: bool = False):
    r"""σ_i (and the gap-rate σ_v,i) from the non-zero modes of L (Theorem 2).

    Parameters
    ----------
    lam, u2 : numpy.ndarray
        As returned by :func:`laplacian_modes` (λ may be scaled: r·λ for
        the weights r·w).
    g, beta, tau : float
        Noise, gain and delay.
    method : str
        Method for f.
    velocity : bool
        Also return σ_v.

    Returns
    -------
    sigma : numpy.ndarray (n - 1,)
        ``+inf`` everywhere if a mode is outside S or
        :math:`\lambda_2 \le 10^{-12}\,\mathrm{tr}(L)/(n-1)` (disconnected:
        the rule of :func:`riskdesign.model.covariance.modal_gap_moments`);
        NaN for NaN input.
    sigma_v : numpy.ndarray (n - 1,) or None

    Examples
    --------
    >>> import numpy as np, riskdesign as rd
    >>> w = rd.topologies.path(5, 1.0)
    >>> s, _ = modal_sigmas(*laplacian_modes(w), 1.0, 2.0, 0.1, method="lyapunov")
    >>> bool(np.allclose(s, rd.sigma(w, g=1.0, tau=0.1, beta=2.0), rtol=1e-13))
    True
    """
    lam = np.asarray(lam, dtype=np.float64)
    phi, phi_v = mode_variances(lam, beta, tau, method=method, velocity=velocity)
    # the trace of L is the sum of its eigenvalues (the dropped one is zero to rounding)
    valid = bool(lam[0] > ZERO_EIGENVALUE_RTOL * abs(np.sum(lam)) / lam.size) if not np.isnan(lam).any() else True
    sigma = _sigma_of(u2, phi, g, valid)
    return sigma, None if phi_v is None else _sigma_of(u2, phi_v, g, valid)


def design_sigmas(w, g: float, tau: float, beta: float, *, method: str, velocity: bool = False):
    """σ (and σ_v) of concrete weights: :func:`laplacian_modes` then :func:`modal_sigmas`.

    Examples
    --------
    >>> import numpy as np, riskdesign as rd
    >>> w = rd.topologies.communication_range(6, 2)
    >>> s, sv = design_sigmas(np.asarray(w, float), 1.5, 0.1, 2.0, method="lyapunov", velocity=True)
    >>> bool(np.allclose(sv, rd.velocity_sigma(w, g=1.5, tau=0.1, beta=2.0), rtol=1e-12))
    True
    """
    w = np.asarray(w, dtype=np.float64)
    if np.isnan(w).any():
        nan = np.full(w.shape[0] - 1, np.nan)
        return nan, nan.copy() if velocity else None
    return modal_sigmas(*laplacian_modes(w), g, beta, tau, method=method, velocity=velocity)
