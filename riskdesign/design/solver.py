r"""A primal-dual interior-point (barrier) solver for smooth inequality-constrained problems, in JAX.

Solves

.. math::

    \min_z F(z) \quad\text{s.t.}\quad c(z) \le 0,\quad l \le z \le u

(``c`` has p rows; bounds may be infinite) from a *strictly feasible* start,
by the primal-dual barrier method (Forsgren, Gill & Wright, SIAM Review 44,
2002; Nocedal & Wright, *Numerical Optimization*, §19.6): for a decreasing
sequence of barrier parameters μ it takes Newton steps on the perturbed KKT
conditions

.. math::

    \nabla F + J^T y - z_l + z_u = 0,\quad -c\circ y = \mu,\quad
    (z - l)\circ z_l = \mu,\quad (u - z)\circ z_u = \mu ,

which, after eliminating the multipliers, is the positive definite system
:math:`(B + \Sigma_z + J^T\Sigma_c J)\,dz = -\nabla\phi_\mu(z)` with
:math:`\Sigma_c = \mathrm{diag}(y/(-c))`, :math:`\Sigma_z` the bound terms,
B a damped-BFGS model of the Hessian of the Lagrangian (dense, or the
compact limited-memory form of Byrd, Nocedal & Schnabel 1994 with a Woodbury
solve) and :math:`\phi_\mu = F - \mu\sum\log(-c) - \mu\sum\log(z-l) -
\mu\sum\log(u-z)` the barrier function.  Since the matrix is positive
definite, dz is a descent direction of φ_μ; the step length comes from an
Armijo backtracking search on φ_μ itself — a *smooth* merit function.  Every
iterate is strictly feasible: trial points with :math:`c_i \ge 0.01\,c_i(z)`
(a fraction to the boundary), outside the bounds' fraction to the boundary, or
where ``ok`` is false (outside the platoon's stability region) are rejected
like a failed Armijo test.  Near the solution that rule alone would reject
full steps — an active row whose slack is ~μ/y is broken by the step's
second-order error, and the epigraph lift charges the worst row's error —
so a rejected first trial gets a **second-order correction** (IPOPT's SOC,
Wächter & Biegler 2006, §2.4): the step for the rows shifted by the curvature
error seen at that trial, with the same matrix.  Measured: n = 300 with
range 3, 57 → 30 iterations; a curved 40-row minimax, 41 → 24.  μ follows
the monotone Fiacco–McCormick rule of IPOPT (Wächter & Biegler, Math.
Program. 106, 2006): :math:`\mu \leftarrow \max(\mu_{min},
\min(0.2\mu, \mu^{1.5}))` once the barrier KKT error is below 10μ.

**Convergence measure.** The scaled KKT error (IPOPT's scalings
:math:`s_d \ge 1` of the multipliers):
:math:`E_0 = \max(\|\nabla F + J^Ty - z_l + z_u\|_\infty,\ \max(c,0),\
\|c\circ y\|_\infty,\ \|(z-l)z_l\|_\infty,\ \|(u-z)z_u\|_\infty,\ \mathrm{gap})/s_d`
where the duality gap :math:`-c^Ty + (z-l)^Tz_l + (u-z)^Tz_u` bounds the
distance of F to the optimal value.  ``converged`` means :math:`E_0 \le`
``tol`` and nothing else.

The problem enters as two pure functions of ``(z, params)``: ``values``
(objective, constraints, admissibility and a cache of intermediate results)
and ``derivatives`` (gradient and Jacobian from that cache).  The solve is a
short Python loop over three compiled pieces (``trial``, ``accept``,
``direction``; compiled side by side in two threads, see :func:`prepare`): each
pass evaluates *one* trial point — so the model appears once in the compiled
programs — and derivatives are computed only at accepted points.

:func:`phase_one` finds a strictly feasible start when the given one is not
(it minimises v subject to :math:`c(z) \le v` with the same solver).
"""

from __future__ import annotations

import collections
import functools
import threading
from concurrent.futures import Future
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["NLP", "SolverOptions", "SolverResult", "Certificate", "solve", "certify", "point_program", "prepare", "in_background", "quick_compiled",
           "phase_one", "STATUS"]

#: status codes of :class:`SolverResult`
STATUS = {0: "running", 1: "converged", 2: "max_iter", 3: "line_search", 4: "non_finite", 5: "infeasible_start",
          6: "target", 7: "stalled"}

_S_MAX = 100.0
_KAPPA_EPS = 10.0
_KAPPA_MU = 0.2
_ARMIJO = 1e-4
# near the solution the merit changes at round-off level only; a step whose merit is within a few ulps of the
# current one is accepted (IPOPT does the same: Wächter & Biegler 2006, sec. 3.9), else backtracking never ends
_ROUNDOFF = 1e-14
_BACKTRACKS = 30
# stalled: this many accepted steps in a row, each shorter than _STALL_STEP, and E_0 down by less than
# _STALL_GAIN over them.  Seen at the barrier floor (warm-started frontier points, n = 60 range 2, one
# common gain): 480 steps of 5e-7 each, E_0 fixed at 2.76e-8 > tol until max_iter (12 s per point).
_STALL_ITERATIONS = 25
_STALL_STEP = 1e-5
_STALL_GAIN = 0.01
_KAPPA_SIGMA = 1e10
_CORRECTIONS = 1   # second-order corrections per line search (see solve)
_BOUNDARY = 0.01   # a trial point keeps c_i <= 0.01 c_i(z): at most 99 % of the way to a constraint


class NLP(NamedTuple):
    """A smooth problem for :func:`solve`.

    ``values(z, params) -> (F, c, ok, cache)``: objective, constraints (p,),
    admissibility (False where the problem is undefined) and any pytree of
    intermediate results; ``derivatives(z, params, cache) -> (∇F, J, aux)``.
    Optional ``hessian(z, params, cache, aux, y)``: the exact Hessian of the
    Lagrangian :math:`F + y^Tc` (used with ``SolverOptions(hessian="exact")``).
    Optional ``lift(z, f, c, c_old, params) -> (z, f, c)``: a cheap exact move
    of a trial point that restores strict feasibility of some rows (epigraph
    variables raised until their rows keep 1 % of their old slack), applied
    before the trial is judged; derivatives must not depend on what it moves.
    Keep the same NLP object to reuse the compilation.
    """

    values: Callable
    derivatives: Callable
    lift: Callable | None = None
    hessian: Callable | None = None


