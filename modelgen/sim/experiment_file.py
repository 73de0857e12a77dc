"""Reading experiments files (YAML): every key, number and name checked with the one field
reader (:class:`~modelgen.model.reader.FieldReader`), raising
:class:`~modelgen.errors.ExperimentError` naming the file, the field path and the problem.
The format is described in :mod:`modelgen.sim.experiments`. This module reads the file, its
top level, ``defaults``, ``compare`` and each experiment's own numbers; the sections' readers
are :mod:`modelgen.sim.experiment_sections`."""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..analysis.constraint import Constraint
from ..errors import ExperimentError
from ..model.reader import MAX_NAME_LENGTH, FieldReader
from ..model.yamlfile import load_yaml
from .experiment_data import (
    GAIN_NAMES,
    MAX_OUTPUT_POINTS,
    MAX_OUTPUT_SUBSTEPS,
    MAX_PERIODS,
    Experiment,
)
from .experiment_sections import (
    MERIT_KEYS,
    WALL_KEYS,
    TaskPlane,
    read_drive,
    read_gains,
    read_initial,
    read_merit,
    read_reference,
    read_wall,
)
from .sensed_options import SENSED_KEYS, read_sensed
from .simulate import MAX_SENSING_DELAY

_EXPERIMENT_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*\Z")


# ---- loading ----------------------------------------------------------------------------------


_TOP_KEYS = {"arm", "defaults", "experiments", "description", "compare"}
#: At most this many comparison plots per file, each of at most this many experiments.
MAX_COMPARISONS, MAX_COMPARED = 8, 6


class ExperimentSet(dict):
    """Experiments by name, in file order (a ``dict``), with the comparison plots the file
    declares (``compare:``): each a tuple of two or more experiment names."""

    comparisons: tuple[tuple[str, ...], ...] = ()
_EXPERIMENT_KEYS = {"description", "duration", "period", "settle", "output_substeps",
                    "sensing_delay", "wall", "drive", "initial", "reference", "controller",
                    "merit", "sensors"}
_REQUIRED = {"duration", "period", "wall", "drive", "initial"}


def load_experiments(path: str | Path, *, constraint: Constraint | None = None
                     ) -> ExperimentSet:
    """Read and validate an experiments file (YAML); returns experiments by name, in file
    order. Raises :class:`ExperimentError`.

    The wall's plane is the task's constraint: ``constraint`` (the pipeline's), else the
    ``task.constraint`` of the arm file the experiments file names (``arm:``). A wall without
    ``normal`` and ``offset`` takes that plane; a wall with them must describe the same plane
    and side (see :func:`experiments_from_dict`)."""
    path = Path(path)
    return experiments_from_dict(load_yaml(path, ExperimentError), source=str(path),
                                 base_dir=path.parent, constraint=constraint)


