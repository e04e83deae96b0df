r"""Where the units of work of a run execute: in-process (the default), local worker processes, or a Dask cluster.

A run (``riskdesign run``, ``riskdesign reproduce``) splits its work into
independent *units* — sweep values, study points (each with its own
frontier chain and multistart solves), reproduction experiments — and hands
them to a :class:`Pool` built from an :class:`Execution`:

``Execution()``
    the embedded default: every unit runs in this process, one after the
    other, exactly as without this module (no Dask import, no extra process).
``Execution(workers=N)`` (``--workers N``)
    a :class:`distributed.LocalCluster` of N single-threaded worker
    processes on this machine, started when the first batch of at least two
    pending units arrives and stopped at the end of the run (a run with a
    single pending unit computes it in-process: no cluster start-up).
``Execution(scheduler=ADDRESS)`` (``--scheduler tcp://host:8786``)
    an existing Dask cluster (e.g. started by ``dask-jobqueue`` on SLURM or
    PBS, see ``docs/cluster.md``).  Workers need riskdesign installed; the
    client writes every result, so workers need no access to ``--out`` —
    except for ``reproduce``, whose experiments write their own folders and
    therefore need a file system shared with the client.

**Same answers everywhere.**  A unit's result depends only on its argument
and its key: random parts take :func:`task_seed` (the config's seed and the
unit's key), never a worker's state, so serial, ``--workers 2`` and a
cluster give identical results (``tests/test_execution.py`` checks it
bitwise).

**Nothing lost.**  :meth:`Pool.map` yields each unit as soon as it finishes
(the caller writes it atomically, :func:`riskdesign.app.run_folder.run_units`);
a unit whose worker dies is rescheduled by the Dask scheduler on another
worker (up to ``distributed.scheduler.allowed-failures`` times, default 3);
a unit that raises is reported with its key and the others keep running.
Workers share the JAX persistent compilation cache of the client
(:func:`enable_compilation_cache`), so a shape compiled once is loaded, not
recompiled, by the other workers and by later runs.

May import: everything below the app layer (Dask only inside :class:`Pool`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import logging
import os
import pathlib
import re
import secrets
import signal
import threading
import traceback
import warnings
from typing import Any, Callable, Iterator, NamedTuple, Sequence

import numpy as np

from ..errors import InvalidArgumentError

__all__ = ["Execution", "EMBEDDED", "Pool", "Outcome", "task_seed", "enable_compilation_cache", "cache_directory",
           "dask_available"]


def cache_directory() -> str | None:
    """The persistent XLA cache folder of CLI runs: ``RISKDESIGN_JAX_CACHE`` (``0`` or empty: none) or the default.

    The default is ``~/.cache/riskdesign/jax``.
    """
    target = os.environ.get("RISKDESIGN_JAX_CACHE", str(pathlib.Path.home() / ".cache" / "riskdesign" / "jax"))
    return None if target in ("", "0") else target


def enable_compilation_cache(target: str | None = None) -> None:
    """Use a persistent XLA compilation cache (a cache folder the user already set is kept).

    ``target`` defaults to :func:`cache_directory`; ``None`` there disables it.
    Called by the CLI runner and, with the client's folder, on every worker.
    """
    target = cache_directory() if target is None else target
    if not target:
        return
    import jax

    if jax.config.jax_compilation_cache_dir:
        return
    try:
        jax.config.update("jax_compilation_cache_dir", target)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
    except Exception:  # pragma: no cover - older jax without the option
        pass


def task_seed(seed: int, key: str) -> int:
    """The seed of one unit of work: a function of the config's ``seed`` and the unit's ``key`` only.

    Where a unit runs (this process, worker 1 or 7 of a cluster) and in which
    order never changes it.  Distinct keys give statistically independent
    streams (:class:`numpy.random.SeedSequence` with the key's SHA-256 as
    spawn key).

    Examples
    --------
    >>> from riskdesign.app.execution import task_seed
    >>> task_seed(0, "n=10") == task_seed(0, "n=10"), task_seed(0, "n=10") == task_seed(0, "n=20")
    (True, False)
    >>> 0 <= task_seed(3, "x") < 2**31
    True
    """
    digest = hashlib.sha256(str(key).encode("utf-8")).digest()
    words = tuple(int.from_bytes(digest[i:i + 4], "little") for i in range(0, 16, 4))
    state = np.random.SeedSequence(int(seed), spawn_key=words).generate_state(1, dtype=np.uint32)
    return int(state[0] >> 1)  # < 2**31: valid for every seed argument in riskdesign and NumPy


def dask_available() -> bool:
    """True when ``dask.distributed`` can be imported (the ``riskdesign[dask]`` extra)."""
    import importlib.util

    return importlib.util.find_spec("distributed") is not None  # without importing it (≈ 0.5 s)


@dataclasses.dataclass(frozen=True)
class Execution:
    """Where units run: ``workers`` local processes, an existing ``scheduler``, or neither (in-process).

    Parameters
    ----------
    workers : int, optional
        Number of local worker processes (``--workers``), at least 1.
    scheduler : str, optional
        Address of a running Dask scheduler (``--scheduler``), e.g.
        ``"tcp://10.0.0.5:8786"``.

    Raises
    ------
    InvalidArgumentError
        Both given, ``workers`` < 1 or not an integer, an empty address, or
        Dask not installed (``pip install 'riskdesign[dask]'``).

    Examples
    --------
    >>> from riskdesign.app.execution import Execution
    >>> Execution().embedded, Execution(workers=2).embedded
    (True, False)
    >>> Execution(workers=0)
    Traceback (most recent call last):
    ...
    riskdesign.errors.InvalidArgumentError: --workers: expected an integer >= 1, got 0
    """

    workers: int | None = None
    scheduler: str | None = None

    def __post_init__(self):
        if self.workers is not None and self.scheduler is not None:
            raise InvalidArgumentError("--workers, --scheduler: expected at most one of them, got both")
        if self.workers is not None and (isinstance(self.workers, bool) or not isinstance(self.workers, int)
                                         or self.workers < 1):
            raise InvalidArgumentError(f"--workers: expected an integer >= 1, got {self.workers!r}")
        if self.scheduler is not None and (not isinstance(self.scheduler, str) or not self.scheduler.strip()):
            raise InvalidArgumentError(f"--scheduler: expected a scheduler address such as tcp://host:8786, got "
                                       f"{self.scheduler!r}")
        if not self.embedded and not dask_available():
            flag = "--workers" if self.workers is not None else "--scheduler"
            raise InvalidArgumentError(f"{flag}: needs Dask, which is not installed; pip install 'riskdesign[dask]' "
                                       "(or run without the flag: in-process)")

    @property
    def embedded(self) -> bool:
        """True for the in-process default."""
        return self.workers is None and self.scheduler is None

    def describe(self) -> str:
        """One phrase for logs and ``run.json``: ``in-process``, ``2 local workers``, ``scheduler tcp://...``."""
        if self.embedded:
            return "in-process"
        if self.workers is not None:
            return f"{self.workers} local worker{'s' if self.workers != 1 else ''}"
        return f"scheduler {self.scheduler}"


