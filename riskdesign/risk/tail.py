r"""Tail risk of the gap shortfall: VaR, AVaR (CVaR) and EVaR, and cascading collisions.

**Loss.**  For a pair with gap :math:`y_i \sim \mathcal N(d, \sigma_i^2)` the
collision loss is the *shortfall* :math:`X = d - y_i` (metres the gap has
closed below its target) and the detachment loss the *excess*
:math:`X = y_i - d`.  Both are :math:`\mathcal N(0, \sigma_i^2)`, so in metres
the measures below do not depend on the event.  At level
:math:`\varepsilon \in (0, 1)` (the tail probability, as in the paper):

=====================  ==========================================  ==================================
measure                definition                                  Gaussian closed form
=====================  ==========================================  ==================================
VaR                    :math:`\inf\{t: P(X > t) \le \varepsilon\}`  :math:`\sigma z`, :math:`z = \Phi^{-1}(1-\varepsilon) = \sqrt2\kappa_\varepsilon`
AVaR (CVaR)            :math:`\inf_t\{t + E[(X-t)_+]/\varepsilon\}`  :math:`\sigma\varphi(z)/\varepsilon`
EVaR                   :math:`\inf_{\theta>0}\theta^{-1}\log(E[e^{\theta X}]/\varepsilon)`  :math:`\sigma\sqrt{-2\log\varepsilon}`
=====================  ==========================================  ==================================

AVaR is Rockafellar & Uryasev's (J. Risk 2(3), 2000) minimisation formula
(= :math:`E[X \mid X \ge \mathrm{VaR}]` for continuous X); EVaR is
Ahmadi-Javid's (J. Optim. Theory Appl. 155, 2012), the tightest Chernoff
upper bound of VaR: minimising :math:`\theta\sigma^2/2 - \log\varepsilon/\theta`
gives :math:`\theta^* = \sqrt{-2\log\varepsilon}/\sigma`.

**EVaR ≥ AVaR ≥ VaR** holds for every distribution (Ahmadi-Javid 2012,
Prop. 3.2).  For the Gaussian: AVaR − VaR :math:`= \sigma(\varphi(z)/\bar\Phi(z) - z) > 0`
(the Mills-ratio inequality :math:`\bar\Phi(z) < \varphi(z)/z` for
:math:`z > 0`, trivial for :math:`z \le 0`), and EVaR ≥ AVaR because EVaR's
dual set :math:`\{Q: D_{KL}(Q\|P) \le -\log\varepsilon\}` contains AVaR's
:math:`\{Q: dQ/dP \le 1/\varepsilon\}`.  All three are linear in σ, so
their ratios depend on ε only (e.g. ε = 0.05: 1 : 1.254 : 1.488).

**Relation to the paper's value-at-risk.**  Theorem 3 is exactly an increasing
transform of the shortfall VaR:
:math:`\mathcal R^C_\varepsilon = T_C(\mathrm{VaR}_\varepsilon(d - y))`,
:math:`T_C(x) = \max(0, d/(d - x) - c)` (``inf`` for :math:`x \ge d`), and
:math:`\mathcal R^D_\varepsilon = T_D(\mathrm{VaR}_\varepsilon(y - d))`,
:math:`T_D(x) = \max(0, 1/((a-1)d - x) - h)` (``inf`` for :math:`x \ge (a-1)d`).
``output="risk"`` applies the same transform to AVaR and EVaR: the
smallest alarm level δ whose set :math:`C_\delta` lies below the mean gap of
the worst ε-tail (AVaR), or below the Chernoff bound of the ε-quantile
(EVaR).  Because :math:`T` is increasing the ordering carries over:
:math:`\mathcal R^{EVaR} \ge \mathcal R^{AVaR} \ge \mathcal R^{VaR}`
(= :func:`riskdesign.collision_risk`).

**Sources.**  Pandey & Motee, *Entropic Value-at-Risk for Inter-Vehicle
Collision in Platoons* (arXiv:2605.08015, 2026) use EVaR of the collision
risk of this model with the gap covariance written through the Laplacian
spectrum; Liu, Somarakis & Motee, *Risk of Cascading Collisions in Network
of Vehicles with Delayed Communication* (arXiv:2312.17147) use the coherent
AV@R of inter-vehicle distances conditioned on observed collisions.  Only
their abstracts were accessible here, so their exact loss variables and
conditioning sets could not be checked: this module implements the
standard definitions above on the gap shortfall, plus the paper's alarm
transform (see ``docs/rates.md``).

**Cascades.**  :func:`cascade_risk`: with :math:`\rho_i = \mathrm{corr}(y_i,
y_{i+1})` from :func:`riskdesign.gap_covariance`, the probability that pair
:math:`i+1` is in the collision set given that pair :math:`i` is,
:math:`P(y_{i+1} < u \mid y_i < u) = \Phi_2(b_i, b_{i+1}; \rho_i)/\Phi(b_i)`,
:math:`b_i = (u - d)/\sigma_i`, and the AVaR of the shortfall of pair
:math:`i+1` under the same conditioning (or given an observed gap
:math:`y_i = y^*`, where the conditional law is Gaussian).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import scipy.integrate
import scipy.optimize
import scipy.special
from jax.scipy.special import ndtri

from .._config import ensure_float64
from .._validation import as_float, check_option, check_value
from ..errors import InvalidArgumentError
from ..model.parameters import check_platoon_parameters

__all__ = ["shortfall_var", "avar", "evar", "gaussian_shortfall_factors", "CascadeRisk", "cascade_risk",
           "OUTPUTS"]

OUTPUTS = ("shortfall", "risk")
EVENTS = ("collision", "detachment")
_INV_SQRT_2PI = 1.0 / math.sqrt(2.0 * math.pi)


def _upper_quantile(eps, special=None):
    """Φ⁻¹(1 - ε) without rounding 1 - ε: -Φ⁻¹(ε) for ε < 1/2 (Φ⁻¹(1 - ε) lost 1.2e-12 at ε = 1e-6).

    ``special``: ``scipy.special`` for host floats (the cascades), else ``jax.scipy.special``'s ``ndtri``.
    """
    if special is not None:
        return -special.ndtri(eps) if eps < 0.5 else special.ndtri(1.0 - eps)
    return jnp.where(eps < 0.5, -ndtri(eps), ndtri(1.0 - eps))


def gaussian_shortfall_factors(eps: float) -> dict:
    r"""VaR, AVaR and EVaR of a standard normal shortfall at level ε, as host floats (SciPy, no JAX program).

    :math:`z = \Phi^{-1}(1-\varepsilon)`, AVaR :math:`= \varphi(z)/\varepsilon`, EVaR
    :math:`= \sqrt{-2\ln\varepsilon}`; the measures of :math:`N(0, \sigma^2)` are σ times these (what
    :func:`shortfall_var`, :func:`avar` and :func:`evar` compute in JAX).

    Examples
    --------
    >>> f = gaussian_shortfall_factors(0.05)
    >>> round(f["var"], 6), round(f["avar"], 6), round(f["evar"], 6)
    (1.644854, 2.062713, 2.447747)
    """
    z = float(_upper_quantile(eps, scipy.special))
    return {"var": z, "avar": math.exp(-0.5 * z * z) / (math.sqrt(2.0 * math.pi) * eps),
            "evar": math.sqrt(-2.0 * math.log(eps))}


def _shortfall_var(eps):
    return _upper_quantile(eps)


def _shortfall_avar(eps):
    z = _upper_quantile(eps)
    return _INV_SQRT_2PI * jnp.exp(-0.5 * z * z) / eps


def _shortfall_evar(eps):
    return jnp.sqrt(-2.0 * jnp.log(eps))


_FACTORS = {"var": _shortfall_var, "avar": _shortfall_avar, "evar": _shortfall_evar}


@jax.jit
def _collision_transform(x, sigma, d, c):
    infinite = (x >= d) | jnp.isinf(sigma)
    safe = jnp.where(infinite, 0.0, x)
    raw = d / (d - safe) - c
    return jnp.where(infinite, jnp.inf, jnp.maximum(raw, 0.0))


@jax.jit
def _detachment_transform(x, sigma, d, a, h):
    capacity = (a - 1.0) * d
    infinite = (x >= capacity) | jnp.isinf(sigma)
    safe = jnp.where(infinite, capacity - 1.0, x)
    raw = 1.0 / (capacity - safe) - h
    return jnp.where(infinite, jnp.inf, jnp.maximum(raw, 0.0))


def _measure(kind, sigma, eps, output, event, d, c, a, h):
    """Shared body of shortfall_var, avar and evar."""
    check_option(output, "output", OUTPUTS)
    check_option(event, "event", EVENTS)
    sigma = as_float(sigma, "sigma")
    check_value(sigma, "sigma", ">=0")
    eps = check_platoon_parameters(eps=as_float(eps, "eps"))["eps"]
    finite = jnp.isfinite(sigma)
    shortfall = jnp.where(finite, sigma, 0.0) * _FACTORS[kind](eps)
    shortfall = jnp.where(finite, shortfall, jnp.where(jnp.isnan(sigma), jnp.nan, jnp.inf))  # NaN stays NaN
    if output == "shortfall":
        return shortfall
    if event == "collision":
        if d is None or c is None:
            raise InvalidArgumentError("c: expected d and c for output='risk' with event='collision', got None")
        p = check_platoon_parameters(d=d, c=c)
        return _collision_transform(shortfall, sigma, p["d"], p["c"])
    if d is None or a is None or h is None:
        raise InvalidArgumentError("a: expected d, a and h for output='risk' with event='detachment', got None")
    p = check_platoon_parameters(d=d, a=a, h=h)
    return _detachment_transform(shortfall, sigma, p["d"], p["a"], p["h"])


_COMMON_PARAMETERS = r"""
    Parameters
    ----------
    sigma : array_like
        Gap standard deviation(s) :math:`\sigma_i \ge 0`; ``inf`` allowed (unstable).
    eps : array_like, keyword-only
        Tail probability :math:`\varepsilon \in (0, 1)`.
    output : {"shortfall", "risk"}, keyword-only
        ``"shortfall"`` (default): the measure of the loss in metres;
        ``"risk"``: its alarm-level transform on the scale of Theorem 3
        (needs ``d, c`` or ``d, a, h``), see :mod:`riskdesign.risk.tail`.
    event : {"collision", "detachment"}, keyword-only
        Loss :math:`d - y` or :math:`y - d` (the shortfall values coincide;
        the event selects the transform).
    d, c, a, h : array_like, optional, keyword-only
        Parameters of the transform (as in :func:`riskdesign.collision_risk`
        and :func:`riskdesign.detachment_risk`).

    Raises
    ------
    InvalidArgumentError
        ``sigma < 0`` or NaN, ``eps`` outside (0, 1), an unknown ``output`` or
        ``event``, or a missing or out-of-range transform parameter.
    InvalidTypeError
        If an argument is not a real number or array.
