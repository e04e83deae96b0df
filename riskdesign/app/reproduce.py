r"""Reproduce the paper end to end: every figure and a claims table in one report.

:func:`reproduce` runs the experiment configs in ``riskdesign/app/paper_configs/*.yaml``
(package data, read with :mod:`importlib.resources`, so an installed
``riskdesign reproduce`` finds them wherever it runs; each also runs alone
with ``riskdesign run CONFIG --out DIR``) through
:func:`riskdesign.app.runner.run_experiment`, one sub-directory per config, and
writes ``DIR/REPORT.md`` (figures as relative PNG links, the claims table)
and ``DIR/REPORT.html`` (the same, styled, with the figures embedded as
base64 and the statuses as text badges).  No experiment found is an error
(:class:`~riskdesign.errors.ConfigError`), never an empty "success".

Each experiment (``riskdesign/app/kinds/paper_*.py``) records *claims*: what the
paper says, what we compute, how (method and independent check) and a
status, ``reproduced`` or ``differs`` (with the explanation).  See
``docs/reproduction.md`` for the summary of where the paper holds.
"""

from __future__ import annotations

import argparse
import base64
import contextlib
import copy
import functools
import gc
import html
import os
import pathlib
import platform
import re
import sys
import time
import traceback
from importlib import resources

from .._io import atomic_write_text, write_json
from ..errors import ConfigError
from .yaml_loader import load_yaml

__all__ = ["reproduce", "cli_reproduce", "add_reproduce_arguments", "reproduce_command", "paper_configs",
           "load_paper_config", "write_report", "release_memory", "PAPER_CONFIG_DIR"]

#: the paper's configs: package data of ``riskdesign.app`` (a :class:`importlib.resources.abc.Traversable`)
PAPER_CONFIG_DIR = resources.files("riskdesign.app") / "paper_configs"


def paper_configs(config_dir=None) -> list:
    """The experiment configs (``*.yaml``) in run order (file names start with their rank).

    ``config_dir`` defaults to the paper's configs shipped in the package
    (:data:`PAPER_CONFIG_DIR`, read through :mod:`importlib.resources`); a
    missing folder gives an empty list (:func:`reproduce` turns that into an
    error).

    Examples
    --------
    >>> from riskdesign.app.reproduce import paper_configs
    >>> [p.name for p in paper_configs()][:2]
    ['01_stability.yaml', '02_riskgraph.yaml']
    >>> paper_configs("/nonexistent")
    []
    """
    folder = PAPER_CONFIG_DIR if config_dir is None else pathlib.Path(config_dir)
    if not folder.is_dir():
        return []
    return sorted((entry for entry in folder.iterdir() if entry.name.endswith(".yaml") and entry.is_file()),
                  key=lambda entry: entry.name)


def _experiments(config_dir) -> list:
    """:func:`paper_configs`, or a :class:`ConfigError` naming the folder when it holds none."""
    configs = paper_configs(config_dir)
    if not configs:
        where = str(PAPER_CONFIG_DIR if config_dir is None else config_dir)
        raise ConfigError(f"config_dir: expected a folder with experiment configs (*.yaml), found none in {where!r}")
    return configs


def _stem(path) -> str:
    return pathlib.PurePath(path.name).stem


def load_paper_config(path, *, quick: bool = False) -> dict:
    """Read a paper config; with ``quick`` merge its ``params.quick_overrides`` into ``params``.

    The merge happens before validation, so the quick run is an ordinary
    config (its resolved form is written next to the results).

    Examples
    --------
    >>> from riskdesign.app.reproduce import load_paper_config, paper_configs
    >>> load_paper_config(paper_configs()[0], quick=True)["params"]["grid"]
    4
    """
    source = pathlib.Path(path) if isinstance(path, (str, os.PathLike)) else path  # or a Traversable
    config = load_yaml(source.read_bytes(), name=str(path))  # YAML 1.2 numbers, unique keys, bounded aliases
    params = config.get("params") or {}
    if quick and params.get("quick_overrides"):
        merged = copy.deepcopy(params)
        merged.update(merged.pop("quick_overrides"))
        config = dict(config, params=merged)
    return config


