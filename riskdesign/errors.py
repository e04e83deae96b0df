"""Exception hierarchy of riskdesign.

Every error raised on purpose by the library derives from
:class:`RiskDesignError`, and also from the matching built-in (``ValueError``
or ``TypeError``) so that generic ``except ValueError`` code keeps working.
Messages follow the pattern ``"<name>: expected <what>, got <value>"``.
"""

from __future__ import annotations

__all__ = [
    "RiskDesignError",
    "InvalidArgumentError",
    "InvalidTypeError",
    "InvalidGraphError",
    "UnstableError",
    "ConfigError",
    "DivergenceError",
    "ResourceError",
    "OutputError",
    "TaskError",
    "RiskDesignWarning",
]


class RiskDesignError(Exception):
    """Base class of every error raised on purpose by riskdesign."""


class InvalidArgumentError(RiskDesignError, ValueError):
    """A parameter has a bad value (range, sign, option name, shape)."""


class InvalidTypeError(RiskDesignError, TypeError):
    """A parameter has the wrong type."""


class InvalidGraphError(InvalidArgumentError):
    """The weights violate Assumption 1 (symmetric, non-negative, connected ...)."""


class UnstableError(InvalidArgumentError):
    """The requested operating point lies outside the stability region S."""


class ConfigError(InvalidArgumentError):
    """An experiment configuration file is malformed; names the key path."""


class DivergenceError(RiskDesignError, ValueError):
    """A simulation diverged because its parameters lie outside S."""


class ResourceError(RiskDesignError, ValueError):
    """A request would need more memory than the limit (see :mod:`riskdesign._resources`).

    Raised before anything is allocated; the message names the knob to lower
    and how to raise the limit.
    """


class OutputError(RiskDesignError, OSError):
    """A file or folder cannot be read or written (a full disk, a read-only file system, a busy folder ...).

    The message names the path (or the ``--out`` folder) and the reason in one line.
    """


class TaskError(RiskDesignError, RuntimeError):
    """Some units of work of a run failed; the message names their keys and says what was kept.

    Raised after every other unit has finished (one failing unit never stops
    the others); ``failed`` maps each failed unit's key to its error line.
    """

    def __init__(self, message: str, failed: dict | None = None):
        super().__init__(message)
        self.failed = dict(failed or {})


class RiskDesignWarning(UserWarning):
    """A result that is valid but weaker than asked for (e.g. an unconverged design).

    The message says what happened and what to change.
    """
