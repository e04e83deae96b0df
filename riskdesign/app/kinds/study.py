r"""Experiment kind ``study``: optimal designs over a grid of platoon sizes, delays and link families.

A design study is many independent solves.  Each point of the grid
``study.n`` × ``study.tau`` × ``study.family`` is one *unit of work*
(:func:`riskdesign.app.run_folder.run_units`): it designs the platoon with
:func:`riskdesign.optimize` (the ``design`` section; the links that may carry
weight are those of the point's family) and, when ``study.frontier`` lists
μ values, traces the risk–connectivity frontier of that point with
:func:`riskdesign.frontier` — a chain warm-started from the point's own
design, so every chain is independent of the others.  Units run in this
process, or side by side with ``--workers N`` / ``--scheduler ADDRESS``
(:mod:`riskdesign.app.execution`) with the same results: a unit's random
starts use :func:`riskdesign.app.execution.task_seed` of the config's seed
and the unit's key, recorded in its output.

Families (links allowed, start weights ``graph.k`` on them):

``path``
    predecessor–follower links |i − j| = 1;
``range``
    a radio range: |i − j| ≤ ``study.range``;
``complete``
    all pairs.

Points with more than ``study.edges_max_n`` vehicles design one common gain
on the family's links and β (``parametrization: scale``; the per-link design
of hundreds of links is the expensive part), the others one weight per
link; each point records which.  The start is scaled into the stability
region when needed (largest Laplacian eigenvalue λ_max with λ_max τ below the
stability limit at the start gain).

Outputs: ``points/point_<index>.json`` (one per unit, atomic), ``study.csv``
(one row per point), ``results.json`` and ``study.png`` (optimal max σ
against n, one panel per delay, one line per family).
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import time
import warnings

import numpy as np

import riskdesign as rd
from riskdesign.app.config import DESIGN, Field, collision_of, constraints_of, objective_of, options_of, platoon_of
from riskdesign.app.execution import task_seed
from riskdesign.app.run_folder import Unit, count_units, fingerprint, run_units
from riskdesign.app.runner import progress_bar, write_csv, write_json

__all__ = ["run", "check", "SECTIONS", "FAMILIES", "study_point", "study_units", "finished_units", "start_design"]

FAMILIES = ("path", "range", "complete")
STUDY = {
    "n": Field("list", item=Field("int", low=2), doc="platoon sizes"),
    "tau": Field("list", item=Field("float", low=0.0, low_open=True), doc="delays τ > 0"),
    "family": Field("list", default=list(FAMILIES), item=Field("choice", choices=FAMILIES),
                    doc="link families: path (successive vehicles), range (vehicles at most study.range apart), "
                        "complete (all pairs)"),
    "range": Field("int", default=2, low=1, doc="communication range r of the range family"),
    "edges_max_n": Field("int", default=50, low=2,
                         doc="points with more vehicles design one common gain on the family's links (and β)"),
    "frontier": Field("list", default=None, nullable=True, item=Field("float", low=0.0),
                      doc="μ values of each point's frontier chain (objective + μ Ξ), in sweep order; null (the "
                          "default) for none"),
}
SECTIONS = {"design": (DESIGN, False), "study": (STUDY, True)}


def check(config) -> None:
    """Cross-field rules: at least one point; the frontier needs a single delay per point (always true here)."""
    from riskdesign.errors import ConfigError

    study = config["study"]
    for key in ("n", "tau", "family"):
        if not study[key]:
            raise ConfigError(f"study.{key}: expected a non-empty list, got []")
    if len(set(study["family"])) != len(study["family"]):
        raise ConfigError(f"study.family: expected distinct families, got {study['family']}")
    if platoon_of(config).is_interval:
        raise ConfigError("platoon.tau: expected a single delay (the study's delays are study.tau)")


def _mask(family: str, n: int, r: int) -> np.ndarray:
    if family == "complete":
        return ~np.eye(n, dtype=bool)
    return rd.topologies.communication_range(n, 1 if family == "path" else min(r, n - 1))


def start_design(family: str, n: int, tau: float, k: float, beta: float, r: int) -> tuple:
    """(mask, start weights): ``k`` on the family's links, scaled down until the start lies in S at ``beta``."""
    mask = _mask(family, n, r)
    weights = np.where(mask, float(k), 0.0)
    lam_max = float(np.linalg.eigvalsh(rd.laplacian(weights))[-1])
    scale = 1.0
    # S at a fixed β τ is an interval of λ τ: halve the weights until the largest mode is inside (with room)
    while not bool(rd.in_stability_region(lam_max * scale * tau * 1.25, beta * tau)) and scale > 1e-6:
        scale /= 2
    return mask, weights * scale


def _point_config(config, n: int, tau: float) -> dict:
    return {**config, "platoon": {**config["platoon"], "n": int(n), "tau": float(tau)}}


