"""Process-wide settings: float64 enforcement and single-threaded BLAS.

float64
-------
riskdesign computes in float64 whatever the user's JAX setting.  Two things
make that so:

1. importing :mod:`riskdesign` turns on ``jax_enable_x64`` (``jax.config``);
2. every public entry point calls :func:`ensure_float64` before it builds
   arrays, so a user who switched x64 off after importing riskdesign gets it
   switched back on (with a one-time warning) instead of silent float32.

Arrays created by riskdesign are therefore always ``float64``; inputs given
as float32 are promoted.

BLAS threads
------------
Importing riskdesign limits the BLAS/LAPACK libraries loaded in the process
(NumPy's and SciPy's OpenBLAS, which JAX's CPU ``eigh`` also calls) to **one
thread** (:func:`limit_blas_threads`, through ``threadpoolctl``).  riskdesign's
matrices are small (n ≤ a few hundred vehicles) and factorised thousands of
times; on a machine whose cores are busy, OpenBLAS's own threads wait for
each other: measured on the 2-core development machine at load ≈ 5, one
120 × 120 ``eigh`` took 207 ms with OpenBLAS's default threads and 1.5 ms
with one, a 140× difference that made every design at n ≳ 100 minutes
slower (one thread is also as fast on an idle machine at these sizes).
``RISKDESIGN_BLAS_THREADS=N`` sets another number, ``RISKDESIGN_BLAS_THREADS=default``
keeps the libraries' own setting, and so does setting ``OPENBLAS_NUM_THREADS``,
``OMP_NUM_THREADS`` or ``MKL_NUM_THREADS`` yourself (your choice wins).
"""

from __future__ import annotations

import os
import warnings

import jax

__all__ = ["ensure_float64", "limit_blas_threads", "blas_threads_setting", "BLAS_THREADS_ENV"]

#: environment variable: number of BLAS threads, or "default" to keep the libraries' setting
BLAS_THREADS_ENV = "RISKDESIGN_BLAS_THREADS"
_USER_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")

_warned = False


def ensure_float64() -> None:
    """Make sure ``jax_enable_x64`` is on; re-enable it (warning once) if not.

    Examples
    --------
    >>> import jax
    >>> ensure_float64()
    >>> bool(jax.config.jax_enable_x64)
    True
    """
    global _warned
    if not jax.config.jax_enable_x64:
        jax.config.update("jax_enable_x64", True)
        if not _warned:
            _warned = True
            warnings.warn(
                "riskdesign re-enabled jax_enable_x64: its results are float64 "
                "by design (see riskdesign._config).",
                RuntimeWarning,
                stacklevel=3,
            )


def blas_threads_setting(environ=None) -> int | None:
    """The BLAS thread count riskdesign sets: 1, ``RISKDESIGN_BLAS_THREADS``, or None (keep the libraries' own).

    Examples
    --------
    >>> from riskdesign._config import blas_threads_setting
    >>> blas_threads_setting({}), blas_threads_setting({"RISKDESIGN_BLAS_THREADS": "2"})
    (1, 2)
    >>> blas_threads_setting({"RISKDESIGN_BLAS_THREADS": "default"}), blas_threads_setting({"OMP_NUM_THREADS": "4"})
    (None, None)
    """
    environ = os.environ if environ is None else environ
    value = environ.get(BLAS_THREADS_ENV, "").strip()
    if value.lower() == "default":
        return None
    if value:
        try:
            count = int(value)
        except ValueError:
            count = 0
        if count < 1:
            warnings.warn(f"{BLAS_THREADS_ENV}: expected an integer >= 1 or 'default', got {value!r}; using 1",
                          RuntimeWarning, stacklevel=2)
            return 1
        return count
    if any(name in environ for name in _USER_THREAD_VARIABLES):
        return None  # the user chose a thread count: keep it
    return 1


def limit_blas_threads() -> int | None:
    """Apply :func:`blas_threads_setting` to every BLAS library loaded (NumPy's, SciPy's); return the count set.

    SciPy's LAPACK (used by JAX's CPU ``eigh``) is loaded first so that it is
    limited too.  Without ``threadpoolctl`` nothing is changed.
    """
    count = blas_threads_setting()
    if count is None:
        return None
    try:
        import scipy.linalg  # noqa: F401  (loads SciPy's OpenBLAS, which JAX's CPU LAPACK calls)
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl is a dependency
        return None
    threadpool_limits(limits=count, user_api="blas")
    return count


jax.config.update("jax_enable_x64", True)
limit_blas_threads()
