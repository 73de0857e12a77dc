"""``modelgen derive``, ``show`` and ``decompose``: the equations of motion and the task's
constrained/free split."""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from ..errors import ModelgenError
from .options import add_command, parse_integer, parse_number


def cmd_derive(args: argparse.Namespace) -> int:
    import contextlib

    import numpy as np

    from ..cache import unused
    from ..model.arm import load_arm
    from ..model.derive import derive

    start = time.perf_counter()
    with unused() if args.no_cache else contextlib.nullcontext():  # nothing read or written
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
    from ..model.arm import load_arm
    from ..model.derive import derive
    from ..model.latex import equations_latex
    from ..model.measurement import measurement_text
    from ..model.readable import build_view, text_summary
    from ..output import check_file, write_file

    if args.standalone and not args.latex:
        raise ModelgenError("show: --standalone needs --latex")
    if args.compact and args.full:
        raise ModelgenError("show: give --compact or --full, not both")
    what = "LaTeX file" if args.latex else "text file"
    if args.output is not None:
        check_file(args.output, force=args.force, what=what)
    arm = load_arm(args.arm)
    model = derive(arm, symbolic_parameters=args.parameters)
    compact = True if args.compact else (False if args.full else None)
    view = build_view(model, compact=compact, simplify=args.parameters)
    text = (equations_latex(model, standalone=args.standalone, view=view) if args.latex
            else text_summary(model, view) + measurement_text(arm))
    if args.output is not None:
        out = write_file(args.output, text, force=args.force, what=what)
        print(f"wrote {out} ({len(text)} characters)")
    else:
        sys.stdout.write(text)
    return 0


def cmd_decompose(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from ..analysis.decompose import decompose
    from ..errors import ConstraintError
    from ..model.arm import load_arm
    from ..model.derive import derive
    from ..model.settings import MAX_RANGE_DEG, MAX_SAMPLES
    from ..output import check_file
    from ..pipeline import task_constraint

    range_deg = parse_number(args.range, "--range", lambda v: 0.0 < v <= MAX_RANGE_DEG,
                             f"a positive angle in degrees, at most {MAX_RANGE_DEG:g}")
    samples = parse_integer(args.samples, "--samples", 1, MAX_SAMPLES)
    threshold = parse_number(args.threshold, "--threshold", lambda v: 0.0 < v < 1.0,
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


def add_commands(sub: Any) -> list[argparse.ArgumentParser]:
    """``derive``, ``show`` and ``decompose``."""
    p = add_command(sub, "derive", "derive the equations of motion and print a summary",
                    cmd_derive, force=False)
    p.add_argument("--no-cache", action="store_true", help="derive afresh, do not use the cache")
    show = add_command(sub, "show", "print the derived equations (M, h, g, K) entry by entry, "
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
    dec = add_command(sub, "decompose", "split the coordinates into constrained and free "
                                        "subsystems (constraint-Jacobian magnitudes)",
                      cmd_decompose)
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
