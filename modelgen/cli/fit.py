"""``modelgen fit``: the arm's parameters identified from measured modes
(:func:`modelgen.study.fit.fit`); the fitted arm file, ``fit.md`` and ``fit.png``."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from .options import FIELDS, add_command

#: The report and the plot, written beside the fitted arm file.
REPORT, PLOT = "fit.md", "fit.png"


def cmd_fit(args: argparse.Namespace) -> int:
    from ..errors import ArmError, read_user_file
    from ..output import check_file, write_file
    from ..study.fit import fit
    from ..study.fit_keys import FitError
    from ..study.fit_report import header_lines, plot, report_text
    from ..study.fit_yaml import rewrite

    if len(args.data) > 16:
        raise FitError(f"--data: at most 16 files, got {len(args.data)}")
    output = Path(args.output)
    folder = output.parent
    check_file(output, force=args.force, suffix=".yaml", what="fitted arm file")
    if output.resolve() == Path(args.arm).resolve():
        raise FitError(f"-o {output}: that is the arm file itself; write the fitted file "
                       "beside it")
    check_file(folder / REPORT, force=args.force, suffix=".md", what="report")
    check_file(folder / PLOT, force=args.force, suffix=".png", what="plot")
    text = read_user_file(args.arm, ArmError)
    result = fit(args.arm, args.data, args.fit, field=args.field)
    fitted = rewrite(text, result.fit_keys, [result.estimates[k] for k in result.keys],
                     header_lines(result))
    print(result.table())
    print(f"wrote {write_file(output, fitted, force=args.force, suffix='.yaml')}")
    print(f"wrote {plot(result, folder / PLOT, force=args.force)}")
    print(f"wrote {write_file(folder / REPORT, report_text(result, PLOT), force=args.force)}")
    return 0


def add_commands(sub: Any) -> list[argparse.ArgumentParser]:
    """``fit``."""
    p = add_command(sub, "fit", "identify the arm's parameters from measured modes "
                                "(frequencies and damping ratios at postures)", cmd_fit)
    p.add_argument("--data", metavar="FILE.csv", action="append", required=True,
                   help="modal data: one row per measured mode, columns 'theta2 [deg]' ... "
                        "(the posture; joints not given at the task's nominal posture), "
                        "'f [Hz]', optionally 'zeta', 'mode' and 'condition' (locked or "
                        "servo); see docs/fit.md; repeat for several files")
    p.add_argument("--fit", metavar="KEY[,KEY...]", required=True,
                   help="the arm numbers to identify, as sweep keys: link3.EI, link3.EI.y, "
                        "link3.GJ, link5.tip_mass, link3.damping_ratio, "
                        "theta1.drive_inertia, Lambda.theta2 ...")
    p.add_argument("--field", choices=FIELDS,
                   help="the elastic field of every link in the fit (default: the file's)")
    p.add_argument("-o", "--output", metavar="FITTED.yaml", required=True,
                   help="the fitted arm file: the arm file with only the fitted numbers "
                        "changed and a header comment (data files by SHA-256, residual); "
                        f"{REPORT} and {PLOT} are written beside it")
    return [p]