EMBEDDED = Execution()
#: seconds to wait for an existing scheduler (``--scheduler``) to answer
CONNECT_TIMEOUT = 20


class Outcome(NamedTuple):
    """One finished unit: its position in the submitted list, its result, or the error line (then ``result`` is None)."""

    index: int
    result: Any
    error: str | None


def _active_cache() -> str | None:
    """The compilation cache this process uses (set by the runner or the user), else the CLI default."""
    import jax

    return jax.config.jax_compilation_cache_dir or cache_directory()


def _pin_local_worker(cpus: tuple) -> None:
    """Pin this local worker to one CPU of ``cpus`` (by its number) before XLA starts its thread pool.

    XLA sizes its intra-op thread pool by the CPUs a process may use: unpinned,
    N workers on N cores run 2N compute threads whose spin-waits steal each
    other's cores.  Pinned, each worker runs on its own core (measured on
    2 cores under load, a 40-point study: 43-45 s unpinned, 31-34 s pinned;
    benchmarks/bench_scale.py).  Once per worker process.
    """
    if not cpus or getattr(_pin_local_worker, "done", False):
        return
    _pin_local_worker.done = True
    from distributed import get_worker

    try:
        number = int(get_worker().name)
    except (TypeError, ValueError):  # pragma: no cover - a worker not named by LocalCluster
        return
    # the calling thread (Dask's executor thread) starts XLA's threads: they inherit its CPU set
    os.sched_setaffinity(0, {cpus[number % len(cpus)]})


