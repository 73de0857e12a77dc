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
    from .model.arm import load_arm
    from .model.derive import derive
    from .model.latex import equations_latex
    from .model.readable import build_view, text_summary
    from .output import check_file, write_file

    if args.standalone and not args.latex:
        raise ModelgenError("show: --standalone needs --latex")
    if args.compact and args.full:
        raise ModelgenError("show: give --compact or --full, not both")
    what = "LaTeX file" if args.latex else "text file"
    if args.output is not None:
        check_file(args.output, force=args.force, what=what)
    model = derive(load_arm(args.arm), symbolic_parameters=args.parameters)
    compact = True if args.compact else (False if args.full else None)
    view = build_view(model, compact=compact, simplify=args.parameters)
    text = (equations_latex(model, standalone=args.standalone, view=view) if args.latex
            else text_summary(model, view))
    if args.output is not None:
        out = write_file(args.output, text, force=args.force, what=what)
        print(f"wrote {out} ({len(text)} characters)")
    else:
        sys.stdout.write(text)
    return 0


def cmd_decompose(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from .analysis.decompose import decompose
    from .errors import ConstraintError
    from .model.arm import load_arm
    from .model.derive import derive
    from .model.settings import MAX_RANGE_DEG, MAX_SAMPLES
    from .output import check_file
    from .pipeline import task_constraint

    range_deg = _number(args.range, "--range", lambda v: 0.0 < v <= MAX_RANGE_DEG,
                        f"a positive angle in degrees, at most {MAX_RANGE_DEG:g}")
    samples = _integer(args.samples, "--samples", 1, MAX_SAMPLES)
    threshold = _number(args.threshold, "--threshold", lambda v: 0.0 < v < 1.0,
                        "a number between 0 and 1 (exclusive)")
    if args.plot is not None:
        check_file(args.plot, force=args.force, suffix=".png", what="plot")
    arm = load_arm(args.arm)
    model = derive(arm)
    if args.constraint is None and arm.task.expression is None:
        raise ConstraintError(f"arm {arm.name!r}: no constraint given and the arm file has no "
                              "task.constraint (or task.plane)")
    given = {"range_deg": range_deg, "samples": samples, "threshold": threshold}
    options = replace(arm.task.decomposition, **{k: v for k, v in given.items() if v is not None})
    dec = decompose(model, task_constraint(arm, args.constraint), nominal=arm.task.nominal,
                    options=options)
    print(dec.report())
    if args.plot is not None:
        print(f"wrote {dec.plot(args.plot, force=args.force)}")
    return 0


def cmd_emit(args: argparse.Namespace) -> int:
    from .emit import emit, emit_model
    from .model.arm import load_arm
    from .model.derive import derive
    from .pipeline import build_pipeline

    arm = load_arm(args.arm)
    if arm.task.expression is None and args.constraint is None:  # no task: the model alone
        print(f"{arm.name} has no task: emitting the model functions only (M, h, g, p, J, "
              "forward dynamics)")
        written = emit_model(derive(arm), args.lang, args.out, force=args.force)
    else:
        pipe = build_pipeline(arm, constraint=args.constraint)
        written = emit(pipe.law, args.lang, args.out, force=args.force)
    for path in written:
        print(f"wrote {path}")
    return 0


def _strict(args: argparse.Namespace, stable: bool, what: str) -> int:
    """The exit code of a command that ran: 1 with ``--strict`` when a run is not stable."""
    if args.strict and not stable:
        print(f"modelgen: --strict: {what} not stable", file=sys.stderr)
        return 1
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from .sim.reproduce import DEFAULT_ARM, reproduce

    result = reproduce(args.arm or DEFAULT_ARM, out=args.out, experiments=args.experiments,
                       controller=args.controller, force=args.force,
                       convergence=not args.no_convergence, field=args.field,
                       all_coordinates=args.all_coordinates)
    bad = [n for n, v in result.verdicts.items() if not v.stable]
    return _strict(args, not bad, f"{', '.join(bad)} {'is' if len(bad) == 1 else 'are'}")


def cmd_simulate(args: argparse.Namespace) -> int:
    from .sim.reproduce import simulate_experiments

    result = simulate_experiments(args.arm, tuple(args.experiment), out=args.out or None,
                                  experiments=args.experiments, controller=args.controller,
                                  force=args.force, all_coordinates=args.all_coordinates)
    for name in dict.fromkeys(args.experiment):
        print(f"{name}: {result.verdicts[name].line()}: {result.out / (name + '.csv')}")
    bad = [n for n, v in result.verdicts.items() if not v.stable]
    return _strict(args, not bad, f"{', '.join(bad)} {'is' if len(bad) == 1 else 'are'}")


#: The keys ``linearize --set`` takes: gains over the experiment's, and the period [s] (the
#: controller's and the sample period together).
LINEAR_KEYS = ("K_tp", "K_ti", "K_fp", "K_fi", "K_v", "K_p", "period")


def cmd_linearize(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .model.arm import load_arm
    from .output import OutputFolder
    from .pipeline import build_pipeline
    from .sim.linearize import LINEAR_FILES, experiment_named, linearize

    start = time.perf_counter()
    arm = load_arm(args.arm)
    experiment = experiment_named(arm, args.experiment, args.experiments)
    out = Path(args.out) if args.out else Path("modelgen-out") / arm.name
    overrides: dict[str, float] = {}
    for item in args.set or ():
        key, value = _key_value(item, "--set")
        if key not in LINEAR_KEYS:
            raise ModelgenError(f"--set: unknown key {key!r}; expected one of "
                                f"{', '.join(LINEAR_KEYS)}")
        positive = key == "period"
        if not (value > 0 if positive else value >= 0):
            expected = "a positive period [s]" if positive else "a non-negative gain"
            raise ModelgenError(f"--set {key}: expected {expected}, got {value:g}")
        overrides[key] = value
    folder = OutputFolder(out, force=args.force)
    folder.check(LINEAR_FILES)
    lin = linearize(build_pipeline(arm), experiment, overrides=overrides)
    op = lin.operating_point
    nj = len(lin.input_names)
    print(f"{arm.name}, experiment {args.experiment}: the sampled loop linearized at T = "
          f"{1e3 * lin.period:g} ms")
    print(f"fixed point (references at t = {op.t:g} s held): "
          + ", ".join(f"{n} {np.degrees(v):.3f} deg" for n, v in
                      zip(lin.state_names[:nj], op.q[:nj], strict=True))
          + f"; f_n {op.f_n:.4g} N (f_d {op.f_d:g} N)")
    print(f"contact       {op.regime}")
    print(f"states        {len(lin.closed_loop_names)}: plant {len(lin.state_names)} (q, qd), "
          f"controller {len(lin.controller_state_names)}"
          + (f" ({', '.join(lin.controller_state_names)})" if lin.controller_state_names
             else "")
          + (f"; left out (cannot act, eigenvalue 1): {', '.join(lin.inert_states)}"
             if lin.inert_states else ""))
    print("closed-loop poles (z = eigenvalue, s = ln z / T: frequency |s|/2pi, damping "
          "-Re s/|s|):")
    print(lin.table())
    print(lin.verdict())
    for path in folder.write(lin.files()):
        print(f"wrote {path}")
    print(f"time          {time.perf_counter() - start:.2f} s")
    return 0


def _compare_fields(args: argparse.Namespace, arm: Any) -> int:
    """``modes --compare-fields``: both fields' locked-joint frequencies over the elbow."""
    from .analysis.modes_path import compare_fields, sweep_angles, sweep_joint
    from .output import check_file

    for option, given in (("--field", args.field), ("--contact", args.contact)):
        if given is not None:
            raise ModelgenError(f"{option}: not with --compare-fields (it compares both "
                                "fields of the free arm)")
    if args.plot is not None:
        check_file(args.plot, force=args.force, suffix=".png", what="plot")
    names = arm.joint_names
    posture = np.array([arm.task.nominal.get(n, 0.0) for n in names], dtype=float)
    if args.posture is not None:
        given = _posture(args.posture, names)
        posture = np.array([given.get(n, v) for n, v in zip(names, posture, strict=True)])
    joint = sweep_joint(arm)
    comparison = compare_fields(arm, joint, sweep_angles(arm, joint), posture=posture)
    print(comparison.table())
    if args.plot is not None:
        print(f"wrote {comparison.plot(args.plot, force=args.force)}")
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
    from .analysis.modes_report import modes_report
    from .model.arm import load_arm
    from .output import check_file

    wall_k = _number(args.contact, "--contact", lambda v: 0.0 < v <= 1e9,
                     "a wall stiffness in N/m, above 0 and at most 1e9")
    arm = load_arm(args.arm)
    if args.compare_fields:
        return _compare_fields(args, arm)
    for option, given in (("--plot", args.plot), ("--contact", wall_k)):
        if given is not None and arm.task.expression is None:
            raise ModelgenError(f"{option}: needs the task's constraint (the wall); "
                                f"{args.arm} has no task constraint")
    if args.plot is not None:
        check_file(args.plot, force=args.force, suffix=".png", what="plot")
    posture = None if args.posture is None else _posture(args.posture, arm.joint_names)
    report = modes_report(arm, posture=posture, field=args.field, contact=wall_k)
    print(report.text())
    if args.plot is not None:
        print(f"wrote {report.plot(args.plot, force=args.force)}")
    return 0


def cmd_import_urdf(args: argparse.Namespace) -> int:
    from .model.urdf import cmd_import_urdf as run

    return run(args.urdf, args.flex, args.output, args.force, tip=args.tip, base=args.base)


FORCE_HELP = ("overwrite files that modelgen did not write (or that changed since), and "
              "replace symbolic links (never their targets)")
CONTROLLERS = ("python", "c", "reference")
#: The elastic fields (modelgen.model.fields.FIELDS, kept here so that help needs no model).
FIELDS = ("cantilever", "beam")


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
    p.add_argument("--all-coordinates", action="store_true",
                   help="summaries, report rows and plots for every deflection coordinate "
                        "(default: those the arm file names, each link's tip deflections "
                        "and twist; a beam-field link with rod mass has many more)")
    _strict_option(p)


STRICT_HELP = ("exit 1 when a run is not stable (its verdict: not settled, contact lost, "
               "diverged, large deflection, integrator failure)")


def _strict_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--strict", action="store_true", help=STRICT_HELP)


def _add_model_commands(sub: Any) -> list[argparse.ArgumentParser]:
    """``derive``, ``show`` and ``decompose``."""
    p = _command(sub, "derive", "derive the equations of motion and print a summary", cmd_derive,
                 force=False)
    p.add_argument("--no-cache", action="store_true", help="derive afresh, do not use the cache")
    show = _command(sub, "show", "print the derived equations (M, h, g, K) entry by entry, "
                                 "as plain text or LaTeX", cmd_show)
    show.add_argument("--latex", action="store_true",
                      help="as LaTeX (default: a plain-text summary)")
    show.add_argument("--standalone", action="store_true",
                      help="with --latex: a whole document that compiles with pdflatex")
    show.add_argument("--parameters", action="store_true",
                      help="in named physical parameters (m_link3, l_e_link3, EI_y_link3, "
                           "g ...), with their table; small entries and the joint block at "
                           "zero deflection simplified (a few seconds)")
    show.add_argument("--compact", action="store_true",
                      help="every entry in intermediates with their definitions (default: "
                           "only the entries that would be large)")
    show.add_argument("--full", action="store_true",
                      help="every entry fully in the coordinates, however large")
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
    rep.add_argument("--no-convergence", action="store_true",
                     help="skip the convergence study (each experiment re-run with halved "
                          "integrator tolerances)")
    rep.add_argument("--field", choices=FIELDS,
                     help="also run the experiments with every elastic link in this field "
                          "(into OUT/FIELD) and compare both in the report: figures of merit "
                          "side by side, locked-joint frequencies over a joint sweep")
    _run_options(rep)
    sim = _command(sub, "simulate", "run named experiments of an arm's experiments file: "
                                    "derive, decompose, emit the controller in the loop, "
                                    "simulate, write CSV, plots and report.md", cmd_simulate)
    sim.add_argument("--experiment", action="append", required=True, metavar="NAME",
                     help="experiment to run (repeatable; checked before any work)")
    _run_options(sim)
    lin = _command(sub, "linearize", "the sampled closed loop of an experiment linearized "
                                     "about its fixed point: poles, spectral radius, verdict; "
                                     "linear.npz and linear.mat", cmd_linearize)
    lin.add_argument("--experiment", required=True, metavar="NAME",
                     help="the experiment whose loop (wall, drive, period, gains, references "
                          "at its end) is linearized")
    lin.add_argument("--experiments", metavar="FILE",
                     help="experiments file (default: <arm>-experiments.yaml beside the arm)")
    lin.add_argument("--set", action="append", metavar="KEY=NUMBER",
                     help="a gain over the experiment's (K_tp, K_ti, K_fp, K_fi, K_v, K_p) or "
                          "the period [s] (controller and sampling together); repeatable")
    lin.add_argument("--out", metavar="DIR",
                     help="output folder for linear.npz and linear.mat (default "
                          "./modelgen-out/<arm>/)")
    return [emit, rep, sim, lin]


def _add_other_commands(sub: Any) -> list[argparse.ArgumentParser]:
    """``modes`` and ``import-urdf``."""
    modes = _command(sub, "modes", "deflection-mode frequencies of the free arm (or against "
                                   "the wall), joints locked and with the servo in the loop",
                     cmd_modes)
    modes.add_argument("--posture", metavar="NAME=DEG,...",
                       help="joint angles [deg], each joint at most once, |DEG| <= 720 "
                            "(default: the task's nominal posture on the constraint)")
    modes.add_argument("--plot", metavar="FILE.png",
                       help="frequencies along a path on the constraint (modes numbered as "
                            "in the tables)")
    modes.add_argument("--contact", metavar="N_PER_M",
                       help="the modes against the task's wall of this normal stiffness "
                            "[N/m] (contact kept, no friction) instead of the free arm's")
    modes.add_argument("--field", choices=FIELDS,
                       help="the elastic field of every link (default: the file's; "
                            "cantilever: the paper's lumped link, beam: Euler-Bernoulli "
                            "beams with torsion, one exact element per massless rod, "
                            "elements whose nodes are coordinates for a rod with mass)")
    modes.add_argument("--compare-fields", action="store_true",
                       help="both fields' locked-joint frequencies over a sweep of the elbow "
                            "(the last joint before the last elastic link, +-90 deg about "
                            "--posture), as a table and with --plot as a plot (paper Fig. 4 "
                            "style)")
    urdf = _command(sub, "import-urdf", "turn the serial chain from a URDF link (base) to "
                                        "another (tip) into an arm description",
                    cmd_import_urdf, arm=False, force=False)
    urdf.add_argument("urdf", help="the robot's URDF file (meshes are never read)")
    urdf.add_argument("--tip", metavar="LINK",
                      help="the URDF link that ends the chain, its origin the end-effector "
                           "(needed when the tree has several end links; branches off the "
                           "chain are locked and their mass added to the link they hang on)")
    urdf.add_argument("--base", metavar="LINK",
                      help="the URDF link the chain starts from (default: the root link)")
    urdf.add_argument("--flex", metavar="FLEX.yaml",
                      help="which links are elastic, with EI, GJ and elastic lengths "
                           "(default: every link rigid)")
    urdf.add_argument("-o", "--output", required=True, metavar="ARM.yaml", help="file to write")
    urdf.add_argument("--force", action="store_true", help="overwrite an existing file")
    return [modes, urdf]


# ---- design studies: sweep, sweep-plot, map (modelgen.study; Dask imported only there) ----


def _key_value(text: str, option: str) -> tuple[str, float]:
    """``KEY=NUMBER`` for --where and --ratio."""
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise ModelgenError(f"{option}: expected KEY=NUMBER, got {text[:80]!r}")
    number = _number(value, f"{option} {key.strip()}", lambda v: True, "a number")
    assert number is not None
    return key.strip(), number


def _plot_spec(text: str | None) -> tuple[str, str, str] | None:
    if text is None:
        return None
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != 3 or not all(parts):
        raise ModelgenError(f"--plot: expected XKEY,YKEY,MERIT, got {text[:80]!r}")
    return parts[0], parts[1], parts[2]


def cmd_sweep(args: argparse.Namespace) -> int:
    from .study.keys import parse_grid, parse_random
    from .study.sweep import sweep

    grid = [parse_grid(g) for g in args.grid or ()]
    random = [parse_random(r) for r in args.random or ()]
    samples = _integer(args.samples, "--samples", 1, 100_000)
    seed = _integer(args.seed, "--seed", 0, 2**63 - 1)
    workers = _integer(args.workers, "--workers", 1, 256)
    result = sweep(args.arm, args.experiment, grid=grid, random=random, samples=samples,
                   seed=seed or 0, out=args.out, experiments=args.experiments,
                   scheduler=args.scheduler, workers=workers, plot=_plot_spec(args.plot),
                   force=args.force)
    bad = sum(1 for r in result.rows if not r.get("stable"))
    return _strict(args, result.stable, f"{bad} of {len(result.rows)} cases are")


def cmd_sweep_plot(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .study.plot import heat_map, plot_file_name
    from .study.table import read_table

    where = dict(_key_value(w, "--where") for w in args.where or ())
    ratio = _key_value(args.ratio, "--ratio") if args.ratio is not None else None
    path = args.output or str(Path(args.folder) / plot_file_name(args.x, args.y, args.merit))
    rows = read_table(args.folder)
    written = heat_map(rows, args.x, args.y, args.merit, path, where=where, ratio=ratio,
                       force=args.force)
    print(f"wrote {written}")
    return 0


def cmd_map(args: argparse.Namespace) -> int:
    from .study.posture_map import posture_map

    posture_map(args.arm, args.posture_grid, out=args.out, scheduler=args.scheduler,
                workers=_integer(args.workers, "--workers", 1, 256), force=args.force)
    return 0


def _cluster_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="run on an existing Dask cluster (default: a local cluster)")
    p.add_argument("--workers", metavar="N",
                   help="worker processes of the local cluster (default: one per core)")


def _add_study_commands(sub: Any) -> list[argparse.ArgumentParser]:
    """``sweep``, ``sweep-plot`` and ``map``."""
    from .study.keys import KEY_HELP

    sw = _command(sub, "sweep", "run an experiment over a grid of parameters on Dask: a "
                                "table of every case, resumable", cmd_sweep)
    sw.add_argument("--experiment", required=True, metavar="NAME",
                    help="the experiment of the experiments file to vary")
    sw.add_argument("--experiments", metavar="FILE",
                    help="experiments file (default: <arm>-experiments.yaml beside the arm)")
    sw.add_argument("--grid", action="append", metavar="KEY=V1,V2,...",
                    help=f"a swept key: values, or LO:HI:N (repeatable). Keys: {KEY_HELP}")
    sw.add_argument("--random", action="append", metavar="KEY=LO..HI",
                    help="a key drawn uniformly, --samples draws per grid point (repeatable)")
    sw.add_argument("--samples", metavar="N", help="random draws per grid point")
    sw.add_argument("--seed", metavar="S", help="seed of the random draws (default 0)")
    _cluster_options(sw)
    sw.add_argument("--out", required=True, metavar="DIR",
                    help="output folder: results.parquet, results.csv, cases/")
    sw.add_argument("--plot", metavar="XKEY,YKEY,MERIT",
                    help="also draw a heat map of MERIT (a column of the table; checked "
                         "before any case runs)")
    _strict_option(sw)
    plot = _command(sub, "sweep-plot", "heat map of a figure of merit over two keys of a "
                                       "sweep, the cases that are not stable marked",
                    cmd_sweep_plot, arm=False)
    plot.add_argument("folder", metavar="DIR", help="the sweep's output folder")
    plot.add_argument("--x", required=True, metavar="KEY", help="key along x")
    plot.add_argument("--y", required=True, metavar="KEY", help="key along y")
    plot.add_argument("--merit", required=True, metavar="NAME",
                      help="figure of merit (a column of results.csv, e.g. dz5_rms_0.5_1)")
    plot.add_argument("--where", action="append", metavar="KEY=VALUE",
                      help="fix another swept key (repeatable)")
    plot.add_argument("--ratio", metavar="KEY=BASE",
                      help="draw MERIT at KEY=BASE over MERIT at the other value of KEY "
                           "(e.g. K_v=0: the suppression ratio)")
    plot.add_argument("-o", "--output", metavar="FILE.png",
                      help="plot file (default DIR/<merit>-<x>-<y>.png)")
    mp = _command(sub, "map", "locked-joint frequencies and normalised |j_phi| over a plane "
                              "of postures, on Dask", cmd_map)
    mp.add_argument("--posture-grid", required=True, metavar="J1=LO:HI:N,J2=LO:HI:N",
                    help="two joints and their angles [deg], N values from LO to HI")
    mp.add_argument("--out", required=True, metavar="DIR", help="output folder")
    _cluster_options(mp)
    return [sw, plot, mp]


def build_parser() -> argparse.ArgumentParser:
    """The ``modelgen`` argument parser: one subcommand per command, each with its ``func``."""
    from ._version import __version__

    parser = argparse.ArgumentParser(
        prog="modelgen",
        description="Equations of motion and controller code for flexible robot arms.")
    parser.add_argument("--version", action="version", version=f"modelgen {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for p in (*_add_model_commands(sub), *_add_run_commands(sub), *_add_other_commands(sub),
              *_add_study_commands(sub)):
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


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``modelgen`` command; returns the exit code (2 on an error, after one line
    ``modelgen: error: ...`` on standard error; argparse's own usage errors exit 2 too;
    :data:`EXIT_BROKEN_PIPE`, quietly, when standard output's reader went away)."""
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


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
