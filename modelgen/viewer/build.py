"""The view of one arm from its description: the posture, the static deflection, the modes
and a replayed run put into a :class:`~modelgen.viewer.scene.Scene`
(:func:`view_scene`), and :func:`view`, the page as HTML (shown inline by Jupyter).

The posture is the task's nominal posture brought onto the constraint (least-norm joint steps,
:func:`modelgen.analysis.statics.postures_on_constraint`), or the file's nominal posture when
there is no constraint or it cannot be reached (the label says so), with ``posture``'s joints
over it; the deflections are static under gravity. With a run, the arm is first drawn at its
first sample.
"""

from __future__ import annotations

import html as html_escape
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis.constraint import Constraint
from ..analysis.modes import Modes, deflection_modes, servo_gains
from ..analysis.statics import StaticsError, postures_on_constraint, static_deflection
from ..errors import ArmError, ModelgenError
from ..model.arm import Arm, load_arm
from ..model.derive import derive
from ..model.fields import arm_with_field
from ..model.numeric import Model
from .run import MAX_RUN_FRAMES, read_run, run_animation
from .scene import Scene, build_scene, mode_animation

#: The most modes ``--modes`` animates (of each kind: joints locked, servo in the loop).
MAX_MODES = 12


class ViewHTML(str):
    """The view's page (a ``str`` of HTML); Jupyter shows it inline, in a frame."""

    def _repr_html_(self) -> str:
        return (f'<iframe srcdoc="{html_escape.escape(str(self), quote=True)}" '
                'style="width: 100%; height: 820px; border: none"></iframe>')


def _posture(model: Model, constraint: Constraint | None,
             posture: Mapping[str, float] | None) -> tuple[np.ndarray, str]:
    """The joint angles [rad] of the view (module docstring) and how they were chosen."""
    arm = model.arm
    unknown = [n for n in (posture or {}) if n not in model.joint_names]
    if unknown:
        raise ArmError(f"posture: unknown joint {unknown[0]!r}; the arm's joints are "
                       f"{', '.join(model.joint_names)}", source=arm.source)
    theta = np.array([arm.task.nominal.get(n, 0.0) for n in model.joint_names], dtype=float)
    how = "the task's nominal posture"
    if constraint is not None:
        q0 = np.concatenate([theta, np.zeros(model.n - model.n_joints)])
        try:
            sol = postures_on_constraint(model, constraint, q0[None, :])
        except ModelgenError as exc:  # drawn anyway: the view is for finding such mistakes
            how += f" (not brought onto the constraint: {exc})"
        else:
            if bool(sol.converged[0]):
                theta = sol.q[0, :model.n_joints].copy()
                how += " on the constraint"
            else:
                how += " (the constraint was not reached from it)"
    if posture:
        theta = np.array([posture.get(n, t) for n, t in zip(model.joint_names, theta,
                                                             strict=True)])
        how += f", {', '.join(posture)} as given"
    return theta, how


def _posture_label(model: Model, theta: np.ndarray, how: str, field: str | None) -> str:
    angles = ", ".join(f"{n} {np.degrees(v):.2f}" for n, v in zip(model.joint_names, theta,
                                                                 strict=True))
    return (f"posture ({angles} deg): {how}; deflections static under gravity; elastic field "
            f"{field or 'as in the file'}")


def _mode_animations(model: Model, q: np.ndarray, count: int, contact: Any, scene: Scene,
                     field: str | None) -> list:
    """The ``count`` lowest modes with the joints locked and (with a controller) with the
    servo in the loop, animated."""
    arm = model.arm
    kinds: list[tuple[str, Modes]] = [("locked", deflection_modes(model, q, contact=contact))]
    if arm.controller is not None:
        gains = servo_gains(model, settings=arm.controller)
        kinds.append(("servo", deflection_modes(model, q, servo=gains, contact=contact)))
    where = ("the free arm" if contact is None else
             f"against the wall (k_w = {contact[1]:g} N/m, contact kept)")
    angles = ", ".join(f"{n} {np.degrees(v):.1f}" for n, v in
                       zip(model.joint_names, q[:model.n_joints], strict=True))
    out = []
    for kind, modes in kinds:
        what = "joints locked" if kind == "locked" else "velocity servo in the loop"
        shapes = modes.shape_matrix(model.coordinates)
        for k in range(min(count, modes.n_modes)):
            f = float(modes.frequencies_hz[k])
            label = (f"{kind} mode {k + 1}: {f:.4g} Hz (zeta {modes.damping_ratios[k]:.3g}), "
                     f"{what}, {where}; field {field or 'as in the file'}; posture {angles} "
                     "deg")
            out.append(mode_animation(arm, q, shapes[:, k], name=f"{kind} mode {k + 1}",
                                      label=label, frequency_hz=f, reach=scene.reach))
    return out


