r"""Monte Carlo simulation of the delayed stochastic platoon (``eq: sys0``).

:func:`simulate` integrates the closed loop of ``eq: model0`` with the
feedback ``eq: feedback``,

.. math::

    d\mathbf x_t = \mathbf v_t\,dt, \qquad
    d\mathbf v_t = -L\,\mathbf v_{t-\tau}\,dt
                   - \beta L\,(\mathbf x_{t-\tau} - \mathbf d)\,dt
                   + g\,d\boldsymbol\xi_t,
    \qquad \mathbf d = d\,(1, 2, \dots, n)^T,

by the Euler--Maruyama recursion with step ``dt`` (``tau`` must be a whole
number ``m`` of steps)

.. math::

    \mathbf x_{k+1} = \mathbf x_k + \Delta t\,\mathbf v_k, \qquad
    \mathbf v_{k+1} = \mathbf v_k - \Delta t\,L\big(\mathbf v_{k-m}
        + \beta(\mathbf x_{k-m} - \mathbf d)\big)
        + g\sqrt{\Delta t}\,\boldsymbol\eta_k .

The module is :mod:`riskdesign.simulation.monte_carlo`; its public names are exported
at the top level (``riskdesign.simulate``, ``riskdesign.empirical_sigma``,
``riskdesign.discrete_stationary_sigma`` ...).

Contents
--------
:func:`simulate`
    batched, jit-compiled simulation with streaming statistics.
:func:`empirical_sigma`, :func:`empirical_fraction`
    estimates of :math:`\sigma_i` and of the time fraction in the collision
    or detachment set, with batch-means confidence intervals.
:func:`discrete_stationary_sigma`
    the exact stationary gap standard deviation of the Euler--Maruyama
    recursion itself (a discrete Lyapunov equation per Laplacian mode), to
    separate the time-step bias from sampling error.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import math
import os
import signal
import threading
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg
import scipy.stats
from tqdm.auto import tqdm

from .._config import ensure_float64
from .._resources import check_memory, memory_limit
from .._validation import as_float, check_integer, check_option, check_scalar
from ..errors import DivergenceError, InvalidArgumentError, InvalidTypeError, ResourceError
from ..model.graph import as_weights, unchecked_laplacian
from ..model.directed import as_directed_weights, directed_sigma, to_statespace
from ..kernel.core import mode_variance
from ..kernel.delay_system import delay_is_stable, delay_rightmost_roots
from ..model.parameters import Platoon, check_platoon_parameters, resolve_platoon
from ..kernel.stability import in_stability_region, stability_margin
from ..risk.specs import Collision, Detachment, resolve_events
from ._noise import noise_key
from .options import SimulationOptions, simulation_options
from ._scan import MAX_CHUNK_STEPS, PACK, Consts, TileState, compiled_chunk, complex_pairs

__all__ = [
    "SimulationResult",
    "Estimate",
    "simulate",
    "empirical_sigma",
    "empirical_fraction",
    "discrete_stationary_sigma",
    "merge_simulations",
    "clear_compiled",
    "METHODS",
]

# the exact discrete-time check (pre-run) is skipped above this delay line
_MAX_DISCRETE_CHECK = 400
# a run is declared divergent when |gap - d| exceeds this many scales
_BOUND_FACTOR = 1e4
# relative tolerance for "tau is an integer multiple of dt"
_STEP_TOL = 1e-9


# --------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class SimulationResult:
    r"""Output of :func:`simulate` (all arrays are NumPy float64).

    Attributes
    ----------
    times : ndarray (n_saved,) or None
        Saved times (``0, save_every*dt, ...``); None when ``save_every=None``.
    gaps : ndarray (n_paths, n_saved, n-1) or None
        Saved gaps :math:`y_i = x_{i+1} - x_i` at ``times``.
    gap_mean, gap_var : ndarray (n-1,)
        Mean and variance of each gap, pooled over paths and over the steps
        after the burn-in.
    collision_fraction : ndarray (n-1,)
        Fraction of (path, step) samples with :math:`y_i < d/c`.
    detachment_fraction : ndarray (n-1,)
        Fraction with :math:`y_i > a d - 1/h`.
    collision_crossings, detachment_crossings : ndarray (n-1,)
        Number of entries into the set, summed over paths (after burn-in).
    batch_start, batch_stop : ndarray (n_batches,)
        Time range of each batch (one scan chunk, after the burn-in).
    batch_count : ndarray (n_batches,)
        Samples (paths x steps) per batch.
    batch_sum, batch_sumsq, batch_collision, batch_detachment : ndarray (n_batches, n-1)
        Per-batch sums of :math:`y_i - d`, :math:`(y_i - d)^2` and counts
        in the two sets (the inputs of :func:`empirical_sigma`).
    path_sum, path_sumsq, path_collision, path_detachment : ndarray (n_paths, n-1)
        Per-path sums of :math:`y_i - d`, :math:`(y_i - d)^2` and counts in
        the two sets.
    n_samples : int
        Samples (paths x steps) after the burn-in.
    seed : int
        The seed of the run.
    params : dict
        Every parameter of the run (weights, g, tau, beta, d, dt, t_end,
        n_paths, burn_in, save_every, c, a, h, delay_steps, n_steps,
        batch_steps, x0, v0, and ``path_range`` (first, stop) and
        ``run_paths``: the paths ``first .. stop-1`` of a ``run_paths``-path
        run that this result holds; ``n_paths = stop - first``).

    Examples
    --------
    A result survives a JSON round trip (for a file or another process):

    >>> import json, numpy as np, riskdesign as rd
    >>> w = np.ones((3, 3)) - np.eye(3)
    >>> res = rd.simulate(w, g=1.0, tau=0.1, beta=1.0, d=1.0, t_end=5.0, dt=0.01, n_paths=4, seed=0)
    >>> back = rd.SimulationResult.from_dict(json.loads(json.dumps(res.to_dict())))
    >>> bool(np.array_equal(back.path_sum, res.path_sum)), back.params["path_range"]
    (True, (0, 4))
    """

    times: np.ndarray | None
    gaps: np.ndarray | None
    gap_mean: np.ndarray
    gap_var: np.ndarray
    collision_fraction: np.ndarray
    detachment_fraction: np.ndarray
    collision_crossings: np.ndarray
    detachment_crossings: np.ndarray
    batch_start: np.ndarray
    batch_stop: np.ndarray
    batch_count: np.ndarray
    batch_sum: np.ndarray
    batch_sumsq: np.ndarray
    batch_collision: np.ndarray
    batch_detachment: np.ndarray
    path_sum: np.ndarray
    path_sumsq: np.ndarray
    path_collision: np.ndarray
    path_detachment: np.ndarray
    n_samples: int
    seed: int
    params: dict

    def to_dict(self) -> dict:
        """Every field as JSON-safe values (arrays as lists, non-finite floats as strings); see :meth:`from_dict`."""
        from .._io import to_jsonable

        return to_jsonable({f.name: getattr(self, f.name) for f in dataclasses.fields(self)})

    @classmethod
    def from_dict(cls, data: dict) -> "SimulationResult":
        """The result whose :meth:`to_dict` is ``data`` (also after a JSON round trip: same floats)."""
        from .._io import from_jsonable

        def array(value):
            return None if value is None else np.asarray(from_jsonable(value), dtype=float)

        fields = {f.name: data[f.name] for f in dataclasses.fields(cls)}
        for name in _ARRAY_FIELDS:
            fields[name] = array(fields[name])
        params = {k: from_jsonable(v) for k, v in fields["params"].items()}
        for name in ("weights", "x0", "v0"):
            params[name] = np.asarray(params[name], dtype=float)
        if isinstance(params.get("beta"), list):
            params["beta"] = np.asarray(params["beta"], dtype=float)
        params["path_range"] = tuple(int(v) for v in params["path_range"])
        return cls(**{**fields, "params": params, "n_samples": int(fields["n_samples"]), "seed": int(fields["seed"])})


#: the array fields of a SimulationResult (None for times and gaps without save_every)
_ARRAY_FIELDS = ("times", "gaps", "gap_mean", "gap_var", "collision_fraction", "detachment_fraction",
                 "collision_crossings", "detachment_crossings", "batch_start", "batch_stop", "batch_count",
                 "batch_sum", "batch_sumsq", "batch_collision", "batch_detachment", "path_sum", "path_sumsq",
                 "path_collision", "path_detachment")


@dataclasses.dataclass(frozen=True)
class Estimate:
    """A Monte Carlo estimate with a confidence interval (arrays of shape (n-1,))."""

    estimate: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    level: float
    n_replicates: int
    method: str


# --------------------------------------------------------------------------
# argument handling
# --------------------------------------------------------------------------


def _delay_steps(tau: float, dt: float) -> int:
    """m with tau = m dt (tolerance-aware), else InvalidArgumentError."""
    ratio = tau / dt
    m = int(round(ratio))
    if abs(ratio - m) > _STEP_TOL * max(1.0, ratio):
        raise InvalidArgumentError(
            f"tau: expected an integer multiple of dt = {dt!r}, got tau = {tau!r} (tau/dt = {ratio!r})"
        )
    return m


def _history(spec, name, n, times, default):
    """Initial function on the grid ``times`` (m+1 points of [-tau, 0]) -> (m+1, n)."""
    if spec is None:
        spec = default
    if callable(spec):
        samples = [np.asarray(spec(float(t)), dtype=float) for t in times]
        bad = [v.shape for v in samples if v.size not in (1, n) or v.ndim > 1]
        if bad:
            raise InvalidArgumentError(f"{name}: expected a callable returning a scalar or an ({n},) array, got shape {bad[0]}")
        values = np.stack([np.broadcast_to(v.reshape(-1), (n,)) for v in samples])
    else:
        arr = np.asarray(as_float(spec, name))
        if arr.ndim <= 1 and arr.size in (1, n):
            values = np.broadcast_to(arr.reshape(-1), (len(times), n))
        elif arr.shape == (len(times), n):
            values = arr
        else:
            raise InvalidArgumentError(
                f"{name}: expected a scalar, an (n,) = ({n},) array, a ({len(times)}, {n}) history "
                f"on the grid -tau, -tau+dt, ..., 0, or a callable of t; got shape {arr.shape}"
            )
    if not np.all(np.isfinite(values)):
        raise InvalidArgumentError(f"{name}: expected finite initial values, got {float(values[~np.isfinite(values)][0])!r}")
    return np.array(values, dtype=float)


# --------------------------------------------------------------------------
# modes, stability, exact discrete-time covariance
# --------------------------------------------------------------------------


def _modes(weights):
    """Laplacian eigenvalues (ascending) and eigenvectors of validated weights."""
    w = np.asarray(as_weights(weights))
    lap = unchecked_laplacian(w)
    lam, q = np.linalg.eigh(lap)
    return lap, lam, q


_jit_in_region = jax.jit(in_stability_region)
_jit_margin = jax.jit(stability_margin)


def _padded(fn, s1, s2):
    """fn(s1, s2) with s1 padded to a power of two (few compiled shapes; a compiled call costs microseconds)."""
    size = 8 if len(s1) <= 8 else 1 << (len(s1) - 1).bit_length()
    padded = np.concatenate([s1, np.full(size - len(s1), s1[0] if len(s1) else 1.0)])
    return np.asarray(fn(padded, s2))[: len(s1)]


def _unstable_modes(lam, beta, tau):
    """Rows (j, lambda_j tau, beta tau, margin) of the modes j >= 2 outside S."""
    lam = np.asarray(lam[1:])
    if tau == 0:  # delay-free: every mode with lambda_j > 0 is stable
        stable = lam > 0
        margin = lambda: lam  # noqa: E731
    else:
        stable = _padded(_jit_in_region, lam * tau, beta * tau).astype(bool)
        margin = lambda: _padded(_jit_margin, lam * tau, beta * tau)  # noqa: E731  only for the message
    unstable = np.nonzero(~stable)[0]
    margins = margin() if unstable.size else None
    return [(j + 2, lam[j] * tau, beta * tau, float(margins[j])) for j in unstable]


def _describe(rows):
    return "; ".join(
        f"mode j={j}: lambda_j*tau={s1:.6g}, beta*tau={s2:.6g}, margin={mg:.3g}" for j, s1, s2, mg in rows
    )


def _mode_recursion(lam, beta, dt, m):
    """Matrix A of one mode's Euler-Maruyama recursion on (z_k, w_k, u_{k-1}, ..., u_{k-m}).

    u = w + beta z is the delayed signal; the state has dimension m + 2.
    """
    size = m + 2
    a = np.zeros((size, size))
    a[0, 0], a[0, 1] = 1.0, dt
    a[1, 1] = 1.0
    if m == 0:
        a[1, 0] -= dt * lam * beta
        a[1, 1] -= dt * lam
        return a
    a[1, m + 1] = -dt * lam
    a[2, 0], a[2, 1] = beta, 1.0  # u_k enters the delay line
    for row in range(3, size):
        a[row, row - 1] = 1.0
    return a


#: spectral radii this close to 1 are marginal to rounding (the stationary variance does not exist)
_MARGINAL_RADIUS = 1e-12


def _discrete_mode_variance(lam, beta, dt, m, g):
    """Stationary Var(z) of one mode under the recursion, inf if not stable."""
    a = _mode_recursion(lam, beta, dt, m)
    # a recursion marginal in exact arithmetic can round to a radius of 1 - 1e-16, and the Lyapunov
    # system is then singular (LinAlgError): within rounding of the unit circle counts as not stable
    if np.max(np.abs(np.linalg.eigvals(a))) >= 1.0 - _MARGINAL_RADIUS:
        return math.inf
    noise = np.zeros_like(a)
    noise[1, 1] = g * g * dt
    try:
        p = scipy.linalg.solve_discrete_lyapunov(a, noise)
    except np.linalg.LinAlgError:
        return math.inf
    return float(p[0, 0])


def _gap_coefficients(q):
    """c[i, j] = (e_{i+1} - e_i)^T q_j."""
    return q[1:, :] - q[:-1, :]


def discrete_stationary_sigma(weights, *, g, tau, beta, dt):
    r"""Exact stationary gap standard deviations of the Euler--Maruyama recursion.

    Parameters
    ----------
    weights : array_like (n, n) or networkx.Graph
        Communication weights (Assumption 1, see :func:`riskdesign.model.graph.as_weights`).
    g, tau, beta : float, keyword-only
        Noise intensity, delay and position gain.
    dt : float, keyword-only
        Time step; ``tau`` must be an integer multiple ``m`` of it.

    Returns
    -------
    ndarray (n-1,)
        :math:`\sigma_i^{(\Delta t)}`; ``inf`` for every gap when some mode of
        the recursion is not asymptotically stable (spectral radius >= 1).

    Raises
    ------
    InvalidArgumentError
        Bad parameter values, or ``tau`` not a multiple of ``dt``.
    InvalidGraphError
        If ``weights`` violates Assumption 1.

    Examples
    --------
    >>> import numpy as np, riskdesign as rd
    >>> w = np.ones((3, 3)) - np.eye(3)
    >>> s = rd.discrete_stationary_sigma(w, g=1.0, tau=0.0, beta=1.0, dt=1e-3)
    >>> np.round(s, 4).tolist()   # continuous value sqrt(2/(2*3**2*1)) = 0.3333
    [0.3335, 0.3335]

    Notes
    -----
    Per Laplacian mode :math:`(\lambda_j, q_j)` the recursion is linear in
    :math:`X_k = (z_k, w_k, u_{k-1}, \dots, u_{k-m})`, :math:`u = w + \beta z`,
    :math:`X_{k+1} = A X_k + B\eta_k` with :math:`B = g\sqrt{\Delta t}\,e_2`, so
    the stationary covariance solves :math:`P = APA^T + BB^T`
    (``scipy.linalg.solve_discrete_lyapunov``).  As in Theorem 2,
    :math:`\sigma_i^2 = \sum_{j\ge2} ((e_{i+1}-e_i)^Tq_j)^2 P_j[0,0]`.
    Its difference from Theorem 2 is the O(dt) time-step bias.
    """
    ensure_float64()
    p = check_platoon_parameters(g=g, tau=tau, beta=beta)
    g, tau, beta = (float(p[k]) for k in ("g", "tau", "beta"))
    dt = check_scalar(dt, "dt", ">0")
    m = _delay_steps(tau, dt)
    _, lam, q = _modes(weights)
    var = np.array([_discrete_mode_variance(lj, beta, dt, m, g) for lj in lam[1:]])
    if not np.all(np.isfinite(var)):
        return np.full(len(lam) - 1, np.inf)
    coef = _gap_coefficients(q)[:, 1:]
    return np.sqrt(coef**2 @ var)


def _continuous_sigma(lam, q, g, tau, beta):
    """Theorem 2 through :func:`riskdesign.mode_variance` (inf outside S)."""
    var = np.asarray(mode_variance(lam[1:], beta, tau))
    coef = _gap_coefficients(q)[:, 1:]
    return np.abs(g) * np.sqrt(coef**2 @ var)


def _check_before_run(lam, q, g, tau, beta, dt, m):
    """Raise DivergenceError for parameters outside S or an unstable recursion.

    Returns a gap scale (finite) used for the in-run divergence bound.
    """
    rows = _unstable_modes(lam, beta, tau)
    if rows:
        raise DivergenceError(
            "simulate: expected parameters inside the stability region S, got unstable "
            f"modes (the simulation would diverge): {_describe(rows)}"
        )
    if m <= _MAX_DISCRETE_CHECK:
        radius = [np.max(np.abs(np.linalg.eigvals(_mode_recursion(lj, beta, dt, m)))) for lj in lam[1:]]
        bad = [(j, lj, r) for j, (lj, r) in enumerate(zip(lam[1:], radius), start=2) if r >= 1.0]
        if bad:
            shown = "; ".join(f"mode j={j}: lambda_j*dt={lj * dt:.4g}, spectral radius={r:.6g}" for j, lj, r in bad)
            raise DivergenceError(
                f"dt: expected a step for which the Euler-Maruyama recursion is stable, got dt = {dt!r} "
                f"(all modes lie inside S but the discretisation diverges): {shown}; reduce dt"
            )
    return float(np.max(_continuous_sigma(lam, q, g, tau, beta)))


# --------------------------------------------------------------------------
# directed platoons (riskdesign.model.directed): one state space, no modes
# --------------------------------------------------------------------------

# the pre-run checks on the Euler-Maruyama matrix of the gap recursion, by its size N (m + 1):
# spectral radius up to this size, exact discrete covariance (the divergence scale) up to the smaller one
_MAX_DIRECTED_RADIUS = 600
_MAX_DIRECTED_LYAPUNOV = 200


def _is_directed(weights, beta, pin, eta) -> bool:
    """Whether ``simulate`` takes the directed route (else the symmetric, Theorem 2 one, unchanged)."""
    if pin is not None or np.ndim(beta) > 0:
        return True
    try:
        if np.any(np.asarray(eta, dtype=float) != 0):
            return True
    except (ValueError, TypeError):  # the directed validation names eta
        return True
    if hasattr(weights, "nodes") and hasattr(weights, "edges"):
        return bool(getattr(weights, "is_directed", lambda: False)())
    try:
        arr = np.asarray(weights, dtype=float)
    except (ValueError, TypeError):  # ragged or non-numeric: as_weights names the problem
        return False
    return arr.ndim == 2 and arr.shape[0] == arr.shape[1] and not np.array_equal(arr, arr.T)


class _Directed(NamedTuple):
    """A validated directed platoon: the vehicle matrices of the scan and the gap state space of the checks."""

    weights: np.ndarray  # (n, n), weights[i, j]: vehicle i uses vehicle j
    lap: np.ndarray  # L + diag(pin), L = diag(row sums) - weights: force = lap v + diag(beta) lap (x - d)
    beta: np.ndarray  # (n,)
    pin: np.ndarray | None  # (n,) weights on the reference (at the leader's target, v_r = 0)
    eta: np.ndarray | None  # (n,) actuator lags (all > 0), None: double integrators
    a0: np.ndarray
    a1: np.ndarray
    b: np.ndarray
    c: np.ndarray


def _directed(weights, g, tau, beta, eta, pin):
    """Validate as :func:`riskdesign.directed_sigma` does (weights, beta, eta, pin, reachability)."""
    ss = to_statespace(weights, g=g, tau=tau, beta=beta, eta=eta, pin=pin)
    w = np.asarray(as_directed_weights(weights))
    n = w.shape[0]
    eta = np.broadcast_to(np.asarray(as_float(eta, "eta"), dtype=float), (n,)).copy()
    beta = np.broadcast_to(np.asarray(as_float(beta, "beta"), dtype=float), (n,)).copy()
    lap = np.diag(w.sum(axis=1)) - w
    pin_vec = None
    if pin is not None:
        p = np.asarray(as_float(pin, "pin"), dtype=float)
        pin_vec = np.eye(n)[n - 1] * p if p.ndim == 0 else p.copy()
        lap = lap + np.diag(pin_vec)
    return _Directed(w, lap, beta, pin_vec, None if np.all(eta == 0) else eta,
                     *(np.asarray(x, dtype=float) for x in ss[:4]))


def _em_matrix(model: _Directed, dt, m):
    """Transition matrix of the gap recursion x_{k+1} = x_k + dt (A0 x_k + A1 x_{k-m}) on (x_k, ..., x_{k-m}).

    It is the scan's vehicle recursion in gap coordinates (the linear map of
    :mod:`riskdesign.model.directed`).
    """
    a0, a1 = model.a0, model.a1
    size = a0.shape[0]
    if m == 0:
        return np.eye(size) + dt * (a0 + a1)
    big = np.zeros((size * (m + 1), size * (m + 1)))
    big[:size, :size] = np.eye(size) + dt * a0
    big[:size, m * size:] += dt * a1
    big[size:, :-size] = np.eye(size * m)
    return big


def _describe_roots(model: _Directed, tau):
    """'' when the closed loop is exponentially stable, else its rightmost roots."""
    if delay_is_stable(model.a0, model.a1, tau):
        return ""
    roots = delay_rightmost_roots(model.a0, model.a1, tau, k=2)
    return "rightmost characteristic roots " + ", ".join(f"{complex(r):.4g}" for r in roots)


def _check_directed(model: _Directed, g, tau, beta, pin, dt, m):
    """Raise DivergenceError for an unstable closed loop or recursion; return a gap scale."""
    shown = _describe_roots(model, tau)
    if shown:
        raise DivergenceError(
            "simulate: expected a closed loop that is exponentially stable (every characteristic root with "
            f"Re s < 0, rd.delay_is_stable), got {shown} (the simulation would diverge)")
    size = model.a0.shape[0] * (m + 1)
    if size <= _MAX_DIRECTED_RADIUS:
        big = _em_matrix(model, dt, m)
        radius = float(np.max(np.abs(np.linalg.eigvals(big))))
        if radius >= 1.0:
            raise DivergenceError(
                f"dt: expected a step for which the Euler-Maruyama recursion is stable, got dt = {dt!r} "
                f"(the closed loop is stable but the discretisation diverges): spectral radius={radius:.6g}; "
                "reduce dt")
        if size <= _MAX_DIRECTED_LYAPUNOV:
            noise = np.zeros_like(big)
            noise[:model.b.shape[0], :model.b.shape[0]] = dt * model.b @ model.b.T
            cov = scipy.linalg.solve_discrete_lyapunov(big, noise)[:model.c.shape[1], :model.c.shape[1]]
            return float(np.sqrt(np.max(np.diag(model.c @ cov @ model.c.T))))
    return float(np.max(np.asarray(directed_sigma(model.weights, g=g, tau=tau, beta=model.beta, pin=pin))))


# --------------------------------------------------------------------------
# resources: memory and time, estimated before anything big is allocated
# --------------------------------------------------------------------------

# Throughput model of the compiled scan, seconds per step of a tile of T paths
# = overhead + T (a n + b n^2): measured on the 2-core AVX-512 Xeon of the
# project under a load of 6-8 (docs/simulate.md, "Memory and time model").
_STEP_OVERHEAD_SECONDS = 5e-6
_SECONDS_PER_VEHICLE_STEP = 1e-8
_SECONDS_PER_MATRIX_ENTRY = 6e-11
_COMPILE_SECONDS = 2.0
# the progress bar appears (progress=None) when the estimate exceeds this
_PROGRESS_AFTER_SECONDS = 2.0
# wall time of one compiled chunk: how soon Ctrl-C, divergence and progress are seen
_CHUNK_SECONDS = 0.25
# paths per tile: ~10^4 (vehicle, path) entries per step (measured optimum: 500-1000 paths at
# n = 10, 256 at n = 50) keep the working set near the L2 cache and the per-step overhead small
_TILE_ELEMENTS = 10_000
_MIN_TILE_PATHS = 256
# tiles run concurrently on up to this many threads (XLA releases the GIL); a run is split into
# more tiles for that only if each keeps at least _MIN_SPLIT_PATHS paths (100 paths on 2 threads,
# measured on 2 cores: n = 10 1.5x, n = 50 1.4x faster split in two tiles than as one; at 128
# the 100-path runs stayed on one thread)
_MAX_WORKERS = 4
_MIN_SPLIT_PATHS = 32
_FLOAT = 8.0


class _Plan(NamedTuple):
    """Static layout of a run: tiles of paths, chunks of steps, batches of chunks."""

    n: int
    n_paths: int
    m: int
    n_steps: int
    burn_steps: int
    save_every: int | None
    n_saved: int
    tile: int  # paths per tile (even)
    n_tiles: int
    workers: int  # tiles simulated at the same time
    chunk: int  # steps per compiled call
    n_chunks: int
    first_batch_chunk: int  # the chunk holding the end of the burn-in starts batch 0
    chunks_per_batch: int
    seconds: float  # estimated run time, without the compilation
    first_path: int = 0  # global number of this run's first path (a part of a larger run: path_range)


def _step_seconds(n, tile):
    return _STEP_OVERHEAD_SECONDS + tile * (_SECONDS_PER_VEHICLE_STEP * n + _SECONDS_PER_MATRIX_ENTRY * n * n)


def _workers(n_tiles):
    """Threads for the tiles: the CPUs this process may use, at most _MAX_WORKERS and n_tiles."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        cpus = os.cpu_count() or 1
    return max(1, min(_MAX_WORKERS, cpus, n_tiles))


