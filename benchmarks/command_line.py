"""Start-up and warm-run times of the command line, in fresh processes, as a user waits for them.

Run from the repository root (with modelgen installed, e.g. ``pip install -e .``)::

    python benchmarks/command_line.py [--repeat R]

Each row is the median wall time of R fresh processes (``subprocess.run``, from the start of the
process to its exit, the interpreter's start-up and every import included), beside its target
and the interpreter alone (``python -c pass``) as the baseline measured in the
same run, and the processor time the process used (user + system: what the run costs with
the machine to itself, where other work stretches the wall time):

* ``import modelgen``: ``python -c "import modelgen"``;
* ``modelgen --help``;
* ``modelgen simulate arms/adam.yaml --experiment z`` with a warm cache: the derivation, the
  compiled plant and the emitted controller already in the cache folder (one untimed run fills
  it), into a temporary output folder with ``--force``; its views (the HTML replay) included.

The cache folder is a temporary one (``MODELGEN_CACHE_DIR``, with its own key file), so the
user's cache is neither read nor changed. Python's byte code is cached too, as for an installed
package (pip compiles it at install): into a temporary folder (``PYTHONPYCACHEPREFIX``), filled
by the untimed run, even where ``PYTHONDONTWRITEBYTECODE`` is set; ``--source`` measures with
every module compiled from source in every process instead (what an editable install under
``PYTHONDONTWRITEBYTECODE`` does).
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import ARM_FILE, REPO, load_average, nproc, versions

#: Targets [s] by row (wall, fresh process).
TARGETS = {"import modelgen": 0.4, "modelgen --help": 0.3, "simulate z (warm cache)": 2.0}


def _wall(cmd: list[str], env: dict[str, str], cwd: Path) -> tuple[float, float]:
    """Wall time [s] and processor time (user + system, the process and its children) [s]
    of one run of ``cmd``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True, check=False)
    elapsed = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({done.returncode}):\n{done.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return elapsed, cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeat", type=int, default=5, help="fresh processes per row")
    parser.add_argument("--source", action="store_true",
                        help="no byte code cache: every module compiled in every process")
    args = parser.parse_args()
    if args.repeat < 1:
        parser.error("--repeat: at least 1")
    modelgen = str(Path(sys.executable).with_name("modelgen"))
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, MODELGEN_CACHE_DIR=str(Path(tmp) / "cache"),
                   MODELGEN_CACHE_KEY=str(Path(tmp) / "key" / "cache-key"))
        if args.source:
            env["PYTHONDONTWRITEBYTECODE"] = "1"
        else:
            env.pop("PYTHONDONTWRITEBYTECODE", None)
            env["PYTHONPYCACHEPREFIX"] = str(Path(tmp) / "pycache")
        out = Path(tmp) / "out"
        simulate = [modelgen, "simulate", str(ARM_FILE), "--experiment", "z", "--out",
                    str(out), "--force"]
        rows = {
            "python -c pass (baseline)": [sys.executable, "-c", "pass"],
            "import modelgen": [sys.executable, "-c", "import modelgen"],
            "modelgen --help": [modelgen, "--help"],
            "simulate z (warm cache)": simulate,
        }
        first, _ = _wall(simulate, env, REPO)  # fills the caches: derivation, plant, emission
        for cmd in rows.values():  # and the byte code of what the other rows import
            _wall(cmd, env, REPO)
        times: dict[str, list[float]] = {name: [] for name in rows}
        cpu: dict[str, list[float]] = {name: [] for name in rows}
        for _ in range(args.repeat):  # interleaved: a load change touches every row alike
            for name, cmd in rows.items():
                wall, used = _wall(cmd, env, REPO)
                times[name].append(wall)
                cpu[name].append(used)
    base = statistics.median(times["python -c pass (baseline)"])
    print(f"# command line, {nproc()} processors, load {load_average()}, "
          f"{versions('sympy', 'casadi', 'numpy')}, Python {sys.version.split()[0]}")
    code = ("every module compiled from source in every process" if args.source
            else "byte code cached, as installed")
    print(f"\nmedian of {args.repeat} fresh processes each ({code}); the first simulate "
          f"(filling the cache) took {first:.2f} s\n")
    print("| command | wall, median [s] | min-max [s] | over the interpreter [s] | "
          "processor time, median [s] | target [s] | met |")
    print("|---|---|---|---|---|---|---|")
    for name, ts in times.items():
        med = statistics.median(ts)
        target = TARGETS.get(name)
        met = "" if target is None else ("yes" if med <= target else "no")
        print(f"| {name} | {med:.2f} | {min(ts):.2f}-{max(ts):.2f} | {med - base:.2f} | "
              f"{statistics.median(cpu[name]):.2f} | {'' if target is None else f'{target:g}'}"
              f" | {met} |")


if __name__ == "__main__":
    main()