class SolverOptions(NamedTuple):
    """Static options of :func:`solve` (hashable: part of the compilation key)."""

    tol: float = 1e-8
    max_iter: int = 500
    mu0: float = 0.1
    hessian: str = "dense"   # "exact" (nlp.hessian), "dense" BFGS or "lbfgs"
    memory: int = 30
    target: float = -jnp.inf  # stop as soon as F <= target (phase one)


class SolverResult(NamedTuple):
    """Final iterate, multipliers and diagnostics of :func:`solve`."""

    z: jax.Array
    y: jax.Array            # multipliers of c(z) <= 0
    zl: jax.Array           # multipliers of z >= l
    zu: jax.Array           # multipliers of z <= u
    f: jax.Array
    c: jax.Array
    kkt: jax.Array          # scaled KKT error E_0 at z
    stationarity: jax.Array
    complementarity: jax.Array
    mu: jax.Array
    iterations: jax.Array   # accepted steps
    evaluations: jax.Array  # trial points evaluated
    status: jax.Array
    history: jax.Array      # (max_iter + 1, 4): F, E_0, mu, step length: the start, then per accepted step


# ----------------------------------------------------------------- Hessian approximations
class _Dense(NamedTuple):
    b: jax.Array          # (N, N) BFGS approximation of the Lagrangian Hessian
    updates: jax.Array    # number of updates so far


class _Limited(NamedTuple):
    s: jax.Array          # (r, N) step pairs, oldest first
    y: jax.Array
    count: jax.Array      # pairs stored (<= r)
    delta: jax.Array      # B0 = delta * I


def _hessian_init(options: SolverOptions, n: int):
    """The first Hessian model, in NumPy (built on the host: no device op to compile)."""
    if options.hessian in ("dense", "exact"):
        return _Dense(np.eye(n), np.zeros((), np.int32))
    # more pairs than variables make the compact form's middle matrix singular
    r = max(1, min(options.memory, n - 1))
    return _Limited(np.zeros((r, n)), np.zeros((r, n)), np.zeros((), np.int32), np.ones(()))


def _damped(step, change, b_step):
    """Powell's damping: the pair (step, r) with r^T step >= 0.2 step^T B step."""
    sbs = step @ b_step
    sy = step @ change
    theta = jnp.where(sy >= 0.2 * sbs, 1.0, 0.8 * sbs / jnp.maximum(sbs - sy, 1e-300))
    return theta * change + (1.0 - theta) * b_step, sbs


def _hessian_update(h, step, change):
    """Damped BFGS update with the pair (step, change of the Lagrangian gradient)."""
    if isinstance(h, _Dense):
        # the first update rescales B0 = I to (y^T y / s^T y) I (Shanno–Phua)
        sy0, yy0 = step @ change, change @ change
        scale = jnp.where((h.updates == 0) & (sy0 > 1e-12 * jnp.sqrt(yy0) * jnp.linalg.norm(step)),
                          yy0 / jnp.maximum(sy0, 1e-300), 1.0)
        b = h.b * scale
        b_step = b @ step
        r, sbs = _damped(step, change, b_step)
        ok = (sbs > 1e-300) & jnp.all(jnp.isfinite(r)) & (step @ step > 0)
        new = b - jnp.outer(b_step, b_step) / jnp.maximum(sbs, 1e-300) + \
            jnp.outer(r, r) / jnp.maximum(step @ r, 1e-300)
        return _Dense(jnp.where(ok, new, h.b), h.updates + ok.astype(jnp.int32))
    b_step = _limited_multiply(h, step)
    r, sbs = _damped(step, change, b_step)
    ok = (sbs > 1e-300) & jnp.all(jnp.isfinite(r)) & (step @ step > 0) & (step @ r > 0)
    s_new = jnp.roll(h.s, -1, axis=0).at[-1].set(step)
    y_new = jnp.roll(h.y, -1, axis=0).at[-1].set(r)
    delta = jnp.where(ok, (r @ r) / jnp.maximum(step @ r, 1e-300), h.delta)
    count = jnp.minimum(h.count + 1, h.s.shape[0])
    return jax.tree_util.tree_map(lambda a, b: jnp.where(ok, a, b), _Limited(s_new, y_new, count, delta), h)


def _compact(h: _Limited):
    """W (N, 2r) and the middle matrix K (2r, 2r) with B = delta I - W K^{-1} W^T (unused pairs masked)."""
    r = h.s.shape[0]
    used = jnp.arange(r) >= r - h.count
    s = jnp.where(used[:, None], h.s, 0.0)
    y = jnp.where(used[:, None], h.y, 0.0)
    sy = s @ y.T
    lower = jnp.tril(sy, -1)
    d = jnp.where(used, jnp.diagonal(sy), 1.0)  # unused pairs: decoupled unit blocks (their W columns are 0)
    k = jnp.block([[h.delta * (s @ s.T) + jnp.diag(jnp.where(used, 0.0, 1.0)), lower],
                   [lower.T, -jnp.diag(d)]])
    return jnp.concatenate([h.delta * s, y], axis=0).T, k


def _limited_multiply(h: _Limited, x):
    w, k = _compact(h)
    return h.delta * x - w @ jnp.linalg.solve(k, w.T @ x)


def _positive_or(value, fallback):
    """``value`` if it is > 0, else ``fallback`` (itself floored at 1e-300)."""
    return jnp.where(value > 0, value, jnp.maximum(fallback, 1e-300))


