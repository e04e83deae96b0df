"""Command-line interface: ``riskdesign <command> ...`` (also ``python -m riskdesign``).

Each command is one entry ``(name, add_arguments, handler)`` in
:data:`COMMANDS`:

* ``add_arguments(parser)`` declares the command's arguments on its
  :class:`argparse.ArgumentParser`;
* ``handler(args)`` runs it, prints to stdout and returns an exit code
  (``0`` on success); its docstring's first line is the command's help.

To add a command (e.g. ``run`` or ``reproduce``) write those two functions
and append one entry.  Handlers import the numerical modules they need
themselves, so ``riskdesign --help`` stays fast.

Every :class:`~riskdesign.errors.RiskDesignError` raised by a handler
(including bad command-line values, which handlers convert with
:func:`parse_real` / :func:`parse_count`), every OS error not yet named by
a lower layer and a ``MemoryError`` are caught in :func:`guarded` and
reported as ONE line ``riskdesign: error: <message>`` on stderr with exit
code 2, the code argparse uses for usage errors.  Ctrl-C ends with one line
``riskdesign: interrupted ...`` (for ``run`` and ``reproduce``: what was
kept and how to resume) and exit code 130 (128 + SIGINT, the shell's
convention).  Warnings of riskdesign (:class:`~riskdesign.errors.RiskDesignWarning`)
are printed as one line ``riskdesign: warning: <message>``.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import re
import signal
import sys
import threading
import warnings
from typing import Callable, Iterator, NamedTuple, Sequence

from .. import __version__
from ..errors import InvalidArgumentError, InvalidTypeError, ResourceError, RiskDesignError, RiskDesignWarning

__all__ = ["main", "guarded", "build_parser", "COMMANDS", "Command", "parse_real", "parse_count"]

PROG = "riskdesign"
USAGE_ERROR = 2
#: exit code after Ctrl-C: 128 + SIGINT, as a shell reports a process killed by SIGINT
INTERRUPTED = 130
#: exit code after SIGTERM: 128 + 15
TERMINATED = 143


class Command(NamedTuple):
    """One subcommand: its name, its argument declarations and its handler."""

    name: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    handler: Callable[[argparse.Namespace], int]


# a command-line word that is a value, not an option: "-" then a digit or ".digit"
# (as in Python 3.13), or -inf/-nan.  argparse's own test up to Python 3.12
# (r"^-\d+$|^-\d*\.\d+$") misses "-1e-3" and "-.5E2", so `riskdesign f -1e-3 0.2`
# failed with "arguments are required: S2"; malformed words such as "-1e-3x"
# now reach parse_real, which names the argument.
_NEGATIVE_NUMBER = re.compile(r"^-\.?\d|^-(inf|infinity|nan)$", re.IGNORECASE)


class _OneLineErrorParser(argparse.ArgumentParser):
    """argparse parser whose usage errors are one line, like the library's errors.

    Words such as ``-1e-3`` are values, not options (no option of riskdesign
    looks like a negative number).
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        # argparse consults this (private, stable since Python 3.2) to tell values from options
        self._negative_number_matcher = _NEGATIVE_NUMBER

    def error(self, message: str):
        hint = f" (see '{self.prog} --help')"
        self.exit(USAGE_ERROR, f"{PROG}: error: {message}{hint}\n")


def parse_real(text: str, name: str) -> float:
    """A finite real number from command-line ``text``, or an error naming ``name``."""
    try:
        value = float(text)
    except ValueError:
        raise InvalidTypeError(f"{name}: expected a real number, got {text!r}") from None
    if not math.isfinite(value):
        raise InvalidArgumentError(f"{name}: expected a finite real number, got {text!r}")
    return value


def parse_count(text: str, name: str) -> int:
    """An integer >= 1 from command-line ``text``, or an error naming ``name``."""
    try:
        value = int(text)
    except ValueError:
        raise InvalidTypeError(f"{name}: expected an integer >= 1, got {text!r}") from None
    if value < 1:
        raise InvalidArgumentError(f"{name}: expected an integer >= 1, got {text!r}")
    return value


