r"""The best uniform-gain design on the allowed links: the guard of :func:`riskdesign.optimize` and a start.

Every uniform design r A (one common weight r on the links of the mask A,
and β) has A's eigenvectors and the eigenvalues r λ(A), so one
eigendecomposition serves the whole search (:func:`best_uniform`).  The
returned design of :func:`riskdesign.optimize` is never worse than it, and on
a symmetric mask (:func:`gaps_tie`: every uniform design has equal σ_i) it is
the candidate that the driver certifies before compiling the solver.
"""

from __future__ import annotations

import functools
import math
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from ..kernel.stability import max_stable_s1
from ..model.graph import unchecked_laplacian
from ..kernel.core import mode_variance
from ..kernel.velocity import velocity_mode_variance
from .evaluation import nonzero_modes, velocity_method
from .objective import objective_value
from .solver import quick_compiled
from .instance import HISTORY_COLUMNS, Instance, Run, true_values

__all__ = ["best_uniform", "mask_modes", "gaps_tie"]

#: points of the coarse grid in the gain coordinate before Brent (β fixed); spacing 2.5 in u
_BRENT_GRID = 25


def best_uniform(prob: Instance, modes: tuple | None = None, *, precise: bool = True) -> Run | None:
    r"""The best design with one common weight r on every allowed link (and β): the guard and a start.

    A two-variable problem (one with β fixed) solved on the host: for each β
    the feasible r form an interval :math:`[r_{lo}, r_{hi}(\beta)]` (Ξ ≤ Ξ_max
    below, budgets, k bounds and the stability margin above), mapped onto the
    real line; Nelder–Mead (or Brent with β fixed) minimises the true
    objective over it.  ``modes``: the mask's ``eigh`` (:func:`mask_modes`) if
    the caller has it.  The design r A has the eigenvectors of the mask's
    Laplacian A and the eigenvalues r λ(A), so one eigendecomposition serves
    the whole search and each evaluation is one call of the compiled mode
    variances (:func:`riskdesign.design.evaluation.modal_sigmas`, the same
    program as every other evaluation of a design); the value returned is
    re-evaluated like the solver's designs (:func:`true_values`).  None if
    no uniform design meets the constraints (a β below β0 is searched for
    first, :func:`_feasible_start`): a non-uniform design still may, and the
    driver goes on without the guard.
    """
    unit = prob.mask.astype(np.float64)
    c = prob.constraints
    lam_unit, q_unit = modes if modes is not None else mask_modes(prob)
    degree = unit.sum(axis=1)
    # Ξ of the unit design from the mask's eigenvalues at hand (Ξ = n Σ_j 1/λ_j)
    r_lo = max(prob.n * float(np.sum(1.0 / lam_unit[1:])) / c.xi_max if c.xi_max is not None else 0.0, c.k_min)
    caps = [c.k_max]
    if c.vehicle_budget is not None:
        caps.append(float(np.min(prob.budget_vector() / degree)))
    if c.total_budget is not None:
        caps.append(c.total_budget / float(prob.rows.size))
    cap = min(caps)
    # every uniform design r A has the modes of A with eigenvalues r λ(A): one eigh for the whole search, and
    # each evaluation (the design's r and β, its σ and the objective) is one call of one compiled program
    program = _uniform_program(prob, *nonzero_modes(lam_unit, q_unit), r_lo, cap)

    def objective(x):
        return float(program(x)[0])

    def design(x):
        """(r, β) of the search coordinates x, r None where no r is feasible at that β."""
        _, r, beta, usable = program(x)
        return (float(r) if bool(usable) else None), float(beta)

    x_start = _feasible_start(design, prob)
    if x_start is None:
        return None

    import scipy.optimize as so

    # precise: the design may be certified as the optimum (symmetric masks), whose KKT residual is proportional
    # to its distance from the uniform optimum: Nelder–Mead to 1e-5 in x, then Newton (_newton_polish) to ~1e-11
    # (all pairs n = 6-40: the same σ* to 1e-15 and KKT 1e-12..3e-11 as with Nelder–Mead to 1e-10, 128 instead
    # of ~200 evaluations); otherwise it is a start and the guard, for which 1e-4 in x is ~1e-10 in the objective
    # (measured at n = 20, range 1-3: 8e-11..1.4e-9 relative, 2.3-3x fewer evaluations)
    xatol = 1e-5 if precise else 1e-4
    if prob.free_beta:
        f0 = objective(x_start)
        fatol = 1e-11 if precise else 1e-9 * (abs(f0) if math.isfinite(f0) else 1.0)
        res = so.minimize(objective, x_start, method="Nelder-Mead",
                          options={"xatol": xatol, "fatol": fatol, "maxiter": 2000, "initial_simplex":
                                   x_start + np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 0.3]])})
        x = res.x
    else:
        # a coarse grid first, then Brent on the bracket of its best point: Brent's first points on (-30, 30)
        # (u = ±7.1) can both be +inf (the rate problem's cap σ_i <= Δ), and it then ended at an infinite value
        # although finite designs exist (β fixed, max_rate)
        grid = np.linspace(-30.0, 30.0, _BRENT_GRID)
        values = np.array([objective(np.array([u, 0.0])) for u in grid])
        best = int(np.argmin(values))
        bracket = (grid[max(best - 1, 0)], grid[min(best + 1, grid.size - 1)])
        # precise: Brent to 1e-9 (one variable: cheap), since at a kink of max σ the error is linear in xatol
        res = so.minimize_scalar(lambda u: objective(np.array([u, 0.0])), bounds=bracket, method="bounded",
                                 options={"xatol": 1e-9 if precise else xatol, "maxiter": 500})
        x = np.array([res.x if res.fun <= values[best] else grid[best], 0.0])
        res.nfev += grid.size
    nit, nfev = int(res.nit), int(res.nfev)
    if precise:
        free = 2 if prob.free_beta else 1   # with β fixed only the gain coordinate moves
        x_free, polish_evaluations = _newton_polish(lambda v: objective(np.concatenate([v, [0.0]])[:2]), x[:free])
        x = np.concatenate([x_free, [0.0]])[:2]
        nfev += polish_evaluations
    r, beta = design(x)
    # the reported value through the same evaluation as the solver's designs (the guard compares the two)
    value = true_values(prob, r * unit, beta)[2] if r is not None and r > 0 else math.inf
    return Run(w=r * unit, beta=beta, value=value, kkt=math.nan, status="uniform", iterations=nit,
                evaluations=nfev, history=np.zeros((0, HISTORY_COLUMNS)), multipliers=None)