def _memory_parts(n, n_paths, m, n_saved, tile, chunk, save_every, workers=1):
    """Estimated peak bytes per component (the dominant arrays times the copies the code makes)."""
    saved_rows = chunk // save_every + 2 if save_every else 0
    return {
        "matrices": 6 * n * n * _FLOAT,  # weights, Laplacian, eigenvectors, eigh workspace, device copy
        "history": 4 * (m + 1) * n * _FLOAT,  # x0, v0 and the forces on the history grid
        "delay": 3 * max(m, 1) * n * tile * workers * _FLOAT,  # delay line read, written, copied between passes
        "state": 16 * n * tile * workers * _FLOAT,  # positions, velocities, sums and temporaries of a tile
        "saved_chunk": 2 * saved_rows * (n - 1) * tile * workers * _FLOAT,
        "saved": n_saved * n_paths * (n - 1) * _FLOAT,  # the returned gaps
        "per_path": 12 * n_paths * (n - 1) * _FLOAT,  # per-path sums, their views and the result
    }


def _memory_refusal(parts, n, n_paths, m, n_saved):
    """(what, knob) of check_memory for the dominant component."""
    top = max(parts, key=parts.get)
    if top == "matrices":
        return f"n: {n} vehicles need dense {n}x{n} matrices", "n (the number of vehicles)"
    if top in ("saved", "saved_chunk"):
        return (f"save_every: saving {n_saved} times x {n_paths} paths x {n - 1} gaps",
                "save_every (or n_paths, t_end; save_every=None keeps streaming statistics only)")
    if top == "per_path":
        return f"n_paths: {n_paths} paths x {n - 1} gaps of per-path sums", "n_paths"
    return (f"dt: the delay line of one path holds tau/dt = {m} steps x {n} vehicles",
            "tau/dt (raise dt or lower tau), or n")


