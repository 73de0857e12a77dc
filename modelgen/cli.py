"""The ``modelgen`` command: a thin layer over the Python API."""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .errors import ModelgenError

#: The largest joint angle accepted in --posture [deg] (two turns either way).
MAX_POSTURE_DEG = 720.0


def _number(text: str | None, option: str, ok: Callable[[float], bool],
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


def _integer(text: str | None, option: str, low: int, high: int) -> int | None:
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


def _model(path: str):
    from .model.arm import load_arm
    from .model.derive import derive

    return derive(load_arm(path))


def cmd_derive(args: argparse.Namespace) -> int:
    from .model.arm import load_arm
    from .model.derive import derive

    start = time.perf_counter()
    arm = load_arm(args.arm)
    model = derive(arm, use_cache=not args.no_cache)
    seconds = time.perf_counter() - start
    n = model.n
    print(f"arm           {arm.name} ({args.arm})")
    print(f"coordinates   {n}: {', '.join(model.coordinates)}")
    print(f"  joints      {model.n_joints}: {', '.join(model.joint_names)}")
    print(f"  deflections {len(model.deflection_names)}: {', '.join(model.deflection_names)}")
    print(f"stations      {', '.join(model.station_names)}")
    print(f"{'quantity':<24}{'size':>8}{'CasADi ops':>12}")
    sizes = {"mass_matrix": f"{n}x{n}", "bias_vector": f"{n}", "gravity_vector": f"{n}",
             "stiffness_matrix": f"{n}x{n}", "end_effector_position": "3",
             "end_effector_jacobian": f"3x{n}"}
    ops = model.operation_counts()
    for key, size in sizes.items():
        print(f"{key:<24}{size:>8}{ops[key]:>12}")
    print(f"symbolic program {len(model.symbolic.definitions)} intermediates, "
          f"{model.symbolic.operation_count()} SymPy operations")
    p0 = model.end_effector_position(np.zeros(n))
    print(f"end-effector at q = 0: ({p0[0]:.4f}, {p0[1]:.4f}, {p0[2]:.4f}) m")
    source = "loaded from cache" if model.from_cache else "derived"
    print(f"time          {seconds:.3f} s ({source})")
    return 0


def cmd_show(args: argparse.Namespace) -> int:
    from .model.latex import equations_latex
    from .output import check_file, write_file

    if not args.latex:
        raise ModelgenError("show: choose an output format (only --latex for now)")
    if args.output is not None:
        check_file(args.output, force=args.force, what="LaTeX file")
    text = equations_latex(_model(args.arm), compact=args.compact)
    if args.output is not None:
        out = write_file(args.output, text, force=args.force, what="LaTeX file")
        print(f"wrote {out} ({len(text)} characters)")
    else:
        sys.stdout.write(text)
    return 0


def cmd_decompose(args: argparse.Namespace) -> int:
    from .analysis.decompose import decompose
    from .model.settings import MAX_RANGE_DEG, MAX_SAMPLES
    from .output import check_file

    range_deg = _number(args.range, "--range", lambda v: 0.0 < v <= MAX_RANGE_DEG,
                        f"a positive angle in degrees, at most {MAX_RANGE_DEG:g}")
    samples = _integer(args.samples, "--samples", 1, MAX_SAMPLES)
    threshold = _number(args.threshold, "--threshold", lambda v: 0.0 < v < 1.0,
                        "a number between 0 and 1 (exclusive)")
    if args.plot is not None:
        check_file(args.plot, force=args.force, suffix=".png", what="plot")
    model = _model(args.arm)
    dec = decompose(model, args.constraint, range_deg=range_deg, samples=samples,
                    threshold=threshold)
    print(dec.report())
    if args.plot is not None:
        print(f"wrote {dec.plot(args.plot, force=args.force)}")
    return 0


def cmd_emit(args: argparse.Namespace) -> int:
    from .emit import emit
    from .pipeline import build_pipeline

    pipe = build_pipeline(args.arm, constraint=args.constraint)
    for path in emit(pipe.law, args.lang, args.out, force=args.force):
        print(f"wrote {path}")
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from .sim.reproduce import DEFAULT_ARM, reproduce

    reproduce(args.arm or DEFAULT_ARM, out=args.out, experiments=args.experiments,
              controller=args.controller, force=args.force)
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    from .sim.reproduce import reproduce

    out = args.out or None
    result = reproduce(args.arm, out=out, experiments=args.experiments,
                       controller=args.controller, only=tuple(args.experiment),
                       force=args.force)
    for name in args.experiment:
        print(f"{name}: {result.out / (name + '.csv')}")
    return 0


def _posture(text: str, joints: tuple[str, ...]) -> dict[str, float]:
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


def cmd_modes(args: argparse.Namespace) -> int:
    from .analysis.constraint import static_deflection
    from .analysis.modes import deflection_modes, servo_gains
    from .analysis.modes_path import modes_along
    from .output import check_file
    from .pipeline import build_pipeline

    if args.plot is not None:
        check_file(args.plot, force=args.force, suffix=".png", what="plot")
    pipe = build_pipeline(args.arm)
    model = pipe.model
    nj = model.n_joints
    theta = np.array(pipe.decomposition.nominal, dtype=float)[:nj]
    if args.posture is not None:
        given = _posture(args.posture, model.joint_names)
        theta = np.array([given.get(n, t) for n, t in zip(model.joint_names, theta,
                                                           strict=True)])
    q = np.concatenate([theta, static_deflection(model, theta)])
    servo = servo_gains(model)
    angles = ", ".join(f"{n} {np.degrees(v):.2f}" for n, v in zip(model.joint_names, q[:nj],
                                                                  strict=True))
    print(f"posture ({angles} deg), deflections static under gravity")
    print(deflection_modes(model, q).table())
    print()
    print(deflection_modes(model, q, servo=servo).table())
    if args.plot is not None:
        along = modes_along(model, pipe.decomposition.path_q, servo=servo,
                            s=pipe.decomposition.path_s, s_label=pipe.decomposition.path_label)
        print(f"wrote {along.plot(args.plot, force=args.force)}")
    return 0


def cmd_import_urdf(args: argparse.Namespace) -> int:
    from .model.urdf import cmd_import_urdf as run

    return run(args.urdf, args.flex, args.output, args.force)


FORCE_HELP = ("overwrite files that modelgen did not write (or that changed since), and "
              "replace symbolic links (never their targets)")
CONTROLLERS = ("python", "c", "reference")


def _command(sub: Any, name: str, summary: str, func: Callable[[argparse.Namespace], int], *,
             arm: bool = True, force: bool = True) -> argparse.ArgumentParser:
    """A subcommand running ``func``, with the positional arm file and ``--force`` unless told
    otherwise (``--force`` is added last, after what the caller adds, by :func:`_finish`)."""
    p = sub.add_parser(name, help=summary)
    if arm:
        p.add_argument("arm", help="arm description (YAML)")
    p.set_defaults(func=func, _force=force)
    return p


def _finish(p: argparse.ArgumentParser) -> None:
    """Add ``--force`` to a subcommand made by :func:`_command` with ``force=True``."""
    if p.get_default("_force"):
        p.add_argument("--force", action="store_true", help=FORCE_HELP)


def _run_options(p: argparse.ArgumentParser) -> None:
    """The options ``reproduce`` and ``simulate`` share: the experiments file, the output
    folder and the controller in the loop."""
    p.add_argument("--experiments", metavar="FILE",
                   help="experiments file (default: <arm>-experiments.yaml beside the arm)")
    p.add_argument("--out", metavar="DIR", help="output folder (default ./modelgen-out/<arm>/)")
    p.add_argument("--controller", choices=CONTROLLERS, default="python",
                   help="controller in the loop: the emitted Python (default), the emitted C "
                        "through ctypes, or the reference implementation")


def _add_model_commands(sub: Any) -> list[argparse.ArgumentParser]:
    """``derive``, ``show`` and ``decompose``."""
    p = _command(sub, "derive", "derive the equations of motion and print a summary", cmd_derive,
                 force=False)
    p.add_argument("--no-cache", action="store_true", help="derive afresh, do not use the cache")
    show = _command(sub, "show", "write the derived equations (M, K, g, h)", cmd_show)
    show.add_argument("--latex", action="store_true", help="as LaTeX")
    show.add_argument("--compact", action="store_true",
                      help="in intermediate quantities with their definitions (much shorter)")
    show.add_argument("-o", "--output", metavar="FILE",
                      help="file to write (default: standard output)")
    dec = _command(sub, "decompose", "split the coordinates into constrained and free "
                                     "subsystems (constraint-Jacobian magnitudes)", cmd_decompose)
    dec.add_argument("--constraint", help="phi(x, y, z, t) = 0 as an expression, e.g. "
                                          "'y - 0.375' (default: the arm file's task section)")
    dec.add_argument("--threshold", metavar="T",
                     help="free below this normalised |j_phi|, 0 < T < 1 (default 0.05)")
    dec.add_argument("--range", metavar="DEG",
                     help="sampled joint range around the nominal posture [deg], "
                          "0 < DEG <= 180 (default 20)")
    dec.add_argument("--samples", metavar="N",
                     help="number of sampled configurations, 1 to 100000 (default 200)")
    dec.add_argument("--plot", metavar="FILE.png",
                     help="draw j_phi along a path on the constraint")
    return [p, show, dec]


def _add_run_commands(sub: Any) -> list[argparse.ArgumentParser]:
    """``emit``, ``reproduce`` and ``simulate``."""
    emit = _command(sub, "emit", "emit the controller and model functions as C or Python",
                    cmd_emit)
    emit.add_argument("--lang", required=True, choices=["c", "python"], help="target language")
    emit.add_argument("--out", required=True, metavar="DIR", help="output folder")
    emit.add_argument("--constraint", help="phi(x, y, z, t) = 0 (default: the arm file's task)")
    rep = _command(sub, "reproduce", "the paper end to end: derive, decompose, emit, compile, "
                                     "check and run the three experiments", cmd_reproduce,
                   arm=False)
    rep.add_argument("--arm", help="arm description (default: arms/adam.yaml)")
    _run_options(rep)
    sim = _command(sub, "simulate", "run experiments of an arm's experiments file",
                   cmd_simulate)
    sim.add_argument("--experiment", action="append", required=True, metavar="NAME",
                     help="experiment to run (repeatable)")
    _run_options(sim)
    return [emit, rep, sim]


def _add_other_commands(sub: Any) -> list[argparse.ArgumentParser]:
    """``modes`` and ``import-urdf``."""
    modes = _command(sub, "modes", "deflection-mode frequencies, joints locked and with the "
                                   "servo in the loop", cmd_modes)
    modes.add_argument("--posture", metavar="NAME=DEG,...",
                       help="joint angles [deg], each joint at most once, |DEG| <= 720 "
                            "(default: the task's nominal posture on the constraint)")
    modes.add_argument("--plot", metavar="FILE.png",
                       help="frequencies along a path on the constraint")
    urdf = _command(sub, "import-urdf", "turn a URDF serial chain into an arm description",
                    cmd_import_urdf, arm=False, force=False)
    urdf.add_argument("urdf", help="the robot's URDF file")
    urdf.add_argument("--flex", required=True, metavar="FLEX.yaml",
                      help="which links are elastic, with EI, GJ and elastic lengths")
    urdf.add_argument("-o", "--output", required=True, metavar="ARM.yaml", help="file to write")
    urdf.add_argument("--force", action="store_true", help="overwrite an existing file")
    return [modes, urdf]


def build_parser() -> argparse.ArgumentParser:
    """The ``modelgen`` argument parser: one subcommand per command, each with its ``func``."""
    from ._version import __version__

    parser = argparse.ArgumentParser(
        prog="modelgen",
        description="Equations of motion and controller code for flexible robot arms.")
    parser.add_argument("--version", action="version", version=f"modelgen {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for p in (*_add_model_commands(sub), *_add_run_commands(sub), *_add_other_commands(sub)):
        _finish(p)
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


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``modelgen`` command; returns the exit code (2 on an error, after one line
    ``modelgen: error: ...`` on standard error; argparse's own usage errors exit 2 too)."""
    import logging

    logging.basicConfig(level=logging.WARNING, format="modelgen: %(levelname)s: %(message)s")
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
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


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
