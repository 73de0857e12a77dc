"""The ``modelgen`` command: a thin layer over the Python API.

One module per group of commands, each with its commands' functions and an ``add_commands``
that adds their subcommands: :mod:`~modelgen.cli.equations` (derive, show, decompose),
:mod:`~modelgen.cli.runs` (emit, reproduce, simulate, linearize), :mod:`~modelgen.cli.fmu`
(export-fmu), :mod:`~modelgen.cli.modes`, :mod:`~modelgen.cli.fit`,
:mod:`~modelgen.cli.urdf` (import-urdf), :mod:`~modelgen.cli.studies` (sweep, sweep-plot,
map) and :mod:`~modelgen.cli.view` (view); :mod:`~modelgen.cli.options` holds what they
share. The heavy libraries are imported inside the commands, so that the help stays fast."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from ..errors import ModelgenError
from . import equations, fit, fmu, modes, runs, studies, urdf, view
from .options import add_force


def build_parser() -> argparse.ArgumentParser:
    """The ``modelgen`` argument parser: one subcommand per command, each with its ``func``."""
    from .._version import __version__

    parser = argparse.ArgumentParser(
        prog="modelgen",
        description="Equations of motion and controller code for flexible robot arms.")
    parser.add_argument("--version", action="version", version=f"modelgen {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for group in (equations, runs, fmu, modes, fit, urdf, studies, view):
        for p in group.add_commands(sub):
            add_force(p)
    return parser


def _os_message(exc: OSError) -> str:
    """``<file>: <problem>`` for an OSError (its text when it names no file)."""
    problem = exc.strerror or str(exc) or type(exc).__name__
    files = [str(f) for f in (exc.filename, exc.filename2) if f is not None]
    return f"{' -> '.join(files)}: {problem}" if files else problem


def _one_line(message: str) -> str:
    """A message on one line (its lines joined with "; ")."""
    lines = [line.strip() for line in message.splitlines() if line.strip()]
    return "; ".join(lines) if lines else "unknown error"


#: The exit status when the reader of standard output went away (``modelgen ... | head``):
#: 128 + SIGPIPE, as a shell reports a command ended by it.
EXIT_BROKEN_PIPE = 141


def _broken_pipe() -> int:
    """Standard output's reader is gone: point standard output at the null device (so that
    the interpreter's last flush cannot fail again) and return :data:`EXIT_BROKEN_PIPE`,
    quietly."""
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):  # no file descriptor behind sys.stdout
        pass
    return EXIT_BROKEN_PIPE


#: Environment variables set (where unset) before a command imports NumPy: its bundled
#: OpenBLAS on one thread. modelgen's matrices are small (tens of rows), where the library's
#: thread pool only adds the cost of waking and spinning its threads (about a tenth of the
#: processor time of a warm ``simulate``); a value already set is kept.
SINGLE_THREADED = {"OPENBLAS_NUM_THREADS": "1"}


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``modelgen`` command; returns the exit code (2 on an error, after one line
    ``modelgen: error: ...`` on standard error; argparse's own usage errors exit 2 too;
    :data:`EXIT_BROKEN_PIPE`, quietly, when standard output's reader went away)."""
    import os

    if "numpy" not in sys.modules:  # too late once NumPy is loaded
        for name, value in SINGLE_THREADED.items():
            os.environ.setdefault(name, value)
    try:
        return _main(argv)
    except BrokenPipeError:
        return _broken_pipe()


def _main(argv: Sequence[str] | None) -> int:
    """:func:`main` without the broken pipe (which may come from any print, and from the
    last flush, done here)."""
    import logging

    logging.basicConfig(level=logging.WARNING, format="modelgen: %(levelname)s: %(message)s")
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv:
        parser.print_help()
        sys.stdout.flush()
        return 0
    args = parser.parse_args(argv)
    try:
        status = int(args.func(args) or 0)
        sys.stdout.flush()
        return status
    except BrokenPipeError:
        raise
    except ModelgenError as exc:
        message = str(exc)
    except OSError as exc:
        message = _os_message(exc)
    except RecursionError:
        message = "the input is nested too deeply to process"
    except MemoryError:
        message = "out of memory: the input asks for more than this machine can hold"
    except ValueError as exc:
        message = f"invalid value: {exc}" if str(exc) else "invalid value"
    except KeyboardInterrupt:
        print("modelgen: interrupted", file=sys.stderr)
        return 130
    print(f"modelgen: error: {_one_line(message)}", file=sys.stderr)
    return 2
