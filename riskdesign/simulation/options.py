r"""How a Monte Carlo run is done: :class:`SimulationOptions` (horizon, step, paths, seed, statistics, guards).

:func:`riskdesign.simulate` takes the platoon (``weights``, a
:class:`~riskdesign.Platoon`, ``beta``), the event sets, the initial
functions and one ``options`` object; its run keywords (``t_end=...,
dt=..., n_paths=..., seed=...``) are a thin layer that builds this object
(:func:`simulation_options`), so a script, a config and a result record the
same thing.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .._validation import as_float, check_integer, check_scalar, check_seed, pytree_dataclass
from ..errors import InvalidArgumentError, InvalidTypeError

__all__ = ["SimulationOptions", "simulation_options"]


def _static(default=dataclasses.MISSING):
    return dataclasses.field(default=default, metadata={"static": True})


def _optional_time(value, name: str, message: str):
    if value is None:
        return None
    out = float(np.asarray(as_float(value, name)))
    if not out > 0:  # also NaN
        raise InvalidArgumentError(f"{name}: expected {message}, got {value!r}")
    return out


@pytree_dataclass
@dataclasses.dataclass(frozen=True)
class SimulationOptions:
    r"""Options of :func:`riskdesign.simulate`, validated when built.

    Parameters
    ----------
    t_end, dt : float
        Horizon and step (> 0); ``ceil(t_end/dt)`` steps are taken.
    n_paths : int
        Independent paths (>= 1).
    seed : int
        Seed of the noise, an integer >= 0 (recorded in the result).
    burn_in : float or None
        Time excluded from the streaming statistics, in ``[0, t_end)``;
        None (default) is ``0.1 * t_end`` (stored resolved).
    save_every : int or None
        Save the gaps every ``save_every`` steps (plus t = 0); None keeps only
        streaming statistics (memory independent of ``t_end``).
    n_batches : int
        Time batches after the burn-in (default 20; the batches of
        :func:`riskdesign.empirical_sigma`).
    check_stability : bool
        Refuse parameters outside S (and unstable time steps) before running.
    divergence_bound : float or None
        Stop when some :math:`|y_i - d|` exceeds it at a chunk end; None:
        ``1e4 * (d + initial gap deviation + max sigma_i)``.
    max_saved_bytes : float
        Refuse runs whose saved gaps would exceed this size (default 1 GiB).
    progress : bool or None
        Progress bar with the time left (stderr); None: only when the run is
        estimated to take more than 2 s.
    max_seconds : float or None
        Refuse, before anything is allocated, a run estimated to take longer.

    Raises
    ------
    InvalidArgumentError
        A value out of range (the message names the field).
    InvalidTypeError
        A value of the wrong type.

    Examples
    --------
    >>> import riskdesign as rd
    >>> opts = rd.SimulationOptions(t_end=20.0, dt=0.01, n_paths=64, seed=0)
    >>> opts.burn_in, opts.n_batches
    (2.0, 20)
    >>> rd.SimulationOptions(t_end=1.0, dt=0.01, n_paths=2, seed=0, burn_in=1.0)
    Traceback (most recent call last):
    ...
    riskdesign.errors.InvalidArgumentError: burn_in: expected a time in [0, t_end = 1.0), got 1.0
    """

    t_end: float = _static()
    dt: float = _static()
    n_paths: int = _static()
    seed: int = _static()
    burn_in: float | None = _static(None)
    save_every: int | None = _static(None)
    n_batches: int = _static(20)
    check_stability: bool = _static(True)
    divergence_bound: float | None = _static(None)
    max_saved_bytes: float = _static(float(2**30))
    progress: bool | None = _static(None)
    max_seconds: float | None = _static(None)

    def __post_init__(self):
        t_end = check_scalar(self.t_end, "t_end", ">0")
        burn_in = 0.1 * t_end if self.burn_in is None else float(np.asarray(as_float(self.burn_in, "burn_in")))
        if not 0 <= burn_in < t_end:  # also NaN
            raise InvalidArgumentError(f"burn_in: expected a time in [0, t_end = {t_end!r}), got {burn_in!r}")
        for name, flag, allowed in (("check_stability", self.check_stability, "True or False"),
                                    ("progress", self.progress, "True, False or None")):
            if not (isinstance(flag, (bool, np.bool_)) or (flag is None and name == "progress")):
                raise InvalidTypeError(f"{name}: expected {allowed}, got {flag!r}")
        values = dict(
            t_end=t_end, dt=check_scalar(self.dt, "dt", ">0"), burn_in=burn_in,
            n_paths=check_integer(self.n_paths, "n_paths", low=1), seed=check_seed(self.seed),
            n_batches=check_integer(self.n_batches, "n_batches", low=1),
            save_every=None if self.save_every is None else check_integer(self.save_every, "save_every", low=1),
            divergence_bound=None if self.divergence_bound is None
            else check_scalar(self.divergence_bound, "divergence_bound", ">0"),
            max_saved_bytes=check_scalar(self.max_saved_bytes, "max_saved_bytes", ">0"),
            max_seconds=_optional_time(self.max_seconds, "max_seconds", "a time > 0 or None"),
            check_stability=bool(self.check_stability),
            progress=None if self.progress is None else bool(self.progress))
        for name, value in values.items():
            object.__setattr__(self, name, value)


_FIELDS = tuple(f.name for f in dataclasses.fields(SimulationOptions))
_REQUIRED = tuple(f.name for f in dataclasses.fields(SimulationOptions) if f.default is dataclasses.MISSING)


def simulation_options(options: SimulationOptions | None, keywords: dict, what: str = "simulate") -> SimulationOptions:
    """The run's :class:`SimulationOptions`: ``options`` itself, or built from the caller's run keywords.

    Parameters
    ----------
    options : SimulationOptions or None
        Given by the caller (then no run keyword may be given).
    keywords : dict
        The caller's run keywords (the fields of :class:`SimulationOptions`).
    what : str
        The caller's name, for messages.

    Raises
    ------
    InvalidTypeError
        ``options`` is not a SimulationOptions, a keyword is not a field, or
        a required field (t_end, dt, n_paths, seed) is missing.
    InvalidArgumentError
        Both ``options`` and run keywords were given.

    Examples
    --------
    >>> simulation_options(None, dict(t_end=5.0, dt=0.01, n_paths=4, seed=1)).burn_in
    0.5
    """
    unknown = sorted(set(keywords) - set(_FIELDS))
    if unknown:
        raise InvalidTypeError(f"{what}: unexpected keyword argument(s) {unknown} (the run options are "
                               f"{list(_FIELDS)}, see SimulationOptions)")
    if options is not None:
        if not isinstance(options, SimulationOptions):
            raise InvalidTypeError(f"options: expected a SimulationOptions, got {type(options).__name__}")
        if keywords:
            raise InvalidArgumentError(f"{what}: expected the run options either as options= or as keywords, "
                                       f"got both (options and {sorted(keywords)})")
        return options
    missing = [name for name in _REQUIRED if name not in keywords]
    if missing:
        raise InvalidTypeError(f"{what}: missing keyword argument(s) {missing} (or give "
                               "options=SimulationOptions(...))")
    return SimulationOptions(**keywords)