class _UnitFailed(NamedTuple):
    """A unit's exception as a worker's result: its one-line description."""

    line: str


class _UnitDone(NamedTuple):
    """A unit's result from a worker, with the warnings it raised there (category, message)."""

    result: Any
    warnings: tuple


def _on_worker(function: Callable, argument, cache: str | None, cpus: tuple = ()):
    """What a worker runs: its CPU (local workers), the client's compilation cache and float64, then the unit.

    A unit's exception comes back as a :class:`_UnitFailed` result, not as a
    failed Dask task: the client names the unit's key, and the worker's own
    "Compute Failed" log with its traceback (printed to the user's terminal by
    local workers, after the run's summary) would only repeat it.  A worker
    that dies is still a failed task, retried by Dask.
    """
    from .._config import ensure_float64

    _pin_local_worker(cpus)
    enable_compilation_cache(cache or "")
    ensure_float64()
    try:
        # the unit's warnings travel back with its result: raised again in the client, they are shown
        # the client's way (the CLI's one-line "riskdesign: warning: ..."), not printed raw by the worker
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            result = function(argument)
    except Exception as exc:  # noqa: BLE001 - any unit error is reported by key, the others go on
        return _UnitFailed(_error_line(exc))
    return _UnitDone(result, tuple((w.category, str(w.message)) for w in caught))


#: Dask settings for the local workers this pool starts (``--workers N``), each measured on a 40-point study
#: (benchmarks/bench_scale.py; median seconds per unit, in-process on one pinned core: 0.54 s):
_LOCAL_WORKER_CONFIG = {
    # Dask's default MALLOC_TRIM_THRESHOLD_=65536 also switches off glibc's dynamic mmap threshold, so
    # every array above 128 KiB is a fresh mmap with its page faults (system time 1.4 -> 3.2 s in one
    # process): 0.65 -> 0.64 s.  The units give their memory back when they end (futures are released).
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
    # the statistical profiler walks every thread's stack each 10 ms, taking the GIL from the unit:
    # 0.64 -> 0.59 s
    "distributed.worker.profile.enabled": False,
    # event-loop ticks (20 ms), system and memory monitors (0.5 s, 0.1 s) each take the GIL too: 0.59 -> 0.54 s
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
}


@contextlib.contextmanager
def _local_worker_config() -> Iterator[None]:
    """Dask's configuration while local workers are spawned: :data:`_LOCAL_WORKER_CONFIG`.

    The nannies copy the configuration when they are created and hand it to
    their worker processes, so the settings reach only the workers of this
    pool (and its scheduler), not the user's other Dask work.
    """
    import dask

    with dask.config.set(_LOCAL_WORKER_CONFIG):
        yield


def _connect(client_class, address: str):
    """A client of the scheduler at ``address``, or one :class:`InvalidArgumentError` line; never hangs.

    Every way a wrong address fails becomes the same error: no scheduler there
    (a timeout), no port (Dask's ValueError), a server that is not Dask — one
    that answers junk (read as an absurd frame length: a NumPy MemoryError) or
    one that accepts and never answers, e.g. the dashboard's HTTP port (the
    handshake's read timeout).  An address without a port is refused before
    any connection is tried.
    """
    import dask

    timeouts = {"distributed.comm.timeouts.connect": f"{CONNECT_TIMEOUT}s",
                "distributed.comm.timeouts.tcp": f"{CONNECT_TIMEOUT}s"}
    hint = "expected the address of a running Dask scheduler, e.g. tcp://host:8786; 8787 is its dashboard"
    if not re.fullmatch(r"([a-z][a-z0-9+.-]*://)?[^\s/:]+(:\d+)", address.strip()):
        raise InvalidArgumentError(f"--scheduler: {hint}, got {address!r}")
    outcome = {}

    def attempt():
        try:
            with dask.config.set(timeouts):
                outcome["client"] = client_class(address, set_as_default=False, timeout=CONNECT_TIMEOUT)
        except MemoryError as exc:
            outcome["detail"] = f"not a Dask scheduler ({_error_line(exc)})"
        except Exception as exc:  # noqa: BLE001 - whatever the address did, the user gets one line naming it
            outcome["detail"] = _error_line(exc)

    # a server that accepts and never answers can stall the handshake past every Dask timeout: wait in a thread
    worker = threading.Thread(target=attempt, name="riskdesign-connect", daemon=True)
    worker.start()
    worker.join(CONNECT_TIMEOUT + 5)
    if "client" in outcome:
        return outcome["client"]
    detail = outcome.get("detail", f"no Dask handshake within {CONNECT_TIMEOUT + 5} s")
    raise InvalidArgumentError(f"--scheduler: cannot connect to {address!r}: {detail} ({hint})")


