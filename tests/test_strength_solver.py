"""Strength tests of riskdesign.design.solver (issue 16: mutation testing).

Independent references: the textbook formulas written here in NumPy --
Powell's damped BFGS update (Nocedal & Wright, Procedure 18.2) with the
Shanno--Phua first scaling, the scaled KKT error E_0 of the module docstring,
the fraction-to-the-boundary rule by its definition (bisection on
x + a dx >= (1 - tau) x), IPOPT's monotone mu rule (Waechter & Biegler 2006),
the Armijo test on the log-barrier computed in NumPy, the stall rule of
``_STALL_ITERATIONS`` -- and small NLPs with closed-form KKT points checked
against scipy's SLSQP.
"""

from __future__ import annotations

import collections

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize as so

import riskdesign  # noqa: F401  (float64)
from riskdesign.design import solver as sv

INF = np.inf


# ------------------------------------------------------------------ references written here
def powell_damped(s, y, b):
    """N&W Procedure 18.2: r = theta y + (1 - theta) B s, theta = 1 or 0.8 s'Bs / (s'Bs - s'y)."""
    bs = b @ s
    sbs, sy = s @ bs, s @ y
    theta = 1.0 if sy >= 0.2 * sbs else 0.8 * sbs / (sbs - sy)
    return theta * y + (1 - theta) * bs, theta


def bfgs_reference(b, s, y, first):
    """Damped BFGS B+ = B - B s s'B / s'Bs + r r' / s'r; first update scales B by y'y / s'y (Shanno-Phua)."""
    if first and s @ y > 1e-12 * np.linalg.norm(y) * np.linalg.norm(s):
        b = b * (y @ y) / (s @ y)
    r, _ = powell_damped(s, y, b)
    bs = b @ s
    return b - np.outer(bs, bs) / (s @ bs) + np.outer(r, r) / (s @ r)


def kkt_reference(z, grad, jac, c, y, zl, zu, lower, upper, mu):
    """E_mu, stationarity, complementarity of the module docstring, by hand (loops, no shared code)."""
    n, p = len(z), len(c)
    has_l, has_u = np.isfinite(lower), np.isfinite(upper)
    n_mult = p + int(has_l.sum()) + int(has_u.sum())
    total = np.abs(y).sum() + np.abs(zl).sum() + np.abs(zu).sum()
    s_d = max(100.0, total / max(n_mult, 1)) / 100.0
    resid = grad + jac.T @ y - zl + zu
    stat = max([abs(v) for v in resid] + [0.0]) / s_d
    comp, gap = 0.0, 0.0
    for i in range(p):
        comp, gap = max(comp, abs(-c[i] * y[i] - mu)), gap + (-c[i] * y[i])
    for j in range(n):
        if has_l[j]:
            comp, gap = max(comp, abs((z[j] - lower[j]) * zl[j] - mu)), gap + (z[j] - lower[j]) * zl[j]
        if has_u[j]:
            comp, gap = max(comp, abs((upper[j] - z[j]) * zu[j] - mu)), gap + (upper[j] - z[j]) * zu[j]
    if mu == 0.0:
        comp = max(comp, gap)
    comp /= s_d
    infeasible = max([max(v, 0.0) for v in c] + [0.0])
    return max(stat, comp, infeasible), stat, comp


def fraction_reference(x, dx, tau):
    """Largest alpha in (0, 1] with x + alpha dx >= (1 - tau) x, by bisection on the definition."""
    def ok(a):
        return np.all(x + a * dx >= (1 - tau) * x)
    if ok(1.0):
        return 1.0
    lo, hi = 0.0, 1.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def mu_rule_reference(mu, e_mu, tol, p, n):
    """IPOPT's monotone rule: mu <- max(mu_min, min(0.2 mu, mu^1.5)) while E_mu(mu) <= 10 mu and mu > mu_min."""
    mu_min = tol / (10.0 * (p + 2 * n))
    while e_mu(mu) <= 10.0 * mu and mu > mu_min:
        mu = max(mu_min, min(0.2 * mu, mu**1.5))
    return mu


