"""Cases per second of ``modelgen sweep``: a plain loop in this process against Dask with one
and two local workers, and the per-case overhead of Dask.

Run from anywhere (with modelgen installed)::

    python benchmarks/sweep.py [--cases N] [--duration S] [--repeat R]

The cases are ADAM's experiment y over a grid of K_fp and the wall's friction, shortened to
``--duration`` seconds (default 0.5 s, so that the overhead shows). Each case is
:func:`modelgen.study.cases.run_case` on the inputs :mod:`modelgen.study.keys` builds, as a
sweep runs it (the resume store and the table are not timed). Every process derives the arm
and builds its plants once before the timing (a warm-up case per worker), so the table shows
the steady state: the rate a long sweep settles at. Medians of R repeats (default 3).

* loop: the cases one after the other in this process;
* Dask, 1 and 2 workers: a ``distributed.LocalCluster`` of single-threaded worker processes
  (started once, outside the timing), the cases submitted at once and gathered as they finish
  (:func:`modelgen.study.cluster.run_tasks`).

The per-case overhead is ``(wall with 1 worker - wall of the loop) / cases``; "2 vs 1" the
speed-up of the second worker (at most 2 on two cores, less when other work shares them).
"""

from __future__ import annotations

import argparse
import logging
import statistics
import time
import uuid

import numpy as np
from _common import ARM_FILE, load_average, nproc, versions


def _cases(count: int, duration: float) -> list[dict]:
    from modelgen.study.keys import case_inputs, load_setup, make_cases, parse_grid

    setup = load_setup(ARM_FILE, "y")
    side = int(np.ceil(np.sqrt(count)))
    grid = [parse_grid(f"duration={duration:g}"),
            parse_grid(f"K_fp=0.2:0.6:{side}"), parse_grid(f"mu=0.05:0.4:{side}")]
    return [case_inputs(setup, p) for p in make_cases(grid)][:count]


def _loop(cases: list[dict]) -> float:
    from modelgen.study.cases import run_case

    start = time.perf_counter()
    for inputs in cases:
        row = run_case(inputs)
        assert row["status"] != "failed", row["reason"]
    return time.perf_counter() - start


def _dask(client, cases: list[dict]) -> float:
    from modelgen.study.cases import run_case
    from modelgen.study.cluster import run_tasks

    rows: list[dict] = []
    tag = uuid.uuid4().hex[:8]

    def fail(i: int, exc: BaseException) -> None:
        raise exc
    start = time.perf_counter()
    run_tasks(client, run_case, cases, keys=[f"bench-{tag}-{i}" for i in range(len(cases))],
              on_result=lambda i, row: rows.append(row),
              on_error=fail)
    seconds = time.perf_counter() - start
    assert len(rows) == len(cases) and all(r["status"] != "failed" for r in rows)
    return seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=32)
    parser.add_argument("--duration", type=float, default=0.5)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    logging.getLogger("distributed").setLevel(logging.ERROR)
    from distributed import Client, LocalCluster

    from modelgen.study.cases import run_case

    cases = _cases(args.cases, args.duration)
    run_case(cases[0])  # derive and build the plant in this process
    walls: dict[str, list[float]] = {"loop": []}
    clusters = {}
    for n in (1, 2):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=":0", silence_logs=logging.ERROR)
        client = Client(cluster)
        client.run(run_case, cases[0])  # warm every worker: derive, plant
        clusters[n] = (cluster, client)
        walls[f"dask{n}"] = []
    try:
        for _ in range(args.repeat):  # interleaved, so that load changes hit every row
            walls["loop"].append(_loop(cases))
            for n, (_, client) in clusters.items():
                walls[f"dask{n}"].append(_dask(client, cases))
    finally:
        for cluster, client in clusters.values():
            client.close()
            cluster.close()
    med = {k: statistics.median(v) for k, v in walls.items()}
    n = len(cases)
    print(f"{n} cases of ADAM's experiment y, {args.duration:g} s each; {nproc()} cores, load "
          f"{load_average()}; {versions('casadi', 'dask', 'distributed')}; medians of "
          f"{args.repeat}")
    print()
    print("| how | workers | wall [s] | cases/s | x loop | per-case overhead [ms] |")
    print("|---|--:|--:|--:|--:|--:|")
    print(f"| plain loop | - | {med['loop']:.2f} | {n / med['loop']:.2f} | 1.00 | - |")
    for k in (1, 2):
        wall = med[f"dask{k}"]
        overhead = "-" if k != 1 else f"{1e3 * (wall - med['loop']) / n:.1f}"
        print(f"| Dask LocalCluster | {k} | {wall:.2f} | {n / wall:.2f} | "
              f"{med['loop'] / wall:.2f} | {overhead} |")
    print()
    print(f"2 workers vs 1: {med['dask1'] / med['dask2']:.2f}x")


if __name__ == "__main__":
    main()
