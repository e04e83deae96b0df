"""The execution layer (issue 14): in-process default, local Dask workers, same answers, nothing lost.

Cluster tests use :class:`distributed.LocalCluster` on localhost only.  The
longer ones (study, Monte Carlo and reproduction identity, the killed client)
are ``slow``: CI runs them in its job 4.  The
work functions of the fault tests are defined here and shipped to the
workers by value (``cloudpickle.register_pickle_by_value``): the workers do
not import the test module.
"""

from __future__ import annotations

import json
import os
import pathlib
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from riskdesign.app import execution as ex
from riskdesign.app import run_folder as rf
from riskdesign.app.runner import run_experiment
from riskdesign.errors import InvalidArgumentError, RiskDesignWarning, TaskError

distributed = pytest.importorskip("distributed", reason="Dask is the riskdesign[dask] extra (in the test extra)")
import cloudpickle  # noqa: E402  (a dependency of distributed)

# what the client process had before any cluster started: the default handler, or SIG_IGN when pytest
# itself runs as a background job of a non-interactive shell (which starts it with SIGINT ignored)
_SIGINT_BEFORE = signal.getsignal(signal.SIGINT)

cloudpickle.register_pickle_by_value(sys.modules[__name__])

SWEEP = {"experiment": "sweep", "platoon": {"n": 6, "g": 1.0, "tau": 0.1, "d": 1.0, "beta": 2.0},
         "graph": {"kind": "complete"}, "sweep": {"parameter": "scale", "values": [0.5, 1.0, 1.5, 2.0, 2.5, 3.0]},
         "output": {"figures": False, "graphml": False}}


def _square(x):
    return x * x


def _fail_on_three(x):
    if x == 3:
        raise ValueError("three is not allowed")
    return x * x


def _die_once(argument):
    """Kill this worker (SIGKILL) the first time it sees the value 2; the retried task then succeeds."""
    marker, value = argument
    if value == 2 and not os.path.exists(marker):
        pathlib.Path(marker).write_text("died")
        os.kill(os.getpid(), signal.SIGKILL)
    return value * value


def _points(folder) -> dict:
    return {p.name: p.read_bytes() for p in sorted((pathlib.Path(folder) / rf.UNITS_DIR).glob("*.json"))}


@pytest.fixture(scope="module")
def pool():
    with ex.Pool(ex.Execution(workers=2)) as shared:
        shared.client()  # start the cluster once for the module
        yield shared


# ---------------------------------------------------------------------------------------- flags
@pytest.mark.parametrize("kwargs, match", [
    ({"workers": 0}, r"--workers: expected an integer >= 1, got 0"),
    ({"workers": 1.5}, r"--workers: expected an integer >= 1, got 1.5"),
    ({"workers": True}, r"--workers: expected an integer >= 1, got True"),
    ({"workers": 2, "scheduler": "tcp://x:1"}, r"--workers, --scheduler: expected at most one of them"),
    ({"scheduler": " "}, r"--scheduler: expected a scheduler address"),
])
def test_bad_execution_flags_are_named(kwargs, match):
    with pytest.raises(InvalidArgumentError, match=match):
        ex.Execution(**kwargs)


def test_missing_dask_is_a_clear_error(monkeypatch):
    monkeypatch.setattr(ex, "dask_available", lambda: False)
    with pytest.raises(InvalidArgumentError, match=r"--workers: needs Dask.*pip install 'riskdesign\[dask\]'"):
        ex.Execution(workers=2)
    assert ex.Execution().embedded  # the default never needs Dask


def test_unreachable_scheduler_fails_before_anything_is_written(tmp_path, monkeypatch):
    monkeypatch.setattr(ex, "CONNECT_TIMEOUT", 1)
    with pytest.raises(InvalidArgumentError, match=r"--scheduler: cannot connect to 'tcp://127.0.0.1:9'"):
        run_experiment(SWEEP, tmp_path / "out", execution=ex.Execution(scheduler="tcp://127.0.0.1:9"))
    assert not (tmp_path / "out").exists()


