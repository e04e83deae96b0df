"""Strength tests of the frequency response of riskdesign.kernel._delay_frequency (issue 16).

Written to kill survivors of tools/cosmic-ray/kernel_delay_frequency_response.toml (``_response``
as rewritten 2026-12-24 and ``_lapack_batch``).  References independent of the quadrature:

* the delay Lyapunov route (``rd.delay_covariance(..., method="lyapunov")``, a boundary-value problem
  on the state-space form, no frequency response) and scipy's ``solve_continuous_lyapunov`` at tau = 0;
* jaxlib's rule for its batched LAPACK kernels on CPU (0.10.x): a call with batch b runs inline on the
  calling thread iff b * cost < 200000, cost = 3 n^3 for an n x n LU (getrf) and 3 n^2 k for a
  triangular solve (trsm) with k right-hand sides; above it, the batch is split over XLA's intra-op
  pool and blocks a pool thread (the deadlock of docs/directed.md).  The test reads the batch and the
  shapes of every LAPACK call from the lowered program, not from the library's formula.

The last section holds value tests of kernel/delay_system.py's fixes of 2026-12-24
(tools/cosmic-ray/kernel_delay_system_fixes.toml, ``-k ordinary``): closed forms 1/(2|a|) and Kuechler-Mensch,
scipy's Lyapunov solution and the eigenvalues of triangular matrices.
"""

from __future__ import annotations

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

import riskdesign as rd
from riskdesign.kernel.delay_system import companion_delay_covariance, companion_to_statespace, delay_rightmost_roots

_INLINE_COST = 200_000


def rel(x, y):
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    return float(np.max(np.abs(x - y)) / np.max(np.abs(y)))


def second_order(rng, nb, m):
    """A stable q = 2 companion system y'' = F0 y + F1 y' + H0 y(t - tau) + H1 y'(t - tau) + B w."""
    eye = np.eye(nb)
    small = lambda: rng.standard_normal((nb, nb)) / np.sqrt(nb)  # noqa: E731
    f = np.hstack([-eye - 0.2 * small(), -1.5 * eye + 0.2 * small()])
    h = np.hstack([-0.3 * eye + 0.1 * small(), 0.1 * small()])
    return f, h, rng.standard_normal((2 * nb, m))


# --- the select route (integer C: the first p coordinates of x_0) -----------------------------------


def test_select_fewer_coordinates_than_a_block_equals_the_lyapunov_route():
    """Integer C = p < nb (q = 2, nb = 3: p = 1, and p = 2 diagonal) against the delay Lyapunov BVP of the state."""
    rng = np.random.default_rng(11)
    f, h, b = second_order(rng, 3, 2)
    tau = 0.5
    a0, a1 = (np.asarray(x) for x in companion_to_statespace(f, h))
    u = np.asarray(rd.delay_covariance(a0, a1, b, np.eye(6), tau, method="lyapunov"))
    got = np.asarray(companion_delay_covariance(f, h, b, 1, tau))
    assert got.shape == (1, 1) and rel(got, u[:1, :1]) < 1e-9
    got = np.asarray(companion_delay_covariance(f, h, b, 2, tau, diagonal=True))
    assert got.shape == (2,) and rel(got, np.diagonal(u)[:2]) < 1e-9


def test_select_first_order_system_equals_scipy_lyapunov_at_tau_zero():
    """q = 1, nb = 3, integer C = 2 at tau = 0 against scipy's Lyapunov solution of A0 + A1 (top-left 2 x 2)."""
    rng = np.random.default_rng(12)
    f = -1.5 * np.eye(3) + 0.3 * rng.standard_normal((3, 3))
    h = 0.3 * rng.standard_normal((3, 3))
    b = rng.standard_normal((3, 1))
    u = scipy.linalg.solve_continuous_lyapunov(f + h, -b @ b.T)
    got = np.asarray(companion_delay_covariance(f, h, b, 2, 0.0))
    assert got.shape == (2, 2) and rel(got, u[:2, :2]) < 1e-9


# --- LAPACK batches stay below jaxlib's inline threshold -----------------------------------------------


def _lapack_calls(text):
    """(kernel, batch, n, k) of every batched LU / triangular solve in a lowered StableHLO program."""
    calls = []
    for line in text.splitlines():
        hit = re.search(r"custom_call @lapack_\w(getrf|trsm)_ffi", line)
        if not hit:
            continue
        shapes = re.findall(r"tensor<([0-9x]+)x(?:complex<f64>|f64)>", line.split(" : ")[-1])
        dims = [int(d) for d in shapes[-1].split("x")]   # getrf: the factor; trsm: the right-hand sides
        if hit.group(1) == "getrf":
            batch, n, k = (int(np.prod(dims[:-2])) if len(dims) > 2 else 1), dims[-1], dims[-1]
        else:
            batch, n, k = (int(np.prod(dims[:-2])) if len(dims) > 2 else 1), dims[-2], dims[-1]
        calls.append((hit.group(1), batch, n, k))
    return calls


def _cost(kernel, batch, n, k):
    return batch * (3 * n**3 if kernel == "getrf" else 3 * n * n * k)


