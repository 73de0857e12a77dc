"""``modelgen export-fmu``: the plant of an experiment as an FMI 2.0 co-simulation FMU."""

from __future__ import annotations

import argparse
from typing import Any

from .options import add_command


def cmd_export_fmu(args: argparse.Namespace) -> int:
    from ..sim.fmu_export import export_fmu

    export_fmu(args.arm, args.output, experiment=args.experiment,
               experiments=args.experiments, force=args.force)
    return 0


def add_commands(sub: Any) -> list[argparse.ArgumentParser]:
    """``export-fmu``."""
    p = add_command(sub, "export-fmu", "the plant of an experiment (model, drives, wall, "
                                       "friction) as an FMI 2.0 co-simulation FMU",
                    cmd_export_fmu)
    p.add_argument("--experiment", metavar="NAME",
                   help="the experiment whose wall, drives and initial state are the FMU's "
                        "start values (default: the experiments file's first)")
    p.add_argument("--experiments", metavar="FILE",
                   help="experiments file (default: <arm>-experiments.yaml beside the arm)")
    p.add_argument("-o", "--output", required=True, metavar="PLANT.fmu",
                   help="the FMU file to write")
    return [p]
