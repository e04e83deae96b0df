r"""Experiment kind ``simulate``: Monte Carlo of Example 1 (Section IX).

Three parts, each written to the output directory:

``fig: simulation1``
    the gap between vehicles 6 and 5 over [0, 100] s for tau = 0 and
    tau = 0.07 at several common gains r, one path per panel, starting from
    the gap 0.6, with the stationary mean d and the band
    :math:`d \pm \sqrt2\,\kappa_\varepsilon\sigma_5` (probability 1 - 2 eps)
    from Theorem 2 (:func:`figure_simulation1`).
``validation``
    empirical sigma_i (batch-means 99 % intervals) against Theorem 2 and the
    exact discrete-time covariance for several configurations
    (:func:`validation_table`).
``dt order``
    the time-step bias max_i |sigma_i(dt)/sigma_i - 1| of the exact discrete
    covariance as dt -> 0 with its fitted order, and one simulation at a
    coarse dt that resolves the bias (:func:`dt_convergence`).

Configuration (``riskdesign run configs/simulate_example1.yaml --out DIR``):
the shared ``platoon`` (n, g, tau, d, beta), ``risk`` (``eps_collision``
sets the band), ``graph`` (a seeded ``random`` graph, seeded by the top-level
``seed``; its links get the common gain r) sections, and the section
``simulation`` of :data:`SECTIONS` (gains, horizons, steps, sizes).
"""

from __future__ import annotations

import time

import numpy as np

import riskdesign as rd
from riskdesign.app.kinds.paper import Record, fmt, new_figure
from riskdesign.app.config import Field
from riskdesign.app.runner import build_graph

__all__ = ["run", "check", "SECTIONS", "settings", "example1_weights", "figure_simulation1", "validation_table",
           "validation_row", "validation_part", "validation_units", "comparison_row", "dt_convergence",
           "finished_units"]

F = Field
_POS = dict(low=0.0, low_open=True)
#: the ``simulation`` section of the config schema (riskdesign.app.config looks it up here)
SIMULATION = {
    "r_tau0": F("list", default=[1.0, 1.9, 5.0], item=F("float", **_POS)),
    "r_delay": F("list", default=[1.0, 1.74, 1.84], item=F("float", **_POS)),
    "t_figure": F("float", default=100.0, **_POS),
    "dt_figure": F("float", default=0.001, **_POS),
    "n_paths": F("int", default=256, low=2),
    "paths_per_unit": F("int", default=4096, low=2,
                        doc="largest unit of work of a validation run: more paths are split into path ranges "
                            "(run on --workers / --scheduler side by side, kept one by one, then merged)"),
    "t_end": F("float", default=400.0, **_POS),
    "burn_in": F("float", default=20.0, low=0.0),
    "dt": F("float", default=0.01, **_POS),
    "dt_list": F("list", default=[0.035, 0.0175, 0.00875, 0.004375, 0.0021875, 0.00109375], item=F("float", **_POS)),
    "coarse_dt": F("float", default=0.035, **_POS),
    "validation": F("bool", default=True),
}
SECTIONS = {"simulation": (SIMULATION, False)}

DEFAULTS = dict(n=10, graph_p=0.7, graph_seed=0, d=1.0, beta=1 / 3, g=2.0, eps=0.01,
                r_tau0=[1.0, 1.9, 5.0], r_delay=[1.0, 1.74, 1.84], tau=0.07,
                t_figure=100.0, dt_figure=0.001, seed=0, unit_graph=None,
                validation=dict(n_paths=256, t_end=400.0, burn_in=20.0, dt=0.01, paths_per_unit=4096),
                dt_list=[0.035, 0.0175, 0.00875, 0.004375, 0.0021875, 0.00109375], coarse_dt=0.035, run_validation=True)


def check(config) -> None:
    """Cross-field rule, before anything is written: the figure's caption moves vehicle 6, so n >= 6."""
    from riskdesign.errors import ConfigError

    n = config["platoon"]["n"]
    if n < 6:
        raise ConfigError(f"platoon.n: expected at least 6 vehicles for experiment 'simulate' (its figure starts "
                          f"vehicles 5 and 6 0.6 apart, as in the paper's Example 1), got {n}")


