"""pytest configuration for the whole run (tests/ and the doctests of riskdesign/).

Not part of the package (only ``riskdesign/`` is installed).
"""

from __future__ import annotations

import gc
import os
import shutil
import tempfile

import pytest

_CACHE_DIR = None


def pytest_configure(config):
    """A private persistent compilation cache for this run.

    The fixture below drops the in-memory executables after each file (memory);
    what a later file compiles again is then read back from disk in
    milliseconds instead of being recompiled.  The folder is new for every run
    and removed at the end, so no run sees another's compiled code.
    """
    global _CACHE_DIR
    import jax

    if jax.config.jax_compilation_cache_dir:  # the user chose one: leave it alone
        return
    _CACHE_DIR = tempfile.mkdtemp(prefix="riskdesign-test-jax-cache-")
    jax.config.update("jax_compilation_cache_dir", _CACHE_DIR)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.2)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


def pytest_unconfigure(config):
    if _CACHE_DIR is not None:
        shutil.rmtree(_CACHE_DIR, ignore_errors=True)


#: resident memory above which the compiled code is dropped after a test file (the suite must stay under 3 GB:
#: with the README's ``-n 2`` two pytest-xdist workers share that, so each keeps less; measured 3.05 GB in all)
RELEASE_ABOVE_BYTES = 1.0e9 if os.environ.get("PYTEST_XDIST_WORKER") else 1.8e9


def _resident_bytes() -> float:
    try:
        with open("/proc/self/statm") as handle:
            return int(handle.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):  # not Linux: no measurement, always release
        return float("inf")


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_code_after_each_file():
    """Drop JAX's compiled executables and matplotlib figures after a test file once memory is high.

    Each file compiles its own shapes; kept for the whole session they add up
    to about 5 GB of resident memory.  Dropping them after every file would
    recompile what later files share, so they are dropped only when the
    resident size passes ``RELEASE_ABOVE_BYTES`` (what is needed again is then
    read back from the run's persistent cache).
    """
    yield
    import matplotlib.pyplot as plt

    plt.close("all")
    if _resident_bytes() > RELEASE_ABOVE_BYTES:
        import riskdesign

        riskdesign.clear_caches()   # jax.clear_caches and riskdesign's ahead-of-time compiled programs
        gc.collect()
        _return_freed_memory()


def _return_freed_memory() -> None:
    """Give freed heap pages back to the OS (glibc keeps them otherwise, and the resident size stays high)."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):  # not glibc: nothing to do
        pass


@pytest.fixture(autouse=True)
def _no_test_leaves_a_sigint_handler():
    """Ctrl-C handling is tested with real signals: a handler left behind would swallow a later test's SIGINT."""
    import signal

    before = signal.getsignal(signal.SIGINT)
    yield
    after = signal.getsignal(signal.SIGINT)
    if after is not before:
        signal.signal(signal.SIGINT, before)
        pytest.fail(f"the test left SIGINT handler {after!r} installed (was {before!r})")
