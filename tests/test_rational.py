"""Appendix A rational approximation: pole location, the set S-bar, measured errors.

Independent ingredients: the boundary of S by brentq on a cot a = s2; exact f
from the mpmath reference file; the paper's printed constants.
"""

import math
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize

import riskdesign as rd
from riskdesign.kernel import rational
from riskdesign.errors import InvalidArgumentError

S2_GRID = np.linspace(0.1, 0.9, 41)


def _a(s2):
    return scipy.optimize.brentq(lambda x: x / math.tan(x) - s2, 1e-12, math.pi / 2 - 1e-15, xtol=1e-15)


def _reference():
    here = pathlib.Path(__file__).resolve()
    candidates = [root / "shared/reference/f_reference.csv" for root in (here.parents[2], here.parents[1])]
    candidates.append(here.parent / "data/f_reference_shared.csv")  # verbatim copy
    for path in candidates:
        if path.exists():
            return np.loadtxt(path, delimiter=",", comments="#", skiprows=5, usecols=(0, 1, 2))
    raise AssertionError("f_reference.csv missing from shared/ and tests/data")


@pytest.fixture(scope="module")
def errors():
    return {(v, w): rational.rational_error(S2_GRID, variant=v, weight=w)
            for v in rational.VARIANTS for w in rational.WEIGHTS}


def test_paper_pole_is_not_on_the_boundary_of_s():
    s_star, boundary = rational.pole_location(S2_GRID)
    expected_a = np.array([_a(s) for s in S2_GRID])
    assert np.allclose(s_star, expected_a, rtol=1e-12)
    assert np.allclose(boundary, expected_a * np.sin(expected_a), rtol=1e-12)
    gap = s_star - boundary  # s* = a lies beyond the boundary a sin a
    assert np.all(gap > 0.003) and np.all(np.diff(gap) > 0)
    assert not np.any(rd.in_stability_region(s_star, S2_GRID))
    # f really blows up at a sin a, not at s*: f grows like 1/(boundary - s1)
    s2 = 0.5
    b = float(boundary[np.argmin(abs(S2_GRID - s2))])
    near = np.asarray(rd.f(b - np.array([1e-3, 1e-4]), s2))
    assert near[1] / near[0] == pytest.approx(10, rel=0.05)


def test_paper_s_bar_is_not_inside_s():
    excess = rational.paper_domain_excess(S2_GRID)
    crossing = scipy.optimize.brentq(lambda s: _a(s) - 0.05 - _a(s) * math.sin(_a(s)), 0.2, 0.6)
    assert crossing == pytest.approx(0.37023, abs=1e-4)
    assert np.all((excess > 0) == (S2_GRID > crossing))
    assert float(rational.paper_domain_excess(0.9)) == pytest.approx(0.2124, abs=1e-3)
    # a corner of the paper's S-bar: s2 = 0.9, s1 = s* - 0.05 is far outside S
    s_star, _ = rational.pole_location(0.9)
    assert not bool(rd.in_stability_region(float(s_star) - 0.05, 0.9))
    assert float(rd.f(float(s_star) - 0.05, 0.9)) == math.inf


def test_corrected_s_bar_is_inside_s():
    for s2 in S2_GRID:
        lo, hi = rational.fit_interval(s2)
        assert lo == 0.1 and hi == pytest.approx(_a(s2) * math.sin(_a(s2)) - 0.05, rel=1e-12)
        assert bool(rd.in_stability_region(hi, s2))


def test_measured_error_per_variant(errors):
    uniform = {v: errors[(v, "uniform")]["max_eta"] for v in rational.VARIANTS}
    relative = {v: errors[(v, "relative")]["max_eta"] for v in rational.VARIANTS}
    assert uniform["corrected"] < 1e-9 and relative["corrected"] < 1e-9
    # the paper's simplified form reaches the claimed O(1e-4) only with the corrected pole
    assert 5e-5 < uniform["simplified_corrected"] < 3e-4
    assert relative["simplified_corrected"] < 2e-4
    assert uniform["paper"] > 1e-2 and relative["paper"] > 1e-2
    assert uniform["simplified_paper"] > 0.3


def test_paper_constants_match_the_corrected_fit_not_the_paper_pole():
    corrected = rational.rational_coefficients(S2_GRID)[0]
    paper_pole = rational.rational_coefficients(S2_GRID, variant="paper")[0]
    mean = corrected[:, 2:].mean(axis=0)
    printed = np.array(rational.PAPER_ALPHAS)
    assert np.allclose(mean[:3], printed[:3], rtol=0.03)  # -0.0742, 0.0198, -0.0036
    assert np.allclose(mean[3:5], printed[3:5], atol=6e-5)  # 0.0008, -1e-4
    assert abs(mean[5]) < 5e-5  # paper: 1e-6 (we find ~2e-5; negligible either way)
    assert np.all(np.abs(paper_pole[:, 2:]).max(axis=0) > 1)  # pole s* gives O(1e2..1e6)


