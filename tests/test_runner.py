"""Tests of riskdesign.app.runner and the experiment kinds evaluate / optimize / frontier / sweep."""

from __future__ import annotations

import csv
import json

import networkx as nx
import numpy as np
import pytest
import yaml

import riskdesign as rd
from riskdesign.errors import ConfigError
from riskdesign.app.runner import cli_run, run_experiment

PLATOON = {"n": 4, "g": 1.5, "tau": 0.1, "d": 0.5, "beta": 2.2}
RISK = {"c": 1.5, "eps_collision": 0.05, "a": 2.0, "h": 3.0, "eps_detachment": 0.1}
DESIGN = {"objective": "max_collision"}


@pytest.fixture(autouse=True)
def _no_persistent_cache(monkeypatch):
    monkeypatch.setenv("RISKDESIGN_JAX_CACHE", "0")


def _cfg(kind, **sections):
    return {"experiment": kind, "seed": 3, "platoon": PLATOON, "risk": RISK,
            "graph": {"kind": "complete", "k": 1.0}, **sections}


def test_optimize_writes_every_output(tmp_path):
    summary = run_experiment(_cfg("optimize", design=DESIGN), tmp_path, quiet=True)
    for name in ("config.resolved.yaml", "config.resolved.json", "results.json", "design.json",
                 "design_pairs.csv", "history.csv", "design.graphml", "design_graph.png",
                 "design_risk_profile.png", "convergence.png", "start_graph.png"):
        assert (tmp_path / name).is_file(), name
    resolved = yaml.safe_load((tmp_path / "config.resolved.yaml").read_text())
    assert resolved["seed"] == 3 and resolved["provenance"]["riskdesign_version"] == rd.__version__
    assert resolved["design"]["hessian"] == "auto" and resolved["design"]["tol"] == 1e-8  # defaults are recorded
    design = rd.DesignResult.load(tmp_path / "design.json")
    graph = nx.read_graphml(tmp_path / "design.graphml")
    assert graph.number_of_edges() == design.n_edges
    rows = list(csv.DictReader(open(tmp_path / "design_pairs.csv")))
    assert len(rows) == 3 and float(rows[0]["sigma"]) == pytest.approx(design.sigma[0])
    assert summary["max_collision_risk"] <= summary["max_collision_risk_start"]
    assert summary["converged"] and summary["kkt_residual"] <= 1e-8
    assert json.loads((tmp_path / "results.json").read_text())["seed"] == 3


def test_delay_robust_optimize_config_reports_the_worst_case_over_the_interval(tmp_path):
    """platoon.tau: [lo, hi] through the optimize kind (it crashed after the solve): the reported per-pair σ and
    collision risk are the worst over the interval -- checked on an independent 201-point grid of rd.sigma --
    and the design is stable on that grid."""
    cfg = _cfg("optimize", design=DESIGN)
    cfg["platoon"] = {**PLATOON, "tau": [0.05, 0.15]}
    summary = run_experiment(cfg, tmp_path, quiet=True)
    design = rd.DesignResult.load(tmp_path / "design.json")
    assert summary["converged"]
    grid = np.linspace(0.05, 0.15, 201)
    sig = np.max([np.asarray(rd.sigma(design.weights, g=1.5, tau=t, beta=design.beta)) for t in grid], axis=0)
    rows = list(csv.DictReader(open(tmp_path / "design_pairs.csv")))
    assert [float(r["sigma"]) for r in rows] == pytest.approx(sig, rel=1e-9)
    risk = np.asarray(rd.collision_risk(sig, d=0.5, c=1.5, eps=0.05))
    assert summary["max_collision_risk"] == pytest.approx(float(risk.max()), rel=1e-9)
    assert summary["max_collision_risk"] == pytest.approx(summary["worst_objective"], rel=1e-9)
    lam = np.linalg.eigvalsh(np.diag(design.weights.sum(1)) - design.weights)[1:]
    assert min(float(np.min(rd.stability_margin(lam * t, design.beta * t))) for t in grid) > 0