def _error_line(exc: BaseException) -> str:
    return " ".join(f"{type(exc).__name__}: {exc}".split())[:500]


@contextlib.contextmanager
def _workers_ignore_sigint() -> Iterator[None]:
    """Processes started inside inherit an ignored SIGINT (kept across exec; Python leaves it ignored).

    Ctrl-C in a terminal reaches the whole process group: without this every
    local worker printed its own KeyboardInterrupt traceback while the client
    was already stopping them (the client handles Ctrl-C and closes the cluster).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


class _LostTaskFilter(logging.Filter):
    """Drops the local scheduler's "marked as failed because N workers died" error of riskdesign's tasks.

    The run names the unit and its error itself (one line when it fails, and in
    the summary); Dask's line repeats it raw, after the progress bar.
    """

    def filter(self, record: logging.LogRecord) -> bool:
        message = record.getMessage()
        return not (message.startswith("Task riskdesign-") and "workers died while trying to run it" in message)


def _quiet_lost_task_log() -> None:
    """Attach :class:`_LostTaskFilter` to the scheduler's logger of a local cluster (once)."""
    logger = logging.getLogger("distributed.scheduler")
    if not any(isinstance(f, _LostTaskFilter) for f in logger.filters):
        logger.addFilter(_LostTaskFilter())