"""


def shortfall_var(sigma, *, eps, output="shortfall", event="collision", d=None, c=None, a=None, h=None):
    ensure_float64()
    return _measure("var", sigma, eps, output, event, d, c, a, h)


def avar(sigma, *, eps, output="shortfall", event="collision", d=None, c=None, a=None, h=None):
    ensure_float64()
    return _measure("avar", sigma, eps, output, event, d, c, a, h)


def evar(sigma, *, eps, output="shortfall", event="collision", d=None, c=None, a=None, h=None):
    ensure_float64()
    return _measure("evar", sigma, eps, output, event, d, c, a, h)


shortfall_var.__doc__ = r"""Value-at-risk of the gap shortfall, :math:`\sigma\,\Phi^{-1}(1 - \varepsilon)`.
""" + _COMMON_PARAMETERS + r"""
    Returns
    -------
    jax.Array
        :math:`\mathrm{VaR}_\varepsilon = \sqrt2\kappa_\varepsilon\sigma` (metres), or with
        ``output="risk"`` exactly :func:`riskdesign.collision_risk` /
        :func:`riskdesign.detachment_risk` (``formula="definition"``).

    Examples
    --------
    >>> import riskdesign as rd
    >>> round(float(rd.shortfall_var(0.2, eps=0.05)), 6)
    0.328971
    >>> round(float(rd.shortfall_var(0.2, eps=0.01, output="risk", d=1.0, c=1.0)), 6)   # = collision_risk
    0.870101

    Notes
    -----
    The lower ε-quantile of the gap is :math:`d - \mathrm{VaR}_\varepsilon`
    (Theorem 3, ``eq: riskcolformula``).
