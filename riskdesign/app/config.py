"""Experiment configuration files: safe loading and a schema generated from the typed objects.

A configuration is a YAML mapping with an ``experiment:`` kind and sections.
It is validated *before any work and before anything is written*: unknown
keys are rejected, types, ranges and options are checked, cross-field rules
are applied, and every error names the key path, e.g.
``design.objective: expected one of [...], got 'maxx'``
(:class:`~riskdesign.errors.ConfigError`).  Defaults are filled in, so the
validated mapping is the fully *resolved* configuration.

One definition per parameter
----------------------------
The sections that describe a platoon, a risk specification or a design are
**generated** from the typed objects that the functions take
(:class:`~riskdesign.Platoon`, :class:`~riskdesign.Collision`,
:class:`~riskdesign.Detachment`, :class:`~riskdesign.Objective`,
:class:`~riskdesign.DesignConstraints`, :class:`~riskdesign.DesignOptions`):
each field's :class:`~riskdesign._validation.Param` (kind, range, default,
meaning) becomes the config key, so a config accepts exactly what the
function accepts.  :func:`platoon_of`, :func:`objective_of`, ... build the
objects from a validated config.  ``docs/config.md`` is generated from the
same schema (:func:`reference_markdown`).

Adding an experiment kind
-------------------------
Write ``riskdesign/app/kinds/<kind>.py`` with ``run(config, out_dir, *, quiet)``
and either add ``EXPERIMENTS["<kind>"] = {...sections...}`` here, or define
``SECTIONS`` (same format: name -> (schema, required)) in the module.
"""

from __future__ import annotations

import copy
import dataclasses
import importlib
import math
import pathlib
import pkgutil
from typing import Any

import numpy as np

from .._validation import REQUIRED, Param, declared_params, short_repr
from ..design.problem import OBJECTIVES, DesignConstraints, DesignOptions, Objective
from ..errors import ConfigError, InvalidArgumentError, InvalidTypeError
from ..model.parameters import Platoon
from ..risk.specs import Collision, Detachment

__all__ = ["Field", "load_config", "validate", "EXPERIMENTS", "SECTIONS", "schema_of", "platoon_of",
           "collision_of", "detachment_of", "objective_of", "constraints_of", "options_of", "reference_markdown"]

#: a config key is declared exactly like a typed object's field
Field = Param


def schema_of(cls, *, rename: dict | None = None, skip=(), optional: bool = False) -> dict:
    """Config keys of a typed parameter object: one :class:`Param` per declared field.

    ``rename`` maps field names to key names; ``optional`` makes every key
    nullable with default null (for sections where the object is optional).
    """
    rename = rename or {}
    out = {}
    for name, declared in declared_params(cls).items():
        if name in skip:
            continue
        if optional:
            declared = dataclasses.replace(declared, nullable=True, default=None)
        out[rename.get(name, name)] = declared
    return out


def _req(kind, **kw):
    return Field(kind, **kw)


def _opt(kind, default, **kw):
    return Field(kind, default=default, **kw)


_COLLISION_KEYS = {"c": "c", "eps": "eps_collision"}
_DETACHMENT_KEYS = {"a": "a", "h": "h", "eps": "eps_detachment"}

PLATOON = {
    "n": _req("int", low=2, doc="number of vehicles (vehicle 1 is the rear, n the leader)"),
    **schema_of(Platoon),
    "beta": _req("float", low=0.0, low_open=True, doc="gain beta > 0 (the start, or fixed, value of a design)"),
}
RISK = {**schema_of(Collision, rename=_COLLISION_KEYS, optional=True),
        **schema_of(Detachment, rename=_DETACHMENT_KEYS, optional=True)}
