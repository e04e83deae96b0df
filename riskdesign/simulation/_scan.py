r"""The jit-compiled chunk of :func:`riskdesign.simulate`: Euler--Maruyama through ``lax.scan``.

Layout (why each choice, measured in ``docs/simulate.md``):

* **Paths in pairs as complex128.**  Arrays are ``(vehicle, pair)``; the real
  part is path ``2j``, the imaginary part path ``2j + 1``.  One Box--Muller
  transform then feeds two paths inside *one* fused elementwise loop (XLA on
  CPU does not fuse sibling outputs, so two separate float arrays would
  recompute the random bits for each), and the complex array has exactly the
  memory layout of the ``(vehicle, path)`` float array.  The force
  :math:`L(v + \beta e)` is two real matrix products (of the real and the
  imaginary part), never a complex one.
* **Delay line as scan input and output.**  The forces of the last ``m``
  steps are the ``xs`` of an inner scan over one delay pass and the new
  forces are its ``ys``: the old and the new buffer are different arrays, so
  XLA never copies the delay line (a ``dynamic_update_slice`` ring buffer
  read and written in the same loop body is copied whole every step: the
  step cost grew linearly with ``m``, 12 ms per step at m = 700).
* **One step per loop iteration**, noise generated in the same fusion as the
  velocity update (:mod:`riskdesign.simulation._noise`): unrolling makes XLA
  duplicate the noise computation into every consumer of the new velocity.
* **Streaming sums per chunk**: sum of :math:`y - d`, of :math:`(y - d)^2`, and
  the counts in C and D and the entries into them, packed two per float
  (``C + 2**26 D``, exact while a chunk has fewer than 2**26 steps).
"""

from __future__ import annotations

import functools
import platform
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ._noise import pair_normals

__all__ = ["MAX_CHUNK_STEPS", "PACK", "Consts", "TileState", "compiled_chunk", "complex_pairs", "pair_complex"]

#: counts of C and D share one float64: C + PACK * D
PACK = 2.0**26
#: a chunk never has more steps than this (so the packed counts stay exact)
MAX_CHUNK_STEPS = 2**25
# compiled chunks kept (one per shape and static layout; executables are small)
_CACHE_SIZE = 8


class TileState(NamedTuple):
    """Loop state of one tile of path pairs (complex128: real part even path, imaginary part odd path)."""

    e: jax.Array  # (n, pairs) position deviations x - d
    v: jax.Array  # (n, pairs) velocities
    code: jax.Array  # (n-1, pairs) int8 set membership at the previous step: 1 C, 2 D (even path); 4 C, 8 D (odd)
    ring: jax.Array  # (max(m, 1), n, pairs) forces L(v + beta e) of the last m steps, oldest first
    acc: jax.Array | None = None  # (n, pairs) actuator states a (actuator lag eta > 0), else None


class Consts(NamedTuple):
    """Run constants (arrays, so that one executable serves every run of the same shapes)."""

    lap: jax.Array  # (n, n) Laplacian
    dt: jax.Array
    noise_scale: jax.Array  # g sqrt(dt)
    beta: jax.Array  # () one gain, or (n, 1) per-vehicle gains
    thr_c: jax.Array  # d/c - d: y - d below it is in C
    thr_d: jax.Array  # a d - 1/h - d: y - d above it is in D
    first: jax.Array  # steps first <= k < stop enter the streaming sums
    stop: jax.Array
    key: jax.Array  # (2,) uint32 Philox key
    first_pair: jax.Array  # global index of the tile's first path pair
    inv_eta: jax.Array | None = None  # actuator lag: () or (n, 1) values 1/eta; None: double integrators


def pair_complex(real_paths: np.ndarray) -> np.ndarray:
    """(..., 2 pairs) float array -> (..., pairs) complex: path 2j -> real, 2j + 1 -> imaginary part."""
    arr = np.ascontiguousarray(real_paths, dtype=np.float64)
    return arr.view(np.complex128)


def complex_pairs(values) -> np.ndarray:
    """Inverse of :func:`pair_complex`: (..., pairs) complex -> (..., 2 pairs) float (a view)."""
    return np.ascontiguousarray(np.asarray(values)).view(np.float64)


def _cx(re, im):
    return jax.lax.complex(re, im)


