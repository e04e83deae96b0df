"""Tests of riskdesign.app.config: schema validation with key paths."""

from __future__ import annotations

import pathlib

import pytest

from riskdesign.app.config import EXPERIMENTS, load_config, validate
from riskdesign.errors import ConfigError

ROOT = pathlib.Path(__file__).resolve().parents[1]
BASE = {"experiment": "optimize", "platoon": {"n": 10, "g": 1.5, "tau": 0.1, "d": 0.5, "beta": 2.2},
        "risk": {"c": 1.5, "eps_collision": 0.05}}


def _with(section, **values):
    cfg = {k: (dict(v) if isinstance(v, dict) else v) for k, v in BASE.items()}
    cfg.setdefault(section, {}).update(values)
    return cfg


def test_defaults_are_filled_and_seed_recorded():
    cfg = validate(BASE)
    assert cfg["seed"] == 0 and cfg["design"]["objective"] == "max_sigma" and cfg["graph"]["kind"] == "random"
    assert cfg["risk"]["a"] is None


@pytest.mark.parametrize("path", sorted((ROOT / "configs").glob("*.yaml")))
def test_shipped_configs_validate(path):
    import yaml

    assert load_config(path)["experiment"] == yaml.safe_load(path.read_text())["experiment"]
    assert "optimize" in EXPERIMENTS


@pytest.mark.parametrize("config, match", [
    (_with("design", objective="maxx"), r"design\.objective: expected one of \['max_sigma', .*\], got 'maxx'"),
    (_with("design", objective={"max_sigma": 0}), r"design\.objective\.max_sigma: expected a value > 0, got 0.0"),
    (_with("design", objective={"foo": 1}), r"design\.objective\.foo: expected one of"),
    (_with("design", colour=1), r"design\.colour: unknown key \(expected one of \["),
    (_with("design", max_iter=1.5), r"design\.max_iter: expected an integer >= 1, got 1\.5"),
    (_with("design", max_iter=0), r"design\.max_iter: expected an integer >= 1, got 0"),
    (_with("design", fix_beta="yes"), r"design\.fix_beta: expected true or false, got 'yes'"),
    (_with("design", max_steps=100), r"design\.max_steps: removed \(use max_iter"),
    (_with("design", learning_rate=0.1), r"design\.learning_rate: removed \(the interior-point solver has no"),
    (_with("design", pair=[5, 7]), r"design\.pair: expected successive vehicles \[i, i\+1\] within 1\.\.10"),
    (_with("design", pair=[5]), r"design\.pair: expected two successive vehicle numbers"),
    (_with("design", objective="pair_sigma"), r"design\.pair: expected vehicles \(i, i\+1\) for a pair_\* objective"),
    (_with("design", objective="max_detachment"), r"risk\.a: required key is missing for design\.objective"),
    (_with("design", m_min=0.0), r"design\.m_min: expected a value > 0, got 0\.0"),
    (_with("design", k_min=2.0, k_max=1.0), r"design\.k_min: expected a value < k_max"),
    (_with("design", hessian="newton"), r"design\.hessian: expected one of \['auto', 'exact', 'dense', 'lbfgs'\]"),
    (_with("design", allowed="range"), r"design\.range: required key is missing for design\.allowed = 'range'"),
    (_with("design", max_links=3), r"design\.max_links: expected at least n - 1 = 9"),
    (_with("design", beta_max=1.0), r"platoon\.beta: expected a value in \[design\.beta_min, design\.beta_max\]"),
    (_with("platoon", tau=-1.0), r"platoon\.tau: expected a value >= 0 or an interval \[lo, hi\]"),
    (_with("platoon", tau=[0.2, 0.1]), r"platoon\.tau: expected .* with lo <= hi, got \(0\.2, 0\.1\)"),
    (_with("platoon", g=0), r"platoon\.g: expected a non-zero value, got 0"),
    (_with("platoon", n="ten"), r"platoon\.n: expected an integer >= 2, got 'ten'"),
    (_with("platoon", n=10**6), r"platoon\.n: 1000000 vehicles need dense \(n, n\) matrices"),
    (_with("risk", eps_collision=1.5), r"risk\.eps_collision: expected a value in \(0, 1\) or null, got 1\.5"),
    ({**_with("risk", eps_collision=0.7), "design": {"objective": "max_collision"}},
     r"risk\.eps_collision: expected a value < 0\.5 for a \*_collision objective"),
    (_with("risk", c=None), r"risk\.c: expected a value >= 1, got None"),
    (_with("graph", kind="star"), r"graph\.kind: expected one of \['random', "),
    (_with("graph", kind="file"), r"graph\.file: required key is missing"),
    (_with("graph", kind="file", file="missing.graphml"), r"graph\.file: expected an existing GraphML or edge-list"),
    (_with("graph", weight=[2.0, 1.0]), r"graph\.weight: expected \[low, high\] with low <= high"),
    ({**BASE, "colour": 1}, r"colour: unknown key"),
    ({**BASE, "experiment": "optimise"}, r"experiment: expected one of \['evaluate', 'frontier', 'optimize', "
                                         r"'paper_beyond', .*'simulate', 'study', 'sweep'\], got 'optimise'"),
    ({"platoon": BASE["platoon"]}, r"experiment: required key is missing"),
    ({"experiment": "optimize"}, r"platoon: required section is missing"),
    ({"experiment": "frontier", "platoon": BASE["platoon"]}, r"frontier: required section is missing"),
    ({**BASE, "platoon": {"n": 10, "g": 1.0, "tau": 0.1, "d": 0.5}}, r"platoon\.beta: required key is missing"),
    ({**BASE, "experiment": "evaluate", "platoon": {**BASE["platoon"], "tau": [0.05, 0.15]}},
     r"platoon\.tau: expected a single delay for this experiment kind"),
    ({**BASE, "seed": -1}, r"seed: expected an integer >= 0, got -1"),
    ({**BASE, "platoon": [1, 2]}, r"platoon: expected a mapping, got \[1, 2\]"),
    ([1, 2], r"config: expected a mapping at the top level"),
])
def test_errors_name_the_key_path(config, match):
    with pytest.raises(ConfigError, match=match):
        validate(config)