GRAPH = {
    "kind": _opt("choice", "random", choices=("random", "complete", "path", "p_cycle", "spatial_decay", "file"),
                 doc="start graph"),
    "k": _opt("float", 1.0, low=0.0, low_open=True, doc="uniform weight of complete/path/p_cycle, k0 of spatial_decay"),
    "p": _opt("float", 0.3, low=0.0, high=1.0, low_open=True, doc="edge probability of the random graph"),
    "weight": _opt("list", [0.5, 1.5], item=Field("float", low=0.0, low_open=True),
                   doc="[low, high] of the random graph's weights"),
    "cycle_p": _opt("int", 2, low=1, doc="p of the p-cycle"),
    "gamma": _opt("float", 0.5, low=0.0, doc="decay rate of spatial_decay"),
    "file": _opt("str", None, nullable=True, doc="GraphML or edge-list file (relative to the config's folder)"),
    "order": _opt("list", None, nullable=True, item=Field("any"),
                  doc="the file's node labels in vehicle order, rear first (see rd.vehicle_order)"),
    "scale": _opt("float", 1.0, low=0.0, low_open=True, doc="factor on every weight"),
}
DESIGN = {
    **schema_of(Objective, rename={"terms": "objective"}),
    **schema_of(DesignConstraints),
    **schema_of(DesignOptions, skip=("seed",)),
    "allowed": _opt("choice", "all", choices=("all", "start", "path", "range"),
                    doc="links that may carry weight: all pairs, the start's, the path, or vehicles at most "
                        "design.range apart"),
    "range": _opt("int", None, low=1, nullable=True, doc="communication range r for allowed: range"),
}
#: keys of the first design layer and what replaced them
REMOVED = {
    "optimizer": "the interior-point solver has no first-order optimizer to choose",
    "learning_rate": "the interior-point solver has no learning rate",
    "schedule": "the interior-point solver has no learning-rate schedule",
    "max_steps": "use max_iter (interior-point iterations)",
    "rtol": "use tol (KKT residual tolerance)",
    "gtol": "use tol (KKT residual tolerance)",
    "optimize_beta": "use fix_beta (its negation)",
    "prune_tol": "use max_links (a link budget)",
    "barrier_width": "the stability margin is a constraint now",
    "barrier_weight": "the stability margin is a constraint now",
}
FRONTIER = {
    "sweep": _opt("choice", "mu", choices=("mu", "xi_max"), doc="swept quantity"),
    "values": _req("list", item=Field("float", low=0.0), doc="grid of mu >= 0 or xi_max > 0, in sweep order"),
}
SWEEP = {
    "parameter": _req("choice", choices=("scale", "beta", "tau", "g", "d"), doc="swept quantity"),
    "values": _req("list", item=Field("float", low=0.0), doc="grid of values"),
    "pair": _opt("pair", None, nullable=True, doc="report one pair [i, i+1] instead of the maximum"),
}
OUTPUT = {
    "figures": _opt("bool", True, doc="write PNG figures"),
    "graphml": _opt("bool", True, doc="write GraphML files of the graphs"),
}

#: sections shared by every experiment kind (name -> (schema, required))
SECTIONS = {"platoon": (PLATOON, True), "risk": (RISK, False), "graph": (GRAPH, False),
            "output": (OUTPUT, False)}

#: experiment kind -> extra sections (name -> (schema, required))
EXPERIMENTS = {
    "evaluate": {},
    "optimize": {"design": (DESIGN, False)},
    "frontier": {"design": (DESIGN, False), "frontier": (FRONTIER, True)},
    "sweep": {"sweep": (SWEEP, True)},
}
_TOP = {"experiment", "seed", "name", "description"}


def _fail(path, what, value):
    raise ConfigError(f"{path}: expected {what}, got {short_repr(value)}")


def _check_objective(path, value):
    names = list(OBJECTIVES)
    if isinstance(value, str):
        if value not in names:
            _fail(path, f"one of {names}", value)
        return value
    if not isinstance(value, dict) or not value:
        _fail(path, f"one of {names} or a mapping name -> weight", value)
    for name, weight in value.items():
        if name not in names:
            _fail(f"{path}.{name}", f"one of {names}", name)
        _check_field(f"{path}.{name}", Field("float", low=0.0, low_open=True), weight)
    return {k: float(v) for k, v in value.items()}


