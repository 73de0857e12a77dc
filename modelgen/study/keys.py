"""The keys of a sweep and the cases they make, as validated plain data.

A *key* names one parameter of a closed-loop run; a *case* gives each swept key a value. Every
case is built as an override of the arm file, of one experiment of the experiments file and of
the controller settings, and validated by the same readers as those files
(:func:`~modelgen.model.arm.arm_from_dict`, :func:`~modelgen.sim.experiment_file.
experiments_from_dict`, :meth:`~modelgen.model.settings.ControllerSettings.with_overrides`),
so a value out of range fails before any work, in one line naming the key and the field.

Keys (:data:`KEY_HELP`):

* controller: ``K_tp``, ``K_ti``, ``K_fp``, ``K_fi``, ``K_v``, ``K_p`` (the experiment's gain
  overrides), ``period`` [s] (the controller's sample period, which is also the experiment's),
  ``Lambda.<joint>`` [N m s/rad] (the servo gain the law assumes, Eq. 22);
* plant: ``servo.<joint>`` [N m s/rad] (the velocity servo's gain, Eq. 11), ``stiffness``
  [N/m], ``mu`` (or ``friction``, Coulomb) and ``friction_band`` [m/s] of the wall;
* the run: ``duration`` and ``settle`` [s];
* the initial posture: a joint's name (``theta2``) [deg];
* the arm: ``<element>.<field>`` for a number of a named chain element (``link3.tip_mass``
  [kg], ``link3.EI`` [N m^2] (every bending direction; ``link3.EI.y`` one), ``link5.length``,
  ``theta1.drive_inertia``, damping where the arm format has it: ``theta1.damping``,
  ``link3.damping_ratio`` ...); a case with another arm is derived once per distinct arm;
* the plant alone: ``plant.<element>.<field>`` (``plant.link3.EI``, ``plant.link5.tip_mass``,
  ``plant.link3.damping_ratio``, ``plant.theta1.friction``) changes the plant's description
  (``--plant``, else the arm file's), not the controller's model: the plant is then another
  model than the controller's (:mod:`modelgen.sim.plant_model`).

Values are finite numbers; a grid is ``KEY=V1,V2,...`` or ``KEY=LO:HI:N`` (N values, ends
included); a random key ``KEY=LO..HI`` draws uniformly (seeded).
"""

from __future__ import annotations

import copy
import difflib
import hashlib
import itertools
import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import ArmError, ExperimentError, ModelgenError

#: The most cases a sweep may have.
MAX_CASES = 100_000
#: The most values one grid key may take.
MAX_VALUES = 1000
#: The most keys one sweep may vary.
MAX_KEYS = 16
#: The longest key [characters].
MAX_KEY_LENGTH = 100
#: The gains an experiment may override (the experiments file's ``controller:``).
GAIN_KEYS = ("K_tp", "K_ti", "K_fp", "K_fi", "K_v", "K_p")
#: Wall keys and the experiments file's field each sets.
WALL_KEYS = {"stiffness": "stiffness", "mu": "friction", "friction": "friction",
             "friction_band": "friction_band"}
#: Keys of the run itself.
RUN_KEYS = ("duration", "settle")
#: One line per kind of key, for help texts and errors.
KEY_HELP = ("K_tp, K_ti, K_fp, K_fi, K_v, K_p, period, Lambda.<joint> (controller); "
            "servo.<joint>, stiffness, mu, friction_band (plant); duration, settle (run); "
            "<joint> [deg] (initial posture); <element>.<field> (arm, e.g. link3.tip_mass, "
            "theta1.damping); plant.<element>.<field> (the plant alone, e.g. plant.link3.EI)")

_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*){0,3}\Z")
_NUMBER = re.compile(r"\s*[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?\s*\Z")


class SweepError(ModelgenError):
    """A sweep's keys, values or cases are not valid (one line, naming the option or key)."""


# ---- the swept keys ---------------------------------------------------------------------------


@dataclass(frozen=True)
class GridAxis:
    """A key taking each of ``values`` (the grid is the product of its axes)."""

    key: str
    values: tuple[float, ...]


@dataclass(frozen=True)
class RandomAxis:
    """A key drawn uniformly from [``low``, ``high``]."""

    key: str
    low: float
    high: float


