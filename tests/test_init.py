"""Package-level behaviour: public names, float64 enforcement, error hierarchy."""

import jax
import jax.numpy as jnp
import pytest

import riskdesign as rd
from riskdesign import errors


def test_every_public_name_resolves():
    for name in rd.__all__:
        assert getattr(rd, name) is not None, name


def test_unknown_attribute_raises():
    with pytest.raises(AttributeError, match="has no attribute 'nope'"):
        rd.nope  # noqa: B018


def test_float64_even_if_user_disables_x64(monkeypatch):
    monkeypatch.setattr(rd._config, "_warned", False)
    jax.config.update("jax_enable_x64", False)
    try:
        with pytest.warns(RuntimeWarning, match="re-enabled jax_enable_x64"):
            value = rd.f(1.0, 0.3)
        assert value.dtype == jnp.float64
        assert jax.config.jax_enable_x64
    finally:
        jax.config.update("jax_enable_x64", True)


def test_float32_inputs_are_promoted():
    value = rd.f(jnp.float32(1.0), jnp.float32(0.3))
    assert value.dtype == jnp.float64


@pytest.mark.parametrize(
    "cls, base",
    [
        (errors.InvalidArgumentError, ValueError),
        (errors.InvalidTypeError, TypeError),
        (errors.InvalidGraphError, ValueError),
        (errors.UnstableError, ValueError),
        (errors.ConfigError, ValueError),
        (errors.DivergenceError, ValueError),
    ],
)
def test_error_hierarchy(cls, base):
    assert issubclass(cls, errors.RiskDesignError)
    assert issubclass(cls, base)


def _blas_threads_after_import(**env):
    import json
    import os
    import subprocess
    import sys

    code = ("import json, threadpoolctl, riskdesign; "
            "print(json.dumps(sorted({i['num_threads'] for i in threadpoolctl.threadpool_info() "
            "if i['user_api'] == 'blas'})))")
    clean = {k: v for k, v in os.environ.items()
             if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "RISKDESIGN_BLAS_THREADS")}
    out = subprocess.run([sys.executable, "-c", code], env={**clean, **env}, capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_import_limits_blas_to_one_thread_unless_the_user_chose():
    """riskdesign._config: one BLAS thread by default (busy cores make OpenBLAS's threads 100x slower)."""
    assert _blas_threads_after_import() == [1]
    assert _blas_threads_after_import(RISKDESIGN_BLAS_THREADS="2") == [2]
    assert _blas_threads_after_import(OPENBLAS_NUM_THREADS="2") == [2]  # the user's own setting is kept


def test_bad_blas_thread_setting_warns_and_uses_one():
    import pytest

    from riskdesign._config import blas_threads_setting

    with pytest.warns(RuntimeWarning, match=r"RISKDESIGN_BLAS_THREADS: expected an integer >= 1 or 'default', "
                                            r"got 'many'; using 1"):
        assert blas_threads_setting({"RISKDESIGN_BLAS_THREADS": "many"}) == 1