def _format(x: float) -> str:
    return f"{x:.12g}"


def _format_complex(z: complex) -> str:
    return f"{z.real: .10f} {'+' if z.imag >= 0 else '-'} {abs(z.imag):.10f}i"


# --------------------------------------------------------------------- f


def _add_f_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("s1", metavar="S1", help="lambda*tau (any real number)")
    parser.add_argument("s2", metavar="S2", help="beta*tau (any real number)")
    parser.add_argument(
        "--method", default="lyapunov", metavar="M",
        help="evaluation method: lyapunov (default, exact), quadrature or rational",
    )


def _run_f(args: argparse.Namespace) -> int:
    """Evaluate the kernel f(S1, S2) of Lemma 1 and say whether (S1, S2) is in S."""
    s1, s2 = parse_real(args.s1, "S1"), parse_real(args.s2, "S2")
    import riskdesign as rd  # lazily: keeps `riskdesign --help` fast

    value = float(rd.f(s1, s2, method=args.method))
    inside = bool(rd.in_stability_region(s1, s2))
    print(f"f({_format(s1)}, {_format(s2)}) = {_format(value)}  (method: {args.method})")
    print(f"in S: {'yes' if inside else 'no (f = inf outside S)'}")
    return 0


# ------------------------------------------------------------- stability


def _add_stability_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("s1", metavar="S1", help="lambda*tau > 0")
    parser.add_argument("s2", metavar="S2", help="beta*tau > 0")
    parser.add_argument("--k", default="6", metavar="K", help="number of rightmost roots (default 6)")


def _run_stability(args: argparse.Namespace) -> int:
    """Membership in S, stability margin and rightmost characteristic roots (tau = 1)."""
    s1, s2 = parse_real(args.s1, "S1"), parse_real(args.s2, "S2")
    k = parse_count(args.k, "--k")
    for name, value in (("S1", s1), ("S2", s2)):
        if value <= 0:  # before any work; rightmost_roots would name lam/beta
            raise InvalidArgumentError(f"{name}: expected a value > 0, got {value!r}")
    import riskdesign as rd  # lazily: keeps `riskdesign --help` fast

    inside = bool(rd.in_stability_region(s1, s2))
    margin = float(rd.stability_margin(s1, s2))
    try:
        roots = rd.rightmost_roots(s1, s2, 1.0, k=k)
    except ResourceError as exc:  # name the command-line knob, not the library's argument
        raise ResourceError(str(exc).replace("k: ", "--k: ", 1).replace("lower k,", "lower --k,")) from None
    print(f"point: s1 = {_format(s1)}, s2 = {_format(s2)}  (tau = 1, lam = s1, beta = s2)")
    print(f"in S: {'yes' if inside else 'no'}")
    print(f"stability margin: {_format(margin)}  (largest stable s1 at this s2: "
          f"{_format(float(rd.max_stable_s1(s2)))})")
    print(f"rightmost roots of s^2 + lam (beta + s) e^(-s tau)  ({len(roots)} shown):")
    for z in roots:
        print(f"  {_format_complex(complex(z))}")
    verdict = "all have Re < 0" if bool((roots.real < 0).all()) else "some have Re >= 0"
    print(f"roots: {verdict}")
    return 0


def _add_run_arguments(parser: argparse.ArgumentParser) -> None:
    from .runner import add_run_arguments

    add_run_arguments(parser)


def _run_run(args: argparse.Namespace) -> int:
    """Run a config-driven experiment: riskdesign run CONFIG --out DIR."""
    from .runner import run_command

    return run_command(args)


def _add_reproduce_arguments(parser: argparse.ArgumentParser) -> None:
    from .reproduce import add_reproduce_arguments

    add_reproduce_arguments(parser)


def _run_reproduce(args: argparse.Namespace) -> int:
    """Reproduce every figure and claim of the paper into DIR/REPORT.md."""
    from .reproduce import reproduce_command

    return reproduce_command(args)


COMMANDS: list[Command] = [
    Command("f", _add_f_arguments, _run_f),
    Command("stability", _add_stability_arguments, _run_stability),
    Command("run", _add_run_arguments, _run_run),
    Command("reproduce", _add_reproduce_arguments, _run_reproduce),
]


