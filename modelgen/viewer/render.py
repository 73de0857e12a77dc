"""The scene drawn with plotly (the ``view`` extra) into one self-contained HTML file:
plotly's JavaScript inline (it ships in the package), nothing fetched, rotate/zoom/pan in the
browser, each animation with its slider and play button. The page also carries the scene's
counts (:meth:`~modelgen.viewer.scene.Scene.summary`) as JSON in
``<script id="modelgen-scene">``; every trace names what it draws in ``meta.kind``.

Coordinates are written rounded to :data:`DECIMALS` decimals of a metre (a micrometre), so
that the file does not depend on the last bit of the arithmetic.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from ..errors import ModelgenError
from .pose import Pose
from .scene import Arrow, Scene

DECIMALS = 6
#: The camera of the view (and of ``--png``): plotly's eye, in units of the scene's box.
CAMERA_EYE = (1.6, -1.6, 1.0)
RIGID, ELASTIC, JOINT, MASS, WALL = "#555555", "#d9480f", "#1c7ed6", "#2b8a3e", "#868e96"


class ViewError(ModelgenError):
    """The view cannot be drawn (plotly absent)."""


def require_plotly() -> None:
    """A one-line :class:`ViewError` saying how to install plotly when it is absent."""
    import importlib.util

    if importlib.util.find_spec("plotly") is None:
        raise ViewError("the view needs plotly: pip install 'modelgen[view]'")


def _r(values: Any) -> list:
    return np.round(np.asarray(values, dtype=float), DECIMALS).tolist()


def _wrapped(text: str, width: int = 140) -> str:
    """``text`` broken into lines of at most ``width`` characters for a plot title, its ``<``,
    ``>`` and ``&`` escaped (plotly reads titles as HTML)."""
    import html as markup
    import textwrap

    return "<br>".join(markup.escape(line, quote=False) for line in textwrap.wrap(text, width))


def _polyline(lines: list[np.ndarray]) -> dict[str, list]:
    """x, y, z of polylines joined with gaps (None) between them."""
    xs: list = []
    ys: list = []
    zs: list = []
    for points in lines:
        p = _r(points)
        xs += [v[0] for v in p] + [None]
        ys += [v[1] for v in p] + [None]
        zs += [v[2] for v in p] + [None]
    return {"x": xs, "y": ys, "z": zs}


def _points(points: np.ndarray) -> dict[str, list]:
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    return {"x": _r(p[:, 0]), "y": _r(p[:, 1]), "z": _r(p[:, 2])}


def _pose_data(pose: Pose, reach: float) -> list[dict[str, Any]]:
    """The animated traces' data of one pose, in the order of :func:`_pose_traces`."""
    out = [_polyline([line.points]) for line in pose.links]
    out.append(_points(pose.nodes))
    out.append(_points(np.array([j.position for j in pose.joints]).reshape(-1, 3)))
    axes = [np.array([j.position - 0.06 * reach * j.axis, j.position + 0.06 * reach * j.axis])
            for j in pose.joints]
    out.append(_polyline(axes))
    out.append(_points(np.array([m.position for m in pose.masses]).reshape(-1, 3)))
    out.append(_points(pose.end_effector))
    return out


def _pose_traces(pose: Pose, reach: float) -> list[Any]:
    """The arm's traces (links, beam nodes, joints, joint axes, centres of mass,
    end-effector) at ``pose``: what the animations move."""
    data = _pose_data(pose, reach)
    traces: list[dict[str, Any]] = []
    for line, xyz in zip(pose.links, data, strict=False):
        elastic = line.kind == "elastic"
        traces.append(dict(
            type="scatter3d", **xyz, mode="lines",
            name=line.name if "rigid" in line.name else f"{line.name} ({line.kind})",
            legendgroup=line.kind,
            line={"color": ELASTIC if elastic else RIGID, "width": 9 if elastic else 6},
            meta={"kind": "link", "link": line.name, "type": line.kind}))
    rest = data[len(pose.links):]
    traces.append(dict(type="scatter3d", **rest[0], mode="markers", name="beam nodes",
                       marker={"size": 3, "color": ELASTIC}, meta={"kind": "nodes"}))
    names = [f"{j.name} ({'prismatic' if j.prismatic else 'revolute'}"
             f"{'' if j.moving else ', held'})" for j in pose.joints]
    traces.append(dict(type="scatter3d", **rest[1], mode="markers", name="joints", text=names,
                       hoverinfo="text", marker={"size": 5, "color": JOINT},
                       meta={"kind": "joints", "names": [j.name for j in pose.joints]}))
    traces.append(dict(type="scatter3d", **rest[2], mode="lines", name="joint axes",
                       line={"color": JOINT, "width": 4}, meta={"kind": "joint_axes"}))
    traces.append(dict(type="scatter3d", **rest[3], mode="markers", name="centres of mass",
                       text=[f"{m.name}: {m.mass:g} kg" for m in pose.masses],
                       hoverinfo="text", marker={"size": 6, "color": MASS,
                                                 "symbol": "circle-open"},
                       meta={"kind": "masses"}))
    traces.append(dict(type="scatter3d", **rest[4], mode="markers", name="end-effector",
                       marker={"size": 6, "color": "black", "symbol": "diamond"},
                       meta={"kind": "end_effector"}))
    return traces


