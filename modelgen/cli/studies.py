"""Design studies: ``modelgen sweep``, ``sweep-plot`` and ``map`` (:mod:`modelgen.study`; Dask
imported only there)."""

from __future__ import annotations

import argparse
from typing import Any

from ..errors import ModelgenError
from .options import (
    add_command,
    add_plant_options,
    add_strict_option,
    parse_integer,
    parse_key_value,
    strict_status,
)


def _plot_spec(text: str | None) -> tuple[str, str, str] | None:
    if text is None:
        return None
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != 3 or not all(parts):
        raise ModelgenError(f"--plot: expected XKEY,YKEY,MERIT, got {text[:80]!r}")
    return parts[0], parts[1], parts[2]


def cmd_sweep(args: argparse.Namespace) -> int:
    from ..study.keys import parse_grid, parse_random
    from ..study.sweep import sweep

    grid = [parse_grid(g) for g in args.grid or ()]
    random = [parse_random(r) for r in args.random or ()]
    samples = parse_integer(args.samples, "--samples", 1, 100_000)
    seed = parse_integer(args.seed, "--seed", 0, 2**63 - 1)
    workers = parse_integer(args.workers, "--workers", 1, 256)
    result = sweep(args.arm, args.experiment, grid=grid, random=random, samples=samples,
                   seed=seed or 0, out=args.out, experiments=args.experiments,
                   scheduler=args.scheduler, workers=workers, plot=_plot_spec(args.plot),
                   force=args.force, plant=args.plant, plant_field=args.plant_field,
                   plant_elements=args.plant_elements, linear=args.linear,
                   controller=args.controller)
    bad = sum(1 for r in result.rows if not r.get("stable"))
    return strict_status(args, result.stable, f"{bad} of {len(result.rows)} cases are")


def cmd_sweep_plot(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ..study.plot import heat_map, plot_file_name
    from ..study.table import read_table

    where = dict(parse_key_value(w, "--where") for w in args.where or ())
    ratio = parse_key_value(args.ratio, "--ratio") if args.ratio is not None else None
    path = args.output or str(Path(args.folder) / plot_file_name(args.x, args.y, args.merit))
    rows = read_table(args.folder)
    written = heat_map(rows, args.x, args.y, args.merit, path, where=where, ratio=ratio,
                       force=args.force)
    print(f"wrote {written}")
    return 0


def cmd_map(args: argparse.Namespace) -> int:
    from ..study.posture_map import posture_map

    posture_map(args.arm, args.posture_grid, out=args.out, scheduler=args.scheduler,
                workers=parse_integer(args.workers, "--workers", 1, 256), force=args.force)
    return 0


def _cluster_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="run on an existing Dask cluster (default: a local cluster)")
    p.add_argument("--workers", metavar="N",
                   help="worker processes of the local cluster (default: one per core)")


def add_commands(sub: Any) -> list[argparse.ArgumentParser]:
    """``sweep``, ``sweep-plot`` and ``map``."""
    from ..study.keys import KEY_HELP

    sw = add_command(sub, "sweep", "run an experiment over a grid of parameters on Dask: a "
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
    add_plant_options(sw, "every case's plant")
    sw.add_argument("--controller", choices=("c", "reference"), default="c",
                    help="the controller each case runs: the emitted C (default, built once "
                         "per worker and arm: the code the user compiles) or the reference "
                         "implementation")
    sw.add_argument("--linear", action="store_true",
                    help="add each case's linear prediction (linear_status, spectral_radius "
                         "of the sampled loop linearized at its fixed point); sweep-plot "
                         "marks the cells where it disagrees with the simulation")
    add_strict_option(sw)
    plot = add_command(sub, "sweep-plot", "heat map of a figure of merit over two keys of a "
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
    mp = add_command(sub, "map", "locked-joint frequencies and normalised |j_phi| over a plane "
                                 "of postures, on Dask", cmd_map)
    mp.add_argument("--posture-grid", required=True, metavar="J1=LO:HI:N,J2=LO:HI:N",
                    help="two joints and their angles [deg], N values from LO to HI")
    mp.add_argument("--out", required=True, metavar="DIR", help="output folder")
    _cluster_options(mp)
    return [sw, plot, mp]