def _feasible_start(design: Callable, prob: Instance) -> np.ndarray | None:
    """Search coordinates x = (0, v) of a β at which some uniform design is feasible, or None if there is none.

    x = 0 (β0) if it is feasible.  Otherwise only a lower β can help: the
    stable range of r, max_stable_s1(βτ)/(λ_max τ), grows as β falls
    (max_stable_s1 decreases on 0 < s2 < 1) and nothing else depends on β.
    So there is a feasible uniform design iff there is one at β_min; the
    start is then 0.5 below (in log β) the largest infeasible β found by
    bisection, or β_min if that is nearer.  With β fixed, None.
    """
    if design(np.zeros(2))[0] is not None:
        return np.zeros(2)
    v_lo = math.log(prob.beta_lo / prob.beta0)
    if not prob.free_beta or design(np.array([0.0, v_lo]))[0] is None:
        return None
    feasible, infeasible = v_lo, 0.0
    for _ in range(40):   # the boundary to ~1e-12 in log β
        middle = 0.5 * (feasible + infeasible)
        if design(np.array([0.0, middle]))[0] is None:
            infeasible = middle
        else:
            feasible = middle
    return np.array([0.0, max(v_lo, feasible - 0.5)])


def _uniform_program(prob: Instance, lam_nz: np.ndarray, u2: np.ndarray, r_lo: float, cap: float) -> Callable:
    """``evaluate(x) -> (objective, r, β, usable)`` of the uniform design at the search coordinates x (2,): one call.

    The constants (modes, bounds, risk constants) are bound here; the
    program is compiled once per mask size and objective
    (:func:`riskdesign.design.solver.quick_compiled`) and takes NumPy arrays.
    """
    c = prob.constraints
    links = float(prob.rows.size)
    scalars = {"beta0": prob.beta0, "beta_lo": prob.beta_lo, "beta_hi": prob.beta_hi, "r_lo": r_lo, "cap": cap,
               "tau": prob.tau, "m_min": c.m_min, "lam_max": float(lam_nz[-1]), "g": abs(prob.platoon.g),
               "links": links, "link_cost": float(np.sum(prob.rho_links)) if prob.rho_links is not None else 0.0}
    par = dict(prob.risk, temperature=prob.objective.temperature, mu=prob.objective.mu, rho=prob.objective.rho)
    leaves, treedef = jax.tree_util.tree_flatten((lam_nz, u2, scalars, par))
    leaves = [np.asarray(v, dtype=np.float64) for v in leaves]
    # one flat vector of constants, moved to the device once: each argument of a call costs ~1 µs to pass, a
    # NumPy one a copy, and the search makes ~70-200 calls of a program that runs for a few µs
    flat = jax.device_put(np.concatenate([v.ravel() for v in leaves]))
    static = {"terms": prob.objective.terms, "pair_index": prob.pair_index, "method": prob.options.method,
              "velocity": "rate" in prob.objective.quantities, "free_beta": prob.free_beta,
              "delayed": prob.tau > 0, "packing": (treedef, tuple(v.shape for v in leaves))}
    # the executable is looked up once: every call has the same shapes (the lookup costs more than the call)
    program = quick_compiled(_uniform_values, (np.zeros(2), flat), static)

    def evaluate(x: np.ndarray) -> tuple:
        # device arrays: a caller converts only what it reads (the search reads the objective alone)
        return program(np.asarray(x, dtype=np.float64), flat)

    return evaluate