def example1_weights(r, *, n=10, p=0.7, seed=0, unit=None):
    """Equal gains r on a seeded random connected graph (Assumption 1), or on ``unit``'s links."""
    if unit is None:
        unit = np.asarray(rd.topologies.random_connected(n, p=p, seed=seed))
    return (np.asarray(unit) > 0).astype(float) * r


def settings(config: dict) -> dict:
    """Flat experiment settings from a validated config (runner schema)."""
    cfg = dict(DEFAULTS)
    plat, sim = config["platoon"], config.get("simulation", {})
    cfg.update(n=plat["n"], g=plat["g"], tau=plat["tau"], d=plat["d"], beta=plat["beta"], seed=config["seed"])
    if config.get("risk", {}).get("eps_collision") is not None:
        cfg["eps"] = config["risk"]["eps_collision"]
    if "graph" in config:
        cfg["unit_graph"] = build_graph(config)
    for key in ("r_tau0", "r_delay", "t_figure", "dt_figure", "dt_list", "coarse_dt"):
        cfg[key] = sim.get(key, cfg[key])
    cfg["validation"] = {k: sim.get(k, cfg["validation"][k])
                         for k in ("n_paths", "t_end", "burn_in", "dt", "paths_per_unit")}
    cfg["run_validation"] = sim.get("validation", True)
    return cfg


def _ex1(cfg, r):
    return example1_weights(r, n=cfg["n"], p=cfg["graph_p"], seed=cfg["graph_seed"], unit=cfg["unit_graph"])


def figure_simulation1(cfg, out_path=None):
    """Draw ``fig: simulation1`` (2 rows: tau = 0 and tau; columns: gains r).

    Returns the figure and, per panel, (tau, r, sigma_5, empirical sd of the
    path after 20 s).
    """
    n, d = cfg["n"], cfg["d"]
    kappa = float(rd.kappa(cfg["eps"]))
    x0 = d * np.arange(1, n + 1)
    x0[5] -= 0.4  # vehicles 6 and 5 start 0.6 apart (the figure's caption)
    cols = max(len(cfg["r_tau0"]), len(cfg["r_delay"]))
    fig, axes = new_figure(ncols=cols, nrows=2, width=4.2, height=3.0)
    rows = []
    for row, (tau, gains) in enumerate([(0.0, cfg["r_tau0"]), (cfg["tau"], cfg["r_delay"])]):
        for col, r in enumerate(gains):
            w = _ex1(cfg, r)
            sig = float(np.asarray(rd.sigma(w, g=cfg["g"], tau=tau, beta=cfg["beta"]))[4])
            res = rd.simulate(w, g=cfg["g"], tau=tau, beta=cfg["beta"], d=d, t_end=cfg["t_figure"],
                              dt=cfg["dt_figure"], n_paths=1, seed=cfg["seed"] + 10 * row + col,
                              save_every=20, x0=x0)
            y = res.gaps[0, :, 4]
            ax = axes[row, col]
            ax.plot(res.times, y, lw=0.5, color="tab:blue")
            band = np.sqrt(2) * kappa * sig
            ax.axhline(d, color="k", lw=0.8)
            ax.axhspan(d - band, d + band, color="tab:orange", alpha=0.25)
            ax.axhline(0.0, color="tab:red", lw=0.6, ls="--")
            ax.axhline(2 * d, color="tab:red", lw=0.6, ls=":")
            ax.set(title=f"tau = {tau:g}, r = {r:g}: sigma_5 = {fmt(sig, 3)}", xlabel="t [s]",
                   ylabel=r"$x^{(6)}-x^{(5)}$", ylim=(-1.5, 3.5))
            rows.append((tau, r, sig, float(np.std(y[res.times > 20]))))
        for col in range(len(gains), cols):
            axes[row, col].axis("off")
    fig.tight_layout()
    if out_path is not None:
        fig.savefig(out_path, dpi=110)
    return fig, rows


