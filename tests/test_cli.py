"""Tests of the command line (riskdesign.app.cli), run in-process through main()."""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys

import numpy as np
import pytest

import riskdesign as rd
from riskdesign.app import cli
from riskdesign.kernel.core import METHODS


def run(capsys, *argv):
    """main(argv) -> (exit code, stdout, stderr); SystemExit is turned into its code."""
    try:
        code = cli.main(list(argv))
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def test_f_inside(capsys):
    code, out, err = run(capsys, "f", "1.111", "0.22")
    assert code == 0 and err == ""
    assert out.splitlines() == ["f(1.111, 0.22) = 25.4608064803  (method: lyapunov)", "in S: yes"]


def test_f_value_matches_library(capsys):
    _, out, _ = run(capsys, "f", "0.7", "0.3", "--method", "quadrature")
    printed = float(out.split("=")[1].split()[0])
    assert printed == pytest.approx(float(rd.f(0.7, 0.3)), rel=1e-11)
    assert "(method: quadrature)" in out


@pytest.mark.parametrize("point", [("1.6", "0.2"), ("-0.5", "0.2"), ("0.5", "1.5")])
def test_f_outside(capsys, point):
    code, out, _ = run(capsys, "f", *point)
    assert code == 0
    assert "= inf" in out and "in S: no" in out


def test_stability_inside(capsys):
    code, out, err = run(capsys, "stability", "1", "0.5")
    assert code == 0 and err == ""
    lines = out.splitlines()
    assert lines[0] == "point: s1 = 1, s2 = 0.5  (tau = 1, lam = s1, beta = s2)"
    assert lines[1] == "in S: yes"
    margin = float(lines[2].split(":")[1].split()[0])
    assert margin == pytest.approx(float(rd.stability_margin(1.0, 0.5)), rel=1e-11)
    roots = rd.rightmost_roots(1.0, 0.5, 1.0, k=6)
    assert f"({len(roots)} shown)" in lines[3]
    assert len(lines) == 4 + len(roots) + 1
    assert lines[4].strip() == "-0.0312201985 + 1.1178829261i"
    assert lines[-1] == "roots: all have Re < 0"


def test_stability_outside_with_k(capsys):
    code, out, _ = run(capsys, "stability", "1.2", "0.5", "--k", "3")
    assert code == 0
    assert "in S: no" in out and "(3 shown)" in out and "roots: some have Re >= 0" in out
    assert "stability margin: -0.1288" in out


def test_printed_roots_parse_back(capsys):
    _, out, _ = run(capsys, "stability", "0.4", "0.7", "--k", "2")
    lines = [line for line in out.splitlines() if line.endswith("i") and line.startswith("  ")]
    parsed = [complex(line.replace(" ", "").replace("i", "j")) for line in lines]
    np.testing.assert_allclose(parsed, rd.rightmost_roots(0.4, 0.7, 1.0, k=2), atol=1e-9)


def test_version(capsys):
    code, out, _ = run(capsys, "--version")
    assert code == 0 and out.strip() == f"riskdesign {rd.__version__}"


@pytest.mark.parametrize(
    "argv",
    [["--help"], ["f", "--help"], ["stability", "--help"], ["run", "--help"], ["reproduce", "--help"], ["-h"]],
)
def test_help_every_command(capsys, argv):
    code, out, _ = run(capsys, *argv)
    assert code == 0 and out.startswith("usage: riskdesign")


