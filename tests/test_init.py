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
