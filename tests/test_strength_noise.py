"""Strength tests of riskdesign.simulation._noise (issue 16: mutation testing).

Independent references: a pure-Python Philox4x32-R written here from its
definition (Salmon, Moraes, Dror & Shaw, SC'11: the S-box of two 32x32->64
multiplications, the Weyl key schedule), itself checked against the published
Random123 known-answer vectors; the Box--Muller transform computed in NumPy
(log, sqrt, cos, sin of NumPy/libm) on the same words; scipy.stats for the
Gaussian law.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.stats

import riskdesign  # noqa: F401  (float64)
from riskdesign.simulation import _noise

MASK = 0xFFFFFFFF
M0, M1 = 0xD2511F53, 0xCD9E8D57        # Salmon et al. 2011, Table 1 / Random123 philox.h
W0, W1 = 0x9E3779B9, 0xBB67AE85        # golden ratio and sqrt(3) - 1 Weyl increments


def philox_reference(counter, key, rounds=10):
    """Philox4x32-R of Random123 in plain Python integers (round keys k, k + W, ..., k + (R-1) W)."""
    c0, c1, c2, c3 = (int(c) & MASK for c in counter)
    k0, k1 = (int(k) & MASK for k in key)
    for _ in range(rounds):
        p0, p1 = M0 * c0, M1 * c2
        c0, c1, c2, c3 = ((p1 >> 32) ^ c1 ^ k0) & MASK, p1 & MASK, ((p0 >> 32) ^ c3 ^ k1) & MASK, p0 & MASK
        k0, k1 = (k0 + W0) & MASK, (k1 + W1) & MASK
    return [c0, c1, c2, c3]


KATS = [  # Random123 tests/kat_vectors, "philox4x32 10"
    ([0, 0, 0, 0], [0, 0], [0x6627E8D5, 0xE169C58D, 0xBC57AC4C, 0x9B00DBD8]),
    ([MASK] * 4, [MASK] * 2, [0x408F276D, 0x41C83B0E, 0xA20BC7C6, 0x6D5451FD]),
    ([0x243F6A88, 0x85A308D3, 0x13198A2E, 0x03707344], [0xA4093822, 0x299F31D0],
     [0xD16CFE09, 0x94FDCCEB, 0x5001E420, 0x24126EA1]),
]


def box_muller_reference(words):
    """(r cos theta, r sin theta) in NumPy from 4 uint32 words as documented in _noise's module docstring."""
    w = [np.asarray(x, dtype=np.uint64) for x in words]
    angle = (w[0] << np.uint64(32)) | w[1]
    radius = (w[2] << np.uint64(32)) | w[3]
    u = ((radius >> np.uint64(11)) + np.uint64(1)).astype(np.float64) * 2.0**-53
    r = np.sqrt(-2.0 * np.log(u))
    q = (angle >> np.uint64(62)).astype(np.float64)
    offset = ((angle >> np.uint64(11)) & np.uint64((1 << 51) - 1)).astype(np.float64) + 0.5
    theta = q * (math.pi / 2) + (offset * 2.0**-51 * (math.pi / 2) - math.pi / 4)
    return r * np.cos(theta), r * np.sin(theta)


def test_reference_philox_reproduces_the_published_vectors():
    """The pure-Python Philox written here against Random123's known-answer vectors."""
    for counter, key, expected in KATS:
        assert philox_reference(counter, key) == expected


def test_philox_equals_the_reference_on_random_counters_keys_and_round_counts():
    """philox4x32 against the pure-Python definition on 64 random (counter, key) and R = 1, 7, 10, 13."""
    rng = np.random.default_rng(11)
    counters = rng.integers(0, 2**32, size=(64, 4), dtype=np.uint64).astype(np.uint32)
    keys = rng.integers(0, 2**32, size=(64, 2), dtype=np.uint64).astype(np.uint32)
    counters[0], keys[0] = MASK, MASK                        # every carry of the key schedule
    for rounds in (1, 7, 10, 13):
        got = np.stack([np.asarray(w) for w in _noise.philox4x32(
            [jnp.asarray(counters[:, i]) for i in range(4)], [jnp.asarray(keys[:, i]) for i in range(2)], rounds)])
        ref = np.array([philox_reference(c, k, rounds) for c, k in zip(counters, keys)]).T
        np.testing.assert_array_equal(got, ref, err_msg=f"rounds={rounds}")
    assert _noise._PHILOX_ROUNDS == 10


