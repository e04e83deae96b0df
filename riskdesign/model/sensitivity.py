r"""Exact sensitivities of the gap standard deviations to every link weight and to β.

The design layer needs, at every iterate, σ_i (Theorem 2) *and* its full
Jacobian with respect to the weights of the allowed links and to β, plus the
effective resistance Ξ and a smooth bound on the largest eigenvalue.  All of
them come from **one** eigendecomposition of the Laplacian.

Notation: :math:`L = \sum_e k_e b_e b_e^T` over the links e = (a, b),
:math:`b_e = e_a - e_b`; :math:`L = Q\,\mathrm{diag}(\lambda)\,Q^T` with the
consensus mode :math:`q_1 = \mathbb 1/\sqrt n` removed (modes j = 2..n);
:math:`U_{ij} = (e_{i+1} - e_i)^T q_j` (gap i, mode j) and
:math:`V_{ej} = b_e^T q_j` (link e, mode j);
:math:`\varphi_j = \varphi(\lambda_j) = \tau^3 f(\lambda_j\tau, \beta\tau)/(2\pi)`
(:func:`riskdesign.mode_variance`).  Then

.. math::

    \sigma_i^2 = g^2 \sum_j U_{ij}^2 \varphi_j, \qquad
    \frac{\partial \sigma_i^2}{\partial k_e}
        = g^2 \sum_{j,l} \Phi_{jl}\, U_{ij}U_{il}\, V_{ej}V_{el}, \qquad
    \frac{\partial \sigma_i^2}{\partial \beta} = g^2 \sum_j U_{ij}^2 \partial_\beta\varphi_j,

where :math:`\Phi` is the Daleckii–Krein matrix of first divided differences
of φ at the eigenvalues (:func:`riskdesign.model.spectral.divided_differences`;
the derivative :math:`\varphi'(\lambda_j)` on equal eigenvalues), so the
Jacobian is exact at repeated eigenvalues (the complete graph).  Because
:math:`V_{ej}U_{ij} = (Q_{a j} - Q_{b j})U_{ij}`, the double sum is
:math:`(P_i[a] - P_i[b])\,\Phi\,(P_i[a] - P_i[b])^T` with
:math:`P_i = Q\,\mathrm{diag}(U_i)`: one :math:`n\times n` product per gap
instead of one per (gap, link), i.e. :math:`O(n^4 + m n^2)` for the whole
Jacobian (m links), computed in chunks of gaps to bound memory.

Also here: :math:`\Xi = n\sum_j 1/\lambda_j` with
:math:`\partial\Xi/\partial k_e = -n\sum_j V_{ej}^2/\lambda_j^2`, and the
log-sum-exp bound :math:`\Lambda_T = T\log\sum_j e^{\lambda_j/T}\ \ge \lambda_{max}`
(at most :math:`T\log(n-1)` above it) with gradient
:math:`\sum_j w_j V_{ej}^2`, :math:`w = \mathrm{softmax}(\lambda/T)`: a
symmetric spectral function, hence smooth even where the top eigenvalue is
repeated, unlike :math:`\lambda_{max}` itself.

Everything assumes a connected graph inside the stability region S (the
design iterates); use :func:`riskdesign.sigma` for checked, ``inf``-masked
values.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._config import ensure_float64
from ..kernel.core import DEFAULT_METHOD, raw_function
from .graph import unchecked_laplacian
from .spectral import divided_differences

__all__ = ["Modes", "modes", "mode_values", "mode_functions", "gap_sigma", "gap_sigma_from", "gap_sigma_derivatives",
           "gap_sigma_jacobian",
           "effective_resistance_and_gradient", "lambda_max_bound", "sigma_jacobian", "mode_functions2",
           "second_divided_differences", "lagrangian_hessian"]

# gaps per chunk of the Jacobian: bounds the (chunk, n, n) temporaries to ~ 32 MB
_CHUNK_FLOATS = 4_000_000


class Modes(NamedTuple):
    """Non-consensus Laplacian modes of a weighted graph on given links."""

    lam: jax.Array  # (n-1,) eigenvalues λ_2..λ_n, ascending
    q: jax.Array    # (n, n-1) eigenvectors
    u: jax.Array    # (n-1, n-1) U[i, j] = (e_{i+1} - e_i)^T q_j
    v: jax.Array    # (m, n-1)  V[e, j] = b_e^T q_j


def modes(k, rows, cols, n: int) -> Modes:
    """Eigendecomposition of the Laplacian with link weights ``k`` on links ``(rows, cols)``.

    The consensus mode is moved to eigenvalue :math:`-s`, :math:`s = \\mathrm{tr}L/(n-1)`,
    before ``eigh`` (as in :func:`riskdesign.model.spectral.laplacian_function`),
    so it is separated from λ_2 however small λ_2 is.

    Examples
    --------
    >>> import numpy as np
    >>> from riskdesign.model.sensitivity import modes
    >>> m = modes(np.ones(2), np.array([0, 1]), np.array([1, 2]), 3)   # path 1-2-3
    >>> np.round(m.lam, 12).tolist()
    [1.0, 3.0]
    """
    k = jnp.asarray(k, dtype=jnp.float64)
    w = jnp.zeros((n, n), dtype=jnp.float64).at[rows, cols].set(k)
    lap = unchecked_laplacian(w + w.T)
    shift = jax.lax.stop_gradient(jnp.maximum(jnp.trace(lap) / (n - 1), 1e-300))
    mu, q = jnp.linalg.eigh(lap - shift / n)
    q = q[:, 1:]
    return Modes(lam=mu[1:], q=q, u=q[1:, :] - q[:-1, :], v=q[rows, :] - q[cols, :])


#: the two mode kernels: position variance τ³ f/(2π) (Lemma 1) and velocity variance τ f_v/(2π)
KINDS = ("position", "velocity")


def _kernel(kind: str, method: str):
    """(raw kernel of (s1, s2), power p of τ in φ = τ^p raw/(2π))."""
    if kind == "position":
        return raw_function(method), 3
    from ..kernel.velocity import raw_velocity_function

    return raw_velocity_function("quadrature" if method == "quadrature" else "lyapunov"), 1


def _delay_free(lam, beta, kind):
    """φ and its derivatives up to order two at τ = 0, in closed form."""
    if kind == "position":
        phi = 1.0 / (2.0 * lam**2 * beta)
        return (phi, -2.0 * phi / lam, -phi / beta, 6.0 * phi / lam**2, 2.0 * phi / (lam * beta),
                2.0 * phi / beta**2)
    phi = 1.0 / (2.0 * lam)      # a mode's velocity variance without delay does not depend on β
    zero = jnp.zeros_like(lam)
    return phi, -phi / lam, zero, 2.0 * phi / lam**2, zero, zero


def mode_functions(lam, beta, tau, *, method: str = DEFAULT_METHOD, delayed: bool | None = None,
                   kind: str = "position"):
    r"""φ(λ_j), ∂φ/∂λ and ∂φ/∂β for the modes (inside S, no masking).

    ``kind="position"``: :math:`\varphi = \tau^3 f(\lambda\tau, \beta\tau)/(2\pi)`;
    ``kind="velocity"``: :math:`\varphi = \tau f_v(\lambda\tau, \beta\tau)/(2\pi)`.
    ``delayed=False`` (default: ``tau != 0`` for a concrete ``tau``) selects the
    delay-free closed forms; pass it explicitly when ``tau`` is traced.
    """
    if delayed is None:
        delayed = float(tau) != 0.0
    if not delayed:
        return _delay_free(lam, beta, kind)[:3]
    raw, power = _kernel(kind, method)
    scale = tau**power / (2.0 * jnp.pi)
    s1, s2 = lam * tau, jnp.broadcast_to(beta * tau, lam.shape)
    if method == "lyapunov":
        value, d1, d2 = _complex_step(raw, s1, s2)
    else:
        value, d1 = jax.jvp(raw, (s1, s2), (jnp.ones_like(s1), jnp.zeros_like(s2)))
        _, d2 = jax.jvp(raw, (s1, s2), (jnp.zeros_like(s1), jnp.ones_like(s2)))
    return scale * value, scale * tau * d1, scale * tau * d2


#: imaginary step of the complex-step derivatives: its O(h²) error is far below double rounding
_COMPLEX_STEP = 1e-20


def _complex_step(raw, s1, s2):
    r"""raw(s1, s2) and its two partial derivatives by the complex step, in *one* evaluation of ``raw``.

    The Lyapunov kernels (:mod:`riskdesign.kernel._lyapunov`,
    :func:`riskdesign.kernel.velocity.f_v_lyapunov_raw`) are sums, products
    and quotients of their arguments: analytic, so
    :math:`\partial_x f = \mathrm{Im}\,f(x + ih)/h + O(h^2)` with no
    subtractive cancellation (Squire & Trapp, SIAM Rev. 40, 1998) — the same
    numbers as forward-mode differentiation, to rounding.  Evaluating
    ``raw`` once on the complex points (s1 + ih, s2) and (s1, s2 + ih) keeps
    the compiled program a quarter of the size of two ``jax.jvp`` passes
    through the kernel's unrolled 28-term Taylor series (seconds less
    compilation for every design problem).
    """
    h = _COMPLEX_STEP
    s1, s2 = jnp.broadcast_arrays(s1, s2)
    out = raw(jnp.stack([s1 + 1j * h, s1.astype(jnp.complex128)]), jnp.stack([s2.astype(jnp.complex128), s2 + 1j * h]))
    return out[0].real, out[0].imag / h, out[1].imag / h


def mode_values(lam, beta, tau, *, method: str = DEFAULT_METHOD, delayed: bool = True, kind: str = "position"):
    """φ(λ_j) only (inside S, no masking): the cheap part of :func:`mode_functions`."""
    if not delayed:
        return _delay_free(lam, beta, kind)[0]
    raw, power = _kernel(kind, method)
    return tau**power * raw(lam * tau, beta * tau) / (2.0 * jnp.pi)


def gap_sigma(md: Modes, g, beta, tau, *, method: str = DEFAULT_METHOD, delayed: bool | None = None):
    """σ_i of the n-1 gaps (Theorem 2) from precomputed modes."""
    phi, _, _ = mode_functions(md.lam, beta, tau, method=method, delayed=delayed)
    return gap_sigma_from(md, phi, g)


def _map_chunks(fn, x, size: int):
    """``fn`` on row chunks of ``x`` (lax.map over full chunks, then the remainder)."""
    n = x.shape[0]
    if size >= n:
        return fn(x)   # one chunk: no loop in the compiled program
    full = (n // size) * size
    parts = []
    if full:
        out = jax.lax.map(fn, x[:full].reshape(n // size, size, *x.shape[1:]))
        parts.append(out.reshape(full, *out.shape[2:]))
    if full < n:
        parts.append(fn(x[full:]))
    return parts[0] if len(parts) == 1 else jnp.concatenate(parts, axis=0)


def gap_sigma_from(md: Modes, phi, g):
    """σ_i from the modes and the mode variances φ_j (no masking)."""
    return jnp.abs(g) * jnp.sqrt(jnp.maximum(md.u**2 @ phi, 1e-300))


def gap_sigma_derivatives(md: Modes, rows, cols, g, sigma, phi, dphi_dlam, dphi_dbeta):
    r"""∂σ/∂k (n-1, m) and ∂σ/∂β (n-1,) from σ and the mode functions (see module notes).

    ``rows, cols`` are the links of ``md`` (integer arrays, may be traced).
    """
    big_phi = divided_differences(md.lam, phi, dphi_dlam)
    n_gaps, n_modes = md.u.shape
    n = md.q.shape[0]
    a_idx, b_idx = jnp.asarray(rows), jnp.asarray(cols)
    # many links (m > n²/10): form M_i = R_i P_i^T with one more matmul and read its entries;
    # few links: gather the rows of R_i and P_i the links need (O(m n) instead of O(n³))
    dense = a_idx.size * 10 > n * n

    def chunk_forms(u_chunk):
        p = md.q[None, :, :] * u_chunk[:, None, :]               # P_i = Q diag(U_i)
        r = p @ big_phi                                          # R_i = P_i Φ
        if dense:
            m_i = r @ jnp.swapaxes(p, 1, 2)                      # M_i = P_i Φ P_i^T
            diag = jnp.diagonal(m_i, axis1=1, axis2=2)
            cross = m_i[:, a_idx, b_idx]
        else:
            diag = jnp.sum(r * p, axis=2)                        # R_i[a] · P_i[a]
            cross = jnp.sum(r[:, a_idx, :] * p[:, b_idx, :], axis=2)
        return diag[:, a_idx] + diag[:, b_idx] - 2.0 * cross

    per_gap = (4 * n * n) if dense else (3 * n * n_modes + a_idx.size * n_modes)
    size = max(1, min(n_gaps, _CHUNK_FLOATS // max(1, per_gap)))
    forms = _map_chunks(chunk_forms, md.u, size)
    half = g**2 / (2.0 * sigma)
    return half[:, None] * forms, half * (md.u**2 @ dphi_dbeta)


def gap_sigma_directional(md: Modes, rows, cols, direction, g, sigma, phi, dphi_dlam):
    r"""∂σ/∂t (n-1,) along the link-weight direction ``direction`` (m,): :math:`k = k_0 + t\,d`, in O(n³).

    Daleckii–Krein along one direction: with :math:`\hat L = Q^T L(d) Q`
    (``L(d)`` the Laplacian of the direction's weights) and Φ the divided
    differences of φ,
    :math:`\partial\sigma_i^2/\partial t = g^2 \sum_{jl} u_{ij}u_{il}\Phi_{jl}\hat L_{jl}`.
    Equal to ``gap_sigma_derivatives(...)[0] @ direction`` (which costs
    O(n² m) per gap, O(n⁴) in all) — what a one-gain design needs.
    """
    big_phi = divided_differences(md.lam, phi, dphi_dlam)
    lap_hat = (md.v * jnp.asarray(direction)[:, None]).T @ md.v        # Σ_e d_e v_e v_eᵀ = Qᵀ L(d) Q
    forms = jnp.sum((md.u @ (big_phi * lap_hat)) * md.u, axis=1)
    return g**2 / (2.0 * sigma) * forms


def gap_sigma_jacobian(md: Modes, rows, cols, g, beta, tau, *, method: str = DEFAULT_METHOD,
                       delayed: bool | None = None):
    r"""σ (n-1,), ∂σ/∂k (n-1, m) and ∂σ/∂β (n-1,) from precomputed modes (see module notes)."""
    phi, dphi_dlam, dphi_dbeta = mode_functions(md.lam, beta, tau, method=method, delayed=delayed)
    sigma = gap_sigma_from(md, phi, g)
    d_k, d_beta = gap_sigma_derivatives(md, rows, cols, g, sigma, phi, dphi_dlam, dphi_dbeta)
    return sigma, d_k, d_beta


def effective_resistance_and_gradient(md: Modes):
    r""":math:`\Xi = n\sum_j 1/\lambda_j` and :math:`\partial\Xi/\partial k_e` (label ``eq: graphr``)."""
    n = md.q.shape[0]
    inv = 1.0 / md.lam
    return n * jnp.sum(inv), -n * (md.v**2 @ inv**2)


def lambda_max_bound(md: Modes, temperature):
    r"""Smooth upper bound :math:`T\log\sum_j e^{\lambda_j/T} \ge \lambda_{max}` and its gradient in k."""
    top = jax.lax.stop_gradient(jnp.max(md.lam))
    z = (md.lam - top) / temperature
    value = top + temperature * jax.scipy.special.logsumexp(z)
    weights = jax.nn.softmax(z)
    return value, md.v**2 @ weights


def sigma_jacobian(weights, *, g, tau, beta, method: str = DEFAULT_METHOD):
    r"""σ_i and its exact Jacobian with respect to every link weight and β.

    Parameters
    ----------
    weights : array_like (n, n)
        Symmetric link weights of a connected graph inside S (validated).
    g, tau, beta : float, keyword-only
        Noise, delay and gain.
    method : str, keyword-only
        Method for f.

    Returns
    -------
    sigma : numpy.ndarray (n-1,)
    d_weights : numpy.ndarray (n-1, n, n)
        :math:`\partial\sigma_i/\partial k_{ab}` for the link (a, b) (both
        entries move together), stored symmetrically; zero off the links.
    d_beta : numpy.ndarray (n-1,)

    Examples
    --------
    >>> import numpy as np, riskdesign as rd
    >>> from riskdesign.model.sensitivity import sigma_jacobian
    >>> s, dw, db = sigma_jacobian(rd.topologies.path(4, 2.0), g=1.0, tau=0.1, beta=1.0)
    >>> bool(np.allclose(dw, dw.transpose(0, 2, 1))), float(dw[0, 0, 2]), dw.shape   # zero off the links
    (True, 0.0, (3, 4, 4))

    Notes
    -----
    Theorem 2 (label ``cor: main1``) differentiated with the Daleckii–Krein
    formula; see the module notes for the :math:`O(n^4)` evaluation.
    """
    from .covariance import sigma as checked_sigma  # validation and the S check

    ensure_float64()
    s = np.asarray(checked_sigma(weights, g=g, tau=tau, beta=beta, method=method))
    w = np.asarray(weights, dtype=np.float64)
    n = w.shape[0]
    if not np.all(np.isfinite(s)):
        return s, np.zeros((n - 1, n, n)), np.zeros(n - 1)
    rows, cols = np.nonzero(np.triu(w, 1))
    md = modes(w[rows, cols], rows, cols, n)
    sig, dk, db = gap_sigma_jacobian(md, rows, cols, float(g), float(beta), float(tau), method=method)
    dw = np.zeros((n - 1, n, n))
    dw[:, rows, cols] = np.asarray(dk)
    dw[:, cols, rows] = np.asarray(dk)
    return np.asarray(sig), dw, np.asarray(db)


# --------------------------------------------------------------------------- second order
# relative step of the central differences that give the kernel's second derivatives
_CURVATURE_STEP = 1e-4
# up to this many entries of V_ek V_ej (m (n-1)^2) the Hessian's link block is one einsum, beyond it a scan over k
_EINSUM_FLOATS = 2_000_000


def mode_functions2(lam, beta, tau, *, method: str = DEFAULT_METHOD, delayed: bool = True, kind: str = "position"):
    r"""φ and its partial derivatives up to order two in (λ, β).

    Returns ``(φ, φ_λ, φ_β, φ_λλ, φ_λβ, φ_ββ)`` (each shaped like ``lam``).
    The first derivatives are exact (forward mode through the kernel); the
    second derivatives are central differences of them with relative step
    1e-4 (relative error ~1e-8, ample for Newton steps — they never enter
    a gradient or the optimality test) because nested forward mode through
    the 28-term Taylor series of the Lyapunov kernel costs seconds of
    compilation.  At τ = 0 everything is in closed form.
    """
    if not delayed:
        return _delay_free(lam, beta, kind)
    h = _CURVATURE_STEP
    n = lam.shape[0]
    beta = jnp.broadcast_to(beta, lam.shape)
    one = jnp.ones_like(lam)
    # one batched evaluation at (λ, β), (λ(1±h), β) and (λ, β(1±h))
    lam_all = jnp.concatenate([lam, lam * (1 + h), lam * (1 - h), lam, lam])
    beta_all = jnp.concatenate([beta, beta, beta, beta * (1 + h), beta * (1 - h)])
    phi, d_lam, d_beta = mode_functions(lam_all, beta_all, tau, method=method, delayed=True, kind=kind)
    part = [slice(i * n, (i + 1) * n) for i in range(5)]
    dl, db = lam * h * one, beta * h
    d_ll = (d_lam[part[1]] - d_lam[part[2]]) / (2 * dl)
    d_lb = 0.5 * ((d_beta[part[1]] - d_beta[part[2]]) / (2 * dl) + (d_lam[part[3]] - d_lam[part[4]]) / (2 * db))
    d_bb = (d_beta[part[3]] - d_beta[part[4]]) / (2 * db)
    return phi[part[0]], d_lam[part[0]], d_beta[part[0]], d_ll, d_lb, d_bb


def second_divided_differences(lam, values, d1, d2, *, rtol: float = 1e-6):
    r"""The tensor :math:`\varphi^{[2]}_{jkl} = \varphi[\lambda_j, \lambda_k, \lambda_l]` of second divided differences.

    :math:`\varphi[a,b,c] = (\varphi[a,b] - \varphi[b,c])/(a - c)`; where
    :math:`\lambda_j \approx \lambda_l` the limit :math:`\partial_a\varphi[a, b]`
    is used (:math:`(\varphi'(a) - \varphi[a,b])/(a-b)`, or :math:`\varphi''(a)/2`
    when all three are close), symmetrised.  ``values, d1, d2`` are φ, φ', φ''.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> from riskdesign.model.sensitivity import second_divided_differences
    >>> lam = jnp.array([1.0, 1.0, 2.0])     # x^3: second divided differences are sums
    >>> t = second_divided_differences(lam, lam**3, 3 * lam**2, 6 * lam)
    >>> [round(float(t[i]), 10) for i in [(0, 1, 0), (0, 2, 1), (2, 2, 2)]]
    [3.0, 4.0, 6.0]
    """
    first = divided_differences(lam, values, d1, rtol=rtol)
    gap = lam[:, None] - lam[None, :]
    scale = jnp.maximum(jnp.abs(lam[:, None]), jnp.abs(lam[None, :]))
    close = jnp.abs(gap) <= rtol * scale
    # ∂_a φ[a, b] at a = λ_j, b = λ_k: the limit of φ[j, k, l] as λ_l → λ_j
    slope = jnp.where(close, 0.25 * (d2[:, None] + d2[None, :]),
                      (d1[:, None] - first) / jnp.where(close, 1.0, gap))
    # quotient[j, k, l] = (φ[j,k] − φ[k,l]) / (λ_j − λ_l)
    quotient = (first[:, :, None] - first[:, :, None].transpose(2, 1, 0)) / jnp.where(close, 1.0, gap)[:, None, :]
    limit = 0.5 * (slope[:, :, None] + slope[:, :, None].transpose(2, 1, 0))
    return jnp.where(close[:, None, :], limit, quotient)


def _link_block_by_vertices(md: Modes, rows, cols, coeff):
    r"""The link block :math:`\sum_{jkl} C_{jkl} V_{ej}V_{ek}V_{fk}V_{fl}` through vertex space.

    With :math:`V = B^TQ` (B the incidence matrix), the k-th term is
    :math:`V_{ek}V_{fk}\,(B^T M_k B)_{ef}`, :math:`M_k = Q C_{:,k,:} Q^T`
    (n × n), and :math:`B^T M B` is four gathers of M, no product: per mode
    :math:`2n^3` flops and O(m²) memory operations instead of the
    :math:`mn^2 + m^2n` of contracting in mode space (n = 300, range 3,
    m = 894: 1.9e11 → 3.2e10 flops per Hessian).
    """
    q, v = md.q, md.v

    def accumulate(h, xs):
        v_k, c_k = xs
        m_k = q @ c_k @ q.T
        right = (m_k[:, rows] - m_k[:, cols]) * v_k[None, :]       # M_k B D_k, (n, m)
        return h + (right[rows, :] - right[cols, :]) * v_k[:, None], None

    h, _ = jax.lax.scan(accumulate, jnp.zeros((v.shape[0],) * 2), (v.T, jnp.swapaxes(coeff, 0, 1)))
    return h


def lagrangian_hessian(md: Modes, rows, cols, g, sigma, dsig_dk, dsig_dbeta, kernel2, psi_sigma, *,
                       psi_xi=None, psi_lam=None, lse_temperature=None, dlam_dk=None):
    r"""Exact second derivatives, over (k, β), of :math:`\sum_i\psi_i\sigma_i + \psi_\Xi\Xi + \psi_\Lambda\Lambda_T`.

    Parameters
    ----------
    md : Modes
    rows, cols : int arrays (m,)
        The links' end vertices (as given to :func:`modes`).
    g : float
    sigma, dsig_dk, dsig_dbeta : arrays
        σ and its Jacobian (:func:`gap_sigma_derivatives`).
    kernel2 : tuple
        :func:`mode_functions2` at the modes.
    psi_sigma : array (n-1,)
        Weights ψ_i of the σ_i.
    psi_xi, psi_lam : float, optional
        Weights of Ξ and of the smooth bound Λ_T (temperature ``lse_temperature``,
        gradient ``dlam_dk``) when they enter.

    Returns
    -------
    jax.Array (m+1, m+1)
        Rows/columns: the m links, then β.

    Notes
    -----
    With :math:`s_i = \sigma_i^2`, :math:`\nabla^2\sigma_i = \nabla^2 s_i/(2\sigma_i) -
    \nabla\sigma_i\nabla\sigma_i^T/\sigma_i`, and by the second-order
    Daleckii–Krein formula, with :math:`A = \sum_i \frac{\psi_i}{2\sigma_i}U_iU_i^T`,

    .. math::

        \sum_i\frac{\psi_i}{2\sigma_i}\frac{\partial^2 s_i}{\partial k_e\partial k_f}
        = 2g^2\sum_{jkl}A_{jl}\,\varphi^{[2]}_{jkl}\,V_{ej}V_{ek}V_{fk}V_{fl},

    (:func:`second_divided_differences`); the trace functions Ξ and
    :math:`G = \sum_j e^{\lambda_j/T}` contribute
    :math:`\sum_{jl}\Gamma_{jl}V_{ej}V_{fj}V_{el}V_{fl}` with Γ the divided
    differences of their derivative.  Cost :math:`O(n(mn^2 + m^2 n))` for small problems (two
    contractions in mode space), :math:`O(n^4 + nm^2)` for large ones (through vertex space,
    :func:`_link_block_by_vertices`).
    """
    lam, v, u = md.lam, md.v, md.u
    n_modes = lam.shape[0]
    n = md.q.shape[0]
    phi, phl, phb, phll, phlb, phbb = kernel2
    omega = psi_sigma / (2.0 * sigma)
    a = (u.T * omega) @ u
    coeff = 2.0 * g**2 * a[:, None, :] * second_divided_differences(lam, phi, phl, phll)   # [j, k, l]
    gamma = jnp.zeros((n_modes, n_modes))
    if psi_xi is not None:
        gamma = gamma + psi_xi * divided_differences(lam, -n / lam**2, 2.0 * n / lam**3)
    if psi_lam is not None:
        top = jax.lax.stop_gradient(jnp.max(lam))
        gv = jnp.exp((lam - top) / lse_temperature)
        total = jnp.sum(gv)
        gamma = gamma + psi_lam * (lse_temperature / total) * divided_differences(
            lam, gv / lse_temperature, gv / lse_temperature**2)
    coeff = coeff + jnp.eye(n_modes)[:, None, :] * gamma[None, :, :]

    m = v.shape[0]
    if m * n_modes * n_modes <= _EINSUM_FLOATS:
        # small problems: two contractions, no loop in the compiled program (less to compile)
        x = v[:, :, None] * v[:, None, :]                                # x[e, k, j] = V_ek V_ej
        h_kk = jnp.einsum("ekl,fkl->ef", jnp.einsum("ekj,jkl->ekl", x, coeff), x)
    else:
        h_kk = _link_block_by_vertices(md, rows, cols, coeff)
    phi_beta = divided_differences(lam, phb, phlb)
    h_kb = g**2 * jnp.sum((v @ (a * phi_beta)) * v, axis=1)
    h_bb = g**2 * jnp.sum(jnp.diagonal(a) * phbb)
    dsig = jnp.concatenate([dsig_dk, dsig_dbeta[:, None]], axis=1)      # (n-1, m+1)
    h = jnp.block([[h_kk, h_kb[:, None]], [h_kb[None, :], h_bb[None, None]]])
    h = h - (dsig.T * (psi_sigma / sigma)) @ dsig
    if psi_lam is not None:
        dl = jnp.concatenate([dlam_dk, jnp.zeros(1)])
        h = h - psi_lam * jnp.outer(dl, dl) / lse_temperature
    return h
