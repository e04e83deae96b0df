r"""Output folders of ``riskdesign run`` and ``riskdesign reproduce``: one run per folder, never two.

A folder written by riskdesign holds the results of exactly one configuration:

``run.json``
    the run's *state*: format version, experiment kind, **config hash**
    (:func:`fingerprint` of the validated configuration and the contents of
    its input files), status (``running``, ``complete``, ``interrupted``,
    ``failed``), times, pid and host, and the summary once complete.
``.riskdesign.lock``
    present while a run writes into the folder (see :class:`FolderLock`).
``points/``
    the finished units of work of resumable kinds (frontier points, sweep
    values, study points, multistart solves, Monte Carlo path ranges), one
    JSON file per unit, written atomically (:func:`run_units`).

Rules (:func:`decide`), checked under the lock before anything is written:

* a new or empty folder: the run starts;
* a folder holding a riskdesign run: refused unless ``resume`` (the same
  config hash: finished units are reused, a complete run is not recomputed)
  or ``force`` (every file of the old run is removed first, so the folder
  never describes two designs);
* a non-empty folder that is not a riskdesign run folder (no ``run.json``
  and no ``config.resolved.json``): refused, even with ``force``, so that
  ``--force`` can never delete files riskdesign did not write.

Every OS error (full disk, read-only file system, permissions, a file where
a folder should be) becomes one :class:`~riskdesign.errors.OutputError`
line naming the path and the reason (:func:`os_error`).  Ctrl-C becomes
:class:`RunInterrupted` (a ``KeyboardInterrupt``) with the one line the CLI
prints, after the state is written as ``interrupted``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import hashlib
import json
import os
import pathlib
import re
import shutil
import signal
import socket
import sys
import threading
import time
import warnings
from typing import Any, Callable, Iterator, Sequence

from .._io import atomic_write_text, from_jsonable, read_record, to_jsonable, write_json
from ..errors import InvalidArgumentError, OutputError, RiskDesignWarning

try:  # POSIX advisory locks: the kernel releases them when the holder dies, even by SIGKILL
    import fcntl
except ImportError:  # pragma: no cover - Windows: lock files with a pid check instead
    fcntl = None

__all__ = ["STATE_FILE", "LOCK_FILE", "UNITS_DIR", "RunInterrupted", "FolderLock", "Unit", "out_path", "fingerprint",
           "file_digest", "os_error", "read_state", "decide", "clear_folder", "write_state", "completed_summary",
           "run_units", "count_units", "sigint_deferred", "remove_stale_temporaries", "Decision", "locked_folder",
           "new_state", "record", "RUN_FORMAT"]

STATE_FILE = "run.json"
LOCK_FILE = ".riskdesign.lock"
UNITS_DIR = "points"
LEGACY_MARKER = "config.resolved.json"  # folders written before run.json existed
RUN_FORMAT = 1
# temporary files of atomic writes (tempfile.mkstemp: ".<name>.<8 random chars><suffix>") left by a killed run
_STALE_TEMP = re.compile(r"^\..+\.[a-z0-9_]{8}\.(tmp|png)$")


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C during a run; ``str(exc)`` is the one line to print (what is kept, how to resume)."""


# ----------------------------------------------------------------------------- paths and errors
def out_path(out_dir, flag: str = "--out") -> pathlib.Path:
    """``out_dir`` as a path, or an error naming ``flag`` ("" and existing files are refused).

    Examples
    --------
    >>> out_path("")
    Traceback (most recent call last):
    ...
    riskdesign.errors.InvalidArgumentError: --out: expected a directory path, got ''
    """
    if out_dir is None or not str(out_dir).strip():  # Path("") would be the working directory
        raise InvalidArgumentError(f"{flag}: expected a directory path, got {'' if out_dir is None else str(out_dir)!r}")
    path = pathlib.Path(out_dir)
    if path.exists() and not path.is_dir():
        raise InvalidArgumentError(f"{flag}: expected a directory, got the existing file {str(path)!r}")
    return path


