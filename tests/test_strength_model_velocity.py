"""Strength tests of riskdesign.model.velocity (mutation testing, issue 16: tools/cosmic-ray/model_velocity.toml).

Each test compares a value with an independent reference (NumPy eigh + scipy quad of the
velocity integral in tests/em_exact.py, the delay-free closed form g^2/2 D L^+ D^T, the
documented parameter types); none compares with riskdesign's own earlier output.
"""

from __future__ import annotations

import inspect
import sys
import typing

import numpy as np
import pytest

import em_exact
import riskdesign as rd
from riskdesign.model import topologies
from riskdesign.model import velocity as model_velocity
from riskdesign.model.parameters import Platoon

PUBLIC = (model_velocity.velocity_gap_covariance, model_velocity.velocity_sigma, model_velocity.joint_gap_covariance)


@pytest.mark.parametrize("tau", [0.0, 0.1])
def test_model_velocity_joint_covariance_overflowing_variances_are_plus_inf(tau):
    """g^2 sigma_v^2 > DBL_MAX (sigma_v^2 from scipy quad / g^2/2 D L^+ D^T): correctly rounded +inf, never -inf/NaN."""
    w = np.asarray(topologies.path(3, 1.0)) + np.asarray(topologies.complete(3, 0.25))
    beta, g = 1.0, 1e160
    if tau == 0.0:
        lap = np.diag(w.sum(1)) - w
        d = np.diff(np.eye(3), axis=0)
        var_v = np.diag(d @ np.linalg.pinv(lap) @ d.T) / 2
    else:
        var_v = em_exact.continuous_velocity_sigma(w, g=1.0, tau=tau, beta=beta, periods=100) ** 2
    # exact variances g^2 var_v: beyond the largest float, so every diagonal entry rounds to +inf
    assert np.all(np.log10(var_v) + 2 * np.log10(g) > np.log10(sys.float_info.max))
    joint = np.asarray(rd.joint_gap_covariance(w, g=g, tau=tau, beta=beta))
    assert joint.shape == (4, 4)
    # one convention for the whole matrix (module docstring): +inf everywhere, like an unstable mode
    assert np.all(joint == np.inf), joint
    rates = np.asarray(rd.velocity_gap_covariance(w, g=g, tau=tau, beta=beta))
    assert np.all(np.diag(rates) == np.inf)


@pytest.mark.parametrize("fn", PUBLIC, ids=lambda f: f.__name__)
def test_model_velocity_signatures_are_the_documented_ones(fn):
    """The numpydoc types: platoon 'Platoon, optional' (hint Platoon | None); beta, g, tau, method keyword-only."""
    hints = typing.get_type_hints(fn)   # evaluates the (postponed) annotations
    assert hints["platoon"] == (Platoon | None)
    assert hints["method"] is str
    params = inspect.signature(fn).parameters
    assert [p for p in params] == ["weights", "platoon", "beta", "g", "tau", "method"]
    assert params["platoon"].default is None
    assert all(params[p].kind is inspect.Parameter.KEYWORD_ONLY for p in ("beta", "g", "tau", "method"))