def _accumulate(sums, code, e, weight, consts):
    """Add the step's gap statistics to the chunk sums; return them and the new membership code."""
    dev = e[1:] - e[:-1]
    dr, di = jnp.real(dev), jnp.imag(dev)
    in_c = (dr < consts.thr_c, di < consts.thr_c)
    in_d = (dr > consts.thr_d, di > consts.thr_d)
    as_float = lambda b: b.astype(jnp.float64)  # noqa: E731
    new = lambda b, bit: b & ((code & bit) == 0)  # noqa: E731  entered the set at this step
    counts = _cx(as_float(in_c[0]) + PACK * as_float(in_d[0]), as_float(in_c[1]) + PACK * as_float(in_d[1]))
    entries = _cx(as_float(new(in_c[0], 1)) + PACK * as_float(new(in_d[0], 2)),
                  as_float(new(in_c[1], 4)) + PACK * as_float(new(in_d[1], 8)))
    sums = (sums[0] + weight * dev, sums[1] + weight * _cx(dr * dr, di * di),
            sums[2] + weight * counts, sums[3] + weight * entries)
    code = (in_c[0].astype(jnp.int8) + 2 * in_d[0].astype(jnp.int8)
            + 4 * in_c[1].astype(jnp.int8) + 8 * in_d[1].astype(jnp.int8))
    return sums, code


def _force(lap, x):
    """L x for complex x, as two real products (XLA would otherwise do a complex GEMM)."""
    return _cx(lap @ jnp.real(x), lap @ jnp.imag(x))