def os_error(exc: OSError, what: str) -> OutputError:
    """One-line :class:`OutputError`: ``"<what>: <path>: <reason>"`` (e.g. No space left on device).

    Examples
    --------
    >>> import errno
    >>> str(os_error(OSError(errno.ENOSPC, "No space left on device", "/r/a.json"), "--out /r"))
    '--out /r: cannot write /r/a.json: No space left on device'
    """
    reason = exc.strerror or (os.strerror(exc.errno) if exc.errno else str(exc) or type(exc).__name__)
    verb = "cannot read" if isinstance(exc, (FileNotFoundError, IsADirectoryError)) else "cannot write"
    where = f" {exc.filename}" if exc.filename else ""
    error = OutputError(f"{what}: {verb}{where}: {reason}")
    error.errno = exc.errno
    return error


# ----------------------------------------------------------------------------- fingerprints
def fingerprint(data: Any) -> str:
    """16 hex digits of SHA-256 over canonical JSON (sorted keys): the config hash.

    Examples
    --------
    >>> fingerprint({"a": 1, "b": [1.0, float("inf")]}) == fingerprint({"b": [1.0, float("inf")], "a": 1})
    True
    """
    text = json.dumps(to_jsonable(data), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def file_digest(path) -> str:
    """SHA-256 of a file's bytes (input files are part of the config hash)."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


# ----------------------------------------------------------------------------- the lock
def _holder_info() -> dict:
    return {"pid": os.getpid(), "host": socket.gethostname(),
            "since": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}


def _read_json(path: pathlib.Path):
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def _pid_alive(pid) -> bool:
    """True unless ``pid`` surely does not exist on this host (unknown counts as alive)."""
    if os.name != "posix" or not isinstance(pid, int) or pid <= 0:
        return True  # os.kill(pid, 0) would terminate the process on Windows
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # EPERM: alive, owned by someone else
        return True
    return True


class FolderLock:
    """Exclusive lock of an output folder: ``<folder>/.riskdesign.lock``.

    With ``fcntl`` (Linux, macOS) the lock is an ``flock`` on the file, held
    while the run lasts; the file records the holder's pid, host and start
    time.  A second run fails at once with :class:`OutputError` naming the
    holder.  **Stale locks**: the kernel drops an ``flock`` when its process
    dies (even by SIGKILL or a crash), so a lock file left behind by a dead
    run is simply taken over by the next run (:attr:`previous` then holds
    the dead holder's record).  Without ``fcntl`` the file is created
    exclusively and a file whose pid no longer exists on this host is taken
    over.  The file is removed when the lock is released.
    """

    def __init__(self, folder, flag: str = "--out"):
        self.folder = pathlib.Path(folder)
        self.path = self.folder / LOCK_FILE
        self.flag = flag
        self.previous = None
        self._fd = None

    def __enter__(self) -> "FolderLock":
        self.acquire()
        return self

    def __exit__(self, *exc) -> bool:
        self.release()
        return False

    def _busy(self, holder) -> OutputError:
        who = "another riskdesign run"
        if isinstance(holder, dict):
            who += f" (pid {holder.get('pid')} on {holder.get('host')}, since {holder.get('since')})"
        return OutputError(f"{self.flag} {self.folder}: in use by {who}; wait for it to finish, or choose another "
                           f"{self.flag}")

    def acquire(self) -> None:
        """Take the lock or raise :class:`OutputError` at once (never waits)."""
        try:
            if fcntl is not None:
                self._acquire_flock()
            else:  # pragma: no cover - non-POSIX
                self._acquire_exclusive_file()
        except OutputError:  # already one line naming the path
            raise
        except OSError as exc:
            raise os_error(exc, f"{self.flag} {self.folder}") from None

    def _acquire_flock(self) -> None:
        for _ in range(10):  # the holder may unlink its file between our open() and flock(): retry
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                raise self._busy(_read_json(self.path)) from None
            except OSError as exc:
                os.close(fd)
                if exc.errno in (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS):  # no locks on this file system
                    self._acquire_exclusive_file()
                    return
                raise
            if self._same_file(fd):
                self._take(fd)
                return
            os.close(fd)
        raise OutputError(f"{self.flag} {self.folder}: cannot take the lock {self.path} (it keeps changing)")

    def _same_file(self, fd) -> bool:
        try:
            return os.fstat(fd).st_ino == os.stat(self.path).st_ino
        except FileNotFoundError:
            return False

    def _take(self, fd) -> None:
        """Record the dead previous holder (if any), then write ours."""
        self._fd = fd
        old = os.read(fd, 4096)
        try:
            self.previous = json.loads(old.decode("utf-8")) if old else None
        except ValueError:
            self.previous = {"unreadable": True}
        os.lseek(fd, 0, os.SEEK_SET)
        os.ftruncate(fd, 0)
        os.write(fd, json.dumps(_holder_info()).encode("utf-8"))
        os.fsync(fd)

    def _acquire_exclusive_file(self) -> None:
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
            except FileExistsError:
                holder = _read_json(self.path)
                stale = (isinstance(holder, dict) and holder.get("host") == socket.gethostname()
                         and not _pid_alive(holder.get("pid")))
                if not stale:
                    raise self._busy(holder) from None
                self.previous = holder
                self.path.unlink(missing_ok=True)
                continue
            self._fd = -1
            os.write(fd, json.dumps(_holder_info()).encode("utf-8"))
            os.close(fd)
            return
        raise self._busy(_read_json(self.path))

    def release(self) -> None:
        """Remove the lock file and drop the lock (errors ignored: the kernel drops it at exit anyway)."""
        if self._fd is None:
            return
        with contextlib.suppress(OSError):
            self.path.unlink()
        if self._fd >= 0:
            with contextlib.suppress(OSError):
                os.close(self._fd)
        self._fd = None


# ----------------------------------------------------------------------------- state
def read_state(folder) -> dict | None:
    """The folder's ``run.json`` (None if absent; ``{"status": "unreadable"}`` if corrupt)."""
    path = pathlib.Path(folder) / STATE_FILE
    if not path.exists():
        return None
    data = _read_json(path)
    if not isinstance(data, dict) or "config_hash" not in data:
        return {"status": "unreadable"}
    return data


def write_state(folder, state: dict) -> None:
    """Write ``run.json`` atomically."""
    write_json(pathlib.Path(folder) / STATE_FILE, state)


def _entries(folder: pathlib.Path) -> list:
    return [entry for entry in folder.iterdir() if entry.name != LOCK_FILE]


@dataclasses.dataclass(frozen=True)
class Decision:
    """What to do with an output folder: ``action`` is ``fresh``, ``resume`` or ``complete``."""

    action: str
    state: dict | None = None


def decide(folder, *, digest: str, experiment: str, resume: bool, force: bool, flag: str = "--out") -> Decision:
    """Apply the folder rules of the module docstring (call it while holding the lock).

    Raises
    ------
    OutputError
        The folder holds another run (without ``force``), a different config
        (with ``resume``), or files riskdesign did not write.
    """
    folder = pathlib.Path(folder)
    entries = _entries(folder)
    if not entries:
        return Decision("fresh")
    state = read_state(folder)
    if state is None and not (folder / LEGACY_MARKER).exists():
        raise OutputError(f"{flag} {folder}: not empty and not a riskdesign output folder (no {STATE_FILE}); choose "
                          f"a new or empty folder ({flag} never deletes files riskdesign did not write)")
    if force:
        clear_folder(folder, flag=flag)
        return Decision("fresh")
    if state is None or state.get("status") == "unreadable":
        raise OutputError(f"{flag} {folder}: holds results of a riskdesign run whose config cannot be identified "
                          f"({STATE_FILE} missing or corrupt); use --force to replace them, or another {flag}")
    if state.get("status") == "running":  # we hold the lock, so the run that wrote this has died
        state = {**state, "status": "interrupted"}
    same = state.get("config_hash") == digest and state.get("experiment") == experiment
    status = state.get("status")
    if resume and same:
        return Decision("complete" if status == "complete" else "resume", state)
    if resume:
        raise OutputError(f"--resume: {folder} holds a run of a different config ({state.get('experiment')}, config "
                          f"hash {state.get('config_hash')}; this config: {experiment}, {digest}); rerun its own "
                          f"config, use --force to replace it, or another {flag}")
    which = "this same config" if same else f"another config ({state.get('experiment')}, hash {state.get('config_hash')})"
    hint = "use --resume to reuse its finished work, --force to start over" if same else "use --force to replace them"
    raise OutputError(f"{flag} {folder}: holds the results of {which}, status {status}; {hint}, or choose another "
                      f"{flag}")


def clear_folder(folder, *, flag: str = "--out") -> None:
    """Remove every entry of a riskdesign output folder except the lock (``--force``)."""
    folder = pathlib.Path(folder)
    try:
        for entry in _entries(folder):
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry)
            else:
                entry.unlink()
    except OSError as exc:
        raise os_error(exc, f"--force: cannot remove the previous results in {flag} {folder}") from None


def remove_stale_temporaries(folder) -> int:
    """Delete temporary files of atomic writes that a killed run left behind; return how many."""
    count = 0
    for path in pathlib.Path(folder).rglob(".*"):
        if path.is_file() and _STALE_TEMP.match(path.name):
            with contextlib.suppress(OSError):
                path.unlink()
                count += 1
    return count


def completed_summary(folder, digest: str) -> dict | None:
    """The stored summary if ``folder`` holds a *complete* run of the config with hash ``digest``, else None."""
    state = read_state(folder)
    if state is None:
        return None
    if state.get("status") == "unreadable":
        warnings.warn(f"{pathlib.Path(folder) / STATE_FILE} is corrupt; recomputing that run", RiskDesignWarning,
                      stacklevel=2)
        return None
    if state.get("config_hash") != digest or state.get("status") != "complete":
        return None
    return state.get("summary") or {}


def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


@contextlib.contextmanager
def locked_folder(folder, *, digest: str, experiment: str, resume: bool, force: bool,
                  flag: str = "--out") -> Iterator[Decision]:
    """Create ``folder``, hold its lock, apply :func:`decide`; yield the :class:`Decision`.

    Stale temporary files of a killed run are removed unless the run is complete.
    """
    folder = pathlib.Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise os_error(exc, f"{flag} {folder}") from None
    with FolderLock(folder, flag):
        try:
            decision = decide(folder, digest=digest, experiment=experiment, resume=resume, force=force, flag=flag)
            if decision.action != "complete":
                remove_stale_temporaries(folder)
        except OutputError:  # already one line naming the path
            raise
        except OSError as exc:
            raise os_error(exc, f"{flag} {folder}") from exc
        yield decision


def new_state(experiment: str, digest: str, decision: Decision) -> dict:
    """The ``run.json`` of a run that starts now (status ``running``)."""
    from .. import __version__

    return {"format": RUN_FORMAT, "experiment": experiment, "config_hash": digest, "status": "running",
            "started_utc": _now(), "pid": os.getpid(), "host": socket.gethostname(),
            "riskdesign_version": __version__, "resumed": decision.action == "resume",
            "previous_status": (decision.state or {}).get("status")}


def _finish(folder, state, status, **fields) -> None:
    """Best-effort final state of an interrupted or failed run (never masks the original error)."""
    with sigint_deferred():
        try:
            write_state(folder, {**state, "status": status, **fields, "finished_utc": _now()})
        except OSError:
            pass  # e.g. the disk is full: the state stays "running", which the next run reads as interrupted


def record(folder, state: dict, work: Callable[[], dict], interrupted: Callable[[BaseException], str], *,
           flag: str = "--out", placement: Callable[[], str] | None = None) -> dict:
    """``work()`` with its outcome in ``run.json``: complete (with the summary), interrupted or failed.

    ``placement()`` (e.g. :meth:`riskdesign.app.execution.Pool.placement`)
    replaces ``state["execution"]`` (what was asked) by where the work really
    ran, once it has run.

    Raises
    ------
    RunInterrupted
        On Ctrl-C, with the line ``interrupted(exc)``.
    OutputError
        For an OS error of the work (a full disk ...): one line naming the file.
    """
    folder = pathlib.Path(folder)
    start, cpu = time.perf_counter(), time.process_time()
    try:
        try:
            summary = work()
        finally:
            if placement is not None:
                state = {**state, "execution": placement()}
    except KeyboardInterrupt as exc:
        message = interrupted(exc)
        _finish(folder, state, "interrupted", message=message)
        raise RunInterrupted(message) from None
    except OSError as exc:
        error = exc if isinstance(exc, OutputError) else os_error(exc, f"{flag} {folder}")
        _finish(folder, state, "failed", error=str(error))
        if error is exc:
            raise
        raise error from exc
    except BaseException as exc:
        extra = {"failed_units": exc.failed} if isinstance(getattr(exc, "failed", None), dict) else {}
        _finish(folder, state, "failed", error=f"{type(exc).__name__}: {exc}"[:2000], **extra)
        raise
    try:
        write_state(folder, {**state, "status": "complete", "summary": summary, "finished_utc": _now(),
                             "wall_seconds": round(time.perf_counter() - start, 3),
                             "cpu_seconds": round(time.process_time() - cpu, 3)})
    except OutputError:  # already one line naming the path
        raise
    except OSError as exc:
        raise os_error(exc, f"{flag} {folder}") from exc
    return summary


# ----------------------------------------------------------------------------- interrupts
@contextlib.contextmanager
def sigint_deferred() -> Iterator[None]:
    """While the state of an interrupted or failed run is written, a further Ctrl-C waits (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pressed = []
    previous = signal.signal(signal.SIGINT, lambda *_: pressed.append(True))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if pressed:
        raise KeyboardInterrupt


# ----------------------------------------------------------------------------- units of work
@dataclasses.dataclass(frozen=True)
class Unit:
    """One independent unit of work: its output file name (in ``points/``), its key, its argument and a label.

    ``label`` (e.g. ``"n=10 tau=0.1 family=path"``) names the unit in failure messages.
    """

    name: str
    key: str
    argument: Any
    label: str = ""


def _decoded(value):
    if isinstance(value, dict):
        return {k: _decoded(v) for k, v in value.items()}
    return from_jsonable(value)


def run_units(folder, units: Sequence[Unit], work: Callable[[Any], dict], *, progress=None, pool=None,
              what: str = "units") -> list:
    """Results of every unit: read back when ``points/<name>.json`` holds it, else ``work(argument)``.

    The pending units go to ``pool`` (a :class:`riskdesign.app.execution.Pool`;
    default: in this process, in order).  Each result is written atomically
    as soon as it arrives (key and result), so an interrupted or killed run
    loses at most the units in flight and a rerun with ``--resume`` computes
    only the others.  A corrupt or partial file is recomputed with a
    :class:`~riskdesign.errors.RiskDesignWarning`.  ``progress`` (a tqdm bar)
    is advanced per unit.

    Raises
    ------
    TaskError
        After every other unit finished, if some units raised: names each
        failed unit and its error; the finished ones are kept.
    """
    from .execution import Pool

    directory = pathlib.Path(folder) / UNITS_DIR
    results: list = [None] * len(units)
    pending = []
    for index, unit in enumerate(units):
        stored = read_record(directory / f"{unit.name}.json", unit.key, lambda data: _decoded(data["result"]))
        if stored is None:
            pending.append(index)
        else:
            results[index] = stored
            if progress is not None:
                progress.update(1)
    failed = {}
    with contextlib.ExitStack() as stack:
        pool = pool if pool is not None else stack.enter_context(Pool())
        for outcome in pool.map(work, [units[i].argument for i in pending]):
            unit = units[pending[outcome.index]]
            if outcome.error is not None:
                name = f"{unit.name} [{unit.label}]" if unit.label else unit.name
                failed[name] = outcome.error
                _report_failure(progress, f"riskdesign: {what}: {name} failed ({outcome.error}); the others go on")
            else:
                atomic_write_text(directory / f"{unit.name}.json",
                                  json.dumps(to_jsonable({"key": unit.key, "result": outcome.result})))
                results[pending[outcome.index]] = outcome.result
            if progress is not None:
                progress.update(1)
    if failed:
        raise _failures(folder, failed, len(units), what)
    return results


def unit_map(folder, prefix: str, key: str, *, pool=None, progress=None, what: str = "units",
             label_of: Callable[[Any], str] | None = None) -> Callable[[Callable, Sequence], list]:
    """A ``map(function, arguments)`` that runs each call as a unit of work of :func:`run_units`.

    For callers that take a mapping function, such as
    :func:`riskdesign.optimize`'s ``map_starts``: call ``i`` becomes the unit
    ``points/<prefix>_<i>.json`` whose key is ``key`` with the call's index
    and argument, so each finished call is kept as soon as it returns and a
    rerun with ``--resume`` computes only the others.  ``function`` must
    return JSON-safe values (:func:`riskdesign._io.to_jsonable`): a call read
    back from its file returns lists for arrays.

    Examples
    --------
    >>> import tempfile
    >>> folder = tempfile.mkdtemp()
    >>> square = unit_map(folder, "sq", "demo")
    >>> square(lambda x: x * x, [1, 2, 3])
    [1, 4, 9]
    >>> sorted(p.name for p in (pathlib.Path(folder) / UNITS_DIR).iterdir())
    ['sq_000.json', 'sq_001.json', 'sq_002.json']
    """
    def mapped(function: Callable, arguments: Sequence) -> list:
        units = [Unit(f"{prefix}_{i:03d}", fingerprint({"key": key, "index": i, "argument": argument}), argument,
                      label_of(argument) if label_of is not None else "")
                 for i, argument in enumerate(arguments)]
        return run_units(folder, units, function, progress=progress, pool=pool, what=what)

    return mapped


def _report_failure(progress, line: str) -> None:
    """One line on stderr as soon as a unit fails (above the progress bar, which stays intact)."""
    if progress is not None and hasattr(progress, "write"):
        progress.write(line, file=sys.stderr)
    else:
        print(line, file=sys.stderr, flush=True)


def _failures(folder, failed: dict, total: int, what: str):
    from ..errors import TaskError

    listed = "; ".join(f"{name} ({error})" for name, error in sorted(failed.items())[:5])
    more = f"; and {len(failed) - 5} more" if len(failed) > 5 else ""
    kept = total - len(failed)
    return TaskError(f"{len(failed)} of {total} {what} failed: {listed}{more}. The {kept} finished are kept in "
                     f"{pathlib.Path(folder) / UNITS_DIR}: after a fault outside the config (a lost worker, a full "
                     f"disk) rerun with --resume to compute only the failed ones; a changed config is a new run "
                     f"(another --out, or --force) (failed units also in {STATE_FILE})", failed)


def count_units(folder, pattern: str) -> int:
    """Finished (readable) unit files ``points/<pattern>`` of a folder."""
    count = 0
    for path in (pathlib.Path(folder) / UNITS_DIR).glob(pattern):
        if isinstance(_read_json(path), dict):
            count += 1
    return count