def release_memory() -> None:
    """Free what one experiment leaves behind before the next one starts.

    Compiled XLA executables of every ``jax.jit`` function
    (``jax.clear_caches``) and riskdesign's own caches of compiled programs
    (:func:`riskdesign.clear_caches`: the design solver's and the simulator's ahead-of-time compiled programs, which ``jax.clear_caches`` does not reach); then a
    garbage collection, which also frees the experiment's figures (they are
    plain :class:`matplotlib.figure.Figure` objects, never held by pyplot).
    Without it the peak memory of ``reproduce`` grows with every experiment
    (5.1 GB for the full run); with it the peak is that of the largest
    experiment (numbers in ``docs/reproduction.md``).
    """
    import jax

    import riskdesign

    riskdesign.clear_caches()
    jax.clear_caches()
    gc.collect()


def _finished_experiment(folder, config) -> dict | None:
    """The stored summary (with its original timings) if ``folder`` holds a complete run of ``config``."""
    from . import run_folder as rf
    from .config import load_config
    from .runner import config_hash

    summary = rf.completed_summary(folder, config_hash(load_config(config)))
    if summary is None:
        return None
    state = rf.read_state(folder)
    return dict(summary, wall_seconds=round(state.get("wall_seconds", 0.0), 1),
                cpu_seconds=round(state.get("cpu_seconds", 0.0), 1), reused=True)


