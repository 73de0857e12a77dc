"""``modelgen map``: the locked-joint deflection frequencies and the normalised |j_phi| of every
coordinate over a plane of postures (the paper's Fig. 4 over a plane instead of a line), on the
Dask path of the sweeps.

Two joints span the plane (``theta2=0:90:19,theta4=-120:0:25``: from, to, number of values,
in degrees); the other joints stay at the task's nominal posture and the deflections at their
static values under gravity (paper Eq. 10). At each posture:

* the locked-joint frequencies [Hz] (:func:`modelgen.analysis.modes.deflection_modes`),
  mode ``k`` the ``k``-th lowest at that posture (sorted, not tracked: over a plane a mode has
  no single path to be followed along);
* ``|j_phi|`` normalised per posture as the decomposition does (joints and twists by the
  largest joint entry, bending deflections by the largest bending entry,
  :mod:`modelgen.analysis.decompose`). ``j_phi`` is the task constraint's gradient at the
  end-effector times the end-effector Jacobian: for a wall (a plane) it is the same as if
  the wall were moved to touch the arm at that posture, so each point shows how the contact
  force would reach every coordinate there;
* ``phi`` at the end-effector: the maps draw the task's contact line ``phi = 0`` and hatch
  the postures beyond the wall (``phi > 0``).

Rows of the first key are the Dask tasks; each worker derives the arm once.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ArmError, ModelgenError
from .keys import SweepError

#: The most values per joint and postures in all.
MAX_VALUES = 500
MAX_POSTURES = 40_000
#: The largest joint angle of a grid [deg].
MAX_DEG = 720.0
TABLE_NAME = "posture-map"
FREQUENCY_PLOT = "frequencies.png"
JPHI_PLOT = "jphi.png"

_MODELS: OrderedDict[str, Any] = OrderedDict()


@dataclass(frozen=True)
class PostureAxis:
    """A joint and its angles [deg]."""

    joint: str
    values: tuple[float, ...]


def parse_posture_grid(text: str, joints: Sequence[str]) -> tuple[PostureAxis, PostureAxis]:
    """``J1=LO:HI:N,J2=LO:HI:N`` [deg] over two distinct joints of ``joints``."""
    option = "--posture-grid"
    items = [item.strip() for item in text.split(",")]
    if len(items) != 2:
        raise SweepError(f"{option}: expected two joints, J1=LO:HI:N,J2=LO:HI:N, got "
                         f"{text[:80]!r}")
    axes = []
    for item in items:
        name, sep, spec = item.partition("=")
        name = name.strip()
        if not sep or name not in joints:
            raise SweepError(f"{option}: expected JOINT=LO:HI:N with JOINT one of "
                             f"{', '.join(joints)}, got {item[:80]!r}")
        parts = spec.split(":")
        if len(parts) != 3:
            raise SweepError(f"{option}: {name}: expected LO:HI:N (degrees, count)")
        try:
            low, high, count = float(parts[0]), float(parts[1]), int(parts[2].strip(), 10)
        except ValueError:
            raise SweepError(f"{option}: {name}: {spec.strip()!r} is not LO:HI:N") from None
        if not (math.isfinite(low) and math.isfinite(high)) or max(abs(low), abs(high)) > MAX_DEG:
            raise SweepError(f"{option}: {name}: angles must be finite, within "
                             f"+-{MAX_DEG:g} degrees")
        if not 2 <= count <= MAX_VALUES or not high > low:
            raise SweepError(f"{option}: {name}: need HI > LO and 2 <= N <= {MAX_VALUES}")
        axes.append(PostureAxis(name, tuple(float(v) for v in np.linspace(low, high, count))))
    if axes[0].joint == axes[1].joint:
        raise SweepError(f"{option}: {axes[0].joint} is given twice")
    if len(axes[0].values) * len(axes[1].values) > MAX_POSTURES:
        raise SweepError(f"{option}: at most {MAX_POSTURES} postures")
    return axes[0], axes[1]


def _model(arm_data: Mapping[str, Any], source: str) -> Any:
    import hashlib
    import json

    from ..analysis.constraint import Constraint
    from ..model.arm import arm_from_dict
    from ..model.derive import derive

    key = hashlib.sha256(json.dumps(arm_data, sort_keys=True, default=str).encode()).hexdigest()
    if key not in _MODELS:
        arm = arm_from_dict(arm_data, source=source)
        _MODELS[key] = (derive(arm), Constraint.from_task(arm.task, arm.source))
        while len(_MODELS) > 4:
            _MODELS.popitem(last=False)
    return _MODELS[key]


def map_row(inputs: Mapping[str, Any]) -> list[dict[str, Any]]:
    """A Dask task: the values at the postures ``inputs["postures"]`` (lists of joint angles
    [deg] in joint order) of the arm ``inputs["arm"]`` (plain data). A posture that fails
    gives a row with ``error``."""
    from ..analysis.decompose import coordinate_kinds, normalised_magnitudes
    from ..analysis.modes import deflection_modes
    from ..analysis.statics import static_deflection

    model, constraint = _model(inputs["arm"], str(inputs["arm_source"]))
    kinds = coordinate_kinds(model)
    rows = []
    for degrees in inputs["postures"]:
        theta = np.radians(np.asarray(degrees, dtype=float))
        row: dict[str, Any] = {}
        try:
            q = np.concatenate([theta, static_deflection(model, theta)])
            modes = deflection_modes(model, q)
            row["frequencies"] = [float(f) for f in modes.frequencies_hz]
            absj = np.abs(constraint.jacobian(model, q))[None, :]
            row["jphi"] = [float(v) for v in normalised_magnitudes(absj, kinds)[0]]
            row["phi"] = float(constraint.value(model.end_effector_position(q)))
        except (ModelgenError, ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
            row = {"error": " ".join(f"{type(exc).__name__}: {exc}".split())[:400]}
        rows.append(row)
    return rows


@dataclass(frozen=True)
class PostureMap:
    """The maps: ``x``, ``y`` the two joints' angles [deg] (shapes (nx,), (ny,)); ``phi``
    (ny, nx); ``frequencies`` (ny, nx, modes) [Hz]; ``jphi`` (ny, nx, n) normalised, over
    ``coordinates``; NaN where a posture failed."""

    x_joint: str
    y_joint: str
    x: np.ndarray
    y: np.ndarray
    phi: np.ndarray
    frequencies: np.ndarray
    jphi: np.ndarray
    coordinates: tuple[str, ...]
    files: tuple[Path, ...] = ()


def posture_map(arm: str | Path, posture_grid: str, *, out: str | Path,
                scheduler: str | None = None, workers: int | None = None, force: bool = False,
                progress: Callable[[str], None] = print) -> PostureMap:
    """Compute and draw the maps (module docstring) into ``out``: ``posture-map.parquet``,
    ``posture-map.csv``, :data:`FREQUENCY_PLOT` and :data:`JPHI_PLOT`."""
    from ..analysis.constraint import Constraint
    from ..model.arm import arm_from_dict
    from ..model.yamlfile import load_yaml
    from ..output import OutputFolder
    from .cluster import Progress, check_cluster, dask_client, run_tasks

    check_cluster(scheduler, workers)
    arm_data = load_yaml(arm, ArmError)
    description = arm_from_dict(arm_data, source=str(arm))
    Constraint.from_task(description.task, description.source)
    joints = description.joint_names
    ax, ay = parse_posture_grid(posture_grid, joints)
    names = [f"{TABLE_NAME}.parquet", f"{TABLE_NAME}.csv", FREQUENCY_PLOT, JPHI_PLOT]
    OutputFolder(out, force=force).check(names)
    nominal = {j: math.degrees(description.task.nominal.get(j, 0.0)) for j in joints}
    tasks = []
    for yv in ay.values:
        postures = [[{ax.joint: xv, ay.joint: yv}.get(j, nominal[j]) for j in joints]
                    for xv in ax.values]
        tasks.append({"arm": arm_data, "arm_source": str(arm), "postures": postures})
    progress(f"modelgen map: {description.name}, {ax.joint} x {ay.joint}, "
             f"{len(ax.values)} x {len(ay.values)} postures in {len(tasks)} tasks")
    results: dict[int, list[dict[str, Any]]] = {}
    bar = Progress("rows", len(tasks), flagged="failed")

    def keep(i: int, rows: list[dict[str, Any]]) -> None:
        results[i] = rows
        bar.step()

    def failed(i: int, exc: BaseException) -> None:
        results[i] = [{"error": f"the task failed: {type(exc).__name__}: {exc}"[:400]}
                      for _ in ax.values]
        bar.step(True)

    try:
        with dask_client(scheduler, workers) as client:
            import uuid

            tag = uuid.uuid4().hex[:8]
            run_tasks(client, map_row, tasks, keys=[f"modelgen-map-{tag}-{i}"
                                                    for i in range(len(tasks))],
                      on_result=keep, on_error=failed)
    finally:
        bar.close()
    result = _assemble(ax, ay, results, description)
    files = _write(result, out, force=force)
    progress(f"wrote {', '.join(str(f) for f in files)}")
    return PostureMap(**{**result.__dict__, "files": tuple(files)})


def _assemble(ax: PostureAxis, ay: PostureAxis, results: Mapping[int, list[dict[str, Any]]],
              arm: Any) -> PostureMap:
    nx, ny = len(ax.values), len(ay.values)
    coords = arm.coordinates
    n_modes = max((len(r.get("frequencies", ())) for rows in results.values() for r in rows),
                  default=0)
    phi = np.full((ny, nx), np.nan)
    freq = np.full((ny, nx, n_modes), np.nan)
    jphi = np.full((ny, nx, len(coords)), np.nan)
    for i, rows in results.items():
        for j, row in enumerate(rows[:nx]):
            if "error" in row:
                continue
            phi[i, j] = row["phi"]
            f = row["frequencies"]
            freq[i, j, :len(f)] = f
            jphi[i, j, :] = row["jphi"]
    return PostureMap(ax.joint, ay.joint, np.array(ax.values), np.array(ay.values), phi, freq,
                      jphi, tuple(coords))


def _write(m: PostureMap, out: str | Path, *, force: bool) -> list[Path]:
    from ..output import OutputFolder
    from .table import table_bytes

    rows = []
    for i, yv in enumerate(m.y):
        for j, xv in enumerate(m.x):
            row: dict[str, Any] = {m.x_joint: float(xv), m.y_joint: float(yv),
                                   "phi": float(m.phi[i, j])}
            row.update({f"f{k + 1}_hz": float(m.frequencies[i, j, k])
                        for k in range(m.frequencies.shape[2])})
            row.update({f"jphi_{c}": float(m.jphi[i, j, k])
                        for k, c in enumerate(m.coordinates)})
            rows.append(row)
    parquet, csv_text = table_bytes([], rows, names=list(rows[0]) if rows else [])
    files = OutputFolder(out, force=force).write({f"{TABLE_NAME}.parquet": parquet,
                                                  f"{TABLE_NAME}.csv": csv_text})
    out = Path(out)
    files.append(_panels(m, m.frequencies, [f"mode {k + 1} [Hz], joints locked"
                                            for k in range(m.frequencies.shape[2])],
                         out / FREQUENCY_PLOT, "viridis", force))
    files.append(_panels(m, m.jphi, [f"|j_phi| {c} (normalised)" for c in m.coordinates],
                         out / JPHI_PLOT, "magma", force, limits=(0.0, 1.0)))
    return files


def _panels(m: PostureMap, data: np.ndarray, titles: Sequence[str], path: Path, cmap: str,
            force: bool, limits: tuple[float, float] | None = None) -> Path:
    from ..figures import new_figure, write_plot

    count = data.shape[2]
    cols = min(4, max(count, 1))
    rows = max(1, math.ceil(count / cols))
    fig, axes = new_figure(rows, cols, (3.4 * cols, 2.9 * rows + 0.4))
    for ax in axes.flat[count:]:
        ax.set_visible(False)
    beyond = np.where(m.phi > 0, 1.0, np.nan)
    for k, ax in enumerate(axes.flat[:count]):
        kw = {} if limits is None else {"vmin": limits[0], "vmax": limits[1]}
        mesh = ax.pcolormesh(m.x, m.y, data[:, :, k], shading="nearest", cmap=cmap, **kw)
        if np.any(beyond == 1.0):
            ax.contourf(m.x, m.y, beyond, levels=[0.5, 1.5], colors="none", hatches=["//"])
        if np.nanmin(m.phi) < 0 < np.nanmax(m.phi):
            ax.contour(m.x, m.y, m.phi, levels=[0.0], colors="white", linewidths=1.5)
        ax.set_title(titles[k], fontsize=8)
        ax.set_xlabel(f"{m.x_joint} [deg]", fontsize=8)
        ax.set_ylabel(f"{m.y_joint} [deg]", fontsize=8)
        fig.colorbar(mesh, ax=ax)
    fig.suptitle("white line: on the wall (phi = 0); hatched: beyond the wall", fontsize=9)
    return write_plot(path, fig, force=force)


__all__ = ["PostureAxis", "PostureMap", "map_row", "parse_posture_grid", "posture_map"]
