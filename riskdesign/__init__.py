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

# public name -> implementation module (relative to this package), by layer.
# Add one line per public name; keep each module focused on one job.
_EXPORTS = {
    # shared primitives
    "RiskDesignError": "errors", "InvalidArgumentError": "errors", "InvalidTypeError": "errors",
    "InvalidGraphError": "errors", "UnstableError": "errors", "ConfigError": "errors",
    "DivergenceError": "errors",
    "ResourceError": "errors", "OutputError": "errors", "RiskDesignWarning": "errors", "max_memory": "_resources", "memory_limit": "_resources",
    # kernel layer
    "f": "kernel.core", "mode_variance": "kernel.core",
    "in_stability_region": "kernel.stability", "max_stable_s1": "kernel.stability",
    "max_stable_s2": "kernel.stability", "stability_margin": "kernel.stability",
    "rightmost_roots": "kernel.roots",
    "delay_covariance": "kernel.delay_system", "delay_h2": "kernel.delay_system",
    "delay_rightmost_roots": "kernel.delay_system", "delay_is_stable": "kernel.delay_system",
    "rational_coefficients": "kernel.rational", "rational_error": "kernel.rational",
    "f_v": "kernel.velocity", "velocity_mode_variance": "kernel.velocity",
    # model layer
    "as_weights": "model.graph", "laplacian": "model.graph", "vehicle_order": "model.graph",
    "gap_covariance": "model.covariance", "sigma": "model.covariance",
    "effective_resistance": "model.covariance", "mode_report": "model.covariance",
    "check_platoon_parameters": "model.parameters", "Platoon": "model.parameters",
    "directed_sigma": "model.directed", "directed_gap_covariance": "model.directed",
    "to_statespace": "model.directed",
    "velocity_gap_covariance": "model.velocity", "velocity_sigma": "model.velocity",
    "joint_gap_covariance": "model.velocity",
    # risk and limits layer
    "Collision": "risk.specs", "Detachment": "risk.specs",
    "kappa": "risk.value_at_risk", "collision_risk": "risk.value_at_risk",
    "detachment_risk": "risk.value_at_risk", "collision_sigma_thresholds": "risk.value_at_risk",
    "detachment_sigma_thresholds": "risk.value_at_risk", "collision_probability": "risk.value_at_risk",
    "detachment_probability": "risk.value_at_risk",
    "JointProbability": "risk.joint", "JointRisk": "risk.joint", "RiskBounds": "risk.joint",
    "joint_risk": "risk.joint", "intersection_box": "risk.joint", "union_box": "risk.joint",
    "joint_risk_bounds": "risk.joint", "joint_probability": "risk.joint",
    "f_min": "risk.limits", "sigma_star": "risk.limits", "risk_limit_constant": "risk.limits",
    "collision_risk_lower_bound": "risk.limits", "inevitability_threshold": "risk.limits",
    "OptimalDesign": "risk.limits", "optimal_design": "risk.limits", "vartheta": "risk.limits",
    "xi_lower_bound": "risk.limits", "xi_infimum": "risk.limits", "f_m": "risk.limits",
    "TradeoffBound": "risk.limits", "tradeoff_bound": "risk.limits",
    "crossing_level": "risk.rates", "crossing_rate": "risk.rates", "platoon_crossing_rate": "risk.rates",
    "log_crossing_rate": "risk.rates",
    "mean_time_between_events": "risk.rates", "event_probability_bound": "risk.rates",
    "platoon_event_probability_bound": "risk.rates", "EventRates": "risk.rates", "event_rates": "risk.rates",
    "f_v_infimum": "risk.rates", "sigma_v_star": "risk.rates", "rate_lower_bound": "risk.rates",
    "shortfall_var": "risk.tail", "avar": "risk.tail", "evar": "risk.tail",
    "CascadeRisk": "risk.tail", "cascade_risk": "risk.tail",
    # design and sweeps layer
    "optimize": "design.optimizer", "design_objective": "design.optimizer", "DesignResult": "design.result",
    "Objective": "design.problem", "DesignConstraints": "design.problem", "DesignOptions": "design.problem",
    "sigma_jacobian": "model.sensitivity",
    "frontier": "design.pareto", "FrontierResult": "design.pareto", "pareto_mask": "design.pareto",
    "optimize_directed": "design.directed", "DirectedDesignResult": "design.directed",
    "DirectedDesign": "design.directed",
    # simulation layer
    "simulate": "simulation.monte_carlo", "SimulationResult": "simulation.monte_carlo",
    "SimulationOptions": "simulation.options",
    "empirical_sigma": "simulation.monte_carlo", "empirical_fraction": "simulation.monte_carlo",
    "discrete_stationary_sigma": "simulation.monte_carlo", "merge_simulations": "simulation.monte_carlo",
    # experiments and CLI layer
    "run_experiment": "app.runner", "load_config": "app.config",
}

# submodules exposed as attributes, e.g. ``riskdesign.model.topologies.path``
_SUBMODULES = {"topologies": "model.topologies", "spectral": "model.spectral", "graph": "model.graph",
               "covariance": "model.covariance", "parameters": "model.parameters"}

__all__ = ["__version__", "clear_caches", *_EXPORTS, *sorted(_SUBMODULES)]


def clear_caches() -> None:
    """Free the compiled programs that JAX and riskdesign keep for reuse; later calls compile again.

    For long sessions that run many differently shaped problems (a notebook,
    ``riskdesign reproduce``): compiled executables are kept so that a repeat
    call is fast, and they add up to gigabytes.  Results do not change.

    Examples
    --------
    >>> import riskdesign as rd
    >>> rd.clear_caches()
    """
    import jax

    from .design.objective import build_nlp
    from .design.solver import clear_compiled as clear_solver
    from .simulation.monte_carlo import clear_compiled as clear_simulation

    clear_solver()
    build_nlp.cache_clear()
    clear_simulation()
    jax.clear_caches()


def __getattr__(name: str):
    if name in _SUBMODULES:
        return importlib.import_module(f".{_SUBMODULES[name]}", __name__)
    if name in _EXPORTS:
        module = importlib.import_module(f".{_EXPORTS[name]}", __name__)
        value = getattr(module, name)
        globals()[name] = value  # cache: later lookups skip __getattr__
        return value
    raise AttributeError(f"module 'riskdesign' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