def _validation_configs(cfg):
    ex1 = lambda r: _ex1(cfg, r)  # noqa: E731
    complete = 1.5 * (np.ones((cfg["n"], cfg["n"])) - np.eye(cfg["n"]))
    path = np.asarray(rd.topologies.path(cfg["n"], 4.0))
    g, beta, tau, dt = cfg["g"], cfg["beta"], cfg["tau"], cfg["validation"]["dt"]
    return {
        "tau = 0, Example 1, r = 1.9": (ex1(1.9), g, 0.0, beta, dt),
        f"tau = {tau}, Example 1, r = 1.74": (ex1(1.74), g, tau, beta, dt),
        f"tau = {tau}, near boundary, r = 2.25 (dt/2)": (ex1(2.25), g, tau, beta, dt / 2),
        f"tau = {tau}, complete k = 1.5": (complete, g, tau, beta, dt),
        f"tau = {tau}, path k = 4, beta = 1, g = 1": (path, 1.0, tau, 1.0, dt),
    }


def validation_row(cfg, item) -> dict:
    """One validation configuration in one piece: simulate all its paths, compare with both theories.

    ``item`` is (index, name) of :func:`_validation_configs`; see
    :func:`validation_part` (this is its one-part case) and :func:`comparison_row`.
    """
    index, name = item
    part = validation_part(cfg, (index, name, 0, cfg["validation"]["n_paths"]))
    return comparison_row(cfg, name, [part])


def _batch_seed(cfg, name) -> int:
    """The configuration's noise seed: from the config's seed and its name, wherever it runs.

    (``seed + index`` made the streams of neighbouring config seeds overlap: seed 0's
    configuration 1 was seed 1's configuration 0.)
    """
    from riskdesign.app.execution import task_seed

    return task_seed(cfg["seed"], f"monte carlo batch {name}")


def _simulate_arguments(cfg, name) -> tuple:
    """(weights, simulate keywords, σ of the discrete recursion) of one configuration.

    The collision level c is set from the discrete σ (so that the set is visited often enough to count).
    """
    w, g, tau, beta, dt = _validation_configs(cfg)[name]
    v = cfg["validation"]
    disc = rd.discrete_stationary_sigma(w, g=g, tau=tau, beta=beta, dt=dt)
    kwargs = dict(g=g, tau=tau, beta=beta, d=cfg["d"], t_end=v["t_end"], dt=dt, n_paths=v["n_paths"],
                  seed=_batch_seed(cfg, name), burn_in=v["burn_in"], c=1.0 / (1 - 1.6 * float(np.median(disc))))
    return w, kwargs, disc


def validation_part(cfg, item) -> dict:
    """One Monte Carlo unit of work: paths ``first .. stop-1`` of one validation configuration.

    ``item`` is (index, name, first, stop).  Returns a JSON-safe record: the
    configuration, its seed, the range, the part's
    :meth:`~riskdesign.SimulationResult.to_dict` and its seconds.  The paths
    of a configuration depend only on its seed and their numbers, so the
    parts merge (:func:`riskdesign.merge_simulations`) into the one-piece run.
    """
    _, name, first, stop = item
    w, kwargs, _ = _simulate_arguments(cfg, name)
    t0 = time.perf_counter()
    res = rd.simulate(w, **kwargs, path_range=(first, stop))
    return dict(config=name, seed=kwargs["seed"], path_range=[first, stop], result=res.to_dict(),
                seconds=time.perf_counter() - t0)