def _newton_solve(h, sigma_z, jac, sigma_c, rhs):
    """Solve (B + diag(sigma_z) + J^T diag(sigma_c) J) dz = rhs."""
    if isinstance(h, _Dense):
        mat = h.b + jnp.diag(sigma_z) + (jac.T * sigma_c) @ jac
        # an exact Hessian may be indefinite: add delta I until the Cholesky factor exists
        # (IPOPT's inertia correction; the BFGS models are positive definite and take delta = 0).  delta is
        # relative to the Hessian's own entries: the barrier terms grow like 1/mu on active rows and bounds, and
        # a delta scaled by them (as first written) swamped the Hessian on the other, nearly flat directions --
        # all pairs, n = 20, vehicle budgets 3..12: 500 iterations stalled at KKT 9e-6 on a design 0.05 % above
        # the optimum, against convergence (KKT 9e-10) with this scale.  The largest entry, not the largest
        # diagonal one, bounds the most negative eigenvalue (|λ_min| <= N max|B_ij|), so the 20 tries reach it
        scale = _positive_or(jnp.max(jnp.abs(h.b)), jnp.max(jnp.abs(jnp.diagonal(mat))))

        def factor(delta):
            return jax.scipy.linalg.cho_factor(mat + delta * jnp.eye(mat.shape[0]), lower=True)[0]

        def bad(carry):
            delta, chol, tries = carry
            return (~jnp.all(jnp.isfinite(chol))) & (tries < 20)

        def grow(carry):
            delta, _, tries = carry
            delta = jnp.where(delta == 0.0, 1e-10 * scale, 10.0 * delta)
            return delta, factor(delta), tries + 1

        _, chol, _ = jax.lax.while_loop(bad, grow, (jnp.zeros(()), factor(0.0), jnp.zeros((), jnp.int32)))
        return jax.scipy.linalg.cho_solve((chol, True), rhs)
    # B~ = D - W K^{-1} W^T (D = delta I + diag(sigma_z)) is inverted by Woodbury, then the constraint
    # terms by a Schur complement on the p constraints: (B~ + J^T S J)^{-1} r = B~^{-1} r
    #   - B~^{-1} J^T (S^{-1} + J B~^{-1} J^T)^{-1} J B~^{-1} r.  S^{-1} = s / y is small for active
    # constraints and large for inactive ones, so this stays well conditioned as mu -> 0 (forming
    # J^T S J itself would not).
    w, k = _compact(h)
    d_inv = 1.0 / (h.delta + sigma_z)
    inner = k - (w.T * d_inv) @ w

    def b_inv(x):
        dx = d_inv[:, None] * x if x.ndim == 2 else d_inv * x
        return dx + (d_inv[:, None] * w) @ jnp.linalg.solve(inner, w.T @ dx) if x.ndim == 2 else \
            dx + (d_inv * w.T).T @ jnp.linalg.solve(inner, w.T @ dx)

    b_r = b_inv(rhs)
    if jac.shape[0] == 0:
        return b_r
    b_jt = b_inv(jac.T)                                       # (N, p)
    schur = jnp.diag(1.0 / jnp.maximum(sigma_c, 1e-300)) + jac @ b_jt
    chol = jax.scipy.linalg.cho_factor(schur, lower=True)
    return b_r - b_jt @ jax.scipy.linalg.cho_solve(chol, jac @ b_r)


# ----------------------------------------------------------------------- the iteration
class _Bounds(NamedTuple):
    lower: jax.Array
    upper: jax.Array
    has_l: jax.Array
    has_u: jax.Array


class _Point(NamedTuple):
    """An evaluated iterate."""

    z: jax.Array
    f: jax.Array
    c: jax.Array
    grad: jax.Array
    jac: jax.Array


class _State(NamedTuple):
    point: _Point
    y: jax.Array
    zl: jax.Array
    zu: jax.Array
    mu: jax.Array
    hess: object
    dz: jax.Array          # current direction and its multiplier steps
    dy: jax.Array
    dzl: jax.Array
    dzu: jax.Array
    alpha: jax.Array       # next trial step length
    alpha_dual: jax.Array
    phi0: jax.Array        # merit at the iterate for the current mu
    slope: jax.Array       # directional derivative of the merit along dz
    fresh: jax.Array       # the iterate is the unevaluated start
    trials: jax.Array      # rejected trials of the current line search
    failures: jax.Array    # consecutive failed line searches
    iteration: jax.Array
    evaluations: jax.Array
    status: jax.Array
    history: jax.Array
    errors: jax.Array      # (E_0, stationarity, complementarity) at the iterate


def _gaps(z, bounds, xp=jnp):
    """Distances to the bounds (1 where there is no bound, so logs and quotients stay finite)."""
    gl = xp.where(bounds.has_l, z - xp.where(bounds.has_l, bounds.lower, 0.0), 1.0)
    gu = xp.where(bounds.has_u, xp.where(bounds.has_u, bounds.upper, 0.0) - z, 1.0)
    return gl, gu


def _barrier(f, c, z, mu, bounds):
    gl, gu = _gaps(z, bounds)
    logs = jnp.sum(jnp.log(-c)) + jnp.sum(jnp.where(bounds.has_l, jnp.log(gl), 0.0)) + \
        jnp.sum(jnp.where(bounds.has_u, jnp.log(gu), 0.0))
    return f - mu * logs


def _errors(pt: _Point, y, zl, zu, bounds, mu, xp=jnp):
    """(E_mu, stationarity, complementarity incl. the duality gap when mu = 0); ``xp``: jax.numpy or numpy."""
    gl, gu = _gaps(pt.z, bounds, xp)
    n_mult = y.size + xp.sum(bounds.has_l) + xp.sum(bounds.has_u)
    total = xp.sum(xp.abs(y)) + xp.sum(xp.abs(zl)) + xp.sum(xp.abs(zu))
    s_d = xp.maximum(_S_MAX, total / xp.maximum(n_mult, 1)) / _S_MAX
    stat = xp.max(xp.abs(pt.grad + pt.jac.T @ y - zl + zu), initial=0.0) / s_d
    pairs = xp.concatenate([-pt.c * y, xp.where(bounds.has_l, gl * zl, mu), xp.where(bounds.has_u, gu * zu, mu)])
    comp = xp.max(xp.abs(pairs - mu), initial=0.0)
    gap = xp.sum(xp.where(xp.concatenate([xp.ones_like(y, bool), bounds.has_l, bounds.has_u]), pairs, 0.0))
    comp = xp.maximum(comp, xp.where(mu == 0.0, gap, 0.0)) / s_d
    infeasible = xp.max(xp.maximum(pt.c, 0.0), initial=0.0)
    return xp.maximum(xp.maximum(stat, comp), infeasible), stat, comp


