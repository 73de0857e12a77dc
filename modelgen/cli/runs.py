"""``modelgen emit``, ``reproduce``, ``simulate`` and ``linearize``: the controller emitted and
run in the loop."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from ..errors import ModelgenError
from .options import (
    FIELDS,
    add_command,
    add_plant_options,
    add_run_options,
    parse_key_value,
    strict_status,
)


def cmd_emit(args: argparse.Namespace) -> int:
    from ..emit import emit, emit_model
    from ..model.arm import load_arm
    from ..model.derive import derive
    from ..pipeline import build_pipeline

    arm = load_arm(args.arm)
    if arm.task.expression is None and args.constraint is None:  # no task: the model alone
        print(f"{arm.name} has no task: emitting the model functions only (M, h, g, p, J, "
              "forward dynamics)")
        written = emit_model(derive(arm), args.lang, args.out, force=args.force,
                             precision=args.precision, mcu=True)
    else:
        pipe = build_pipeline(arm, constraint=args.constraint)
        written = emit(pipe.law, args.lang, args.out, force=args.force,
                       precision=args.precision, mcu=True)
    for path in written:
        print(f"wrote {path}")
    if args.lang == "c":
        print(_mcu_summary(Path(args.out) / "manifest.json"))
    return 0


def _mcu_summary(manifest: Path) -> str:
    """One line on the Cortex-M4F build the manifest records (or why there is none)."""
    import json

    report = json.loads(manifest.read_text(encoding="utf-8")).get("cortex_m4f")
    if report is None:
        return "cortex-m4f   arm-none-eabi-gcc not on PATH: no microcontroller build recorded"
    if "error" in report:
        return f"cortex-m4f   build failed: {report['error']}"
    stack = report.get("stack_bytes", {})
    worst = max(stack, key=stack.get) if stack else "?"
    return (f"cortex-m4f   text {report.get('text_bytes', '?')} bytes, worst stack "
            f"{stack.get(worst, '?')} bytes ({worst}); recorded in manifest.json")


def cmd_reproduce(args: argparse.Namespace) -> int:
    from ..sim.reproduce import DEFAULT_ARM, reproduce

    result = reproduce(args.arm or DEFAULT_ARM, out=args.out, experiments=args.experiments,
                       controller=args.controller, force=args.force,
                       convergence=not args.no_convergence, field=args.field,
                       all_coordinates=args.all_coordinates, plant=args.plant,
                       plant_field=args.plant_field, plant_elements=args.plant_elements,
                       plant_check=not args.no_plant_check)
    if not args.no_view:
        from .view import write_run_views

        write_run_views(result.pipeline.model, result.out, list(result.results),
                        experiments=result.experiments, force=args.force)
    bad = [n for n, v in result.verdicts.items() if not v.stable]
    return strict_status(args, not bad, f"{', '.join(bad)} {'is' if len(bad) == 1 else 'are'}")


def cmd_simulate(args: argparse.Namespace) -> int:
    from ..sim.reproduce import simulate_experiments

    result = simulate_experiments(args.arm, tuple(args.experiment), out=args.out or None,
                                  experiments=args.experiments, controller=args.controller,
                                  force=args.force, all_coordinates=args.all_coordinates,
                                  plant=args.plant, plant_field=args.plant_field,
                                  plant_elements=args.plant_elements)
    for name in dict.fromkeys(args.experiment):
        print(f"{name}: {result.verdicts[name].line()}: {result.out / (name + '.csv')}")
    plant = args.plant or args.plant_field or args.plant_elements
    if not args.no_view and plant:
        print("views not written: the runs are of another plant model than the arm file's")
    elif not args.no_view:
        from .view import write_run_views

        write_run_views(result.pipeline.model, result.out, list(dict.fromkeys(args.experiment)),
                        experiments=result.experiments, force=args.force)
    bad = [n for n, v in result.verdicts.items() if not v.stable]
    return strict_status(args, not bad, f"{', '.join(bad)} {'is' if len(bad) == 1 else 'are'}")


#: The keys ``linearize --set`` takes: gains over the experiment's, and the period [s] (the
#: controller's and the sample period together).
LINEAR_KEYS = ("K_tp", "K_ti", "K_fp", "K_fi", "K_v", "K_p", "period")


def cmd_linearize(args: argparse.Namespace) -> int:
    from pathlib import Path

    import numpy as np

    from ..model.arm import load_arm
    from ..output import OutputFolder
    from ..pipeline import build_pipeline
    from ..sim.linearization import LINEAR_FILES
    from ..sim.linearize import experiment_named, linearize

    start = time.perf_counter()
    arm = load_arm(args.arm)
    experiment = experiment_named(arm, args.experiment, args.experiments)
    out = Path(args.out) if args.out else Path("modelgen-out") / arm.name
    overrides: dict[str, float] = {}
    for item in args.set or ():
        key, value = parse_key_value(item, "--set")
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
    plant = _linear_plant(arm, args)
    lin = linearize(build_pipeline(arm), experiment, overrides=overrides, plant=plant)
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


def _linear_plant(arm: Any, args: argparse.Namespace) -> Any:
    """``linearize``'s plant when ``--plant*`` make it another model: (model, sensor map),
    the map printed; else None."""
    from ..model.derive import derive
    from ..sim.plant_model import plant_arm, sensor_map

    plant = plant_arm(arm, plant=args.plant, field=args.plant_field,
                      elements=args.plant_elements)
    if plant is None:
        return None
    sensors = sensor_map(arm, plant)
    print(f"the plant: {plant.name}, {len(plant.coordinates)} coordinates; the controller "
          "senses:")
    for line in sensors.lines:
        print(f"  {line}")
    return derive(plant), sensors


def add_commands(sub: Any) -> list[argparse.ArgumentParser]:
    """``emit``, ``reproduce``, ``simulate`` and ``linearize``."""
    emit = add_command(sub, "emit", "emit the controller and model functions as C or Python",
                       cmd_emit)
    emit.add_argument("--lang", required=True, choices=["c", "python"], help="target language")
    emit.add_argument("--out", required=True, metavar="DIR", help="output folder")
    emit.add_argument("--constraint", help="phi(x, y, z, t) = 0 (default: the arm file's task)")
    emit.add_argument("--precision", choices=["double", "single"], default="double",
                      help="C only: every real a double (default) or a float (sinf, cosf, "
                           "f-suffixed literals, for single-precision FPUs)")
    rep = add_command(sub, "reproduce", "the paper end to end: derive, decompose, emit, compile, "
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
    add_plant_options(rep, "the paper's check: the experiments again against the plant")
    rep.add_argument("--no-plant-check", action="store_true",
                     help="skip the paper's check against the arm's precise plant "
                          "(<arm>-plant.yaml beside the arm file, run by default where it "
                          "exists)")
    add_run_options(rep)
    sim = add_command(sub, "simulate", "run named experiments of an arm's experiments file: "
                                       "derive, decompose, emit the controller in the loop, "
                                       "simulate, write CSV, plots and report.md", cmd_simulate)
    sim.add_argument("--experiment", action="append", required=True, metavar="NAME",
                     help="experiment to run (repeatable; checked before any work)")
    add_plant_options(sim, "the plant")
    add_run_options(sim)
    lin = add_command(sub, "linearize", "the sampled closed loop of an experiment linearized "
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
    add_plant_options(lin, "the linearized plant")
    return [emit, rep, sim, lin]