# ------------------------------------------------------------------ damping and BFGS update
@pytest.mark.parametrize("size", [1.0, 0.01])
@pytest.mark.parametrize("case", ["curved", "damped", "negative"])
def test_powell_damping_matches_procedure_18_2(case, size):
    """_damped against N&W Procedure 18.2 in NumPy on both branches (theta = 1 and theta < 1), long and short steps."""
    rng = np.random.default_rng({"curved": 1, "damped": 2, "negative": 3}[case])
    a = rng.standard_normal((4, 4))
    b = a @ a.T + 4 * np.eye(4)
    s = size * rng.standard_normal(4)
    bs = b @ s
    y = {"curved": bs + 0.1 * size * rng.standard_normal(4), "damped": 0.05 * bs, "negative": -bs}[case]
    r, sbs = (np.asarray(v) for v in jax.jit(sv._damped)(jnp.asarray(s), jnp.asarray(y), jnp.asarray(bs)))
    ref, theta = powell_damped(s, y, b)
    assert (theta == 1.0) == (case == "curved")
    np.testing.assert_allclose(r, ref, rtol=1e-13, atol=1e-13 * np.abs(ref).max())
    assert float(sbs) == pytest.approx(s @ bs, rel=1e-14)
    assert s @ r >= 0.2 * (s @ bs) * (1 - 1e-12)      # the point of the damping


