"""The ``paper_directed`` reproduction kind (issue 13 point 5: directed platoons beyond the paper).

One quick run (the config's ``quick_overrides``) into a temporary folder is
shared by the tests.  The kind's own independent references (``lyap_sigma``
through python-control, the NumPy vehicle simulation and the SciPy discrete
Lyapunov covariance of the Euler-Maruyama recursion) are checked here against
closed forms.  The full run is behind ``@pytest.mark.slow``.
"""

from __future__ import annotations

import json
import pathlib

import numpy as np
import pytest

from riskdesign.app import reproduce as rp
from riskdesign.app.config import validate
from riskdesign.app.kinds import paper_directed
from riskdesign.app.runner import prepare, run_experiment
from riskdesign.errors import ConfigError

CONFIG = pathlib.Path(rp.PAPER_CONFIG_DIR) / "11_directed.yaml"
CLAIMS = ("Beyond: BD equals Theorem 2", "Beyond: τ = 0 equals the Lyapunov equation", "Beyond: max σ vs n (string stability)",
          "Beyond: designed directed graph", "Beyond: PF vs simulation")
FIGURES = ("directed_profiles.png", "directed_growth.png")


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("directed")
    config = rp.load_paper_config(CONFIG, quick=True)
    return out, run_experiment(config, out, quiet=True, force=True)


def test_config_is_discovered_and_named():
    config = rp.load_paper_config(CONFIG)
    assert config["experiment"] == "paper_directed" and config["name"] == "directed"
    assert CONFIG in rp.paper_configs()
    assert config["params"]["sizes"] == [10, 50] and config["params"]["design_sizes"] == [10, 50]


def _check_run(out, summary, sizes):
    claims = {c["claim_id"]: c for c in summary["claims"]}
    assert tuple(claims) == CLAIMS
    for c in claims.values():
        assert c["paper"].startswith("beyond the paper: "), c["claim_id"]
        assert c["status"] == "reproduced", (c["claim_id"], c["computed"], c["note"])
    assert [f["file"] for f in summary["figures"]] == list(FIGURES)
    for name in FIGURES:
        assert (out / name).stat().st_size > 10_000
    assert all(f["caption"].startswith("Beyond the paper") for f in summary["figures"])
    table = (out / "directed_risk_table.md").read_text(encoding="utf-8").splitlines()
    assert table[2].startswith("| n | graph | τ | max σ |")
    assert len(table) == 4 + len(sizes) * 4 * 2          # PF, BD, TPF, design at each size, two delays
    data = json.loads((out / "data.json").read_text(encoding="utf-8"))
    rows = {(r["n"], r["graph"], r["tau"]): r for r in data["risk_table"]}
    for n in sizes:
        # the design is the best of the four graphs; delay never helps
        assert rows[(n, "design", 0.1)]["max_sigma"] == min(rows[(n, g, 0.1)]["max_sigma"]
                                                            for g in ("PF", "BD", "TPF", "design"))
        for g in ("PF", "BD", "TPF"):
            assert rows[(n, g, 0.1)]["max_sigma"] >= rows[(n, g, 0.0)]["max_sigma"]
    assert data["bd_theorem2_rel_err"] < 1e-9 and data["tau0_lyap_rel_err"] < 1e-8
    return data


@pytest.mark.slow  # a 50-100 s run; CI job 2 runs the same quick config through reproduce, job 4 this test
def test_every_claim_reproduced_figures_and_table_written(quick_run):
    out, summary = quick_run
    data = _check_run(out, summary, [10])
    assert set(data["section_seconds"]) == {"design", "profiles", "checks", "figures", "growth", "design_claim",
                                            "simulation"}


def test_lyap_reference_equals_the_closed_form_of_two_vehicles():
    # n = 2, PF k: one gap y with y'' = -k (beta y + y') + noise difference g (xi_2 - xi_1), variance 2 g^2:
    # Var y = 2 g^2 / (2 k^2 beta) for the damped oscillator y'' + k y' + k beta y = noise (intensity 2 g^2)
    k, beta, g = 1.3, 0.7, 0.9
    w = np.array([[0.0, k], [0.0, 0.0]])
    s = paper_directed.lyap_sigma(w, g=g, beta=beta)
    assert s[0] == pytest.approx(np.sqrt(2 * g**2 / (2 * k * (k * beta))), rel=1e-12)


def test_discrete_covariance_and_simulation_references():
    # n = 2, PF: at tau = 0 the exact Euler-Maruyama covariance converges to the closed form at order dt
    k, beta, g = 1.0, 0.5, 1.0
    w = np.array([[0.0, k], [0.0, 0.0]])
    exact = 2 * g**2 / (2 * k * (k * beta))
    c1, c2 = (paper_directed.discrete_gap_covariance(w, beta=beta, g=g, tau=0.0, dt=h)[0, 0] for h in (0.01, 0.005))
    assert 1e-3 < abs(c1 / exact - 1) < 0.05
    assert abs((2 * c2 - c1) / exact - 1) < 1e-3
    # the NumPy vehicle simulation samples that recursion (tau = 0.1: ten steps of delay)
    c_tau = paper_directed.discrete_gap_covariance(w, beta=beta, g=g, tau=0.1, dt=0.01)[0, 0]
    gaps = paper_directed.simulate_vehicles(w, beta=beta, g=g, tau=0.1, dt=0.01, steps=2000, paths=4000, seed=3)
    assert gaps.shape == (4000, 1)
    assert abs(np.var(gaps[:, 0], ddof=1) - c_tau) <= 4 * c_tau * np.sqrt(2 / 3999)


def _validated(**params):
    config = rp.load_paper_config(CONFIG, quick=True)
    config["params"].update(params)
    return validate(config)


def test_cross_field_rules_are_checked_before_running():
    with pytest.raises(ConfigError, match=r"params\.sim_dt: expected a step that divides sim_tau = 0.2, got 0.03"):
        prepare(paper_directed, _validated(sim_dt=0.03))
    with pytest.raises(ConfigError, match=r"params\.design_sizes: expected sizes that are also in params\.sizes"):
        prepare(paper_directed, _validated(sizes=[10], design_sizes=[20]))


def test_bad_param_values_are_rejected_by_their_declarations():
    with pytest.raises(ConfigError, match=r"params\.sim_paths: expected an integer >= 100, got 10"):
        _validated(sim_paths=10)
    with pytest.raises(ConfigError, match=r"params\.eps"):
        _validated(eps=0.7)
    with pytest.raises(ConfigError, match=r"params\.sizes"):
        _validated(sizes=[2])


@pytest.mark.slow
def test_full_run(tmp_path):
    config = rp.load_paper_config(CONFIG)
    summary = run_experiment(config, tmp_path, quiet=True, force=True)
    _check_run(tmp_path, summary, [10, 50])
    assert summary["seconds"] < 300


def test_lyap_reference_without_python_control_uses_scipy(monkeypatch):
    """A plain install has no python-control: the report's τ = 0 reference is SciPy's solver then, same value."""
    import importlib.util

    import riskdesign as rd

    w = rd.topologies.tpf(5, 0.5, 0.5)
    with_control = paper_directed.lyap_sigma(w, g=1.0, beta=0.5)
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "control" else real(name, *a))
    assert paper_directed.lyap_solver() == "scipy.linalg.solve_continuous_lyapunov"
    assert np.allclose(paper_directed.lyap_sigma(w, g=1.0, beta=0.5), with_control, rtol=1e-10, atol=0)