def _check_field(path, field: Param, value):
    if value is None and field.nullable:
        return None
    if field.kind == "objective":
        return _check_objective(path, value)
    if field.kind == "pair":
        if not (isinstance(value, list) and len(value) == 2 and all(isinstance(v, int) and not isinstance(v, bool)
                                                                    for v in value)):
            _fail(path, "two successive vehicle numbers [i, i+1]", value)
        return list(value)
    if field.kind == "list":
        if not isinstance(value, list) or not value:
            _fail(path, "a non-empty list", value)
        return [_check_field(f"{path}[{i}]", field.item, v) for i, v in enumerate(value)]
    if field.kind == "any":
        return value
    if field.interval and isinstance(value, list):
        value = tuple(value)
    try:
        checked = field.check(value, path)
    except (InvalidArgumentError, InvalidTypeError) as exc:
        raise ConfigError(str(exc)) from None
    return list(checked) if isinstance(checked, tuple) else checked


def _check_section(path, schema, data):
    if data is None:
        data = {}
    if not isinstance(data, dict):
        _fail(path, "a mapping", data)
    for key in data:
        if key not in schema:
            if path == "design" and key in REMOVED:
                raise ConfigError(f"design.{key}: removed ({REMOVED[key]}); remove the key")
            raise ConfigError(f"{path}.{key}: unknown key (expected one of {sorted(schema)})")
    out = {}
    for key, field in schema.items():
        if key in data:
            out[key] = _check_field(f"{path}.{key}", field, data[key])
        elif field.default is REQUIRED:
            raise ConfigError(f"{path}.{key}: required key is missing")
        else:
            out[key] = copy.deepcopy(field.default)
    return out


def known_kinds() -> list:
    """Every experiment kind: the built-in ones and the modules in :mod:`riskdesign.app.kinds` with SECTIONS and run."""
    from . import kinds

    names = set(EXPERIMENTS)
    for info in pkgutil.iter_modules(kinds.__path__):
        if info.name not in names and not info.name.startswith("_") and info.name != "paper":
            names.add(info.name)
    return sorted(names)


def _sections_of(kind):
    if kind in EXPERIMENTS:
        return EXPERIMENTS[kind]
    try:
        module = importlib.import_module(f"riskdesign.app.kinds.{kind}")
    except ImportError:
        module = None
    if module is None or not hasattr(module, "SECTIONS") or not hasattr(module, "run"):
        _fail("experiment", f"one of {known_kinds()}", kind)
    return module.SECTIONS


# ---------------------------------------------------------------------------- builders
def _built(path: str, build):
    """Build a typed object, naming the config section in any error."""
    try:
        return build()
    except (InvalidArgumentError, InvalidTypeError) as exc:
        raise ConfigError(f"{path}.{exc}") from None


def platoon_of(config: dict) -> Platoon:
    """The :class:`~riskdesign.Platoon` of a validated config."""
    p = config["platoon"]
    tau = tuple(p["tau"]) if isinstance(p["tau"], list) else p["tau"]
    return _built("platoon", lambda: Platoon(g=p["g"], tau=tau, d=p["d"]))


def collision_of(config: dict):
    """The :class:`~riskdesign.Collision` of a validated config, or None when its keys are null."""
    r = config.get("risk", {})
    if r.get("c") is None and r.get("eps_collision") is None:
        return None
    return _built("risk", lambda: Collision(c=r["c"], eps=r["eps_collision"]))


def detachment_of(config: dict):
    """The :class:`~riskdesign.Detachment` of a validated config, or None when its keys are null."""
    r = config.get("risk", {})
    if all(r.get(k) is None for k in ("a", "h", "eps_detachment")):
        return None
    return _built("risk", lambda: Detachment(a=r["a"], h=r["h"], eps=r["eps_detachment"]))


def objective_of(config: dict) -> Objective:
    """The :class:`~riskdesign.Objective` of a validated config's ``design`` section."""
    d = config["design"]
    return _built("design", lambda: Objective(d["objective"], pair=d["pair"], temperature=d["temperature"],
                                              mu=d["mu"], rho=d["rho"]))


def constraints_of(config: dict) -> DesignConstraints:
    """The :class:`~riskdesign.DesignConstraints` of a validated config."""
    d = config["design"]
    keys = declared_params(DesignConstraints)
    return _built("design", lambda: DesignConstraints(**{k: d[k] for k in keys}))