def _fraction_to_boundary(x, dx, tau_fb):
    """Largest alpha in (0, 1] with x + alpha dx >= (1 - tau_fb) x (x > 0)."""
    ratio = jnp.where(dx < 0, -tau_fb * x / jnp.where(dx < 0, dx, -1.0), jnp.inf)
    return jnp.minimum(1.0, jnp.min(ratio, initial=jnp.inf))


def _initial_state(nlp: NLP, options: SolverOptions, z0, lower, upper, params):
    """The start state and bounds of :func:`solve`, in NumPy.

    On the host, not a compiled program: it runs once per solve, and compiling
    it was 0.35 s of a cold n = 10 solve (one of four programs on two compile
    threads).
    """
    z0, lower, upper = (np.asarray(x, dtype=np.float64) for x in (z0, lower, upper))
    n = z0.shape[0]
    has_l, has_u = np.isfinite(lower), np.isfinite(upper)
    bounds = _Bounds(lower, upper, has_l, has_u)
    # the start must be strictly inside the bounds: push it in a little where it is not
    span = np.where(has_l & has_u, upper - lower, np.inf)
    push = np.minimum(1e-8 * np.maximum(1.0, np.abs(z0)), 0.25 * span)
    z0 = np.where(has_l, np.maximum(z0, np.where(has_l, lower, 0.0) + push), z0)
    z0 = np.where(has_u, np.minimum(z0, np.where(has_u, upper, 0.0) - push), z0)
    p = jax.eval_shape(nlp.values, z0, params)[1].shape[0]
    zeros_n = np.zeros(n)
    point = _Point(z0, np.zeros(()), -np.ones(p), zeros_n, np.zeros((p, n)))

    def i32():
        return np.zeros((), np.int32)

    st = _State(point=point, y=np.ones(p), zl=zeros_n, zu=zeros_n, mu=np.asarray(options.mu0, np.float64),
                hess=_hessian_init(options, n), dz=zeros_n, dy=np.zeros(p), dzl=zeros_n, dzu=zeros_n,
                alpha=np.zeros(()), alpha_dual=np.ones(()), phi0=np.zeros(()), slope=np.zeros(()),
                fresh=np.ones((), bool), trials=i32(), failures=i32(), iteration=i32(), evaluations=i32(),
                status=i32(), history=np.full((options.max_iter + 1, 4), np.nan), errors=np.full(3, np.inf))
    return st, bounds


class _Programs(NamedTuple):
    """The compiled pieces of one solver: one Python loop drives them (see :func:`solve`)."""

    trial: Callable
    accept: Callable
    direction: Callable


