"""What a wheel holds, decided by pyproject.toml: every subpackage, the templates and the arms,
and nothing from beside the package (an output folder, build metadata). A fast check of the
configuration; ``.ci/run`` builds and installs a real wheel."""

from __future__ import annotations

import fnmatch
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "modelgen"


@pytest.fixture(scope="module")
def setuptools_config() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]


def _found(config: dict, where: Path) -> set[str]:
    """The packages setuptools finds below ``where`` with the project's ``packages.find``
    (namespace packages included, as pyproject.toml's default is)."""
    setuptools = pytest.importorskip("setuptools")
    find = config["packages"]["find"]
    return set(setuptools.find_namespace_packages(where=str(where), include=find["include"],
                                                  exclude=find.get("exclude", ())))


@pytest.mark.slow
def test_every_subpackage_is_found(setuptools_config: dict) -> None:
    subpackages = {".".join(p.parent.relative_to(ROOT).parts)
                   for p in PACKAGE.rglob("__init__.py")}
    assert {"modelgen", "modelgen.model", "modelgen.analysis", "modelgen.control",
            "modelgen.emit", "modelgen.sim"} <= subpackages
    assert subpackages <= _found(setuptools_config, ROOT)


def test_nothing_beside_the_package_is_found(setuptools_config: dict, tmp_path: Path) -> None:
    """``modelgen-out/`` (the default output folder, which holds emitted Python) once went
    into the wheel as a namespace package: the pattern ``modelgen*`` matched it."""
    for folder in ("modelgen/model", "modelgen-out/adam/generated/python", "modelgen.egg-info",
                   "modelgen_extra"):
        (tmp_path / folder).mkdir(parents=True)
        (tmp_path / folder / "x.py").write_text("")
    (tmp_path / "modelgen" / "__init__.py").write_text("")
    (tmp_path / "modelgen" / "model" / "__init__.py").write_text("")
    assert _found(setuptools_config, tmp_path) == {"modelgen", "modelgen.model"}


def test_templates_and_arms_are_package_data(setuptools_config: dict) -> None:
    patterns = setuptools_config["package-data"]["modelgen"]
    data = [p.relative_to(PACKAGE).as_posix()
            for folder in ("templates", "arms") for p in (PACKAGE / folder).rglob("*")
            if p.is_file() and "__pycache__" not in p.parts]
    assert any(d.endswith(".jinja") for d in data) and "arms/adam.yaml" in data
    missing = [d for d in data if not any(fnmatch.fnmatchcase(d, pat) for pat in patterns)]
    assert not missing, f"not in the wheel: {missing}"
