"""Config-driven experiments: ``riskdesign run CONFIG --out DIR [--resume | --force] [--quiet]``.

:func:`run_experiment` runs one experiment in four steps, each a function:

1. **validate** the configuration (:func:`riskdesign.app.config.load_config`)
   and :func:`prepare` it: read the graph file, apply the kind's own
   cross-field ``check(config)`` and the memory estimates
   (:func:`check_resources`) — all before anything is written;
2. **open the output folder** (:mod:`riskdesign.app.run_folder`): take its
   lock, refuse a folder holding another run unless ``resume`` (same
   config hash, :func:`config_hash`) or ``force``;
3. write ``run.json`` (state ``running``, the config hash) and the resolved
   configuration (defaults filled, seed, package version) to
   ``DIR/config.resolved.yaml`` and ``.json``;
4. call ``riskdesign.app.kinds.<kind>.run(config, out_dir, quiet=...)`` and
   record the outcome in ``run.json``: ``complete`` (with the summary),
   ``interrupted`` (Ctrl-C: :class:`~riskdesign.app.run_folder.RunInterrupted`
   with the one line to print) or ``failed``.  OS errors become one-line
   :class:`~riskdesign.errors.OutputError`.

Resumable kinds split their work into independent units with atomic
per-unit outputs in ``DIR/points/`` (frontier points, sweep values:
:func:`riskdesign.app.run_folder.run_units`) and define
``finished_units(config, out_dir) -> (done, total, noun)`` for the
interruption message.  Adding a kind is one module in
``riskdesign/app/kinds/`` plus a schema entry (see ``docs/design.md``).

The helpers below (graph construction, risk options, JSON/CSV writers,
progress bars) are shared by the experiment modules.
"""

from __future__ import annotations

import argparse
import copy
import csv
import importlib
import inspect
import io
import pathlib
import platform
import sys
import time
from typing import NamedTuple

import numpy as np

from . import run_folder as rf
from .execution import Execution, Pool, enable_compilation_cache
from .config import load_config
from .._io import atomic_write_text, to_jsonable
from .._io import write_json as _write_json
from .._resources import array_bytes, check_memory
from ..errors import ConfigError, InvalidArgumentError, OutputError

__all__ = ["run_experiment", "execute", "RunOutcome", "prepare", "check_resources", "config_hash", "cli_run",
           "add_run_arguments", "add_execution_arguments", "execution_of", "run_command", "build_graph", "allowed_mask", "risks_of", "write_json", "write_csv",
           "progress_bar", "kind_module"]


def build_graph(config) -> np.ndarray:
    """Start weights from the ``graph`` section (seeded by the top-level ``seed``)."""
    from ..model import topologies as top

    n, gcfg, seed = config["platoon"]["n"], config["graph"], config["seed"]
    kind, k = gcfg["kind"], gcfg["k"]
    if kind == "random":
        w = top.random_connected(n, p=gcfg["p"], weight=tuple(gcfg["weight"]), seed=seed)
    elif kind == "complete":
        w = top.complete(n, k)
    elif kind == "path":
        w = top.path(n, k)
    elif kind == "p_cycle":
        w = top.p_cycle(n, gcfg["cycle_p"], k)
    elif kind == "spatial_decay":
        w = top.spatial_decay(n, k, gcfg["gamma"])
    else:
        path = pathlib.Path(gcfg["file"])   # resolved against the config's folder by the validation
        if not path.is_file():
            raise ConfigError(f"graph.file: expected an existing GraphML or edge-list file, got {str(path)!r}")
        reader = top.read_graphml if path.suffix.lower() == ".graphml" else top.read_edgelist
        w = reader(path, order=gcfg.get("order"))
    w = np.asarray(w, dtype=np.float64) * gcfg["scale"]
    if w.shape != (n, n):
        raise ConfigError(f"graph.file: expected a graph on platoon.n = {n} vehicles, got {w.shape[0]}")
    return w


def allowed_mask(config, start):
    """``design.allowed``: all pairs (None), the start's links, the path, or the communication range."""
    from ..model import topologies as top

    choice, n = config["design"]["allowed"], start.shape[0]
    if choice == "all":
        return None
    if choice == "start":
        return start > 0
    return top.communication_range(n, 1 if choice == "path" else config["design"]["range"])


def risks_of(sigma, config) -> dict:
    """True collision / detachment risks of σ for the configured parameters (or None)."""
    import riskdesign as rd

    r, d = config["risk"], config["platoon"]["d"]
    out = {"collision": None, "detachment": None}
    if r["c"] is not None and r["eps_collision"] is not None:
        out["collision"] = np.asarray(rd.collision_risk(sigma, d=d, c=r["c"], eps=r["eps_collision"]))
    if r["a"] is not None and r["h"] is not None and r["eps_detachment"] is not None:
        out["detachment"] = np.asarray(rd.detachment_risk(sigma, d=d, a=r["a"], h=r["h"], eps=r["eps_detachment"]))
    return out


