"""Experiment kind ``evaluate``: σ, risks, Ξ and stability margins of one design."""

from __future__ import annotations

import numpy as np

import riskdesign as rd
from riskdesign.model.graph import unchecked_laplacian
from riskdesign.app.config import platoon_of
from riskdesign.app.runner import build_graph, risks_of, write_csv, write_json

__all__ = ["run", "evaluate_design", "write_design_outputs"]


def _delays(config) -> np.ndarray:
    """The delays a design is judged at: τ, or a delay interval's certification grid (``design.tau_grid``)."""
    platoon = platoon_of(config)
    if not platoon.is_interval:
        return np.array([platoon.tau])
    points = config.get("design", {}).get("tau_grid", rd.DesignOptions().tau_grid)
    return np.linspace(platoon.tau_min, platoon.tau_max, points)


def evaluate_design(weights, beta, config) -> dict:
    """σ, true risks, Ξ and the minimum stability margin of ``weights`` at ``beta``.

    For a delay interval (a delay-robust ``optimize``) each σ_i is its largest
    value on the interval's certification grid (the ``design.tau_grid`` delays
    on which :func:`riskdesign.optimize` certifies the design), the margin the
    smallest, and ``tau_worst`` the delay with the largest max σ: the
    worst case over the interval, pair by pair.
    """
    p = config["platoon"]
    delays = _delays(config)
    lam = np.linalg.eigvalsh(unchecked_laplacian(np.asarray(weights)))[1:]
    sigmas = np.stack([np.asarray(rd.sigma(weights, g=p["g"], tau=float(tau), beta=beta)) for tau in delays])
    margins = [float(np.min(rd.stability_margin(lam * tau, beta * tau))) if tau > 0 else float("inf")
               for tau in delays]
    sigma = np.max(sigmas, axis=0)
    out = {"sigma": sigma, **risks_of(sigma, config), "xi": float(rd.effective_resistance(weights)),
           "min_margin": min(margins), "beta": float(beta), "weights": weights}
    if delays.size > 1:
        out["tau_worst"] = float(delays[int(np.argmax(np.max(sigmas, axis=1)))])
    return out


def write_design_outputs(out_dir, stem, ev, config, *, extra_profiles=None) -> None:
    """pairs CSV, graph PNG, risk-profile PNG and GraphML of one evaluated design.

    ``extra_profiles`` maps a label (e.g. ``"start"``) to another evaluated
    design drawn beside this one in the risk profile (σ, collision and
    detachment risks, whichever are configured).
    """
    from riskdesign.app import plotting

    rows = [(i + 1, ev["sigma"][i],
             None if ev["collision"] is None else ev["collision"][i],
             None if ev["detachment"] is None else ev["detachment"][i]) for i in range(ev["sigma"].size)]
    write_csv(out_dir / f"{stem}_pairs.csv", ["pair", "sigma", "collision_risk", "detachment_risk"], rows)
    if config["output"]["graphml"]:
        rd.topologies.write_graphml(ev["weights"], out_dir / f"{stem}.graphml")
    if config["output"]["figures"]:
        plotting.save_figure(plotting.plot_graph(ev["weights"], beta=ev["beta"], xi=ev["xi"], title=f"{stem} graph"),
                             out_dir / f"{stem}_graph.png")
        designs = {label: {"sigma": other["sigma"], "collision": other["collision"],
                           "detachment": other["detachment"]} for label, other in (extra_profiles or {}).items()}
        designs[stem] = ev
        axes = plotting.plot_design_profiles(designs, title=f"{stem}: per pair of successive vehicles "
                                             "(∞: σ_i at or beyond the cut-off of Theorem 3, or unstable)")
        plotting.save_figure(axes, out_dir / f"{stem}_risk_profile.png")


def run(config, out_dir, *, quiet=False) -> dict:
    """Evaluate the configured graph at ``platoon.beta``."""
    weights = build_graph(config)
    ev = evaluate_design(weights, config["platoon"]["beta"], config)
    write_design_outputs(out_dir, "design", ev, config)
    summary = {"experiment": "evaluate", "max_sigma": float(ev["sigma"].max()), "xi": ev["xi"],
               "min_margin": ev["min_margin"]}
    if ev["collision"] is not None:
        summary["max_collision_risk"] = float(np.max(ev["collision"]))
    write_json(out_dir / "results.json", {**summary, **{k: v for k, v in ev.items() if k != "weights"}})
    return summary