def study_point(config, point: dict) -> dict:
    """One unit of work: design the point's platoon (and its frontier chain); a JSON-able record."""
    n, tau, family, seed = point["n"], point["tau"], point["family"], point["seed"]
    study = config["study"]
    cfg = _point_config(config, n, tau)
    platoon = platoon_of(cfg)
    mask, start = start_design(family, n, tau, config["graph"]["k"], cfg["platoon"]["beta"], study["range"])
    per_link = n <= study["edges_max_n"]
    constraints = constraints_of(cfg)
    if not per_link:
        constraints = dataclasses.replace(constraints, parametrization="scale")
    options = dataclasses.replace(options_of(cfg), seed=seed, progress=False)
    arguments = dict(platoon=platoon, beta0=cfg["platoon"]["beta"], objective=objective_of(cfg), allowed=mask,
                     collision=collision_of(cfg), constraints=constraints, options=options)
    began = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", rd.RiskDesignWarning)
        design = rd.optimize(start, **arguments)
        chain = None
        if study["frontier"]:
            chain = rd.frontier(design.weights, sweep="mu", values=study["frontier"],
                                **dict(arguments, beta0=design.beta))
    record = {"n": n, "tau": tau, "family": family, "seed": seed,
              "parametrization": "edges" if per_link else "scale", "links": int(mask.sum() // 2),
              "max_sigma": float(np.max(design.sigma)), "beta": float(design.beta), "xi": float(design.xi),
              "weight_range": [float(design.weights[mask].min()), float(design.weights[mask].max())],
              "max_collision_risk": None if design.collision_risk is None else float(np.max(design.collision_risk)),
              "converged": bool(design.converged), "stop_reason": design.stop_reason,
              "kkt_residual": float(design.kkt_residual), "start_max_sigma": float(np.max(rd.sigma(
                  start, g=platoon.g, tau=tau, beta=cfg["platoon"]["beta"]))),
              "warnings": sorted({" ".join(str(w.message).split())[:300] for w in caught}),
              "seconds": round(time.perf_counter() - began, 3)}
    if chain is not None:
        record["frontier"] = {"mu": list(map(float, chain.values)), "xi": chain.xi.tolist(),
                              "max_risk": chain.max_risk.tolist(), "risk_name": chain.risk_name,
                              "max_sigma": np.max(chain.sigma, axis=1).tolist(),
                              "converged": chain.converged.tolist()}
    return record


def study_units(config) -> list:
    """The grid's units in the order n, τ, family.

    Key: the config (without ``design.progress``) and the point; seed:
    :func:`~riskdesign.app.execution.task_seed` of the config's seed and the
    point (n, τ, family).
    """
    # --quiet switches the design layer's progress bars off: it must not change the keys
    stable = {k: v for k, v in config.items() if k != "provenance"}
    if "design" in stable:
        stable["design"] = {k: v for k, v in stable["design"].items() if k != "progress"}
    base = fingerprint(stable)
    study = config["study"]
    units = []
    for index, (n, tau, family) in enumerate(itertools.product(study["n"], study["tau"], study["family"])):
        point = {"n": int(n), "tau": float(tau), "family": family}
        # the seed depends on the point only: adding a point or a frontier value leaves the others' starts alone
        seed = task_seed(config["seed"], f"n={point['n']} tau={point['tau']!r} family={family}")
        units.append(Unit(f"point_{index:04d}", fingerprint({"config": base, "point": point}), {**point, "seed": seed},
                          label=f"n={point['n']} tau={point['tau']:g} family={family}"))
    return units


def finished_units(config, out_dir) -> tuple:
    """(finished points on disk, points of the study, noun) for the interruption message."""
    total = len(study_units(config))
    return min(count_units(out_dir, "point_*.json"), total), total, "study points"


def run(config, out_dir, *, quiet=False, pool=None) -> dict:
    """Design every point of the grid (on ``pool``); write the table, the summary and the figure."""
    units = study_units(config)
    with progress_bar(len(units), desc="study", unit="point", quiet=quiet) as bar:
        points = run_units(out_dir, units, functools.partial(study_point, config), progress=bar, pool=pool,
                           what="study points")
    header = ["n", "tau", "family", "parametrization", "links", "max_sigma", "max_collision_risk", "beta", "xi",
              "converged", "kkt_residual", "seed", "seconds"]
    write_csv(out_dir / "study.csv", header, [[p[h] for h in header] for p in points])
    summary = {"experiment": "study", "points": len(points), "converged_points": sum(p["converged"] for p in points),
               "max_n": max(p["n"] for p in points),
               "compute_seconds": round(sum(p["seconds"] for p in points), 1),
               "worst_max_sigma": max(p["max_sigma"] for p in points)}
    write_json(out_dir / "results.json", {**summary, "rows": points})
    if config["output"]["figures"]:
        from riskdesign.app import plotting

        plotting.save_figure(plot_study(points, config), out_dir / "study.png")
        if any("frontier" in p for p in points):
            plotting.save_figure(plot_study_frontiers(points, config), out_dir / "study_frontier.png")
    return summary


def plot_study_frontiers(points, config):
    """Each point's trade-off chain: max σ against Ξ from its design (μ = 0) through ``study.frontier``.

    One panel per delay, one colour per family, darker for larger n; the
    design is the marker at the chain's start.  Max σ, not the collision
    risk, because the risk is infinite wherever σ exceeds its validity limit
    (long paths); points that are still infinite are left out and counted in
    the title.  Records without ``max_sigma`` in their chain (written before
    it was recorded) use the chain's ``max_risk``.
    """
    from matplotlib import colormaps

    from riskdesign.app import plotting

    taus = sorted({p["tau"] for p in points})
    axes = np.atleast_1d(plotting.new_axes((4.0 * len(taus), 3.6), ncols=len(taus))).ravel()
    fig = axes[0].figure
    maps = dict(zip(config["study"]["family"], ("Blues", "Oranges", "Greens", "Purples", "Greys")))
    ns = sorted({p["n"] for p in points})
    shade = {n: 0.45 + 0.5 * i / max(1, len(ns) - 1) for i, n in enumerate(ns)}
    for ax, tau in zip(axes, taus):
        dropped = 0
        for p in sorted((p for p in points if p["tau"] == tau and "frontier" in p), key=lambda p: p["n"]):
            chain = p["frontier"]
            xi = np.array([p["xi"], *chain["xi"]], dtype=float)
            if "max_sigma" in chain or chain["risk_name"] == "sigma":
                risk = np.array([p["max_sigma"], *chain.get("max_sigma", chain["max_risk"])], dtype=float)
            else:
                start = p["max_collision_risk"]
                risk = np.array([np.inf if start is None else start, *chain["max_risk"]], dtype=float)
            finite = np.isfinite(xi) & np.isfinite(risk)
            dropped += int((~finite).sum())
            colour = colormaps[maps.get(p["family"], "Greys")](shade[p["n"]])
            ax.plot(xi[finite], risk[finite], "-", color=colour, lw=1.0)
            ax.plot(xi[:1][finite[:1]], risk[:1][finite[:1]], "o", color=colour, ms=3.5)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(plotting.LABELS["xi"])
        ax.set_title(f"τ = {tau:g} s" + (f" ({dropped} with ∞ risk not drawn)" if dropped else ""),
                     fontsize=9)
    chains = [p["frontier"] for p in points if "frontier" in p]
    sigma = all("max_sigma" in c or c["risk_name"] == "sigma" for c in chains)
    axes[0].set_ylabel(r"max gap std $\max_i\sigma_i$ [m]" if sigma else
                       r"max collision risk $\max_i\mathcal{R}^{C,i}_{\varepsilon}$ [–]")
    handles = [_legend_line(colormaps[maps.get(f, "Greys")](0.8), f) for f in config["study"]["family"]]
    axes[0].legend(handles=handles, title="links", fontsize=8)
    fig.suptitle(f"trade-off per study point: design (dot) and μ = {', '.join(f'{m:g}' for m in config['study']['frontier'])}"
                 f"\ndarker: larger n ({', '.join(str(n) for n in ns)})", fontsize=9)
    return axes[0]


def _legend_line(colour, label):
    """A legend handle: a line of ``colour`` named ``label``."""
    from matplotlib.lines import Line2D

    return Line2D([], [], color=colour, label=label)


def plot_study(points, config):
    """Optimal max σ against n (log–log), one panel per delay, one line per family; open markers: common gain."""
    from matplotlib.ticker import (FixedFormatter, FixedLocator, FormatStrFormatter, LogLocator, NullFormatter,
                                   NullLocator)

    from riskdesign.app import plotting

    taus = sorted({p["tau"] for p in points})
    axes = np.atleast_1d(plotting.new_axes((4.0 * len(taus), 3.6), ncols=len(taus))).ravel()
    fig = axes[0].figure
    for ax, tau in zip(axes, taus):
        for family in config["study"]["family"]:
            rows = sorted((p for p in points if p["tau"] == tau and p["family"] == family), key=lambda p: p["n"])
            if not rows:
                continue
            line, = ax.plot([p["n"] for p in rows], [p["max_sigma"] for p in rows], "-", label=family)
            for p in rows:
                ax.plot(p["n"], p["max_sigma"], "o", color=line.get_color(),
                        markerfacecolor="none" if p["parametrization"] == "scale" else line.get_color())
        ns = sorted({p["n"] for p in points})
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_major_locator(FixedLocator(ns))
        ax.xaxis.set_major_formatter(FixedFormatter([str(v) for v in ns]))
        ax.xaxis.set_minor_locator(NullLocator())
        ax.yaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 1.5, 2.0, 3.0, 5.0, 7.0)))
        ax.yaxis.set_major_formatter(FormatStrFormatter("%g"))
        ax.yaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel("vehicles n")
        ax.set_title(f"τ = {tau:g} s")
    first = axes[0]
    first.set_ylabel("optimal max gap std σ (m)")
    first.legend(title="links", fontsize=8)
    cutoff = config["study"]["edges_max_n"]
    fig.suptitle(f"optimal worst gap deviation vs platoon size\nfilled: one weight per link; open: one common "
                 f"gain (n > {cutoff})", fontsize=9)
    return first