def build_parser(commands: Sequence[Command] = COMMANDS) -> argparse.ArgumentParser:
    """The top-level parser with one subparser per entry of ``commands``."""
    parser = _OneLineErrorParser(
        prog=PROG,
        description="Risk of collision and detachment in delayed stochastic platoons.",
    )
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_OneLineErrorParser)
    sub.required = True
    for command in commands:
        summary = (command.handler.__doc__ or "").strip().splitlines()[0]
        child = sub.add_parser(command.name, help=summary, description=summary)
        command.add_arguments(child)
        child.set_defaults(handler=command.handler)
    return parser


@contextlib.contextmanager
def _one_line_warnings():
    """riskdesign's warnings as ``riskdesign: warning: <message>`` (one line, no source excerpt)."""
    previous = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, RiskDesignWarning):
            print(f"{PROG}: warning: {' '.join(str(message).split())}", file=sys.stderr)
        else:
            previous(message, category, filename, lineno, file, line)

    warnings.showwarning = show
    try:
        yield
    finally:
        warnings.showwarning = previous


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[list]:
    """SIGTERM (``kill``, a batch system's time limit) stops the run as Ctrl-C does (main thread only).

    Python's default SIGTERM ends the process at once: ``run.json`` stayed
    ``running`` and the finished units were not named.  Raised as a
    ``KeyboardInterrupt``, the run folder records ``interrupted`` and how to
    resume.  Yields a list that is non-empty once SIGTERM arrived.
    """
    arrived: list = []
    if threading.current_thread() is not threading.main_thread():
        yield arrived
        return

    def stop(signum, frame):
        arrived.append(signum)
        raise KeyboardInterrupt("SIGTERM")

    previous = signal.signal(signal.SIGTERM, stop)
    try:
        yield arrived
    finally:
        signal.signal(signal.SIGTERM, previous)


def _interrupted_line(exc: KeyboardInterrupt) -> str:
    from .run_folder import RunInterrupted

    if isinstance(exc, RunInterrupted) and exc.args:
        return str(exc.args[0])
    detail = exc.args[0] if exc.args and isinstance(exc.args[0], str) else ""
    return f"interrupted ({detail})" if detail else "interrupted"


def _os_error_line(exc: OSError) -> str:
    reason = exc.strerror or str(exc) or type(exc).__name__
    return f"{exc.filename}: {reason}" if exc.filename else reason


def guarded(handler: Callable[[argparse.Namespace], int], args: argparse.Namespace) -> int:
    """``handler(args)``, with every error and Ctrl-C turned into one stderr line and an exit code.

    Returns the handler's code, 2 after an error (``riskdesign: error: ...``)
    or 130 after Ctrl-C (``riskdesign: interrupted ...``).
    """
    with _one_line_warnings(), _sigterm_as_interrupt() as terminated:
        try:
            return handler(args)
        except RiskDesignError as exc:
            message = " ".join(str(exc).split())  # one line, whatever the message holds
        except KeyboardInterrupt as exc:
            print(f"{PROG}: {_interrupted_line(exc)}", file=sys.stderr)
            return TERMINATED if terminated else INTERRUPTED
        except OSError as exc:  # not named by any layer yet: still one line, never a traceback
            message = _os_error_line(exc)
        except MemoryError:
            message = ("out of memory; lower the problem size, or lower RISKDESIGN_MAX_MEMORY so that such requests "
                       "are refused before they allocate")
    print(f"{PROG}: error: {message}", file=sys.stderr)
    return USAGE_ERROR


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line ``argv`` (default ``sys.argv[1:]``); return the exit code.

    Usage errors and errors of the run exit through :class:`SystemExit`
    with code 2 after one line on stderr; Ctrl-C with code 130 after one
    line (:func:`guarded`).
    """
    args = build_parser().parse_args(argv)
    code = guarded(args.handler, args)
    if code in (USAGE_ERROR, INTERRUPTED, TERMINATED):
        raise SystemExit(code)
    return code