class Pool:
    """Runs units of work for one run; a context manager that stops what it started.

    Examples
    --------
    >>> from riskdesign.app.execution import Pool
    >>> with Pool() as pool:
    ...     sorted(o.result for o in pool.map(abs, [-2, 1]))
    [1, 2]
    """

    def __init__(self, execution: Execution | None = None):
        self.execution = EMBEDDED if execution is None else execution
        self._cluster = None
        self._client = None
        self._distributed_units = 0  # units sent to workers so far (0: everything ran in-process)

    def __enter__(self) -> "Pool":
        if self.execution.scheduler is not None:
            self.client()  # an unreachable scheduler fails here, before the run writes anything
        return self

    def __exit__(self, *exc) -> bool:
        self.close()
        return False

    def close(self) -> None:
        """Disconnect from the scheduler; stop the local cluster if this pool started it."""
        client, cluster, self._client, self._cluster = self._client, self._cluster, None, None
        for thing in (client, cluster):
            if thing is not None:
                try:
                    thing.close()
                except Exception:  # pragma: no cover - shutting down: nothing left to save
                    pass

    def map(self, function: Callable[[Any], Any], arguments: Sequence) -> Iterator[Outcome]:
        """``function(argument)`` for every argument; yield an :class:`Outcome` as each one finishes.

        In-process the order is the submission order; on workers it is the
        order of completion.  An ``Exception`` of one unit becomes its
        outcome's ``error`` (the others keep running); Ctrl-C propagates.
        """
        arguments = list(arguments)
        if self.execution.embedded or (self.execution.workers is not None and len(arguments) <= 1
                                       and self._client is None):
            yield from self._serial(function, arguments)
            return
        yield from self._distributed(function, arguments)

    def placement(self) -> str:
        """Where this pool's units really ran, for ``run.json``: the execution, or why it stayed in-process.

        ``--workers N`` with at most one pending unit computes it in-process
        (no cluster start-up), and the record should say so.

        Examples
        --------
        >>> from riskdesign.app.execution import Execution, Pool
        >>> Pool().placement()
        'in-process'
        >>> Pool(Execution(workers=2)).placement()
        'in-process (2 local workers requested; at most one unit of work at a time: no cluster started)'
        """
        if self.execution.embedded or self._distributed_units:
            return self.execution.describe()
        return (f"in-process ({self.execution.describe()} requested; at most one unit of work at a time: "
                "no cluster started)")

    def map_in_order(self, function: Callable[[Any], Any], arguments: Sequence) -> list:
        """``[function(a) for a in arguments]`` on this pool (e.g. ``map_starts`` of :func:`riskdesign.optimize`).

        Raises
        ------
        TaskError
            If some calls raised (each named by its position and error).
        """
        outcomes = sorted(self.map(function, arguments))
        failed = {f"#{o.index}": o.error for o in outcomes if o.error is not None}
        if failed:
            from ..errors import TaskError

            listed = "; ".join(f"{k} ({v})" for k, v in failed.items())
            raise TaskError(f"{len(failed)} of {len(outcomes)} tasks failed: {listed}", failed)
        return [o.result for o in outcomes]

    @staticmethod
    def _serial(function, arguments) -> Iterator[Outcome]:
        for index, argument in enumerate(arguments):
            try:
                result = function(argument)
            except Exception as exc:  # noqa: BLE001 - reported with the unit's key; the others go on
                logging.getLogger("riskdesign").debug("unit %d failed:\n%s", index, traceback.format_exc())
                yield Outcome(index, None, _error_line(exc))
                continue
            yield Outcome(index, result, None)

    def client(self):
        """The Dask client (started on first use)."""
        if self._client is not None:
            return self._client
        from distributed import Client, LocalCluster

        if self.execution.scheduler is not None:
            self._client = _connect(Client, self.execution.scheduler)
        else:
            # one thread per worker: the units are single-threaded NumPy/XLA programs, and threads of one
            # worker would share its GIL; dashboard off (no port to allocate), quiet logs
            try:
                with _workers_ignore_sigint(), _local_worker_config():
                    self._cluster = LocalCluster(n_workers=self.execution.workers, threads_per_worker=1,
                                                 processes=True, dashboard_address=None, silence_logs=logging.ERROR,
                                                 scheduler_kwargs={"dashboard_address": ":0"})  # any HTTP port
            except (RuntimeError, OSError) as exc:
                raise InvalidArgumentError(
                    f"--workers: cannot start {self.execution.workers} local worker processes ({_error_line(exc)}); "
                    "a script that runs riskdesign on workers must guard its entry point with "
                    "if __name__ == '__main__': (the workers are spawned and import it again)") from None
            self._client = Client(self._cluster, set_as_default=False)
            _quiet_lost_task_log()
        return self._client

    def _worker_cpus(self) -> tuple:
        """The CPUs local workers are pinned to (one each), or () when they are not pinned.

        Only a cluster this pool started (``--workers N``) on a Linux machine
        with at least N usable CPUs; never workers of a ``--scheduler``.
        """
        if self._cluster is None or not hasattr(os, "sched_setaffinity"):
            return ()
        cpus = tuple(sorted(os.sched_getaffinity(0)))
        return cpus if len(cpus) >= self.execution.workers else ()

    def _distributed(self, function, arguments) -> Iterator[Outcome]:
        from distributed import as_completed

        client = self.client()
        self._distributed_units += len(arguments)
        run = secrets.token_hex(4)  # unique task keys: an existing cluster may still hold another run's
        cache = _active_cache()
        cpus = self._worker_cpus()
        futures = {}
        for index, argument in enumerate(arguments):
            future = client.submit(_on_worker, function, argument, cache, cpus, key=f"riskdesign-{run}-{index}",
                                   pure=False)
            futures[future] = index
        try:
            for future in as_completed(list(futures), loop=client.loop):
                index = futures.pop(future)
                if future.status == "error":  # the task itself failed (e.g. its worker died too often)
                    outcome = Outcome(index, None, _error_line(future.exception()))
                elif isinstance(result := future.result(), _UnitFailed):
                    outcome = Outcome(index, None, result.line)
                else:
                    for category, message in result.warnings:
                        warnings.warn(message, category, stacklevel=2)
                    outcome = Outcome(index, result.result, None)
                future.release()  # the result is the caller's now: free the worker's memory
                yield outcome
        finally:
            for future in futures:  # Ctrl-C or an error of the caller: cancel what has not finished
                future.cancel()
