r"""Collision and detachment event rates (Rice's formula), and their hard limits.

The paper's risk is a property of one gap at one instant.  A safety engineer
also asks *how often* a gap enters the collision or detachment set.  In
stationarity the gap :math:`y_i(t)` is Gaussian, :math:`\mathcal N(d, \sigma_i^2)`,
continuously differentiable, and independent of its rate :math:`\dot y_i(t)
\sim \mathcal N(0, \sigma_{v,i}^2)` at the same instant
(:mod:`riskdesign.model.velocity`).  Rice's formula (Rice 1944, §3.3; Cramér
& Leadbetter 1967, §10.3) gives the expected number of crossings of a level
:math:`u` per unit time, the same for down- and up-crossings:

.. math::

    \nu_i(u) = E[|\dot y_i|]\,p_{y_i}(u)
             = \frac{1}{2\pi}\frac{\sigma_{v,i}}{\sigma_i}
               \exp\Big(-\frac{(u - d)^2}{2\sigma_i^2}\Big).

**Levels.**  By default the levels are the boundaries of the paper's alarm
sets at alarm level :math:`\delta` (default 0):

* collision, ``eq: collisionevent``: :math:`C_\delta = (-\infty, d/(\delta + c))`;
  an *event* is a down-crossing of :math:`u_C = d/(\delta + c)`;
* detachment, ``eq: amputationevent``: :math:`D_\delta = (ad - 1/(\delta + h), \infty)`;
  an event is an up-crossing of :math:`u_D = ad - 1/(\delta + h)`.

Why these: an event is then exactly an *entry into the set whose probability
the paper's value-at-risk controls* (at :math:`\delta = 0` the largest,
first-alarm set), and exactly what :func:`riskdesign.simulate` counts
(``collision_crossings``, ``detachment_crossings``), so every rate is
checked against simulation.  A physical threshold in metres (e.g.
:math:`u = 0`, bumper contact, or :math:`u = ad`, loss of communication
range) is given with ``level=``.

**Units.**  Rates are *events per hour*: :math:`3600\,\nu/t_u` where
``time_unit`` :math:`t_u` is the length of the model's time unit in seconds
(default 1: τ and the dynamics are in seconds).  Mean time between events is
:math:`1/\text{rate}` (hours).  Platoon totals add the pairs (linearity of
expectation; no independence needed).

**Probability of an event within a horizon T** (Rice upper bound): an
excursion into the set during :math:`[0, T]` either is under way at 0 or
starts with a crossing, so

.. math::

    P(\exists t \le T: y_i(t) \in C) \le P(y_i(0) \in C) + \nu_i T,
    \qquad P(N_T \ge 1) \le E[N_T] = \nu_i T,

and for the platoon the union bound over pairs.  Tight when
:math:`\nu T \ll 1` (rare events); compared with simulation in
``tests/test_rates.py``.

**Hard limits (the analogue of Lemma 2).**  For every design
(weights, β, all modes in S), since :math:`\sum_{j\ge2}((e_{i+1}-e_i)^Tq_j)^2 = 2`,

.. math::

    \sigma_{v,i}^2 = \frac{g^2\tau}{2\pi}\sum_j(\cdot)^2 f_v > \frac{g^2\tau}{\pi}\,\underline{f_v},
    \qquad \underline{f_v} = \inf_S f_v = \frac{\pi(1 + \sin\bar s)}{\bar s^2} = 9.6253\ldots,
    \quad \bar s = \cos\bar s = 0.7390851\ldots

(:func:`f_v_infimum`; the infimum is approached on the edge
:math:`s_2 \to 0`, where a mode's velocity is the scalar delay equation
:math:`\dot v = -s_1 v(t-1) + w` with variance
:math:`(1 + \sin s_1)/(2 s_1\cos s_1)`, Küchler & Mensch 1992; it is not
attained in S).  The *rate* itself has **no positive minimum over S**: for
the complete graph with :math:`kn\tau \to 0` (or :math:`\beta\tau \to 0`)
:math:`\sigma_i \to \infty` with :math:`\sigma_{v,i}` bounded, so
:math:`\nu_i \to 0` (the gaps wander so far and so slowly that they rarely
cross, while the time spent in the collision set tends to 1/2 and the VaR to
infinity).  :math:`\nu` increases in :math:`\sigma` only for
:math:`\sigma < |u - d|`; on designs with every :math:`\sigma_i \le |u - d|`
(which any design with a small VaR satisfies) the two hard limits give the
bound :func:`rate_lower_bound`
:math:`\nu_i \ge \nu(\sigma^*, \sigma_v^*)` (Lemma 2's :math:`\sigma^*`).
Evidence in ``tests/test_rates.py`` and ``docs/rates.md``.

Everything is elementwise (NumPy broadcasting over pairs), jit/vmap-safe and
differentiable in ``sigma`` and ``sigma_v``; ``sigma = inf`` or
``sigma_v = inf`` (unstable) gives rate ``inf`` with gradient 0.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
from jax.scipy.special import ndtr

from .._config import ensure_float64
from .._validation import as_float, check_option, check_scalar, check_value
from ..errors import InvalidArgumentError
from ..model.covariance import sigma as gap_sigma
from ..model.parameters import Platoon, check_platoon_parameters, resolve_platoon
from ..model.velocity import velocity_sigma
from .limits import sigma_star
from .specs import Collision, Detachment, resolve_events

__all__ = [
    "crossing_level",
    "crossing_rate",
    "log_crossing_rate",
    "platoon_crossing_rate",
    "mean_time_between_events",
    "event_probability_bound",
    "platoon_event_probability_bound",
    "EventRates",
    "event_rates",
    "f_v_infimum",
    "sigma_v_star",
    "rate_lower_bound",
    "EVENTS",
]

EVENTS = ("collision", "detachment")
SECONDS_PER_HOUR = 3600.0

# the Dottie number: the fixed point of cos (argmin of f_v(s1, 0+) = pi (1 + sin s1) / (s1 cos s1))
_DOTTIE = 0.7390851332151607


def _level(event, d, c, a, h, delta, level):
    """Validated level u (metres), as a float64 array."""
    check_option(event, "event", EVENTS)
    if level is not None:
        given = [name for name, v in (("c", c), ("a", a), ("h", h)) if v is not None]
        if given:
            raise InvalidArgumentError(
                f"level: expected either level or the alarm-set parameters, got level and {', '.join(given)}"
            )
        u = as_float(level, "level")
        check_value(u, "level", "finite")
        return u
    delta = as_float(delta, "delta")
    check_value(delta, "delta", ">=0")
    if event == "collision":
        if c is None:
            raise InvalidArgumentError("c: expected a value >= 1 for event='collision' (or give level), got None")
        p = check_platoon_parameters(d=d, c=c)
        return p["d"] / (delta + p["c"])
    if a is None or h is None:
        missing = "a" if a is None else "h"
        raise InvalidArgumentError(f"{missing}: expected a value for event='detachment' (or give level), got None")
    p = check_platoon_parameters(d=d, a=a, h=h)
    return p["a"] * p["d"] - 1.0 / (delta + p["h"])


def crossing_level(*, event="collision", d, c=None, a=None, h=None, delta=0.0, level=None):
    r"""The level :math:`u` (metres) whose crossing is an event.

    Parameters
    ----------
    event : {"collision", "detachment"}, keyword-only
        Down-crossings into :math:`C_\delta` or up-crossings into :math:`D_\delta`.
    d : array_like, keyword-only
        Desired gap :math:`d > 0`.
    c : array_like, keyword-only
        Collision parameter :math:`c \ge 1` (``event="collision"``).
    a, h : array_like, keyword-only
        Detachment parameters :math:`a \ge 1`, :math:`h > 0` (``event="detachment"``).
    delta : array_like, keyword-only
        Alarm level :math:`\delta \ge 0` of the set (default 0: the first-alarm set).
    level : array_like, optional, keyword-only
        A level in metres instead of the alarm set (then ``c``, ``a``, ``h``
        must not be given).

    Returns
    -------
    jax.Array
        :math:`d/(\delta + c)` (collision), :math:`ad - 1/(\delta + h)`
        (detachment), or ``level``.

    Raises
    ------
    InvalidArgumentError
        Unknown ``event``, a missing or out-of-range parameter, ``delta < 0``,
        or ``level`` given together with ``c``/``a``/``h``.

    Examples
    --------
    >>> import riskdesign as rd
    >>> float(rd.crossing_level(d=1.0, c=2.0)), float(rd.crossing_level(event="detachment", d=1.0, a=2.0, h=1.0))
    (0.5, 1.0)

    Notes
    -----
    ``eq: collisionevent`` and ``eq: amputationevent`` at :math:`\delta`;
    see :mod:`riskdesign.risk.rates` for why these levels.
    """
    ensure_float64()
    return _level(event, d, c, a, h, delta, level)


def _sigmas(sigma, sigma_v):
    sigma, sigma_v = as_float(sigma, "sigma"), as_float(sigma_v, "sigma_v")
    check_value(sigma, "sigma", ">0")
    check_value(sigma_v, "sigma_v", ">=0")
    return sigma, sigma_v


def _per_hour(time_unit):
    return SECONDS_PER_HOUR / check_scalar(time_unit, "time_unit", ">0")


@jax.jit
def _rate_core(sigma, sigma_v, distance, per_hour):
    sigma, sigma_v, distance = jnp.broadcast_arrays(sigma, sigma_v, distance)
    finite = jnp.isfinite(sigma) & jnp.isfinite(sigma_v)
    s, s_v = jnp.where(finite, sigma, 1.0), jnp.where(finite, sigma_v, 1.0)
    z = distance / s
    rate = per_hour * s_v / (2.0 * jnp.pi * s) * jnp.exp(-0.5 * z * z)
    # out of the region (inf) is inf; NaN in is NaN out, never a finite or infinite "answer"
    return jnp.where(finite, rate, jnp.where(jnp.isnan(sigma) | jnp.isnan(sigma_v), jnp.nan, jnp.inf))


def crossing_rate(sigma, sigma_v, *, event="collision", d, c=None, a=None, h=None, delta=0.0, level=None,
                  time_unit=1.0):
    r"""Expected events per hour of one pair (Rice's formula).

    Parameters
    ----------
    sigma : array_like
        Gap standard deviation(s) :math:`\sigma_i > 0` (:func:`riskdesign.sigma`);
        ``inf`` allowed (unstable).
    sigma_v : array_like
        Gap-rate standard deviation(s) :math:`\sigma_{v,i} \ge 0`
        (:func:`riskdesign.velocity_sigma`); ``inf`` allowed.
    event, d, c, a, h, delta, level : keyword-only
        The level, see :func:`crossing_level`.
    time_unit : float, keyword-only
        Seconds per model time unit (default 1).

    Returns
    -------
    jax.Array
        :math:`\frac{3600}{t_u}\frac{\sigma_v}{2\pi\sigma}e^{-(u-d)^2/(2\sigma^2)}`:
        down-crossings of :math:`u_C` (collision) or up-crossings of
        :math:`u_D` (detachment) per hour; ``inf`` if ``sigma`` or
        ``sigma_v`` is ``inf``.

    Raises
    ------
    InvalidArgumentError
        ``sigma <= 0`` or NaN, ``sigma_v < 0`` or NaN, ``time_unit <= 0``, or
        see :func:`crossing_level`.
    InvalidTypeError
        If an argument is not a real number or array.

    Examples
    --------
    >>> import riskdesign as rd
    >>> round(float(rd.crossing_rate(0.2, 0.5, d=1.0, c=2.0)), 4)   # 3600 * 0.5/(2 pi 0.2) e^{-3.125}
    62.935

    Notes
    -----
    Smooth in ``sigma`` and ``sigma_v``:
    :math:`\partial\log\nu/\partial\sigma_v = 1/\sigma_v` and
    :math:`\partial\log\nu/\partial\sigma = (\Delta^2/\sigma^2 - 1)/\sigma`,
    :math:`\Delta = |u - d|`: increasing in :math:`\sigma_v`, increasing in
    :math:`\sigma` for :math:`\sigma < \Delta` and decreasing beyond.
    """
    ensure_float64()
    sigma, sigma_v = _sigmas(sigma, sigma_v)
    u = _level(event, d, c, a, h, delta, level)
    d = check_platoon_parameters(d=d)["d"]
    return _rate_core(sigma, sigma_v, u - d, _per_hour(time_unit))


@jax.jit
def _log_rate_core(sigma, sigma_v, distance, per_hour):
    sigma, sigma_v, distance = jnp.broadcast_arrays(sigma, sigma_v, distance)
    finite = jnp.isfinite(sigma) & jnp.isfinite(sigma_v)
    s, s_v = jnp.where(finite, sigma, 1.0), jnp.where(finite, sigma_v, 1.0)
    z = distance / s
    log_rate = jnp.log(per_hour / (2.0 * jnp.pi)) + jnp.log(s_v) - jnp.log(s) - 0.5 * z * z
    return jnp.where(finite, log_rate, jnp.where(jnp.isnan(sigma) | jnp.isnan(sigma_v), jnp.nan, jnp.inf))


def log_crossing_rate(sigma, sigma_v, *, event="collision", d, c=None, a=None, h=None, delta=0.0, level=None,
                      time_unit=1.0):
    r"""Natural logarithm of :func:`crossing_rate`, computed in log space (no underflow).

    Parameters
    ----------
    sigma, sigma_v, event, d, c, a, h, delta, level, time_unit
        As in :func:`crossing_rate`.

    Returns
    -------
    jax.Array
        :math:`\log\frac{3600}{2\pi t_u} + \log\sigma_v - \log\sigma - \frac{\Delta^2}{2\sigma^2}`;
        ``-inf`` for ``sigma_v = 0``, ``+inf`` if ``sigma`` or ``sigma_v`` is ``inf``.

    Raises
    ------
    InvalidArgumentError
        As in :func:`crossing_rate`.

    Examples
    --------
    >>> import riskdesign as rd
    >>> float(rd.crossing_rate(0.01, 0.5, d=1.0, c=2.0))            # underflows
    0.0
    >>> round(float(rd.log_crossing_rate(0.01, 0.5, d=1.0, c=2.0)), 3)
    -1239.737

    Notes
    -----
    Use this in objectives for rare events (a design layer minimising the
    largest rate should minimise the largest log rate): the rate and its
    gradient underflow to 0 once :math:`\Delta/\sigma \gtrsim 38`, the log
    rate and its gradient
    :math:`(1/\sigma_v, (\Delta^2/\sigma^2 - 1)/\sigma)` never do.
    """
    ensure_float64()
    sigma, sigma_v = _sigmas(sigma, sigma_v)
    u = _level(event, d, c, a, h, delta, level)
    d = check_platoon_parameters(d=d)["d"]
    return _log_rate_core(sigma, sigma_v, u - d, _per_hour(time_unit))


def platoon_crossing_rate(sigma, sigma_v, **level_and_unit):
    r"""Expected events per hour of the whole platoon: the sum over pairs (last axis).

    Parameters
    ----------
    sigma, sigma_v : array_like (..., n-1)
        Per-pair standard deviations.
    **level_and_unit
        Keyword arguments of :func:`crossing_rate`.

    Returns
    -------
    jax.Array
        :math:`\sum_i \nu_i` (linearity of expectation: no independence needed).

    Raises
    ------
    InvalidArgumentError
        As in :func:`crossing_rate`.

    Examples
    --------
    >>> import riskdesign as rd
    >>> round(float(rd.platoon_crossing_rate([0.2, 0.2], [0.5, 0.5], d=1.0, c=2.0)), 4)
    125.87
    """
    return jnp.sum(crossing_rate(sigma, sigma_v, **level_and_unit), axis=-1)


def mean_time_between_events(rate):
    r"""Mean time between events, :math:`1/\text{rate}` (hours for rates per hour).

    Parameters
    ----------
    rate : array_like
        Events per hour, :math:`\ge 0` (``inf`` allowed).

    Returns
    -------
    jax.Array
        ``inf`` for rate 0, 0 for rate ``inf``.

    Raises
    ------
    InvalidArgumentError
        If ``rate < 0`` or NaN.

    Examples
    --------
    >>> import riskdesign as rd
    >>> float(rd.mean_time_between_events(0.5)), float(rd.mean_time_between_events(0.0))
    (2.0, inf)

    Notes
    -----
    For a stationary point process of events the mean spacing is the inverse
    intensity (Palm calculus); events of a Gaussian gap cluster, so the
    spacing is not exponential.
    """
    ensure_float64()
    rate = as_float(rate, "rate")
    check_value(rate, "rate", ">=0")
    return 1.0 / rate


def _initial_probability(sigma, distance, event):
    """P(y(0) in the set): Phi((u - d)/sigma) below, Phi((d - u)/sigma) above."""
    sign = 1.0 if event == "collision" else -1.0
    finite = jnp.isfinite(sigma)
    return jnp.where(finite, ndtr(sign * distance / jnp.where(finite, sigma, 1.0)),
                     jnp.where(jnp.isnan(sigma), jnp.nan, 0.5))


def _probability_terms(sigma, sigma_v, horizon, count_initial, event, d, c, a, h, delta, level, time_unit):
    """Un-clipped per-pair bound P(y(0) in set) + nu T (or nu T)."""
    sigma, sigma_v = _sigmas(sigma, sigma_v)
    horizon = as_float(horizon, "horizon")
    check_value(horizon, "horizon", ">=0")
    u = _level(event, d, c, a, h, delta, level)
    distance = u - check_platoon_parameters(d=d)["d"]
    rate = _rate_core(sigma, sigma_v, distance, _per_hour(time_unit))
    # ν T with T = 0 is 0 also for an unstable pair (ν = inf: inf * 0 was NaN); a NaN rate stays NaN
    terms = jnp.where((horizon == 0) & ~jnp.isnan(rate), 0.0, rate * horizon)
    if count_initial:
        terms = terms + _initial_probability(sigma, distance, event)
    return terms


def event_probability_bound(sigma, sigma_v, *, horizon, count_initial=True, event="collision", d, c=None,
                            a=None, h=None, delta=0.0, level=None, time_unit=1.0):
    r"""Rice upper bound on the probability of an event of one pair within a horizon.

    Parameters
    ----------
    sigma, sigma_v : array_like
        As in :func:`crossing_rate`.
    horizon : array_like, keyword-only
        Length :math:`T \ge 0` of the window in **hours**.  At :math:`T = 0`
        the rate term is 0 also for an unstable pair (``sigma = inf``), whose
        bound is then its initial probability 1/2 (0 without ``count_initial``).
    count_initial : bool, keyword-only
        ``True`` (default): bound :math:`P(\exists t \le T: y(t) \in C)` by
        :math:`P(y(0) \in C) + \nu T`; ``False``: bound the probability of at
        least one entry (crossing) in :math:`(0, T]` by :math:`\nu T`.
    event, d, c, a, h, delta, level, time_unit : keyword-only
        As in :func:`crossing_rate`.

    Returns
    -------
    jax.Array
        The bound, clipped to 1.

    Raises
    ------
    InvalidArgumentError
        ``horizon < 0`` or NaN, or as in :func:`crossing_rate`.

    Examples
    --------
    >>> import riskdesign as rd
    >>> round(float(rd.event_probability_bound(0.2, 0.5, horizon=0.01, d=1.0, c=2.0)), 4)
    0.6356

    Notes
    -----
    Markov's inequality on the crossing count, :math:`P(N_T \ge 1) \le E N_T
    = \nu T`; an excursion under way at 0 is not preceded by a crossing,
    hence the initial term.  Tight for :math:`\nu T \ll 1`.
    """
    ensure_float64()
    terms = _probability_terms(sigma, sigma_v, horizon, count_initial, event, d, c, a, h, delta, level, time_unit)
    return jnp.minimum(terms, 1.0)


def platoon_event_probability_bound(sigma, sigma_v, *, horizon, count_initial=True, event="collision", d,
                                    c=None, a=None, h=None, delta=0.0, level=None, time_unit=1.0):
    r"""Union bound over pairs (last axis) on the probability of any event within the horizon.

    Parameters
    ----------
    sigma, sigma_v, horizon, count_initial, event, d, c, a, h, delta, level, time_unit
        As in :func:`event_probability_bound`.

    Returns
    -------
    jax.Array
        :math:`\min(1, \sum_i [P(y_i(0) \in C) + \nu_i T])` (without the
        initial terms if ``count_initial=False``).

    Raises
    ------
    InvalidArgumentError
        As in :func:`event_probability_bound`.

    Examples
    --------
    >>> import riskdesign as rd
    >>> round(float(rd.platoon_event_probability_bound([0.2, 0.2], [0.5, 0.5], horizon=1e-3,
    ...                                                 d=1.0, c=2.0, count_initial=False)), 4)
    0.1259
    """
    ensure_float64()
    terms = _probability_terms(sigma, sigma_v, horizon, count_initial, event, d, c, a, h, delta, level, time_unit)
    return jnp.minimum(jnp.sum(terms, axis=-1), 1.0)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class EventRates:
    r"""Per-pair event statistics of a platoon (events per hour; times in hours).

    Attributes
    ----------
    sigma, sigma_v : jax.Array (n-1,)
        Gap and gap-rate standard deviations.
    collision_level, detachment_level : jax.Array
        The levels :math:`u_C`, :math:`u_D` (metres).
    collision_rate, detachment_rate : jax.Array (n-1,)
        Down-crossings of :math:`u_C`, up-crossings of :math:`u_D`, per hour.
    collision_mtbe, detachment_mtbe : jax.Array (n-1,)
        Mean time between events (hours).
    platoon_collision_rate, platoon_detachment_rate : jax.Array
        Sums over pairs.

    The fields of an event that was not asked for (:func:`event_rates` with
    only a collision or only a detachment specification) are ``None``.
    """

    sigma: jax.Array
    sigma_v: jax.Array
    collision_level: jax.Array
    detachment_level: jax.Array
    collision_rate: jax.Array
    detachment_rate: jax.Array
    collision_mtbe: jax.Array
    detachment_mtbe: jax.Array
    platoon_collision_rate: jax.Array
    platoon_detachment_rate: jax.Array


def event_rates(weights, platoon: Platoon | None = None, *, beta, collision: Collision | None = None,
                detachment: Detachment | None = None, g=None, tau=None, d=None, c=None, a=None, h=None,
                delta=0.0, time_unit=1.0, method="lyapunov") -> EventRates:
    r"""Collision and detachment rates of every pair of a platoon, from its graph.

    Parameters
    ----------
    weights, platoon, beta, method
        As in :func:`riskdesign.sigma`; the platoon needs ``d``.
    collision, detachment : Collision, Detachment, keyword-only
        The event sets (their ``eps`` is not used); or the keywords ``c``,
        ``a``, ``h``.  One of the two is enough: the other event's fields
        of the result are then ``None``.
    g, tau, d, c, a, h : float, keyword-only
        Keyword conveniences instead of ``platoon``, ``collision``,
        ``detachment``.
    delta, time_unit : keyword-only
        As in :func:`crossing_rate` (both events use the alarm sets at ``delta``).

    Returns
    -------
    EventRates

    Raises
    ------
    InvalidGraphError, InvalidArgumentError
        As in :func:`riskdesign.sigma` and :func:`crossing_rate`.

    Examples
    --------
    >>> import riskdesign as rd
    >>> from riskdesign.model import topologies
    >>> r = rd.event_rates(topologies.complete(4, 2.0), g=1.0, tau=0.1, beta=1.0, d=1.0, c=1.5, a=2.0, h=1.0)
    >>> [round(float(x), 2) for x in r.collision_rate[:2]], round(float(r.platoon_detachment_rate), 1)
    ([132.77, 132.77], 7431.1)
    >>> only = rd.event_rates(topologies.complete(4, 2.0), g=1.0, tau=0.1, beta=1.0, d=1.0, c=1.5)
    >>> round(float(only.collision_rate[0]), 2), only.detachment_rate
    (132.77, None)
    """
    platoon = resolve_platoon(platoon, g=g, tau=tau, d=d, what="event_rates")
    c, a, h = _requested_events(collision, detachment, c, a, h)
    d = platoon.require_d("event_rates")
    sigma = gap_sigma(weights, platoon, beta=beta, method=method)
    sigma_v = velocity_sigma(weights, platoon, beta=beta, method=method)
    common = dict(d=d, delta=delta, time_unit=time_unit)
    fields = {}
    for event, given, params in (("collision", c is not None, {"c": c}),
                                 ("detachment", a is not None, {"a": a, "h": h})):
        rate = crossing_rate(sigma, sigma_v, event=event, **params, **common) if given else None
        fields.update({f"{event}_level": crossing_level(event=event, d=d, delta=delta, **params) if given else None,
                       f"{event}_rate": rate, f"{event}_mtbe": mean_time_between_events(rate) if given else None,
                       f"platoon_{event}_rate": jnp.sum(rate) if given else None})
    return EventRates(sigma=sigma, sigma_v=sigma_v, **fields)


def _requested_events(collision, detachment, c, a, h):
    """(c, a, h) of the events asked for, None for the event that is not: at least one, each complete."""
    c, a, h = resolve_events(collision, detachment, c=c, a=a, h=h, defaults={"c": None, "a": None, "h": None})
    if (a is None) != (h is None):
        missing = "a" if a is None else "h"
        raise InvalidArgumentError(f"{missing}: expected a value with {'h' if missing == 'a' else 'a'}= (or "
                                   "detachment=rd.Detachment(...)), got None")
    if c is None and a is None:
        raise InvalidArgumentError("collision: expected collision= (or c=) and/or detachment= (or a=, h=), "
                                   "got neither")
    return c, a, h


def f_v_infimum() -> tuple[float, float, float]:
    r"""The infimum of :math:`f_v` over S, its limit point, in closed form.

    Returns
    -------
    (float, float, float)
        ``(value, s1, s2)`` = :math:`(\pi(1 + \sin\bar s)/\bar s^2, \bar s, 0)`
        with :math:`\bar s = \cos\bar s = 0.7390851\ldots`:
        :math:`\underline{f_v} = 9.62533\ldots`, approached as
        :math:`s_2 \to 0^+` at :math:`s_1 = \bar s`; not attained in S.

    Examples
    --------
    >>> from riskdesign.risk.rates import f_v_infimum
    >>> value, s1, s2 = f_v_infimum()
    >>> round(value, 9), round(s1, 9), s2
    (9.625332226, 0.739085133, 0.0)

    Notes
    -----
    :math:`f_v` increases in :math:`s_2` (checked on a grid of S in
    ``tests/test_rates.py``) and at :math:`s_2 = 0`
    :math:`f_v(s_1, 0) = \int dr/(r^2\cos^2 r + (s_1 - r\sin r)^2)
    = \pi(1 + \sin s_1)/(s_1\cos s_1)`, :math:`2\pi` times the stationary
    variance of :math:`\dot v = -s_1 v(t - 1) + w` (Küchler & Mensch,
    Stochastics 40, 1992).  Setting the log-derivative to 0 gives
    :math:`1/\cos s_1 = 1/s_1`.
    """
    s = _DOTTIE
    return math.pi * (1.0 + math.sin(s)) / s**2, s, 0.0


def sigma_v_star(g, tau):
    r"""Hard lower limit :math:`\sigma_v^* = |g|\sqrt{\tau\underline{f_v}/\pi}` of every :math:`\sigma_{v,i}`.

    Parameters
    ----------
    g : array_like
        Noise intensity :math:`g \ne 0`.
    tau : array_like
        Delay :math:`\tau \ge 0`.

    Returns
    -------
    jax.Array
        :math:`|g|\sqrt\tau\,\sqrt{1 + \sin\bar s}/\bar s = 1.750382\,|g|\sqrt\tau`;
        0 at :math:`\tau = 0` (no delay, no limit: :math:`\sigma_v^2 \propto 1/\lambda`).

    Raises
    ------
    InvalidArgumentError
        If ``g = 0`` or ``tau < 0``.

    Examples
    --------
    >>> import riskdesign as rd
    >>> round(float(rd.sigma_v_star(1.0, 1.0)), 6)
    1.750382

    Notes
    -----
    The velocity analogue of Lemma 2 (``prop: limit``), strict:
    :math:`\sigma_{v,i} > \sigma_v^*` for every design inside S.
    """
    ensure_float64()
    p = check_platoon_parameters(g=g, tau=tau)
    return jnp.abs(p["g"]) * jnp.sqrt(p["tau"] * f_v_infimum()[0] / jnp.pi)


def rate_lower_bound(*, g, tau, distance, time_unit=1.0):
    r"""Hard lower limit of the event rate of a pair, for designs with :math:`\sigma_i \le \Delta`.

    Parameters
    ----------
    g, tau : array_like, keyword-only
        Noise intensity and delay :math:`\tau > 0`.
    distance : array_like, keyword-only
        :math:`\Delta = |u - d| > 0`, distance of the level from the mean gap (metres).
    time_unit : float, keyword-only
        Seconds per model time unit.

    Returns
    -------
    jax.Array
        :math:`\frac{3600}{t_u}\frac{\sigma_v^*}{2\pi\sigma^*}e^{-\Delta^2/(2\sigma^{*2})}`
        (events per hour) where :math:`\sigma^* \le \Delta`; 0 where
        :math:`\sigma^* > \Delta` (no design has :math:`\sigma_i \le \Delta`).

    Raises
    ------
    InvalidArgumentError
        If ``g = 0``, ``tau <= 0``, ``distance <= 0`` or ``time_unit <= 0``.

    Examples
    --------
    >>> import riskdesign as rd
    >>> round(float(rd.rate_lower_bound(g=1.5, tau=0.1, distance=0.3)), 2)   # events per hour
    298.6

    Notes
    -----
    For every design and pair, :math:`\sigma_i \ge \sigma^*` (Lemma 2) and
    :math:`\sigma_{v,i} > \sigma_v^*` (:func:`sigma_v_star`); the rate is
    increasing in :math:`\sigma_v` and, for :math:`\sigma < \Delta`, in
    :math:`\sigma`, so :math:`\sigma^* \le \sigma_i \le \Delta` implies
    :math:`\nu_i \ge \nu(\sigma^*, \sigma_v^*)`.  Not tight
    (:math:`\sigma^*` needs :math:`\beta\tau = 0.2178`, :math:`\sigma_v^*`
    needs :math:`\beta\tau \to 0`).  Without the side condition there is no
    positive limit: the rate tends to 0 as :math:`\lambda\tau \to 0` or
    :math:`\beta\tau \to 0` (see :mod:`riskdesign.risk.rates`).
    """
    ensure_float64()
    distance = as_float(distance, "distance")
    check_value(distance, "distance", ">0")
    check_value(as_float(tau, "tau"), "tau", ">0")
    s, s_v = sigma_star(g, tau), sigma_v_star(g, tau)
    rate = _rate_core(s, s_v, distance, _per_hour(time_unit))
    return jnp.where(s <= distance, rate, 0.0)