def _step(consts, save_every, carry, force_old):
    """One Euler--Maruyama step of every pair (``eq: sys0``) plus the streaming sums and saved gaps."""
    (e, v, code, acc), sums, saved, k, save0 = carry
    weight = ((k >= consts.first) & (k < consts.stop)).astype(jnp.float64)
    sums, code = _accumulate(sums, code, e, weight, consts)
    if save_every:  # pre-update state of step k is the gap at time k dt; other steps write the spare last row
        row = jnp.where(k % save_every == 0, k // save_every - save0, saved.shape[0] - 1)
        saved = jax.lax.dynamic_update_index_in_dim(saved, e[1:] - e[:-1], row, 0)
    if consts.beta.ndim == 0:  # one gain: L (v + beta (x - d)) of eq: feedback, used m steps later
        x = _cx(jnp.real(v) + consts.beta * jnp.real(e), jnp.imag(v) + consts.beta * jnp.imag(e))
        force_new = _force(consts.lap, x)
    else:  # per-vehicle gains (column (n, 1)): L v + diag(beta) L (x - d), riskdesign.model.directed
        lv, le = _force(consts.lap, v), _force(consts.lap, e)
        force_new = _cx(jnp.real(lv) + consts.beta * jnp.real(le), jnp.imag(lv) + consts.beta * jnp.imag(le))
    if force_old is None:  # tau = 0
        force_old = force_new
    z_re, z_im = pair_normals(consts.key, k, e.shape, consts.first_pair)
    dt, s = consts.dt, consts.noise_scale
    e_next = _cx(jnp.real(e) + dt * jnp.real(v), jnp.imag(e) + dt * jnp.imag(v))
    if acc is None:
        v_next = _cx(jnp.real(v) - dt * jnp.real(force_old) + s * z_re,
                     jnp.imag(v) - dt * jnp.imag(force_old) + s * z_im)
        return ((e_next, v_next, code, acc), sums, saved, k + 1, save0), force_new
    # actuator lag (riskdesign.model.directed): eta a' = -a + u, v' = a + g xi, u = -force(t - tau)
    rate = dt * consts.inv_eta
    v_next = _cx(jnp.real(v) + dt * jnp.real(acc) + s * z_re, jnp.imag(v) + dt * jnp.imag(acc) + s * z_im)
    acc_next = _cx(jnp.real(acc) - rate * (jnp.real(acc) + jnp.real(force_old)),
                   jnp.imag(acc) - rate * (jnp.imag(acc) + jnp.imag(force_old)))
    return ((e_next, v_next, code, acc_next), sums, saved, k + 1, save0), force_new


def _full_passes(step, carry, ring, passes):
    """``passes`` times m steps, each reading the whole delay line (xs) and writing a new one (ys)."""

    def one_pass(state, _):
        carry, ring = state
        carry, ring = jax.lax.scan(step, carry, ring)
        return (carry, ring), None

    (carry, ring), _ = jax.lax.scan(one_pass, (carry, ring), None, length=passes)
    return carry, ring


def _part_pass(step, carry, ring, start, length):
    """``length`` steps reading rows ``start .. start+length-1`` of the delay line, then overwriting them."""
    block = jax.lax.dynamic_slice_in_dim(ring, start, length, axis=0)
    carry, fresh = jax.lax.scan(step, carry, block)
    return carry, jax.lax.dynamic_update_slice_in_dim(ring, fresh, start, axis=0)


def _chunk(tile, consts, k0, *, m, length, save_every, save_rows):
    """Integrate ``length`` steps from step ``k0``; return (tile, sums, saved gaps).

    The delay line holds the forces of steps ``k0 - m .. k0 - 1`` in the rows
    ``(k0 - m) mod m ..``; chunks are whole delay passes (``length`` a
    multiple of ``m``) or whole parts of one (``m`` a multiple of ``length``),
    so no chunk ever rotates the line.
    """
    n, pairs = tile.e.shape
    zeros = jnp.zeros((n - 1, pairs), jnp.complex128)
    saved = jnp.zeros((save_rows if save_every else 1, n - 1, pairs), jnp.complex128)
    save0 = (k0 + save_every - 1) // save_every if save_every else jnp.int64(0)
    step = functools.partial(_step, consts, save_every)
    carry = ((tile.e, tile.v, tile.code, tile.acc), (zeros,) * 4, saved, jnp.asarray(k0, jnp.int64), save0)
    ring = tile.ring
    if m == 0:
        carry, _ = jax.lax.scan(lambda c, _: step(c, None), carry, None, length=length)
    elif length % m == 0:
        carry, ring = _full_passes(step, carry, ring, length // m)
    elif m % length == 0:
        carry, ring = _part_pass(step, carry, ring, k0 % m, length)
    else:
        raise ValueError(f"chunk length {length} and delay steps {m}: one must divide the other")
    (e, v, code, acc), sums, saved, _, _ = carry
    return TileState(e, v, code, ring, acc), sums, saved


def _compiler_options():
    """512-bit vectors where the CPU has AVX-512 (1.5x faster here); XLA's default prefers 256."""
    flags = ""
    if platform.machine() == "x86_64":
        try:
            with open("/proc/cpuinfo", encoding="ascii", errors="replace") as handle:
                flags = handle.read()
        except OSError:  # pragma: no cover - not Linux
            pass
    return {"xla_cpu_prefer_vector_width": "512"} if " avx512f" in flags else {}


@functools.lru_cache(maxsize=_CACHE_SIZE)
def compiled_chunk(n: int, pairs: int, ring_rows: int, *, m: int, length: int, save_every, save_rows: int,
                   per_vehicle_beta: bool = False, lag: str = "none"):
    """The ahead-of-time compiled chunk for one layout (cached): ``f(tile, consts, k0)``.

    ``per_vehicle_beta``: ``consts.beta`` is an (n, 1) column of gains
    (force ``L v + diag(beta) L e``) instead of a scalar.  ``lag``: ``"none"``
    (double integrators), ``"uniform"`` (``consts.inv_eta`` a scalar) or
    ``"per_vehicle"`` (an (n, 1) column); with a lag the tile carries ``acc``.
    """
    spec = jax.ShapeDtypeStruct
    c128, f64 = jnp.complex128, jnp.float64
    tile = TileState(spec((n, pairs), c128), spec((n, pairs), c128), spec((n - 1, pairs), jnp.int8),
                     spec((ring_rows, n, pairs), c128), None if lag == "none" else spec((n, pairs), c128))
    inv_eta = {"none": None, "uniform": spec((), f64), "per_vehicle": spec((n, 1), f64)}[lag]
    scalar = spec((), f64)
    beta = spec((n, 1), f64) if per_vehicle_beta else scalar
    consts = Consts(spec((n, n), f64), scalar, scalar, beta, scalar, scalar, spec((), jnp.int64),
                    spec((), jnp.int64), spec((2,), jnp.uint32), spec((), jnp.int64), inv_eta)
    # the tile state is donated: the delay line is updated in place, not copied per chunk
    fn = jax.jit(functools.partial(_chunk, m=m, length=length, save_every=save_every, save_rows=save_rows),
                 donate_argnums=(0,))
    lowered = fn.lower(tile, consts, spec((), jnp.int64))
    options = _compiler_options()
    try:
        return lowered.compile(options) if options else lowered.compile()
    except (RuntimeError, ValueError):  # pragma: no cover - an XLA without this debug option
        return lowered.compile()
