"""Paths and helpers shared by the tests."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from modelgen.cli import main

#: The repository, ADAM's arm file and the golden emitted code.
ROOT = Path(__file__).resolve().parent.parent
ADAM = ROOT / "arms" / "adam.yaml"
GOLDEN = ROOT / "generated" / "adam"
#: Skip a test that compiles C where no compiler is installed.
NEEDS_CC = pytest.mark.needs_cc  # skipped where there is no C compiler (conftest)


def task_decompose(model: Any, constraint: Any = None, *, nominal: Any = None,
                   **options: Any) -> Any:
    """:func:`modelgen.decompose` of ``model`` with its arm file's task for what is not given,
    as the pipeline passes it: the constraint (:func:`modelgen.pipeline.task_constraint`),
    the nominal posture and the decomposition options, ``options`` (``samples=50`` ...) on
    top of the task's; the path's arguments (``direction`` ...) passed on."""
    from dataclasses import fields, replace

    import modelgen
    from modelgen.model.settings import DecompositionSettings
    from modelgen.pipeline import task_constraint

    task = model.arm.task
    keys = {f.name for f in fields(DecompositionSettings)}
    path = {k: v for k, v in options.items() if k not in keys}
    given = {k: v for k, v in options.items() if k in keys}
    return modelgen.decompose(model, task_constraint(model.arm, constraint),
                              nominal=task.nominal if nominal is None else nominal,
                              options=replace(task.decomposition, **given), **path)


def cli_error(capsys: Any, *argv: Any) -> str:
    """Run ``modelgen ARGV``: it must return 2 with exactly one line on standard error,
    ``modelgen: error: ...``, and no traceback. Returns that line."""
    assert main([str(a) for a in argv]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("modelgen: error: "), err
    assert err.endswith("\n") and err.count("\n") == 1, err
    return lines[0]


#: ADAM's link 5 (paper): EI [N m^2] (both directions), GJ [N m^2], length and elastic length
#: [m], tip mass [kg], rod diameter [m].
EI5, GJ5, L5, LE5, M5, D5 = 100.8, 78.54, 0.5, 0.394, 0.5, 0.010


def link5_alone(**link: Any) -> Any:
    """ADAM's link 5 alone, clamped at its root (a locked joint), a massless hand after its
    tip on a wrist joint; ``link`` adds to or overrides the elastic link's fields."""
    import modelgen

    fields = {"type": "elastic_link", "name": "link5", "length": L5, "elastic_length": LE5,
              "EI": EI5, "GJ": GJ5, "tip_mass": M5, **link}
    return modelgen.arm_from_dict({
        "name": "link5_alone", "gravity": [0.0, 0.0, 0.0],
        "chain": [{"type": "joint", "name": "root", "axis": [0, 0, 1], "fixed_angle": 0.0},
                  fields,
                  {"type": "joint", "name": "wrist", "axis": [0, 0, 1], "drive_inertia": 0.01},
                  {"type": "offset", "translation": [0.125, 0.0, 0.0]}],
        "end_effector": {"point": [0.0, 0.0, 0.0]}})


def free_swing_energy(model: Any, q0: Any, duration: float, points: int, *,
                      rtol: float = 1e-10, atol: float = 1e-12) -> tuple[Any, Any, float]:
    """Release ``model`` at rest from ``q0`` (n,) and integrate its forward dynamics (no
    inputs) over ``duration`` [s] with DOP853; returns the solution, the total energy
    (kinetic + potential [J]) at ``points`` equal times, and a scale of it (|E0| + 1 J)."""
    import numpy as np
    import scipy.integrate

    n = model.n
    x0 = np.concatenate([np.asarray(q0, dtype=float), np.zeros(n)])

    def rhs(_t: float, x: Any) -> Any:
        return np.concatenate([x[n:], model.forward_dynamics(x[:n], x[n:])])

    t = np.linspace(0.0, duration, points)
    sol = scipy.integrate.solve_ivp(rhs, (0.0, duration), x0, t_eval=t, rtol=rtol, atol=atol,
                                    method="DOP853")
    assert sol.success, sol.message
    energy = np.array([model.kinetic_energy(x[:n], x[n:]) + model.potential_energy(x[:n])
                       for x in sol.y.T])
    return sol, energy, float(abs(energy[0]) + 1.0)


def reseal(path: Path, kind: str, content: dict, key: bytes | None = None) -> None:
    """Write ``content`` (its ``mac`` member dropped) to ``path`` sealed like modelgen does,
    with the session's cache key or ``key``: a forged file that passes the MAC."""
    from modelgen import cache

    content = {k: v for k, v in content.items() if k != "mac"}
    path.write_bytes(cache.seal(path, kind, json.dumps(content).encode(),
                                key or cache.cache_secret()))


def copy_of_the_package(folder: Path) -> Path:
    """A copy of the installed ``modelgen`` package (byte code left out) in ``folder``, for
    tests that change a byte of its sources and point :mod:`modelgen.cache` at the copy."""
    import shutil

    import modelgen

    copy = folder / "modelgen"
    shutil.copytree(Path(modelgen.__file__).resolve().parent, copy,
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    return copy