def test_scheduler_address_without_a_port_is_refused_at_once(tmp_path):
    with pytest.raises(InvalidArgumentError, match=r"--scheduler: expected the address of a running Dask scheduler, "
                                                   r"e\.g\. tcp://host:8786; 8787 is its dashboard, got 'nonsense'"):
        run_experiment(SWEEP, tmp_path / "out", execution=ex.Execution(scheduler="nonsense"))


def test_a_server_that_never_answers_is_not_a_scheduler(tmp_path, monkeypatch):
    """E.g. the dashboard's port: it accepts the connection and never speaks Dask; one line, no hang."""
    import socket
    import threading

    monkeypatch.setattr(ex, "CONNECT_TIMEOUT", 1)
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    accepted = []
    threading.Thread(target=lambda: accepted.append(server.accept()), daemon=True).start()
    address = f"tcp://127.0.0.1:{server.getsockname()[1]}"
    start = time.monotonic()
    with pytest.raises(InvalidArgumentError, match=r"--scheduler: cannot connect to 'tcp://127\.0\.0\.1:\d+'"):
        run_experiment(SWEEP, tmp_path / "out", execution=ex.Execution(scheduler=address))
    assert time.monotonic() - start < 30
    assert not (tmp_path / "out").exists()
    server.close()


def test_cli_flags_reach_the_run(tmp_path, capsys):
    from riskdesign.app.cli import main

    with pytest.raises(SystemExit) as exit_info:
        main(["run", "cfg.yaml", "--out", str(tmp_path / "o"), "--workers", "0"])
    assert exit_info.value.code == 2
    assert "riskdesign: error: --workers: expected an integer >= 1, got 0" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["reproduce", "--out", str(tmp_path / "o"), "--workers", "2", "--scheduler", "tcp://h:1"])
    assert "not allowed with argument" in capsys.readouterr().err


# ---------------------------------------------------------------------------------------- seeds
def test_task_seed_depends_on_seed_and_key_only():
    seeds = {ex.task_seed(0, f"point_{i}") for i in range(1000)}
    assert len(seeds) == 1000  # no collisions among a study's keys
    assert ex.task_seed(0, "a") == ex.task_seed(0, "a") != ex.task_seed(1, "a")
    assert all(0 <= s < 2 ** 31 for s in seeds)


def test_study_units_record_their_seed():
    from riskdesign.app.config import validate
    from riskdesign.app.kinds.study import study_units

    cfg = validate({"experiment": "study", "seed": 7, "platoon": {"n": 4, "g": 1.0, "tau": 0.1, "d": 1.0, "beta": 2.0},
                    "study": {"n": [3, 4], "tau": [0.1], "family": ["path"]}})
    units = study_units(cfg)
    assert [u.argument["seed"] for u in units] == [ex.task_seed(7, f"n={n} tau=0.1 family=path") for n in (3, 4)]
    assert units[0].argument["seed"] != study_units({**cfg, "seed": 8})[0].argument["seed"]
    quiet = {**cfg, "design": dict(cfg["design"], progress=False)}  # what --quiet runs with
    assert [u.key for u in study_units(quiet)] == [u.key for u in units]


# ---------------------------------------------------------------------------------------- in-process
def test_embedded_pool_runs_in_order_and_reports_errors():
    with ex.Pool() as pool:
        outcomes = list(pool.map(_fail_on_three, [1, 2, 3, 4]))
    assert [o.index for o in outcomes] == [0, 1, 2, 3]
    assert [o.result for o in outcomes] == [1, 4, None, 16]
    assert outcomes[2].error == "ValueError: three is not allowed"


def test_one_pending_unit_does_not_start_a_cluster():
    with ex.Pool(ex.Execution(workers=2)) as pool:
        assert [o.result for o in pool.map(_square, [3])] == [9]
        assert pool._client is None  # the 1-unit run stays in-process: no cluster start-up
        assert pool.placement().startswith("in-process (2 local workers requested")


def test_run_json_says_where_a_one_point_run_ran(tmp_path):
    one_point = {**SWEEP, "sweep": {"parameter": "scale", "values": [1.0]}}
    run_experiment(one_point, tmp_path / "one", quiet=True, execution=ex.Execution(workers=2))
    recorded = json.loads((tmp_path / "one" / rf.STATE_FILE).read_text())["execution"]
    assert recorded == ("in-process (2 local workers requested; at most one unit of work at a time: "
                        "no cluster started)")


