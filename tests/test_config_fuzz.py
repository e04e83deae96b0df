"""Fuzzing the config path of ``riskdesign run`` (issue 11): no traceback, no NaN accepted, nothing written.

Each example takes a valid config of one of the experiment kinds, breaks it
(a leaf replaced by junk — NaN, ±inf, 0, negatives, huge numbers, strings
that look like numbers, containers, None, booleans — a key deleted, an
unknown key added), writes it as YAML and runs the real CLI on it.  The
experiment itself is replaced by a stub (the run would take seconds per
example); everything before it — YAML loading, schema, cross-field checks,
graph files, resource estimates — is the real code.  Asserted:

* a rejected config gives exit status 2 and exactly one line on stderr,
  ``riskdesign: error: ...`` — never a traceback;
* a config with NaN in a numeric field is always rejected (NaN never passes
  as a valid — and so possibly "safe" — value);
* nothing is written for a rejected config (the output folder is not created).

A small number of examples runs by default; ``-m slow`` runs 10 000.
"""

from __future__ import annotations

import copy
import math
import pathlib
import tempfile

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from riskdesign.app import cli, runner

PLATOON = {"n": 4, "g": 1.5, "tau": 0.1, "d": 0.5, "beta": 2.2}
RISK = {"c": 1.5, "eps_collision": 0.05, "a": 2.0, "h": 3.0, "eps_detachment": 0.1}
BASES = [
    {"experiment": "evaluate", "seed": 1, "platoon": PLATOON, "risk": RISK, "graph": {"kind": "path", "k": 1.0}},
    {"experiment": "optimize", "seed": 2, "platoon": PLATOON, "risk": RISK,
     "graph": {"kind": "random", "p": 0.5, "weight": [0.5, 1.5]},
     "design": {"objective": "max_collision", "n_starts": 2, "tol": 1e-8}},
    {"experiment": "frontier", "seed": 3, "platoon": PLATOON, "risk": RISK, "graph": {"kind": "complete", "k": 1.0},
     "design": {"objective": "max_sigma"}, "frontier": {"sweep": "mu", "values": [0.0, 0.01]}},
    {"experiment": "sweep", "seed": 4, "platoon": PLATOON, "risk": RISK, "graph": {"kind": "complete", "k": 1.0},
     "sweep": {"parameter": "beta", "values": [1.0, 2.0]}},
]
JUNK = [math.nan, math.inf, -math.inf, 0, -1, -1e-3, 1e308, 10**20, "abc", "1e-3", "nan", "", [], [1, "x"], {},
        {"a": 1}, None, True, False, 0.5, 2, 1e-12]


def _paths(tree, prefix=()):
    """Every (path, leaf) of a nested config (lists are leaves: they are values of one key)."""
    if isinstance(tree, dict):
        for key, value in tree.items():
            yield from _paths(value, prefix + (key,))
    else:
        yield prefix, tree


def _set(tree, path, value):
    node = tree
    for key in path[:-1]:
        node = node[key]
    if value is _DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value


_DELETE = object()


@st.composite
def broken_configs(draw):
    """(config, whether a numeric field now holds NaN)."""
    config = copy.deepcopy(draw(st.sampled_from(BASES)))
    paths = [p for p, _ in _paths(config)]
    nan_paths = set()   # numeric fields that were given NaN
    for _ in range(draw(st.integers(1, 3))):
        action = draw(st.sampled_from(["junk", "junk", "delete", "unknown"]))
        paths = [p for p, _ in _paths(config)]
        if action == "unknown":
            where = draw(st.sampled_from([()] + [p[:1] for p in paths if isinstance(config.get(p[0]), dict)]))
            _set(config, where + (draw(st.sampled_from(["colour", "bta", "Seed"])),), 1.0)
            continue
        path = draw(st.sampled_from(paths))
        if action == "delete" and path != ("experiment",):
            _set(config, path, _DELETE)
            continue
        old = dict(_paths(config))[path]
        # a copy: JUNK's dicts are shared, and a later action writing into one (path + ("a",)) mutated JUNK
        # itself -- a dict came to contain itself (RecursionError) and generation depended on earlier examples
        value = copy.deepcopy(draw(st.sampled_from(JUNK)))
        _set(config, path, value)
        if isinstance(value, float) and math.isnan(value) and isinstance(old, (int, float)) \
                and not isinstance(old, bool):
            nan_paths.add(path)
    # a NaN written into a number and then deleted by a later action (or overwritten) no longer counts
    remaining = dict(_paths(config))
    nan_in_number = any(isinstance(remaining.get(p), float) and math.isnan(remaining[p]) for p in nan_paths)
    return config, nan_in_number


@pytest.fixture
def stubbed_execute(monkeypatch):
    """Replace the experiment (the only writer) by a stub that records that the config was accepted."""
    accepted = []

    def execute(module, config, out_dir, **kwargs):
        accepted.append(config)
        return runner.RunOutcome({"experiment": config["experiment"]}, False)

    monkeypatch.setattr(runner, "execute", execute)
    return accepted


def _run_cli(config, capsys):
    with tempfile.TemporaryDirectory() as tmp:
        path = pathlib.Path(tmp) / "config.yaml"
        path.write_text(yaml.safe_dump(config, allow_unicode=True), encoding="utf-8")
        out = pathlib.Path(tmp) / "out"
        try:
            code = cli.main(["run", str(path), "--out", str(out), "--quiet"])
        except SystemExit as exc:  # errors end the program the way argparse does
            code = exc.code
        written = out.exists()
    captured = capsys.readouterr()
    return code, captured.err, written


def _check(example, stubbed_execute, capsys):
    config, nan_in_number = example
    before = len(stubbed_execute)
    code, err, written = _run_cli(config, capsys)
    accepted = len(stubbed_execute) > before
    assert not written, "a config was written to --out before or without being accepted"
    if accepted:
        assert code == 0, err
        assert not nan_in_number, f"a NaN number was accepted: {config}"
    else:
        assert code == 2, (code, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("riskdesign: error: "), err
        assert "Traceback" not in err


SUPPRESS = [HealthCheck.function_scoped_fixture, HealthCheck.too_slow]


def test_the_unbroken_configs_are_accepted(stubbed_execute, capsys):
    for base in BASES:
        code, err, written = _run_cli(base, capsys)
        assert code == 0 and not written, err
    assert [c["experiment"] for c in stubbed_execute] == [b["experiment"] for b in BASES]


@settings(max_examples=60, deadline=None, suppress_health_check=SUPPRESS)
@given(example=broken_configs())
def test_broken_configs_give_one_line_and_write_nothing(example, stubbed_execute, capsys):
    _check(example, stubbed_execute, capsys)


@pytest.mark.slow
@settings(max_examples=10_000, deadline=None, suppress_health_check=SUPPRESS)
@given(example=broken_configs())
def test_broken_configs_long_run(example, stubbed_execute, capsys):
    _check(example, stubbed_execute, capsys)