def _make_programs(nlp: NLP, options: SolverOptions) -> _Programs:

    def lowered_mu(st: _State, bounds):
        # the duality gap is about mu times the number of pairs: push mu low enough for the gap too
        mu_min = options.tol / (10.0 * (st.y.size + 2 * st.point.z.size))

        def cond(mu):
            return (_errors(st.point, st.y, st.zl, st.zu, bounds, mu)[0] <= _KAPPA_EPS * mu) & (mu > mu_min)

        return jax.lax.while_loop(cond, lambda mu: jnp.maximum(mu_min, jnp.minimum(_KAPPA_MU * mu, mu**1.5)), st.mu)

    def direction(st: _State, bounds, z_trial, c_trial) -> _State:
        r"""μ update, Newton step, fractions to the boundary, merit and slope at the iterate.

        With a rejected trial point ``(z_trial, c_trial)`` instead of the iterate itself it is the
        second-order correction of that trial (see :func:`solve`): the step for constraints shifted
        by their curvature error :math:`e = c(z_t) - c(z) - J(z_t - z)` seen at the trial, i.e.
        :math:`(B + \Sigma_z + J^T\Sigma_c J)\,d = -\nabla\phi_\mu - J^T\Sigma_c e`
        (Nocedal & Wright §18.3 for the barrier's eliminated slacks: the linearisation
        :math:`s - J d` of the slacks becomes :math:`s - J d - e`).  μ is unchanged then: it is
        lowered from the same iterate again.
        """
        pt = st.point
        mu = lowered_mu(st, bounds)
        gl, gu = _gaps(pt.z, bounds)
        zl = jnp.where(bounds.has_l, st.zl, 0.0)
        zu = jnp.where(bounds.has_u, st.zu, 0.0)
        slack = -pt.c
        sigma_z = zl / gl + zu / gu
        sigma_c = st.y / slack
        curvature = c_trial - pt.c - pt.jac @ (z_trial - pt.z)
        barrier_grad = pt.grad + pt.jac.T @ (mu / slack) - jnp.where(bounds.has_l, mu / gl, 0.0) + \
            jnp.where(bounds.has_u, mu / gu, 0.0)
        dz = _newton_solve(st.hess, sigma_z, pt.jac, sigma_c, -barrier_grad - pt.jac.T @ (sigma_c * curvature))
        dy = sigma_c * (pt.jac @ dz + curvature) - st.y + mu / slack
        dzl = jnp.where(bounds.has_l, mu / gl - zl - zl * dz / gl, 0.0)
        dzu = jnp.where(bounds.has_u, mu / gu - zu + zu * dz / gu, 0.0)
        tau_fb = jnp.maximum(0.99, 1.0 - mu)
        alpha = jnp.minimum(_fraction_to_boundary(gl, jnp.where(bounds.has_l, dz, 0.0), tau_fb),
                            _fraction_to_boundary(gu, jnp.where(bounds.has_u, -dz, 0.0), tau_fb))
        alpha_dual = jnp.minimum(_fraction_to_boundary(st.y, dy, tau_fb),
                                 jnp.minimum(_fraction_to_boundary(jnp.where(bounds.has_l, st.zl, 1.0), dzl, tau_fb),
                                             _fraction_to_boundary(jnp.where(bounds.has_u, st.zu, 1.0), dzu, tau_fb)))
        return st._replace(mu=mu, dz=dz, dy=dy, dzl=dzl, dzu=dzu, alpha=alpha, alpha_dual=alpha_dual,
                           phi0=_barrier(pt.f, pt.c, pt.z, mu, bounds), slope=barrier_grad @ dz,
                           trials=jnp.zeros((), jnp.int32))

    def trial(st: _State, bounds, params):
        """Evaluate the next trial point; returns (acceptable?, z, F, c, cache)."""
        pt = st.point
        alpha = jnp.where(st.fresh, 0.0, st.alpha)
        z = pt.z + alpha * st.dz
        f, c, ok, cache = nlp.values(z, params)
        if nlp.lift is not None:
            z, f, c = nlp.lift(z, f, c, jnp.where(st.fresh, c, pt.c), params)
        strictly = jnp.all(c < 0) & jnp.where(st.fresh, True, jnp.all(c <= _BOUNDARY * pt.c))
        phi = _barrier(f, jnp.where(strictly, c, -1.0), z, st.mu, bounds)
        good = ok & strictly & jnp.isfinite(f) & jnp.isfinite(phi) & \
            (st.fresh | (phi <= st.phi0 + _ARMIJO * alpha * jnp.minimum(st.slope, 0.0)
                         + _ROUNDOFF * jnp.abs(st.phi0)))
        return good, z, f, c, cache

    def accept(st: _State, z, f, c, cache, bounds, params):
        """Derivatives, multipliers, Hessian and optimality test at an accepted trial point."""
        grad, jac, aux = nlp.derivatives(z, params, cache)
        finite = jnp.all(jnp.isfinite(grad)) & jnp.all(jnp.isfinite(jac))
        trial_pt = _Point(z, f, c, grad, jac)
        pt = st.point
        # the dual step has its own fraction to the boundary (IPOPT, Wächter & Biegler 2006, eq. 15): tying it
        # to a backtracked primal step freezes the multipliers off centre once primal steps reach the noise level
        a = st.alpha_dual
        y = jnp.where(st.fresh, st.mu / (-c), st.y + a * st.dy)
        gl, gu = _gaps(z, bounds)
        zl = jnp.where(st.fresh, st.mu / gl, st.zl + a * st.dzl)
        zu = jnp.where(st.fresh, st.mu / gu, st.zu + a * st.dzu)
        # keep the multipliers within a factor kappa_sigma of their central values (IPOPT)
        mu = st.mu
        y = jnp.clip(y, mu / (_KAPPA_SIGMA * -c), _KAPPA_SIGMA * mu / -c)
        zl = jnp.where(bounds.has_l, jnp.clip(zl, mu / (_KAPPA_SIGMA * gl), _KAPPA_SIGMA * mu / gl), 0.0)
        zu = jnp.where(bounds.has_u, jnp.clip(zu, mu / (_KAPPA_SIGMA * gu), _KAPPA_SIGMA * mu / gu), 0.0)
        if options.hessian == "exact":
            hess = _Dense(nlp.hessian(z, params, cache, aux, y), st.hess.updates + 1)
        else:
            change = (grad + jac.T @ y) - (pt.grad + pt.jac.T @ y)
            hess = jax.lax.cond(st.fresh, lambda h: h, lambda h: _hessian_update(h, z - pt.z, change), st.hess)
        errors = jnp.stack(_errors(trial_pt, y, zl, zu, bounds, 0.0))
        e0 = errors[0]
        step = jnp.where(st.fresh, 0.0, st.alpha)
        history = st.history.at[st.iteration].set(jnp.stack([f, e0, mu, step]))
        iteration = st.iteration + 1
        status = jnp.where(e0 <= options.tol, 1, jnp.where(f <= options.target, 6,
                                                           jnp.where(iteration > options.max_iter, 2, 0)))
        new = st._replace(point=trial_pt, y=y, zl=zl, zu=zu, hess=hess, fresh=jnp.zeros((), bool),
                          failures=jnp.zeros((), jnp.int32), iteration=iteration,
                          status=status.astype(jnp.int32), history=history, evaluations=st.evaluations + 1,
                          errors=errors)
        # non-finite derivatives: treat the point as a rejected trial
        return jax.tree_util.tree_map(lambda a, b: jnp.where(finite, a, b), new, st), finite

    return _Programs(trial=jax.jit(trial), accept=jax.jit(accept), direction=jax.jit(direction))


@functools.lru_cache(maxsize=32)
def _cached_programs(nlp: NLP, options: SolverOptions) -> _Programs:
    return _make_programs(nlp, options)


_COMPILED: dict = {}
_PENDING: dict = {}
_POOL = None


def clear_compiled() -> None:
    """Forget the compiled solver programs (their memory is freed; the next :func:`solve` compiles again)."""
    for futures in _PENDING.values():
        for future in futures.values():
            future.cancel()   # not started yet: never compiled; running ones finish and are dropped
    _PENDING.clear()
    _COMPILED.clear()
    _QUICK_PROGRAMS.clear()
    _cached_programs.cache_clear()
    _phase_one_nlp.cache_clear()
    _point_jit.cache_clear()


def _pool():
    global _POOL
    if _POOL is None:
        from concurrent.futures import ThreadPoolExecutor

        _POOL = ThreadPoolExecutor(max_workers=2, thread_name_prefix="riskdesign-compile")
    return _POOL


def in_background(function: Callable):
    """Run ``function()`` on the solver's two compile threads; returns its ``concurrent.futures.Future``.

    For warming up compiled programs (JAX's compilation caches are shared by
    threads; XLA compiles without holding the GIL) while the caller works.
    """
    return _pool().submit(function)


def _signature(tree) -> tuple:
    leaves, treedef = jax.tree_util.tree_flatten(tree)
    return (treedef, tuple(_leaf_signature(x) for x in leaves))


def _leaf_signature(x) -> tuple:
    """(shape, dtype, weak type) of one argument; NumPy's read directly (jnp.result_type costs ~5 µs a leaf)."""
    if isinstance(x, (np.ndarray, np.generic)):
        return x.shape, x.dtype, isinstance(x, float)
    return jnp.shape(x), jnp.result_type(x), getattr(x, "weak_type", isinstance(x, float))