def _unpack(flat, packing):
    """The constants packed by :func:`_uniform_program`: ``packing`` = (tree structure, leaf shapes)."""
    treedef, shapes = packing
    sizes = [math.prod(shape) for shape in shapes]
    offsets = np.cumsum([0, *sizes])
    return jax.tree_util.tree_unflatten(treedef, [flat[a:b].reshape(shape) for a, b, shape in
                                                  zip(offsets[:-1], offsets[1:], shapes)])


@functools.partial(jax.jit, static_argnames=("terms", "pair_index", "method", "velocity", "free_beta", "delayed",
                                             "packing"))
def _uniform_values(x, flat, *, terms, pair_index, method, velocity, free_beta, delayed, packing):
    r"""The true objective (:func:`~riskdesign.design.instance.modal_values`), r, β and whether r is feasible, at x (2,).

    x = (u, v): β = clip(β0 e^v, β_lo, β_hi) (β0 with β fixed) and
    r = r_lo + (r_hi(β) − r_lo)/(1 + e^{−u}), where r_hi(β) = min(caps,
    (max_stable_s1(βτ) − m_min)/(λ_max τ)) keeps the design inside S with the
    margin; ``+inf`` where no r is feasible at that β, where a mode is
    outside S or σ is not finite, and beyond the rate problem's cap.
    """
    lam, u2, s, par = _unpack(flat, packing)
    beta = jnp.clip(s["beta0"] * jnp.exp(x[1]), s["beta_lo"], s["beta_hi"]) if free_beta else s["beta0"]
    hi = s["cap"]
    if delayed:
        hi = jnp.minimum(hi, (max_stable_s1(beta * s["tau"]) - s["m_min"] * (1 + 1e-6)) / (s["lam_max"] * s["tau"]))
    r_design = s["r_lo"] + (hi - s["r_lo"]) / (1.0 + jnp.exp(-x[0]))
    usable = (hi > s["r_lo"]) & (r_design > 0)
    # outside the usable range the design is evaluated at a stand-in r, then discarded (no inf/NaN in the maths)
    r = jnp.where(usable, r_design, jnp.maximum(s["r_lo"], 1.0))
    lam_r = r * lam
    phi = mode_variance(lam_r, beta, s["tau"], method=method)
    sig = s["g"] * jnp.sqrt(jnp.maximum(u2 @ phi, 1e-300))
    ok = usable & jnp.all(jnp.isfinite(phi)) & jnp.all(jnp.isfinite(sig))
    sig_v = None
    if velocity:
        phi_v = velocity_mode_variance(lam_r, beta, s["tau"], method=velocity_method(method))
        sig_v = jnp.where(ok, s["g"] * jnp.sqrt(jnp.maximum(u2 @ phi_v, 1e-300)), 1.0)
        # the rate problem's σ_i <= Δ (modal_values)
        ok = ok & jnp.all(jnp.isfinite(phi_v)) & jnp.all(sig <= par["rate_cap"])
    xi = (lam.shape[0] + 1) * jnp.sum(1.0 / lam_r)   # Ξ = n Σ_j 1/λ_j over the n − 1 non-zero modes
    value = objective_value(jnp.where(ok, sig, 1.0), xi, r * s["links"], terms, par, pair_index, xp=jnp,
                            sigma_v=sig_v)
    return jnp.where(ok, value + r * s["link_cost"], jnp.inf), r_design, beta, usable