def _number(text: str, option: str) -> float:
    if not _NUMBER.match(text):
        raise SweepError(f"{option}: {text.strip()!r} is not a number")
    value = float(text)
    if not math.isfinite(value):
        raise SweepError(f"{option}: {text.strip()!r} is not a finite number")
    return value


def _split_key(text: str, option: str, form: str) -> tuple[str, str]:
    if len(text) > 100_000:
        raise SweepError(f"{option}: the value is {len(text)} characters long")
    key, sep, values = text.partition("=")
    key = key.strip()
    if not sep or not values.strip():
        raise SweepError(f"{option}: expected {form}, got {text[:80]!r}")
    if len(key) > MAX_KEY_LENGTH or not _KEY.match(key):
        raise SweepError(f"{option}: {key[:MAX_KEY_LENGTH]!r} is not a key (a name, or names "
                         f"joined by '.': {KEY_HELP})")
    return key, values


def parse_grid(text: str) -> GridAxis:
    """``KEY=V1,V2,...`` or ``KEY=LO:HI:N`` (N values from LO to HI, ends included)."""
    option = f"--grid {text[:80]}"
    key, values = _split_key(text, "--grid", "KEY=V1,V2,... or KEY=LO:HI:N")
    if ":" in values:
        parts = values.split(":")
        if len(parts) != 3:
            raise SweepError(f"{option}: expected KEY=LO:HI:N")
        low, high = _number(parts[0], option), _number(parts[1], option)
        try:
            count = int(parts[2].strip(), 10)
        except ValueError:
            raise SweepError(f"{option}: N must be a whole number, got {parts[2].strip()!r}"
                             ) from None
        if not 1 <= count <= MAX_VALUES:
            raise SweepError(f"{option}: N must be from 1 to {MAX_VALUES}, got {count}")
        if count > 1 and not high > low:
            raise SweepError(f"{option}: HI must be above LO")
        import numpy as np  # lazily: the help text reads this module's KEY_HELP

        grid = tuple(float(v) for v in np.linspace(low, high, count))
    else:
        items = values.split(",")
        if len(items) > MAX_VALUES:
            raise SweepError(f"{option}: at most {MAX_VALUES} values, got {len(items)}")
        grid = tuple(_number(item, option) for item in items)
    if len(set(grid)) != len(grid):
        raise SweepError(f"{option}: a value is given twice")
    return GridAxis(key, grid)


def parse_random(text: str) -> RandomAxis:
    """``KEY=LO..HI``: uniform in [LO, HI]."""
    option = f"--random {text[:80]}"
    key, values = _split_key(text, "--random", "KEY=LO..HI")
    low_text, sep, high_text = values.partition("..")
    if not sep:
        raise SweepError(f"{option}: expected KEY=LO..HI")
    low, high = _number(low_text, option), _number(high_text, option)
    if not high > low:
        raise SweepError(f"{option}: HI must be above LO")
    return RandomAxis(key, low, high)


def make_cases(grid: Sequence[GridAxis], random: Sequence[RandomAxis] = (), *,
               samples: int | None = None, seed: int = 0) -> list[dict[str, float]]:
    """The cases: every combination of the grid's values, each with ``samples`` random draws
    of the random keys (seeded by ``seed``; ``samples`` is required with random keys and
    refused without them). Keys may appear once. At most :data:`MAX_CASES` cases."""
    keys = [a.key for a in grid] + [a.key for a in random]
    repeated = sorted({k for k in keys if keys.count(k) > 1})
    if repeated:
        raise SweepError(f"the key {repeated[0]} is swept twice")
    if not keys:
        raise SweepError("nothing to sweep: give at least one --grid KEY=V1,V2,... or "
                         "--random KEY=LO..HI")
    if len(keys) > MAX_KEYS:
        raise SweepError(f"at most {MAX_KEYS} keys may be swept, got {len(keys)}")
    if random and samples is None:
        raise SweepError("--random needs --samples N (the number of draws)")
    if samples is not None and not random:
        raise SweepError("--samples is for --random keys; none was given")
    draws = samples if random else 1
    assert draws is not None
    total = math.prod(len(a.values) for a in grid) * draws
    if total > MAX_CASES:
        raise SweepError(f"the sweep has {total} cases; at most {MAX_CASES} are allowed")
    import numpy as np

    rng = np.random.default_rng(seed)
    cases = []
    for combo in itertools.product(*(a.values for a in grid)):
        for _ in range(draws):
            case = {a.key: float(v) for a, v in zip(grid, combo, strict=True)}
            case.update({a.key: float(rng.uniform(a.low, a.high)) for a in random})
            cases.append(case)
    return cases


