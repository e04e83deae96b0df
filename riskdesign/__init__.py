"""riskdesign: risk of collision and detachment in delayed stochastic platoons.

Importing riskdesign turns on ``jax_enable_x64``; every public function
re-checks it (see :mod:`riskdesign._config`), so results are float64.

Public names are loaded lazily (PEP 562): ``import riskdesign`` is cheap and
each implementation module is imported on first use of one of its names.
"""

from __future__ import annotations

import importlib

from . import _config  # noqa: F401  (enables float64 before anything else)

__version__ = "0.1.0"

# public name -> implementation module (relative to this package).
# Add one line per public name; keep each module focused on one job.
_EXPORTS = {
    # errors
    "RiskDesignError": "errors",
    "InvalidArgumentError": "errors",
    "InvalidTypeError": "errors",
    "InvalidGraphError": "errors",
    "UnstableError": "errors",
    "ConfigError": "errors",
    "DivergenceError": "errors",
    "f_min": "limits", "sigma_star": "limits", "risk_limit_constant": "limits", "collision_risk_lower_bound": "limits", "inevitability_threshold": "limits", "OptimalDesign": "limits", "optimal_design": "limits", "vartheta": "limits", "xi_lower_bound": "limits", "xi_infimum": "limits", "f_m": "limits", "TradeoffBound": "limits", "tradeoff_bound": "limits", "rational_coefficients": "rational", "rational_error": "rational",  # limits + rational
    "kappa": "risk", "collision_risk": "risk", "detachment_risk": "risk",  # risk layer
    "collision_sigma_thresholds": "risk", "detachment_sigma_thresholds": "risk",
    "collision_probability": "risk", "detachment_probability": "risk",
    "JointProbability": "joint", "JointRisk": "joint", "RiskBounds": "joint", "joint_risk": "joint",  # joint risks
    "intersection_box": "joint", "union_box": "joint", "joint_risk_bounds": "joint", "joint_probability": "joint",
    "optimize": "design", "DesignResult": "design", "design_objective": "design", "frontier": "pareto", "FrontierResult": "pareto", "pareto_mask": "pareto", "run_experiment": "runner", "load_config": "config",  # design + experiments
    # kernel layer
    "f": "kernel",
    "mode_variance": "kernel",
    "in_stability_region": "stability",
    "max_stable_s1": "stability",
    "max_stable_s2": "stability",
    "stability_margin": "stability",
    "as_weights": "graph",
    "laplacian": "graph",
    "gap_covariance": "covariance",
    "sigma": "covariance",
    "effective_resistance": "covariance",
    "mode_report": "covariance",
    "check_platoon_parameters": "parameters",
    "Platoon": "parameters",
    "rightmost_roots": "roots",
    "simulate": "simulation", "SimulationResult": "simulation", "empirical_sigma": "simulation",
    "empirical_fraction": "simulation", "discrete_stationary_sigma": "simulation",
}

# submodules exposed as attributes, e.g. ``riskdesign.topologies.path``
_SUBMODULES = {"topologies", "spectral", "graph", "covariance", "parameters"}

__all__ = ["__version__", *_EXPORTS, *sorted(_SUBMODULES)]


def __getattr__(name: str):
    if name in _SUBMODULES:
        return importlib.import_module(f".{name}", __name__)
    if name in _EXPORTS:
        module = importlib.import_module(f".{_EXPORTS[name]}", __name__)
        value = getattr(module, name)
        globals()[name] = value  # cache: later lookups skip __getattr__
        return value
    raise AttributeError(f"module 'riskdesign' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