def test_failed_units_are_named_and_the_others_kept(tmp_path, capsys):
    units = [rf.Unit(f"u{i}", f"k{i}", i) for i in range(5)]
    finished_before_the_failure_was_told = []

    def work(x):
        if x == 4:   # runs after u3 failed: its line must already be on stderr
            finished_before_the_failure_was_told.append("failed (ValueError" in capsys.readouterr().err)
        return _fail_on_three(x)

    with pytest.raises(TaskError, match=r"1 of 5 items failed: u3 \(ValueError: three is not allowed\)\. The 4 "
                                         r"finished are kept in .*--resume") as info:
        rf.run_units(tmp_path, units, work, what="items")
    assert finished_before_the_failure_was_told == [True]   # told at once, not only in the final summary
    assert info.value.failed == {"u3": "ValueError: three is not allowed"}
    assert sorted(_points(tmp_path)) == ["u0.json", "u1.json", "u2.json", "u4.json"]
    # the rerun computes only the failed unit
    seen = []
    assert rf.run_units(tmp_path, units, lambda x: seen.append(x) or x * x) == [0, 1, 4, 9, 16]
    assert seen == [3]


def test_failed_units_are_listed_in_run_json(tmp_path):
    def work():
        rf.run_units(tmp_path, [rf.Unit("u3", "k", 3)], _fail_on_three)

    with pytest.raises(TaskError):
        rf.record(tmp_path, {"status": "running", "config_hash": "h"}, work, lambda exc: "")
    state = json.loads((tmp_path / rf.STATE_FILE).read_text())
    assert state["status"] == "failed" and state["failed_units"] == {"u3": "ValueError: three is not allowed"}


# ---------------------------------------------------------------------------------------- cluster
def test_local_cluster_maps_every_unit(pool):
    outcomes = list(pool.map(_fail_on_three, list(range(8))))
    assert sorted(o.index for o in outcomes) == list(range(8))
    by_index = {o.index: o for o in outcomes}
    assert by_index[3].error == "ValueError: three is not allowed"
    assert [by_index[i].result for i in range(8) if i != 3] == [i * i for i in range(8) if i != 3]


def _sigint_handler(_):
    import signal

    return signal.getsignal(signal.SIGINT) == signal.SIG_IGN


def test_local_workers_leave_ctrl_c_to_the_client(pool):
    # Ctrl-C reaches the whole process group: the workers ignore it (no traceback per worker) ...
    assert all(o.result for o in pool.map(_sigint_handler, [0, 1, 2, 3]))
    # ... and the client's own handler is back after the cluster start
    assert signal.getsignal(signal.SIGINT) is _SIGINT_BEFORE


def _where_am_i(_):
    import os
    import time

    from distributed import get_worker

    time.sleep(0.2)  # long enough for both workers to get units
    return get_worker().name, tuple(sorted(os.sched_getaffinity(0)))


@pytest.mark.skipif(not hasattr(os, "sched_getaffinity") or len(os.sched_getaffinity(0)) < 2,
                    reason="needs Linux and two usable CPUs")
def test_local_workers_are_pinned_to_one_cpu_each(pool):
    # one XLA thread pool per core instead of 2 workers x 2 threads fighting over 2 cores
    placed = dict(o.result for o in pool.map(_where_am_i, range(8)))
    assert all(len(cpus) == 1 for cpus in placed.values())
    if len(placed) == 2:
        assert len(set(placed.values())) == 2


def _worker_settings(_):
    import os

    import dask

    return (os.environ.get("MALLOC_TRIM_THRESHOLD_"), dask.config.get("distributed.worker.profile.enabled"),
            dask.config.get("distributed.admin.tick.interval"),
            dask.config.get("distributed.admin.system-monitor.interval"),
            dask.config.get("distributed.worker.memory.monitor-interval"))


def test_local_workers_leave_the_gil_and_malloc_to_the_unit(pool):
    # measured on bench_scale's study: 0.65 s per unit with Dask's defaults, 0.54 s with these (= in-process)
    settings = {o.result for o in pool.map(_worker_settings, range(4))}
    assert settings == {(None, False, "1s", "5s", "1s")}
    # only the workers of this pool: the client's configuration is Dask's own
    import dask

    assert dask.config.get("distributed.worker.profile.enabled") is True


