"""A still picture of a :class:`~modelgen.viewer.scene.Scene` drawn with Matplotlib alone (no
browser, no plotly): the arm at its posture with its magnified static deflection, its joints
and their axes, the end-effector, the wall's patch with the side the arm lives on, and
gravity. ``reproduce`` puts it at the top of its report (``arm.png``); ``modelgen view
--png`` takes the interactive page's own still instead (a browser)."""

from __future__ import annotations

import textwrap
from pathlib import Path
from typing import Any

import numpy as np

from .scene import Arrow, Scene

#: The picture written beside ``reproduce``'s report.
ARM_PICTURE = "arm.png"
#: The drawn length of a joint's axis, per unit reach.
AXIS_FRACTION = 0.12
#: The view: elevation and azimuth [deg] of Matplotlib's 3-D axes.
VIEW = (20.0, -60.0)


def _arrow(ax: Any, arrow: Arrow | None, color: str) -> None:
    if arrow is None:
        return
    o, v = arrow.origin, arrow.vector
    ax.quiver(o[0], o[1], o[2], v[0], v[1], v[2], color=color, linewidth=1.2,
              arrow_length_ratio=0.25)
    ax.text(*(o + v), arrow.label, color=color, fontsize=6)


def draw(scene: Scene) -> Any:
    """The scene's still as a Matplotlib figure (Agg, off screen)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.0, 5.2), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    pose, reach = scene.static, scene.reach
    for line in scene.undeformed.links:
        p = line.points
        ax.plot(p[:, 0], p[:, 1], p[:, 2], color="0.75", linewidth=1.0, linestyle=":")
    for line in pose.links:
        p = line.points
        elastic = line.kind == "elastic"
        ax.plot(p[:, 0], p[:, 1], p[:, 2], color="tab:orange" if elastic else "0.35",
                linewidth=3.0 if elastic else 2.0)
    if pose.nodes.size:
        ax.scatter(*pose.nodes.T, color="tab:orange", s=6)
    for joint in pose.joints:
        a, b = joint.position, joint.position + AXIS_FRACTION * reach * joint.axis
        ax.plot([a[0], b[0]], [a[1], b[1]], [a[2], b[2]],
                color="tab:blue" if joint.moving else "0.6", linewidth=1.0)
        ax.scatter(*joint.position, color="tab:blue" if joint.moving else "0.6",
                   marker="s" if joint.prismatic else "o", s=14)
        ax.text(*b, joint.name, fontsize=6, color="tab:blue" if joint.moving else "0.5")
    ax.scatter(*pose.end_effector, color="tab:red", s=24, marker="*")
    if scene.wall is not None and scene.wall.corners is not None:
        from mpl_toolkits.mplot3d.art3d import Poly3DCollection

        ax.add_collection3d(Poly3DCollection([scene.wall.corners], alpha=0.15,
                                             facecolor="tab:green", edgecolor="tab:green"))
        _arrow(ax, scene.wall.side, "tab:green")
    _arrow(ax, scene.gravity, "0.3")
    points = np.concatenate([pose.points(), scene.undeformed.points()]
                            + ([scene.wall.corners] if scene.wall is not None
                               and scene.wall.corners is not None else []))
    centre, half = points.mean(axis=0), 0.55 * float(np.ptp(points, axis=0).max())
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre, strict=True):
        setter(c - half, c + half)
    ax.set_box_aspect((1.0, 1.0, 1.0))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.view_init(*VIEW, vertical_axis=_up(scene))
    text = f"{scene.posture_label}; {scene.static_label}"
    ax.set_title("\n".join(textwrap.wrap(text, 100)), fontsize=7)
    return fig


def _up(scene: Scene) -> str:
    """The base axis drawn vertical: the one most against gravity (z without gravity)."""
    if scene.gravity is None:
        return "z"
    return "xyz"[int(np.argmax(np.abs(scene.gravity.vector)))]


def write_picture(scene: Scene, path: str | Path, *, force: bool = False) -> Path:
    """Draw ``scene`` (:func:`draw`) into the PNG ``path`` under :mod:`modelgen.output`'s
    rules; returns the path."""
    from ..figures import check_plot, write_plot

    check_plot(path, force=force)
    return write_plot(path, draw(scene), force=force)


__all__ = ["ARM_PICTURE", "draw", "write_picture"]