def experiments_from_dict(data: Any, *, source: str | None = None,
                          base_dir: Path | None = None, constraint: Constraint | None = None
                          ) -> ExperimentSet:
    """Validate experiments given as plain data (as read from YAML).

    ``constraint`` is the task's constraint (default: the ``task.constraint`` of the arm file
    named by ``arm:``, relative to ``base_dir``; none without ``arm:``). A wall without
    ``normal`` and ``offset`` takes its plane; a wall with them is checked against it (same
    unit normal and offset within :data:`PLANE_TOLERANCE`). Without any task constraint a wall
    must give both. ``compare:`` (optional) declares comparison plots: a list of experiment
    names (one plot), or a list of such lists."""
    r = FieldReader(source, ExperimentError)
    top = r.mapping(data, "", _TOP_KEYS, {"experiments"})
    arm_path = None
    if "arm" in top:
        if not isinstance(top["arm"], str) or not top["arm"]:
            raise r.fail("arm", "must be a path (a string) to the arm file")
        arm_path = (base_dir or Path(".")) / top["arm"]
    task_plane = TaskPlane(r, constraint, arm_path)
    defaults = top.get("defaults") or {}
    if not isinstance(defaults, Mapping):
        raise r.fail("defaults", "must be a mapping")
    r.mapping(defaults, "defaults", _EXPERIMENT_KEYS, set())
    _check_sections(r, defaults, "defaults")
    entries = top["experiments"]
    if not isinstance(entries, Mapping) or not entries:
        raise r.fail("experiments", "must be a non-empty mapping from names to experiments")
    out = ExperimentSet()
    for name, entry in entries.items():
        path = f"experiments.{str(name)[:MAX_NAME_LENGTH]}"
        if isinstance(name, str) and len(name) > MAX_NAME_LENGTH:
            raise r.fail(path + "...", f"the experiment name is {len(name)} characters long: "
                                       f"a name may have at most {MAX_NAME_LENGTH}")
        if not isinstance(name, str) or not _EXPERIMENT_NAME.match(name):
            raise r.fail(path, f"{name!r} is not a valid experiment name: use letters, digits, "
                               "'_', '-' and '.', starting with a letter or digit (it names "
                               "output files)")
        if entry is None:
            entry = {}
        r.mapping(entry, path, _EXPERIMENT_KEYS, set())
        _check_sections(r, entry, path)
        merged = _merge(defaults, entry)
        out[name] = _experiment(r, name, merged, path, arm_path, task_plane)
    out.comparisons = _comparisons(r, top.get("compare"), tuple(out))
    return out


def _comparisons(r: FieldReader, value: Any, names: tuple[str, ...]
                 ) -> tuple[tuple[str, ...], ...]:
    """The ``compare:`` section: a list of names, or a list of lists of names, each naming
    two to :data:`MAX_COMPARED` distinct experiments of the file."""
    if value is None:
        return ()
    if not isinstance(value, list) or not value:
        raise r.fail("compare", "must be a list of experiment names (one plot) or a list of "
                                "such lists")
    groups = value if all(isinstance(v, list) for v in value) else [value]
    if len(groups) > MAX_COMPARISONS:
        raise r.fail("compare", f"at most {MAX_COMPARISONS} comparison plots, got {len(groups)}")
    out = []
    for i, group in enumerate(groups):
        path = "compare" if group is value else f"compare[{i}]"
        if not 2 <= len(group) <= MAX_COMPARED:
            raise r.fail(path, f"a comparison needs 2 to {MAX_COMPARED} experiments, got "
                               f"{len(group)}")
        for k, name in enumerate(group):
            if not isinstance(name, str) or name not in names:
                raise r.fail(f"{path}[{k}]", f"{str(name)[:MAX_NAME_LENGTH]!r} is not an "
                                             f"experiment of this file ({', '.join(names)})")
        if len(set(group)) != len(group):
            raise r.fail(path, "names an experiment twice")
        out.append(tuple(group))
    return tuple(out)


#: Keys of the sections, checked before merging so that an error names where the key was written.
_SECTION_KEYS = {
    "wall": WALL_KEYS, "drive": {"type", "gains"},
    "initial": {"joints", "joints_deg", "deflections", "contact"},
    "reference": {"force", "position"}, "controller": set(GAIN_NAMES), "merit": MERIT_KEYS,
    "sensors": SENSED_KEYS,
}

#: Every key an experiments file may hold, by where it is written (``experiments.<name>``
#: stands for every experiment and ``defaults``; the sections under it by their key), for
#: the documentation's check.
KEYS: dict[str, frozenset[str]] = {
    "": frozenset(_TOP_KEYS), "experiments.<name>": frozenset(_EXPERIMENT_KEYS),
    **{f"experiments.<name>.{k}": frozenset(v) for k, v in _SECTION_KEYS.items()},
    "experiments.<name>.reference.force": frozenset({"initial", "changes"}),
    "experiments.<name>.reference.position": frozenset({"origin", "initial", "changes"}),
    "experiments.<name>.reference.force.changes[]": frozenset({"time", "value", "ramp"}),
    "experiments.<name>.reference.position.changes[]": frozenset({"time", "offset", "ramp"}),
}