#: XLA's backend optimisation level for programs whose run time does not depend on it
_QUICK = {"xla_backend_optimization_level": 0}
#: up to this many variables the Newton system (``direction``) is also compiled with ``_QUICK``
_QUICK_DIRECTION_VARIABLES = 500
#: up to this many variables ``accept`` (Jacobians, exact Hessian) is also compiled with ``_QUICK``
_QUICK_ACCEPT_VARIABLES = 32


def _quick_compile(n_vars: int) -> dict:
    """Compiler options per program: LLVM's optimisations off where they only cost compile time.

    Measured on the 2-core machine (n = 10 and 20, all pairs and range 2): with
    ``xla_backend_optimization_level=0`` ``trial`` and (for small
    Newton systems) ``direction`` compile in about half the time and run as
    fast (their work is LAPACK calls, small dots and one elementwise kernel);
    ``accept`` (the Jacobians and the exact Hessian) runs up to 3x slower
    unoptimised, so it keeps XLA's default except on the smallest problems
    (at most ``_QUICK_ACCEPT_VARIABLES``), where its run time is negligible
    next to its compilation: n = 10 range 2 (19 variables) cold 4.18 -> 3.53 s,
    warm 0.103 -> 0.107 s; at n = 20 range 2 (39 variables) warm solves would
    be 25 % slower (0.119 -> 0.149 s), which frontier chains and multistarts
    pay on every point (measured side by side, one process each, load 3.9).
    """
    quick = {"trial": _QUICK}
    if n_vars <= _QUICK_DIRECTION_VARIABLES:
        quick["direction"] = _QUICK
    if n_vars <= _QUICK_ACCEPT_VARIABLES:
        quick["accept"] = _QUICK
    return quick


_QUICK_PROGRAMS: dict = {}
_QUICK_LOCK = threading.Lock()


def quick_compiled(function: Callable, args: tuple, static: dict | None = None):
    """The jitted ``function`` compiled for ``args`` (and its ``static`` keywords) with ``_QUICK``, cached.

    For host-driven programs whose run time does not depend on LLVM's
    optimisations: small programs called many times from Python (the
    uniform-gain search) and programs called once or twice (the certificate's
    point).  Call the result with ``args`` only.  Thread-safe: a caller that
    asks while another thread compiles the same program waits for it instead
    of compiling it again.  Dropped by :func:`clear_compiled`.
    """
    static = static or {}
    key = (function, tuple(sorted(static.items())), _signature(args))
    with _QUICK_LOCK:
        entry = _QUICK_PROGRAMS.get(key)
        owner = entry is None
        if owner:
            entry = _QUICK_PROGRAMS[key] = Future()
    if owner:
        try:
            entry.set_result(function.lower(*args, **static).compile(compiler_options=_QUICK))
        except BaseException as exc:
            with _QUICK_LOCK:
                _QUICK_PROGRAMS.pop(key, None)   # a later call tries again
            entry.set_exception(exc)
            raise
    return entry.result()


def _key(nlp: NLP, options: SolverOptions, z0, lower, upper, params):
    return (nlp, options, _signature((z0, lower, upper, params)))


def prepare(nlp: NLP, z0, lower, upper, params, options: SolverOptions = SolverOptions()) -> None:
    """Start compiling the solver for these shapes in the background (two threads); :func:`solve` waits for it.

    XLA compiles without holding the GIL, so the caller can do other work meanwhile.
    """
    z0, lower, upper = (jnp.asarray(x, dtype=jnp.float64) for x in (z0, lower, upper))
    key = _key(nlp, options, z0, lower, upper, params)
    if key in _COMPILED or key in _PENDING:
        return
    progs = _cached_programs(nlp, options)
    st, bounds = _initial_state(nlp, options, z0, lower, upper, params)
    quick = _quick_compile(int(z0.shape[0]))

    def accept_arguments():
        # traced in the compile thread: the trial point's shapes (its cache) are only needed by accept
        good, z, f, c, cache = jax.eval_shape(progs.trial, st, bounds, params)
        return st, z, f, c, cache, bounds, params

    # trial points have the iterate's shapes: direction's trial arguments are the iterate's own
    jobs = {"trial": lambda: (st, bounds, params), "accept": accept_arguments,
            "direction": lambda: (st, bounds, st.point.z, st.point.c)}
    # the biggest program first, so that the two threads finish together
    _PENDING[key] = {name: _pool().submit(lambda n=name: getattr(progs, n).lower(*jobs[n]()).compile(
                         compiler_options=quick.get(n)))
                     for name in ("accept", "trial", "direction")}


def _compiled(nlp: NLP, options: SolverOptions, z0, lower, upper, params) -> _Programs:
    """The pieces compiled for these shapes (compiling them, side by side, if :func:`prepare` did not)."""
    key = _key(nlp, options, z0, lower, upper, params)
    if key not in _COMPILED:
        prepare(nlp, z0, lower, upper, params, options)
        futures = _PENDING.pop(key)
        _COMPILED[key] = _Programs(**{name: futures[name].result() for name in _Programs._fields})
    return _COMPILED[key]