def comparison_row(cfg, name, parts) -> dict:
    """The validation table's row of configuration ``name`` from its parts (records of :func:`validation_part`).

    Columns: config, dt, max |emp/theory - 1|, max |emp/discrete - 1|, CI
    coverage counts (99 % batch-means or path intervals), seconds (summed
    over the parts), seed.
    """
    import scipy.stats

    w, kwargs, disc = _simulate_arguments(cfg, name)
    theory = np.asarray(rd.sigma(w, g=kwargs["g"], tau=kwargs["tau"], beta=kwargs["beta"]))
    res = rd.merge_simulations([rd.SimulationResult.from_dict(p["result"]) for p in parts])
    est = rd.empirical_sigma(res, level=0.99)
    frac = rd.empirical_fraction(res, event="collision", level=0.99)
    p_gauss = scipy.stats.norm.cdf((cfg["d"] / res.params["c"] - cfg["d"]) / disc)
    return dict(
        config=name, dt=kwargs["dt"], sigma_range=[float(theory.min()), float(theory.max())],
        rel_err_theory=float(np.max(np.abs(est.estimate / theory - 1))),
        rel_err_discrete=float(np.max(np.abs(est.estimate / disc - 1))),
        bias_discrete=float(np.max(np.abs(disc / theory - 1))),
        ci_halfwidth=float(np.max((est.upper - est.lower) / 2 / est.estimate)),
        in_ci_theory=int(np.sum((est.lower <= theory) & (theory <= est.upper))),
        in_ci_discrete=int(np.sum((est.lower <= disc) & (disc <= est.upper))),
        frac_in_ci=int(np.sum((frac.lower <= p_gauss) & (p_gauss <= frac.upper))),
        p_collision=[float(p_gauss.min()), float(p_gauss.max())],
        gaps=len(theory), seconds=sum(p["seconds"] for p in parts), seed=kwargs["seed"],
        paths=res.params["n_paths"], units=len(parts))


def validation_units(cfg) -> list:
    """The Monte Carlo units: each configuration's paths in ranges of at most ``paths_per_unit`` (even starts).

    Names ``mc_<i>`` (one range) or ``mc_<i>_<j>``; keys from the settings, the configuration and the range.
    """
    from riskdesign.app.run_folder import Unit, fingerprint

    v = cfg["validation"]
    size = max(2, v["paths_per_unit"] - v["paths_per_unit"] % 2)
    base = fingerprint(cfg)
    units = []
    for i, name in enumerate(_validation_configs(cfg)):
        ranges = [(first, min(first + size, v["n_paths"])) for first in range(0, v["n_paths"], size)]
        for j, (first, stop) in enumerate(ranges):
            unit = f"mc_{i:02d}" if len(ranges) == 1 else f"mc_{i:02d}_{j:04d}"
            key = fingerprint({"config": base, "batch": name, "paths": [first, stop]})
            units.append(Unit(unit, key, (i, name, first, stop), label=f"{name} paths {first}-{stop - 1}"))
    return units


def validation_table(cfg, *, out_dir=None, pool=None):
    """Rows of :func:`comparison_row`, one per validation configuration.

    The units (:func:`validation_units`: path ranges of each configuration)
    run on ``pool`` (default: in this process); with ``out_dir`` every
    finished unit is kept in ``out_dir/points/mc_<i>[_<j>].json``
    (resumable), and the rows are computed from the merged parts.
    """
    import functools

    from riskdesign.app.execution import Pool
    from riskdesign.app.run_folder import run_units

    units = validation_units(cfg)
    work = functools.partial(validation_part, cfg)
    if out_dir is None:
        with Pool() as own:
            parts = (pool or own).map_in_order(work, [u.argument for u in units])
    else:
        parts = run_units(out_dir, units, work, pool=pool, what="Monte Carlo units")
    names = list(dict.fromkeys(p["config"] for p in parts))
    return [comparison_row(cfg, name, [p for p in parts if p["config"] == name]) for name in names]


