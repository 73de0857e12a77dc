"""``modelgen fit`` on ADAM: the four lowest locked-joint modes at six postures.

Run from anywhere (with modelgen installed)::

    python benchmarks/fit.py [--repeat N]

The data come from ADAM with link 3's and link 5's EI and link 5's tip mass changed (+5 %,
-6 %, +10 %), 0.5 % noise on the frequencies (seeded); the fit starts from the arm file's
values. One row per elastic field: the fit's median wall time, its model evaluations, the
ratio to one evaluation (the arm built and its modes solved at the six postures, measured in
the same run) and each estimate's error against the truth.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import ARM_FILE, cpu_model, load_average, median_time, nproc

TRUTH = {"link3.EI": 1.05, "link5.EI": 0.94, "link5.tip_mass": 1.10}
POSTURES = [(30.0, -30.0), (10.0, 0.0), (45.0, -60.0), (20.0, -90.0), (60.0, -45.0),
            (0.0, 30.0)]


def _data(folder: Path, field: str | None) -> tuple[Path, dict]:
    from modelgen.model.yamlfile import load_yaml
    from modelgen.study.fit_keys import resolve_keys
    from modelgen.study.fit_modal import Group, arm_of, group_states

    base = load_yaml(ARM_FILE)
    keys = resolve_keys(base, list(TRUTH))
    truth = [k.initial * TRUTH[k.key] for k in keys]
    arm = arm_of(base, keys, truth, "truth", field)
    nominal = arm.task.nominal
    groups = [Group(tuple(math.radians(t2) if j == "theta2" else math.radians(t4)
                          if j == "theta4" else float(nominal.get(j, 0.0))
                          for j in arm.joint_names), False) for t2, t4 in POSTURES]
    rng = np.random.default_rng(24)
    rows = ["theta2 [deg],theta4 [deg],mode,f [Hz]"]
    for (t2, t4), state in zip(POSTURES, group_states(arm, groups), strict=True):
        for r in range(4):
            f = state.modes.frequencies_hz[r] * (1 + 0.005 * rng.standard_normal())
            rows.append(f"{t2},{t4},{r + 1},{f:.6f}")
    path = folder / f"adam-modes-{field or 'file'}.csv"
    path.write_text("\n".join(rows) + "\n")
    return path, dict(zip(TRUTH, truth, strict=True))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    start = time.perf_counter()
    from modelgen.model.yamlfile import load_yaml
    from modelgen.study.fit import fit
    from modelgen.study.fit_data import read_modal_csv
    from modelgen.study.fit_modal import arm_of, group_states, groups_of

    print(f"{cpu_model()}, {nproc()} processors, load {load_average()}")
    print(f"{'field':<11} {'fit [s]':>8} {'evals':>6} {'one eval [s]':>13} {'ratio':>6}  "
          "errors against the truth")
    with tempfile.TemporaryDirectory() as tmp:
        for field in (None, "beam"):
            csv, truth = _data(Path(tmp), field)
            base = load_yaml(ARM_FILE)
            arm = arm_of(base, (), (), str(ARM_FILE), field)
            points = read_modal_csv(csv, arm.joint_names).points
            groups = groups_of(points, arm.joint_names, arm.task.nominal)[0]
            one, _ = median_time(lambda a=arm, g=groups: group_states(a, g), args.repeat)
            seconds, result = median_time(
                lambda c=csv, f=field: fit(ARM_FILE, c, list(TRUTH), field=f), args.repeat)
            errors = ", ".join(f"{k} {100 * (result.estimates[k] / v - 1):+.2f} % "
                               f"({abs(result.estimates[k] - v) / result.standard_errors[k]:.1f}"
                               " sigma)" for k, v in truth.items())
            print(f"{field or 'cantilever':<11} {seconds:>8.2f} {result.evaluations:>6} "
                  f"{one:>13.3f} {seconds / one:>6.1f}  {errors}")
    print(f"total {time.perf_counter() - start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