def test_killed_worker_task_is_retried(pool, tmp_path):
    marker = str(tmp_path / "died")
    units = [rf.Unit(f"u{i}", f"k{i}", (marker, i)) for i in range(6)]
    results = rf.run_units(tmp_path / "run", units, _die_once, pool=pool)
    assert pathlib.Path(marker).exists()  # a worker really died ...
    assert results == [i * i for i in range(6)]  # ... and its unit was rescheduled on a live one


def test_sweep_is_identical_serial_and_on_workers(tmp_path, pool):
    serial = run_experiment(SWEEP, tmp_path / "serial", quiet=True)
    workers = run_experiment(SWEEP, tmp_path / "workers", quiet=True, execution=ex.Execution(workers=2))
    assert serial == workers
    assert _points(tmp_path / "serial") == _points(tmp_path / "workers")  # bitwise, file by file
    assert (tmp_path / "serial" / "sweep.csv").read_bytes() == (tmp_path / "workers" / "sweep.csv").read_bytes()
    assert json.loads((tmp_path / "workers" / rf.STATE_FILE).read_text())["execution"] == "2 local workers"


def test_a_sweep_on_an_existing_scheduler_is_identical_to_serial(tmp_path, pool):
    # --scheduler ADDRESS: a client of a running cluster (here the module's local one, on localhost)
    address = pool.client().scheduler_info()["address"]
    serial = run_experiment(SWEEP, tmp_path / "serial", quiet=True)
    remote = run_experiment(SWEEP, tmp_path / "remote", quiet=True, execution=ex.Execution(scheduler=address))
    assert serial == remote
    assert _points(tmp_path / "serial") == _points(tmp_path / "remote")  # bitwise, file by file
    assert json.loads((tmp_path / "remote" / rf.STATE_FILE).read_text())["execution"] == f"scheduler {address}"


@pytest.mark.slow  # CI job 4 runs it (.ci/run)
def test_study_is_identical_serial_and_on_workers(tmp_path):
    config = {"experiment": "study", "seed": 3, "platoon": {"n": 4, "g": 1.5, "tau": 0.1, "d": 0.5, "beta": 2.0},
              "graph": {"k": 0.5}, "design": {"n_starts": 2},
              "study": {"n": [4], "tau": [0.1, 0.15], "family": ["path"]}, "output": {"figures": False}}
    serial = run_experiment(config, tmp_path / "serial", quiet=True)
    run_experiment(config, tmp_path / "workers", quiet=True, execution=ex.Execution(workers=2))
    strip = {}
    for name in ("serial", "workers"):
        rows = json.loads((tmp_path / name / "results.json").read_text())["rows"]
        strip[name] = [{k: v for k, v in row.items() if k != "seconds"} for row in rows]
    assert strip["serial"] == strip["workers"]  # designs, seeds, flags: identical (timings differ)
    assert serial["converged_points"] == 2


@pytest.mark.slow  # CI job 4 runs it (.ci/run)
def test_reproduce_on_workers_gives_the_same_report(tmp_path):
    from riskdesign.app.reproduce import reproduce
    import yaml

    configs = tmp_path / "configs"
    configs.mkdir()
    for rank, values in ((1, [0.5, 1.0]), (2, [1.5, 2.0])):
        (configs / f"0{rank}_s.yaml").write_text(yaml.safe_dump(dict(SWEEP, sweep={"parameter": "scale", "values": values})))
    serial = reproduce(tmp_path / "serial", config_dir=configs, quiet=True)
    workers = reproduce(tmp_path / "workers", config_dir=configs, quiet=True, execution=ex.Execution(workers=2))
    assert [e["directory"] for e in workers["experiments"]] == ["01_s", "02_s"]  # config order, whatever finished first
    assert not workers["failed"]
    for name in ("01_s", "02_s"):
        assert _points(tmp_path / "serial" / name) == _points(tmp_path / "workers" / name)
    assert serial["claims"] == workers["claims"]