def _arrow(arrow: Arrow | None, color: str, kind: str) -> list[Any]:
    """An arrow as a line and a cone at its head (empty traces for None)."""
    if arrow is None:
        return [dict(type="scatter3d", x=[], y=[], z=[], mode="lines", name=kind,
                     meta={"kind": kind}),
                dict(type="cone", x=[], y=[], z=[], u=[], v=[], w=[], showscale=False)]
    tip = arrow.origin + arrow.vector
    return [dict(type="scatter3d", **_points(np.array([arrow.origin, tip])), mode="lines",
                         name=arrow.label, line={"color": color, "width": 5},
                         meta={"kind": kind}),
            dict(type="cone", **_points(tip), u=_r([arrow.vector[0]]), v=_r([arrow.vector[1]]),
                    w=_r([arrow.vector[2]]), sizemode="absolute",
                    sizeref=float(np.linalg.norm(arrow.vector)) * 0.3, anchor="tip",
                    showscale=False, colorscale=[[0, color], [1, color]], hoverinfo="skip",
                    name=arrow.label, meta={"kind": f"{kind}_head"})]


def _wall(scene: Scene) -> list[Any]:
    wall = scene.wall
    if wall is None:
        return []
    if wall.corners is not None:
        surface = dict(type="mesh3d", **_points(wall.corners), i=[0, 0], j=[1, 2], k=[2, 3],
                            color=WALL, opacity=0.3, name=wall.label, showlegend=True,
                            meta={"kind": "wall"})
    else:
        assert wall.grid is not None and wall.values is not None
        X, Y, Z = np.meshgrid(*wall.grid, indexing="ij")
        surface = dict(type="isosurface", x=_r(X.ravel()), y=_r(Y.ravel()), z=_r(Z.ravel()),
                        value=np.round(wall.values.ravel(), 9).tolist(),
                        isomin=0.0, isomax=0.0, surface_count=1, opacity=0.3,
                        colorscale=[[0, WALL], [1, WALL]], showscale=False,
                        name=wall.label, showlegend=True, meta={"kind": "wall"})
    return [surface, *_arrow(wall.side, WALL, "wall_side")]


def _frame_traces(scene: Scene) -> list[dict[str, Any]]:
    """The frames of the static pose: each frame's x, y and z axes (red, green, blue), 0.08
    of the reach long, the frame's name at its origin."""
    size = 0.08 * scene.reach
    out = []
    for k, (axis, color) in enumerate(zip("xyz", ("#e03131", "#2f9e44", "#1971c2"),
                                          strict=True)):
        lines = [np.array([p, p + size * R[:, k]]) for _, p, R in scene.static.frames]
        out.append(dict(type="scatter3d", **_polyline(lines), mode="lines",
                        name=f"frames: {axis} axes", line={"color": color, "width": 3},
                        meta={"kind": "frames", "axis": axis}))
    origins = np.array([p for _, p, _ in scene.static.frames])
    out.append(dict(type="scatter3d", **_points(origins), mode="text",
                    text=[name for name, _, _ in scene.static.frames], name="frame names",
                    textfont={"size": 9}, meta={"kind": "frame_names"}))
    return out


def _frames(scene: Scene, animated: list[int], first: int) -> list[Any]:
    """Every animation's frames (named ``<animation>:<i>``): the arm's traces, the force
    arrow and the desired position (traces from ``first``) and the title."""
    frames = []
    for anim in scene.animations:
        for i, pose in enumerate(anim.poses):
            data = [dict(type="scatter3d", **xyz) for xyz in _pose_data(pose, scene.reach)]
            extra = [dict(type="scatter3d", x=[], y=[], z=[]) for _ in range(2)]
            if anim.force is not None:
                a = anim.force[i]
                ends = np.array([a.origin, a.origin + a.vector])
                extra[0] = dict(type="scatter3d", **_points(ends), name=a.label)
            if anim.desired is not None:
                extra[1] = dict(type="scatter3d", **_points(anim.desired[i]))
            frames.append(dict(
                name=f"{anim.name}:{i}", data=data + extra,
                traces=animated + [first, first + 1],
                layout={"title": {"text": f"{_wrapped(anim.label)}<br>t = {anim.times[i]:.4g} s"}}))
    return frames


