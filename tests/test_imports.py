"""What importing modelgen costs and how its modules import each other: ``import modelgen``
and the command line's help load none of SymPy, SciPy, CasADi or Matplotlib (they are
imported where a name needs them), and every public name of the package still resolves."""

from __future__ import annotations

import subprocess
import sys

import modelgen

HEAVY = ("sympy", "scipy", "casadi", "matplotlib", "dask")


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
