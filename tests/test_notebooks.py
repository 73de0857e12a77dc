"""The notebooks in notebooks/: stored without outputs, and each runs top to bottom.

Execution needs nbclient, nbformat and ipykernel (not in the core dependencies); without them
those tests are skipped and the storage check still runs. The kernel is started with this
interpreter (a kernelspec written into a temporary folder, pointing at ``sys.executable``), so
the notebooks see the modelgen under test whatever other Jupyter kernels are installed.
"""

from __future__ import annotations

import importlib.util
import json
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOK_DIR = ROOT / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))
EXPECTED = ("01_adam_model.ipynb", "02_experiments.ipynb", "03_new_arm.ipynb",
            "04_symbolic_parameters.ipynb", "05_panda_from_urdf.ipynb")
#: Seconds any one cell may take (the slowest takes a few seconds).
CELL_TIMEOUT = 180
KERNEL_NAME = "modelgen-test-python"
RUNTIME = ("nbclient", "nbformat", "ipykernel")


def _clean_helper():
    spec = importlib.util.spec_from_file_location("clean_notebooks",
                                                  NOTEBOOK_DIR / "clean_notebooks.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _listing(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")
            if "__pycache__" not in p.parts and ".ipynb_checkpoints" not in p.parts}


def test_the_notebooks_are_there():
    assert set(EXPECTED) <= {p.name for p in NOTEBOOKS}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_stored_without_outputs(path):
    problems = _clean_helper().problems(json.loads(path.read_text(encoding="utf-8")))
    assert not problems, (f"{path.name} is not stored clean (run "
                          f"`python notebooks/clean_notebooks.py`): {problems}")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_no_machine_paths(path):
    text = path.read_text(encoding="utf-8")
    home = str(Path.home())
    fragments = [str(ROOT), "/tmp/", "/home/", "/Users/"] + ([home] if len(home) > 1 else [])
    for fragment in fragments:
        assert fragment not in text, f"{path.name} contains the machine path {fragment!r}"


@pytest.fixture(scope="module")
def kernel_manager_class(tmp_path_factory):
    """A kernel manager class whose only kernelspec starts ipykernel on this interpreter."""
    missing = [name for name in RUNTIME if importlib.util.find_spec(name) is None]
    if missing:
        pytest.skip(f"cannot execute the notebooks: {', '.join(missing)} not importable by "
                    f"{sys.executable} (pip install nbclient nbformat ipykernel)")
    from jupyter_client.kernelspec import KernelSpecManager
    from jupyter_client.manager import AsyncKernelManager
    from traitlets import default

    kernels = tmp_path_factory.mktemp("jupyter") / "kernels"
    spec_dir = kernels / KERNEL_NAME
    spec_dir.mkdir(parents=True)
    (spec_dir / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "Python (modelgen tests)", "language": "python"}), encoding="utf-8")

    class ThisInterpreter(AsyncKernelManager):
        @default("kernel_spec_manager")
        def _only_this_interpreter(self):
            return KernelSpecManager(kernel_dirs=[str(kernels)], ensure_native_kernel=False)

    return ThisInterpreter


@pytest.fixture(scope="module")
def shared_cache(tmp_path_factory):
    """One derivation cache for the notebooks of this run (01 and 02 both derive ADAM)."""
    return tmp_path_factory.mktemp("notebook-cache")


@pytest.mark.slow
@pytest.mark.parametrize("name", EXPECTED)
def test_runs_top_to_bottom(name, kernel_manager_class, shared_cache, monkeypatch):
    import nbformat
    from nbclient import NotebookClient
    from nbclient.exceptions import CellExecutionError

    # the kernel inherits the environment: a private derivation cache, a headless backend
    monkeypatch.setenv("MODELGEN_CACHE_DIR", str(shared_cache))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    path = NOTEBOOK_DIR / name
    nb = nbformat.read(path, as_version=4)
    # a last cell, run in the same kernel, reports which interpreter ran the notebook
    nb.cells.append(nbformat.v4.new_code_cell("import sys\nprint(sys.prefix)"))
    before = _listing(NOTEBOOK_DIR)
    client = NotebookClient(nb, kernel_name=KERNEL_NAME, kernel_manager_class=kernel_manager_class,
                            timeout=CELL_TIMEOUT, allow_errors=False,
                            resources={"metadata": {"path": str(NOTEBOOK_DIR)}})
    start = time.perf_counter()
    try:
        client.execute()
    except CellExecutionError as exc:
        pytest.fail(f"{name}: a cell failed\n{exc}", pytrace=False)
    seconds = time.perf_counter() - start
    print(f"{name}: {seconds:.1f} s")

    errors = [out for cell in nb.cells if cell.cell_type == "code"
              for out in cell.outputs if out.output_type == "error"]
    assert not errors, f"{name}: error outputs {[e.ename for e in errors]}"
    assert nb.cells[-1].outputs[0].text.strip() == sys.prefix, "ran on another interpreter"
    assert _listing(NOTEBOOK_DIR) == before, f"{name} wrote files into notebooks/"
    # the stored file is untouched by the run
    assert not _clean_helper().problems(json.loads(path.read_text(encoding="utf-8")))


@pytest.mark.slow
@pytest.mark.parametrize("name", [n for n in EXPECTED if "find_repo_root" in
                                  (NOTEBOOK_DIR / n).read_text(encoding="utf-8")])
def test_finds_the_repository_from_its_root(name, kernel_manager_class, shared_cache,
                                            monkeypatch):
    """The set-up cell, run with the repository root as the working directory."""
    import nbformat
    from nbclient import NotebookClient

    monkeypatch.setenv("MODELGEN_CACHE_DIR", str(shared_cache))
    nb = nbformat.read(NOTEBOOK_DIR / name, as_version=4)
    setup = next(cell for cell in nb.cells if cell.cell_type == "code")
    nb.cells = [setup, nbformat.v4.new_code_cell("print(ROOT)")]
    NotebookClient(nb, kernel_name=KERNEL_NAME, kernel_manager_class=kernel_manager_class,
                   timeout=CELL_TIMEOUT, resources={"metadata": {"path": str(ROOT)}}).execute()
    assert Path(nb.cells[-1].outputs[0].text.strip()) == ROOT
