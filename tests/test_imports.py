"""What importing modelgen costs and how its modules import each other: ``import modelgen``
and the command line's help load none of SymPy, SciPy, CasADi, Matplotlib or NumPy (they are
imported where a name needs them), every public name of the package still resolves, no
import circle, and every name has one home."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import modelgen

HEAVY = ("sympy", "scipy", "casadi", "matplotlib", "dask", "numpy")


def _loaded_after(code: str) -> set[str]:
    probe = (f"import sys\n{code}\n"
             f"print('loaded:' + ','.join(m for m in {HEAVY!r} if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True, timeout=120).stdout.splitlines()[-1]
    assert out.startswith("loaded:"), out
    return set(filter(None, out.removeprefix("loaded:").split(",")))


def test_import_modelgen_loads_no_heavy_library() -> None:
    assert _loaded_after("import modelgen") == set()


def test_the_help_loads_no_heavy_library() -> None:
    code = ("import contextlib, io\nfrom modelgen import cli\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            "    try:\n        cli.main(['--help'])\n    except SystemExit:\n        pass")
    assert _loaded_after(code) == set()


def test_every_public_name_resolves_to_its_home() -> None:
    for name in modelgen.__all__:
        value = getattr(modelgen, name)
        assert value is not None, name
    assert modelgen.derive.__module__ == "modelgen.model.derive"
    assert modelgen.Arm.__module__ == "modelgen.model.arm"
    assert sorted(dir(modelgen)) == sorted(modelgen.__all__)


# ---- how the modules import each other ------------------------------------------------------

PACKAGE = Path(modelgen.__file__).resolve().parent


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports() -> dict[str, set[str]]:
    """Every module of the package and the package modules it imports, anywhere in its code
    (inside functions and ``TYPE_CHECKING`` blocks too): ``from .x import y`` counts as
    importing ``x.y`` when that is a module, else ``x``."""
    paths = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    edges: dict[str, set[str]] = {name: set() for name in paths}
    for name, path in paths.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                    source = ".".join(base + ([node.module] if node.module else []))
                else:
                    source = node.module or ""
                for alias in node.names:
                    target = f"{source}.{alias.name}"
                    target = target if target in paths else source
                    if target in paths and target != name:
                        edges[name].add(target)
            elif isinstance(node, ast.Import):
                edges[name].update(a.name for a in node.names if a.name in paths)
    return edges


@pytest.mark.slow
def test_no_module_imports_itself_round_a_circle() -> None:
    """No import cycle between the package's modules, inside a folder either (depth-first
    search for a back edge)."""
    edges = _imports()
    state: dict[str, int] = {}
    cycles: list[list[str]] = []

    def visit(name: str, path: list[str]) -> None:
        state[name] = 1
        for target in sorted(edges[name]):
            if state.get(target) == 1:
                cycles.append(path[path.index(target):] + [target])
            elif target not in state:
                visit(target, [*path, target])
        state[name] = 2

    for name in sorted(edges):
        if name not in state:
            visit(name, [name])
    assert not cycles, "\n".join(" -> ".join(c) for c in cycles)


@pytest.mark.slow
def test_names_have_one_home() -> None:
    """Outside a subpackage's ``__init__`` no module re-exports: its ``__all__`` lists only
    names it defines, no import is kept with ``noqa: F401``, and no module ``__getattr__``
    hands out names of another (the package root's lazy loader aside)."""
    problems = []
    for path in sorted(PACKAGE.rglob("*.py")):
        if path.name == "__init__.py":
            continue
        text = path.read_text()
        tree = ast.parse(text)
        defined = {n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
        listed: list[str] = []
        for node in tree.body:
            if isinstance(node, (ast.Assign, ast.AnnAssign)):
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                defined |= {n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name)}
                if any(isinstance(t, ast.Name) and t.id == "__all__" for t in targets):
                    listed = [e.value for e in node.value.elts]
        where = path.relative_to(PACKAGE.parent)
        problems += [f"{where}: __all__ lists {n}, defined elsewhere" for n in listed
                     if n not in defined]
        problems += [f"{where}: a re-export kept with noqa: F401" for line in text.splitlines()
                     if "noqa: F401" in line]
        problems += [f"{where}: a module __getattr__" for n in tree.body
                     if isinstance(n, ast.FunctionDef) and n.name == "__getattr__"]
    assert not problems, "\n".join(problems)


@pytest.mark.slow
def test_every_import_inside_the_package_resolves() -> None:
    """Every ``from X import y`` in the package's code, in functions too (where a broken one
    would wait for its first call), names something X has."""
    import importlib

    broken = []
    for path in sorted(PACKAGE.rglob("*.py")):
        name = _module_name(path)
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, ast.ImportFrom) or node.module == "__future__":
                continue
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                source = ".".join(base + ([node.module] if node.module else []))
            elif (node.module or "").startswith("modelgen"):
                source = node.module
            else:
                continue
            module = importlib.import_module(source)
            for alias in node.names:
                if not hasattr(module, alias.name):
                    try:
                        importlib.import_module(f"{source}.{alias.name}")
                    except ImportError:
                        broken.append(f"{path.relative_to(PACKAGE.parent)}:{node.lineno}: "
                                      f"{source} has no {alias.name}")
    assert not broken, "\n".join(broken)


def test_one_class_per_name_across_the_package() -> None:
    """No two modules define a class of the same name (two ``TaskSettings`` made
    ``decompose(model, wall, settings=arm.task)`` fail)."""
    homes: dict[str, list[str]] = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, ast.ClassDef):
                homes.setdefault(node.name, []).append(_module_name(path))
    twice = {name: where for name, where in homes.items() if len(where) > 1}
    assert not twice, twice
