"""Experiment kind ``sweep``: σ and risks of one graph over a grid of one parameter.

``sweep.parameter = scale`` multiplies all weights by a common gain r
(Example 1: risk is not monotone in r when τ > 0).

Resumable and parallel: each value is one unit of work (run in-process, or
on workers with ``--workers`` / ``--scheduler``) whose row is written atomically
to ``DIR/points/value_<index>.json`` (:func:`riskdesign.app.run_folder.run_units`);
``riskdesign run ... --resume`` computes only the missing (or corrupt) ones.
"""

from __future__ import annotations

import functools

import numpy as np

from riskdesign.app.kinds.evaluate import evaluate_design
from riskdesign.app.run_folder import Unit, count_units, fingerprint, run_units
from riskdesign.app.runner import build_graph, progress_bar, write_csv, write_json

__all__ = ["run", "sweep_point", "finished_units"]


def _config_at(config, name, value):
    out = {**config, "platoon": dict(config["platoon"])}
    if name in ("beta", "tau", "g", "d"):
        out["platoon"][name] = value
    return out


def sweep_point(config, start, value) -> dict:
    """One unit of work: σ (of ``sweep.pair`` or the maximum), collision risk, Ξ and margin at one value."""
    name, pair = config["sweep"]["parameter"], config["sweep"]["pair"]
    index = None if pair is None else min(pair) - 1
    cfg = _config_at(config, name, value)
    w = start * value if name == "scale" else start
    ev = evaluate_design(w, cfg["platoon"]["beta"], cfg)
    sig = ev["sigma"] if index is None else ev["sigma"][index:index + 1]
    risk = {}
    for kind in ("collision", "detachment"):
        r = ev[kind]
        risk[kind] = None if r is None else float(np.max(r if index is None else r[index:index + 1]))
    return {"value": float(value), "sigma": float(sig.max()), **risk, "xi": ev["xi"], "min_margin": ev["min_margin"]}


def _units(config) -> list:
    base = fingerprint({k: v for k, v in config.items() if k != "provenance"})
    return [Unit(f"value_{i:04d}", fingerprint({"config": base, "index": i, "value": v}), v)
            for i, v in enumerate(config["sweep"]["values"])]


def finished_units(config, out_dir) -> tuple:
    """(finished values on disk, values of the sweep, noun) for the interruption message."""
    total = len(config["sweep"]["values"])
    return min(count_units(out_dir, "value_*.json"), total), total, "sweep values"


def run(config, out_dir, *, quiet=False, pool=None) -> dict:
    """Evaluate the configured graph at every value of ``sweep.parameter`` (the values run on ``pool``)."""
    from riskdesign.app import plotting

    name, values, pair = config["sweep"]["parameter"], config["sweep"]["values"], config["sweep"]["pair"]
    start = build_graph(config)
    index = None if pair is None else min(pair) - 1
    with progress_bar(len(values), desc="sweep", unit="value", quiet=quiet) as bar:
        points = run_units(out_dir, _units(config), functools.partial(sweep_point, config, start), progress=bar,
                           pool=pool, what="sweep values")
    rows = [(p["value"], p["sigma"], p["collision"], p["xi"], p["min_margin"]) for p in points]
    curves = {kind: [p[kind] for p in points] for kind in ("sigma", "collision", "detachment")}
    label = "pair" if index is not None else "max"
    write_csv(out_dir / "sweep.csv", [name, f"{label}_sigma", f"{label}_collision_risk", "xi", "min_margin"], rows)
    finite = [r for r in rows if np.isfinite(r[1])]
    best = min(finite, key=lambda r: r[1]) if finite else None
    summary = {"experiment": "sweep", "parameter": name, "points": len(values),
               "unstable_points": len(rows) - len(finite),
               "best_value": None if best is None else best[0], "best_sigma": None if best is None else best[1]}
    write_json(out_dir / "results.json", {**summary, "rows": rows})
    if config["output"]["figures"]:
        shown = {k: (None if any(x is None for x in v) else v) for k, v in curves.items()}
        what = f"pair {pair[0]}–{pair[1]}" if index is not None else "max over pairs"
        axes = plotting.plot_sweep(values, shown, parameter=name, series_label=what,
                                   title=f"sweep over {name}: {summary['unstable_points']} of {len(values)} "
                                         "points unstable (σ = ∞, drawn in the ∞ band)")
        plotting.save_figure(axes, out_dir / "sweep.png")
    return summary