@pytest.mark.parametrize("q, nb, m, p", [(2, 10, 10, 3), (1, 10, 20, 2)])
def test_every_batched_lapack_call_runs_inline(q, nb, m, p):
    """Batch and shapes of each LU / triangular solve of the value-and-JVP and the gradient programs,
    read from the lowered program, satisfy jaxlib's inline rule batch * cost < 200000 (3 n^3, 3 n^2 k)."""
    rng = np.random.default_rng(13)
    if q == 2:
        f, h, b = second_order(rng, nb, m)
    else:
        f = -1.5 * np.eye(nb) + 0.3 * rng.standard_normal((nb, nb)) / np.sqrt(nb)
        h = 0.3 * rng.standard_normal((nb, nb)) / np.sqrt(nb)
        b = rng.standard_normal((nb, m))
    c = rng.standard_normal((p, q * nb))

    def cov(f_, h_, b_, t_):
        return companion_delay_covariance(f_, h_, b_, c, t_)

    args = (jnp.asarray(f), jnp.asarray(h), jnp.asarray(b), jnp.asarray(0.4))
    texts = [jax.jit(lambda *a: jax.jvp(cov, a, a)).lower(*args).as_text(),
             jax.jit(jax.grad(lambda *a: jnp.sum(cov(*a)), argnums=(0, 1, 2, 3))).lower(*args).as_text()]
    for text in texts:
        calls = _lapack_calls(text)
        worst = max(_cost(*call) for call in calls)
        assert worst < _INLINE_COST, [call for call in calls if _cost(*call) >= _INLINE_COST]
        # not vacuous: the frequency loop's batched solves (m right-hand sides or more) are there
        assert any(kn == "trsm" and bt > 1 and k >= m for kn, bt, _, k in calls)
        assert all(n == nb for _, _, n, _ in calls)


def test_batched_frequency_loop_equals_the_lyapunov_route():
    """q = 1, nb = 10, m = 20 (frequencies in several LAPACK batches) against the delay Lyapunov BVP."""
    rng = np.random.default_rng(14)
    nb, m = 10, 20
    f = -1.5 * np.eye(nb) + 0.3 * rng.standard_normal((nb, nb)) / np.sqrt(nb)
    h = 0.3 * rng.standard_normal((nb, nb)) / np.sqrt(nb)
    b = rng.standard_normal((nb, m)) / np.sqrt(m)
    c = rng.standard_normal((2, nb))
    ref = np.asarray(rd.delay_covariance(f, h, b, c, 0.4, method="lyapunov"))
    assert rel(companion_delay_covariance(f, h, b, c, 0.4), ref) < 1e-9


# --- kernel/delay_system.py's fixes of 2026-12-24 (tools/cosmic-ray/kernel_delay_system_fixes.toml) ------


def one(x):
    return np.array([[float(x)]])


def test_ordinary_lyapunov_status_at_tau_zero_is_the_sign_of_a0_plus_a1():
    """method="lyapunov", tau = 0, scalar: 1 / (2 |a0 + a1|) if a0 + a1 < 0, else inf (closed form)."""
    for a0, a1 in [(-1.0, 1.5), (0.5, -1.0), (-2.0, 0.5)]:
        v = float(rd.delay_covariance(one(a0), one(a1), one(1), one(1), 0.0, method="lyapunov")[0, 0])
        a = a0 + a1
        if a >= 0:
            assert v == np.inf
        else:
            assert abs(v * 2 * abs(a) - 1) < 1e-12


def test_ordinary_lyapunov_status_with_a_destabilising_delay_is_inf():
    """x' = -a x(t - 1) + w by method="lyapunov": Kuechler-Mensch (1 + sin a) / (2 a cos a) at a = 1, inf at a = 2 > pi/2."""
    v1 = float(rd.delay_covariance(one(0), one(-1.0), one(1), one(1), 1.0, method="lyapunov")[0, 0])
    assert abs(v1 / ((1 + np.sin(1.0)) / (2 * np.cos(1.0))) - 1) < 1e-10
    assert float(rd.delay_covariance(one(0), one(-2.0), one(1), one(1), 1.0, method="lyapunov")[0, 0]) == np.inf


def test_ordinary_system_with_far_left_roots_and_no_delayed_term():
    """A1 = 0, tau = 1, triangular A0 with roots -30, -45 (|A0 tau| > 20): roots = A0's diagonal, stable, and
    both methods equal scipy's solve_continuous_lyapunov(A0, -B B^T)."""
    a0 = np.array([[-30.0, 5.0], [0.0, -45.0]])
    a1, b = np.zeros((2, 2)), np.eye(2)
    roots = np.asarray(delay_rightmost_roots(a0, a1, 1.0, k=2))
    assert len(roots) == 2 and np.max(np.abs(roots - np.array([-30.0, -45.0]))) < 1e-12
    u = scipy.linalg.solve_continuous_lyapunov(a0, -b @ b.T)
    for method in ("quadrature", "lyapunov"):
        assert rel(rd.delay_covariance(a0, a1, b, np.eye(2), 1.0, method=method), u) < 1e-10


def test_ordinary_tau_zero_roots_are_the_eigenvalues_of_a0_plus_a1():
    """tau = 0, A1 != 0, A0 + A1 upper triangular: the roots are its diagonal -1.5, -2 (closed form)."""
    a0, a1 = np.array([[-1.0, 2.0], [0.0, -3.0]]), np.array([[-0.5, 1.0], [0.0, 1.0]])
    roots = np.asarray(delay_rightmost_roots(a0, a1, 0.0, k=2))
    assert len(roots) == 2 and np.max(np.abs(roots - np.array([-1.5, -2.0]))) < 1e-12