def solve(nlp: NLP, z0, lower, upper, params, options: SolverOptions = SolverOptions()) -> SolverResult:
    """Run the interior-point method from the strictly feasible start ``z0``.

    Compiled once per ``nlp``, ``options`` and array shapes.

    Parameters
    ----------
    nlp : NLP
        The problem's ``values`` and ``derivatives`` functions.
    z0 : array (N,)
        Start with ``c(z0) < 0``; moved strictly inside the bounds if on one.
        An infeasible start ends at once with status ``infeasible_start``
        (use :func:`phase_one`).
    lower, upper : array (N,)
        Bounds (``-inf``/``inf`` for none).
    params : pytree
        Data of the problem, passed to the two functions.
    options : SolverOptions

    Returns
    -------
    SolverResult

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> from riskdesign.design.solver import NLP, solve
    >>> def values(z, p):   # min (z0-2)^2 + (z1-1)^2  s.t.  z0 + z1 <= 2
    ...     f = (z[0] - 2) ** 2 + (z[1] - 1) ** 2
    ...     return f, jnp.array([z[0] + z[1] - 2]), jnp.array(True), None
    >>> def derivatives(z, p, cache):
    ...     return jnp.array([2 * (z[0] - 2), 2 * (z[1] - 1)]), jnp.ones((1, 2)), None
    >>> r = solve(NLP(values, derivatives), jnp.zeros(2), jnp.full(2, -jnp.inf), jnp.full(2, jnp.inf), None)
    >>> [round(float(v), 6) for v in r.z], int(r.status)
    ([1.5, 0.5], 1)
    """
    z0, lower, upper = (jnp.asarray(x, dtype=jnp.float64) for x in (z0, lower, upper))
    progs = _compiled(nlp, options, z0, lower, upper, params)
    st, bounds = _initial_state(nlp, options, z0, lower, upper, params)
    recent = collections.deque(maxlen=_STALL_ITERATIONS + 1)   # (E_0, step) of the last accepted steps

    def take(candidate, trial):
        """Accept an acceptable trial point: (new state, whether the solve ends), or None (non-finite derivatives)."""
        new, finite = progs.accept(candidate, *trial, bounds, params)
        if not bool(finite):
            return None
        if int(new.status) != 0:
            return new, True
        # np.asarray first: indexing the device array would dispatch a slice program (~0.1 ms an iteration)
        recent.append((float(np.asarray(new.errors)[0]), float(new.alpha)))
        if _stalled(recent):
            return new._replace(status=jnp.asarray(7, jnp.int32)), True
        return progs.direction(new, bounds, new.point.z, new.point.c), False

    while True:
        good, *trial = progs.trial(st, bounds, params)
        taken = take(st, trial) if bool(good) else None
        if taken is None and bool(st.fresh):
            st = st._replace(status=jnp.asarray(5, jnp.int32))   # the start is not strictly feasible
            break
        corrections = 0
        while taken is None and int(st.trials) == 0 and corrections < _CORRECTIONS:
            # second-order corrections of the first trial (IPOPT, Wächter & Biegler 2006, sec. 2.4): near the
            # solution a full step breaks active rows at second order -- strictly feasible iterates then
            # crawl with steps of ~sqrt(slack) -- and the epigraph lift takes the worst row's error, not the
            # multipliers' average the Newton step models.  Each corrected step uses the curvature error at
            # the last rejected point and is judged like the first trial (same α rule, merit φ0 and slope);
            # if all fail, backtracking goes on along dz.
            corrections += 1
            st = st._replace(evaluations=np.int32(int(st.evaluations) + 1))
            corrected = progs.direction(st, bounds, trial[0], trial[2])._replace(phi0=st.phi0, slope=st.slope)
            good, *trial = progs.trial(corrected, bounds, params)
            taken = take(corrected, trial) if bool(good) else None
        if taken is not None:
            st, done = taken
            if done:
                break
            continue
        # on the host (numpy scalars of the same dtypes): eager device ops would each compile a program
        trials = np.int32(int(st.trials) + 1)
        st = st._replace(alpha=np.float64(0.5) * np.asarray(st.alpha), trials=trials,
                         evaluations=np.int32(int(st.evaluations) + 1))
        if int(trials) >= _BACKTRACKS:
            if int(st.failures) >= 2:
                st = st._replace(status=jnp.asarray(3, jnp.int32))
                break
            # a failed search restarts the quasi-Newton model (a poor model is the usual cause) and retries
            st = progs.direction(st._replace(hess=_hessian_init(options, int(st.point.z.shape[0])),
                                             failures=np.int32(int(st.failures) + 1)), bounds,
                                 st.point.z, st.point.c)
    pt = st.point
    errors = np.asarray(st.errors)   # host-side: indexing device arrays would compile programs
    return SolverResult(z=pt.z, y=st.y, zl=st.zl, zu=st.zu, f=pt.f, c=pt.c, kkt=errors[0],
                        stationarity=errors[1], complementarity=errors[2], mu=st.mu,
                        iterations=np.int32(int(st.iteration) - 1), evaluations=st.evaluations, status=st.status,
                        history=st.history)


def _stalled(recent) -> bool:
    """Whether the last accepted steps were all tiny and did not reduce E_0 (see ``_STALL_ITERATIONS``)."""
    if len(recent) < recent.maxlen:
        return False
    start, *later = recent
    return all(step < _STALL_STEP for _, step in later) and min(e for e, _ in later) > (1 - _STALL_GAIN) * start[0]


class Certificate(NamedTuple):
    """First-order optimality of one given point (:func:`certify`)."""

    kkt: float              # scaled KKT error E_0 (as in SolverResult), +inf where the point is not admissible
    stationarity: float
    complementarity: float
    y: np.ndarray           # least-squares multipliers of c(z) <= 0
    zl: np.ndarray
    zu: np.ndarray


@functools.lru_cache(maxsize=32)
def _point_jit(nlp: NLP):
    def point(z, params):
        f, c, ok, cache = nlp.values(z, params)
        grad, jac, _ = nlp.derivatives(z, params, cache)
        return f, c, ok, grad, jac

    return jax.jit(point)


def point_program(nlp: NLP) -> Callable:
    """The compiled ``z, params -> (F, c, ok, ∇F, J)`` of ``nlp`` (used by :func:`certify`).

    Compiled with ``_QUICK``: it runs once or twice per design, and LLVM's
    optimisations were most of a cold certificate's time (n = 10 all pairs:
    1.16 s of XLA compilation with them; see :func:`quick_compiled`).
    """
    program = _point_jit(nlp)
    return lambda z, params: quick_compiled(program, (z, params))(z, params)