def _desired(model: Model, run_name: str,
             experiments: str | Path | Mapping[str, Any] | None) -> Any:
    """p_d(t) of the experiment named ``run_name`` in ``experiments`` (experiments already
    read, by name, or their file; default: the arm's experiments file beside it), None when
    there is no such file or experiment (or the default file cannot be read or run; a file
    given that cannot is an error)."""
    from ..sim.experiment_file import load_experiments
    from ..sim.experiments import initial_state

    arm = model.arm
    given = experiments is not None
    if isinstance(experiments, Mapping):
        found = experiments.get(run_name)
        if found is None:
            return None
        start = model.end_effector_position(initial_state(model, found).q)
        return found.reference.resolve(start).p_d
    if experiments is None:
        if arm.source is None:
            return None
        experiments = Path(arm.source).with_name(f"{Path(arm.source).stem}-experiments.yaml")
        if not experiments.is_file():
            return None
    try:
        found = load_experiments(experiments).get(run_name)
        if found is None:
            return None
        start = model.end_effector_position(initial_state(model, found).q)
    except ModelgenError:  # a run is replayed without its desired position rather than not
        if given:
            raise
        return None
    return found.reference.resolve(start).p_d


def view_scene(arm: Arm | str | Path, *, posture: Mapping[str, float] | None = None,
               field: str | None = None, modes: int = 0, contact: float | None = None,
               run: str | Path | None = None,
               experiments: str | Path | Mapping[str, Any] | None = None,
               model: Model | None = None, max_frames: int = MAX_RUN_FRAMES,
               frames: bool = False) -> Scene:
    """The scene of ``arm`` (an :class:`Arm` or its file; ``model`` its derived model when at
    hand): at ``posture`` (joint name -> angle [rad] over the default, module docstring), in
    the elastic ``field`` (default the file's), with the ``modes`` lowest modes animated (of
    the free arm, or against the task's wall of normal stiffness ``contact`` [N/m]) and the
    run CSV ``run`` replayed (its desired position from the experiment of its name in
    ``experiments``: experiments already read, by name, or their file, default the arm's
    experiments file; at most ``max_frames`` frames);
    ``frames``: the frames of the base, the joints and the elastic-link tips drawn."""
    if not isinstance(arm, Arm):
        arm = load_arm(arm)
    if field is not None:
        arm = arm_with_field(arm, field)
        model = None
    if not 0 <= modes <= MAX_MODES:
        raise ModelgenError(f"modes: expected 0 to {MAX_MODES}, got {modes}")
    model = model if model is not None else derive(arm)
    constraint = None
    if arm.task.expression is not None:
        constraint = Constraint.from_task(arm.task, arm.source)
    if contact is not None and constraint is None:
        raise ModelgenError(f"contact: needs the task's constraint (the wall); {arm.name} has "
                            "no task constraint")
    replay = None if run is None else read_run(run, arm)
    if replay is not None:
        theta, how = replay.q[0, :model.n_joints], f"the first sample of run {replay.name}"
    else:
        theta, how = _posture(model, constraint, posture)
    try:
        e = static_deflection(model, theta)
    except StaticsError as exc:  # drawn undeformed: the view is for finding such mistakes
        e = np.zeros(model.n - model.n_joints)
        how += f" (no static deflection: {exc}; drawn undeformed)"
    q = np.concatenate([theta, e])
    title = f"{arm.name}: {arm.description}" if arm.description else arm.name
    scene = build_scene(arm, q, constraint=constraint, title=title,
                        posture_label=_posture_label(model, theta, how, field))
    animations = []
    if modes:
        wall = None if contact is None else (constraint, contact)
        animations += _mode_animations(model, q, modes, wall, scene, field)
    if replay is not None:
        desired = _desired(model, replay.name, experiments)
        animations.append(run_animation(model, replay, constraint=constraint,
                                        reach=scene.reach, desired=desired,
                                        max_frames=max_frames))
    return Scene(**{**scene.__dict__, "animations": tuple(animations), "show_frames": frames})


def view(model: Model | Arm | str | Path, *, posture: Mapping[str, float] | None = None,
         field: str | None = None, modes: int = 0, contact: float | None = None,
         run: str | Path | None = None, experiments: str | Path | None = None,
         frames: bool = False) -> ViewHTML:
    """The self-contained HTML page of the 3-D view of an arm (a derived :class:`Model`, an
    :class:`Arm` or its file), as :func:`view_scene` builds it; shown inline in Jupyter."""
    from .render import html

    derived = model if isinstance(model, Model) else None
    arm = derived.arm if derived is not None else model
    scene = view_scene(arm, posture=posture, field=field, modes=modes, contact=contact,
                       run=run, experiments=experiments, model=derived, frames=frames)
    return ViewHTML(html(scene))


__all__ = ["MAX_MODES", "ViewHTML", "view", "view_scene"]