# ---- the study: arm, experiment, overrides ----------------------------------------------------


@dataclass(frozen=True)
class StudySetup:
    """What every case of a sweep shares: the arm file and the experiment as plain data (as
    read from YAML), the validated base arm and the task's constraint."""

    arm_data: Mapping[str, Any]
    arm_source: str
    experiment_name: str
    experiment_data: Mapping[str, Any]   # the experiment's entry merged over the defaults
    experiments_source: str
    arm: Any                             # modelgen.model.arm.Arm
    constraint: Any                      # modelgen.analysis.constraint.Constraint
    #: The plant as another model than the controller's: its description as plain data
    #: (``--plant``; None: the arm file's), its field and beam elements (None: its own), and
    #: whether one is asked for at all (else only ``plant.`` keys make one).
    plant_data: Mapping[str, Any] | None = None
    plant_source: str | None = None
    plant_field: str | None = None
    plant_elements: int | None = None

    @property
    def has_plant(self) -> bool:
        return (self.plant_data is not None or self.plant_field is not None
                or self.plant_elements is not None)


def _merge(base: Mapping, over: Mapping) -> dict:
    out = copy.deepcopy(dict(base))
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = _merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def load_setup(arm_path: str | Path, experiment: str,
               experiments_path: str | Path | None = None, *,
               plant: str | Path | None = None, plant_field: str | None = None,
               plant_elements: int | None = None) -> StudySetup:
    """Read and validate the arm file and the experiments file (default
    ``<arm>-experiments.yaml`` beside the arm); ``experiment`` must be one of its names.
    ``plant``, ``plant_field``, ``plant_elements``: the plant another model than the
    controller's (as ``simulate --plant``), validated here too."""
    from ..analysis.constraint import Constraint
    from ..model.arm import arm_from_dict
    from ..model.yamlfile import load_yaml
    from ..sim.experiment_file import experiments_from_dict
    from ..sim.reproduce import experiments_file

    arm_path = Path(arm_path)
    arm_data = load_yaml(arm_path, ArmError)
    arm = arm_from_dict(arm_data, source=str(arm_path))
    constraint = Constraint.from_task(arm.task, arm.source)
    exp_path = Path(experiments_path) if experiments_path is not None \
        else experiments_file(arm_path)
    data = load_yaml(exp_path, ExperimentError)
    known = experiments_from_dict(data, source=str(exp_path), base_dir=exp_path.parent,
                                  constraint=constraint)
    if experiment not in known:
        raise SweepError(f"--experiment: {exp_path} has no experiment {experiment!r}; known: "
                         f"{', '.join(known)}")
    entry = _merge(data.get("defaults") or {}, data["experiments"][experiment] or {})
    plant_data = load_yaml(Path(plant), ArmError) if plant is not None else None
    setup = StudySetup(arm_data=arm_data, arm_source=str(arm_path),
                       experiment_name=experiment, experiment_data=entry,
                       experiments_source=str(exp_path), arm=arm, constraint=constraint,
                       plant_data=plant_data, plant_source=str(plant) if plant else None,
                       plant_field=plant_field, plant_elements=plant_elements)
    if setup.has_plant:
        from ..sim.plant_model import plant_from_data

        plant_from_data(arm, _plant_inputs(setup, copy.deepcopy(dict(plant_data or arm_data))))
    return setup


def _plant_inputs(setup: StudySetup, data: dict[str, Any]) -> dict[str, Any]:
    return {"arm": data, "source": setup.plant_source or setup.arm_source,
            "field": setup.plant_field, "elements": setup.plant_elements}