def options_of(config: dict) -> DesignOptions:
    """The :class:`~riskdesign.DesignOptions` of a validated config (the seed is the top-level ``seed``)."""
    d = config["design"]
    keys = [k for k in declared_params(DesignOptions) if k != "seed"]
    return _built("design", lambda: DesignOptions(seed=config["seed"], **{k: d[k] for k in keys}))


# ------------------------------------------------------------------------ cross-checks
def _cross_checks(cfg, source_dir):
    n = cfg["platoon"]["n"]
    _check_memory(n)
    for section in ("design", "sweep"):
        pair = cfg.get(section, {}).get("pair")
        if pair is not None and not (abs(pair[1] - pair[0]) == 1 and 1 <= min(pair) and max(pair) <= n):
            _fail(f"{section}.pair", f"successive vehicles [i, i+1] within 1..{n}", pair)
    graph = cfg.get("graph", {})
    if graph.get("kind") == "file":
        if not graph.get("file"):
            raise ConfigError("graph.file: required key is missing for graph.kind = 'file'")
        path = pathlib.Path(graph["file"])
        if not path.is_absolute() and source_dir is not None:
            path = pathlib.Path(source_dir) / path   # relative to the config file, not the working directory
        if not path.is_file():
            _fail("graph.file", "an existing GraphML or edge-list file", str(path))
        graph["file"] = str(path)
    weight = graph.get("weight")
    if weight is not None and not (len(weight) == 2 and weight[0] <= weight[1]):
        _fail("graph.weight", "[low, high] with low <= high", weight)
    if graph.get("kind") == "p_cycle" and not 1 <= graph["cycle_p"] <= (n - 1) // 2:
        _fail("graph.cycle_p", f"an integer in [1, (n - 1) // 2] = [1, {(n - 1) // 2}] for n = {n} (a p-cycle "
              "links each vehicle to the p nearest on either side)", graph["cycle_p"])
    _grid_checks(cfg)
    if not {"g", "tau"} <= set(cfg["platoon"]):
        return   # a kind with its own platoon section (the paper experiments read only n)
    platoon = platoon_of(cfg)
    collision, detachment = collision_of(cfg), detachment_of(cfg)
    for name, spec in (("collision", collision), ("detachment", detachment)):
        if spec is not None and platoon.d is None:
            raise ConfigError(f"platoon.d: required key is missing for the {name} risk")
    if platoon.is_interval and cfg["experiment"] not in ("optimize", "frontier"):
        _fail("platoon.tau", "a single delay for this experiment kind (an interval [lo, hi] is for optimize and "
              "frontier)", cfg["platoon"]["tau"])
    if "design" in cfg:
        _design_checks(cfg, platoon, collision, detachment)


# sweep parameters: the values the run accepts (riskdesign.Platoon, sigma's beta, a connected graph)
_SWEEP_VALUE_RULES = {"beta": ("values > 0", lambda v: v > 0), "d": ("values > 0", lambda v: v > 0),
                      "scale": ("values > 0 (scale 0 removes every link)", lambda v: v > 0),
                      "g": ("non-zero values", lambda v: v != 0)}


def _grid_checks(cfg) -> None:
    """Sweep and frontier values the run would refuse, refused here with the key path."""
    sweep = cfg.get("sweep") if cfg["experiment"] == "sweep" else None
    if sweep and sweep.get("parameter") in _SWEEP_VALUE_RULES:
        what, ok = _SWEEP_VALUE_RULES[sweep["parameter"]]
        if not all(ok(v) for v in sweep["values"]):
            _fail("sweep.values", f"{what} for sweep.parameter {sweep['parameter']!r}", sweep["values"])
    frontier = cfg.get("frontier") if cfg["experiment"] == "frontier" else None
    if frontier and frontier.get("sweep") == "xi_max" and not all(v > 0 for v in frontier["values"]):
        _fail("frontier.values", "values > 0 for frontier.sweep 'xi_max' (caps on the effective resistance)",
              frontier["values"])


