"""``modelgen fit``: the arm's parameters identified from measured modes
(:func:`modelgen.study.fit.fit`), or the plant's from a recorded run
(:func:`modelgen.study.fit_series.fit_series`); the fitted arm (or experiments) file,
``fit.md`` and ``fit.png``."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from .options import FIELDS, add_command

#: The report and the plot, written beside the fitted arm file.
REPORT, PLOT = "fit.md", "fit.png"


def _check_outputs(args: argparse.Namespace, source: str | Path) -> Path:
    """The fitted file's path, after checking that it and the report and plot beside it can
    be written, and that it is not the file it is made from."""
    from ..output import check_file
    from ..study.fit_keys import FitError

    output = Path(args.output)
    check_file(output, force=args.force, suffix=".yaml", what="fitted file")
    if output.resolve() == Path(source).resolve():
        raise FitError(f"--output {output}: that is the input file itself; write the fitted "
                       "file beside it")
    check_file(output.parent / REPORT, force=args.force, suffix=".md", what="report")
    check_file(output.parent / PLOT, force=args.force, suffix=".png", what="plot")
    return output


def _fit_series(args: argparse.Namespace) -> int:
    """``fit --experiment``: the plant's keys from a recorded run; the fitted experiments
    file."""
    from ..errors import ExperimentError, read_user_file
    from ..model.yamlfile import load_yaml
    from ..output import write_file
    from ..sim.reproduce import experiments_file
    from ..study.fit_keys import FitError
    from ..study.fit_report import series_header_lines, series_plot, series_report_text
    from ..study.fit_series import file_keys, fit_series
    from ..study.fit_yaml import rewrite

    if args.field is not None:
        raise FitError("--field: not with --experiment (the run's plant is the arm file's)")
    if len(args.data) != 1:
        raise FitError("--data: a time-series fit takes one recorded run")
    source = Path(args.experiments) if args.experiments else experiments_file(Path(args.arm))
    output = _check_outputs(args, source)
    text = read_user_file(source, ExperimentError)
    result = fit_series(args.arm, args.experiment, args.data[0], args.fit,
                        experiments=source)
    keys = file_keys(load_yaml(source, ExperimentError), args.experiment, result)
    fitted = rewrite(text, keys, [result.estimates[k] for k in result.keys],
                     series_header_lines(result))
    for k in result.keys:
        print(f"{k:<24} {result.initial[k]:>12.6g} -> {result.estimates[k]:>12.6g} +- "
              f"{result.standard_errors[k]:.3g}")
    print(f"wrote {write_file(output, fitted, force=args.force, suffix='.yaml')}")
    print(f"wrote {series_plot(result, output.parent / PLOT, force=args.force)}")
    report = series_report_text(result, PLOT)
    print(f"wrote {write_file(output.parent / REPORT, report, force=args.force)}")
    return 0


def cmd_fit(args: argparse.Namespace) -> int:
    from ..errors import ArmError, read_user_file
    from ..output import write_file
    from ..study.fit import fit
    from ..study.fit_keys import FitError
    from ..study.fit_report import header_lines, plot, report_text
    from ..study.fit_yaml import rewrite

    if len(args.data) > 16:
        raise FitError(f"--data: at most 16 files, got {len(args.data)}")
    if args.experiment is not None:
        return _fit_series(args)
    if args.experiments is not None:
        raise FitError("--experiments: only with --experiment (a time-series fit)")
    output = _check_outputs(args, args.arm)
    folder = output.parent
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
    p.add_argument("--experiment", metavar="NAME",
                   help="the data file is a recorded run of this experiment (its CSV "
                        "columns: t, f_n, deflections, joints, <joint>_com): its commands "
                        "are replayed through the experiment's plant and the plant keys "
                        "(servo.<joint>, stiffness, mu, friction_band) fitted to the force "
                        "and deflections; the fitted file is then the experiments file")
    p.add_argument("--experiments", metavar="FILE",
                   help="experiments file (default: <arm>-experiments.yaml beside the arm)")
    p.add_argument("--field", choices=FIELDS,
                   help="the elastic field of every link in the fit (default: the file's)")
    p.add_argument("-o", "--output", metavar="FITTED.yaml", required=True,
                   help="the fitted arm file: the arm file with only the fitted numbers "
                        "changed and a header comment (data files by SHA-256, residual); "
                        f"{REPORT} and {PLOT} are written beside it")
    return [p]
