"""float64 enforcement.

riskdesign computes in float64 whatever the user's JAX setting.  Two things
make that so:

1. importing :mod:`riskdesign` turns on ``jax_enable_x64`` (``jax.config``);
2. every public entry point calls :func:`ensure_float64` before it builds
   arrays, so a user who switched x64 off after importing riskdesign gets it
   switched back on (with a one-time warning) instead of silent float32.

Arrays created by riskdesign are therefore always ``float64``; inputs given
as float32 are promoted.
"""

from __future__ import annotations

import warnings

import jax

__all__ = ["ensure_float64"]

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


jax.config.update("jax_enable_x64", True)
