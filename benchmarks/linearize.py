"""The sampled loop's linear stability verdict against the simulated one over K_v x T.

Run from anywhere (with modelgen installed)::

    python benchmarks/linearize.py

ADAM's experiment z (settled in contact, then p_d steps 0.1 m along the wall) with
K_v = 0, 32, 128 and T = 5, 10, 20 ms (the controller's and the experiment's period): each
cell is linearized about its fixed point (``modelgen linearize``) and simulated through the
nonlinear plant with the reference controller, classified by the sweep's rules. Prints the
table (spectral radius, both verdicts, seconds) and the time of ``modelgen linearize``'s
Python call on z-suppressed; exits 1 if a cell disagrees.
"""

from __future__ import annotations

import sys
import time

from _common import ARM_FILE, EXPERIMENTS_FILE


def main() -> int:
    from modelgen.pipeline import build_pipeline
    from modelgen.sim.linearize import experiment_named
    from modelgen.study.stability import grid_table, stability_grid

    start = time.perf_counter()
    pipe = build_pipeline(ARM_FILE)
    experiment = experiment_named(pipe.arm, "z", EXPERIMENTS_FILE)
    print(f"pipeline built in {time.perf_counter() - start:.2f} s")
    cells = stability_grid(pipe, experiment, {"K_v": (0.0, 32.0, 128.0),
                                                    "period": (0.005, 0.01, 0.02)})
    print(grid_table(cells))
    print(f"total {time.perf_counter() - start:.1f} s")
    return 0 if all(c.agree for c in cells) else 1


if __name__ == "__main__":
    sys.exit(main())