def _risk_term_checks(cfg, objective, collision, detachment) -> None:
    """The risk keys each objective term needs, with the ranges the optimizer accepts."""
    needs = set(objective.quantities)
    name = cfg["design"]["objective"]
    specs = {"collision": (collision, "c", "eps_collision"), "detachment": (detachment, "a", "eps_detachment")}
    for quantity, (spec, key, eps_key) in specs.items():
        tail = quantity == "collision" and needs & {"avar", "evar"}  # AVaR/EVaR at the collision spec's eps
        if quantity not in needs and not tail:
            continue
        label = quantity if quantity in needs else "/".join(sorted(tail))
        if spec is None:
            raise ConfigError(f"risk.{key}: required key is missing for design.objective {name!r}")
        if not spec.eps < 0.5:
            _fail(f"risk.{eps_key}", f"a value < 0.5 for a *_{label} objective (at eps >= 0.5 the risk is 0)", spec.eps)
    if "rate" not in needs:
        return
    if collision is None and detachment is None:
        raise ConfigError(f"risk: required keys are missing for design.objective {name!r}: the collision "
                          "(c, eps_collision) or detachment (a, h, eps_detachment) events to count")
    if collision is not None and not collision.c > 1:
        _fail("risk.c", "a value > 1 for a *_rate objective (the collision level d/c below the target gap)",
              collision.c)
    if detachment is not None and not detachment.a - 1.0 / (detachment.h * cfg["platoon"]["d"]) > 1:
        _fail("risk.a", "a * d - 1/h > d for a *_rate objective (the detachment level above the target gap)",
              detachment.a)


def _design_checks(cfg, platoon, collision, detachment):
    design = cfg["design"]
    objective = objective_of(cfg)
    constraints = constraints_of(cfg)
    options_of(cfg)
    _risk_term_checks(cfg, objective, collision, detachment)
    n = cfg["platoon"]["n"]
    budget = design.get("vehicle_budget")
    if budget is not None and np.ndim(budget) == 1 and np.shape(budget)[0] != n:   # a vector, or one number
        _fail("design.vehicle_budget", f"one budget per vehicle (n = {n} values) or a single number", budget)
    beta = cfg["platoon"]["beta"]
    lo = constraints.beta_min if constraints.beta_min is not None else 0.0
    hi = constraints.beta_max if constraints.beta_max is not None else math.inf
    if not lo <= beta <= hi:
        _fail("platoon.beta", f"a value in [design.beta_min, design.beta_max] = [{lo}, {hi}]", beta)
    if design["allowed"] == "range" and design["range"] is None:
        raise ConfigError("design.range: required key is missing for design.allowed = 'range'")
    if constraints.max_links is not None and constraints.max_links < cfg["platoon"]["n"] - 1:
        _fail("design.max_links", f"at least n - 1 = {cfg['platoon']['n'] - 1} (a connected graph)",
              constraints.max_links)
    del platoon


def _check_memory(n: int) -> None:
    """Dense (n, n) weight matrices and their eigenvectors: refuse before anything is allocated."""
    from .._resources import array_bytes, check_memory

    try:
        check_memory(array_bytes((n, n), copies=6), what=f"platoon.n: {n} vehicles need dense (n, n) matrices",
                     knob="platoon.n")
    except Exception as exc:  # ResourceError: reported as a config error with the key path
        raise ConfigError(str(exc)) from None