def dt_convergence(cfg):
    """Exact time-step bias of sigma_i over ``dt_list`` and its fitted order.

    Also one simulation at the coarse ``simulate_dt`` (m = 2 steps of delay)
    where the bias is several percent, compared with both theories.
    """
    w = _ex1(cfg, 1.74)
    simulate_dt = cfg["coarse_dt"]
    g, tau, beta = cfg["g"], cfg["tau"], cfg["beta"]
    theory = np.asarray(rd.sigma(w, g=g, tau=tau, beta=beta))
    dts = np.asarray(cfg["dt_list"])
    bias = np.array([np.max(np.abs(rd.discrete_stationary_sigma(w, g=g, tau=tau, beta=beta, dt=h) / theory - 1))
                     for h in dts])
    local = np.log(bias[:-1] / bias[1:]) / np.log(dts[:-1] / dts[1:])
    # the asymptotic order: fit on the three finest steps (the coarsest are pre-asymptotic)
    order = float(np.polyfit(np.log(dts[-3:]), np.log(bias[-3:]), 1)[0])
    disc = rd.discrete_stationary_sigma(w, g=g, tau=tau, beta=beta, dt=simulate_dt)
    v = cfg["validation"]
    res = rd.simulate(w, g=g, tau=tau, beta=beta, d=cfg["d"], t_end=v["t_end"], dt=simulate_dt,
                      n_paths=v["n_paths"], seed=cfg["seed"] + 99, burn_in=v["burn_in"])
    est = rd.empirical_sigma(res, level=0.99)
    coarse = dict(dt=simulate_dt, bias=float(np.max(np.abs(disc / theory - 1))),
                  rel_err_discrete=float(np.max(np.abs(est.estimate / disc - 1))),
                  rel_err_theory=float(np.max(np.abs(est.estimate / theory - 1))),
                  in_ci_discrete=int(np.sum((est.lower <= disc) & (disc <= est.upper))),
                  in_ci_theory=int(np.sum((est.lower <= theory) & (theory <= est.upper))))
    return dict(dt=dts.tolist(), bias=bias.tolist(), local_orders=local.tolist(), order=order, coarse=coarse)


def finished_units(config, out_dir) -> tuple:
    """(finished Monte Carlo units on disk, units of the validation, noun) for the interruption message."""
    from riskdesign.app.run_folder import count_units

    total = len(validation_units(settings(config)))
    return min(count_units(out_dir, "mc_*.json"), total), total, "Monte Carlo units"


def run(config: dict, out_dir, *, quiet: bool = False, pool=None) -> dict:
    """Run the ``simulate`` experiment on a validated config; write figure, tables and claims to ``out_dir``.

    The validation's Monte Carlo units (path ranges of its configurations, at most
    ``simulation.paths_per_unit`` paths each) run on ``pool`` (``--workers`` /
    ``--scheduler``) and are kept in ``out_dir/points`` as they finish.
    """
    cfg = settings(config)
    rec = Record(out_dir, "simulate")
    fig, panels = figure_simulation1(cfg)
    rec.figure(fig, "simulation1", "fig: simulation1",
               "Gap between vehicles 6 and 5 (one Euler-Maruyama path, dt = "
               f"{cfg['dt_figure']}) from the initial 0.6; band d ± √2 κ_ε σ_5 (ε = {cfg['eps']}).")
    rec.data["figure_panels"] = panels
    if cfg["run_validation"]:
        rows = validation_table(cfg, out_dir=out_dir, pool=pool)
        rec.data["validation"] = rows
        for row in rows:
            ok = row["in_ci_discrete"] == row["gaps"] and row["rel_err_discrete"] < 0.02
            rec.claim(f"sim-sigma {row['config']}", "Theorem 2: y_i ~ N(d, sigma_i^2)",
                      f"max rel. err. {fmt(row['rel_err_theory'], 3)} (theory), {fmt(row['rel_err_discrete'], 3)} "
                      f"(exact discrete); {row['in_ci_discrete']}/{row['gaps']} in 99% CI",
                      "Euler-Maruyama Monte Carlo, CI over independent paths", ok)
    conv = dt_convergence(cfg)
    rec.data["dt_convergence"] = conv
    rec.claim("sim-dt-order", "Euler-Maruyama converges (weakly) at order 1",
              f"fitted order {fmt(conv['order'], 3)} (successive: {', '.join(fmt(o, 3) for o in conv['local_orders'])})",
              "exact discrete Lyapunov covariance vs Theorem 2 (fit on the 3 finest dt)",
              0.8 < conv["order"] < 1.2)
    summary = rec.write()
    if not quiet:
        for c in summary["claims"]:
            print(f"{c['status']:>11}  {c['claim_id']}: {c['computed']}")
    return summary