def _even(p):
    return 2 * max(1, math.ceil(p / 2))


def _choose_tile(n, n_paths, m, n_saved, chunk, save_every):
    """(paths per tile, tiles, threads): the speed optimum, split over the CPUs, shrunk to fit the memory limit."""
    tile = min(_even(max(_MIN_TILE_PATHS, _TILE_ELEMENTS // n)), _even(n_paths))
    spread = _even(math.ceil(n_paths / _workers(math.inf)))
    if spread >= _MIN_SPLIT_PATHS:  # one tile per thread rather than one big tile
        tile = min(tile, spread)
    memory = lambda t, w: _memory_parts(n, n_paths, m, n_saved, t, chunk, save_every, w)  # noqa: E731
    limit = memory_limit()
    workers = lambda t: _workers(math.ceil(n_paths / t))  # noqa: E731
    while tile > 2 and sum(memory(tile, workers(tile)).values()) > limit:
        tile = _even(tile // 2)
    threads = workers(tile) if sum(memory(tile, workers(tile)).values()) <= limit else 1  # last resort: 1 thread
    parts = memory(tile, threads)
    what, knob = _memory_refusal(parts, n, n_paths, m, n_saved)
    check_memory(sum(parts.values()), what=what, knob=knob)
    n_tiles = math.ceil(n_paths / tile)
    return _even(math.ceil(n_paths / n_tiles)), n_tiles, threads  # equal tiles


def _plan_run(n, n_paths, m, n_steps, burn_steps, save_every, n_batches, run_paths=None, first_path=0):
    """Tiles, chunks and batches of a run, checked against the memory limit.

    ``run_paths``: the whole run's paths when this is a part of it (``path_range``): the chunks, and so the
    batches, are those of the whole run, so that the parts merge into exactly its batches.
    """
    n_saved = 0 if save_every is None else n_steps // save_every + 1
    # pre-update states at steps 0 .. covered-1 are seen; the last save may be at step n_steps itself
    covered = max(n_steps, (n_saved - 1) * save_every + 1) if save_every else n_steps
    batch_target = math.ceil((n_steps - burn_steps) / n_batches)
    rough_tile = min(max(_MIN_TILE_PATHS, _TILE_ELEMENTS // n), (run_paths or n_paths) + 1)
    target = int(min(max(1, _CHUNK_SECONDS / _step_seconds(n, rough_tile)), batch_target, MAX_CHUNK_STEPS))
    chunk = _chunk_steps(target, m)
    tile, n_tiles, workers = _choose_tile(n, n_paths, m, n_saved, chunk, save_every)
    n_chunks = math.ceil(covered / chunk)
    # one thread's throughput (a shared machine may give no second core); compilation (~2 s) not included
    seconds = n_tiles * n_chunks * chunk * _step_seconds(n, tile)
    return _Plan(n, n_paths, m, n_steps, burn_steps, save_every, n_saved, tile, n_tiles, workers, chunk, n_chunks,
                 burn_steps // chunk, max(1, round(batch_target / chunk)), seconds, first_path)


def _chunk_steps(target, m):
    """Steps per chunk near ``target``: a multiple of the delay m, or a divisor of it (see _scan._chunk)."""
    if m == 0:
        return target
    if m <= target:
        return target - target % m
    small = [d for d in range(1, math.isqrt(m) + 1) if m % d == 0]
    divisor = max(d for d in small + [m // d for d in small] if d <= target)
    chunk = divisor if 8 * divisor >= target else m  # no useful divisor (e.g. m prime): one whole pass
    if chunk > MAX_CHUNK_STEPS:
        raise InvalidArgumentError(
            f"dt: expected tau/dt below {MAX_CHUNK_STEPS} or with a divisor near {target}, got tau/dt = {m}"
        )
    return chunk


def _check_path_range(path_range, n_paths):
    """(first, stop) of ``path_range`` (None: all paths), checked against ``n_paths``."""
    if path_range is None:
        return 0, n_paths
    try:
        first, stop = path_range
    except (TypeError, ValueError):
        raise InvalidArgumentError(f"path_range: expected (first, stop) or None, got {path_range!r}") from None
    first, stop = check_integer(first, "path_range[0]", low=0), check_integer(stop, "path_range[1]", low=1)
    if first % 2 or not first < stop <= n_paths:
        raise InvalidArgumentError(
            f"path_range: expected (first, stop) with an even first and 0 <= first < stop <= n_paths = {n_paths} "
            f"(paths are simulated in pairs), got {tuple(path_range)!r}"
        )
    return first, stop


# parameters that only describe how a part was laid out (they may differ between the parts of one run)
_LAYOUT_PARAMS = ("n_paths", "path_range", "tile_paths", "workers")


def merge_simulations(parts) -> SimulationResult:
    r"""The run whose consecutive path ranges ``parts`` are (results of :func:`simulate` with ``path_range``).

    Parameters
    ----------
    parts : sequence of SimulationResult
        Parts of one run (same parameters, seed, time batches), in path
        order with adjacent ``path_range``\ s (the first need not start at 0).

    Returns
    -------
    SimulationResult
        Per-path sums and saved gaps concatenated, batch sums and counts
        added, pooled statistics recomputed: the result of one
        :func:`simulate` call over the union of the ranges — counts, crossings
        and fractions exactly (each path sees the same noise and the same
        operations), sums, means and variances to rounding (a narrow tile's
        matrix products may round differently, and batch sums are added in
        another order: measured within 2e-14 of each array's largest entry).

    Raises
    ------
    InvalidTypeError
        A part is not a SimulationResult.
    InvalidArgumentError
        No parts, parts of different runs (naming the first differing
        parameter), or ranges that are not adjacent.

    Examples
    --------
    >>> import numpy as np, riskdesign as rd
    >>> w = np.ones((3, 3)) - np.eye(3)
    >>> run = dict(g=1.0, tau=0.1, beta=1.0, d=1.0, t_end=10.0, dt=0.01, n_paths=8, seed=3)
    >>> whole = rd.simulate(w, **run)
    >>> parts = [rd.simulate(w, **run, path_range=r) for r in [(0, 2), (2, 8)]]
    >>> merged = rd.merge_simulations(parts)
    >>> bool(np.allclose(merged.gap_var, whole.gap_var, rtol=1e-13)), merged.params["path_range"]
    (True, (0, 8))
    >>> bool(np.array_equal(merged.collision_fraction, whole.collision_fraction))
    True
    """
    from .._io import to_jsonable

    parts = list(parts)
    if not parts:
        raise InvalidArgumentError("parts: expected at least one SimulationResult, got none")
    for index, part in enumerate(parts):
        if not isinstance(part, SimulationResult):
            raise InvalidTypeError(f"parts[{index}]: expected a SimulationResult, got {type(part).__name__}")
    first = parts[0]
    for index, part in enumerate(parts[1:], start=1):
        for name in sorted(set(first.params) | set(part.params)):
            if name not in _LAYOUT_PARAMS and to_jsonable(first.params.get(name)) != to_jsonable(part.params.get(name)):
                raise InvalidArgumentError(f"parts[{index}]: a part of another run (params[{name!r}] differs from "
                                           "parts[0]'s)")
        if part.seed != first.seed:
            raise InvalidArgumentError(f"parts[{index}]: a part of another run (seed {part.seed} != {first.seed})")
        if not (np.array_equal(part.batch_start, first.batch_start) and np.array_equal(part.batch_stop, first.batch_stop)):
            raise InvalidArgumentError(f"parts[{index}]: other time batches than parts[0] (a part of another run)")
        if part.params["path_range"][0] != parts[index - 1].params["path_range"][1]:
            raise InvalidArgumentError(
                f"parts[{index}]: path_range {tuple(part.params['path_range'])} does not continue parts[{index - 1}]'s "
                f"{tuple(parts[index - 1].params['path_range'])} (give adjacent ranges in path order)")
    join = lambda name: np.concatenate([getattr(p, name) for p in parts])  # noqa: E731
    add = lambda name: sum(getattr(p, name) for p in parts)  # noqa: E731
    span = (first.params["path_range"][0], parts[-1].params["path_range"][1])
    params = {**first.params, "n_paths": span[1] - span[0], "path_range": span,
              "tile_paths": max(p.params["tile_paths"] for p in parts),
              "workers": max(p.params["workers"] for p in parts)}
    batches = (first.batch_start, first.batch_stop, add("batch_count"), add("batch_sum"), add("batch_sumsq"),
               add("batch_collision"), add("batch_detachment"))
    return _assembled(first.times, None if first.gaps is None else join("gaps"),
                      tuple(join(name) for name in ("path_sum", "path_sumsq", "path_collision", "path_detachment")),
                      (add("collision_crossings"), add("detachment_crossings")), batches, first.seed, params)


def _check_time(plan, max_seconds):
    seconds = plan.seconds + _COMPILE_SECONDS
    if max_seconds is not None and seconds > max_seconds:
        raise ResourceError(
            f"simulate: the run is estimated at {seconds:.3g} s ({plan.n_paths} paths x {plan.n_steps} steps x "
            f"{plan.n} vehicles) > max_seconds = {max_seconds:g}; lower n_paths or t_end, or raise dt, "
            "or raise max_seconds (None: no limit)"
        )


def _vehicle_count(weights):
    """n from the shape of ``weights`` without building anything (None if it cannot be read)."""
    if hasattr(weights, "number_of_nodes"):
        return int(weights.number_of_nodes())
    try:
        shape = np.shape(weights)
    except (ValueError, TypeError):  # ragged input: as_weights names the problem
        return None
    return int(shape[0]) if len(shape) == 2 else None


# --------------------------------------------------------------------------
# the host loop: tiles of paths, chunks of steps, Ctrl-C between chunks
# --------------------------------------------------------------------------


def clear_compiled() -> None:
    """Forget the compiled simulation chunks (their memory is freed; the next run compiles again)."""
    compiled_chunk.cache_clear()


class _Interrupt:
    """While active, Ctrl-C (SIGINT) only sets a flag: the running chunk finishes, then the loop stops.

    A second Ctrl-C interrupts at once.  Installed only in the main thread
    and only over Python's default handler (a caller's own handler is kept).
    """

    def __init__(self):
        self.pressed = False
        self._previous = None

    def __enter__(self):
        if threading.current_thread() is threading.main_thread() and \
                signal.getsignal(signal.SIGINT) is signal.default_int_handler:
            self._previous = signal.signal(signal.SIGINT, self._handler)
        return self

    def _handler(self, signum, frame):
        if self.pressed:
            raise KeyboardInterrupt("simulate: interrupted (second Ctrl-C)")
        self.pressed = True

    def __exit__(self, exc_type, exc, tb):
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
        if self.pressed and exc_type is None:  # Ctrl-C during the last chunk: still an interrupt, not a result
            raise KeyboardInterrupt("simulate: interrupted during the last chunk; no result returned")
        return False


def _unpack(packed):
    """(first, second) counts from first + PACK * second."""
    second = np.floor(packed / PACK)
    return packed - PACK * second, second


class _Totals:
    """Host-side sums: per path (all steps after the burn-in) and per batch (pooled over paths)."""

    def __init__(self, plan):
        self.plan = plan
        shape = (plan.n_paths, plan.n - 1)
        self.path = [np.zeros(shape) for _ in range(6)]  # dev, dev^2, in C, in D, entries C, entries D
        self.batches = {}

    def add(self, tile_index, chunk_index, sums):
        first = tile_index * self.plan.tile
        count = min(self.plan.tile, self.plan.n_paths - first)
        dev, dev2, counts, entries = (complex_pairs(s)[:, :count].T for s in sums)
        parts = (dev, dev2, *_unpack(counts), *_unpack(entries))
        for total, part in zip(self.path, parts):
            total[first:first + count] += part
        if chunk_index >= self.plan.first_batch_chunk:  # per tile: summed in tile order (reproducible)
            batch = (chunk_index - self.plan.first_batch_chunk) // self.plan.chunks_per_batch
            sums = self.batches.setdefault((batch, tile_index), [np.zeros(self.plan.n - 1) for _ in range(4)])
            for total, part in zip(sums, parts[:4]):
                total += part.sum(axis=0)

    def batch_table(self, dt):
        """(start, stop, count, sums, sumsq, collision, detachment) arrays of the non-empty batches."""
        p, rows = self.plan, []
        for b in sorted({key[0] for key in self.batches}):
            k0 = max((p.first_batch_chunk + b * p.chunks_per_batch) * p.chunk, p.burn_steps)
            k1 = min((p.first_batch_chunk + (b + 1) * p.chunks_per_batch) * p.chunk, p.n_steps)
            if k1 > k0:
                tiles = [self.batches[(b, t)] for t in range(p.n_tiles)]
                rows.append((k0 * dt, k1 * dt, float((k1 - k0) * p.n_paths), *(sum(col) for col in zip(*tiles))))
        return [np.array(col) for col in zip(*rows)]


def _check_divergence(tile, sums, t_now, bound, unstable_rows):
    """Raise DivergenceError on non-finite or exploding states of a tile."""
    e = complex_pairs(tile.e)
    finite = np.all(np.isfinite(e)) and np.all(np.isfinite(complex_pairs(tile.v)))
    finite = finite and all(np.all(np.isfinite(np.asarray(s))) for s in sums[:2])
    size = float(np.max(np.abs(np.diff(e, axis=0)))) if finite else math.inf
    if finite and size <= bound:
        return
    shown = unstable_rows() or "no mode lies outside S: the time step dt is too coarse (reduce dt)"
    raise DivergenceError(
        f"simulate: diverged at t = {t_now:.6g} (max |y_i - d| = {size:.3g} exceeds the bound {bound:.3g}); "
        f"unstable modes: {shown}"
    )


class _Run:
    """Runs a plan: tile by tile, chunk by chunk, with progress, Ctrl-C and divergence checks."""

    def __init__(self, plan, start, consts, dt, bound, unstable_rows, per_vehicle_beta=False, lag="none"):
        self.plan, self.start, self.consts, self.dt = plan, start, consts, dt
        self.per_vehicle_beta, self.lag = per_vehicle_beta, lag
        self.bound, self.unstable_rows = bound, unstable_rows
        self.totals = _Totals(plan)
        shape = (plan.n_paths, plan.n_saved, plan.n - 1)
        self.gaps = np.empty(shape) if plan.save_every else None
        self.lock, self.failed = threading.Lock(), False

    def execute(self, show_progress, interrupt):
        """Every tile (concurrently on plan.workers threads); Ctrl-C and errors stop all of them at a chunk end."""
        p = self.plan
        rows = p.chunk // p.save_every + 2 if p.save_every else 1
        chunk = compiled_chunk(p.n, p.tile // 2, max(p.m, 1), m=p.m, length=p.chunk,
                               save_every=p.save_every, save_rows=rows, per_vehicle_beta=self.per_vehicle_beta,
                               lag=self.lag)
        with tqdm(total=p.n_tiles * p.n_steps, disable=not show_progress, desc="simulate",
                  unit="step", unit_scale=True, leave=False) as bar:
            run = lambda t: self._tile(chunk, t, interrupt, bar)  # noqa: E731
            if p.workers == 1:
                stops = [run(t) for t in range(p.n_tiles)]
            else:
                with concurrent.futures.ThreadPoolExecutor(p.workers) as pool:
                    stops = list(pool.map(run, range(p.n_tiles)))
        if any(stop is not None for stop in stops):
            step = min(stop for stop in stops if stop is not None)
            done = sum(stop is None for stop in stops)
            raise KeyboardInterrupt(
                f"simulate: interrupted at t = {step * self.dt:.6g} of t_end = {p.n_steps * self.dt:.6g} "
                f"({done} of {p.n_tiles} tiles of paths finished); no result returned"
            )

    def _tile(self, chunk, t, interrupt, bar):
        """Run tile t; return None, or the step at which Ctrl-C stopped it."""
        p = self.plan
        tile, consts = self.start(t), self.consts._replace(first_pair=jnp.int64((p.first_path + t * p.tile) // 2))
        for c in range(p.n_chunks):
            if interrupt.pressed or self.failed:
                return c * p.chunk
            tile, sums, saved = chunk(tile, consts, jnp.int64(c * p.chunk))
            sums = [np.asarray(s) for s in sums]
            try:
                _check_divergence(tile, sums, min((c + 1) * p.chunk, p.n_steps) * self.dt, self.bound,
                                  self.unstable_rows)
            except DivergenceError:
                self.failed = True  # the other tiles stop at their next chunk end
                raise
            self.totals.add(t, c, sums)
            if p.save_every:
                self._store(t, c, np.asarray(saved))
            with self.lock:
                bar.update(max(0, min(p.chunk, p.n_steps - c * p.chunk)))
        return None

    def _store(self, t, c, saved):
        """Saved gap deviations of chunk c: save j is the state at step j * save_every."""
        p = self.plan
        first_save = -(-c * p.chunk // p.save_every)
        last_save = min((c + 1) * p.chunk - 1, p.n_steps) // p.save_every
        count = max(0, min(last_save, p.n_saved - 1) - first_save + 1)
        paths = min(p.tile, p.n_paths - t * p.tile)
        rows = complex_pairs(saved[:count])[:, :, :paths]  # (save, gap, path)
        self.gaps[t * p.tile: t * p.tile + paths, first_save:first_save + count] = np.transpose(rows, (2, 0, 1))

    def result(self, seed, params, d):
        p, totals = self.plan, self.totals
        s1, s2, cc, cdt, xc, xd = totals.path
        times = None if not p.save_every else self.dt * p.save_every * np.arange(p.n_saved)
        return _assembled(times, None if self.gaps is None else self.gaps + d, (s1, s2, cc, cdt),
                          (xc.sum(axis=0), xd.sum(axis=0)), totals.batch_table(self.dt), seed, params)


def _assembled(times, gaps, path, crossings, batches, seed, params):
    """A SimulationResult from per-path sums, the crossings, the batch table (start, stop, count, 4 sums)."""
    s1, s2, cc, cdt = path
    start, stop, counts, b1, b2, bc, bd = batches
    count = float(counts.sum())
    mean_dev = s1.sum(axis=0) / count
    return SimulationResult(
        times=times, gaps=gaps, gap_mean=params["d"] + mean_dev, gap_var=s2.sum(axis=0) / count - mean_dev**2,
        collision_fraction=cc.sum(axis=0) / count, detachment_fraction=cdt.sum(axis=0) / count,
        collision_crossings=crossings[0], detachment_crossings=crossings[1],
        batch_start=start, batch_stop=stop, batch_count=counts,
        batch_sum=b1, batch_sumsq=b2, batch_collision=bc, batch_detachment=bd,
        path_sum=s1, path_sumsq=s2, path_collision=cc, path_detachment=cdt,
        n_samples=int(count), seed=int(seed), params=params,
    )


def _initial_tiles(lap, x_hist, v_hist, d_vec, beta, plan, directed=False, lag=False):
    """``start(t)``: the state of tile t (every path starts from the same history) and the initial gap scale."""
    e_hist = x_hist - d_vec
    if directed:  # rows: t = -tau, ..., 0 of L v + diag(beta) L e (beta a scalar or (n,))
        force_hist = v_hist @ lap.T + (e_hist @ lap.T) * beta
    else:
        force_hist = (v_hist + beta * e_hist) @ lap  # rows: t = -tau, ..., -dt, 0 (L symmetric)
    pairs, rows = plan.tile // 2, max(plan.m, 1)
    # fresh device arrays for every tile: the chunk takes (donates) its input state
    as_pairs = lambda a: jnp.array(np.broadcast_to((a * (1 + 1j))[..., None], a.shape + (pairs,)))  # noqa: E731

    def start(t):
        code = jnp.zeros((plan.n - 1, pairs), jnp.int8)  # nobody starts inside a set
        acc = as_pairs(np.zeros(plan.n)) if lag else None  # actuators start at rest
        return TileState(as_pairs(e_hist[-1]), as_pairs(v_hist[-1]), code, as_pairs(force_hist[:rows]), acc)

    return start, float(np.max(np.abs(np.diff(e_hist, axis=1)), initial=0))


def _show_progress(progress: bool | None, plan) -> bool:
    """The bar is shown when asked for, or (``None``) when the run is estimated to take more than 2 s."""
    return plan.seconds > _PROGRESS_AFTER_SECONDS if progress is None else progress


def _plan_checked(weights, n_paths, m, n_steps, burn_steps, save_every, n_batches, max_saved_bytes, max_seconds,
                  validate=as_weights, run_paths=None, first_path=0):
    """The run's plan, after the saved-gaps, memory and time guards (nothing big is allocated yet)."""
    n = _vehicle_count(weights)
    if n is None or n < 2:
        n = np.asarray(validate(weights)).shape[0]  # raises the precise error for bad input
    n_saved = 0 if save_every is None else n_steps // save_every + 1
    if n_saved * n_paths * (n - 1) * 8 > max_saved_bytes:
        raise InvalidArgumentError(
            f"save_every: expected a value keeping the saved gaps below max_saved_bytes = {max_saved_bytes:g}, "
            f"got save_every = {save_every} ({n_saved * n_paths * (n - 1) * 8} bytes); use a larger "
            "save_every or save_every=None (streaming statistics only)"
        )
    plan = _plan_run(n, n_paths, m, n_steps, burn_steps, save_every, n_batches, run_paths, first_path)
    _check_time(plan, max_seconds)
    return plan


#: event sets counted by :func:`simulate` when none are given
_DEFAULT_EVENTS = {"c": 1.0, "a": 2.0, "h": 1.0}


def simulate(weights, platoon: Platoon | None = None, *, beta, options: SimulationOptions | None = None,
             collision: Collision | None = None, detachment: Detachment | None = None, x0=None, v0=0.0,
             eta=0.0, pin=None, path_range=None, g=None, tau=None, d=None, c=None, a=None, h=None, **run):
    r"""Simulate the platoon ``eq: sys0`` by Euler--Maruyama on many paths at once.

    Parameters
    ----------
    weights : array_like (n, n), networkx.Graph or networkx.DiGraph
        Feedback gains :math:`k_{ij}` (Assumption 1).  A ``DiGraph`` or a
        non-symmetric matrix is a directed platoon
        (:mod:`riskdesign.model.directed`: ``weights[i, j]`` is the weight with
        which vehicle i + 1 uses vehicle j + 1, validated as by
        :func:`riskdesign.directed_sigma`, including the directed spanning
        tree); the force is then :math:`L\mathbf v + \mathrm{diag}(\beta)L(\mathbf x - \mathbf d)`
        with :math:`L = \mathrm{diag}(W\mathbf 1) - W`.
    platoon : Platoon
        Noise intensity g, a single delay τ (a multiple of ``dt``) and the
        target gap d (:math:`d_i = i d`); or give the keywords ``g, tau, d``.
    beta : float or array_like (n,), keyword-only
        Position gain, or per-vehicle gains :math:`\beta_i` (directed route).
    options : SimulationOptions, keyword-only
        Horizon ``t_end``, step ``dt``, ``n_paths``, ``seed`` (recorded in
        the result), ``burn_in``, ``save_every``, ``n_batches``,
        ``check_stability``, ``divergence_bound``, ``max_saved_bytes``,
        ``progress`` and ``max_seconds`` (see
        :class:`~riskdesign.SimulationOptions`).
    **run
        Or the same fields as keywords (``t_end=..., dt=..., n_paths=...,
        seed=...``): they build the :class:`~riskdesign.SimulationOptions`.
    x0, v0 : None, float, array_like or callable, keyword-only
        Initial functions on :math:`[-\tau, 0]`: a constant (scalar or (n,)),
        an (m+1, n) array on the grid :math:`-\tau, -\tau+\Delta t, \dots, 0`,
        or a callable ``t -> (n,)``.  ``x0=None`` is the target formation
        :math:`d(1, \dots, n)`; ``v0`` defaults to 0.
    collision, detachment : Collision, Detachment, optional, keyword-only
        The event sets counted: collision :math:`(-\infty, d/c)` and detachment
        :math:`(ad - 1/h, \infty)` (``eq: collisionevent``, ``eq: amputationevent``;
        their ``eps`` is not used).  Or the keywords ``c, a, h``; defaults
        c = 1, a = 2, h = 1.
    g, tau, d, c, a, h : float, keyword-only
        Keyword conveniences instead of ``platoon``, ``collision`` and
        ``detachment``.
    eta : float or array_like (n,), keyword-only
        Actuator lags :math:`\eta_i` (all 0: double integrators, default;
        all > 0: :math:`\eta\dot a = -a + u`, :math:`\dot v = a + g\xi`,
        actuators at rest at t = 0), as in :func:`riskdesign.directed_sigma`.
        Directed route.
    pin : None, float or array_like (n,), keyword-only
        Weights :math:`p_i` on a noise-free reference at the leader's target
        position, at rest (a float pins the leader only; gap statistics do not
        depend on the reference's speed), as in :func:`riskdesign.directed_sigma`:
        the matrix becomes :math:`L + \mathrm{diag}(p)`.  Directed route.
    path_range : (int, int) or None, keyword-only
        ``(first, stop)``: simulate only the paths ``first .. stop-1`` of the
        ``n_paths``-path run (``first`` even, ``0 <= first < stop <=
        n_paths``), with that run's noise and time batches, so that
        :func:`merge_simulations` of parts covering ``0 .. n_paths-1`` is the
        whole run (how ``riskdesign run --workers`` spreads one large Monte
        Carlo run).  None (default): every path.

    Returns
    -------
    SimulationResult

    Raises
    ------
    InvalidArgumentError
        Bad values (e.g. ``tau`` not a multiple of ``dt``, NaN anywhere,
        ``burn_in`` outside ``[0, t_end)``, a negative ``seed``, a too large
        saved array, a bad initial function), bad per-vehicle ``beta``,
        ``eta`` (e.g. some zero, some positive) or ``pin``.
    InvalidTypeError
        Wrong types (e.g. a non-integer ``n_paths``).
    InvalidGraphError
        ``weights`` violates Assumption 1 (directed: a bad entry, no directed
        spanning tree, or vehicles the pinned reference never reaches).
    ResourceError
        The estimated memory exceeds :func:`riskdesign.memory_limit` (half of
        the machine's memory by default; raise it with
        ``riskdesign.max_memory(...)`` or ``RISKDESIGN_MAX_MEMORY``), or the
        estimated time exceeds ``max_seconds``; the message names the knob.
    DivergenceError
        Parameters outside S, an unstable time step, or a diverging run; the
        message lists the unstable modes ``j, lambda_j*tau, beta*tau, margin``
        (directed: the rightmost characteristic roots).
    KeyboardInterrupt
        On Ctrl-C: the running chunk (about 0.25 s) finishes, then a one-line
        ``KeyboardInterrupt("simulate: interrupted at t = ...")`` is raised
        from this function (a second Ctrl-C interrupts at once).

    Examples
    --------
    >>> import numpy as np, riskdesign as rd
    >>> w = np.ones((3, 3)) - np.eye(3)
    >>> res = rd.simulate(w, g=1.0, tau=0.1, beta=1.0, d=1.0, t_end=20.0, dt=0.01,
    ...                   n_paths=64, seed=0, save_every=100)
    >>> res.gaps.shape, res.times[:3].tolist()
    ((64, 21, 2), [0.0, 1.0, 2.0])
    >>> rd.discrete_stationary_sigma(w, g=1.0, tau=0.1, beta=1.0, dt=0.01).round(3).tolist()
    [0.357, 0.357]
    >>> bool(np.all(np.abs(np.sqrt(res.gap_var) - 0.357) < 0.05))
    True

The same run from typed objects (the keywords above build them):

    >>> opts = rd.SimulationOptions(t_end=20.0, dt=0.01, n_paths=64, seed=0, save_every=100)
    >>> again = rd.simulate(w, rd.Platoon(g=1.0, tau=0.1, d=1.0), beta=1.0, options=opts)
    >>> bool(np.array_equal(again.gaps, res.gaps))
    True

    A directed platoon (predecessor following, per-vehicle gains):

    >>> pf = rd.topologies.pf(3, 1.0)
    >>> res = rd.simulate(pf, g=1.0, tau=0.1, beta=[0.5, 0.6, 0.7], d=1.0, t_end=50.0, dt=0.01,
    ...                   n_paths=64, seed=0)
    >>> est = rd.empirical_sigma(res)
    >>> s = rd.directed_sigma(pf, g=1.0, tau=0.1, beta=[0.5, 0.6, 0.7])
    >>> bool(np.all((est.lower < s) & (s < est.upper)))
    True

    Notes
    -----
    The delayed term :math:`L(\mathbf v + \beta(\mathbf x - \mathbf d))` of
    each step is kept in a delay line of ``m = tau/dt`` rows.  Paths are
    simulated in tiles of about ``max(256, 10^4/n)`` paths (split so that each
    CPU, at most 4, runs one tile at a time), each through jit-compiled
    ``lax.scan`` chunks of about 0.25 s; at every chunk end the state is
    checked for non-finite values and growth, and Ctrl-C is honoured.  Memory
    is therefore bounded by the tiles in flight: about ``(3 m + 16) n`` floats
    per path of a tile, plus ``6 n^2`` floats of matrices, the saved gaps and
    ``12 (n - 1)`` floats per path of streaming sums; tiles shrink (down to 2
    paths) to fit the memory limit, and a run that does not fit even then is
    refused before anything is allocated (``docs/simulate.md``, "Memory and
    time model").

    Directed platoons (``docs/simulate.md``, "Directed platoons") take the
    same scan with the non-symmetric matrix; the pre-run checks are the
    rightmost characteristic roots of the gap system
    (:func:`riskdesign.delay_is_stable`) and the spectral radius of its
    Euler--Maruyama matrix (when it has at most 600 rows).  With a lag the
    actuator state :math:`a_{k+1} = a_k - (\Delta t/\eta)(a_k + F_{k-m})`
    is integrated with the same step.  Symmetric weights with a scalar
    ``beta``, no ``pin`` and no lag take the undirected route, exactly as
    before.

    Noise: Philox4x32-10 counter-based bits and a float64 Box--Muller
    transform computed inside the scan (:mod:`riskdesign.simulation._noise`),
    keyed by ``seed``; the increments of path ``p`` depend only on ``seed``
    and ``p`` (not on ``n_paths``, tiles, chunks, ``save_every`` or
    ``n_batches``).  The streaming sums are float64 per path and batch.
    """
    ensure_float64()
    options = simulation_options(options, run)
    platoon = resolve_platoon(platoon, g=g, tau=tau, d=d, what="simulate")
    c, a, h = resolve_events(collision, detachment, c=c, a=a, h=h, defaults=_DEFAULT_EVENTS)
    directed = _is_directed(weights, beta, pin, eta)
    p = check_platoon_parameters(g=platoon.g, tau=platoon.scalar_tau("simulate"), beta=None if directed else beta,
                                 d=platoon.require_d("simulate"), c=c, a=a, h=h)
    g, tau, d, c, a, h = (float(p[k]) for k in ("g", "tau", "d", "c", "a", "h"))
    model = None
    if directed:  # the validation of rd.directed_sigma (weights, beta (n,), eta, pin, spanning tree)
        model = _directed(weights, g, tau, beta, eta, pin)
        beta = float(model.beta[0]) if np.all(model.beta == model.beta[0]) else model.beta
    else:
        beta = float(p["beta"])
    o = options
    dt, t_end, n_paths = o.dt, o.t_end, o.n_paths
    first_path, stop_path = _check_path_range(path_range, n_paths)
    m = _delay_steps(tau, dt)
    n_steps = max(1, math.ceil(t_end / dt - _STEP_TOL * t_end / dt))
    burn_steps = min(int(math.ceil(o.burn_in / dt - _STEP_TOL)), n_steps - 1)
    plan = _plan_checked(weights, stop_path - first_path, m, n_steps, burn_steps, o.save_every, o.n_batches,
                         o.max_saved_bytes, o.max_seconds, validate=as_directed_weights if directed else as_weights,
                         run_paths=n_paths, first_path=first_path)
    show_progress = _show_progress(o.progress, plan)
    return _simulate_planned(weights, plan, dict(g=g, tau=tau, beta=beta, d=d, c=c, a=a, h=h, dt=dt, pin=pin,
                                                 run_paths=n_paths), o.seed,
                             x0, v0, o.check_stability, o.divergence_bound, show_progress, model)


def _simulate_planned(weights, plan, par, seed, x0, v0, check_stability, bound, show_progress, model=None):
    """Everything after the argument and resource checks, with Ctrl-C deferred to the next chunk end."""
    with _Interrupt() as interrupt:
        return _simulate_interruptible(weights, plan, par, seed, x0, v0, check_stability, bound, show_progress,
                                       interrupt, model)


def _simulate_interruptible(weights, plan, par, seed, x0, v0, check_stability, bound, show_progress, interrupt,
                            model=None):
    """Modes and stability checks, history, the run, the result (``model``: a directed platoon)."""
    g, tau, beta, d, dt, m = par["g"], par["tau"], par["beta"], par["d"], par["dt"], plan.m
    if model is None:
        lap, lam, q = _modes(weights)
        scale = _check_before_run(lam, q, g, tau, beta, dt, m) if check_stability else 0.0
        unstable = lambda: _describe(_unstable_modes(lam, beta, tau))  # noqa: E731
        weight_matrix = np.asarray(as_weights(weights))
    else:
        lap = model.lap
        scale = _check_directed(model, g, tau, beta, par["pin"], dt, m) if check_stability else 0.0
        unstable = lambda: _describe_roots(model, tau)  # noqa: E731
        weight_matrix = model.weights
    hist_times = -tau + dt * np.arange(m + 1)
    d_vec = d * np.arange(1, plan.n + 1)
    x_hist = _history(x0, "x0", plan.n, hist_times, d_vec)
    v_hist = _history(v0, "v0", plan.n, hist_times, 0.0)
    eta = None if model is None else model.eta
    lag = "none" if eta is None else "uniform" if np.all(eta == eta[0]) else "per_vehicle"
    inv_eta = {"none": None, "uniform": lambda: jnp.float64(1.0 / eta[0]),
               "per_vehicle": lambda: jnp.asarray((1.0 / eta)[:, None])}[lag]
    start, init_dev = _initial_tiles(lap, x_hist, v_hist, d_vec, beta, plan, directed=model is not None,
                                     lag=eta is not None)
    bound = bound or _BOUND_FACTOR * (d + init_dev + (scale if math.isfinite(scale) else 0.0))
    per_vehicle = np.ndim(beta) > 0
    beta_const = jnp.asarray(np.asarray(beta, dtype=float)[:, None]) if per_vehicle else jnp.float64(beta)
    consts = Consts(jnp.asarray(lap), *(jnp.float64(x) for x in (dt, g * math.sqrt(dt))), beta_const,
                    *(jnp.float64(x) for x in (d / par["c"] - d, par["a"] * d - 1.0 / par["h"] - d)),
                    jnp.int64(plan.burn_steps), jnp.int64(plan.n_steps), jnp.asarray(noise_key(seed)), jnp.int64(0),
                    None if inv_eta is None else inv_eta())
    run = _Run(plan, start, consts, dt, bound, unstable, per_vehicle_beta=per_vehicle, lag=lag)
    run_paths = par.get("run_paths", plan.n_paths)
    run.execute(show_progress, interrupt)
    extra = {} if model is None else dict(directed=True, eta=0.0 if eta is None else eta, pin=model.pin,
                                          beta=beta if per_vehicle else float(beta))
    params = dict(weights=weight_matrix, **{k: par[k] for k in ("g", "tau", "beta", "d", "dt")},
                  t_end=plan.n_steps * dt, n_paths=plan.n_paths, burn_in=plan.burn_steps * dt,
                  path_range=(plan.first_path, plan.first_path + plan.n_paths), run_paths=run_paths,
                  save_every=plan.save_every, c=par["c"], a=par["a"], h=par["h"], delay_steps=m,
                  n_steps=plan.n_steps, batch_steps=plan.chunk * plan.chunks_per_batch,
                  n_batches=len(run.totals.batch_table(dt)[0]), x0=x_hist, v0=v_hist, tile_paths=plan.tile,
                  chunk_steps=plan.chunk, workers=plan.workers, noise="philox4x32-10 + box-muller (paths in pairs)")
    params.update(extra)
    return run.result(seed, params, d)


# --------------------------------------------------------------------------
# estimates with confidence intervals
# --------------------------------------------------------------------------


METHODS = ("auto", "paths", "batches")
# "auto" uses independent paths as replicates from this many paths on
_MIN_PATH_REPLICATES = 20


def _replicates(result, burn_in, method):
    """Replicate weights and sums: rows are paths or time batches.

    Returns (method, counts (R,), sums (R, n-1), sumsq, collision, detachment).
    """
    check_option(method, "method", METHODS)
    sim_burn = result.params["burn_in"]
    if burn_in is not None and float(burn_in) < sim_burn - 1e-12:
        raise InvalidArgumentError(
            f"burn_in: expected a time >= the simulation's burn_in = {sim_burn!r}, got {float(burn_in)!r}"
        )
    same_burn = burn_in is None or abs(float(burn_in) - sim_burn) <= 1e-9 * max(1.0, sim_burn)
    if method == "auto":
        method = "paths" if same_burn and result.params["n_paths"] >= _MIN_PATH_REPLICATES else "batches"
    if method == "paths":
        if not same_burn:
            raise InvalidArgumentError(
                f"burn_in: expected the simulation's burn_in = {sim_burn!r} with method='paths', got {float(burn_in)!r}"
            )
        if result.params["n_paths"] < 2:
            raise InvalidArgumentError("method: expected at least 2 paths for method='paths', got 1")
        counts = np.full(result.params["n_paths"], result.n_samples / result.params["n_paths"])
        return method, counts, result.path_sum, result.path_sumsq, result.path_collision, result.path_detachment
    keep = _kept_batches(result, sim_burn if burn_in is None else float(burn_in))
    return (method, result.batch_count[keep], result.batch_sum[keep], result.batch_sumsq[keep],
            result.batch_collision[keep], result.batch_detachment[keep])


def _kept_batches(result, burn_in):
    """Indices of the batches starting at or after ``burn_in``."""
    keep = np.nonzero(result.batch_start >= burn_in - 1e-9 * max(1.0, burn_in))[0]
    if keep.size < 2:
        raise InvalidArgumentError(
            f"burn_in: expected at least 2 batches after it, got {keep.size} (burn_in = {burn_in!r}, "
            f"batches start at {np.round(result.batch_start, 6).tolist()})"
        )
    return keep


def _replicate_interval(values, counts, level):
    """Weighted mean of replicate estimates ``values`` (R, k) and its t-interval half-width."""
    w = counts / counts.sum()
    mean = w @ values
    r = len(counts)
    var = (w**2) @ (values - mean) ** 2 * r / (r - 1)
    half = scipy.stats.t.ppf(0.5 + level / 2, r - 1) * np.sqrt(var)
    return mean, half


def _check_level(level):
    level = float(level)
    if not 0 < level < 1:
        raise InvalidArgumentError(f"level: expected a value in (0, 1), got {level!r}")
    return level


def _check_result(result):
    if not isinstance(result, SimulationResult):
        raise InvalidTypeError(f"result: expected a SimulationResult, got {type(result).__name__}")


def empirical_sigma(result, *, burn_in=None, level=0.99, method="auto"):
    r"""Empirical :math:`\sigma_i` with a confidence interval that respects autocorrelation.

    Parameters
    ----------
    result : SimulationResult
        Output of :func:`simulate`.
    burn_in : float, optional, keyword-only
        Use only the time batches starting at or after this time (default:
        the simulation's burn-in; it cannot be smaller).
    level : float, keyword-only
        Confidence level of the interval, default 0.99.
    method : {"auto", "paths", "batches"}, keyword-only
        Replicates for the interval: the independent paths (their time
        averages), or time batches pooled over paths (batch means).
        ``"auto"``: paths when there are >= 20 and ``burn_in`` is the
        simulation's, else batches.

    Returns
    -------
    Estimate
        ``estimate``, ``lower``, ``upper`` (arrays (n-1,)), ``level``,
        ``n_replicates``, ``method``.

    Raises
    ------
    InvalidArgumentError
        ``burn_in`` earlier than the simulation's (or different from it with
        ``method="paths"``), fewer than 2 replicates, an unknown ``method``
        or ``level`` outside (0, 1).
    InvalidTypeError
        If ``result`` is not a :class:`SimulationResult`.

    Examples
    --------
    >>> import numpy as np, riskdesign as rd
    >>> w = np.ones((3, 3)) - np.eye(3)
    >>> res = rd.simulate(w, g=1.0, tau=0.0, beta=1.0, d=1.0, t_end=40.0, dt=0.01,
    ...                   n_paths=64, seed=1)
    >>> est = rd.empirical_sigma(res)
    >>> est.method, bool(np.all((est.lower < 0.3335) & (0.3335 < est.upper)))
    ('paths', True)

    Notes
    -----
    With replicate weights :math:`N_r` and sums :math:`S_{1,r}, S_{2,r}` of
    :math:`y_i - d`, :math:`\hat\mu = \sum S_1/\sum N` and the replicate
    variances :math:`v_r = S_{2,r}/N_r - \hat\mu^2` average (weighted) to the
    pooled variance :math:`\hat v`.  Paths are independent, so the spread of
    their time averages accounts for the autocorrelation within a path
    exactly; time batches are nearly independent only when much longer than
    the correlation time (choose ``n_batches`` accordingly).  The interval
    :math:`\hat v \pm t_{R-1}\,\mathrm{se}` is mapped to :math:`\sigma` by
    the square root (clipped at 0).
    """
    ensure_float64()
    _check_result(result)
    level = _check_level(level)
    method, counts, sums, sumsq, _, _ = _replicates(result, burn_in, method)
    mu = sums.sum(axis=0) / counts.sum()
    var, half = _replicate_interval(sumsq / counts[:, None] - mu**2, counts, level)
    return Estimate(estimate=np.sqrt(np.maximum(var, 0.0)), lower=np.sqrt(np.maximum(var - half, 0.0)),
                    upper=np.sqrt(np.maximum(var + half, 0.0)), level=level, n_replicates=len(counts),
                    method=method)


def empirical_fraction(result, *, event="collision", burn_in=None, level=0.99, method="auto"):
    r"""Fraction of time spent in the collision or detachment set, with a CI.

    Parameters
    ----------
    result : SimulationResult
        Output of :func:`simulate`.
    event : {"collision", "detachment"}, keyword-only
        :math:`y_i < d/c` or :math:`y_i > ad - 1/h`.
    burn_in, level, method : keyword-only
        As in :func:`empirical_sigma`.

    Returns
    -------
    Estimate
        The estimate of :math:`P(y_i \in C)` (or ``D``) and its interval.

    Raises
    ------
    InvalidArgumentError
        Unknown ``event``, or see :func:`empirical_sigma`.
    InvalidTypeError
        If ``result`` is not a :class:`SimulationResult`.

    Examples
    --------
    >>> import numpy as np, riskdesign as rd
    >>> w = np.ones((3, 3)) - np.eye(3)
    >>> res = rd.simulate(w, g=1.0, tau=0.0, beta=1.0, d=1.0, t_end=40.0, dt=0.01,
    ...                   n_paths=64, seed=2, c=1.0)
    >>> est = rd.empirical_fraction(res, event="collision")   # P(y < d) = 1/2
    >>> bool(np.all((est.lower < 0.5) & (0.5 < est.upper)))
    True

    Notes
    -----
    In stationarity :math:`y_i \sim N(d, \sigma_i^2)`, so the fraction
    estimates :math:`\Phi((d/c - d)/\sigma_i)` (collision) and
    :math:`1 - \Phi((ad - 1/h - d)/\sigma_i)` (detachment).
    """
    ensure_float64()
    _check_result(result)
    check_option(event, "event", ("collision", "detachment"))
    level = _check_level(level)
    method, counts, _, _, col, det = _replicates(result, burn_in, method)
    hits = col if event == "collision" else det
    frac, half = _replicate_interval(hits / counts[:, None], counts, level)
    return Estimate(estimate=frac, lower=np.clip(frac - half, 0, 1), upper=np.clip(frac + half, 0, 1),
                    level=level, n_replicates=len(counts), method=method)