"""

avar.__doc__ = r"""Average value-at-risk (CVaR) of the gap shortfall, :math:`\sigma\varphi(z)/\varepsilon`.
""" + _COMMON_PARAMETERS + r"""
    Returns
    -------
    jax.Array
        :math:`\mathrm{AVaR}_\varepsilon = \sigma\varphi(\Phi^{-1}(1-\varepsilon))/\varepsilon`
        (metres: the mean shortfall over the worst ε-fraction of time), or its
        alarm-level transform.

    Examples
    --------
    >>> import riskdesign as rd
    >>> round(float(rd.avar(0.2, eps=0.05)), 6)
    0.412543
    >>> round(float(rd.avar(0.2, eps=0.01, output="risk", d=1.0, c=1.0)), 6)
    1.141524

    Notes
    -----
    Rockafellar & Uryasev (2000): :math:`\inf_t\{t + E[(X - t)_+]/\varepsilon\}`,
    minimised at :math:`t = \mathrm{VaR}_\varepsilon`.  Linear in σ with
    slope :math:`\varphi(z)/\varepsilon`; increasing, convex and smooth in σ
    (the transform :math:`T` is increasing and convex below its pole).
"""

evar.__doc__ = r"""Entropic value-at-risk of the gap shortfall, :math:`\sigma\sqrt{-2\log\varepsilon}`.
""" + _COMMON_PARAMETERS + r"""
    Returns
    -------
    jax.Array
        :math:`\mathrm{EVaR}_\varepsilon = \sigma\sqrt{-2\log\varepsilon}` (metres), or
        its alarm-level transform.

    Examples
    --------
    >>> import riskdesign as rd
    >>> round(float(rd.evar(0.2, eps=0.05)), 6)
    0.489549
    >>> round(float(rd.evar(0.2, eps=0.01, output="risk", d=1.0, c=1.0)), 6)
    1.544341

    Notes
    -----
    Ahmadi-Javid (2012): :math:`\inf_{\theta>0}\theta^{-1}\log(M_X(\theta)/\varepsilon)`
    with :math:`M_X(\theta) = e^{\theta^2\sigma^2/2}`.  The Chernoff bound
    :math:`P(X \ge \mathrm{EVaR}_\varepsilon) \le \varepsilon` holds for
    every distribution with this moment generating function, so EVaR is the
    distribution-robust choice; the most conservative of the three.
