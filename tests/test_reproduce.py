"""Tests of riskdesign.app.reproduce: a reduced end-to-end reproduction and the report writer."""

from __future__ import annotations

import json
import re

import pytest

from riskdesign.app import reproduce as rp
from riskdesign.app.config import load_config
from riskdesign.errors import ConfigError

STATUSES = {"reproduced", "differs"}


@pytest.fixture(scope="session")
def quick_run(tmp_path_factory):
    """One reduced reproduction (quick=True) shared by the tests below."""
    out = tmp_path_factory.mktemp("reproduce")
    return out, rp.reproduce(out, quick=True, quiet=True)


@pytest.mark.slow
def test_every_experiment_ran(quick_run):
    _, result = quick_run
    assert result["failed"] == []
    assert len(result["experiments"]) == len(rp.paper_configs())


@pytest.mark.slow
def test_report_has_claims_table_with_a_status_per_row(quick_run):
    out, result = quick_run
    text = (out / "REPORT.md").read_text()
    assert "## Claims table" in text
    table = text.split("## Claims table", 1)[1].split("## Figures", 1)[0]
    rows = [line for line in table.splitlines() if re.match(r"^\| \d+ \|", line)]
    assert len(rows) == len(result["claims"]) >= 30
    for row in rows:
        assert ("✅ reproduced" in row) != ("❌ differs" in row), row
    assert all(c["status"] in STATUSES for c in result["claims"])
    assert json.loads((out / "claims.json").read_text()) == json.loads(json.dumps(result["claims"]))


@pytest.mark.slow
def test_every_figure_exists_and_is_linked(quick_run):
    out, result = quick_run
    text = (out / "REPORT.md").read_text()
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    labels = {f["label"] for s in result["experiments"] for f in s["figures"]}
    for label in ("fig: stability", "fig: stability2", "fig: riskgraph", "fig: coef2", "fig: relativerror3",
                  "fig: coef1", "fig: coeffs1and2", "fig: topologicalgraph", "fig: simulation1", "fig: perturb",
                  "fig: spatialdecay"):
        assert label in labels
    assert len(links) == sum(len(s["figures"]) for s in result["experiments"])
    for rel in links:
        assert not rel.startswith("/")  # relative links
        assert (out / rel).is_file() and (out / rel).read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow
def test_html_report_embeds_figures(quick_run):
    out, result = quick_run
    page = (out / "REPORT.html").read_text()
    n_figures = sum(len(s["figures"]) for s in result["experiments"])
    assert page.count("data:image/png;base64,iVBOR") == n_figures


@pytest.mark.slow
def test_key_claims_are_present(quick_run):
    _, result = quick_run
    ids = {c["claim_id"] for c in result["claims"]}
    for needed in ("Lemma 2: f_min", "Ex. 1 critical values", "App. A: α2…α7", "App. A: max η = O(1e-4)",
                   "Thm 5", "Thm 6", "Thm 7", "Optimal topology", "Ex. 1 values (closest graphs)"):
        assert needed in ids
    f_min = next(c for c in result["claims"] if c["claim_id"] == "Lemma 2: f_min")
    assert f_min["status"] == "reproduced" and "25.458" in f_min["computed"]


def test_quick_overrides_are_merged_before_validation():
    path = rp.paper_configs()[0]
    full, quick = rp.load_paper_config(path), rp.load_paper_config(path, quick=True)
    assert "quick_overrides" not in quick["params"]
    assert quick["params"]["grid"] < full["params"]["grid"]


@pytest.mark.parametrize("path", rp.paper_configs(), ids=lambda p: p.stem)
def test_every_paper_config_validates_on_its_own(path):
    config = load_config(path)
    assert config["experiment"].startswith("paper_")
    assert "quick_overrides" in config["params"]


def test_unknown_parameter_is_rejected_with_its_key_path():
    config = rp.load_paper_config(rp.paper_configs()[0])
    config["params"]["gird"] = 3
    with pytest.raises(ConfigError, match=r"params\.gird: unknown key"):
        load_config(config)


def test_report_writer_escapes_pipes_and_reports_failures(tmp_path):
    summaries = [
        {"directory": "a", "config": "a.yaml", "wall_seconds": 1.0, "cpu_seconds": 1.0, "figures": [],
         "claims": [{"claim_id": "x", "paper": "|g| τ", "computed": "1", "how": "h", "status": "differs", "note": "n"}]},
        {"directory": "b", "config": "b.yaml", "wall_seconds": 0.0, "cpu_seconds": 0.0, "figures": [], "claims": [],
         "error": "ValueError: boom", "traceback": "Traceback ...\nValueError: boom"},
    ]
    report = rp.write_report(tmp_path, summaries).read_text()
    assert "\\|g\\| τ" in report and "❌ differs" in report
    assert "## Failed experiments" in report and "ValueError: boom" in report
    assert (tmp_path / "REPORT.html").read_text().count("<table>") == 2


def test_cli_help_exits_cleanly(capsys):
    with pytest.raises(SystemExit) as exc:
        rp.cli_reproduce(["--help"])
    assert exc.value.code == 0
    assert "--quick" in capsys.readouterr().out


def test_reproduce_without_experiments_fails_before_writing_anything(tmp_path):
    """An empty config folder is an error naming the folder (it once wrote an empty report and exited 0)."""
    empty = tmp_path / "configs"
    empty.mkdir()
    with pytest.raises(ConfigError, match=r"config_dir: expected a folder with experiment configs .*found none in"):
        rp.reproduce(tmp_path / "rep", quick=True, quiet=True, config_dir=empty)
    with pytest.raises(ConfigError, match="found none in"):
        rp.reproduce(tmp_path / "rep", quick=True, quiet=True, config_dir=tmp_path / "missing")
    assert not (tmp_path / "rep").exists()
