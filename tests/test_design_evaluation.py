"""Host evaluation of designs (riskdesign.design.evaluation) against independent references."""

from __future__ import annotations

import math

import mpmath as mp
import numpy as np
import pytest

import riskdesign as rd
from riskdesign.design.evaluation import design_sigmas, laplacian_modes, modal_sigmas, mode_variances

from quad_reference import scipy_reference


def _mp_modes(w):
    """Eigenpairs of the Laplacian by mpmath at 30 digits (independent of NumPy's LAPACK)."""
    lap = np.diag(w.sum(axis=1)) - w
    with mp.workdps(30):
        lam, q = mp.eigsy(mp.matrix(lap.tolist()))
        order = sorted(range(len(lam)), key=lambda j: lam[j])
        lam = np.array([float(lam[j]) for j in order])
        q = np.array([[float(q[i, j]) for j in order] for i in range(len(lam))])
    return lam, q


def _reference_sigma(w, g, tau, beta):
    """σ_i² = g² Σ_j (q_{i+1,j} − q_ij)² τ³ f(λ_j τ, βτ)/(2π): mpmath modes, scipy.quad f (Theorem 2)."""
    lam, q = _mp_modes(w)
    phi = np.array([tau**3 * scipy_reference(float(x * tau), float(beta * tau))[0] / (2 * math.pi) for x in lam[1:]])
    return abs(g) * np.sqrt((np.diff(q[:, 1:], axis=0) ** 2) @ phi)


@pytest.mark.parametrize("w", [np.asarray(rd.topologies.path(5, 1.3)),
                               np.asarray(rd.topologies.communication_range(6, 2), float) * 0.8,
                               np.asarray(rd.topologies.random_connected(5, p=0.6, seed=3))])
def test_design_sigmas_match_the_modal_sum_of_quadrature_values(w):
    """σ against mpmath eigenpairs and scipy.quad values of f (Theorem 2), 1e-9 relative."""
    got, _ = design_sigmas(w, 1.5, 0.1, 2.0, method="lyapunov")
    np.testing.assert_allclose(got, _reference_sigma(w, 1.5, 0.1, 2.0), rtol=1e-9)


def test_without_delay_the_closed_form():
    """τ = 0: σ_i² = g² Σ_j u_ij² / (2 λ_j² β) (Lemma 1's delay-free limit), eigenpairs by mpmath."""
    w = np.asarray(rd.topologies.communication_range(6, 2), float)
    lam, q = _mp_modes(w)
    ref = 0.7 * np.sqrt((np.diff(q[:, 1:], axis=0) ** 2) @ (1.0 / (2 * lam[1:] ** 2 * 1.5)))
    got, _ = design_sigmas(w, -0.7, 0.0, 1.5, method="lyapunov")
    np.testing.assert_allclose(got, ref, rtol=1e-12)


def test_scaled_modes_are_the_scaled_design():
    """The uniform search's shortcut: r λ(A) with A's eigenvectors is the design r A (Σ_j u² = 2 per gap: K_n)."""
    a = np.asarray(rd.topologies.communication_range(7, 2), float)
    lam, u2 = laplacian_modes(a)
    np.testing.assert_allclose(u2.sum(axis=1), 2.0, rtol=1e-13)   # rows of an orthogonal matrix, differenced
    by_modes, _ = modal_sigmas(2.5 * lam, u2, 1.5, 2.0, 0.1, method="lyapunov")
    np.testing.assert_allclose(by_modes, _reference_sigma(2.5 * a, 1.5, 0.1, 2.0), rtol=1e-9)


def test_velocity_sigmas_are_those_of_velocity_sigma():
    """σ_v by the modal sum equals rd.velocity_sigma (its own tests compare it with mpmath)."""
    w = np.asarray(rd.topologies.random_connected(6, p=0.5, seed=1))
    s, sv = design_sigmas(w, 1.5, 0.1, 2.0, method="lyapunov", velocity=True)
    np.testing.assert_allclose(sv, rd.velocity_sigma(w, g=1.5, tau=0.1, beta=2.0), rtol=1e-12)
    np.testing.assert_allclose(s, rd.sigma(w, g=1.5, tau=0.1, beta=2.0), rtol=1e-12)