def test_normal_pair_is_box_muller_of_its_four_words():
    """normal_pair against NumPy's Box-Muller on the same words (each value to a few ulp of the radius)."""
    rng = np.random.default_rng(5)
    words = rng.integers(0, 2**32, size=(4, 50_000), dtype=np.uint64).astype(np.uint32)
    # u = 1 (radius 0), u = 2^-53 (the largest radius), u = 1/2; the four quadrants at phi near +-pi/4
    words[:, 0] = [0, 0, MASK, MASK]
    words[:, 1] = [0, 0, 0, 0]
    words[:, 2] = [MASK, MASK, 2**31, 0]
    words[:, 3] = [1 << 30, 1 << 31, 0, 2**31]
    for q in range(4):
        words[0, 10 + q], words[1, 10 + q] = (q << 30) | 0x3FFFFFFF, MASK
        words[0, 20 + q], words[1, 20 + q] = q << 30, 0
    z0, z1 = (np.asarray(a) for a in jax.jit(_noise.normal_pair)([jnp.asarray(w) for w in words]))
    r0, r1 = box_muller_reference(words)
    radius = np.hypot(r0, r1)
    assert np.max(np.abs(z0 - r0) / np.maximum(radius, 1e-300)) < 4e-15
    assert np.max(np.abs(z1 - r1) / np.maximum(radius, 1e-300)) < 4e-15
    np.testing.assert_allclose(np.hypot(z0, z1), radius, rtol=1e-15, atol=0)


def test_pair_normals_use_the_documented_counter_and_key():
    """pair_normals' counter (pair, vehicle, step mod 2^32, step div 2^32) through the reference Philox."""
    key = _noise.noise_key(2024)
    shape = (3, 4)
    draw = jax.jit(_noise.pair_normals, static_argnums=2)
    for step, first_pair in ((0, 0), (5, 7), (2**32 + 3, 2), (2**33 - 1, 0)):
        re, im = (np.asarray(a) for a in draw(jnp.asarray(key), jnp.asarray(step, jnp.uint64), shape,
                                              jnp.asarray(first_pair, jnp.uint32)))
        for i in range(shape[0]):
            for j in range(shape[1]):
                counter = [first_pair + j, i, step & MASK, step >> 32]
                words = [np.uint32(w) for w in philox_reference(counter, key)]
                r0, r1 = box_muller_reference(words)
                assert abs(re[i, j] - r0) < 4e-15 * max(1.0, abs(r0)) and abs(im[i, j] - r1) < 4e-15 * max(1.0, abs(r1))


def test_noise_key_is_two_words_of_seed_sequence():
    """noise_key is the first two uint32 words of NumPy's SeedSequence pool (its documented definition)."""
    for seed in (0, 1, 12345, 2**64 + 5):
        got = _noise.noise_key(seed)
        assert got.dtype == np.uint32 and got.shape == (2,)
        np.testing.assert_array_equal(got, np.random.SeedSequence(seed).generate_state(4, dtype=np.uint32)[:2])


def test_radius_series_against_numpy_log_on_every_exponent_and_mantissa_edge():
    """_radius against sqrt(-2 log u) in NumPy for u = (N+1) 2^-53 on each binade and at m = sqrt 2 on both sides."""
    n = []
    for e in range(0, 53):
        base = 1 << e                                   # N + 1 = 2^e (m = 1), and mantissas near sqrt 2 and 2
        for m in (1.0, math.sqrt(2.0) * (1 - 2**-52), math.sqrt(2.0) * (1 + 2**-52), 1.5, 2.0 - 2**-52):
            v = int(round(base * m)) - 1
            if 0 <= v < 2**53:
                n.append(v)
    n = np.array(sorted(set(n)), dtype=np.uint64)
    words = n << np.uint64(11) | np.uint64(0x7FF)          # the low 11 bits are not used
    got = np.asarray(jax.jit(_noise._radius)(jnp.asarray(words)))
    u = (n + np.uint64(1)).astype(np.float64) * 2.0**-53
    ref = np.sqrt(-2.0 * np.log(u))
    ok = ref > 0
    assert np.max(np.abs(got[ok] - ref[ok]) / ref[ok]) < 4e-16
    assert np.all(got[~ok] == 0.0)


def test_unit_circle_is_on_the_circle_and_uniform_in_angle():
    """cos^2 + sin^2 = 1 to rounding, and theta = atan2 uniform on (-pi, pi] (scipy KS) for random words."""
    rng = np.random.default_rng(9)
    words = rng.integers(0, 2**64, size=100_000, dtype=np.uint64)
    c, s = (np.asarray(a) for a in jax.jit(_noise._unit_circle)(jnp.asarray(words)))
    assert np.max(np.abs(c * c + s * s - 1.0)) < 5e-16
    theta = np.arctan2(s, c)
    assert scipy.stats.kstest(theta, scipy.stats.uniform(loc=-math.pi, scale=2 * math.pi).cdf).pvalue > 1e-3


@pytest.mark.parametrize("seed", [3, 77])
def test_pair_normals_are_standard_normal_at_fixed_seeds(seed):
    """Both outputs of 20 steps x 8 vehicles x 500 pairs: scipy KS, mean, variance, independence of re and im."""
    key = jnp.asarray(_noise.noise_key(seed))
    draw = jax.jit(jax.vmap(lambda k: _noise.pair_normals(key, k, (8, 500), 11)))
    re, im = (np.asarray(a).ravel() for a in draw(jnp.arange(20)))
    for z in (re, im):
        assert scipy.stats.kstest(z, "norm").pvalue > 1e-3
        assert abs(z.mean()) < 5 / math.sqrt(z.size) and abs(z.var() - 1) < 5 * math.sqrt(2 / z.size)
    assert abs(np.mean(re * im)) * math.sqrt(re.size) < 5