def certify(nlp: NLP, z, lower, upper, params, *, active: float = 1e-8, active_rows: float = 1e-6) -> Certificate:
    r"""The KKT error E_0 of the point ``z`` itself, with the multipliers that make it smallest.

    What :func:`solve` reports at its last iterate, for a point found some
    other way (a uniform-gain design, a closed form): if ``kkt <= tol`` the
    point is a first-order optimal (KKT) point of the problem and no solve is
    needed.  The multipliers are the nonnegative least-squares solution of
    stationarity and complementarity together,

    .. math::

        \min_{y, z_l, z_u \ge 0}\ \|\nabla F + J^T y - z_l + z_u\|^2
        + \|c \circ y\|^2 + \|(z - l)\circ z_l\|^2 + \|(u - z)\circ z_u\|^2

    over the multipliers of the nearly active rows (:math:`c_i \ge` ``-active_rows``)
    and bounds (within ``active``, relative, of ``z``); the others are 0 (the
    standard least-squares multiplier estimate of SQP codes).  The point may
    lie on constraints (c = 0) but not beyond them (E_0 counts max(c, 0)).

    Parameters
    ----------
    nlp : NLP
    z, lower, upper : array (N,)
    params : pytree
    active : float
        Relative distance below which a bound may carry a multiplier.
    active_rows : float
        Rows with ``c_i >= -active_rows`` may carry a multiplier (the
        problem's rows are scaled to O(1)).

    Returns
    -------
    Certificate

    Examples
    --------
    >>> import jax.numpy as jnp, numpy as np
    >>> from riskdesign.design.solver import NLP, certify
    >>> def values(z, p):   # min (z0-2)^2 + (z1-1)^2  s.t.  z0 + z1 <= 2: optimum (1.5, 0.5), y = 1
    ...     return (z[0] - 2) ** 2 + (z[1] - 1) ** 2, jnp.array([z[0] + z[1] - 2]), jnp.array(True), None
    >>> def derivatives(z, p, cache):
    ...     return jnp.array([2 * (z[0] - 2), 2 * (z[1] - 1)]), jnp.ones((1, 2)), None
    >>> free = np.full(2, np.inf)
    >>> cert = certify(NLP(values, derivatives), np.array([1.5, 0.5]), -free, free, None)
    >>> float(cert.kkt) < 1e-12, round(float(cert.y[0]), 12)
    (True, 1.0)
    >>> float(certify(NLP(values, derivatives), np.array([1.0, 0.5]), -free, free, None).kkt) > 0.1
    True
    """
    import scipy.optimize as so

    z, lower, upper = (np.asarray(x, dtype=np.float64) for x in (z, lower, upper))
    f, c, ok, grad, jac = (np.asarray(x) for x in point_program(nlp)(jnp.asarray(z), params))
    n, p = z.size, c.size
    if not (bool(ok) and np.all(np.isfinite(grad)) and np.all(np.isfinite(jac)) and np.all(np.isfinite(c))):
        return Certificate(np.inf, np.inf, np.inf, np.zeros(p), np.zeros(n), np.zeros(n))
    bounds = _Bounds(lower, upper, np.isfinite(lower), np.isfinite(upper))
    gl, gu = _gaps(z, bounds, np)
    reach = active * np.maximum(1.0, np.abs(z))
    # only (nearly) active rows and bounds may carry a multiplier: with every row in the least-squares problem,
    # inactive rows picked up parasitic multipliers (~1e-8 on the stability row at -0.3) that raised E_0 above tol
    rows = np.flatnonzero(c >= -active_rows)
    on_l = np.flatnonzero(bounds.has_l & (gl <= reach))
    on_u = np.flatnonzero(bounds.has_u & (gu <= reach))
    k_c, k_l, k_u = rows.size, on_l.size, on_u.size
    cols = k_c + k_l + k_u
    a = np.zeros((n + cols, cols))
    a[:n, :k_c] = jac[rows].T
    a[on_l, k_c + np.arange(k_l)] = -1.0
    a[on_u, k_c + k_l + np.arange(k_u)] = 1.0
    a[n + np.arange(cols), np.arange(cols)] = np.concatenate([-c[rows], gl[on_l], gu[on_u]])
    b = np.concatenate([-grad, np.zeros(cols)])
    # (scipy's nnls aborts the process on a matrix without columns)
    sol = so.nnls(a, b, maxiter=50 * cols + 100)[0] if cols else np.zeros(0)
    y, zl, zu = np.zeros(p), np.zeros(n), np.zeros(n)
    y[rows], zl[on_l], zu[on_u] = sol[:k_c], sol[k_c:k_c + k_l], sol[k_c + k_l:]
    e0, stat, comp = _errors(_Point(z, f, c, grad, jac), y, zl, zu, bounds, 0.0, np)
    return Certificate(float(e0), float(stat), float(comp), y, zl, zu)


@functools.lru_cache(maxsize=32)
def _phase_one_nlp(nlp: NLP) -> NLP:
    """min v s.t. c(z) - v <= 0 over (z, v): feasible from any admissible z with v > max c(z)."""

    def values(zv, params):
        f, c, ok, cache = nlp.values(zv[:-1], params)
        return zv[-1], c - zv[-1], ok, cache

    def derivatives(zv, params, cache):
        _, jac, aux = nlp.derivatives(zv[:-1], params, cache)
        grad = jnp.zeros(zv.shape[0]).at[-1].set(1.0)
        return grad, jnp.concatenate([jac, -jnp.ones((jac.shape[0], 1))], axis=1), aux

    return NLP(values, derivatives)


def phase_one(nlp: NLP, z0, lower, upper, params, *, margin: float = 1e-3, max_iter: int = 300,
              hessian: str = "dense"):
    """A strictly feasible point near ``z0``: minimise v s.t. ``c(z) <= v`` until ``v <= -margin``.

    Returns ``(z, max c(z))``; the point is strictly feasible iff the second value is < 0.
    """
    # jitted: op-by-op evaluation of the model would compile every primitive on its own (tens of seconds)
    c0 = np.asarray(jax.jit(nlp.values)(jnp.asarray(z0, dtype=jnp.float64), params)[1])
    v0 = np.max(c0) + 1.0
    zv0 = np.concatenate([np.asarray(z0, dtype=np.float64), [v0]])
    opts = SolverOptions(tol=1e-6, max_iter=max_iter, hessian=hessian, target=-margin)
    res = solve(_phase_one_nlp(nlp), zv0, np.concatenate([np.asarray(lower), [-np.inf]]),
                np.concatenate([np.asarray(upper), [np.inf]]), params, opts)
    zv = np.asarray(res.z)
    return zv[:-1], float(np.max(np.asarray(res.c) + zv[-1]))