def test_outside_s_disconnected_and_nan():
    """+inf outside S (λ_max τ beyond the boundary) and for two components; NaN stays NaN."""
    w = np.asarray(rd.topologies.path(4, 1.0))
    assert np.all(np.isinf(design_sigmas(40.0 * w, 1.0, 0.1, 2.0, method="lyapunov")[0]))
    two = np.zeros((4, 4))
    two[0, 1] = two[1, 0] = two[2, 3] = two[3, 2] = 1.0
    s, sv = design_sigmas(two, 1.0, 0.1, 2.0, method="lyapunov", velocity=True)
    assert np.all(np.isinf(s)) and np.all(np.isinf(sv))
    bad = w.copy()
    bad[0, 1] = bad[1, 0] = np.nan
    s, sv = design_sigmas(bad, 1.0, 0.1, 2.0, method="lyapunov", velocity=True)
    assert np.all(np.isnan(s)) and np.all(np.isnan(sv))
    phi, _ = mode_variances([np.nan, 1.0], 2.0, 0.1, method="lyapunov")
    assert math.isnan(phi[0]) and math.isfinite(phi[1])
    s, _ = modal_sigmas(np.array([np.nan, 1.0]), np.eye(2), 1.0, 2.0, 0.1, method="lyapunov")
    assert np.all(np.isnan(s))


def test_one_program_serves_every_delay():
    """τ is an argument of the compiled program: the delay grid of an interval compiles nothing new."""
    import jax.monitoring

    compiled, listening = [], [True]

    def listener(event, duration, **kwargs):
        if listening[0] and event.endswith("backend_compile_duration"):
            compiled.append(event)

    lam = np.array([0.5, 1.0, 2.0])
    mode_variances(lam, 2.0, 0.05, method="lyapunov")
    jax.monitoring.register_event_duration_secs_listener(listener)
    taus = (0.07, 0.1, 0.15)
    try:
        got = [mode_variances(lam, 2.0, tau, method="lyapunov")[0] for tau in taus]
    finally:
        listening[0] = False
    assert compiled == []
    for tau, phi in zip(taus, got):
        np.testing.assert_allclose(phi, rd.mode_variance(lam, 2.0, tau), rtol=1e-14)


@pytest.mark.parametrize("method, expected", [("lyapunov", "lyapunov"), ("quadrature", "quadrature"),
                                              ("rational", "lyapunov")])
def test_velocity_method_follows_f_except_for_the_rational_fit(method, expected):
    """f_v has no rational fit (riskdesign.f_v's methods): the Lyapunov kernel stands in for it."""
    from riskdesign.design.evaluation import velocity_method

    assert velocity_method(method) == expected


def test_nan_weights_give_one_nan_per_gap():
    """NaN input: n - 1 NaN values (one per gap), like sigma_unchecked (rd.sigma refuses it), for σ and σ_v."""
    from riskdesign.model.covariance import sigma_unchecked

    w = np.array(rd.topologies.path(5, 1.0))
    w[1, 2] = w[2, 1] = np.nan
    s, sv = design_sigmas(w, 1.0, 0.1, 2.0, method="lyapunov", velocity=True)
    ref = np.asarray(sigma_unchecked(w, 1.0, 0.1, 2.0))
    assert s.shape == sv.shape == ref.shape == (4,) and np.all(np.isnan(s)) and np.all(np.isnan(ref))


def test_a_graph_whose_lambda_2_is_below_the_zero_tolerance_counts_as_disconnected():
    """The documented rule (modal_gap_moments): λ_2 <= 1e-12 tr(L)/(n - 1) is zero.  Two strong pairs (weight
    100) joined by 1e-11: λ_2 ≈ 1e-11 (mpmath) < 1.3e-10 → +inf, as rd.sigma; joined by 5e-10 (λ_2 ≈ 5e-10, just
    above the tolerance) or 1e-6 → finite."""
    for bridge, finite in ((1e-11, False), (5e-10, True), (1e-6, True)):
        w = np.zeros((4, 4))
        w[0, 1] = w[1, 0] = w[2, 3] = w[3, 2] = 100.0
        w[1, 2] = w[2, 1] = bridge
        lam2 = _mp_modes(w)[0][1]
        assert bool(lam2 > 1e-12 * np.trace(np.diag(w.sum(1)) - w) / 3) == finite
        s, sv = design_sigmas(w, 1.0, 0.001, 2.0, method="lyapunov", velocity=True)   # λ_max τ = 0.2: inside S
        ref = np.asarray(rd.sigma(w, g=1.0, tau=0.001, beta=2.0))
        assert bool(np.all(np.isfinite(s))) == bool(np.all(np.isfinite(sv))) == finite
        assert bool(np.all(np.isfinite(ref))) == finite