def write_json(path, data) -> None:
    """JSON with ``inf`` stored as the string ``"inf"`` (atomic)."""
    _write_json(path, data)


def write_csv(path, header, rows) -> None:
    """CSV with a header row (atomic)."""
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(header)
    for row in rows:
        writer.writerow([to_jsonable(v) if isinstance(v, (float, np.floating)) else v for v in row])
    atomic_write_text(path, buffer.getvalue())


def progress_bar(total: int, *, desc: str, unit: str, quiet: bool = False):
    """A tqdm bar with rate and ETA on stderr; none with ``quiet`` or when stderr is not a terminal."""
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit=unit, disable=True if quiet else None, leave=False,
                dynamic_ncols=True, file=sys.stderr)


# ------------------------------------------------------------------------------ step 1: prepare
def kind_module(kind: str):
    """The module ``riskdesign.app.kinds.<kind>`` of a validated config's experiment kind."""
    return importlib.import_module(f"riskdesign.app.kinds.{kind}")


def _solver_variables(config) -> int:
    """Design variables of optimize/frontier: allowed links (an upper bound for ``start``) plus β."""
    n, design = config["platoon"]["n"], config["design"]
    allowed = design["allowed"]
    if allowed == "path":
        links = n - 1
    elif allowed == "range":
        r = min(design["range"], n - 1)
        links = r * n - r * (r + 1) // 2
    else:
        links = n * (n - 1) // 2
    return links + (0 if design.get("fix_beta") else 1)


def _solver_bytes(config) -> float:
    """Dominant arrays of one interior-point solve: dense (m, m) Hessian/KKT matrices where used."""
    design, n = config["design"], config["platoon"]["n"]
    m = _solver_variables(config)
    hessian = design["hessian"]
    dense = hessian in ("exact", "dense") or (hessian == "auto" and m <= design["dense_limit"])
    nbytes = array_bytes((m, m), copies=4) if dense else array_bytes((design["memory"], m), copies=4)
    if hessian == "exact":  # second-order Daleckii–Krein terms: one (n, n) block per variable
        nbytes += array_bytes((m, n, n), copies=2)
    return nbytes


def check_resources(config) -> None:
    """Refuse, before anything is allocated or written, runs whose memory estimate exceeds the limit.

    Frontier: every point's design (an (n, n) weight matrix) is kept; sweep:
    σ and risks per value; optimize/frontier: the solver's dense matrices.
    The messages name the config key to lower and how to raise the limit
    (``RISKDESIGN_MAX_MEMORY``, see :mod:`riskdesign._resources`).

    Raises
    ------
    ResourceError
    """
    n = config["platoon"]["n"]
    if "frontier" in config:
        points = len(config["frontier"]["values"])
        check_memory(array_bytes((points, n, n), copies=2),
                     what=f"frontier.values: {points} points keep {points} designs of {n}×{n} weights",
                     knob="frontier.values (fewer points) or platoon.n")
    if "sweep" in config:
        values = len(config["sweep"]["values"])
        check_memory(array_bytes((values, n), copies=4), what=f"sweep.values: {values} values × {n - 1} gaps",
                     knob="sweep.values (fewer values) or platoon.n")
    # GraphML text and the graph figure hold every link at once (≈ 2 kB per link measured at n = 5000)
    links = n * (n - 1) // 2
    check_memory(2000 * links, what=f"platoon.n: the GraphML file and graph figure of up to {links} links",
                 knob="platoon.n (or output.figures: false and a sparser graph)")
    if "design" in config:
        m = _solver_variables(config)
        check_memory(_solver_bytes(config),
                     what=f"design.hessian: {config['design']['hessian']!r} with {m} design variables",
                     knob="design.hessian (lbfgs needs O(m) memory), design.allowed or platoon.n")


def prepare(module, config) -> None:
    """Everything that can reject a validated config, before anything is written.

    Reads and checks the graph file (``graph.kind: file``: shape, weights,
    vehicle order), applies the kind's ``check(config)`` (cross-field rules of
    the paper kinds) and :func:`check_resources`.
    """
    if config.get("graph", {}).get("kind") == "file":
        build_graph(config)
    check = getattr(module, "check", None)
    if check is not None:
        check(config)
    check_resources(config)


