"""What the commands share: checked numbers, postures and ``KEY=NUMBER`` items from the
command line, the subcommands' common options and the exit status of ``--strict``."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable
from typing import Any

from ..errors import ModelgenError

#: The largest joint angle accepted in --posture [deg] (two turns either way).
MAX_POSTURE_DEG = 720.0


def parse_number(text: str | None, option: str, ok: Callable[[float], bool],
                 expected: str) -> float | None:
    """The value of a numeric option (None when not given): a finite number for which ``ok``
    holds, else a ModelgenError naming the option."""
    if text is None:
        return None
    try:
        value = float(text)
    except ValueError:
        raise ModelgenError(f"{option}: {text!r} is not a number; expected {expected}") from None
    if not math.isfinite(value) or not ok(value):
        raise ModelgenError(f"{option}: expected {expected}, got {text.strip()}")
    return value


def parse_integer(text: str | None, option: str, low: int, high: int) -> int | None:
    """The value of an integer option (None when not given), within [low, high]."""
    if text is None:
        return None
    expected = f"an integer from {low} to {high}"
    try:
        value = int(text.strip(), 10)
    except ValueError:
        raise ModelgenError(f"{option}: {text!r} is not an integer; expected {expected}"
                            ) from None
    if not low <= value <= high:
        raise ModelgenError(f"{option}: expected {expected}, got {text.strip()}")
    return value


def parse_key_value(text: str, option: str) -> tuple[str, float]:
    """``KEY=NUMBER`` for --where, --ratio and --set."""
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise ModelgenError(f"{option}: expected KEY=NUMBER, got {text[:80]!r}")
    number = parse_number(value, f"{option} {key.strip()}", lambda v: True, "a number")
    assert number is not None
    return key.strip(), number


def parse_posture(text: str, joints: tuple[str, ...]) -> dict[str, float]:
    """``theta1=0,theta2=30`` [deg] -> {name: rad}: comma-separated NAME=DEGREES items, each
    joint at most once, no empty items, finite angles within +-:data:`MAX_POSTURE_DEG`."""
    if not text.strip():
        raise ModelgenError(f"--posture: empty; expected NAME=DEGREES items separated by "
                            f"commas, NAME one of {', '.join(joints)}")
    out: dict[str, float] = {}
    for item in (part.strip() for part in text.split(",")):
        if not item:
            raise ModelgenError(f"--posture: empty item in {text!r}; expected NAME=DEGREES "
                                "items separated by single commas")
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or name not in joints:
            raise ModelgenError(f"--posture: expected NAME=DEGREES with NAME one of "
                                f"{', '.join(joints)}, got {item!r}")
        if name in out:
            raise ModelgenError(f"--posture: {name} is given twice")
        try:
            degrees = float(value)
        except ValueError:
            raise ModelgenError(f"--posture: {name}: {value.strip()!r} is not a number "
                                "(degrees)") from None
        if not math.isfinite(degrees) or abs(degrees) > MAX_POSTURE_DEG:
            raise ModelgenError(f"--posture: {name}: expected a finite angle in degrees within "
                                f"+-{MAX_POSTURE_DEG:g}, got {value.strip()}")
        out[name] = math.radians(degrees)
    return out


def strict_status(args: argparse.Namespace, stable: bool, what: str) -> int:
    """The exit code of a command that ran: 1 with ``--strict`` when a run is not stable."""
    if args.strict and not stable:
        print(f"modelgen: --strict: {what} not stable", file=sys.stderr)
        return 1
    return 0


FORCE_HELP = ("overwrite files that modelgen did not write (or that changed since), and "
              "replace symbolic links (never their targets)")
#: The controllers in the loop (modelgen.sim.controllers.CONTROLLERS, kept here so that help
#: needs no simulation).
CONTROLLERS = ("python", "c", "reference")
#: The elastic fields (modelgen.model.fields.FIELDS, kept here so that help needs no model).
FIELDS = ("cantilever", "beam")


def add_command(sub: Any, name: str, summary: str, func: Callable[[argparse.Namespace], int],
                *, arm: bool = True, force: bool = True) -> argparse.ArgumentParser:
    """A subcommand running ``func``, with the positional arm file and ``--force`` unless told
    otherwise (``--force`` is added last, after what the caller adds, by :func:`add_force`)."""
    p = sub.add_parser(name, help=summary)
    if arm:
        p.add_argument("arm", help="arm description (YAML)")
    p.set_defaults(func=func, _force=force)
    return p


def add_force(p: argparse.ArgumentParser) -> None:
    """Add ``--force`` to a subcommand made by :func:`add_command` with ``force=True``."""
    if p.get_default("_force"):
        p.add_argument("--force", action="store_true", help=FORCE_HELP)


def add_run_options(p: argparse.ArgumentParser) -> None:
    """The options ``reproduce`` and ``simulate`` share: the experiments file, the output
    folder and the controller in the loop."""
    p.add_argument("--experiments", metavar="FILE",
                   help="experiments file (default: <arm>-experiments.yaml beside the arm)")
    p.add_argument("--out", metavar="DIR", help="output folder (default ./modelgen-out/<arm>/)")
    p.add_argument("--controller", choices=CONTROLLERS, default="python",
                   help="controller in the loop: the emitted Python (default), the emitted C "
                        "through ctypes, or the reference implementation")
    p.add_argument("--all-coordinates", action="store_true",
                   help="summaries, report rows and plots for every deflection coordinate "
                        "(default: those the arm file names, each link's tip deflections "
                        "and twist; a beam-field link with rod mass has many more)")
    p.add_argument("--no-view", action="store_true",
                   help="do not write <experiment>.html (each run replayed in the 3-D view, "
                        "with plotly.min.js beside them) next to each plot")
    add_strict_option(p)


def add_plant_options(p: argparse.ArgumentParser, role: str) -> None:
    """``--plant``, ``--plant-field`` and ``--plant-elements``: the plant another model than
    the controller's (``role`` says what it is for, in the help)."""
    p.add_argument("--plant", metavar="ARM2.yaml",
                   help=f"{role} from another description of the same arm (same joints; "
                        "other or more elastic coordinates); the controller from ARM")
    p.add_argument("--plant-field", choices=FIELDS,
                   help=f"{role} with every elastic link in this field (the controller stays "
                        "in the arm file's)")
    p.add_argument("--plant-elements", type=int, metavar="N",
                   help="the plant's beam elements per rod with mass (only with "
                        "--plant-field beam)")


STRICT_HELP = ("exit 1 when a run is not stable (its verdict: not settled, contact lost, "
               "diverged, large deflection, integrator failure)")


def add_strict_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--strict", action="store_true", help=STRICT_HELP)
