"""Shared by the directed-platoon tests: the reference vertex of a pinned platoon, built from the definition.

A pin weight p_i on a noise-free reference is the same as an extra vertex n + 1 that every pinned vehicle
uses with weight p_i and that uses nobody (riskdesign.directed_sigma's ``pin``; a scalar pins the leader,
vehicle n).  Nothing here uses riskdesign.
"""

from __future__ import annotations

import numpy as np

__all__ = ["with_reference"]


def with_reference(w, pin) -> np.ndarray:
    """The (n + 1, n + 1) weights with the reference as the last vertex (``w`` itself if ``pin`` is None)."""
    w = np.asarray(w, dtype=float)
    if pin is None:
        return w
    n = w.shape[0]
    pins = np.asarray(pin, float) * (np.eye(n)[n - 1] if np.ndim(pin) == 0 else 1)   # a scalar pins the leader
    return np.block([[w, pins.reshape(n, 1)], [np.zeros((1, n + 1))]])
