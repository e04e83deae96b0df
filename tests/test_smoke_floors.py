"""Smoke test of every layer, for the oldest supported dependency versions.

``.ci/run``'s floors job installs ``constraints/floors.txt`` (the floors of
pyproject.toml, pinned exactly) in a fresh venv and runs this file only; it
also runs in the default suite.  Each check touches the feature that sets a
floor (bare ``register_dataclass`` pytrees: jax 0.4.36; ``qmc.Sobol(rng=)``:
scipy 1.15) and compares with something independent: the committed mpmath
references of f, the tau -> 0 closed form 1/(2 lambda^2 beta), central finite
differences, the Boole-Frechet bounds, the paper's hard limit sigma* and scipy's
SLSQP (the interior-point solver on a restricted mask).
"""

from __future__ import annotations

import csv
import pathlib

import jax
import numpy as np
import pytest

import riskdesign as rd

DATA = pathlib.Path(__file__).resolve().parent / "data"


def _shared_references(k=12):
    rows = [r for r in csv.reader(line for line in open(DATA / "f_reference_shared.csv") if not line.startswith("#"))]
    header, body = rows[0], rows[1:]
    table = [dict(zip(header, map(float, r))) for r in body]
    return [r for r in table if r["margin_s1"] >= 1e-2][:k]


def test_f_matches_mpmath_references():
    rows = _shared_references()
    got = np.asarray(rd.f(np.array([r["s1"] for r in rows]), np.array([r["s2"] for r in rows])))
    want = np.array([r["f"] for r in rows])
    assert np.max(np.abs(got / want - 1)) < 1e-10
    assert float(rd.f(1.6, 0.2)) == np.inf


def test_typed_objects_are_pytrees():
    leaves = jax.tree_util.tree_leaves(rd.Platoon(g=1.5, tau=0.1, d=0.5))
    assert [float(x) for x in leaves] == [1.5, 0.1, 0.5]


def test_sigma_tends_to_the_delay_free_closed_form_and_has_the_right_gradient():
    # complete graph K_n with weight k: every nonzero eigenvalue is n k; at tau -> 0 each mode variance is
    # g^2/(2 lambda^2 beta) and sigma_i^2 = 2/n * sum over the n - 1 modes ... = g^2 / (n k^2 n beta)
    n, k, g, beta = 5, 0.8, 1.2, 2.0
    w = rd.topologies.complete(n, k)
    s = np.asarray(rd.sigma(w, g=g, tau=1e-7, beta=beta))
    assert s == pytest.approx(np.full(n - 1, g / (n * k * np.sqrt(beta))), rel=1e-5)

    def top(b):
        return rd.sigma(w, g=g, tau=0.1, beta=b)[0]

    h = 1e-5
    fd = (float(top(beta + h)) - float(top(beta - h))) / (2 * h)
    assert float(jax.grad(top)(beta)) == pytest.approx(fd, rel=1e-6)


def test_joint_risk_lies_in_the_boole_frechet_bounds():
    w = rd.topologies.path(5, 1.0)
    cov = np.asarray(rd.gap_covariance(w, g=1.0, tau=0.1, beta=1.0))
    kw = dict(eps=0.05, event="collision", kind="union", d=1.0, c=1.0)
    bounds = rd.joint_risk_bounds(np.sqrt(np.diag(cov)), **kw)
    exact = rd.joint_risk(cov, seed=0, **kw)   # Genz on scrambled Sobol' points (scipy >= 1.15: qmc.Sobol(rng=))
    assert bounds.lower - 1e-9 <= exact.value <= bounds.upper + 1e-9


def test_optimize_reaches_the_hard_limit_with_all_pairs():
    n, platoon = 4, rd.Platoon(g=1.5, tau=0.1, d=0.5)
    res = rd.optimize(rd.topologies.complete(n, 0.5), platoon, beta0=2.0,
                      options=rd.DesignOptions(progress=False))
    assert res.converged
    assert float(np.max(res.sigma)) == pytest.approx(float(rd.sigma_star(1.5, 0.1)), rel=1e-8)


def test_the_interior_point_solver_reaches_slsqp_on_a_path_mask():
    """A restricted mask runs the interior-point solver itself (all pairs is certified without a solve):
    n = 6 path, max σ against scipy SLSQP on the epigraph with finite differences (tests/design_reference.py)."""
    from design_reference import slsqp_max_sigma

    n, platoon = 6, rd.Platoon(g=1.5, tau=0.1, d=0.5)
    mask = np.asarray(rd.topologies.communication_range(n, 1), dtype=float)
    res = rd.optimize(0.5 * mask, platoon, beta0=2.0, allowed=mask, options=rd.DesignOptions(progress=False))
    ref = slsqp_max_sigma(mask, platoon, np.full(n - 1, 0.5), 2.0)
    assert res.converged and res.n_iter > 0 and ref[3].success
    assert float(np.max(res.sigma)) == pytest.approx(ref[0], rel=1e-6)


def test_local_workers_run_units():
    """The oldest supported Dask (distributed 2024.8): a LocalCluster maps units like the in-process default."""
    pytest.importorskip("distributed")
    from riskdesign.app.execution import Execution, Pool

    with Pool(Execution(workers=2)) as pool:
        outcomes = sorted(pool.map(abs, [-3, -1, 2]))
    assert [(o.index, o.result, o.error) for o in outcomes] == [(0, 3, None), (1, 1, None), (2, 2, None)]
