"""Strength tests of riskdesign/app/config.py (issue 16: mutation testing, tools/mutation.sh).

The declared ranges and defaults are written out here from the configuration reference
(docs/config.md); every range is probed at its boundary on both sides with the exact
``ConfigError`` message.  The cases at the end are the config ranges that were wider than what the
functions accept (issue 16, last point: the run refused what the validation let through); each is now
refused at validation with its key path.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from riskdesign.app.config import validate
from riskdesign.errors import ConfigError

TINY = 5e-324
BELOW_ONE = float(np.nextafter(1.0, 0.0))
ABOVE_ONE = float(np.nextafter(1.0, 2.0))
BELOW_HALF = float(np.nextafter(0.5, 0.0))
PLATOON = {"n": 4, "g": 1.0, "tau": 0.1, "d": 1.0, "beta": 2.0}
OBJECTIVES = [f"{r}_{q}" for r in ("max", "mean", "softmax", "pair")
              for q in ("sigma", "collision", "detachment", "rate", "avar", "evar")]


def exact(message: str) -> str:
    return "^" + re.escape(message) + "$"


def config(kind="evaluate", **sections):
    platoon = {**PLATOON, **sections.pop("platoon", {})}
    return {"experiment": kind, "platoon": platoon, **sections}


def refused(cfg, message):
    with pytest.raises(ConfigError, match=exact(message)):
        validate(cfg)


# ------------------------------------------------------------------------------- defaults
def test_defaults_of_the_reference():
    cfg = validate(config())
    assert cfg["seed"] == 0 and type(cfg["seed"]) is int
    assert cfg["graph"] == {"kind": "random", "k": 1.0, "p": 0.3, "weight": [0.5, 1.5], "cycle_p": 2,
                            "gamma": 0.5, "file": None, "order": None, "scale": 1.0}
    assert cfg["output"] == {"figures": True, "graphml": True}
    assert cfg["risk"] == {"c": None, "eps_collision": None, "a": None, "h": None, "eps_detachment": None}
    design = validate(config("optimize"))["design"]
    assert design["objective"] == "max_sigma" and design["allowed"] == "all" and design["range"] is None
    assert validate(config("frontier", frontier={"values": [0.0]}))["frontier"]["sweep"] == "mu"
    assert validate(config("sweep", sweep={"parameter": "tau", "values": [0.0]}))["sweep"]["pair"] is None


# --------------------------------------------------------------------- ranges, both sides
# (section, key, accepted values, refused values, description in the messages, kind, extra sections)
RANGES = [
    ("platoon", "n", [2, 3], [1, 0], "an integer >= 2"),
    ("platoon", "beta", [TINY, 1e3], [0.0, -1.0], "a value > 0"),
    ("platoon", "g", [-1.0, TINY], [0.0], "a non-zero value"),
    ("platoon", "d", [TINY, None], [0.0], "a value > 0 or null"),
    ("graph", "k", [TINY, 2.0], [0.0, -TINY], "a value > 0"),
    ("graph", "p", [TINY, 1.0], [0.0, ABOVE_ONE, -0.5], "a value in (0, 1]"),
    ("graph", "cycle_p", [1, 5], [0, -1], "an integer >= 1"),
    ("graph", "gamma", [0.0, 3.0], [-TINY, -1.0], "a value >= 0"),
    ("graph", "scale", [TINY, 4.0], [0.0, -TINY], "a value > 0"),
    ("risk", "c", [1.0, 2.0], [BELOW_ONE, 0.0], "a value >= 1 or null"),
    ("risk", "eps_collision", [TINY, BELOW_ONE], [0.0, 1.0], "a value in (0, 1) or null"),
    ("risk", "a", [1.0, 3.0], [BELOW_ONE], "a value >= 1 or null"),
    ("risk", "h", [TINY], [0.0], "a value > 0 or null"),
    ("risk", "eps_detachment", [TINY, BELOW_ONE], [0.0, 1.0], "a value in (0, 1) or null"),
]
RISK_FULL = {"c": 2.0, "eps_collision": 0.1, "a": 2.0, "h": 1.0, "eps_detachment": 0.1}


@pytest.mark.parametrize(("section", "key", "good", "bad", "what"), RANGES, ids=[f"{r[0]}.{r[1]}" for r in RANGES])
def test_ranges_of_the_shared_sections(section, key, good, bad, what):
    def cfg(v):
        if section == "platoon":
            return config(platoon={key: v})
        if section == "risk":
            return config(risk={**RISK_FULL, key: v})
        return config(**{section: {key: v}})
    for v in good:
        out = validate(cfg(v))[section][key]
        assert out == v and (v is None or type(out) is type(v))
    for v in bad:
        refused(cfg(v), f"{section}.{key}: expected {what}, got {v!r}")


def test_graph_weight_items_and_order():
    assert validate(config(graph={"weight": [TINY, TINY]}))["graph"]["weight"] == [TINY, TINY]
    refused(config(graph={"weight": [0.0, 1.0]}), "graph.weight[0]: expected a value > 0, got 0.0")
    refused(config(graph={"weight": [1.0, -1.0]}), "graph.weight[1]: expected a value > 0, got -1.0")
    refused(config(graph={"weight": [ABOVE_ONE, 1.0]}),
            f"graph.weight: expected [low, high] with low <= high, got [{ABOVE_ONE!r}, 1.0]")
    refused(config(graph={"weight": [1.0]}), "graph.weight: expected [low, high] with low <= high, got [1.0]")
    refused(config(graph={"weight": [1.0, 2.0, 3.0]}),
            "graph.weight: expected [low, high] with low <= high, got [1.0, 2.0, 3.0]")
    refused(config(graph={"weight": []}), "graph.weight: expected a non-empty list, got []")
    refused(config(graph={"weight": 1.0}), "graph.weight: expected a non-empty list, got 1.0")
    assert validate(config(graph={"order": ["a", 2, None, 4.5]}))["graph"]["order"] == ["a", 2, None, 4.5]
    # explicit nulls of the nullable keys
    out = validate(config(graph={"file": None, "order": None}, platoon={"d": None}))
    assert out["graph"]["file"] is None and out["graph"]["order"] is None and out["platoon"]["d"] is None
    out = validate(config("optimize", design={"range": None, "pair": None, "beta_min": None, "beta_max": None,
                                              "vehicle_budget": None, "max_links": None}))
    assert all(out["design"][k] is None for k in ("range", "pair", "beta_min", "beta_max", "vehicle_budget",
                                                  "max_links"))
    refused(config(graph={"k": None}), "graph.k: expected a value > 0, got None")
    refused(config(graph={"scale": None}), "graph.scale: expected a value > 0, got None")
    refused(config("frontier", frontier={"values": None}), "frontier.values: expected a non-empty list, got None")


def test_top_level_seed_and_output():
    assert validate({**config(), "seed": 0})["seed"] == 0
    assert validate({**config(), "seed": 12})["seed"] == 12
    refused({**config(), "seed": -1}, "seed: expected an integer >= 0, got -1")
    refused({**config(), "seed": 1.0}, "seed: expected an integer >= 0, got 1.0")
    assert validate(config(output={"figures": False}))["output"] == {"figures": False, "graphml": True}
    refused(config(output={"graphml": 1}), "output.graphml: expected true or false, got 1")


def test_tau_interval_is_a_list_or_a_single_value():
    assert validate(config("optimize", platoon={"tau": [0.0, 0.2]}))["platoon"]["tau"] == [0.0, 0.2]
    out = validate(config("optimize", platoon={"tau": [0.2, 0.2]}))["platoon"]["tau"]
    assert out == 0.2 and type(out) is float
    what = "a value >= 0 or an interval [lo, hi] of such values with lo <= hi"
    refused(config("optimize", platoon={"tau": [0.2, 0.1]}), f"platoon.tau: expected {what}, got (0.2, 0.1)")
    refused(config("optimize", platoon={"tau": -TINY}), f"platoon.tau: expected {what}, got {-TINY!r}")
    refused(config(platoon={"tau": [0.1, 0.2]}),
            "platoon.tau: expected a single delay for this experiment kind (an interval [lo, hi] is for optimize "
            "and frontier), got [0.1, 0.2]")


# ------------------------------------------------------------------------- design section
DESIGN_RANGES = [
    ("temperature", [TINY, 1.0], [0.0], "a value > 0"),
    ("mu", [0.0, 2.0], [-TINY], "a value >= 0"),
    ("rho", [0.0], [-TINY], "a value >= 0"),
    ("k_min", [0.0], [-TINY], "a value >= 0"),
    ("k_max", [TINY, math.inf], [0.0], "a value > 0"),
    ("total_budget", [TINY, None], [0.0], "a value > 0 or null"),
    ("xi_max", [TINY, None], [0.0], "a value > 0 or null"),
    ("m_min", [TINY], [0.0], "a value > 0"),
    ("tol", [TINY], [0.0], "a value > 0"),
    ("max_iter", [1], [0], "an integer >= 1"),
    ("n_starts", [1], [0], "an integer >= 1"),
    ("memory", [2], [1], "an integer >= 2"),
    ("dense_limit", [1], [0], "an integer >= 1"),
    ("tau_grid", [3], [2], "an integer >= 3"),
    ("reweight_iters", [1], [0], "an integer >= 1"),
    ("range", [1, None], [0], "an integer >= 1 or null"),
]


@pytest.mark.parametrize(("key", "good", "bad", "what"), DESIGN_RANGES, ids=[r[0] for r in DESIGN_RANGES])
def test_ranges_of_the_design_section(key, good, bad, what):
    for v in good:
        out = validate(config("optimize", design={key: v}))["design"][key]
        assert out == v and (v is None or type(out) is type(v))
    for v in bad:
        refused(config("optimize", design={key: v}), f"design.{key}: expected {what}, got {v!r}")


def test_design_allowed_range_and_max_links():
    assert validate(config("optimize", design={"allowed": "range", "range": 1}))["design"]["range"] == 1
    refused(config("optimize", design={"allowed": "range"}),
            "design.range: required key is missing for design.allowed = 'range'")
    refused(config("optimize", design={"allowed": "ring"}),
            "design.allowed: expected one of ['all', 'start', 'path', 'range'], got 'ring'")
    assert validate(config("optimize", design={"max_links": 3}))["design"]["max_links"] == 3   # n - 1 = 3
    refused(config("optimize", design={"max_links": 2}),
            "design.max_links: expected at least n - 1 = 3 (a connected graph), got 2")
    assert validate(config("optimize", platoon={"n": 2}, design={"max_links": 1}))["design"]["max_links"] == 1


def test_beta_must_lie_in_the_design_bounds():
    ok = {"beta_min": 1.0, "beta_max": 3.0}
    for beta in (1.0, 2.0, 3.0):
        assert validate(config("optimize", platoon={"beta": beta}, design=ok))["platoon"]["beta"] == beta
    for beta in (BELOW_ONE, float(np.nextafter(3.0, 4.0))):
        refused(config("optimize", platoon={"beta": beta}, design=ok),
                f"platoon.beta: expected a value in [design.beta_min, design.beta_max] = [1.0, 3.0], got {beta!r}")
    refused(config("optimize", platoon={"beta": 0.5}, design={"beta_min": 1.0}),
            "platoon.beta: expected a value in [design.beta_min, design.beta_max] = [1.0, inf], got 0.5")
    refused(config("optimize", platoon={"beta": 2.0}, design={"beta_max": 1.0}),
            "platoon.beta: expected a value in [design.beta_min, design.beta_max] = [0.0, 1.0], got 2.0")
    assert validate(config("optimize", platoon={"beta": 1e9}))["platoon"]["beta"] == 1e9


@pytest.mark.parametrize("quantity", ["collision", "detachment"])
def test_risk_objectives_need_eps_below_one_half(quantity):
    key = "eps_collision" if quantity == "collision" else "eps_detachment"
    for reduction in ("max", "mean"):
        objective = f"{reduction}_{quantity}"
        ok = validate(config("optimize", risk={**RISK_FULL, key: BELOW_HALF}, design={"objective": objective}))
        assert ok["risk"][key] == BELOW_HALF
        for eps in (0.5, 0.75):
            refused(config("optimize", risk={**RISK_FULL, key: eps}, design={"objective": objective}),
                    f"risk.{key}: expected a value < 0.5 for a *_{quantity} objective (at eps >= 0.5 the risk is 0), "
                    f"got {eps!r}")
    spec = "c" if quantity == "collision" else "a"
    refused(config("optimize", design={"objective": f"max_{quantity}"}),
            f"risk.{spec}: required key is missing for design.objective 'max_{quantity}'")
    # eps >= 0.5 is fine when the objective does not use that risk
    assert validate(config("optimize", risk={**RISK_FULL, key: 0.75}))["risk"][key] == 0.75


def test_objective_names_and_mappings():
    names = str(OBJECTIVES)
    assert validate(config("optimize", design={"objective": "mean_sigma"}))["design"]["objective"] == "mean_sigma"
    refused(config("optimize", design={"objective": "maxx"}), f"design.objective: expected one of {names}, got 'maxx'")
    out = validate(config("optimize", design={"objective": {"max_sigma": 1, "mean_sigma": TINY}}))
    assert out["design"]["objective"] == {"max_sigma": 1.0, "mean_sigma": TINY}
    assert type(out["design"]["objective"]["max_sigma"]) is float
    refused(config("optimize", design={"objective": {"max_sigma": 0.0}}),
            "design.objective.max_sigma: expected a value > 0, got 0.0")
    refused(config("optimize", design={"objective": {"max_sigma": -1}}),
            "design.objective.max_sigma: expected a value > 0, got -1.0")
    refused(config("optimize", design={"objective": {"nope": 1.0}}),
            f"design.objective.nope: expected one of {names}, got 'nope'")
    refused(config("optimize", design={"objective": {}}),
            f"design.objective: expected one of {names} or a mapping name -> weight, got {{}}")
    refused(config("optimize", design={"objective": 3}),
            f"design.objective: expected one of {names} or a mapping name -> weight, got 3")


def test_pairs_are_successive_vehicles_within_the_platoon():
    def sweep(pair):
        return config("sweep", sweep={"parameter": "tau", "values": [0.1], "pair": pair})
    for pair in ([1, 2], [2, 1], [3, 4], [4, 3]):
        assert validate(sweep(pair))["sweep"]["pair"] == pair
    for pair in ([1, 3], [0, 1], [4, 5], [2, 2], [-1, 0]):
        refused(sweep(pair), f"sweep.pair: expected successive vehicles [i, i+1] within 1..4, got {pair!r}")
    for pair in ([1, 2.0], [True, 2], [1, 2, 3], [1], 1, "1,2"):
        refused(sweep(pair), f"sweep.pair: expected two successive vehicle numbers [i, i+1], got {pair!r}")
    assert validate(config("optimize", design={"objective": "pair_sigma", "pair": [2, 3]}))["design"]["pair"] == [2, 3]
    refused(config("optimize", design={"objective": "pair_sigma", "pair": [3, 5]}),
            "design.pair: expected successive vehicles [i, i+1] within 1..4, got [3, 5]")


def test_grid_values():
    for kind, section, extra in (("frontier", "frontier", {}), ("sweep", "sweep", {"parameter": "tau"})):
        assert validate(config(kind, **{section: {**extra, "values": [0.0, 2.5]}}))[section]["values"] == [0.0, 2.5]
        refused(config(kind, **{section: {**extra, "values": [0.0, -TINY]}}),
                f"{section}.values[1]: expected a value >= 0, got {-TINY!r}")
        refused(config(kind, **{section: {**extra, "values": []}}), f"{section}.values: expected a non-empty list, got []")
    refused(config("sweep", sweep={"parameter": "k", "values": [1.0]}),
            "sweep.parameter: expected one of ['scale', 'beta', 'tau', 'g', 'd'], got 'k'")
    refused(config("frontier", frontier={"sweep": "rho", "values": [1.0]}),
            "frontier.sweep: expected one of ['mu', 'xi_max'], got 'rho'")


# ------------------------------------- config ranges wider than what the run accepts (issue 16)
MISMATCHES = {
    # rd.frontier refuses xi_max = 0 (design/pareto.py: "> 0 for xi_max")
    "frontier xi_max = 0": config("frontier", frontier={"sweep": "xi_max", "values": [0.0, 1.0]}),
    # the sweep sets platoon.beta / g / d or multiplies the weights: 0 is refused by Platoon / the graph check
    "sweep beta = 0": config("sweep", sweep={"parameter": "beta", "values": [0.0, 1.0]}),
    "sweep g = 0": config("sweep", sweep={"parameter": "g", "values": [0.0, 1.0]}),
    "sweep d = 0": config("sweep", sweep={"parameter": "d", "values": [0.0, 1.0]}),
    "sweep scale = 0": config("sweep", sweep={"parameter": "scale", "values": [0.0, 1.0]}),
    # the p-cycle of n vehicles needs 1 <= p <= (n - 1) // 2 (the default cycle_p = 2 fails for n = 4)
    "p_cycle p = 2, n = 4": config(graph={"kind": "p_cycle"}),
    # optimize: a vehicle budget is a number or n numbers
    "vehicle_budget of 3 for n = 4": config("optimize", design={"vehicle_budget": [1.0, 1.0, 1.0]}),
    # optimize: *_avar / *_evar need a collision spec with eps < 0.5
    "max_avar without risk": config("optimize", design={"objective": "max_avar"}),
    "max_evar at eps_collision 0.5": config("optimize", risk={"c": 2.0, "eps_collision": 0.5},
                                            design={"objective": "max_evar"}),
    # optimize: *_rate needs a collision or detachment spec (c > 1 for the collision level)
    "max_rate without risk": config("optimize", design={"objective": "max_rate"}),
    "max_rate at c = 1": config("optimize", risk={"c": 1.0, "eps_collision": 0.1}, design={"objective": "max_rate"}),
}


# the message of each (the key path first: the error names what to change)
MISMATCH_MESSAGES = {
    "frontier xi_max = 0": r"^frontier\.values: expected values > 0 for frontier\.sweep 'xi_max'",
    "sweep beta = 0": r"^sweep\.values: expected values > 0 for sweep\.parameter 'beta', got \[0\.0, 1\.0\]",
    "sweep g = 0": r"^sweep\.values: expected non-zero values for sweep\.parameter 'g'",
    "sweep d = 0": r"^sweep\.values: expected values > 0 for sweep\.parameter 'd'",
    "sweep scale = 0": r"^sweep\.values: expected values > 0 \(scale 0 removes every link\)",
    "p_cycle p = 2, n = 4": r"^graph\.cycle_p: expected an integer in \[1, \(n - 1\) // 2\] = \[1, 1\] for n = 4",
    "vehicle_budget of 3 for n = 4": r"^design\.vehicle_budget: expected one budget per vehicle \(n = 4 values\)",
    "max_avar without risk": r"^risk\.c: required key is missing for design\.objective 'max_avar'",
    "max_evar at eps_collision 0.5": r"^risk\.eps_collision: expected a value < 0\.5 for a \*_evar objective",
    "max_rate without risk": r"^risk: required keys are missing for design\.objective 'max_rate'",
    "max_rate at c = 1": r"^risk\.c: expected a value > 1 for a \*_rate objective",
}


@pytest.mark.parametrize("case", list(MISMATCHES))
def test_config_refuses_what_the_run_refuses(case):
    # each of these passed validation and was refused only when the run started (found by issue 16's check)
    with pytest.raises(ConfigError, match=MISMATCH_MESSAGES[case]):
        validate(MISMATCHES[case])


def test_config_accepts_the_edges_the_run_accepts():
    assert validate(config("frontier", frontier={"sweep": "xi_max", "values": [TINY, 1.0]}))
    assert validate(config("sweep", sweep={"parameter": "g", "values": [TINY, 1.0]}))
    assert validate(config("sweep", sweep={"parameter": "tau", "values": [0.0, 0.1]}))
    assert validate(config("optimize", design={"vehicle_budget": [1.0] * 4}))
    assert validate(config("optimize", design={"vehicle_budget": 2.0}))
    assert validate(config(platoon={"n": 5}, graph={"kind": "p_cycle", "cycle_p": 2}))
    assert validate(config("optimize", risk={"c": 1.0 + 1e-9, "eps_collision": 0.1}, design={"objective": "max_rate"}))