def _run_one(path, out_dir, quick, resume=False):  # one unit of work of a reproduction (runs on a worker)
    """One unit of work: run one config into ``out_dir/<name>``; return its summary (``error`` instead of raising).

    With ``resume`` a sub-folder holding the complete run of the same config
    is reused as it is; any other sub-folder content is replaced (it belongs
    to this reproduction, whose own folder rules were checked first).
    """
    from .runner import run_experiment

    start, cpu = time.perf_counter(), time.process_time()
    name = _stem(path)
    stored = None
    try:
        config = load_paper_config(path, quick=quick)
        stored = _finished_experiment(out_dir / name, config) if resume else None
        summary = dict(stored if stored is not None else
                       (run_experiment(config, out_dir / name, quiet=True, force=True) or {}))
    except Exception as exc:  # noqa: BLE001 - one failing experiment must not hide the others
        summary = {"experiment": name, "claims": [], "figures": [],
                   "error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc()}
    finally:
        if stored is None:
            release_memory()
    summary.update(config=path.name, directory=name)
    if stored is None:
        summary.update(wall_seconds=round(time.perf_counter() - start, 1),
                       cpu_seconds=round(time.process_time() - cpu, 1))
    summary.setdefault("claims", [])
    summary.setdefault("figures", [])
    return summary


def _reproduction_hash(configs, quick) -> str:
    """Config hash of a reproduction: the mode and the bytes of every experiment config."""
    import hashlib

    from . import run_folder as rf

    return rf.fingerprint({"quick": bool(quick),
                           "configs": {entry.name: hashlib.sha256(entry.read_bytes()).hexdigest() for entry in configs}})


def _run_all(out, configs, summaries, *, quick, quiet, resume, pool=None) -> dict:
    """Every experiment (on ``pool``; progress bar with ETA), then the report; a JSON-able result.

    ``summaries`` fills in config order whatever the order of completion.
    """
    from .execution import Pool
    from .runner import progress_bar

    start, cpu = time.perf_counter(), time.process_time()
    done = [None] * len(configs)
    with progress_bar(len(configs), desc="reproduce", unit="experiment", quiet=quiet) as bar, \
            contextlib.ExitStack() as stack:
        pool = pool if pool is not None else stack.enter_context(Pool())
        for outcome in pool.map(functools.partial(_run_one, out_dir=out, quick=quick, resume=resume), configs):
            done[outcome.index] = outcome.result if outcome.error is None else _failed_summary(
                configs[outcome.index], outcome.error)
            summaries[:] = [s for s in done if s is not None]
            bar.set_postfix_str(_stem(configs[outcome.index]))
            bar.update(1)
    summaries[:] = done
    seconds = time.perf_counter() - start
    report = write_report(out, summaries, quick=quick, seconds=seconds, cpu_seconds=time.process_time() - cpu)
    claims = [dict(c, experiment=s["directory"]) for s in summaries for c in s["claims"]]
    failed = [s["directory"] for s in summaries if "error" in s]
    write_json(out / "claims.json", claims)
    return {"report": str(report), "html": str(out / "REPORT.html"), "claims": claims, "experiments": summaries,
            "seconds": seconds, "failed": failed}


def _failed_summary(path, error: str) -> dict:
    """The summary of an experiment whose worker failed outside :func:`_run_one` (e.g. it was killed repeatedly)."""
    name = _stem(path)
    return {"experiment": name, "claims": [], "figures": [], "error": error, "traceback": error,
            "config": path.name, "directory": name}


def _interrupted(out, done, total) -> str:
    rest = f"run only the remaining {total - done}" if done < total else "write the report without rerunning any"
    return (f"interrupted after {done} of {total} experiments (kept in {out}); rerun the same command with "
            f"--resume to {rest}")


def reproduce(out_dir, *, quick: bool = False, quiet: bool = False, config_dir=None, resume: bool = False,
              force: bool = False, execution=None) -> dict:
    """Run every paper experiment and write ``REPORT.md`` / ``REPORT.html`` into ``out_dir``.

    Parameters
    ----------
    out_dir : str or path
        Output folder: new or empty (or see ``resume`` / ``force``); one
        sub-folder per config, each an ordinary run folder
        (:mod:`riskdesign.app.run_folder`).
    quick : bool, keyword-only
        Use each config's ``quick_overrides`` (small grids, for CI).
    quiet : bool, keyword-only
        No progress bar.
    config_dir : path, optional, keyword-only
        Directory of configs (default ``riskdesign/app/paper_configs``).
    resume : bool, keyword-only
        Continue the reproduction in ``out_dir`` (same mode and configs):
        experiments that finished are not run again.
    force : bool, keyword-only
        Delete the previous results in ``out_dir`` first.
    execution : Execution, optional, keyword-only
        Where the experiments run (:mod:`riskdesign.app.execution`): one
        after the other in this process (default), or side by side on local
        workers / a Dask cluster sharing the file system of ``out_dir``;
        the report is the same.

    Returns
    -------
    dict
        ``report`` (path of REPORT.md), ``html``, ``claims`` (all rows),
        ``experiments`` (per-config summaries), ``seconds``, ``failed``
        (names of experiments that raised).

    Raises
    ------
    ConfigError
        If ``config_dir`` (or the installed package) holds no ``*.yaml``
        config; nothing is written then.
    OutputError
        ``out_dir`` holds another run, is in use, or cannot be written.
    RunInterrupted
        Ctrl-C; the message says how many experiments are kept.

    Notes
    -----
    Runs in about 5 minutes on 2 cores (about 1.5 minutes with ``quick``);
    measured times are in ``docs/reproduction.md`` and in the report.
    """
    from . import run_folder as rf
    from .execution import Execution, Pool
    from ..errors import InvalidArgumentError

    execution = execution if execution is not None else Execution()
    configs = _experiments(config_dir)  # before anything is written: none found is an error
    if resume and force:
        raise InvalidArgumentError("--resume, --force: expected at most one of them, got both")
    out = rf.out_path(out_dir)
    digest = _reproduction_hash(configs, quick)
    with Pool(execution) as pool, rf.locked_folder(out, digest=digest, experiment="reproduce", resume=resume,
                                                   force=force) as decision:
        if decision.action == "complete":
            result = decision.state.get("summary") or {}
        else:
            state = dict(rf.new_state("reproduce", digest, decision), execution=execution.describe())
            try:
                rf.write_state(out, state)
            except OSError as exc:
                raise rf.os_error(exc, f"--out {out}") from exc
            summaries = []
            result = rf.record(out, state, lambda: _run_all(out, configs, summaries, quick=quick, quiet=quiet,
                                                            resume=decision.action == "resume", pool=pool),
                               lambda exc: _interrupted(out, len(summaries), len(configs)), placement=pool.placement)
    return dict(result, report=pathlib.Path(result["report"]), html=pathlib.Path(result["html"]))


# --------------------------------------------------------------------------- report

def _cell(text) -> str:
    """A markdown table cell: one line, pipes escaped."""
    return str(text).replace("\n", " ").replace("|", "\\|")


def _claim_rows(summaries):
    rows = []
    for s in summaries:
        for c in s["claims"]:
            rows.append((s["directory"], c))
    return rows


def _status_mark(status):
    return {"reproduced": "✅ reproduced", "differs": "❌ differs"}.get(status, f"⚠️ {status}")


def _header_lines(summaries, quick, seconds, cpu_seconds):
    from .. import __version__

    rows = _claim_rows(summaries)
    counts = {}
    for _, c in rows:
        counts[c["status"]] = counts.get(c["status"], 0) + 1
    lines = [
        "# Reproduction of “Risk of Collision and Detachment in Vehicle Platooning” (Somarakis, Ghaedsharaf, Motee)",
        "",
        f"riskdesign {__version__}, Python {platform.python_version()}, generated "
        f"{time.strftime('%Y-%m-%d %H:%M:%S UTC', time.gmtime())}; mode: {'quick (reduced grids)' if quick else 'full'}; "
        f"runtime {seconds:.0f} s wall, {cpu_seconds:.0f} s CPU (this process).",
        "",
        f"**{len(rows)} claims: " + ", ".join(f"{v} {k}" for k, v in sorted(counts.items())) + ".**",
        "",
        "| experiment | config | wall s | CPU s | claims | figures | status |",
        "|---|---|---:|---:|---:|---:|---|",
    ]
    for s in summaries:
        state = f"failed: {_cell(s['error'])}" if "error" in s else "ok"
        lines.append(f"| {s['directory']} | `paper_configs/{s['config']}` | {s['wall_seconds']} | {s['cpu_seconds']} | "
                     f"{len(s['claims'])} | {len(s['figures'])} | {state} |")
    return lines


def _claims_table(summaries):
    lines = ["", "## Claims table", "",
             "| # | claim | paper says | we compute | how (method, independent check) | status | explanation |",
             "|---:|---|---|---|---|---|---|"]
    for k, (_, c) in enumerate(_claim_rows(summaries), start=1):
        lines.append(f"| {k} | {_cell(c['claim_id'])} | {_cell(c['paper'])} | {_cell(c['computed'])} | "
                     f"{_cell(c['how'])} | {_status_mark(c['status'])} | {_cell(c.get('note', ''))} |")
    return lines


def _figure_lines(summaries):
    lines = ["", "## Figures", ""]
    for s in summaries:
        for fig in s["figures"]:
            rel = f"{s['directory']}/{fig['file']}"
            lines += [f"### [{fig['label']}] {s['directory']}", "", f"![{fig['label']}]({rel})", "",
                      f"*{fig['caption']}*", ""]
    failures = [s for s in summaries if "error" in s]
    if failures:
        lines += ["## Failed experiments", ""]
        for s in failures:
            lines += [f"### {s['directory']}", "", "```", s.get("traceback", s["error"]).rstrip(), "```", ""]
    return lines


def write_report(out_dir, summaries, *, quick=False, seconds=0.0, cpu_seconds=0.0) -> pathlib.Path:
    """Write ``REPORT.md`` and ``REPORT.html`` from experiment summaries; return the markdown path."""
    out = pathlib.Path(out_dir)
    lines = _header_lines(summaries, quick, seconds, cpu_seconds) + _claims_table(summaries) + _figure_lines(summaries)
    report = out / "REPORT.md"
    atomic_write_text(report, "\n".join(lines) + "\n")
    atomic_write_text(out / "REPORT.html", _html(out, lines))
    return report


_BADGES = {"✅ reproduced": ("reproduced", "ok"), "❌ differs": ("differs", "bad")}

_STYLE = """
:root { --ink: #1f2328; --muted: #59636e; --line: #d1d9e0; --ok: #1a7f37; --bad: #cf222e; --warn: #9a6700; }
body { font: 15px/1.5 system-ui, -apple-system, "Segoe UI", Roboto, "Helvetica Neue", Arial, sans-serif;
       color: var(--ink); max-width: 1280px; margin: 2rem auto; padding: 0 1.5rem; }
h1 { font-size: 1.6rem; border-bottom: 1px solid var(--line); padding-bottom: .3rem; }
h2 { font-size: 1.3rem; margin-top: 2.2rem; border-bottom: 1px solid var(--line); padding-bottom: .2rem; }
h3 { font-size: 1.05rem; margin-top: 1.6rem; }
p.meta { color: var(--muted); }
table { border-collapse: collapse; font-size: 13px; margin: 1rem 0; width: 100%; }
th, td { border: 1px solid var(--line); padding: 4px 8px; vertical-align: top; text-align: left; }
th { background: #f6f8fa; position: sticky; top: 0; }
tr:nth-child(even) td { background: #fbfcfd; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
code { font: 12.5px ui-monospace, SFMono-Regular, Menlo, Consolas, monospace; background: #eff1f3;
       padding: .1em .35em; border-radius: 4px; }
pre { background: #f6f8fa; border: 1px solid var(--line); padding: .8rem; overflow-x: auto; font-size: 12.5px; }
.badge { display: inline-block; padding: 0 .55em; border-radius: 1em; font-size: 12px; font-weight: 600;
         white-space: nowrap; color: #fff; }
.badge.ok { background: var(--ok); } .badge.bad { background: var(--bad); } .badge.warn { background: var(--warn); }
figure { margin: 1rem 0 2rem; } figure img { max-width: 100%; border: 1px solid var(--line); }
figcaption { color: var(--muted); font-size: 14px; max-width: 900px; }
"""


def _code_spans(text) -> str:
    """HTML of one line of text: escaped, with `code` spans rendered."""
    parts = re.split(r"(`[^`]+`)", text)
    return "".join(f"<code>{html.escape(part[1:-1])}</code>" if k % 2 else html.escape(part)
                   for k, part in enumerate(parts))


def _html_cell(text) -> str:
    if text in _BADGES:
        word, kind = _BADGES[text]
        return f'<span class="badge {kind}">{word}</span>'
    if text.startswith("⚠️ "):
        return f'<span class="badge warn">{html.escape(text[3:].strip())}</span>'
    if text.startswith("failed: "):
        return f'<span class="badge bad">failed</span> {_code_spans(text[8:])}'
    if text == "ok":
        return '<span class="badge ok">ok</span>'
    return _code_spans(text)


def _split_row(row):
    cells = re.split(r"(?<!\\)\|", row.strip().strip("|"))
    return [c.strip().replace("\\|", "|") for c in cells]


def _html_table(rows):
    head = _split_row(rows[0])
    numeric = [cell.endswith(":") for cell in _split_row(rows[1])]
    body = []
    for row in rows[2:]:
        cells = _split_row(row)
        body.append("<tr>" + "".join(f'<td class="num">{_html_cell(c)}</td>' if k < len(numeric) and numeric[k]
                                     else f"<td>{_html_cell(c)}</td>" for k, c in enumerate(cells)) + "</tr>")
    return ("<table><thead><tr>" + "".join(f"<th>{_code_spans(h)}</th>" for h in head) + "</tr></thead><tbody>"
            + "".join(body) + "</tbody></table>")


def _html_figure(out, line, caption):
    alt, rel = re.match(r"!\[(.*)\]\((.*)\)$", line).groups()
    data = base64.b64encode((out / rel).read_bytes()).decode() if (out / rel).is_file() else ""
    text = f"<figcaption>{_code_spans(caption.strip('*'))}</figcaption>" if caption else ""
    return f'<figure><img alt="{html.escape(alt)}" src="data:image/png;base64,{data}">{text}</figure>'


def _html_body(out, lines):
    """The Markdown subset that :func:`write_report` writes, as HTML (headings, tables, figures, code)."""
    parts, table, code, k = [], [], None, 0
    while k < len(lines):
        line = lines[k]
        k += 1
        if code is not None:
            if line.startswith("```"):
                parts.append(f"<pre>{html.escape(chr(10).join(code))}</pre>")
                code = None
            else:
                code.append(line)
            continue
        if line.startswith("|"):
            table.append(line)
            continue
        if table:
            parts.append(_html_table(table))
            table = []
        if line.startswith("```"):
            code = []
        elif line.startswith("#"):
            level = len(line) - len(line.lstrip("#"))
            parts.append(f"<h{level}>{_code_spans(line[level:].strip())}</h{level}>")
        elif line.startswith("!["):
            rest = [x for x in lines[k:k + 2] if x]
            caption = rest[0] if rest and rest[0].startswith("*") else ""
            k += 2 if caption else 0
            parts.append(_html_figure(out, line, caption))
        elif line.startswith("**") and line.endswith("**"):
            parts.append(f"<p><strong>{_code_spans(line.strip('*'))}</strong></p>")
        elif line:
            parts.append(f'<p class="meta">{_code_spans(line)}</p>' if not parts[1:] else f"<p>{_code_spans(line)}</p>")
    if table:
        parts.append(_html_table(table))
    return "\n".join(parts)


def _html(out, lines):
    """Self-contained, styled HTML of the report: statuses as text badges, code spans, figures as base64."""
    title = html.escape(lines[0].lstrip("# ").strip()) if lines else "riskdesign report"
    return ("<!doctype html>\n<html lang='en'><head><meta charset='utf-8'>"
            "<meta name='viewport' content='width=device-width, initial-scale=1'>"
            f"<title>{title}</title><style>{_STYLE}</style></head>\n<body>\n{_html_body(out, lines)}\n</body></html>\n")


# --------------------------------------------------------------------------- CLI

def add_reproduce_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``riskdesign reproduce`` (for :data:`riskdesign.app.cli.COMMANDS`)."""
    parser.add_argument("--out", metavar="DIR", required=True,
                        help="output folder: new or empty (or see --resume / --force)")
    parser.add_argument("--quick", action="store_true", help="reduced grids (CI smoke run)")
    again = parser.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true",
                       help="continue the reproduction in DIR (same mode and configs): finished experiments are kept")
    again.add_argument("--force", action="store_true", help="delete the previous results in DIR and start over")
    parser.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    from .runner import add_execution_arguments

    add_execution_arguments(parser)


def reproduce_command(args: argparse.Namespace) -> int:
    """Reproduce every figure and claim of the paper into DIR/REPORT.md (and REPORT.html)."""
    from .runner import execution_of

    execution = execution_of(args)
    result = reproduce(args.out, quick=args.quick, quiet=args.quiet, resume=getattr(args, "resume", False),
                       force=getattr(args, "force", False), execution=execution)
    if not args.quiet:
        counts = {}
        for c in result["claims"]:
            counts[c["status"]] = counts.get(c["status"], 0) + 1
        print(f"wrote {result['report']} in {result['seconds']:.0f} s: "
              + ", ".join(f"{v} {k}" for k, v in sorted(counts.items())))
    for name in result["failed"]:
        print(f"riskdesign: error: experiment {name} failed (traceback in the report)", file=sys.stderr)
    return 1 if result["failed"] else 0


def cli_reproduce(argv) -> int:
    """``riskdesign reproduce --out DIR [--quick] [--quiet]`` as a function; returns the exit code.

    0 when every experiment ran (whatever the claim statuses), 1 if one
    raised, 2 (one line ``riskdesign: error: ...`` on stderr) when no
    experiment config is found or another :class:`~riskdesign.errors.RiskDesignError` occurs,
    130 after Ctrl-C (one line saying how many experiments are kept).
    """
    parser = argparse.ArgumentParser(prog="riskdesign reproduce", description=reproduce_command.__doc__)
    add_reproduce_arguments(parser)
    args = parser.parse_args(list(argv))
    from .cli import guarded  # one line and exit 2 on errors, 130 on Ctrl-C

    return guarded(reproduce_command, args)