_CLIENT = textwrap.dedent("""
    import sys
    from riskdesign.app.execution import Execution
    from riskdesign.app.runner import run_experiment
    config = {config!r}
    if __name__ == "__main__":  # worker processes are spawned: they import this file again
        run_experiment(config, sys.argv[1], quiet=True, execution=Execution(workers=2))
""")


@pytest.mark.slow  # CI job 4 runs it (.ci/run)
def test_killed_client_resumes_from_finished_units(tmp_path):
    config = dict(SWEEP, platoon=dict(SWEEP["platoon"], n=12),
                  sweep={"parameter": "scale", "values": [0.2 + 0.01 * i for i in range(300)]})
    script = tmp_path / "client.py"
    script.write_text(_CLIENT.format(config=config))
    out = tmp_path / "run"
    child = subprocess.Popen([sys.executable, str(script), str(out)], start_new_session=True,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 180
        while len(list((out / rf.UNITS_DIR).glob("*.json"))) < 30 and child.poll() is None:
            assert time.monotonic() < deadline, "no unit finished in 180 s"
            time.sleep(0.05)
    finally:
        os.killpg(child.pid, signal.SIGKILL)  # the client and its local cluster, without any cleanup
        child.wait()
    kept = _points(out)
    assert 30 <= len(kept) < 300, f"{len(kept)} units kept"  # killed mid-run, finished units on disk
    resumed = run_experiment(config, out, quiet=True, resume=True)
    assert resumed["points"] == 300
    run_experiment(config, tmp_path / "serial", quiet=True)
    assert _points(out) == _points(tmp_path / "serial")  # the killed run's units are exactly the serial ones


def _small_simulate(**simulation) -> dict:
    """A seconds-long ``simulate`` experiment (5 validation configurations of a 6-vehicle platoon)."""
    return {"experiment": "simulate", "seed": 2,
            "platoon": {"n": 6, "g": 2.0, "tau": 0.07, "d": 1.0, "beta": 1 / 3},
            "risk": {"c": 1.0, "eps_collision": 0.01}, "graph": {"kind": "random", "p": 0.7},
            "simulation": {"r_tau0": [1.0], "r_delay": [1.0], "t_figure": 0.5, "dt_figure": 0.01,
                           "t_end": 3.0, "burn_in": 0.5, "dt": 0.01, "dt_list": [0.035, 0.0175, 0.00875],
                           "coarse_dt": 0.035, **simulation},
            "output": {"figures": False}}


# a 3 s horizon leaves too few batches for some confidence intervals (NaN, with NumPy's warning): the test is
# about where the batches run, not their statistics
@pytest.mark.filterwarnings("ignore:Degrees of freedom:RuntimeWarning", "ignore:invalid value:RuntimeWarning")
@pytest.mark.slow  # CI job 4 runs it (.ci/run)
def test_monte_carlo_batches_are_identical_serial_and_on_workers(tmp_path):
    config = _small_simulate(n_paths=4)
    run_experiment(config, tmp_path / "serial", quiet=True)
    run_experiment(config, tmp_path / "workers", quiet=True, execution=ex.Execution(workers=2))
    batches = _points(tmp_path / "serial")
    assert sorted(batches) == [f"mc_{i:02d}.json" for i in range(5)]  # the five validation configurations
    strip = {}
    for name in ("serial", "workers"):
        strip[name] = {}
        for file, data in _points(tmp_path / name).items():
            row = json.loads(data)["result"]
            row.pop("seconds")
            strip[name][file] = row
    assert strip["serial"] == strip["workers"]  # every statistic of every batch, to the last bit
    seeds = [strip["serial"][f"mc_{i:02d}.json"]["seed"] for i in range(5)]
    names = [strip["serial"][f"mc_{i:02d}.json"]["config"] for i in range(5)]
    # each batch's seed from the config's seed and the batch's own name: no two share a stream, and
    # neighbouring config seeds do not overlap (seed + index did: seed 2's batch 1 = seed 3's batch 0)
    assert seeds == [ex.task_seed(2, f"monte carlo batch {name}") for name in names]
    assert len(set(seeds)) == 5 and not set(seeds) & {ex.task_seed(3, f"monte carlo batch {n}") for n in names}


# as in the test above: a 3 s horizon leaves NaN intervals for some configurations (NumPy warns)
@pytest.mark.filterwarnings("ignore:Degrees of freedom:RuntimeWarning", "ignore:invalid value:RuntimeWarning")
def test_a_large_monte_carlo_run_is_split_into_path_ranges_and_merged(tmp_path):
    """Reference: the same validation in one piece per configuration (paths_per_unit >= n_paths)."""
    config = _small_simulate(n_paths=10, paths_per_unit=4)
    run_experiment(config, tmp_path / "split", quiet=True)
    names = sorted(_points(tmp_path / "split"))
    assert names == [f"mc_{i:02d}_{j:04d}.json" for i in range(5) for j in range(3)]  # paths 0-3, 4-7, 8-9
    ranges = [json.loads(_points(tmp_path / "split")[f"mc_00_{j:04d}.json"])["result"]["path_range"] for j in range(3)]
    assert ranges == [[0, 4], [4, 8], [8, 10]]
    whole = dict(config, simulation=dict(config["simulation"], paths_per_unit=10))
    run_experiment(whole, tmp_path / "whole", quiet=True)
    assert sorted(_points(tmp_path / "whole")) == [f"mc_{i:02d}.json" for i in range(5)]
    rows = [json.loads((tmp_path / name / "data.json").read_text())["validation"]
            for name in ("split", "whole")]
    for a, b in zip(*rows):
        assert (a["units"], b["units"], a["paths"], b["paths"]) == (3, 1, 10, 10)
        for key in ("in_ci_theory", "in_ci_discrete", "frac_in_ci", "seed", "config"):
            assert a[key] == b[key], key
        for key in ("rel_err_theory", "rel_err_discrete", "ci_halfwidth"):
            assert a[key] == pytest.approx(b[key], rel=1e-12, nan_ok=True), key


@pytest.mark.slow  # CI job 4 runs it (.ci/run)
def test_multistart_solves_on_workers_give_the_serial_design(pool):
    import numpy as np

    import riskdesign as rd

    w = np.asarray(rd.topologies.random_connected(6, p=0.5, seed=1))
    options = rd.DesignOptions(n_starts=3, seed=4)
    platoon = rd.Platoon(g=1.5, tau=0.1, d=0.5)
    serial = rd.optimize(w, platoon, beta0=2.0, options=options)
    spread = rd.optimize(w, platoon, beta0=2.0, options=options, map_starts=pool.map_in_order)
    assert np.array_equal(serial.weights, spread.weights) and serial.beta == spread.beta
    assert serial.converged and spread.converged


MULTISTART = {"experiment": "optimize", "seed": 0, "platoon": {"n": 6, "g": 1.5, "tau": 0.1, "d": 0.5, "beta": 2.0},
              "graph": {"kind": "random", "p": 0.5}, "design": {"objective": "max_sigma", "n_starts": 3},
              "output": {"figures": False, "graphml": False}}


def test_unit_map_keeps_each_call_and_reuses_it(tmp_path):
    calls = []

    def square(x):
        calls.append(x)
        if x == 3 and len(calls) < 4:
            raise KeyboardInterrupt  # killed while the third call runs
        return x * x

    mapped = rf.unit_map(tmp_path, "sq", "demo")
    with pytest.raises(KeyboardInterrupt):
        mapped(square, [1, 2, 3])
    assert sorted(p.name for p in (tmp_path / rf.UNITS_DIR).iterdir()) == ["sq_000.json", "sq_001.json"]
    assert mapped(square, [1, 2, 3]) == [1, 4, 9] and calls == [1, 2, 3, 3]  # only the unfinished call again
    assert rf.unit_map(tmp_path, "sq", "other key")(square, [1]) == [1] and calls[-1] == 1  # another key: solved


def test_multistart_solves_are_kept_and_a_resumed_run_solves_only_the_others(tmp_path):
    first = run_experiment(MULTISTART, tmp_path / "full", quiet=True)
    points = tmp_path / "full" / rf.UNITS_DIR
    assert sorted(p.name for p in points.iterdir()) == ["start_000.json", "start_001.json", "start_002.json"]
    # as left by a kill after the first start: its file, no results, state "interrupted"
    cut = tmp_path / "cut"
    run_experiment(MULTISTART, cut, quiet=True)
    for name in ("start_001.json", "start_002.json", "results.json", "design.json"):
        (cut / (rf.UNITS_DIR if name.startswith("start") else "") / name).unlink()
    state = rf.read_state(cut)
    rf.write_state(cut, {**state, "status": "interrupted", "summary": None})
    kept = (cut / rf.UNITS_DIR / "start_000.json").stat().st_mtime_ns
    resumed = run_experiment(MULTISTART, cut, quiet=True, resume=True)
    assert (cut / rf.UNITS_DIR / "start_000.json").stat().st_mtime_ns == kept  # read back, not solved again
    assert (cut / rf.UNITS_DIR / "start_002.json").exists()
    full, again = (json.loads((d / "design.json").read_text()) for d in (tmp_path / "full", cut))
    assert full["weights"] == again["weights"] and full["beta"] == again["beta"]  # bitwise the same design
    assert resumed["objective"] == first["objective"]


def test_the_schedulers_lost_task_error_of_riskdesign_units_is_not_repeated(pool):
    """The run names a unit whose workers all died itself; Dask's raw ERROR line is dropped, others kept."""
    import logging

    logger = logging.getLogger("distributed.scheduler")
    assert any(isinstance(f, ex._LostTaskFilter) for f in logger.filters)  # attached with the local cluster

    def passes(message, *args):
        record = logging.LogRecord("distributed.scheduler", logging.ERROR, __file__, 1, message, args, None)
        return all(f.filter(record) for f in logger.filters)

    lost = "Task %s marked as failed because %d workers died while trying to run it"
    assert not passes(lost, "riskdesign-0a1b2c3d-2", 4)
    assert passes(lost, "someone-elses-task", 4)  # a user's own tasks on a shared cluster: still logged
    assert passes("Unexpected worker failure")


def test_map_in_order_names_failed_tasks():
    with ex.Pool() as serial:
        assert serial.map_in_order(_square, [3, 1]) == [9, 1]
        with pytest.raises(TaskError, match=r"1 of 3 tasks failed: #1 \(ValueError: three is not allowed\)"):
            serial.map_in_order(_fail_on_three, [1, 3, 2])


def test_a_script_without_a_main_guard_gets_a_clear_error(tmp_path):
    script = tmp_path / "unguarded.py"
    script.write_text("from riskdesign.app.execution import Execution, Pool\n"
                      "with Pool(Execution(workers=1)) as pool:\n"
                      "    print(pool.map_in_order(abs, [-1, -2]))\n")
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300)
    assert out.returncode != 0
    assert "--workers: cannot start 1 local worker processes" in out.stderr
    assert "if __name__ == '__main__'" in out.stderr