def test_help_texts_describe_arguments(capsys):
    _, out, _ = run(capsys, "--help")
    assert "f " in out and "stability" in out
    _, out, _ = run(capsys, "f", "--help")
    assert "S1" in out and "S2" in out and "--method" in out
    assert all(method in out for method in METHODS)  # help lists every method of riskdesign.f
    _, out, _ = run(capsys, "stability", "--help")
    assert "--k" in out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["f", "abc", "0.2"], "riskdesign: error: S1: expected a real number, got 'abc'"),
        (["f", "0.2", "x"], "riskdesign: error: S2: expected a real number, got 'x'"),
        (["f", "1", "nan"], "riskdesign: error: S2: expected a finite real number, got 'nan'"),
        (["f", "1", "0.2", "--method", "foo"],
         "riskdesign: error: method: expected one of ['lyapunov', 'quadrature', 'rational'], got 'foo'"),
        (["stability", "1", "0.5", "--k", "0"], "riskdesign: error: --k: expected an integer >= 1, got '0'"),
        (["stability", "1", "0.5", "--k", "2.5"], "riskdesign: error: --k: expected an integer >= 1, got '2.5'"),
        (["stability", "-1", "0.5"], "riskdesign: error: S1: expected a value > 0, got -1.0"),
        (["stability", "1", "0"], "riskdesign: error: S2: expected a value > 0, got 0.0"),
        (["stability", "1", "inf"], "riskdesign: error: S2: expected a finite real number, got 'inf'"),
    ],
)
def test_bad_values_one_line_exit_2(capsys, argv, message):
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    assert err.splitlines() == [message]
    assert "Traceback" not in err


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        ([], "the following arguments are required: COMMAND"),
        (["f", "1"], "the following arguments are required: S2"),
        (["bogus"], "invalid choice: 'bogus'"),
        (["f", "1", "2", "--nope"], "unrecognized arguments: --nope"),
    ],
)
def test_usage_errors_one_line_exit_2(capsys, argv, fragment):
    code, _, err = run(capsys, *argv)
    assert code == 2
    assert len(err.splitlines()) == 1
    assert err.startswith("riskdesign: error: ") and fragment in err


def test_command_registry_is_extensible(capsys):
    def add(parser):
        parser.add_argument("name")

    def hello(args):
        """Say hello."""
        print(f"hello {args.name}")
        return 0

    parser = cli.build_parser([*cli.COMMANDS, cli.Command("hello", add, hello)])
    args = parser.parse_args(["hello", "world"])
    assert args.handler(args) == 0
    assert capsys.readouterr().out == "hello world\n"
    assert "Say hello." in parser.format_help()


def test_parse_helpers():
    assert cli.parse_real(" 1e-3 ", "X") == 1e-3
    assert cli.parse_count("7", "--k") == 7
    with pytest.raises(rd.InvalidTypeError, match=r"X: expected a real number, got '1,5'"):
        cli.parse_real("1,5", "X")
    with pytest.raises(rd.InvalidArgumentError, match=r"--k: expected an integer >= 1, got '-2'"):
        cli.parse_count("-2", "--k")
    assert isinstance(cli.build_parser(), argparse.ArgumentParser)


# ----------------------------------------------------------------- negative numbers and resource limits (issue 11)

@pytest.mark.parametrize(
    ("argv", "first_line"),
    [
        (["f", "-1e-3", "0.2"], "f(-0.001, 0.2) = inf  (method: lyapunov)"),  # was "arguments are required: S2"
        (["f", "1", "-2E-1"], "f(1, -0.2) = inf  (method: lyapunov)"),
        (["f", "-.5", "-.5e+1"], "f(-0.5, -5) = inf  (method: lyapunov)"),
        (["f", "-1", "-2", "--method", "quadrature"], "f(-1, -2) = inf  (method: quadrature)"),
        (["f", "--method", "rational", "-0.0", "0.2"], "f(-0, 0.2) = inf  (method: rational)"),
    ],
)
def test_f_accepts_negative_numbers_in_any_notation(capsys, argv, first_line):
    code, out, err = run(capsys, *argv)
    assert code == 0 and err == ""
    assert out.splitlines() == [first_line, "in S: no (f = inf outside S)"]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["f", "-inf", "0.2"], "riskdesign: error: S1: expected a finite real number, got '-inf'"),
        (["f", "1", "-nan"], "riskdesign: error: S2: expected a finite real number, got '-nan'"),
        (["f", "-1e-3x", "0.2"], "riskdesign: error: S1: expected a real number, got '-1e-3x'"),
        (["f", "0.2", "-.x"], "riskdesign: error: the following arguments are required: S2"),  # an option name
        (["stability", "-1e-3", "0.5"], "riskdesign: error: S1: expected a value > 0, got -0.001"),
        (["stability", "1", "-.5"], "riskdesign: error: S2: expected a value > 0, got -0.5"),
        (["stability", "1", "0.5", "--k", "-5"], "riskdesign: error: --k: expected an integer >= 1, got '-5'"),
        (["stability", "1", "0.5", "--k", "-1e3"], "riskdesign: error: --k: expected an integer >= 1, got '-1e3'"),
        (["stability", "1", "0.5", "--k", "10000"],
         "riskdesign: error: --k: 10000 roots need a 40050×40050 generator matrix and its eigenvalue workspace "
         "(≈35.3 GB) > limit "),
    ],
)
def test_negative_and_huge_values_are_one_line_errors(capsys, argv, message):
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    assert len(err.splitlines()) == 1 and err.startswith(message), err
    assert "Traceback" not in err


