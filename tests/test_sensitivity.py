"""Exact sensitivities of σ (riskdesign.model.sensitivity) against finite differences and closed forms.

The structured Jacobian (one eigendecomposition, Daleckii–Krein) and the
second-order Lagrangian Hessian are checked against central finite
differences of the public, independently tested ``rd.sigma`` — including
graphs with repeated eigenvalues (the complete graph, a cycle), where
differentiating ``eigh`` directly fails.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import riskdesign as rd
from riskdesign.model import sensitivity as S

G, TAU, BETA = 1.5, 0.1, 2.0


def _fd_jacobian(w, beta, tau, step=1e-6):
    """Central differences of the public rd.sigma along every link weight and β."""
    rows, cols = np.nonzero(np.triu(w, 1))
    out = np.zeros((w.shape[0] - 1, rows.size + 1))
    for e, (i, j) in enumerate(zip(rows, cols)):
        d = np.zeros_like(w)
        d[i, j] = d[j, i] = step * w[i, j]
        out[:, e] = (np.asarray(rd.sigma(w + d, g=G, tau=tau, beta=beta))
                     - np.asarray(rd.sigma(w - d, g=G, tau=tau, beta=beta))) / (2 * step * w[i, j])
    h = step * beta
    out[:, -1] = (np.asarray(rd.sigma(w, g=G, tau=tau, beta=beta + h))
                  - np.asarray(rd.sigma(w, g=G, tau=tau, beta=beta - h))) / (2 * h)
    return out, rows, cols


GRAPHS = {
    "random": lambda: np.asarray(rd.topologies.random_connected(7, p=0.5, seed=3)),
    "complete (6-fold eigenvalue)": lambda: np.asarray(rd.topologies.complete(7, 1.111 / 0.7)),
    "cycle (double eigenvalues)": lambda: np.asarray(rd.topologies.p_cycle(8, 1, 2.0)),
    "path": lambda: np.asarray(rd.topologies.path(6, 3.0)),
}


@pytest.mark.parametrize("tau", [TAU, 0.0])
@pytest.mark.parametrize("name", list(GRAPHS))
def test_sigma_jacobian_matches_finite_differences(name, tau):
    w = GRAPHS[name]()
    sig, dw, db = S.sigma_jacobian(w, g=G, tau=tau, beta=BETA)
    fd, rows, cols = _fd_jacobian(w, BETA, tau)
    assert np.allclose(sig, np.asarray(rd.sigma(w, g=G, tau=tau, beta=BETA)), rtol=1e-14, atol=0)
    exact = np.concatenate([dw[:, rows, cols], db[:, None]], axis=1)
    assert np.max(np.abs(exact - fd)) <= 1e-7 * np.max(np.abs(fd))


@pytest.mark.parametrize("tau", [TAU, 0.0])
@pytest.mark.parametrize("name", list(GRAPHS))
def test_directional_derivative_matches_finite_differences_along_the_direction(name, tau):
    """One-gain designs: dσ/dt along k = k0 + t d (O(n³)) against central differences of the public rd.sigma."""
    w = GRAPHS[name]()
    rows, cols = np.nonzero(np.triu(w, 1))
    direction = np.random.default_rng(4).uniform(0.2, 1.0, rows.size) * w[rows, cols]  # not along w itself
    md = S.modes(w[rows, cols], rows, cols, w.shape[0])
    phi, dphi_dlam, _ = S.mode_functions(md.lam, BETA, tau, delayed=tau > 0)
    sigma = S.gap_sigma_from(md, phi, G)
    exact = np.asarray(S.gap_sigma_directional(md, rows, cols, direction, G, sigma, phi, dphi_dlam))
    d = np.zeros_like(w)
    d[rows, cols] = direction
    d = d + d.T
    h = 1e-6
    fd = (np.asarray(rd.sigma(w + h * d, g=G, tau=tau, beta=BETA))
          - np.asarray(rd.sigma(w - h * d, g=G, tau=tau, beta=BETA))) / (2 * h)
    assert np.max(np.abs(exact - fd)) <= 1e-7 * np.max(np.abs(fd))


def test_jacobian_is_zero_off_the_links_and_inf_outside_s():
    w = np.asarray(rd.topologies.path(5, 2.0))
    _, dw, _ = S.sigma_jacobian(w, g=G, tau=TAU, beta=BETA)
    assert np.all(dw[:, w == 0] == 0)
    sig, dw, db = S.sigma_jacobian(w * 20, g=G, tau=TAU, beta=BETA)     # λτ beyond π/2
    assert np.all(np.isinf(sig)) and not dw.any() and not db.any()


def test_jit_equals_eager():
    w = GRAPHS["random"]()
    rows, cols = np.nonzero(np.triu(w, 1))
    k = jnp.asarray(w[rows, cols])

    def full(k, beta):
        md = S.modes(k, rows, cols, w.shape[0])
        return S.gap_sigma_jacobian(md, rows, cols, G, beta, TAU, delayed=True)

    eager = full(k, BETA)
    jitted = jax.jit(full)(k, BETA)
    for a, b in zip(eager, jitted):
        assert np.allclose(np.asarray(a), np.asarray(b), rtol=1e-13, atol=1e-15)


def test_second_divided_differences_closed_forms():
    # for x^3 the second divided difference is x_j + x_k + x_l (exact at repeated points too)
    lam = jnp.array([0.5, 0.5, 1.0, 2.0, 2.0 + 1e-9])
    t = np.asarray(S.second_divided_differences(lam, lam**3, 3 * lam**2, 6 * lam))
    expect = np.asarray(lam)[:, None, None] + np.asarray(lam)[None, :, None] + np.asarray(lam)[None, None, :]
    assert np.allclose(t, expect, rtol=1e-6)
    # for 1/x: φ[a, b, c] = 1/(abc)
    lam = jnp.array([0.3, 1.0, 1.0, 2.5])
    t = np.asarray(S.second_divided_differences(lam, 1 / lam, -1 / lam**2, 2 / lam**3))
    a = np.asarray(lam)
    assert np.allclose(t, 1 / (a[:, None, None] * a[None, :, None] * a[None, None, :]), rtol=1e-9)


def test_kernel_second_derivatives_match_nested_autodiff():
    lam = jnp.linspace(2.0, 11.0, 6)
    got = S.mode_functions2(lam, BETA, TAU, delayed=True)
    phi = lambda l, b: S.mode_values(l, b, TAU, delayed=True)   # noqa: E731
    ref_ll = jax.vmap(jax.grad(jax.grad(phi, 0), 0), (0, None))(lam, BETA)
    ref_lb = jax.vmap(jax.grad(jax.grad(phi, 0), 1), (0, None))(lam, BETA)
    ref_bb = jax.vmap(jax.grad(jax.grad(phi, 1), 1), (0, None))(lam, BETA)
    for value, ref in ((got[3], ref_ll), (got[4], ref_lb), (got[5], ref_bb)):
        assert np.allclose(np.asarray(value), np.asarray(ref), rtol=1e-7)


@pytest.mark.parametrize("route", ["mode space", "vertex space"])
@pytest.mark.parametrize("name", ["random", "complete (6-fold eigenvalue)"])
def test_lagrangian_hessian_matches_finite_differences_of_the_gradient(name, route, monkeypatch):
    """Both routes of the link block (small problems: mode space; large: vertex space) against central
    differences of the exact gradient."""
    if route == "vertex space":
        monkeypatch.setattr(S, "_EINSUM_FLOATS", 0)
    w = GRAPHS[name]()
    n = w.shape[0]
    rows, cols = np.nonzero(np.triu(w, 1))
    m = rows.size
    rng = np.random.default_rng(0)
    psi = jnp.asarray(rng.uniform(0.5, 1.5, n - 1))
    temp = 0.05

    def gradient(x):
        k, beta = x[:m], x[m]
        md = S.modes(k, rows, cols, n)
        _, dk, db = S.gap_sigma_jacobian(md, rows, cols, G, beta, TAU, delayed=True)
        _, dxi = S.effective_resistance_and_gradient(md)
        _, dlb = S.lambda_max_bound(md, temp)
        return jnp.concatenate([psi @ dk + 0.3 * dxi + 0.7 * dlb, jnp.array([psi @ db])])

    gradient = jax.jit(gradient)   # 2 (m + 1) evaluations for the differences: compile once
    x0 = jnp.concatenate([jnp.asarray(w[rows, cols]), jnp.array([BETA])])
    step = 1e-5
    fd = np.stack([(np.asarray(gradient(x0 + step * e)) - np.asarray(gradient(x0 - step * e))) / (2 * step)
                   for e in np.eye(m + 1)], axis=1)
    md = S.modes(x0[:m], rows, cols, n)
    kernel = S.mode_functions2(md.lam, BETA, TAU, delayed=True)
    sig, dk, db = S.gap_sigma_jacobian(md, rows, cols, G, BETA, TAU, delayed=True)
    _, dlb = S.lambda_max_bound(md, temp)
    h = np.asarray(S.lagrangian_hessian(md, rows, cols, G, sig, dk, db, kernel, psi, psi_xi=0.3, psi_lam=0.7,
                                        lse_temperature=temp, dlam_dk=dlb))
    assert np.max(np.abs(h - h.T)) < 1e-12 * np.max(np.abs(h))
    assert np.max(np.abs(h - fd)) <= 3e-7 * np.max(np.abs(fd))


def test_lambda_max_bound_is_an_upper_bound_within_t_log_n():
    w = GRAPHS["random"]()
    rows, cols = np.nonzero(np.triu(w, 1))
    md = S.modes(jnp.asarray(w[rows, cols]), rows, cols, w.shape[0])
    lam_max = float(np.linalg.eigvalsh(np.diag(w.sum(1)) - w)[-1])
    for temp in (1e-3, 0.1, 1.0):
        value = float(S.lambda_max_bound(md, temp)[0])
        assert lam_max <= value <= lam_max + temp * np.log(w.shape[0] - 1) + 1e-12


def test_effective_resistance_and_gradient_against_the_public_function():
    w = GRAPHS["cycle (double eigenvalues)"]()
    rows, cols = np.nonzero(np.triu(w, 1))
    md = S.modes(jnp.asarray(w[rows, cols]), rows, cols, w.shape[0])
    xi, grad = S.effective_resistance_and_gradient(md)
    assert float(xi) == pytest.approx(float(rd.effective_resistance(w)), rel=1e-13)
    e = np.zeros_like(w)
    e[rows[0], cols[0]] = e[cols[0], rows[0]] = 1e-6
    fd = (float(rd.effective_resistance(w + e)) - float(rd.effective_resistance(w - e))) / 2e-6
    assert float(grad[0]) == pytest.approx(fd, rel=1e-7)


def test_lagrangian_hessian_of_the_smooth_lambda_max_bound_at_large_lambda_over_temperature():
    """Λ_T = T log Σ exp(λ_j / T) with λ_max / T ≈ 1e4 (exp would overflow without the max shift): its link
    Hessian against central differences of its exact gradient (lambda_max_bound)."""
    w = GRAPHS["random"]() * 100.0
    n = w.shape[0]
    rows, cols = np.nonzero(np.triu(w, 1))
    m = rows.size
    temp = 0.05

    def gradient(k):
        return S.lambda_max_bound(S.modes(k, rows, cols, n), temp)[1]

    gradient = jax.jit(gradient)
    k0 = jnp.asarray(w[rows, cols])
    step = 1e-4 * float(jnp.mean(k0))
    fd = np.stack([(np.asarray(gradient(k0 + step * e)) - np.asarray(gradient(k0 - step * e))) / (2 * step)
                   for e in np.eye(m)], axis=1)
    md = S.modes(k0, rows, cols, n)
    kernel = S.mode_functions2(md.lam, BETA, 1e-4, delayed=True)
    sig, dk, db = S.gap_sigma_jacobian(md, rows, cols, G, BETA, 1e-4, delayed=True)
    _, dlb = S.lambda_max_bound(md, temp)
    h = np.asarray(S.lagrangian_hessian(md, rows, cols, G, sig, dk, db, kernel, jnp.zeros(n - 1), psi_lam=1.0,
                                        lse_temperature=temp, dlam_dk=dlb))[:m, :m]
    assert np.all(np.isfinite(h))
    assert np.max(np.abs(h - fd)) <= 1e-5 * np.max(np.abs(fd))