def test_a_failing_unit_is_named_once_without_a_worker_traceback(tmp_path):
    # the client names the failed unit; the worker's "Compute Failed" log (a traceback on the user's
    # terminal, printed after the run's summary) would only repeat it
    script = tmp_path / "failing.py"
    script.write_text("from riskdesign.app.execution import Execution, Pool\n"
                      "def fail_on_three(x):\n"
                      "    if x == 3:\n"
                      "        raise ValueError('three is not allowed')\n"
                      "    return x\n"
                      "if __name__ == '__main__':\n"
                      "    with Pool(Execution(workers=1)) as pool:\n"
                      "        print(sorted((o.index, o.error) for o in pool.map(fail_on_three, [1, 3])))\n")
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[(0, None), (1, 'ValueError: three is not allowed')]"
    assert "Compute Failed" not in out.stderr and "Traceback" not in out.stderr


def _warn_and_square(x):
    import warnings

    import riskdesign as rd

    warnings.warn(f"unit {x} is only approximate", rd.RiskDesignWarning)
    return x * x


def test_warnings_of_units_on_workers_reach_the_client(pool):
    # raised again in the client (the CLI then shows its one-line form), not printed raw by each worker
    with pytest.warns(RiskDesignWarning) as caught:
        results = pool.map_in_order(_warn_and_square, [2, 3])
    assert results == [4, 9]
    assert sorted(str(w.message) for w in caught if issubclass(w.category, RiskDesignWarning)) == [
        "unit 2 is only approximate", "unit 3 is only approximate"]
