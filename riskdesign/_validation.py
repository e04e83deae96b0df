"""Eager argument checks shared by the public API (tier one of validation).

Shape, type and option errors are raised here, before any computation.
Value checks run only on concrete inputs: under ``jit`` the arrays are
tracers and the value checks are skipped (results then follow the documented
``inf`` conventions instead).
"""

from __future__ import annotations

from typing import Any, Iterable

import jax
import jax.numpy as jnp
import numpy as np

from .errors import InvalidArgumentError, InvalidTypeError

__all__ = [
    "as_float",
    "is_concrete",
    "check_option",
    "check_value",
]


def is_concrete(x: Any) -> bool:
    """True when ``x`` holds concrete values (not a JAX tracer)."""
    return not isinstance(x, jax.core.Tracer)


def as_float(x: Any, name: str) -> jax.Array:
    """Convert ``x`` to a float64 JAX array or raise ``InvalidTypeError``."""
    if isinstance(x, (str, bytes)) or x is None:
        raise InvalidTypeError(f"{name}: expected a real number or array, got {x!r}")
    if isinstance(x, jax.core.Tracer):
        if not jnp.issubdtype(x.dtype, jnp.number) or jnp.issubdtype(x.dtype, jnp.complexfloating):
            raise InvalidTypeError(f"{name}: expected a real array, got dtype {x.dtype}")
        return x.astype(jnp.float64)
    try:
        arr = np.asarray(x)
    except Exception as exc:  # pragma: no cover - numpy raises many types
        raise InvalidTypeError(f"{name}: expected a real number or array, got {x!r}") from exc
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
        raise InvalidTypeError(f"{name}: expected a real number or array, got {x!r}")
    if np.iscomplexobj(arr):
        raise InvalidTypeError(f"{name}: expected a real number or array, got complex {x!r}")
    return jnp.asarray(arr, dtype=jnp.float64)


def check_option(value: Any, name: str, allowed: Iterable[str]) -> str:
    """Return ``value`` if it is one of ``allowed``, else raise."""
    allowed = list(allowed)
    if value not in allowed:
        raise InvalidArgumentError(f"{name}: expected one of {allowed}, got {value!r}")
    return value


def check_value(x: jax.Array, name: str, condition: str) -> None:
    """Check a value condition on a concrete array (skipped under jit).

    ``condition`` is one of ``"finite"``, ``">0"``, ``">=0"``, ``"!=0"``,
    ``">=1"``, ``"(0,1)"``.
    """
    if not is_concrete(x):
        return
    a = np.asarray(x)
    tests = {
        "finite": (np.isfinite(a), "a finite value"),
        ">0": (a > 0, "a value > 0"),
        ">=0": (a >= 0, "a value >= 0"),
        "!=0": (a != 0, "a non-zero value"),
        ">=1": (a >= 1, "a value >= 1"),
        "(0,1)": ((a > 0) & (a < 1), "a value in (0, 1)"),
    }
    ok, what = tests[condition]
    if not np.all(ok):
        bad = a[~ok] if a.ndim else a
        shown = bad.ravel()[0] if np.ndim(bad) else bad
        raise InvalidArgumentError(f"{name}: expected {what}, got {float(shown)!r}")
