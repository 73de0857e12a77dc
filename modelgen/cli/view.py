"""``modelgen view``: the interactive 3-D view of an arm as one offline HTML file
(:mod:`modelgen.viewer`), and with ``--png`` a still of it taken by a headless browser."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..errors import ModelgenError
from .options import FIELDS, add_command, parse_integer, parse_number, parse_posture

#: The most modes --modes animates (modelgen.viewer.build.MAX_MODES, kept here for the help).
MAX_MODES = 12


def cmd_view(args: argparse.Namespace) -> int:
    from ..model.arm import load_arm
    from ..output import check_file, write_file
    from ..viewer.build import view_scene
    from ..viewer.render import html, require_plotly

    require_plotly()  # before any work: one line saying how to install it
    modes = parse_integer(args.modes, "--modes", 0, MAX_MODES) or 0
    wall_k = parse_number(args.contact, "--contact", lambda v: 0.0 < v <= 1e9,
                          "a wall stiffness in N/m, above 0 and at most 1e9")
    if wall_k is not None and not modes:
        raise ModelgenError("--contact: the modes against the wall; give --modes N too")
    if args.posture is not None and args.run is not None:
        raise ModelgenError("--posture: not with --run (the run's first sample is the "
                            "posture)")
    check_file(args.output, force=args.force, suffix=".html", what="view")
    if args.png is not None:
        check_file(args.png, force=args.force, suffix=".png", what="still")
    arm = load_arm(args.arm)
    posture = None if args.posture is None else parse_posture(args.posture, arm.joint_names)
    scene = view_scene(arm, posture=posture, field=args.field, modes=modes, contact=wall_k,
                       run=args.run, experiments=args.experiments, frames=args.frames)
    page = html(scene)
    print(scene.posture_label)
    print(scene.static_label)
    for animation in scene.animations:
        print(animation.label)
    print(f"wrote {write_file(args.output, page, force=args.force, suffix='.html')}")
    if args.png is not None:
        from ..viewer.still import still

        print(f"wrote {still(page, args.png, force=args.force)}")
    return 0


#: The most frames of each run's view that reproduce and simulate write (a stated decimation).
RUN_VIEW_FRAMES = 150


def write_run_views(model: Any, out: Path, names: Sequence[str], *,
                    experiments: Any, force: bool) -> list[Path]:
    """``<name>.html`` beside each run's CSV in ``out`` (the replay of :mod:`modelgen.viewer`,
    at most :data:`RUN_VIEW_FRAMES` frames, the desired position from ``experiments``: the
    experiments as read, by name, or their file) and one ``plotly.min.js`` they share (so the
    pages open offline); nothing, with a note, without plotly. A run that cannot be replayed
    is named in a note and skipped."""
    import importlib.util

    from ..output import OutputFolder
    from ..viewer.build import view_scene
    from ..viewer.render import html

    if importlib.util.find_spec("plotly") is None:
        print("views not written: they need plotly (pip install 'modelgen[view]'); "
              "--no-view leaves them out")
        return []
    files: dict[str, str] = {}
    for name in names:
        try:
            scene = view_scene(model.arm, run=out / f"{name}.csv", experiments=experiments,
                               model=model, max_frames=RUN_VIEW_FRAMES)
        except ModelgenError as exc:
            print(f"view of {name} not written: {exc}")
            continue
        files[f"{name}.html"] = html(scene, plotlyjs="directory")
    if not files:
        return []
    from plotly.offline import get_plotlyjs

    files["plotly.min.js"] = get_plotlyjs()
    written = OutputFolder(out, force=force).write(files)
    print(f"wrote {len(files) - 1} view{'s' if len(files) > 2 else ''} "
          f"({', '.join(n for n in files if n.endswith('.html'))}) and plotly.min.js in {out}")
    return written


def add_commands(sub: Any) -> list[argparse.ArgumentParser]:
    """``view``."""
    p = add_command(sub, "view", "an interactive 3-D view of the arm (links, joints and axes, "
                                 "centres of mass, the wall, the static deflection, modes, "
                                 "a replayed run) as one offline HTML file", cmd_view)
    p.add_argument("-o", "--output", metavar="VIEW.html", required=True,
                   help="the HTML file (self-contained: opens without a network)")
    p.add_argument("--posture", metavar="NAME=DEG,...",
                   help="joint angles [deg] over the task's nominal posture on the "
                        "constraint, each joint at most once, |DEG| <= 720")
    p.add_argument("--field", choices=FIELDS,
                   help="the elastic field of every link (default: the file's)")
    p.add_argument("--modes", metavar="N",
                   help=f"animate the N lowest modes (0 to {MAX_MODES}), joints locked and "
                        "with the servo in the loop, as `modes` computes them")
    p.add_argument("--contact", metavar="N_PER_M",
                   help="the modes against the task's wall of this normal stiffness [N/m] "
                        "(contact kept) instead of the free arm's")
    p.add_argument("--run", metavar="RUN.csv",
                   help="replay a CSV written by simulate or reproduce (time slider, play, "
                        "deflections magnified, contact force, desired position)")
    p.add_argument("--experiments", metavar="FILE",
                   help="the experiments file whose experiment named as the run gives the "
                        "desired position (default: <arm>-experiments.yaml beside the arm)")
    p.add_argument("--frames", action="store_true",
                   help="also the frames (x, y, z axes) of the base, every joint and every "
                        "elastic-link tip")
    p.add_argument("--png", metavar="VIEW.png",
                   help="also a still of the view (needs chromium)")
    return [p]