def test_stability_k_guard_names_the_flag_and_the_override(capsys, monkeypatch):
    monkeypatch.setenv("RISKDESIGN_MAX_MEMORY", "100kB")
    code, out, err = run(capsys, "stability", "1", "0.5")
    assert code == 2 and out == ""
    assert err.strip() == ("riskdesign: error: --k: 6 roots need a 82×82 generator matrix and its eigenvalue "
                           "workspace (≈148 kB) > limit 100 kB; lower --k, or raise the limit: "
                           "RISKDESIGN_MAX_MEMORY=1GB (environment) or riskdesign.max_memory(\"1GB\") (Python)")
    monkeypatch.setenv("RISKDESIGN_MAX_MEMORY", "lots")
    code, _, err = run(capsys, "stability", "1", "0.5")
    assert code == 2 and err.strip() == ("riskdesign: error: RISKDESIGN_MAX_MEMORY: expected a size such as '8GB', "
                                         "'512MiB' or a number of bytes, got 'lots'")


@pytest.mark.skipif(shutil.which("riskdesign") is None, reason="riskdesign console script not installed")
def test_installed_entry_point_subprocess():
    ok = subprocess.run(["riskdesign", "f", "1.111", "0.22"], capture_output=True, text=True, timeout=300)
    assert ok.returncode == 0, ok.stderr
    assert ok.stdout.startswith("f(1.111, 0.22) = 25.4608")
    bad = subprocess.run([sys.executable, "-m", "riskdesign", "f", "abc", "1"], capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2
    assert bad.stderr.strip() == "riskdesign: error: S1: expected a real number, got 'abc'"


@pytest.mark.parametrize(
    ("config_text", "message"),
    [
        (None, "riskdesign: error: config: expected an existing YAML file, got"),
        ("experiment: optimize\nplatoon: {n: 10}\nbogus: 1\n", "riskdesign: error: bogus: unknown key"),
        ("experiment: optimize\ndesign: {objective: maxx}\n", "riskdesign: error: platoon: required section is missing"),
    ],
)
def test_run_bad_config_one_line_exit_2(capsys, tmp_path, config_text, message):
    path = tmp_path / "config.yaml"
    if config_text is not None:
        path.write_text(config_text)
    code, out, err = run(capsys, "run", str(path), "--out", str(tmp_path / "out"))
    assert code == 2 and out == ""
    assert len(err.splitlines()) == 1 and err.startswith(message)
    assert not (tmp_path / "out").exists()  # nothing was started


@pytest.mark.parametrize("command", ["", "f", "stability", "run", "reproduce"])
def test_the_help_transcripts_in_docs_cli_md_are_current(command, capsys, monkeypatch):
    """docs/cli.md shows real ``--help`` output (80 columns): it must not go stale when an option changes."""
    import pathlib
    import re

    monkeypatch.setenv("COLUMNS", "80")
    argv = [command, "--help"] if command else ["--help"]
    with pytest.raises(SystemExit):
        cli.main(argv)
    live = capsys.readouterr().out.rstrip("\n")
    doc = (pathlib.Path(__file__).resolve().parents[1] / "docs" / "cli.md").read_text()
    shown = re.search(rf"```console\n\$ riskdesign {command + ' ' if command else ''}--help\n(.*?)\n```", doc, re.S)
    assert shown is not None, f"docs/cli.md: no transcript of 'riskdesign {command} --help'"
    assert shown.group(1) == live


def test_sigterm_stops_a_run_as_ctrl_c_does(tmp_path, capsys):
    # a batch system's time limit (SIGTERM): run.json says interrupted and how to resume; exit code 128 + 15
    import json
    import os
    import signal
    import time

    from riskdesign.app import run_folder as rf

    def handler(args):
        def work():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)   # the signal arrives first
            return {}

        return rf.record(tmp_path, {"status": "running", "config_hash": "h"}, work, lambda exc: "kept; --resume")

    before = signal.getsignal(signal.SIGTERM)
    assert cli.guarded(handler, argparse.Namespace()) == cli.TERMINATED == 143
    assert json.loads((tmp_path / rf.STATE_FILE).read_text())["status"] == "interrupted"
    assert "riskdesign: kept; --resume" in capsys.readouterr().err
    assert signal.getsignal(signal.SIGTERM) is before
