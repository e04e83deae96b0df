"""Experiment kind ``optimize``: design a platoon graph with :func:`riskdesign.optimize`.

The config's ``platoon``, ``risk`` and ``design`` sections become the typed
objects (:func:`riskdesign.app.config.platoon_of`, ...) that
:func:`riskdesign.optimize` takes; the start graph comes from ``graph``.
"""

from __future__ import annotations

import numpy as np

import riskdesign as rd
from riskdesign.app.config import (collision_of, constraints_of, detachment_of, objective_of, options_of,
                                   platoon_of)
from riskdesign.app.kinds.evaluate import evaluate_design, write_design_outputs
from riskdesign.app.run_folder import count_units, fingerprint, unit_map
from riskdesign.app.runner import allowed_mask, build_graph, progress_bar, write_csv, write_json

__all__ = ["run", "design_arguments", "finished_units"]

#: file names of the finished multistart solves in ``points/``
_START_PREFIX = "start"


def finished_units(config, out_dir) -> tuple:
    """(finished, total, noun) of the multistart solves, for the interrupted-run message."""
    total = config["design"]["n_starts"]
    return min(count_units(out_dir, f"{_START_PREFIX}_*.json"), total), total, "multistart solves"


def _start_key(config) -> str:
    """What a saved start solve depends on: the config without the runtime-only progress flag."""
    design = {k: v for k, v in config["design"].items() if k != "progress"}
    return fingerprint({**config, "design": design})


def design_arguments(config, start) -> dict:
    """Arguments of :func:`riskdesign.optimize` (and :func:`riskdesign.frontier`) from a validated config."""
    return dict(platoon=platoon_of(config), beta0=config["platoon"]["beta"], objective=objective_of(config),
                allowed=allowed_mask(config, start), collision=collision_of(config),
                detachment=detachment_of(config), constraints=constraints_of(config), options=options_of(config))


def run(config, out_dir, *, quiet=False, pool=None) -> dict:
    """Design from the configured start; write the start and the designed graph.

    The ``design.n_starts`` solves run on ``pool`` (``--workers`` / ``--scheduler``), same result; each
    is kept in ``out_dir/points/start_000.json``, ... as soon as it finishes, so ``--resume`` after a kill
    solves only the others.
    """
    from riskdesign.app import plotting

    start = build_graph(config)
    n_starts = config["design"]["n_starts"]
    # every start's solve is saved as it finishes (points/start_000.json, ...): a killed run resumes with them
    with progress_bar(n_starts, desc="optimize", unit="start", quiet=quiet or n_starts < 2) as bar:
        starts_on = unit_map(out_dir, _START_PREFIX, _start_key(config), pool=pool, progress=bar,
                             what="multistart solves", label_of=lambda s: s[0])
        result = rd.optimize(start, **design_arguments(config, start), map_starts=starts_on)
    before = evaluate_design(start, config["platoon"]["beta"], config)
    after = evaluate_design(result.weights, result.beta, config)
    write_design_outputs(out_dir, "start", before, config)
    write_design_outputs(out_dir, "design", after, config, extra_profiles={"start": before})
    result.save(out_dir / "design.json")
    write_csv(out_dir / "history.csv", ["iteration", "objective_scaled", "kkt_residual", "barrier_mu", "step"],
              [(i, *row) for i, row in enumerate(result.history.tolist())])
    if config["output"]["figures"]:
        note = (f"no interior-point iterations: the {result.start} design was certified as a KKT point "
                f"(E$_0$ = {result.kkt_residual:.1e}) without a solve" if result.converged else
                f"no interior-point iterations: the returned {result.start} design comes from the two-variable "
                f"uniform-gain search (E$_0$ = {result.kkt_residual:.1e})")
        plotting.save_figure(plotting.plot_convergence(result.history, empty_note=note), out_dir / "convergence.png")
    summary = {"experiment": "optimize", **result.summary(),
               "max_sigma_start": float(before["sigma"].max()), "sparsity": result.sparsity}
    for name in ("collision", "detachment"):
        if after[name] is not None:
            summary[f"max_{name}_risk_start"] = float(np.max(before[name]))
            summary[f"max_{name}_risk"] = float(np.max(after[name]))
    write_json(out_dir / "results.json", summary)
    return summary
