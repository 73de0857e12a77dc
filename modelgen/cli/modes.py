"""``modelgen modes``: the deflection modes at the task's posture (:func:`modelgen.analysis.
modes_report.modes_report`), or both elastic fields compared over a sweep of the elbow."""

from __future__ import annotations

import argparse
from typing import Any

from ..errors import ModelgenError
from .options import FIELDS, add_command, parse_number, parse_posture


def _compare_fields(args: argparse.Namespace, arm: Any) -> int:
    """``modes --compare-fields``: both fields' locked-joint frequencies over the elbow."""
    import numpy as np

    from ..analysis.modes_path import compare_fields, sweep_angles, sweep_joint
    from ..output import check_file

    for option, given in (("--field", args.field), ("--contact", args.contact)):
        if given is not None:
            raise ModelgenError(f"{option}: not with --compare-fields (it compares both "
                                "fields of the free arm)")
    if args.plot is not None:
        check_file(args.plot, force=args.force, suffix=".png", what="plot")
    names = arm.joint_names
    posture = np.array([arm.task.nominal.get(n, 0.0) for n in names], dtype=float)
    if args.posture is not None:
        given = parse_posture(args.posture, names)
        posture = np.array([given.get(n, v) for n, v in zip(names, posture, strict=True)])
    joint = sweep_joint(arm)
    comparison = compare_fields(arm, joint, sweep_angles(arm, joint), posture=posture)
    print(comparison.table())
    if args.plot is not None:
        print(f"wrote {comparison.plot(args.plot, force=args.force)}")
    return 0


def cmd_modes(args: argparse.Namespace) -> int:
    from ..analysis.modes_report import modes_report
    from ..model.arm import load_arm
    from ..output import check_file

    wall_k = parse_number(args.contact, "--contact", lambda v: 0.0 < v <= 1e9,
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
    posture = None if args.posture is None else parse_posture(args.posture, arm.joint_names)
    report = modes_report(arm, posture=posture, field=args.field, contact=wall_k)
    print(report.text())
    if args.plot is not None:
        print(f"wrote {report.plot(args.plot, force=args.force)}")
    return 0


def add_commands(sub: Any) -> list[argparse.ArgumentParser]:
    """``modes``."""
    modes = add_command(sub, "modes", "deflection-mode frequencies of the free arm (or against "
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
    return [modes]
