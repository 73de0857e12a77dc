"""``modelgen sweep``: one experiment over a grid (and random draws) of parameters on Dask.

:func:`sweep` validates every case (:mod:`.keys`) and checks every output target before any
work, reads the cases already finished in ``<out>/cases`` (:mod:`.store`), runs the others as
Dask tasks (:mod:`.cluster`, :func:`modelgen.study.cases.run_case`), keeps each result as it
arrives, and writes the table of every case (:mod:`.table`) and, when asked, a heat map
(:mod:`.plot`). A case that fails is a row (``status`` ``failed``), never the end of the sweep.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .keys import (
    GridAxis,
    RandomAxis,
    SweepError,
    case_inputs,
    describe,
    load_setup,
    make_cases,
    validate_case,
)
from .store import CaseStore
from .table import CSV, PARQUET, columns, write_table

log = logging.getLogger(__name__)

#: The folder of the finished cases, inside the output folder.
CASES_FOLDER = "cases"


@dataclass(frozen=True)
class SweepResult:
    """What :func:`sweep` did: the rows (in case order), the number of cases, how many ran
    now and how many were found finished, the files written and the wall time [s]."""

    keys: tuple[str, ...]
    rows: list[dict[str, Any]]
    total: int
    ran: int
    reused: int
    files: list[Path]
    seconds: float

    @property
    def stable(self) -> bool:
        """Whether every case in the table is stable (``--strict`` exits 1 otherwise)."""
        return all(bool(r.get("stable")) for r in self.rows)

    @property
    def complete(self) -> bool:
        """Whether every case has a row (False after a sweep stopped by ``limit``)."""
        return len(self.rows) == self.total


def sweep(arm: str | Path, experiment: str, *, grid: Sequence[GridAxis] = (),
          random: Sequence[RandomAxis] = (), samples: int | None = None, seed: int = 0,
          out: str | Path, experiments: str | Path | None = None,
          scheduler: str | None = None, workers: int | None = None,
          plot: tuple[str, str, str] | None = None, force: bool = False,
          limit: int | None = None, progress: Callable[[str], None] = print,
          plant: str | Path | None = None, plant_field: str | None = None,
          plant_elements: int | None = None, linear: bool = False,
          controller: str = "c") -> SweepResult:
    """Run ``experiment`` of ``arm``'s experiments file over the cases of ``grid`` and
    ``random`` (:func:`~modelgen.study.keys.make_cases`) and write ``out/results.parquet``,
    ``out/results.csv`` and the cases in ``out/cases``.

    ``scheduler``: an existing cluster's ``tcp://HOST:PORT`` (default: a local cluster of
    ``workers`` processes, one per core). ``plot``: ``(x key, y key, merit)`` for a heat map
    ``out/<merit>-<x>-<y>.png``. ``limit``: run at most that many new cases and stop (as if
    killed: the table is then written with the finished cases only). ``plant``,
    ``plant_field``, ``plant_elements`` and the ``plant.`` keys make the plant another model
    than the controller's (:func:`~modelgen.sim.plant_model.plant_from_data`). ``linear``
    adds to each row the linearized loop's prediction (``linear_status``,
    ``spectral_radius``; the plant then must be the controller's model). ``controller``:
    ``c``, the emitted C controller (built once per worker and arm), or ``reference``, the
    reference implementation. Errors in the keys,
    the
    values or any case's inputs raise :class:`~modelgen.study.keys.SweepError` (one line)
    before any work; an output file modelgen did not write is refused unless ``force``."""
    from .cluster import check_cluster

    start = time.perf_counter()
    check_cluster(scheduler, workers)
    setup = load_setup(arm, experiment, experiments, plant=plant, plant_field=plant_field,
                       plant_elements=plant_elements)
    keys = tuple([a.key for a in grid] + [a.key for a in random])
    _check_linear(linear, setup.has_plant or any(k.startswith("plant.") for k in keys))
    parameters = make_cases(grid, random, samples=samples, seed=seed)
    if controller not in ("c", "reference"):
        raise SweepError(f"--controller: expected c or reference, got {controller!r}")
    inputs = [case_inputs(setup, p, linear=linear, reference=controller == "reference")
              for p in parameters]
    arms: dict[str, Any] = {}
    checked = [validate_case(item, arms=arms) for item in inputs]
    _check_names(checked, parameters)
    digests = [item["hash"] for item in inputs]
    if len(set(digests)) != len(digests):
        raise SweepError("two cases have the same inputs (a value repeats after rounding?)")
    out = Path(out)
    plot_name = _plot_name(plot, keys, checked, parameters, out)
    from ..output import OutputFolder

    OutputFolder(out, force=force).check([PARQUET, CSV] + ([plot_name] if plot_name else []))
    store = CaseStore(out / CASES_FOLDER, force=force)
    done = store.load(digests)
    todo = [i for i, d in enumerate(digests) if d not in done]
    store.check(digests[i] for i in todo)
    progress(f"modelgen sweep: {setup.arm.name}, experiment {experiment}, {len(inputs)} cases "
             f"({len(done)} finished before, {len(todo)} to run) over {', '.join(keys)}; "
             f"{len(arms)} distinct arm{'s' if len(arms) != 1 else ''}"
             + ("; the plant another model than the controller's" if "plant" in inputs[0]
                else "") + ("; with the linear prediction" if linear else ""))
    results = dict(done)
    ran = _run(todo, inputs, parameters, results, store, scheduler, workers, limit)
    rows = []
    for i, (params, digest) in enumerate(zip(parameters, digests, strict=True)):
        row = results.get(digest)
        if row is not None:
            rows.append({"case": i, **params, **{k: v for k, v in row.items() if k != "hash"},
                         "hash": digest})
    names = columns(keys, rows)  # every row in the table's columns, as read back
    rows = [{name: row.get(name) for name in names} for row in rows]
    files = write_table(out, keys, rows, force=force)
    if plot is not None and rows:
        from .plot import heat_map

        files.append(heat_map(rows, *plot, out / str(plot_name), force=force))
    seconds = time.perf_counter() - start
    not_stable = sum(1 for r in rows if not r.get("stable"))
    if linear:
        from .plot import disagrees

        progress(f"the linear prediction disagrees with the simulation in "
                 f"{sum(1 for r in rows if disagrees(r))} of {len(rows)} cases")
    progress(f"{len(rows)} of {len(inputs)} cases in the table, {not_stable} not stable; "
             f"ran {ran}, reused {len(done)}; wrote {', '.join(str(f) for f in files)} "
             f"({seconds:.1f} s)")
    return SweepResult(keys, rows, len(inputs), ran, len(done), files, seconds)


def _plot_name(plot: tuple[str, str, str] | None, keys: tuple[str, ...],
               checked: Sequence[tuple[Any, Any, Any]], parameters: Sequence[dict[str, float]],
               out: Path) -> str | None:
    """The heat map's file name, its keys and merit checked before any case runs (None
    without ``plot``)."""
    if plot is None:
        return None
    from .plot import check_plot_keys, plot_file_name

    check_plot_keys(plot, keys)
    _check_merit(plot[2], checked)
    varied = [k for k in keys if k not in plot[:2] and len({p[k] for p in parameters}) > 1]
    if varied:
        raise SweepError(f"--plot: the sweep varies {', '.join(varied)} too; draw it "
                         f"afterwards with modelgen sweep-plot {out} --where "
                         f"{varied[0]}=VALUE ...")
    return plot_file_name(*plot)


def _check_linear(linear: bool, other_plant: bool) -> None:
    if linear and other_plant:
        raise SweepError("--linear: the linearized loop's plant is the controller's model; "
                         "with --plant, --plant-field, --plant-elements or plant. keys it "
                         "would predict another loop than the one simulated")


def _check_names(checked: Sequence[tuple[Any, Any, Any]],
                 parameters: Sequence[dict[str, float]]) -> None:
    """Each case's joint and deflection names against its arm, before any case runs."""
    from ..errors import ModelgenError

    for (arm, experiment, _), params in zip(checked, parameters, strict=True):
        try:
            experiment.check_names(arm.name, arm.joint_names, arm.deflection_names)
        except ModelgenError as exc:
            raise SweepError(f"case {describe(params)}: {exc}") from None