def known_keys(setup: StudySetup) -> list[str]:
    """Every key this study accepts (for "did you mean")."""
    arm = setup.arm
    keys = [*GAIN_KEYS, "period", *WALL_KEYS, *RUN_KEYS, *arm.joint_names]
    keys += [f"Lambda.{j}" for j in arm.joint_names] + [f"servo.{j}" for j in arm.joint_names]
    for prefix, data in (("", setup.arm_data), ("plant.", setup.plant_data or setup.arm_data)):
        for element in data.get("chain", []):
            if isinstance(element, Mapping) and isinstance(element.get("name"), str):
                keys += [f"{prefix}{element['name']}.{f}" for f, v in element.items()
                         if isinstance(v, (int, float, Mapping)) and not isinstance(v, bool)]
    return keys


def _unknown(setup: StudySetup, key: str) -> SweepError:
    close = difflib.get_close_matches(key, known_keys(setup), n=1)
    hint = f" (did you mean {close[0]}?)" if close else ""
    return SweepError(f"unknown sweep key {key!r}{hint}; keys: {KEY_HELP}")


def _joint(setup: StudySetup, key: str, name: str) -> str:
    if name not in setup.arm.joint_names:
        raise SweepError(f"sweep key {key!r}: {name!r} is not a joint of {setup.arm.name} "
                         f"({', '.join(setup.arm.joint_names)})")
    return name


def _apply(setup: StudySetup, key: str, value: float, arm: dict, exp: dict,
           controller: dict, plant: dict) -> None:
    """Set ``key`` to ``value`` in the case's arm data, experiment entry, controller
    overrides or plant data (all plain data, modified in place)."""
    head, _, rest = key.partition(".")
    if head == "plant":
        name, _, field = rest.partition(".")
        if not field:
            raise SweepError(f"sweep key {key!r}: expected plant.<element>.<field> (e.g. "
                             "plant.link3.EI)")
        _apply_arm(setup, key, name, field, value, plant)
    elif key in GAIN_KEYS:
        exp["controller"] = dict(exp.get("controller") or {}, **{key: value})
    elif key == "period":
        exp["period"] = controller["period"] = value
    elif key in WALL_KEYS:
        if not isinstance(exp.get("wall"), dict):
            raise SweepError(f"sweep key {key!r}: the experiment has no wall section")
        exp["wall"][WALL_KEYS[key]] = value
    elif key in RUN_KEYS:
        exp[key] = value
    elif key in setup.arm.joint_names:
        initial = exp.get("initial")
        if not isinstance(initial, dict):
            raise SweepError(f"sweep key {key!r}: the experiment has no initial posture")
        if isinstance(initial.get("joints_deg"), dict):
            initial["joints_deg"][key] = value
        elif isinstance(initial.get("joints"), dict):
            initial["joints"][key] = math.radians(value)
        else:
            raise SweepError(f"sweep key {key!r}: the experiment's initial posture gives no "
                             "joints")
    elif head == "Lambda" and rest:
        settings = setup.arm.controller
        if settings is None:
            raise SweepError(f"sweep key {key!r}: the arm file has no controller section")
        gains = controller.get("Lambda") or dict(zip(settings.joints, settings.Lambda,
                                                     strict=True))
        controller["Lambda"] = {**gains, _joint(setup, key, rest): value}
    elif head == "servo" and rest:
        drive = exp.get("drive")
        if not isinstance(drive, dict) or drive.get("type") != "velocity_servo" \
                or not isinstance(drive.get("gains"), dict):
            raise SweepError(f"sweep key {key!r}: the experiment's drive is not a "
                             "velocity_servo with gains")
        drive["gains"][_joint(setup, key, rest)] = value
    elif rest:
        _apply_arm(setup, key, head, rest, value, arm)
    else:
        raise _unknown(setup, key)


def _apply_arm(setup: StudySetup, key: str, name: str, field: str, value: float,
               arm: dict) -> None:
    chain = arm.get("chain")
    elements = [e for e in chain if isinstance(e, dict) and e.get("name") == name] \
        if isinstance(chain, list) else []
    if not elements:
        raise _unknown(setup, key)
    element = elements[0]
    field, _, sub = field.partition(".")
    if sub:
        if not isinstance(element.get(field), dict):
            raise SweepError(f"sweep key {key!r}: {name}.{field} is not a mapping in the arm "
                             "file")
        element[field] = {**element[field], sub: value}
    elif isinstance(element.get(field), dict):
        element[field] = {k: value for k in element[field]}
    elif field in ("type", "name"):
        raise SweepError(f"sweep key {key!r}: {field} is not a number")
    else:
        element[field] = value


