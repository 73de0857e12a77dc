"""The two design studies shipped with modelgen, as ``modelgen sweep`` runs them; writes their
pictures into ``docs/studies/``.

Run from anywhere (with modelgen installed)::

    python benchmarks/studies.py [--work DIR] [--workers N | --scheduler tcp://HOST:PORT]
                                 [--force]

1. **Stability and suppression of ADAM over K_v x T** (experiment z: settled in contact, then
   p_d steps 0.1 m along the wall): K_v = 0, 8, 16, 32, 64, 128 and the sample period
   T = 5, 10, 15, 20 ms (the controller's and the experiment's). Each cell is the suppression
   ratio of the free deflection dz5, its RMS over 0.5-1 s at K_v = 0 over that at the cell's
   K_v (same T); cells that are not stable are marked (D: divergence). Picture
   ``docs/studies/adam-kv-period.png``.
2. **Suppression over payload x friction** (experiment z): the tip mass of link 5 (hand and
   payload) 0.5-2 kg, the wall's Coulomb mu = 0-0.4, each with K_v = 0 and K_v = 32; a cell is
   the ratio of dz5's RMS over 0.5-1 s without and with suppression (C: contact lost).
   Picture ``docs/studies/adam-payload-mu.png``.

The sweeps keep their results in ``--work`` (default ``./modelgen-out/studies``): a second run
reuses every finished case and only redraws. The wall time of each sweep is printed.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from _common import ARM_FILE, REPO, load_average, nproc

DOCS = REPO / "docs" / "studies"

STUDIES = {
    "adam-kv-period": {
        "grid": ["K_v=0,8,16,32,64,128", "period=0.005,0.01,0.015,0.02"],
        "x": "K_v", "y": "period", "ratio": ("K_v", 0.0),
        "title": "ADAM, experiment z: suppression ratio of dz5 (RMS 0.5-1 s, K_v = 0 over "
                 "K_v);\nD: divergence, C: contact lost",
    },
    "adam-payload-mu": {
        "grid": ["link5.tip_mass=0.5,0.75,1,1.5,2", "mu=0,0.1,0.2,0.3,0.4", "K_v=0,32"],
        "x": "link5.tip_mass", "y": "mu", "ratio": ("K_v", 0.0),
        "title": "ADAM, experiment z: suppression ratio of dz5 (RMS 0.5-1 s, K_v = 0 over "
                 "K_v = 32);\nD: divergence, C: contact lost",
    },
}
MERIT = "dz5_rms_0.5_1"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", default="modelgen-out/studies",
                        help="folder of the sweeps' results (resumable)")
    parser.add_argument("--workers", type=int, help="local worker processes (default: cores)")
    parser.add_argument("--scheduler", help="an existing Dask cluster, tcp://HOST:PORT")
    parser.add_argument("--force", action="store_true", help="overwrite files modelgen did "
                                                             "not write")
    args = parser.parse_args()
    from modelgen.study.keys import parse_grid
    from modelgen.study.plot import heat_map
    from modelgen.study.sweep import sweep

    print(f"{nproc()} cores, load {load_average()}")
    for name, study in STUDIES.items():
        start = time.perf_counter()
        result = sweep(ARM_FILE, "z", grid=[parse_grid(g) for g in study["grid"]],
                       out=Path(args.work) / name, workers=args.workers,
                       scheduler=args.scheduler, force=args.force)
        picture = heat_map(result.rows, study["x"], study["y"], MERIT, DOCS / f"{name}.png",
                           ratio=study["ratio"], title=study["title"], force=args.force)
        verdicts: dict[str, int] = {}
        for row in result.rows:
            verdicts[row["status"]] = verdicts.get(row["status"], 0) + 1
        print(f"{name}: {len(result.rows)} cases ({result.ran} run, {result.reused} reused) "
              f"in {time.perf_counter() - start:.1f} s; {verdicts}; wrote {picture}")


if __name__ == "__main__":
    main()