def test_evaluate_and_sweep(tmp_path):
    ev = run_experiment(_cfg("evaluate"), tmp_path / "ev", quiet=True)
    w = np.asarray(rd.topologies.complete(4, 1.0))
    assert ev["max_sigma"] == pytest.approx(float(np.max(rd.sigma(w, g=1.5, tau=0.1, beta=2.2))))
    sw = run_experiment(_cfg("sweep", sweep={"parameter": "scale", "values": [0.5, 1.0, 1.5], "pair": [2, 3]}),
                        tmp_path / "sw", quiet=True)
    rows = list(csv.DictReader(open(tmp_path / "sw" / "sweep.csv")))
    assert len(rows) == 3 and sw["best_value"] in (0.5, 1.0, 1.5)
    assert (tmp_path / "sw" / "sweep.png").is_file()


def test_frontier_experiment_writes_points_and_figure(tmp_path):
    cfg = _cfg("frontier", design=DESIGN, frontier={"sweep": "mu", "values": [0.0, 0.01]})
    summary = run_experiment(cfg, tmp_path, quiet=True)
    assert summary["points"] == 2 and (tmp_path / "frontier.png").is_file()
    assert len(list((tmp_path / "points").glob("point_*.json"))) == 2
    assert summary["theorem6_xi_bound"] == pytest.approx(float(rd.xi_lower_bound(4, 0.1, summary_beta(tmp_path))))
    points = sorted((tmp_path / "points").glob("point_*.json"))
    stamps = [p.stat().st_mtime_ns for p in points]
    # a complete run is reused as it is: same summary, no point rewritten
    assert run_experiment(cfg, tmp_path, quiet=True, resume=True) == summary
    assert [p.stat().st_mtime_ns for p in points] == stamps
    # an interrupted run: only the missing point is computed
    state = json.loads((tmp_path / "run.json").read_text())
    (tmp_path / "run.json").write_text(json.dumps({**state, "status": "interrupted"}))
    points[1].unlink()
    again = run_experiment(cfg, tmp_path, quiet=True, resume=True)
    assert again["resumed"] == 1 and again["computed"] == 1


def summary_beta(out):
    return json.loads((out / "frontier.json").read_text())["beta"][0]


def test_invalid_config_fails_before_any_work(tmp_path):
    out = tmp_path / "never"
    bad = _cfg("optimize", design={**DESIGN, "objective": "maxx"})
    with pytest.raises(ConfigError, match=r"design\.objective: expected one of \[.*\], got 'maxx'"):
        run_experiment(bad, out)
    assert not out.exists()


def test_cli_run_exit_codes(tmp_path, capsys):
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(_cfg("evaluate")))
    assert cli_run([str(path), "--out", str(tmp_path / "o"), "--quiet"]) == 0
    path.write_text(yaml.safe_dump({**_cfg("evaluate"), "platoon": {**PLATOON, "n": 1}}))
    assert cli_run([str(path), "--out", str(tmp_path / "o2")]) == 2
    assert "riskdesign: error: platoon.n: expected an integer >= 2, got 1" in capsys.readouterr().err


def test_outputs_of_a_dense_graph_are_estimated_before_the_run(tmp_path):
    """GraphML text and the graph figure hold every link (a 5000-vehicle complete graph took 24 GB): refused first."""
    from riskdesign.errors import ResourceError

    big = dict(_cfg("evaluate"), platoon={**PLATOON, "n": 5000})
    with rd.max_memory("8GB"), pytest.raises(ResourceError, match=r"platoon\.n: the GraphML file and graph figure of "
                                                                   r"up to 12497500 links .* lower platoon\.n"):
        run_experiment(big, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_simulate_kind_needs_six_vehicles_before_anything_is_written(tmp_path):
    small = dict(_cfg("simulate"), platoon={**PLATOON, "n": 5})
    with pytest.raises(ConfigError, match=r"platoon\.n: expected at least 6 vehicles for experiment 'simulate'"):
        run_experiment(small, tmp_path / "out")
    assert not (tmp_path / "out").exists()
