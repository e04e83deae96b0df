"""Experiment kind ``study`` (issue 14): the grid's validation, start designs and outputs.

The designs themselves are the design layer's (tests/test_design.py checks
them against independent optimisers); here the checks are the grid, the
start, the parametrization switch and the files.  The complete family has a
closed-form check: with one common weight k every nonzero Laplacian
eigenvalue is n k, so the gap variance is twice the single mode variance,
``sigma^2 = 2 g^2 tau^3 f(n k tau, beta tau) / (2 pi)`` (Theorem 2), whatever n.
"""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

import riskdesign as rd
from riskdesign.app.config import validate
from riskdesign.app.kinds.study import start_design, study_units
from riskdesign.app.runner import run_experiment
from riskdesign.errors import ConfigError

BASE = {"experiment": "study", "platoon": {"n": 4, "g": 1.5, "tau": 0.1, "d": 0.5, "beta": 2.0}}


@pytest.mark.parametrize("study, match", [
    ({"n": [], "tau": [0.1]}, r"study\.n: expected a non-empty list, got \[\]"),
    ({"n": [4], "tau": []}, r"study\.tau: expected a non-empty list, got \[\]"),
    ({"n": [4], "tau": [0.1], "family": []}, r"study\.family: expected a non-empty list"),
    ({"n": [4], "tau": [0.1], "family": ["path", "path"]}, r"study\.family: expected distinct families"),
    ({"n": [4], "tau": [0.1], "family": ["ring"]}, r"study\.family\[0\]: expected one of"),
    ({"n": [1], "tau": [0.1]}, r"study\.n\[0\]: expected an integer >= 2, got 1"),
    ({"n": [4], "tau": [0.0]}, r"study\.tau\[0\]: expected a value > 0, got 0"),
    ({"n": [4]}, r"study\.tau: required key is missing"),
])
def test_bad_study_grids_are_named(study, match, tmp_path):
    with pytest.raises(ConfigError, match=match):
        run_experiment({**BASE, "study": study}, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_interval_delay_is_refused(tmp_path):
    config = {**BASE, "platoon": {**BASE["platoon"], "tau": [0.05, 0.15]}, "study": {"n": [4], "tau": [0.1]}}
    with pytest.raises(ConfigError, match=r"platoon\.tau: expected a single delay"):
        run_experiment(config, tmp_path / "out")


def test_units_cover_the_grid_in_order():
    cfg = validate({**BASE, "study": {"n": [4, 8], "tau": [0.1, 0.2], "family": ["path", "complete"]}})
    points = [(u.argument["n"], u.argument["tau"], u.argument["family"]) for u in study_units(cfg)]
    assert points == [(n, t, f) for n in (4, 8) for t in (0.1, 0.2) for f in ("path", "complete")]
    assert len({u.key for u in study_units(cfg)}) == 8


@pytest.mark.parametrize("family, n, tau", [("complete", 50, 0.1), ("range", 40, 0.15), ("path", 30, 0.2)])
def test_start_designs_are_stable_and_on_the_family(family, n, tau):
    mask, w = start_design(family, n, tau, k=1.0, beta=2.0, r=3)
    assert np.all(w[~mask] == 0) and np.all(w[mask] > 0)
    links = {"complete": n * (n - 1) // 2, "range": 3 * n - 6, "path": n - 1}[family]
    assert int(mask.sum()) // 2 == links
    assert np.all(np.isfinite(rd.sigma(w, g=1.0, tau=tau, beta=2.0)))  # inside S


def _f_half_line(s1, s2):
    """∫_0^∞ of the integrand of f by plain NumPy Gauss–Legendre (f integrates the even integrand over the line)."""
    x, wts = np.polynomial.legendre.leggauss(4000)
    total = 0.0
    for lo, hi in [(0.0, 2.0), (2.0, 20.0), (20.0, 400.0)]:
        r = 0.5 * (hi - lo) * x + 0.5 * (hi + lo)
        denom = (s1 * s2 - r ** 2 * np.cos(r)) ** 2 + r ** 2 * (s1 - r * np.sin(r)) ** 2
        total += 0.5 * (hi - lo) * np.sum(wts / denom)
    return total + 1.0 / (3 * 400.0 ** 3)  # the tail ∫_400^∞ dr / r^4


def test_a_small_study_runs_and_writes_its_outputs(tmp_path):
    config = {**BASE, "seed": 5, "graph": {"k": 0.5},
              "study": {"n": [3, 5], "tau": [0.1], "family": ["complete"], "edges_max_n": 3},
              "output": {"figures": True}}
    summary = run_experiment(config, tmp_path / "st", quiet=True)
    assert summary["points"] == 2 and summary["converged_points"] == 2
    rows = list(csv.DictReader(open(tmp_path / "st" / "study.csv")))
    assert [r["parametrization"] for r in rows] == ["edges", "scale"]  # n = 5 > edges_max_n: one common gain
    assert (tmp_path / "st" / "study.png").stat().st_size > 10_000
    data = json.loads((tmp_path / "st" / "results.json").read_text())["rows"]
    assert [row["seed"] for row in data] == [u.argument["seed"] for u in study_units(validate(config))]
    common = data[1]
    k = common["weight_range"][0]
    assert common["weight_range"][1] == k  # one common gain
    g, tau = BASE["platoon"]["g"], 0.1
    closed_form = math.sqrt(2 * g ** 2 * tau ** 3 * 2 * _f_half_line(5 * k * tau, common["beta"] * tau) / (2 * math.pi))
    assert common["max_sigma"] == pytest.approx(closed_form, rel=1e-8)
    # the optimum depends on n k only, so both sizes (per-link and common-gain designs) reach the same value
    assert data[0]["max_sigma"] == pytest.approx(data[1]["max_sigma"], rel=1e-6)


def test_frontier_figure_draws_every_chain_and_counts_infinite_points():
    from riskdesign.app.kinds.study import plot_study_frontiers

    def point(n, family, xi, risks):
        return {"n": n, "tau": 0.1, "family": family, "xi": xi, "max_sigma": risks[0], "max_collision_risk": None,
                "parametrization": "edges",
                "frontier": {"mu": [0.01, 0.1], "xi": [xi * 0.8, xi * 0.5], "max_risk": risks[1:],
                             "risk_name": "sigma", "converged": [True, True]}}

    points = [point(10, "path", 40.0, [0.30, 0.31, 0.35]), point(20, "path", 90.0, [0.40, 0.42, float("inf")]),
              point(10, "complete", 3.0, [0.20, 0.21, 0.25])]
    config = {"study": {"family": ["path", "complete"], "frontier": [0.01, 0.1]}}
    ax = plot_study_frontiers(points, config)
    chains = [line for line in ax.get_lines() if line.get_linestyle() == "-"]
    assert len(chains) == 3
    drawn = {tuple(np.round(line.get_xdata(), 6)) for line in chains}
    assert (40.0, 32.0, 20.0) in drawn and (90.0, 72.0) in drawn  # the infinite point of n = 20 is left out
    assert "1 with ∞ risk not drawn" in ax.get_title()
    assert "effective resistance" in ax.get_xlabel() and "[m]" in ax.get_ylabel()
