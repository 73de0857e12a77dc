"""A run replayed in the view: the CSV ``simulate`` and ``reproduce`` write (one header row of
``name [unit]`` cells: ``t, f_n, x, y, z``, the deflections, the joints, the commands; SI
units) read back (:func:`read_run`; the run's name is the file's, letters, digits and ``._-``
kept), and its animation (:func:`run_animation`): one frame per
sample (every ``stride``-th when there are more than :data:`MAX_RUN_FRAMES`), the
deflections magnified by a stated factor, the contact force as an arrow at the end-effector,
the desired position marked."""

from __future__ import annotations

import csv
import io
import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..analysis.constraint import Constraint
from ..errors import FieldError, read_user_file
from ..model.arm import Arm
from ..model.numeric import Model
from .pose import magnified, nice_factor, pose_at, poses_at
from .scene import SHOWN_FRACTION, Animation, Arrow

#: The most frames a replay holds (a longer run is decimated, the label says by how much).
MAX_RUN_FRAMES = 600
#: The largest run CSV read [bytes], and the most samples.
MAX_RUN_BYTES = 64 * 2**20
MAX_RUN_ROWS = 1_000_000


class RunFileError(FieldError):
    """A run CSV that cannot be replayed: ``<file>: <column>: <problem>``."""


@dataclass(frozen=True)
class Run:
    """A run's samples: ``t`` (k,) [s], ``q`` (k, n) [rad, m] over the arm's coordinates,
    ``end_effector`` (k, 3) [m] the CSV's ``x, y, z``, ``f_n`` (k,) [N], ``name`` the file's
    stem (the experiment's name)."""

    name: str
    t: np.ndarray
    q: np.ndarray
    end_effector: np.ndarray
    f_n: np.ndarray


def read_run(path: str | Path, arm: Arm) -> Run:
    """The run CSV at ``path`` for ``arm`` (module docstring): every coordinate of the arm a
    column (by name), every value finite. Raises :class:`RunFileError` naming the column."""
    source = str(path)
    text = read_user_file(path, RunFileError, max_bytes=MAX_RUN_BYTES)
    rows = csv.reader(io.StringIO(text))
    try:
        header = [cell.split(" [", 1)[0].strip() for cell in next(rows)]
    except StopIteration:
        raise RunFileError("empty file; expected a run CSV written by simulate or reproduce",
                           source=source) from None
    wanted = ["t", "f_n", "x", "y", "z", *arm.coordinates]
    missing = [name for name in wanted if name not in header]
    if missing:
        raise RunFileError(f"no column {missing[0]!r}: a run CSV of {arm.name} has the "
                           f"columns t, f_n, x, y, z and {', '.join(arm.coordinates)}",
                           source=source, field=missing[0])
    columns = [header.index(name) for name in wanted]
    data = []
    for number, row in enumerate(rows, start=2):
        if number > MAX_RUN_ROWS + 1:
            raise RunFileError(f"more than {MAX_RUN_ROWS} samples", source=source)
        if len(row) != len(header):
            raise RunFileError(f"row {number} has {len(row)} cells, the header {len(header)}",
                               source=source)
        try:
            values = [float(row[i]) for i in columns]
        except ValueError:
            raise RunFileError(f"row {number}: not a number", source=source) from None
        bad = next((n for n, v in zip(wanted, values, strict=True) if not math.isfinite(v)),
                   None)
        if bad is not None:
            raise RunFileError(f"row {number}: not finite", source=source, field=bad)
        data.append(values)
    if not data:
        raise RunFileError("no samples", source=source)
    a = np.array(data)
    if np.any(np.diff(a[:, 0]) <= 0.0):
        raise RunFileError("the times do not increase", source=source, field="t")
    name = re.sub(r"[^A-Za-z0-9._-]", "_", Path(path).stem)[:80]  # shown in the page
    return Run(name=name, t=a[:, 0], q=a[:, 5:], end_effector=a[:, 2:5],
               f_n=a[:, 1])


def run_animation(model: Model, run: Run, *, constraint: Constraint | None, reach: float,
                  desired: Callable[[float], np.ndarray] | None = None,
                  max_frames: int = MAX_RUN_FRAMES) -> Animation:
    """The replay of ``run`` (module docstring) on ``model``, at most ``max_frames`` frames.
    The arm is drawn with its deflections times a factor that shows the largest at
    :data:`SHOWN_FRACTION` of ``reach``; the end-effector (its path) is the model's
    (``end_effector_position``) at the unmagnified configuration; the force arrow (along the
    wall's ``-n``, from ``constraint``) is scaled so that the largest is 0.2 ``reach`` long;
    ``desired(t)`` (3,) [m] the desired position."""
    arm = model.arm
    k = run.t.shape[0]
    stride = max(1, math.ceil(k / max(1, max_frames)))
    index = np.arange(0, k, stride)
    factor = _run_factor(arm, run, index, reach)
    poses = tuple(poses_at(arm, np.array([magnified(arm, run.q[i], factor) for i in index])))
    truth = np.asarray(model.end_effector_position(run.q[index]), dtype=float).reshape(-1, 3)
    force = None
    peak = float(np.max(np.abs(run.f_n[index])))
    newton = 0.2 * reach / peak if peak > 0.0 else 0.0
    if constraint is not None:
        force = tuple(Arrow(p, -constraint.normal(p, float(t)) * f * newton, f"f_n {f:.3g} N")
                      for p, t, f in zip(truth, run.t[index], run.f_n[index], strict=True))
    wanted = None if desired is None else np.array([desired(float(t)) for t in run.t[index]])
    every = "every sample" if stride == 1 else f"every {stride}th sample"
    label = (f"run {run.name}: {len(index)} frames ({every} of {k}), deflections x "
             f"{factor:g}; the end-effector path unmagnified"
             + (f"; force arrow {1.0 / newton:.3g} N per m" if newton > 0.0 else ""))
    return Animation(name=f"run {run.name}", label=label, times=run.t[index], poses=poses,
                     end_effector=truth, force=force, desired=wanted)


def _run_factor(arm: Arm, run: Run, index: np.ndarray, reach: float) -> float:
    """The stated magnification of a run's deflections: from the sample with the largest
    deflection (by norm)."""
    nj = len(arm.joint_names)
    worst = int(index[np.argmax(np.linalg.norm(run.q[index, nj:], axis=1))])
    q = run.q[worst]
    rigid = pose_at(arm, magnified(arm, q, 0.0)).points()
    moved = float(np.max(np.linalg.norm(pose_at(arm, q).points() - rigid, axis=1)))
    return 1.0 if moved <= 1e-12 else nice_factor(SHOWN_FRACTION * reach / moved)


__all__ = ["MAX_RUN_FRAMES", "Run", "RunFileError", "read_run", "run_animation"]