#: The columns of a case's row besides its figures of merit that a heat map may draw.
ROW_NUMBERS = ("contact_lost_fraction", "contact_lost_seconds", "seconds", "f_n_final")


def _check_merit(merit: str, checked: Sequence[tuple[Any, Any, Any]]) -> None:
    """Raise :class:`SweepError` before any case runs unless ``merit`` is a column some case
    will have: a figure of merit of its arm's deflections over its experiment's windows, or
    one of :data:`ROW_NUMBERS`."""
    from ..model.reader import did_you_mean
    from ..sim.merit import merit_names

    known: dict[str, None] = dict.fromkeys(ROW_NUMBERS)
    for arm, experiment, _ in checked:
        windows = experiment.merit_windows
        deflections = [d for link in arm.elastic_links for d in link.deflections]
        known.update(dict.fromkeys(merit_names(deflections, windows.rms, windows.fraction)))
    if merit not in known:
        shown = [k for k in known if not k.startswith(("theta",))][:12]
        raise SweepError(f"--plot: no figure of merit {merit[:80]!r}"
                         f"{did_you_mean(merit, list(known))}; the table will have "
                         f"{', '.join(shown)} ...")


def _run(todo: list[int], inputs: list[dict[str, Any]], parameters: list[dict[str, float]],
         results: dict[str, dict[str, Any]], store: CaseStore, scheduler: str | None,
         workers: int | None, limit: int | None) -> int:
    """Run the cases ``todo`` on Dask, keeping each result in ``results`` and ``store``."""
    if not todo:
        return 0
    from .cases import run_case
    from .cluster import Progress, dask_client, run_tasks

    bar = Progress("cases", len(todo) if limit is None else min(limit, len(todo)))

    def keep(k: int, row: dict[str, Any]) -> None:
        i = todo[k]
        digest = inputs[i]["hash"]
        if not isinstance(row, dict) or row.get("hash") != digest:
            row = {"hash": digest, "status": "failed", "stable": False,
                   "reason": "the worker returned something else than the case's row",
                   "seconds": 0.0}
        results[digest] = row
        store.add(digest, parameters[i], row)
        bar.step(not row.get("stable"))

    def failed(k: int, exc: BaseException) -> None:
        digest = inputs[todo[k]]["hash"]
        message = " ".join(f"{type(exc).__name__}: {exc}".split())[:400]
        keep(k, {"hash": digest, "status": "failed", "stable": False,
                 "reason": f"the task failed: {message} ({describe(parameters[todo[k]])})",
                 "seconds": 0.0})

    try:
        with dask_client(scheduler, workers) as client:
            finished = run_tasks(client, run_case, [inputs[i] for i in todo],
                                 keys=[f"modelgen-case-{inputs[i]['hash']}" for i in todo],
                                 on_result=keep, on_error=failed, limit=limit)
    finally:
        store.flush()
        bar.close()
    return finished


__all__ = ["CASES_FOLDER", "SweepResult", "sweep"]