def mask_modes(prob: Instance) -> tuple:
    """``eigh`` of the mask's Laplacian (unit weights): the modes of every uniform design."""
    return np.linalg.eigh(unchecked_laplacian(prob.mask.astype(np.float64)))


def _newton_polish(fun: Callable, x: np.ndarray, *, steps: int = 4) -> tuple:
    """Newton steps with central differences on a 1- or 2-variable objective, kept while they lower it.

    Nelder–Mead (and Brent) stop where function values stop resolving the
    minimum, about sqrt(eps) ≈ 1e-8 from it in x; the KKT residual of the
    uniform design (:func:`_certified`) is proportional to that distance.
    Where the objective is smooth (on symmetric masks every σ_i ties, so the
    maximum is a smooth function) Newton's method with a difference gradient
    (step 1e-5: truncation and rounding errors both ~1e-11) and a difference
    Hessian (step 1e-3) goes on to ~1e-11; where it is not (a kink of the
    maximum) the first step fails to lower the objective (beyond round-off)
    and x is kept.
    Returns (x, evaluations).
    """
    x = np.asarray(x, dtype=np.float64)
    count = 1
    fx = fun(x)
    if not math.isfinite(fx):
        return x, count
    for _ in range(steps):
        grad, hess, used = _differences(fun, x, fx)
        count += used
        try:
            if np.any(np.linalg.eigvalsh(hess) <= 0):
                break
            step = -np.linalg.solve(hess, grad)
        except np.linalg.LinAlgError:
            break
        trial = x + step
        f_trial = fun(trial)
        count += 1
        # within 1e-8 of the minimum a Newton step lowers f by ~1e-16 relative, below rounding: accept a change
        # at round-off level (the solver does the same, solver._ROUNDOFF), or the last steps are never taken
        if not f_trial <= fx + 4e-16 * abs(fx):
            break
        x, fx = trial, f_trial
        if np.max(np.abs(step)) < 1e-12:
            break
    return x, count


def _differences(fun: Callable, x: np.ndarray, fx: float, h_grad: float = 1e-5, h_hess: float = 1e-3):
    """Central-difference gradient and Hessian of ``fun`` at x (1 or 2 variables); returns (g, H, evaluations)."""
    dim = x.size
    eye = np.eye(dim)
    grad = np.array([(fun(x + h_grad * e) - fun(x - h_grad * e)) / (2 * h_grad) for e in eye])
    hess = np.empty((dim, dim))
    for i in range(dim):
        hess[i, i] = (fun(x + h_hess * eye[i]) - 2 * fx + fun(x - h_hess * eye[i])) / h_hess**2
        for j in range(i):
            pp, pm = fun(x + h_hess * (eye[i] + eye[j])), fun(x + h_hess * (eye[i] - eye[j]))
            mp, mm = fun(x - h_hess * (eye[i] - eye[j])), fun(x - h_hess * (eye[i] + eye[j]))
            hess[i, j] = hess[j, i] = (pp - pm - mp + mm) / (4 * h_hess**2)
    return grad, hess, 2 * dim + 2 * dim + 4 * dim * (dim - 1) // 2


def gaps_tie(lam: np.ndarray, q: np.ndarray) -> bool:
    """Whether every uniform design r·A on the mask A gives equal σ_i (for all r and β).

    σ_i² = g² Σ_j φ(rλ_j) u_ij² with u = D Q (the gaps' differences of the
    mask's eigenvectors): equal for every φ iff, on every eigenvalue cluster
    C (an eigenspace), Σ_{j∈C} u_ij² is the same for all gaps i — true on
    symmetric masks (all pairs, a ring), where the uniform design can be the
    optimum of the full problem (:func:`_certified`).
    """
    lam, q = lam[1:], q[:, 1:]
    u2 = np.diff(q, axis=0) ** 2
    scale = max(float(lam[-1]), 1e-300)
    start = 0
    for j in range(1, lam.size + 1):
        if j == lam.size or lam[j] - lam[j - 1] > 1e-9 * scale:
            sums = u2[:, start:j].sum(axis=1)
            if np.ptp(sums) > 1e-9 * max(float(np.max(sums)), 1e-300):
                return False
            start = j
    return True