@pytest.mark.parametrize("size", [1.0, 0.01])
@pytest.mark.parametrize("first", [True, False])
@pytest.mark.parametrize("case", ["curved", "damped"])
def test_dense_bfgs_update_matches_the_textbook_formula(first, case, size):
    """_hessian_update (dense) against the damped BFGS formula with Shanno-Phua scaling, in NumPy (|s| ~ 1, 0.01)."""
    rng = np.random.default_rng(7 if first else 8)
    a = rng.standard_normal((5, 5))
    b = np.eye(5) if first else a @ a.T + np.eye(5)
    s = size * rng.standard_normal(5)
    h_true = a.T @ a + 3 * np.eye(5)
    y = h_true @ s if case == "curved" else 0.01 * (b @ s) - 0.001 * s
    h = sv._Dense(jnp.asarray(b), jnp.asarray(0 if first else 3, jnp.int32))
    new = jax.jit(sv._hessian_update)(h, jnp.asarray(s), jnp.asarray(y))
    ref = bfgs_reference(b, s, y, first)
    np.testing.assert_allclose(np.asarray(new.b), ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
    assert int(new.updates) == (1 if first else 4)
    if case == "curved":   # the secant equation B+ s = y holds for an undamped pair
        np.testing.assert_allclose(np.asarray(new.b) @ s, y, rtol=1e-11, atol=1e-11 * np.abs(y).max())


def test_first_bfgs_update_without_curvature_keeps_the_unit_scale():
    """s'y below 1e-12 |s||y|: no Shanno-Phua scaling, the damped update of B0 = I; just above it: scaled (NumPy)."""
    s = np.array([1.0, 0.0, 0.0])
    y = np.array([0.0, 1.0, 0.0])             # s'y = 0
    new = jax.jit(sv._hessian_update)(sv._Dense(jnp.eye(3), jnp.asarray(0, jnp.int32)), jnp.asarray(s), jnp.asarray(y))
    np.testing.assert_allclose(np.asarray(new.b), bfgs_reference(np.eye(3), s, y, first=True), rtol=1e-13, atol=1e-14)
    # no change of the gradient (a linear problem): y = 0, s'y = 0 = 1e-12 |s||y|: B0 = I, damped to r = 0.2 s
    s, y = np.array([0.5, -1.0, 2.0]), np.zeros(3)
    new = jax.jit(sv._hessian_update)(sv._Dense(jnp.eye(3), jnp.asarray(0, jnp.int32)), jnp.asarray(s), jnp.asarray(y))
    ref = bfgs_reference(np.eye(3), s, y, first=True)
    assert int(new.updates) == 1
    np.testing.assert_allclose(np.asarray(new.b), ref, rtol=1e-13, atol=1e-14)
    # a short step with little but enough curvature: s'y = 1e-8 |s||y| > 1e-12 |s||y|, scaled by y'y / s'y = 1e11
    s, y = np.array([1e-3, 0.0, 0.0]), np.array([1e-8, 1.0, 0.0])
    new = jax.jit(sv._hessian_update)(sv._Dense(jnp.eye(3), jnp.asarray(0, jnp.int32)), jnp.asarray(s), jnp.asarray(y))
    ref = bfgs_reference(np.eye(3), s, y, first=True)
    assert ref[1, 1] > 1e10            # the scaling was applied: B0 = 1e11 I
    np.testing.assert_allclose(np.asarray(new.b), ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())


# ------------------------------------------------------------------ the KKT error E_0
def _errors_case(seed, n, p, big, mu, lower_kind="mixed"):
    rng = np.random.default_rng(seed)
    z = rng.uniform(-1, 1, n)
    lower = np.where(rng.uniform(size=n) < 0.5, z - rng.uniform(0.1, 1, n), -INF) if lower_kind == "mixed" \
        else np.full(n, -INF)
    upper = np.where(rng.uniform(size=n) < 0.5, z + rng.uniform(0.1, 1, n), INF) if lower_kind == "mixed" \
        else np.full(n, INF)
    scale = 1e4 if big else 0.3
    y = rng.uniform(0, scale, p)
    zl = np.where(np.isfinite(lower), rng.uniform(0, scale, n), 0.0)
    zu = np.where(np.isfinite(upper), rng.uniform(0, scale, n), 0.0)
    c = -rng.uniform(0.01, 0.5, p)
    grad = rng.uniform(-0.3, 0.3, n) * (scale if big else 1)
    jac = rng.standard_normal((p, n))
    return z, grad, jac, c, y, zl, zu, lower, upper, mu


@pytest.mark.parametrize("seed, n, p, big, mu", [(0, 4, 3, False, 0.0), (1, 4, 3, False, 0.01), (2, 5, 2, True, 0.0),
                                                 (3, 5, 2, True, 0.05), (4, 3, 0, False, 0.0), (5, 3, 1, True, 0.0)])
def test_kkt_error_matches_its_definition(seed, n, p, big, mu):
    """_errors (NumPy backend and the jitted one) against E_mu computed by hand with loops."""
    z, grad, jac, c, y, zl, zu, lower, upper, mu = _errors_case(seed, n, p, big, mu)
    ref = kkt_reference(z, grad, jac, c, y, zl, zu, lower, upper, mu)
    bounds = sv._Bounds(lower, upper, np.isfinite(lower), np.isfinite(upper))
    got = sv._errors(sv._Point(z, 0.0, c, grad, jac), y, zl, zu, bounds, mu, np)
    np.testing.assert_allclose([float(v) for v in got], ref, rtol=1e-13, atol=1e-300)
    got_j = jax.jit(sv._errors)(sv._Point(*(jnp.asarray(v) for v in (z, 0.0, c, grad, jac))), jnp.asarray(y), jnp.asarray(zl),
                       jnp.asarray(zu), sv._Bounds(*(jnp.asarray(v) for v in bounds)), mu)
    np.testing.assert_allclose([float(v) for v in got_j], ref, rtol=1e-13, atol=1e-300)


def test_kkt_error_single_multiplier_scaling_and_infeasibility():
    """One row, no bounds, multiplier 500: s_d = 5 (one multiplier); a violated row: E_0 = max(c, 0) (by hand)."""
    z, grad, jac = np.array([0.3, -0.2]), np.array([1.0, 2.0]), np.array([[1.0, -1.0]])
    bounds = sv._Bounds(np.full(2, -INF), np.full(2, INF), np.zeros(2, bool), np.zeros(2, bool))
    y, zero = np.array([500.0]), np.zeros(2)
    e0, stat, comp = sv._errors(sv._Point(z, 0.0, np.array([-0.001]), grad, jac), y, zero, zero, bounds, 0.0, np)
    assert float(stat) == pytest.approx(max(abs(1 + 500), abs(2 - 500)) / 5.0, rel=1e-15)
    assert float(comp) == pytest.approx(0.001 * 500 / 5.0, rel=1e-13)
    assert float(e0) == pytest.approx(float(stat), rel=1e-15)
    # no multipliers at all (unconstrained, unbounded): s_d = 1, E_0 = |grad|_inf
    empty = sv._errors(sv._Point(z, 0.0, np.zeros(0), grad, np.zeros((0, 2))), np.zeros(0), zero, zero, bounds, 0.0, np)
    assert [float(v) for v in empty] == [2.0, 2.0, 0.0]
    tiny = sv._errors(sv._Point(z, 0.0, np.zeros(0), 1e-3 * grad, np.zeros((0, 2))), np.zeros(0), zero, zero, bounds,
                      0.0, np)
    assert [float(v) for v in tiny] == pytest.approx([2e-3, 2e-3, 0.0], rel=1e-15, abs=1e-300)
    e0, _, _ = sv._errors(sv._Point(z, 0.0, np.array([0.25, -1.0]), 0 * grad, np.zeros((2, 2))), np.zeros(2), zero, zero,
                          bounds, 0.0, np)
    assert float(e0) == 0.25


# ------------------------------------------------------------------ fraction to the boundary
FRACTION = jax.jit(sv._fraction_to_boundary)


@pytest.mark.parametrize("seed", range(4))
def test_fraction_to_the_boundary_is_the_largest_admissible_step(seed):
    """_fraction_to_boundary against bisection on its definition (zero and positive directions included)."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.01, 2.0, 8)
    dx = rng.standard_normal(8) * rng.choice([0.1, 1.0, 10.0], 8)
    dx[0] = 0.0
    if seed == 3:
        dx = np.abs(dx)              # no blocking component: the full step
    tau = 0.995
    got = float(FRACTION(jnp.asarray(x), jnp.asarray(dx), tau))
    ref = fraction_reference(x, dx, tau)
    assert got == pytest.approx(ref, rel=1e-12)
    assert np.all(x + got * dx >= (1 - tau) * x * (1 - 1e-12))


def test_fraction_to_the_boundary_ignores_zero_components_of_small_variables():
    """A zero direction component never limits the step, whatever x (by definition: x + a 0 = x >= (1 - tau) x)."""
    x = np.array([1e-3, 5.0])
    dx = np.array([0.0, -10.0])
    assert float(FRACTION(jnp.asarray(x), jnp.asarray(dx), 0.99)) == pytest.approx(0.99 * 5.0 / 10.0)
    assert float(FRACTION(jnp.asarray(x), jnp.asarray(np.array([0.0, 0.0])), 0.99)) == 1.0
    assert float(FRACTION(jnp.asarray(x), jnp.asarray(np.array([0.0, -1e-3])), 0.99)) == 1.0
    # a blocking component with -1 < dx < 0 (a slow approach to the boundary)
    got = float(FRACTION(jnp.asarray(np.array([0.1, 3.0])), jnp.asarray(np.array([-0.5, -2.0])), 0.99))
    assert got == pytest.approx(fraction_reference(np.array([0.1, 3.0]), np.array([-0.5, -2.0]), 0.99), rel=1e-12)
    assert got == pytest.approx(0.99 * 0.1 / 0.5)


# ------------------------------------------------------------------ stall test
def _window(e0s, steps):
    return collections.deque(zip(e0s, steps), maxlen=sv._STALL_ITERATIONS + 1)


def test_stall_rule_at_its_thresholds():
    """The stall rule of the docstring at its edges: a step of exactly 1e-5 or E_0 down by exactly 1 % is not a stall."""
    k = sv._STALL_ITERATIONS
    assert sv._stalled(_window([1.0] + [0.995] * k, [1.0] + [9.9e-6] * k))
    assert not sv._stalled(_window([1.0] + [0.995] * k, [1.0] + [1e-5] * k))           # step not below 1e-5
    assert not sv._stalled(_window([1.0] + [0.995] * (k - 1) + [0.99], [1.0] + [9.9e-6] * k))  # down by 1 %
    assert sv._stalled(_window([1.0] + [0.995] * (k - 1) + [0.9901], [1.0] + [9.9e-6] * k))
    assert not sv._stalled(_window([1.0] + [0.5] + [0.995] * (k - 1), [1.0] + [9.9e-6] * k))  # one big gain
    assert not sv._stalled(_window([1.0] * k, [1.0] + [9.9e-6] * (k - 1)))               # K steps not seen yet
    assert not sv._stalled(_window([1.0] * (k + 1), [9.9e-6] * k + [2e-5]))              # the last step is long


# ------------------------------------------------------------------ the compiled pieces on a tiny problem
def _tiny_values(z, p):
    """F = p[0] + p[1] z0 + z1^2 / 2, c = (z0 + z1 - p[2], -z1 - 4)."""
    f = p[0] + p[1] * z[0] + 0.5 * z[1] ** 2
    return f, jnp.array([z[0] + z[1] - p[2], -z[1] - 4.0]), jnp.array(True), None


def _tiny_derivatives(z, p, cache):
    return jnp.array([p[1], z[1]]), jnp.array([[1.0, 1.0], [0.0, -1.0]]), None


TINY = sv.NLP(_tiny_values, _tiny_derivatives)


def _tiny_state(opts, z, params, lower, upper, **changes):
    st, bounds = sv._initial_state(TINY, opts, z, lower, upper, params)
    f, c, _, _ = _tiny_values(jnp.asarray(z), jnp.asarray(params))
    grad, jac, _ = _tiny_derivatives(jnp.asarray(z), jnp.asarray(params), None)
    point = sv._Point(np.asarray(z, float), np.asarray(f), np.asarray(c), np.asarray(grad), np.asarray(jac))
    st = st._replace(point=point, fresh=np.zeros((), bool), **changes)
    return st, bounds


def _barrier_np(f, c, z, mu, lower, upper):
    logs = np.sum(np.log(-c)) + sum(np.log(z[i] - lower[i]) for i in range(len(z)) if np.isfinite(lower[i])) + \
        sum(np.log(upper[i] - z[i]) for i in range(len(z)) if np.isfinite(upper[i]))
    return f - mu * logs


def test_mu_update_follows_the_monotone_rule():
    """direction's mu against IPOPT's rule iterated in NumPy with E_mu by hand (several decreases, then a stop)."""
    opts = sv.SolverOptions(tol=1e-8)
    programs = sv._make_programs(TINY, opts)
    params = np.array([0.0, -7e-4, 1.0])          # grad = (-7e-4, 0): stationarity (1e-4, 8e-4)
    z = np.array([0.0, 0.0])                       # c = (-1, -4)
    lower, upper = np.array([-5.0, -INF]), np.array([INF, 4.0])
    y = np.array([1e-3, 5e-4])                     # -c y = (1e-3, 2e-3)
    zl, zu = np.array([2e-4, 0.0]), np.array([0.0, 2.5e-4])   # gaps 5, 4: pairs 1e-3, 1e-3
    grad = np.array([params[1], 0.0])
    jac = np.array([[1.0, 1.0], [0.0, -1.0]])
    c = np.array([-1.0, -4.0])
    for mu0 in (0.1, 0.5, 3e-4, 1e-4):
        st, bounds = _tiny_state(opts, z, params, lower, upper, y=y, zl=zl, zu=zu, mu=np.asarray(mu0))

        def e_mu(mu):
            return kkt_reference(z, grad, jac, c, y, zl, zu, lower, upper, mu)[0]

        ref = mu_rule_reference(mu0, e_mu, opts.tol, 2, 2)
        got = float(programs.direction(st, bounds, st.point.z, st.point.c).mu)
        assert got == pytest.approx(ref, rel=1e-12), mu0
    assert ref == mu0    # the last start: E_mu > 10 mu, mu is kept
    assert mu_rule_reference(0.1, e_mu, opts.tol, 2, 2) < 1e-3    # the first start: several decreases
    # stationarity 0.5 dominates: complementarity alone (0.039 <= 0.4) would lower mu = 0.04, E_mu = 0.5 does not
    big = np.array([0.0, 0.5 - 3e-4, 1.0])
    st, bounds = _tiny_state(opts, z, big, lower, upper, y=y, zl=zl, zu=zu, mu=np.asarray(0.04))
    assert float(programs.direction(st, bounds, st.point.z, st.point.c).mu) == 0.04
    # E_mu = 10 mu exactly (binary fractions): <= lowers mu once, to mu^1.5 = 2^-15
    free = np.full(2, INF)
    mu = 2.0**-10
    exact = np.array([0.0, -11 * mu, 1.0])
    st, bounds = _tiny_state(opts, z, exact, -free, free, y=np.array([11 * mu, 11 * mu / 4]), mu=np.asarray(mu))
    assert kkt_reference(z, np.array([-11 * mu, 0.0]), jac, c, np.array([11 * mu, 11 * mu / 4]), np.zeros(2),
                         np.zeros(2), -free, free, mu)[0] == 10 * mu
    assert float(programs.direction(st, bounds, st.point.z, st.point.c).mu) == 2.0**-15


def test_mu_update_stops_at_the_floor():
    """mu falls to the floor tol / (10 (p + 2N)) (NumPy rule) and stops there: E_mu(floor) > 10 floor."""
    opts = sv.SolverOptions(tol=1e-8)
    programs = sv._make_programs(TINY, opts)
    free = np.full(2, INF)
    params = np.array([0.0, 0.0, 1.0])
    z = np.array([0.0, 0.0])
    floor = 1e-8 / (10.0 * (2 + 2 * 2))
    y = np.array([20 * floor, 0.0])       # one pair 20 floor: E_mu = |20 floor - mu| <= 10 mu down to mu ~ 1.8 floor
    c = np.array([-1.0, -4.0])

    def e_mu(mu):
        return kkt_reference(z, np.zeros(2), np.array([[1.0, 1.0], [0.0, -1.0]]), c, y, np.zeros(2), np.zeros(2),
                             -free, free, mu)[0]

    for mu0 in (0.1, 1e-6):
        st, bounds = _tiny_state(opts, z, params, -free, free, y=y, mu=np.asarray(mu0))
        got = float(programs.direction(st, bounds, st.point.z, st.point.c).mu)
        assert got == pytest.approx(mu_rule_reference(mu0, e_mu, opts.tol, 2, 2), rel=1e-12)
        assert got == pytest.approx(floor, rel=1e-14)


def _wide_values(z, p):
    """TINY with a third variable in F only: F + z2^2 / 2 (N = 3, p = 2)."""
    f, c, ok, cache = _tiny_values(z[:2], p)
    return f + 0.5 * z[2] ** 2, c, ok, cache


def _wide_derivatives(z, p, cache):
    grad, jac, aux = _tiny_derivatives(z[:2], p, cache)
    return jnp.concatenate([grad, z[2:]]), jnp.concatenate([jac, jnp.zeros((2, 1))], axis=1), aux


def test_mu_floor_counts_two_pairs_per_variable():
    """N = 3, p = 2: the floor is tol / (10 (p + 2N)) = tol / 80 (the rule's floor, by hand)."""
    nlp = sv.NLP(_wide_values, _wide_derivatives)
    opts = sv.SolverOptions(tol=1e-8)
    programs = sv._make_programs(nlp, opts)
    free = np.full(3, INF)
    z, params = np.zeros(3), np.array([0.0, 0.0, 1.0])
    floor = 1e-8 / 80.0
    st, bounds = sv._initial_state(nlp, opts, z, -free, free, params)
    point = sv._Point(z, np.asarray(0.0), np.array([-1.0, -4.0]), np.zeros(3), np.array([[1.0, 1, 0], [0, -1, 0]]))
    st = st._replace(point=point, fresh=np.zeros((), bool), y=np.array([20 * floor, 0.0]), mu=np.asarray(0.1))
    assert float(programs.direction(st, bounds, st.point.z, st.point.c).mu) == pytest.approx(floor, rel=1e-14)


def test_trial_point_acceptance_is_the_armijo_test_on_the_barrier():
    """trial's verdict against the Armijo rule phi(z + a dz) <= phi0 + 1e-4 a min(slope, 0) + 1e-14 |phi0|, in NumPy."""
    opts = sv.SolverOptions()
    programs = sv._make_programs(TINY, opts)
    lower, upper = np.array([-5.0, -INF]), np.array([INF, 4.0])
    z = np.array([0.0, 0.0])
    dz = np.array([-0.5, 0.25])
    mu = 0.01
    for f0 in (0.0, 2.5e4):
        params = np.array([f0, 1.0, 1.0])
        zt = z + 0.5 * dz
        ft = f0 + 1.0 * zt[0] + 0.5 * zt[1] ** 2
        ct = np.array([zt[0] + zt[1] - 1.0, -zt[1] - 4.0])
        phi_t = _barrier_np(ft, ct, zt, mu, lower, upper)
        for slope in (-2.0, 3.0):
            threshold_shift = 1e-4 * 0.5 * min(slope, 0.0)
            for phi0, want in ((phi_t - threshold_shift + 1e-9 * max(1.0, abs(f0)) * 1e-3, True),
                               (phi_t - threshold_shift - 1e-5, False),
                               (phi_t - threshold_shift - 0.5e-14 * abs(phi_t) + 1e-16 * abs(phi_t), True),
                               (phi_t - threshold_shift - 3e-14 * abs(phi_t) - 1e-12, False)):
                st, bounds = _tiny_state(opts, z, params, lower, upper, dz=dz, alpha=np.asarray(0.5),
                                         mu=np.asarray(mu), phi0=np.asarray(phi0), slope=np.asarray(slope))
                good, zz, f, c, _ = programs.trial(st, bounds, jnp.asarray(params))
                np.testing.assert_allclose(np.asarray(zz), zt, rtol=1e-15)
                assert bool(good) == want, (f0, slope, phi0 - phi_t)
    # phi(trial) equal to the threshold, exactly: F = 0 and -c = (1, 1) at z = (2, -3), phi0 = 0, slope >= 0
    params = np.array([-4.5, 0.0, 0.0])
    free = np.full(2, INF)
    for slope in (0.0, 1.0):
        st, bounds = _tiny_state(opts, np.array([1.0, -3.5]), params, -free, free, dz=np.array([1.0, 0.5]),
                                 alpha=np.asarray(1.0), mu=np.asarray(mu), phi0=np.asarray(0.0), slope=np.asarray(slope))
        good, zz, f, c, _ = programs.trial(st, bounds, jnp.asarray(params))
        assert list(np.asarray(zz)) == [2.0, -3.0] and float(f) == 0.0 and list(np.asarray(c)) == [-1.0, -1.0]
        assert bool(good)                     # phi = phi0 + 0 + 0: accepted (<=)


def test_trial_points_keep_one_percent_of_every_slack():
    """A trial is strictly feasible iff every c_i(trial) <= 0.01 c_i(z) (a fraction to the boundary), c < 0."""
    opts = sv.SolverOptions()
    programs = sv._make_programs(TINY, opts)
    free = np.full(2, INF)
    params = np.array([0.0, -1.0, 100.0])           # c0 = z0 + z1 - 100
    z = np.array([0.0, 0.0])                         # c = (-100, -4)
    for step, want in ((99.0, True), (99.5, False), (98.0, True), (100.0, False), (101.0, False)):
        st, bounds = _tiny_state(opts, z, params, -free, free, dz=np.array([step, 0.0]), alpha=np.asarray(1.0),
                                 mu=np.asarray(1e-9), phi0=np.asarray(1e6), slope=np.asarray(-1.0))
        good, _, _, c, _ = programs.trial(st, bounds, jnp.asarray(params))
        assert bool(good) == want, (step, np.asarray(c))
    # the fresh start is judged by c < 0 alone
    st, bounds = sv._initial_state(TINY, opts, np.array([99.0, 0.0]), -free, free, params)
    assert bool(programs.trial(st, bounds, jnp.asarray(params))[0])
    st, bounds = sv._initial_state(TINY, opts, np.array([100.0, 0.0]), -free, free, params)
    assert not bool(programs.trial(st, bounds, jnp.asarray(params))[0])


def test_accept_reports_converged_target_and_max_iter_by_their_definitions():
    """accept's status: 1 iff E_0 <= tol (E_0 = 2 mu here, exactly), else 6 iff F <= target, else 2 past max_iter."""
    free = np.full(2, INF)
    mu = 2.0**-21
    params = np.array([0.25, 0.0, 1.0])              # F = 0.25 + z1^2 / 2, grad (0, z1)
    z = np.array([0.0, 0.0])                          # c = (-1, -4), fresh: y = mu / (-c); E_0 = 2 mu (the gap)
    f_z, e0 = 0.25, 2 * mu
    below = e0 * (1 - 1e-12)
    cases = [(sv.SolverOptions(tol=e0, mu0=mu, max_iter=0), 1),
             (sv.SolverOptions(tol=below, mu0=mu, target=f_z), 6),
             (sv.SolverOptions(tol=below, mu0=mu, target=f_z * (1 - 1e-15)), 0),
             (sv.SolverOptions(tol=below, mu0=mu, max_iter=0), 2),
             (sv.SolverOptions(tol=below, mu0=mu, max_iter=1), 0)]
    for opts, want in cases:
        programs = sv._make_programs(TINY, opts)
        st, bounds = sv._initial_state(TINY, opts, z, -free, free, params)
        good, zz, f, c, cache = programs.trial(st, bounds, jnp.asarray(params))
        new, finite = programs.accept(st, zz, f, c, cache, bounds, jnp.asarray(params))
        ref = kkt_reference(z, np.zeros(2), np.array([[1.0, 1.0], [0.0, -1.0]]), np.array([-1.0, -4.0]),
                            mu / np.array([1.0, 4.0]), np.zeros(2), np.zeros(2), -free, free, 0.0)[0]
        assert ref == e0 and float(new.errors[0]) == e0
        assert int(new.status) == want, opts


# ------------------------------------------------------------------ whole solves against closed forms and scipy
def _disc_values(z, p):
    """min x^2 + y^2 s.t. x + y >= 1, 0.1 <= x <= 0.4: KKT point (0.4, 0.6), y_c = 1.2, zu = 0.4."""
    return z[0] ** 2 + z[1] ** 2, jnp.array([1.0 - z[0] - z[1]]), jnp.array(True), None


def _disc_derivatives(z, p, cache):
    return 2.0 * z, -jnp.ones((1, 2)), None


DISC = sv.NLP(_disc_values, _disc_derivatives, hessian=lambda z, p, cache, aux, y: 2.0 * jnp.eye(2))


@pytest.mark.parametrize("hessian", ["dense", "lbfgs"])
def test_bounded_quadratic_reaches_its_closed_form_kkt_point(hessian):
    """Closed form (0.4, 0.6) with y = 1.2 and upper-bound multiplier 0.4; SLSQP agrees; E_0 <= tol at the end."""
    lower, upper = np.array([0.1, -INF]), np.array([0.4, INF])
    res = sv.solve(DISC, np.array([0.3, 2.0]), lower, upper, None, sv.SolverOptions(hessian=hessian, tol=1e-10))
    assert sv.STATUS[int(res.status)] == "converged"
    np.testing.assert_allclose(np.asarray(res.z), [0.4, 0.6], atol=1e-9)
    np.testing.assert_allclose(np.asarray(res.y), [1.2], atol=1e-8)
    np.testing.assert_allclose(np.asarray(res.zu), [0.4, 0.0], atol=1e-8)
    np.testing.assert_allclose(np.asarray(res.zl), [0.0, 0.0], atol=1e-8)
    ref = so.minimize(lambda v: v @ v, np.array([0.3, 2.0]), method="SLSQP", bounds=[(0.1, 0.4), (None, None)],
                      constraints=[{"type": "ineq", "fun": lambda v: v[0] + v[1] - 1.0}], options={"ftol": 1e-14})
    np.testing.assert_allclose(np.asarray(res.z), ref.x, atol=1e-7)
    e0 = kkt_reference(np.asarray(res.z), 2 * np.asarray(res.z), -np.ones((1, 2)), np.asarray(res.c),
                       np.asarray(res.y), np.asarray(res.zl), np.asarray(res.zu), lower, upper, 0.0)[0]
    assert e0 <= 1e-10 and float(res.kkt) == pytest.approx(e0, rel=1e-9, abs=1e-16)
    hist = np.asarray(res.history)[: int(res.iterations) + 1]
    mus = hist[:, 2]
    assert np.all(np.diff(mus) <= 0) and mus[-1] >= 1e-10 / (10.0 * (1 + 2 * 2)) * (1 - 1e-12)