def _check_sections(r: FieldReader, d: Mapping, path: str) -> None:
    for key, allowed in _SECTION_KEYS.items():
        if isinstance(d.get(key), Mapping):
            r.mapping(d[key], f"{path}.{key}", allowed, set())


def _merge(base: Mapping, over: Mapping) -> dict:
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def _experiment(r: FieldReader, name: str, d: dict, path: str,
                arm_path: Path | None, task_plane: TaskPlane) -> Experiment:
    p = lambda key: f"{path}.{key}"  # noqa: E731 - a local path builder
    for key in sorted(_REQUIRED):
        if key not in d:
            raise r.fail(p(key), "missing required field (give it here or under 'defaults')")
    description = d.get("description", "") or ""
    if not isinstance(description, str):
        raise r.fail(p("description"), "must be text")
    duration = r.number(d["duration"], p("duration"), positive=True)
    period = r.number(d["period"], p("period"), positive=True)
    settle = r.number(d.get("settle", 0.0), p("settle"), non_negative=True)
    for key, value in (("duration", duration), ("settle", settle)):
        k = value / period
        if k > MAX_PERIODS:
            raise r.fail(p(key), f"{value} s is more than {MAX_PERIODS} periods ({period} s)")
        if abs(k - round(k)) > 1e-6:
            raise r.fail(p(key), f"must be a whole number of periods ({period} s), got {value}")
    if round(duration / period) < 1:
        raise r.fail(p("duration"), f"{duration:g} s is less than one period ({period:g} s): "
                                    "an experiment runs at least one period")
    if (duration + settle) / period > MAX_PERIODS:
        raise r.fail(p("duration"), f"settle and duration together are more than "
                                    f"{MAX_PERIODS} periods ({period} s)")
    substeps = d.get("output_substeps", 1)
    if isinstance(substeps, bool) or not isinstance(substeps, int) or not \
            1 <= substeps <= MAX_OUTPUT_SUBSTEPS:
        raise r.fail(p("output_substeps"), f"must be a whole number from 1 to "
                                           f"{MAX_OUTPUT_SUBSTEPS}, got {substeps!r}")
    points = round((duration + settle) / period) * substeps + 1
    if points > MAX_OUTPUT_POINTS:
        raise r.fail(p("output_substeps"), f"{substeps} output points per period over "
                                           f"{round((duration + settle) / period)} periods "
                                           f"are {points:,} points: at most "
                                           f"{MAX_OUTPUT_POINTS:,} (the output points' "
                                           "limit); fewer substeps or a shorter run")
    return Experiment(
        name=name, description=" ".join(description.split()), duration=duration,
        period=period, settle=settle, output_substeps=substeps,
        wall=read_wall(r, d["wall"], p("wall"), task_plane),
        drive=read_drive(r, d["drive"], p("drive")),
        initial=read_initial(r, d["initial"], p("initial")),
        reference=read_reference(r, d.get("reference", {}), p("reference")),
        gains=read_gains(r, d.get("controller", {}) or {}, p("controller")),
        arm_path=arm_path, source=r.source,
        merit=read_merit(r, d.get("merit", {}) or {}, p("merit"), duration),
        sensing_delay=_sensing_delay(r, d.get("sensing_delay", 0), p("sensing_delay")),
        sensors=read_sensed(r, d["sensors"], p("sensors")) if d.get("sensors") else None)


def _sensing_delay(r: FieldReader, value: Any, path: str) -> int:
    """``sensing_delay``: a whole number of samples, 0 to :data:`MAX_SENSING_DELAY`."""
    if isinstance(value, bool) or not isinstance(value, int) or not \
            0 <= value <= MAX_SENSING_DELAY:
        raise r.fail(path, f"must be a whole number of samples from 0 to "
                           f"{MAX_SENSING_DELAY}, got {value!r}")
    return value


__all__ = ["KEYS", "experiments_from_dict", "load_experiments"]