# ------------------------------------------------------------------------------ entry
def validate(config: dict, *, source_dir=None) -> dict:
    """Validate a configuration mapping; return the resolved copy (defaults filled).

    Parameters
    ----------
    config : dict
    source_dir : path, optional
        Folder of the config file: relative ``graph.file`` paths are resolved against it.

    Raises
    ------
    ConfigError
        Naming the key path of the first problem, before any work is done.

    Examples
    --------
    >>> from riskdesign.app.config import validate
    >>> cfg = validate({"experiment": "evaluate",
    ...                 "platoon": {"n": 4, "g": 1.0, "tau": 0.1, "d": 1.0, "beta": 2.0}})
    >>> cfg["seed"], cfg["graph"]["kind"]
    (0, 'random')
    >>> validate({"experiment": "evaluate", "platoon": {"n": 4, "g": 1.0, "tau": 0.1, "d": 1.0, "beta": 2.0},
    ...           "colour": 1})
    Traceback (most recent call last):
    ...
    riskdesign.errors.ConfigError: colour: unknown key (expected one of [...])
    """
    if not isinstance(config, dict):
        _fail("config", "a mapping at the top level", config)
    kind = config.get("experiment")
    if kind is None:
        raise ConfigError("experiment: required key is missing")
    if not isinstance(kind, str):
        _fail("experiment", f"one of {known_kinds()}", kind)
    sections = {**SECTIONS, **_sections_of(kind)}
    for key in config:
        if key not in sections and key not in _TOP:
            raise ConfigError(f"{key}: unknown key (expected one of {sorted(set(sections) | _TOP)})")
    out: dict[str, Any] = {"experiment": kind}
    out["seed"] = _check_field("seed", Field("int", low=0), config.get("seed", 0))
    for key in ("name", "description"):
        if key in config:
            out[key] = _check_field(key, Field("str"), config[key])
    for name, (schema, required) in sections.items():
        if required and name not in config:
            raise ConfigError(f"{name}: required section is missing")
        out[name] = _check_section(name, schema, config.get(name))
    _cross_checks(out, source_dir)
    return out


def load_config(config_or_path) -> dict:
    """Read (safe YAML 1.2, :func:`riskdesign.app.yaml_loader.load_yaml`) and :func:`validate` a config."""
    from .yaml_loader import load_yaml

    if isinstance(config_or_path, dict):
        return validate(copy.deepcopy(config_or_path))
    path = pathlib.Path(config_or_path)
    if not path.is_file():
        raise ConfigError(f"config: expected an existing YAML file, got {str(path)!r}")
    return validate(load_yaml(path), source_dir=path.resolve().parent)


# --------------------------------------------------------------------------- reference
def _describe(field: Param) -> str:
    if field.kind == "list":
        return f"list of {_describe(field.item)}" if field.item is not None else "list"
    if field.kind == "any":
        return "any value"
    return field.describe()


def reference_markdown() -> str:
    """The config reference (every section, key, type/range, default, meaning) as Markdown."""
    lines = ["# Configuration reference", "",
             "Generated by `riskdesign.app.config.reference_markdown()` from the same declarations that "
             "validate the functions' arguments (`python -m riskdesign.app.config > docs/config.md`).", "",
             "Top-level keys: `experiment` (the kind, required), `seed` (integer >= 0, default 0: every random "
             "thing is seeded from it), `name`, `description` (strings).", ""]
    blocks = [("platoon", PLATOON, "every kind (required)"), ("risk", RISK, "every kind (optional)"),
              ("graph", GRAPH, "every kind (the start graph)"), ("output", OUTPUT, "every kind"),
              ("design", DESIGN, "optimize, frontier, study"), ("frontier", FRONTIER, "frontier (required)"),
              ("sweep", SWEEP, "sweep (required)")]
    study = _sections_of("study")["study"][0]   # declared by the kind (riskdesign.app.kinds.study)
    blocks.append(("study", study, "study (required): the grid n × tau × family, one unit of work per point"))
    for name, schema, used in blocks:
        lines += [f"## `{name}` — {used}", "", "| key | type and range | default | meaning |", "|---|---|---|---|"]
        for key, field in schema.items():
            default = "required" if field.default is REQUIRED else f"`{field.default!r}`"
            unit = f" [{field.unit}]" if field.unit else ""
            lines.append(f"| `{key}` | {_describe(field)} | {default} | {field.doc}{unit} |")
        lines.append("")
    lines += ["Removed keys of the first design layer (a config using them gets an error naming the replacement):",
              ""] + [f"* `design.{k}`: {v}" for k, v in REMOVED.items()] + [""]
    lines += ["Experiment kinds: " + ", ".join(f"`{k}`" for k in known_kinds()) + " (the `paper_*` kinds and "
              "`simulate` declare their own sections, see `docs/reproduction.md` and `docs/simulate.md`).", ""]
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover - writes docs/config.md
    print(reference_markdown())