# ---- the inputs of one case -------------------------------------------------------------------


def _canonical(data: Any) -> str:
    return json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False, default=str)


def case_inputs(setup: StudySetup, parameters: Mapping[str, float], *,
                linear: bool = False, reference: bool = False) -> dict[str, Any]:
    """The plain-data inputs of one case (what a worker receives): the arm data, the
    experiment entry and the controller overrides with ``parameters`` applied, and ``hash``,
    the SHA-256 of all of it, modelgen's version, every file of the package (the code that
    computes a row, the generator and templates of the C it runs:
    :func:`modelgen.cache.package_fingerprint`) and the rules of a case's row
    (:data:`modelgen.study.cases.RESULT_VERSION`); with ``linear`` the case also asks for the
    linear prediction (``sweep --linear``), with ``reference`` the reference controller
    instead of the emitted C. Not validated yet: see :func:`validate_case`."""
    from .._version import __version__
    from ..cache import package_fingerprint
    from .cases import RESULT_VERSION

    arm = copy.deepcopy(dict(setup.arm_data))
    exp = copy.deepcopy(dict(setup.experiment_data))
    plant = copy.deepcopy(dict(setup.plant_data or setup.arm_data))
    controller: dict[str, Any] = {}
    for key, value in parameters.items():
        _apply(setup, key, float(value), arm, exp, controller, plant)
    inputs = {"arm": arm, "arm_source": setup.arm_source, "experiment_name":
              setup.experiment_name, "experiment": exp, "controller": controller}
    if setup.has_plant or any(k.startswith("plant.") for k in parameters):
        inputs["plant"] = _plant_inputs(setup, plant)
    if linear:
        inputs["linear"] = True
    if reference:
        inputs["reference"] = True
    digest = hashlib.sha256(_canonical({"modelgen": __version__, "rules": RESULT_VERSION,
                                        "code": package_fingerprint(), **inputs}).encode())
    return {**inputs, "parameters": dict(parameters), "hash": digest.hexdigest()}


def describe(parameters: Mapping[str, float]) -> str:
    """``K_v=32, period=0.02`` for messages."""
    return ", ".join(f"{k}={v:g}" for k, v in parameters.items())


def validate_case(inputs: Mapping[str, Any], *, arms: dict[str, Any] | None = None) -> Any:
    """Validate one case's inputs with the readers of the arm and experiments files and the
    controller settings; returns ``(arm, experiment, controller settings)``. ``arms`` memoises
    the arms already read and their constraints (by their data). Raises :class:`SweepError`
    naming the case."""
    from ..analysis.constraint import Constraint
    from ..model.arm import arm_from_dict
    from ..sim.experiment_file import experiments_from_dict

    where = f"case {describe(inputs['parameters'])}"
    try:
        arm_key = _canonical(inputs["arm"])
        known = arms.get(arm_key) if arms is not None else None
        if known is None:
            arm = arm_from_dict(inputs["arm"], source=inputs["arm_source"])
            known = (arm, Constraint.from_task(arm.task, arm.source))
            if arms is not None:
                arms[arm_key] = known
        arm, constraint = known
        name = inputs["experiment_name"]
        experiment = experiments_from_dict({"experiments": {name: inputs["experiment"]}},
                                           source="the sweep's experiment",
                                           constraint=constraint)[name]
        if arm.controller is None:
            raise ArmError("missing: the arm file has no controller section",
                           source=arm.source, field="controller")
        settings = arm.controller.with_overrides(inputs["controller"])
        settings.with_overrides(dict(experiment.gain_overrides))
        if inputs.get("plant") is not None:
            from ..sim.plant_model import plant_from_data

            plant = plant_from_data(arm, inputs["plant"])
            experiment.check_names(plant.name, plant.joint_names, plant.deflection_names)
    except ModelgenError as exc:
        raise SweepError(f"{where}: {exc}") from None
    return arm, experiment, settings


__all__ = ["GAIN_KEYS", "KEY_HELP", "MAX_CASES", "GridAxis", "RandomAxis", "StudySetup",
           "SweepError", "case_inputs", "describe", "known_keys", "load_setup", "make_cases",
           "parse_grid", "parse_random", "validate_case"]