"""


# --------------------------------------------------------------------------
# cascades (NumPy/SciPy: analysis, not optimisation)
# --------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class CascadeRisk:
    r"""Cascading-collision statistics of neighbouring pairs (NumPy arrays).

    Attributes
    ----------
    level : float
        Collision level :math:`u` (metres): pair i collides when :math:`y_i < u`.
    eps : float
        Tail probability of the AVaRs.
    given : str or float
        ``"event"`` (conditioning on :math:`y_i < u`) or the observed gap :math:`y^*`.
    marginal : ndarray (n-1,)
        :math:`P(y_i < u)`.
    correlation : ndarray (n-2,)
        :math:`\rho_i = \mathrm{corr}(y_i, y_{i+1})`.
    forward, backward : ndarray (n-2,)
        :math:`P(y_{i+1} < u \mid \cdot_i)` and :math:`P(y_i < u \mid \cdot_{i+1})`,
        conditioning on the event or on the observed gap.
    avar : ndarray (n-1,)
        Unconditional :math:`\mathrm{AVaR}_\varepsilon(d - y_i)` (metres).
    avar_forward, avar_backward : ndarray (n-2,)
        :math:`\mathrm{AVaR}_\varepsilon(d - y_{i+1} \mid \cdot_i)` and
        :math:`\mathrm{AVaR}_\varepsilon(d - y_i \mid \cdot_{i+1})` (metres).
    """

    level: float
    eps: float
    given: object
    marginal: np.ndarray
    correlation: np.ndarray
    forward: np.ndarray
    backward: np.ndarray
    avar: np.ndarray
    avar_forward: np.ndarray
    avar_backward: np.ndarray


def _pair_on_event(b_cond, b_target, rho, eps):
    """P(A < b_t | B < b_c) and AVaR_eps(-A | B < b_c) for standard normals of correlation rho.

    A | B = t is N(rho t, 1 - rho^2); both are one-dimensional integrals over
    the conditioning density phi(t)/Phi(b_c) on (-inf, b_c), computed in log
    space (accurate also for rare events, Phi(b_c) ~ 1e-12).
    """
    s = math.sqrt(max(1.0 - rho * rho, 1e-300))
    log_mass = scipy.special.log_ndtr(b_cond)

    def density(t):
        return math.exp(-0.5 * t * t - 0.5 * math.log(2 * math.pi) - log_mass)

    def expect(fn):
        return scipy.integrate.quad(lambda t: density(t) * fn(t), -math.inf, b_cond, epsabs=0, epsrel=1e-11,
                                    limit=200)[0]

    probability = expect(lambda t: scipy.special.ndtr((b_target - rho * t) / s))
    # W = -A | B = t is N(-rho t, s^2); survival of W at w, averaged over the condition
    survival = lambda w: expect(lambda t: scipy.special.ndtr((-rho * t - w) / s))  # noqa: E731
    w_eps = scipy.optimize.brentq(lambda w: survival(w) - eps, -40.0, 40.0, xtol=1e-13, rtol=1e-13)

    def tail_mean(t):  # E[W 1{W > w_eps} | B = t]
        m = -rho * t
        z = (w_eps - m) / s
        return m * scipy.special.ndtr(-z) + s * math.exp(-0.5 * z * z) / math.sqrt(2 * math.pi)

    return probability, expect(tail_mean) / eps


def _pair_on_value(z_cond, b_target, rho, eps):
    """P(A < b_t | B = z) and AVaR_eps(-A | B = z): the conditional law is N(rho z, 1 - rho^2)."""
    s = math.sqrt(max(1.0 - rho * rho, 0.0))
    z_eps = _upper_quantile(eps, scipy.special)
    probability = scipy.special.ndtr((b_target - rho * z_cond) / s) if s > 0 else float(rho * z_cond < b_target)
    return probability, -rho * z_cond + s * math.exp(-0.5 * z_eps**2) / math.sqrt(2 * math.pi) / eps


def _as_covariance(cov):
    cov = np.asarray(as_float(cov, "cov"))
    if cov.ndim != 2 or cov.shape[0] != cov.shape[1] or cov.shape[0] < 2:
        raise InvalidArgumentError(
            f"cov: expected a square (n-1, n-1) gap covariance with n >= 3, got shape {cov.shape}")
    if not np.all(np.isfinite(cov)):
        raise InvalidArgumentError("cov: expected finite entries (an operating point inside S), got inf or NaN")
    if not np.all(np.diag(cov) > 0):
        raise InvalidArgumentError(f"cov: expected a positive diagonal, got {float(np.diag(cov).min())!r}")
    return cov


def cascade_risk(cov, *, eps, d, c=None, delta=0.0, level=None, given="event") -> CascadeRisk:
    r"""Probability and AVaR of a collision of pair i+1 given one of pair i (and backwards).

    Parameters
    ----------
    cov : array_like (n-1, n-1)
        Gap covariance, :func:`riskdesign.gap_covariance`.
    eps : float, keyword-only
        Tail probability of the AVaRs, in (0, 1).
    d : float, keyword-only
        Desired gap.
    c, delta, level : keyword-only
        The collision level :math:`u`: :math:`d/(\delta + c)` (the alarm set
        :math:`C_\delta`, ``eq: collisionevent``) or ``level`` in metres, as
        in :func:`riskdesign.crossing_level`.
    given : "event" or float, keyword-only
        ``"event"`` (default): condition on the neighbour being in the
        collision set, :math:`y_i < u`; a float :math:`y^*`: condition on the
        observed neighbour gap :math:`y_i = y^*` (e.g. 0, contact).

    Returns
    -------
    CascadeRisk

    Raises
    ------
    InvalidArgumentError
        A non-square, non-finite (unstable) or non-positive-diagonal ``cov``,
        ``eps`` outside (0, 1), a bad level, or a bad ``given``.

    Examples
    --------
    >>> import riskdesign as rd
    >>> from riskdesign.model import topologies
    >>> cov = rd.gap_covariance(topologies.path(4, 3.0), g=1.0, tau=0.1, beta=1.0)
    >>> r = rd.cascade_risk(cov, eps=0.05, d=1.0, c=2.0)
    >>> [round(float(p), 4) for p in r.marginal], [round(float(p), 4) for p in r.forward]
    ([0.0114, 0.024, 0.0114], [0.258, 0.1227])

    Notes
    -----
    With :math:`b_i = (u - d)/\sigma_i` and :math:`A, B` the standardised
    gaps of pairs i+1 and i: :math:`P(A < b_{i+1} \mid B < b_i) =
    E[\Phi((b_{i+1} - \rho B)/s) \mid B < b_i]`, :math:`s = \sqrt{1 - \rho^2}`;
    :math:`\mathrm{AVaR}_\varepsilon(d - y_{i+1} \mid B < b_i) = \sigma_{i+1}
    E[W 1\{W \ge w_\varepsilon\} \mid B < b_i]/\varepsilon` for
    :math:`W = -A`, :math:`w_\varepsilon` its conditional
    :math:`(1-\varepsilon)`-quantile, with :math:`W \mid B = t \sim
    \mathcal N(-\rho t, s^2)`.  The expectations over :math:`B < b_i` are
    one-dimensional integrals (adaptive quadrature in log space).  Given an
    observed gap the conditional law is Gaussian and everything is in
    closed form.  The sign of :math:`\rho_i` depends on the graph: for the
    complete graph every mode has the same variance, :math:`\Sigma_y \propto
    DD^T` and :math:`\rho = -1/2` (a collision ahead makes one behind *less*
    likely), while for the path graph of the example :math:`\rho = 0.54`
    and a collision raises the neighbour's probability from 0.024 to 0.26.
    """
    ensure_float64()
    cov = _as_covariance(cov)
    eps = float(check_platoon_parameters(eps=as_float(eps, "eps"))["eps"])
    if level is not None and c is not None:
        raise InvalidArgumentError("level: expected either level or c, got both")
    if level is None and c is None:
        raise InvalidArgumentError("c: expected a value >= 1 (or give level), got None")
    d_value = float(check_platoon_parameters(d=d)["d"])
    u = float(level) if level is not None else d_value / (float(delta) + float(check_platoon_parameters(c=c)["c"]))
    observed = isinstance(given, (int, float)) and not isinstance(given, bool) and math.isfinite(given)
    if not (given == "event" or observed):
        raise InvalidArgumentError(f"given: expected 'event' or a finite observed gap in metres, got {given!r}")
    sigma = np.sqrt(np.diag(cov))
    b = (u - d_value) / sigma
    rho = np.array([cov[i, i + 1] / (sigma[i] * sigma[i + 1]) for i in range(len(sigma) - 1)])

    def pair(i_cond, i_target, r):
        if given == "event":
            p, tail = _pair_on_event(b[i_cond], b[i_target], r, eps)
        else:
            p, tail = _pair_on_value((given - d_value) / sigma[i_cond], b[i_target], r, eps)
        return p, sigma[i_target] * tail

    forward = np.array([pair(i, i + 1, r) for i, r in enumerate(rho)])
    backward = np.array([pair(i + 1, i, r) for i, r in enumerate(rho)])
    return CascadeRisk(
        level=u, eps=eps, given=given, marginal=scipy.special.ndtr(b), correlation=rho,
        forward=forward[:, 0], backward=backward[:, 0],
        avar=sigma * float(np.asarray(_shortfall_avar(eps))),
        avar_forward=forward[:, 1], avar_backward=backward[:, 1],
    )