def test_yaml_is_loaded_safely(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("experiment: !!python/object/apply:os.system ['echo hi']\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml"):
        load_config(bad)
    with pytest.raises(ConfigError, match=r"config: expected an existing YAML file"):
        load_config(tmp_path / "missing.yaml")


def test_an_experiment_module_can_bring_its_own_sections(tmp_path, monkeypatch):
    pkg = tmp_path / "kinds"
    pkg.mkdir()
    from riskdesign.app import kinds

    monkeypatch.setattr(kinds, "__path__", [*kinds.__path__, str(pkg)])
    (pkg / "toy_kind.py").write_text(
        "from riskdesign.app.config import Field\n"
        "SECTIONS = {'toy': ({'level': Field('int', default=1, low=0)}, False)}\n"
        "def run(config, out_dir, *, quiet=False):\n    return {'level': config['toy']['level']}\n")
    cfg = validate({"experiment": "toy_kind", "platoon": BASE["platoon"], "toy": {"level": 3}})
    assert cfg["toy"]["level"] == 3
    with pytest.raises(ConfigError, match=r"toy\.level: expected an integer >= 0, got -2"):
        validate({"experiment": "toy_kind", "platoon": BASE["platoon"], "toy": {"level": -2}})


def test_the_design_section_is_generated_from_the_typed_objects():
    """One definition: every field of Objective/DesignConstraints/DesignOptions is a design key, same range."""
    import riskdesign as rd
    from riskdesign._validation import declared_params
    from riskdesign.app.config import DESIGN, PLATOON, RISK

    for cls in (rd.DesignConstraints, rd.DesignOptions):
        for name, declared in declared_params(cls).items():
            if name != "seed":
                assert DESIGN[name] == declared, name
    assert DESIGN["objective"] == declared_params(rd.Objective)["terms"]
    assert {k: PLATOON[k] for k in ("g", "tau", "d")} == declared_params(rd.Platoon)
    assert RISK["eps_collision"].low == declared_params(rd.Collision)["eps"].low


def test_typed_objects_are_built_from_a_validated_config():
    import riskdesign as rd
    from riskdesign.app.config import collision_of, constraints_of, objective_of, options_of, platoon_of

    cfg = validate(_with("design", objective="max_collision", k_max=3.0, max_iter=40))
    assert platoon_of(cfg) == rd.Platoon(g=1.5, tau=0.1, d=0.5)
    assert collision_of(cfg) == rd.Collision(c=1.5, eps=0.05)
    assert objective_of(cfg).terms == (("max_collision", 1.0),)
    assert constraints_of(cfg).k_max == 3.0
    assert options_of(cfg).max_iter == 40 and options_of(cfg).seed == cfg["seed"]
    robust = validate(_with("platoon", tau=[0.05, 0.15]))
    assert platoon_of(robust).tau == (0.05, 0.15)


def test_yaml_numbers_follow_yaml_1_2_and_graph_files_resolve_against_the_config(tmp_path):
    import riskdesign as rd

    folder = tmp_path / "study"
    folder.mkdir()
    rd.topologies.write_graphml(rd.topologies.path(4, 1.0), folder / "path.graphml")
    (folder / "c.yaml").write_text(
        "experiment: evaluate\nplatoon: {n: 4, g: 1.5, tau: 1e-1, d: 0.5, beta: 2.2}\n"
        "graph: {kind: file, file: path.graphml}\n")
    cfg = load_config(folder / "c.yaml")
    assert cfg["platoon"]["tau"] == 0.1
    assert pathlib.Path(cfg["graph"]["file"]) == folder / "path.graphml"


def test_the_config_reference_lists_every_key():
    from riskdesign.app.config import DESIGN, reference_markdown

    text = reference_markdown()
    for key in DESIGN:
        assert f"| `{key}` |" in text
    assert (ROOT / "docs" / "config.md").read_text() == text + "\n"