def config_hash(config) -> str:
    """Hash of the validated config and the bytes of its input files (``graph.file``): one per design.

    Examples
    --------
    >>> from riskdesign.app.config import validate
    >>> cfg = validate({"experiment": "evaluate", "platoon": {"n": 4, "g": 1.0, "tau": 0.1, "d": 1.0, "beta": 2.0}})
    >>> config_hash(cfg) == config_hash(validate({**cfg, "seed": 0})), config_hash(cfg) == config_hash({**cfg, "seed": 1})
    (True, False)
    """
    inputs = {}
    graph = config.get("graph", {})
    if graph.get("kind") == "file" and graph.get("file"):
        try:
            inputs["graph.file"] = rf.file_digest(graph["file"])
        except OSError as exc:
            raise rf.os_error(exc, "graph.file") from None
    return rf.fingerprint({"config": {k: v for k, v in config.items() if k != "provenance"}, "inputs": inputs})


# --------------------------------------------------------------------------- steps 2-4: the run
def _resolved(config, digest) -> dict:
    from .. import __version__

    out = dict(config)
    out["provenance"] = {"riskdesign_version": __version__, "python": platform.python_version(),
                         "config_hash": digest,
                         "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    return out


def _runtime_config(config, quiet: bool) -> dict:
    """The config the kind runs with: ``--quiet`` also silences the design layer's progress bars."""
    if not quiet or "design" not in config:
        return config
    out = copy.copy(config)
    out["design"] = dict(config["design"], progress=False)
    return out


def _call_kind(module, config, out, quiet, pool: Pool):
    """The kind's ``run``; kinds made of units take ``pool`` (the others run in-process whatever the execution)."""
    accepted = inspect.signature(module.run).parameters
    kwargs = {"quiet": quiet} if "quiet" in accepted else {}
    if "pool" in accepted:
        kwargs["pool"] = pool
    return module.run(_runtime_config(config, quiet), out, **kwargs) or {}


def interrupted_message(module, config, out, exc: BaseException) -> str:
    """The one line after Ctrl-C: what is kept and how to continue (true for this kind)."""
    finished = getattr(module, "finished_units", None)
    if finished is not None:
        done, total, noun = finished(config, out)
        rest = (f"compute only the remaining {total - done}" if done < total
                else "finish without recomputing any")
        return (f"interrupted after {done} of {total} {noun} (kept in {out / rf.UNITS_DIR}); rerun the same command "
                f"with --resume to {rest}")
    detail = exc.args[0] if exc.args and isinstance(exc.args[0], str) else ""
    return (f"interrupted{f' ({detail})' if detail else ''}; {config['experiment']} keeps no partial results: rerun "
            "the same command with --resume to run it again")


class RunOutcome(NamedTuple):
    """What :func:`execute` did: the summary, and whether a complete earlier run was reused (``--resume``)."""

    summary: dict
    reused: bool


def execute(module, config, out_dir, *, quiet=False, resume=False, force=False, digest=None,
            execution: Execution | None = None) -> RunOutcome:
    """Steps 2-4 for a validated and prepared config (see the module docstring).

    ``execution`` (:class:`~riskdesign.app.execution.Execution`) says where the
    kind's units run; it is not part of the config hash, so a run started
    serially may be resumed on workers and vice versa.
    """
    execution = execution if execution is not None else Execution()
    import yaml

    out = rf.out_path(out_dir)
    digest = digest or config_hash(config)
    with Pool(execution) as pool, rf.locked_folder(out, digest=digest, experiment=config["experiment"],
                                                   resume=resume, force=force) as decision:
        if decision.action == "complete":
            return RunOutcome(decision.state.get("summary") or {}, True)
        state = dict(rf.new_state(config["experiment"], digest, decision), execution=execution.describe())
        try:
            rf.write_state(out, state)
            resolved = _resolved(config, digest)
            atomic_write_text(out / "config.resolved.yaml", yaml.safe_dump(to_jsonable(resolved), sort_keys=False))
            write_json(out / "config.resolved.json", resolved)
        except OutputError:  # already one line naming the path
            raise
        except OSError as exc:
            raise rf.os_error(exc, f"--out {out}") from exc
        enable_compilation_cache()
        summary = rf.record(out, state, lambda: _call_kind(module, config, out, quiet, pool),
                            lambda exc: interrupted_message(module, config, out, exc), placement=pool.placement)
        return RunOutcome(summary, False)


def _check_flags(resume, force) -> None:
    if resume and force:
        raise InvalidArgumentError("--resume, --force: expected at most one of them, got both")


def run_experiment(config_or_path, out_dir, *, quiet=False, resume=False, force=False,
                   execution: Execution | None = None) -> dict:
    """Validate a config (file or mapping), then run its experiment into ``out_dir``.

    Parameters
    ----------
    config_or_path : dict or path
    out_dir : path
        Output folder: new, empty, or holding a run of the same config
        (``resume``) or any riskdesign run (``force``).
    quiet : bool, keyword-only
        No progress bars.
    resume : bool, keyword-only
        Continue the run in ``out_dir`` (same config hash required): finished
        units (frontier points, sweep values) are reused; a complete run is
        returned as is.
    force : bool, keyword-only
        Remove the previous run's files from ``out_dir`` and start over.
    execution : Execution, optional, keyword-only
        Where the units of work run (:mod:`riskdesign.app.execution`): in
        this process (default), on local workers or on a Dask cluster; the
        results are the same.

    Returns
    -------
    dict
        The experiment's summary (also in ``out_dir/results.json`` and ``run.json``).

    Raises
    ------
    ConfigError
        If the configuration is invalid (nothing is written then).
    OutputError
        ``out_dir`` holds another run, is locked by a running one, or cannot be written.
    TaskError
        Some units of work failed (each named with its error); the others are kept for ``resume``.
    RunInterrupted
        Ctrl-C (a ``KeyboardInterrupt``); its message says how to resume.

    Examples
    --------
    >>> from riskdesign.app.runner import run_experiment
    >>> run_experiment({"experiment": "nope"}, "/tmp/never")
    Traceback (most recent call last):
    ...
    riskdesign.errors.ConfigError: experiment: expected one of [...], got 'nope'
    """
    return _run(config_or_path, out_dir, quiet=quiet, resume=resume, force=force, execution=execution).summary


def _run(config_or_path, out_dir, *, quiet, resume, force, execution=None) -> RunOutcome:
    config = load_config(config_or_path)
    _check_flags(resume, force)
    rf.out_path(out_dir)
    module = kind_module(config["experiment"])
    prepare(module, config)
    return execute(module, config, out_dir, quiet=quiet, resume=resume, force=force, execution=execution)


# ------------------------------------------------------------------------------------- CLI
def add_run_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``riskdesign run``."""
    parser.add_argument("config", metavar="CONFIG", help="experiment YAML file (see configs/)")
    parser.add_argument("--out", metavar="DIR", required=True,
                        help="output folder: new or empty (or see --resume / --force)")
    again = parser.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true",
                       help="continue the run in DIR (same config only): finished frontier points / sweep values "
                            "are reused")
    again.add_argument("--force", action="store_true", help="delete the previous run's results in DIR and start over")
    parser.add_argument("--quiet", action="store_true", help="no progress bars or summary")
    add_execution_arguments(parser)


def add_execution_arguments(parser: argparse.ArgumentParser) -> None:
    """``--workers N | --scheduler ADDRESS`` (shared by ``run`` and ``reproduce``)."""
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", metavar="N", type=int, default=None,
                       help="run the units of work (sweep values, study points, multistart solves, Monte Carlo "
                            "batches, experiments) on N local worker processes (needs riskdesign[dask]); "
                            "default: in this process")
    where.add_argument("--scheduler", metavar="ADDRESS", default=None,
                       help="run them on an existing Dask cluster, e.g. tcp://host:8786 (see docs/cluster.md)")


def execution_of(args: argparse.Namespace) -> Execution:
    """The :class:`~riskdesign.app.execution.Execution` of parsed ``--workers`` / ``--scheduler`` flags."""
    return Execution(workers=getattr(args, "workers", None), scheduler=getattr(args, "scheduler", None))


def run_command(args: argparse.Namespace) -> int:
    """Run a config-driven experiment (evaluate, optimize, frontier, sweep, ...)."""
    start = time.perf_counter()
    execution = execution_of(args)  # flag errors first, before the config is read
    outcome = _run(args.config, args.out, quiet=args.quiet, resume=getattr(args, "resume", False),
                   force=getattr(args, "force", False), execution=execution)
    if not args.quiet:
        if outcome.reused:
            print(f"nothing to do: {args.out} already holds the complete results of this config")
        else:
            print(f"wrote {args.out} in {time.perf_counter() - start:.1f} s")
        for key, value in (outcome.summary or {}).items():
            if isinstance(value, (int, float, str, bool)):
                print(f"  {key}: {value}")
    return 0


def cli_run(args_list) -> int:
    """``riskdesign run`` as a function: parse ``args_list``, run, return the exit code.

    Errors are printed as one line ``riskdesign: error: ...`` on stderr with
    exit code 2; Ctrl-C as one line ``riskdesign: interrupted ...`` with exit
    code 130 (see :func:`riskdesign.app.cli.main`).
    """
    from .cli import PROG, guarded

    parser = argparse.ArgumentParser(prog=f"{PROG} run", description=run_command.__doc__)
    add_run_arguments(parser)
    args = parser.parse_args(list(args_list))
    return guarded(run_command, args)