def _controls(scene: Scene) -> tuple[list[dict], list[dict]]:
    """A play button and a slider per animation."""
    menus, sliders = [], []
    for n, anim in enumerate(scene.animations):
        names = [f"{anim.name}:{i}" for i in range(len(anim.poses))]
        y = -0.02 - 0.12 * n
        fast = {"frame": {"duration": 60, "redraw": True}, "transition": {"duration": 0},
                "mode": "immediate", "fromcurrent": False}
        menus.append({"type": "buttons", "x": 0.0, "y": y, "xanchor": "left",
                      "yanchor": "top", "showactive": False, "direction": "left",
                      "buttons": [{"label": f"play {anim.name}", "method": "animate",
                           "args": [names, fast]},
                          {"label": "pause", "method": "animate",
                           "args": [[None], {"mode": "immediate",
                                             "frame": {"duration": 0}}]}]})
        sliders.append({"x": 0.25, "y": y, "len": 0.75, "yanchor": "top",
                        "currentvalue": {"prefix": f"{anim.name}: t = ", "suffix": " s"},
                        "steps": [{"label": f"{t:.3g}", "method": "animate",
                           "args": [[name], {"mode": "immediate",
                                             "frame": {"duration": 0, "redraw": True},
                                             "transition": {"duration": 0}}]}
                          for name, t in zip(names, anim.times, strict=True)]})
    return menus, sliders


def figure(scene: Scene) -> dict[str, Any]:
    """The plotly figure of ``scene``, as plain data (``data``, ``layout``, ``frames``)."""
    undeformed = _polyline([line.points for line in scene.undeformed.links])
    traces = [dict(type="scatter3d", **undeformed, mode="lines", name="undeformed",
                   line={"color": "#adb5bd", "width": 2, "dash": "dot"},
                   meta={"kind": "undeformed"})]
    first_arm = len(traces)
    traces += _pose_traces(scene.static, scene.reach)
    animated = list(range(first_arm, len(traces)))
    extras = len(traces)
    traces += [dict(type="scatter3d", x=[], y=[], z=[], mode="lines", name="contact force",
                    line={"color": "#c92a2a", "width": 7}, meta={"kind": "force"}),
               dict(type="scatter3d", x=[], y=[], z=[], mode="markers",
                    name="desired position",
                    marker={"size": 7, "color": "#c92a2a", "symbol": "cross"},
                    meta={"kind": "desired"})]
    frames = _frames(scene, animated, extras)
    replay = next((a for a in scene.animations if a.force is not None), None)
    if replay is not None:  # the force and desired position shown from the replay's start
        first_frame = next(f for f in frames if f["name"] == f"{replay.name}:0")["data"]
        traces[extras].update({k: first_frame[-2][k] for k in "xyz"})
        if replay.desired is not None:
            traces[extras + 1].update({k: first_frame[-1][k] for k in "xyz"})
    for anim in scene.animations:
        if anim.force is not None:
            traces.append(dict(type="scatter3d", **_points(anim.end_effector), mode="lines",
                       name=f"{anim.name}: end-effector path",
                       line={"color": "black", "width": 2}, meta={"kind": "path"}))
    traces += _wall(scene) + _arrow(scene.gravity, "#7048e8", "gravity")
    if scene.show_frames:
        traces += _frame_traces(scene)
    menus, sliders = _controls(scene)
    axes = {f"{a}axis": {"title": {"text": f"{a} [m]"}} for a in "xyz"}
    layout = {
        "title": {"text": "<br>".join(_wrapped(t) for t in
                                      (scene.title, scene.posture_label, scene.static_label)),
                  "font": {"size": 12}},
        "scene": {"aspectmode": "data",
                  "camera": {"eye": dict(zip("xyz", CAMERA_EYE, strict=True))}, **axes},
        "margin": {"l": 0, "r": 0, "t": 90, "b": 40 + 70 * len(scene.animations)},
        "height": 720 + 70 * len(scene.animations), "updatemenus": menus, "sliders": sliders,
        "legend": {"font": {"size": 10}}}
    return {"data": traces, "layout": layout, "frames": frames}


def html(scene: Scene, *, plotlyjs: bool | str = True) -> str:
    """The page of ``scene``: self-contained (plotly's JavaScript inline) unless ``plotlyjs``
    says otherwise (``"directory"``: a ``plotly.min.js`` beside the page)."""
    require_plotly()
    import plotly.io

    page = plotly.io.to_html(figure(scene), include_plotlyjs=plotlyjs, full_html=True,
                             div_id="modelgen-view", auto_play=False, validate=False,
                             config={"displaylogo": False})
    data = json.dumps(scene.summary(), sort_keys=True).replace("</", "<\\/")
    tag = f'<script type="application/json" id="modelgen-scene">{data}</script>\n'
    return page.replace("</body>", tag + "</body>", 1)


__all__ = ["CAMERA_EYE", "ViewError", "figure", "html", "require_plotly"]