def test_simplified_form_keeps_printed_constants():
    alpha, pole = rational.rational_coefficients(0.5, variant="simplified_corrected")
    assert alpha[2:5].tolist() == [-0.0742, 0.0198, -0.0036] and np.all(alpha[5:] == 0)
    assert pole == pytest.approx(_a(0.5) * math.sin(_a(0.5)), rel=1e-12)


def test_rational_method_against_mpmath_reference():
    ref = _reference()
    s1, s2, exact = ref.T
    valid = np.asarray(rational.rational_valid(s1, s2))
    assert valid.sum() >= 5
    approx = np.asarray(rd.f(s1[valid], s2[valid], method="rational"))
    assert np.max(np.abs(approx / exact[valid] - 1)) < 1e-6


@pytest.fixture(scope="module")
def dense():
    s2 = np.repeat(np.linspace(0.1, 0.9, 97), 60)
    hi = np.asarray(rd.max_stable_s1(s2)) - 0.05
    s1 = 0.1 + (hi - 0.1) * np.tile(np.linspace(0, 1, 60), 97)
    return jnp.asarray(s1), jnp.asarray(s2)


def test_f_rational_raw_table_error_and_jit(dense):
    s1, s2 = dense
    exact = np.asarray(rd.f(s1, s2))
    eager = np.asarray(rd.f(s1, s2, method="rational"))
    assert np.max(np.abs(eager / exact - 1)) < 2e-7
    jitted = np.asarray(jax.jit(lambda a, b: rd.f(a, b, method="rational"))(s1, s2))
    assert np.allclose(jitted, eager, rtol=1e-10)


def test_f_rational_raw_gradient_matches_exact():
    grad = jax.grad(lambda a: rd.f(a, 0.5, method="rational"))(0.7)
    exact = jax.grad(lambda a: rd.f(a, 0.5))(0.7)
    assert float(grad) == pytest.approx(float(exact), rel=1e-5)


def test_outside_validity_set_falls_back_to_exact_and_outside_s_is_inf():
    s1 = jnp.array([0.05, 1.06, 0.3, 1.6])
    s2 = jnp.array([0.5, 0.5, 0.95, 0.5])
    assert not np.any(rational.rational_valid(s1, s2))
    approx = np.asarray(rd.f(s1, s2, method="rational"))
    assert np.allclose(approx[:3], np.asarray(rd.f(s1[:3], s2[:3])), rtol=1e-14)
    assert approx[3] == math.inf


def test_validation():
    with pytest.raises(InvalidArgumentError, match="s2: expected a value in \\[0.1, 0.9\\]"):
        rational.rational_coefficients(0.95)
    with pytest.raises(InvalidArgumentError, match="variant: expected one of"):
        rational.rational_coefficients(0.5, variant="pade")
    with pytest.raises(InvalidArgumentError, match="weight: expected one of"):
        rational.rational_error([0.5], weight="l1")


def test_first_call_under_vmap_builds_the_table():
    # the table is built on first use; a first use inside vmap used to fail (a batched tracer
    # reached NumPy): a fresh process, so that no earlier test has built it
    import subprocess
    import sys

    code = ("import jax, jax.numpy as jnp, riskdesign as rd\n"
            "out = jax.vmap(lambda a, b: rd.f(a, b, method='rational'))(jnp.array([1.0, 1.1]), jnp.array([0.2, 0.22]))\n"
            "ref = [rd.f(1.0, 0.2, method='quadrature'), rd.f(1.1, 0.22, method='quadrature')]\n"
            "assert max(abs(float(o) / float(r) - 1) for o, r in zip(out, ref)) < 1e-6, (out, ref)\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]


@pytest.mark.parametrize("s1, s2", [(0.5, 0.1), (0.2, 0.9), (0.3, 0.1), (0.4, 0.9)])
def test_the_s2_derivative_at_the_table_ends_matches_the_lyapunov_kernel(s1, s2):
    """At s2 = 0.1 and 0.9 exactly (inside the validity set) df/ds2 of the rational method agrees with the
    exact Lyapunov kernel to the interpolation's accuracy (jnp.clip once gave half of it: -77 %)."""
    rational = float(jax.grad(lambda s: rd.f(s1, s, method="rational"))(s2))
    exact = float(jax.grad(lambda s: rd.f(s1, s, method="lyapunov"))(s2))
    assert rational == pytest.approx(exact, rel=2e-4)
