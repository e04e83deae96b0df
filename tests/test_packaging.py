"""Packaging: what a regular (non-editable) install gets.

A real wheel is built from a copy of the sources (so the working tree gets
no ``build/``): it must hold the paper configs the CLI needs, ``py.typed``
and the LICENSE, no top-level package besides ``riskdesign`` (no
``experiments``, ``benchmarks`` or ``tests``), and the version written once,
in ``riskdesign/__init__.py``.  The dependency floors of ``pyproject.toml``
must be the versions pinned in ``constraints/floors.txt`` (the floors job of
``.ci/run`` installs exactly those).
"""

from __future__ import annotations

import ast
import email
import pathlib
import re
import shutil
import subprocess
import sys
import tomllib
import zipfile

import pytest

import riskdesign

ROOT = pathlib.Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    """A wheel built from a copy of pyproject.toml, README, LICENSE and riskdesign/ (plus the folders it must skip)."""
    src = tmp_path_factory.mktemp("src")
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(ROOT / name, src / name)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    shutil.copytree(ROOT / "riskdesign", src / "riskdesign", ignore=ignore)
    for decoy in ("experiments", "benchmarks", "tests", "configs"):  # with an __init__.py they would be found
        (src / decoy).mkdir()
        (src / decoy / "__init__.py").write_text("")
    out = tmp_path_factory.mktemp("wheel")
    done = subprocess.run([sys.executable, "-m", "pip", "wheel", str(src), "-w", str(out), "--no-deps", "-q"],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    (path,) = out.glob("riskdesign-*.whl")
    return zipfile.ZipFile(path)


def test_wheel_ships_the_paper_configs_the_cli_needs(wheel):
    names = set(wheel.namelist())
    shipped = sorted(n.rsplit("/", 1)[1] for n in names if n.startswith("riskdesign/app/paper_configs/"))
    assert shipped == sorted(p.name for p in (ROOT / "riskdesign/app/paper_configs").glob("*.yaml"))
    assert len(shipped) >= 9


def test_wheel_installs_no_top_level_package_but_riskdesign(wheel):
    tops = {n.split("/", 1)[0] for n in wheel.namelist()}
    assert {t for t in tops if not t.endswith(".dist-info")} == {"riskdesign"}
    (info,) = [t for t in tops if t.endswith(".dist-info")]
    assert wheel.read(f"{info}/top_level.txt").decode().split() == ["riskdesign"]


def test_wheel_has_py_typed_and_license(wheel):
    names = set(wheel.namelist())
    assert "riskdesign/py.typed" in names
    (license_file,) = [n for n in names if n.endswith("/licenses/LICENSE")]
    assert wheel.read(license_file).decode().startswith("MIT License")


def test_wheel_version_and_floors_come_from_the_single_sources(wheel):
    (meta,) = [n for n in wheel.namelist() if n.endswith(".dist-info/METADATA")]
    metadata = email.message_from_bytes(wheel.read(meta))
    assert metadata["Version"] == riskdesign.__version__
    assert metadata["License-Expression"] == "MIT"
    required = metadata.get_all("Requires-Dist")
    assert any(r.startswith("jax>=") for r in required) and not any(r.startswith("optax") for r in required)


def test_version_is_written_once():
    assert "version" not in PYPROJECT["project"] and "version" in PYPROJECT["project"]["dynamic"]
    assert PYPROJECT["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "riskdesign.__version__"}
    assert re.fullmatch(r"\d+\.\d+\.\d+", riskdesign.__version__)
    hits = [p for p in ROOT.glob("riskdesign/**/*.py")
            if re.search(rf"""['"]{re.escape(riskdesign.__version__)}['"]""", p.read_text())]
    assert [p.relative_to(ROOT).as_posix() for p in hits] == ["riskdesign/__init__.py"]


def test_py_typed_and_license_exist_in_the_tree():
    assert (ROOT / "riskdesign" / "py.typed").is_file()
    assert "py.typed" in PYPROJECT["tool"]["setuptools"]["package-data"]["riskdesign"]
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")
    assert PYPROJECT["project"]["license"] == "MIT"


def _floors(requirements):
    from packaging.version import Version  # a dependency of matplotlib

    out = {}
    for req in requirements:
        match = re.fullmatch(r"([A-Za-z0-9_.-]+)>=([0-9][0-9a-z.]*)", req.replace(" ", ""))
        assert match, f"{req}: expected 'name>=version' (a floor and nothing else)"
        out[match.group(1).lower()] = Version(match.group(2))
    return out


def test_floors_file_pins_exactly_the_pyproject_floors():
    from packaging.version import Version

    pins = {}
    for line in (ROOT / "constraints/floors.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, version = line.split("==")
            pins[name.strip().lower()] = Version(version.strip())
    runtime = _floors(PYPROJECT["project"]["dependencies"])
    test = _floors(PYPROJECT["project"]["optional-dependencies"]["test"])
    for name, version in runtime.items():
        assert pins.get(name) == version, f"constraints/floors.txt: expected {name}=={version}"
    for name, version in test.items():
        if name not in runtime:  # a package also needed at run time keeps its run-time floor in the file
            assert pins.get(name) == version, f"constraints/floors.txt: expected {name}=={version}"
    assert set(pins) == set(runtime) | set(test)


def _imported_top_level_names(path):
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


def test_every_imported_third_party_package_is_a_declared_dependency():
    """Imports of riskdesign/ (lazy ones included) need a run-time dependency; optax, unused, is not one."""
    declared = set(_floors(PYPROJECT["project"]["dependencies"])) | {"yaml", "jaxlib"}
    # riskdesign.model.directed: to_control() only; riskdesign.app.execution: --workers / --scheduler only
    optional = {"control", "distributed", "dask"}
    for extra in ("dask", "test"):
        assert "distributed" in _floors(PYPROJECT["project"]["optional-dependencies"][extra])
    found = set().union(*(_imported_top_level_names(p) for p in ROOT.glob("riskdesign/**/*.py")))
    third_party = found - set(sys.stdlib_module_names) - {"riskdesign", "__future__"} - optional
    assert third_party <= declared, third_party - declared
    assert "optax" not in found and "optax" not in declared
