"""Keep the notebooks in this folder stored clean: no outputs, no execution counts, no run
metadata (timings, the interpreter's version), so that a diff shows only what was written.

    python notebooks/clean_notebooks.py            # strip every notebook here, in place
    python notebooks/clean_notebooks.py --check    # list the notebooks that are not clean

Only the standard library is used (the notebooks are JSON), so the check runs without
Jupyter installed; ``tests/test_notebooks.py`` calls :func:`problems`.
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
#: Cell metadata that records a run (nbclient's timings, classic Notebook's view state).
RUN_METADATA = ("execution", "ExecuteTime", "collapsed", "scrolled")
#: Notebook metadata that records the machine or a run.
NOTEBOOK_RUN_METADATA = ("widgets", "varInspector", "toc")
#: ``language_info`` is stored as just the language's name (no interpreter version).
LANGUAGE_INFO = {"name": "python"}


def problems(nb: dict[str, Any]) -> list[str]:
    """What keeps the notebook ``nb`` (parsed JSON) from being clean; empty when it is."""
    found = []
    for index, cell in enumerate(nb.get("cells", [])):
        where = f"cell {index} ({cell.get('id', 'no id')})"
        if cell.get("cell_type") == "code":
            if cell.get("outputs"):
                found.append(f"{where}: has outputs")
            if cell.get("execution_count") is not None:
                found.append(f"{where}: has an execution count")
        if cell.get("cell_type") != "code" and ("outputs" in cell or "execution_count" in cell):
            found.append(f"{where}: a {cell.get('cell_type')} cell with code-cell fields")
        for key in RUN_METADATA:
            if key in cell.get("metadata", {}):
                found.append(f"{where}: run metadata {key!r}")
        if cell.get("attachments"):
            found.append(f"{where}: has attachments")
    metadata = nb.get("metadata", {})
    for key in NOTEBOOK_RUN_METADATA:
        if key in metadata:
            found.append(f"notebook metadata {key!r}")
    if metadata.get("language_info", LANGUAGE_INFO) != LANGUAGE_INFO:
        found.append(f"notebook metadata 'language_info' is not {LANGUAGE_INFO}")
    return found


def clean(nb: dict[str, Any]) -> dict[str, Any]:
    """A copy of ``nb`` with outputs, execution counts and run metadata removed."""
    nb = copy.deepcopy(nb)
    for cell in nb.get("cells", []):
        if cell.get("cell_type") == "code":
            cell["outputs"] = []
            cell["execution_count"] = None
        else:
            cell.pop("outputs", None)
            cell.pop("execution_count", None)
        cell.pop("attachments", None)
        for key in RUN_METADATA:
            cell.get("metadata", {}).pop(key, None)
    metadata = nb.setdefault("metadata", {})
    for key in NOTEBOOK_RUN_METADATA:
        metadata.pop(key, None)
    metadata["language_info"] = dict(LANGUAGE_INFO)
    return nb


def dumps(nb: dict[str, Any]) -> str:
    """The notebook as Jupyter writes it: sorted keys, one-space indents, UTF-8, a final
    newline."""
    return json.dumps(nb, sort_keys=True, indent=1, ensure_ascii=False) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true",
                        help="only report the notebooks that are not clean (exit status 1)")
    parser.add_argument("paths", nargs="*", type=Path,
                        help="notebooks (default: every .ipynb in this folder)")
    args = parser.parse_args(argv)
    paths = args.paths or sorted(HERE.glob("*.ipynb"))
    dirty = 0
    for path in paths:
        nb = json.loads(path.read_text(encoding="utf-8"))
        found = problems(nb)
        if not found:
            continue
        dirty += 1
        if args.check:
            print(f"{path.name}: not clean")
            for problem in found:
                print(f"  {problem}")
        else:
            path.write_text(dumps(clean(nb)), encoding="utf-8")
            print(f"{path.name}: cleaned ({len(found)} problems)")
    return 1 if args.check and dirty else 0


if __name__ == "__main__":
    sys.exit(main())
