"""Environmental constraints phi(p, t) = 0 on the end-effector and the quantities built on them.

A constraint is a scalar function of the end-effector position ``p = (x, y, z)`` [m] in the base
frame and of the time ``t`` [s] (paper Eq. 1, rheonomous). From it and a derived
:class:`~modelgen.model.numeric.Model` this module gives (paper Eqs. 4-5):

* the constraint Jacobian ``j_phi = (d phi / d p) j_q`` over all coordinates, joints and
  deflections, numerically (:meth:`Constraint.jacobian`) and in SymPy
  (:meth:`Constraint.symbolic_jacobian`);
* the unit normal ``n = grad phi / |grad phi|`` and the multiplier ``lambda = f_n / |grad phi|``;
* the static deflections of paper Eqs. 9-10 (:func:`static_deflection`, from
  :mod:`modelgen.analysis.statics`).

Sign convention (paper Eqs. 2-3 taken literally): the constraint enters the equations of motion as
``M qdd + h + g + K q + j_phi^T lambda = L tau``. Comparing with the generalised force
``j_q^T F`` of a contact force ``F`` on the end-effector gives ``F = -lambda grad phi``: with
``f_n >= 0`` the magnitude of the normal contact force and ``lambda = f_n / |grad phi| >= 0``, the
environment pushes the end-effector along ``-n``. Write phi so that the arm lives on the side
``phi < 0`` (ADAM: ``y - 0.375``, the arm at ``y < 0.375`` pushing along +y, the wall pushing it
back along -y).

Expressions are parsed by SymPy's parser after two checks: the text is one line of the
printable ASCII characters the grammar needs (no comments, quotes, newlines or control
characters) nested boundedly deep, and its syntax tree admits only numbers, the symbols
``x, y, z, t``, arithmetic (``+ - * / ** ^``) and calls of the elementary functions
(:mod:`modelgen.model.expression_text`); nothing else reaches the parser (no attribute
access, no other names). What is emitted into code is :attr:`Constraint.canonical`, printed
from the parsed expression, never the text as written. The canonical form, the gradient and
the flags are worked out once per text and kept in the cache folder
(:mod:`modelgen.model.constraint_form`); phi and its gradient are evaluated from those texts,
so a run of an arm seen before imports no SymPy until something symbolic is asked for.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ConstraintError
from ..model import settings as _settings
from ..model.constraint_form import ConstraintForm, constraint_form
from ..model.expression_text import NUMPY_FUNCTIONS, plane_expression, text_function
from ..model.settings import (
    TaskConstraintError,
)
from .kernels import kernels as _kernels

if TYPE_CHECKING:  # pragma: no cover
    import sympy as sp

    from ..model.numeric import Model

log = logging.getLogger(__name__)

# --------------------------------------------------------------------------------------------
# The constraint
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Constraint:
    """A constraint ``phi(p, t) = 0`` on the end-effector position (paper Eq. 1).

    Parameters
    ----------
    expression : str
        phi in ``x, y, z`` [m] (the base-frame end-effector position) and ``t`` [s], e.g.
        ``"y - 0.375"`` (ADAM's wall, paper Eq. 25). Write it so that the arm is on the side
        ``phi < 0``; see the module docstring for the sign convention.
    task_field : str, optional
        The arm-file field the expression came from (``task.constraint`` or ``task.plane``,
        set by :meth:`from_task`), named by the errors about it (the wrong side of the wall,
        :func:`modelgen.analysis.wall_side.check_side`); None for a constraint given
        otherwise. Not part of equality.

    Raises
    ------
    ConstraintError
        The expression does not parse, uses names other than x, y, z, t and the elementary
        functions, or does not depend on the position.
    """

    expression: str
    task_field: str | None = field(default=None, repr=False, compare=False)
    _form: ConstraintForm = field(init=False, repr=False, compare=False)
    _value_fn: Any = field(init=False, repr=False, compare=False)
    _grad_fns: Any = field(init=False, repr=False, compare=False)
    _sympy: dict[str, Any] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        form = constraint_form(self.expression)
        object.__setattr__(self, "_form", form)
        object.__setattr__(self, "_sympy", {})
        value, gradient = self.functions(NUMPY_FUNCTIONS, "numpy")
        object.__setattr__(self, "_value_fn", value)
        object.__setattr__(self, "_grad_fns", gradient)

    def __reduce__(self) -> tuple[Any, tuple[str, str | None]]:
        return (Constraint, (self.expression, self.task_field))

    # ---- construction ----

    @classmethod
    def plane(cls, normal: Sequence[float], offset: float) -> Constraint:
        """The plane ``n . p = offset`` with ``n = normal / |normal|`` (so ``|grad phi| = 1``
        and ``lambda = f_n``); ``offset`` [m] is the plane's signed distance from the origin.

        ``Constraint.plane([0, 1, 0], 0.375)`` is ADAM's wall ``y - 0.375``."""
        if isinstance(normal, np.ndarray):
            normal = normal.tolist()
        return cls(plane_expression(normal, offset))

    @classmethod
    def from_task(cls, task: _settings.TaskSettings | Mapping[str, Any] | None,
                  source: str | None = None) -> Constraint:
        """The constraint of an arm file's task settings (``arm.task``; a plain ``task:``
        mapping is read first): its ``constraint:`` or ``plane:``, with the field it came
        from (:attr:`task_field`).

        Raises :class:`TaskConstraintError` (an ArmError naming ``task.<key>``) when the
        section is invalid or names no constraint."""
        if not isinstance(task, _settings.TaskSettings):
            task = _settings.read_task(task, source=source)
        if task.expression is None:
            raise TaskConstraintError("missing: give 'constraint: <expression>' or "
                                      "'plane: {normal: [..], offset: ..}'",
                                      source=source if source is not None else task.source,
                                      field="task.constraint")
        return cls(task.expression, task_field=task.constraint_field)

    # ---- properties ----

    @property
    def is_rheonomous(self) -> bool:
        """Whether phi depends on time."""
        return self._form.rheonomous

    @property
    def is_linear(self) -> bool:
        """Whether phi is affine in the position (a plane: constant normal)."""
        return self._form.linear

    @property
    def expr(self) -> sp.Expr:
        """phi as a SymPy expression in x, y, z, t (parsed when first asked for)."""
        if "expr" not in self._sympy:
            from ..model.expression import parse_constraint

            self._sympy["expr"] = parse_constraint(self.expression)
        return self._sympy["expr"]

    @property
    def symbolic_gradient(self) -> sp.Matrix:
        """grad phi = d phi / d p as a SymPy row (1 x 3) in x, y, z, t."""
        import sympy as sp

        from ..model.expression import X, Y, Z

        return sp.Matrix([[sp.diff(self.expr, s) for s in (X, Y, Z)]])

    def functions(self, functions: Mapping[str, Any], modules: Any
                  ) -> tuple[Callable[..., Any], tuple[Callable[..., Any], ...]]:
        """phi and the three components of grad phi as functions of ``(x, y, z, t)`` on the
        values ``functions`` works on (by the names of the grammar, and ``Pow``: NumPy's,
        :data:`~modelgen.model.expression_text.NUMPY_FUNCTIONS`, or CasADi's): evaluated
        from the canonical texts (:func:`~modelgen.model.expression_text.text_function`),
        or, for a gradient that prints outside the grammar, from SymPy's expression
        (:func:`~modelgen.model.expression.evaluator`, with ``modules`` for its fallback)."""
        form = self._form
        if form.gradient is not None:
            return (text_function(form.canonical, functions),
                    tuple(text_function(g, functions) for g in form.gradient))
        import sympy as sp

        from ..model.expression import T, X, Y, Z, evaluator

        args = (X, Y, Z, T)
        return (evaluator(self.expr, args, functions, modules),
                tuple(evaluator(sp.diff(self.expr, s), args, functions, modules)
                      for s in (X, Y, Z)))

    @property
    def canonical(self) -> str:
        """phi printed from the parsed expression, e.g. ``"y - 0.375"``: only x, y, z, t, the
        functions of :data:`FUNCTIONS`, the constants pi and E, numbers, operators, parentheses
        and spaces (floats as their shortest exact decimal). It parses back to phi. This, never
        the text as written, is what emitted code contains."""
        return self._form.canonical

    def __str__(self) -> str:
        return self.expression

    # ---- numeric evaluation ----

    @staticmethod
    def _points(p: Any) -> tuple[np.ndarray, bool]:
        arr = np.asarray(p, dtype=float)
        if arr.shape == (3,):
            return arr.reshape(1, 3), True
        if arr.ndim == 2 and arr.shape[1] == 3:
            return arr, False
        raise ValueError(f"positions must have shape (3,) or (N, 3), got {arr.shape}")

    def value(self, p: Any, t: float = 0.0) -> Any:
        """phi(p, t); ``p`` shape (3,) [m] gives a float, (N, 3) gives shape (N,)."""
        pts, single = self._points(p)
        with np.errstate(all="ignore"):
            out = np.broadcast_to(
                np.asarray(self._value_fn(pts[:, 0], pts[:, 1], pts[:, 2], t), dtype=float),
                (len(pts),)).copy()
        return float(out[0]) if single else out

    def gradient(self, p: Any, t: float = 0.0) -> np.ndarray:
        """grad phi = d phi / d p (paper Eq. 5), shape (3,) for one point or (N, 3)."""
        pts, single = self._points(p)
        out = np.empty((len(pts), 3))
        with np.errstate(all="ignore"):
            for i, fn in enumerate(self._grad_fns):
                out[:, i] = np.broadcast_to(
                    np.asarray(fn(pts[:, 0], pts[:, 1], pts[:, 2], t), dtype=float),
                    (len(pts),))
        return out[0] if single else out

    def _gradient_norm(self, p: Any, t: float) -> tuple[np.ndarray, np.ndarray, bool]:
        pts, single = self._points(p)
        grad = self.gradient(pts, t)
        norm = np.linalg.norm(grad, axis=1)
        bad = ~(norm > 1e-14)
        if np.any(bad):
            where = pts[int(np.argmax(bad))]
            raise ConstraintError(f"constraint {self.expression!r}: grad phi vanishes at "
                                  f"p = {tuple(round(float(v), 6) for v in where)}, so the "
                                  "normal and the multiplier are undefined there")
        return grad, norm, single

    def normal(self, p: Any, t: float = 0.0) -> np.ndarray:
        """Unit normal ``n = grad phi / |grad phi|`` (paper Eq. 22), shape (3,) or (N, 3)."""
        grad, norm, single = self._gradient_norm(p, t)
        out = grad / norm[:, None]
        return out[0] if single else out

    def multiplier(self, f_n: Any, p: Any, t: float = 0.0) -> Any:
        """Lagrange multiplier ``lambda = f_n / |grad phi|`` (paper Eq. 5).

        ``f_n`` [N] is the magnitude of the normal contact force, >= 0 in contact; the force on
        the end-effector is ``-f_n n`` (see :meth:`contact_force`)."""
        _, norm, single = self._gradient_norm(p, t)
        out = np.asarray(f_n, dtype=float) / norm
        return float(out[0]) if single and out.ndim else out

    def contact_force(self, f_n: float, p: Any, t: float = 0.0) -> np.ndarray:
        """The force [N] the environment exerts on the end-effector: ``-f_n n``, shape (3,)."""
        return -float(f_n) * self.normal(p, t)

    def jacobian(self, model: Model, q: Any, t: float = 0.0) -> np.ndarray:
        """Constraint Jacobian ``j_phi = (d phi / d p) j_q`` at ``q`` (paper Eq. 4).

        Returns shape (n,), ordered as ``model.coordinates`` ([phi]/rad for joints and twists,
        [phi]/m for bending deflections)."""
        q = np.asarray(q, dtype=float).reshape(-1)
        p = model.end_effector_position(q)
        return self.gradient(p, t) @ model.end_effector_jacobian(q)

    def jacobian_many(self, model: Model, Q: Any, t: float = 0.0) -> np.ndarray:
        """``j_phi`` at many configurations: ``Q`` shape (N, n) gives shape (N, n)."""
        p, J = _kernels(model).kinematics(np.atleast_2d(np.asarray(Q, dtype=float)))
        return np.einsum("ni,nij->nj", self.gradient(p, t), J)

    # ---- symbolic ----

    def symbolic_value(self, model: Model) -> sp.Expr:
        """phi(p(q), t) in the model's coordinate symbols ``model.symbolic.q`` (and t)."""
        from ..model.expression import X, Y, Z

        p = model.symbolic.end_effector_position
        return self.expr.xreplace({X: p[0], Y: p[1], Z: p[2]})

    def symbolic_jacobian(self, model: Model) -> sp.Matrix:
        """``j_phi`` (paper Eq. 4) as a SymPy row (1 x n) in ``model.symbolic.q`` (and t).

        ``grad phi`` evaluated at the symbolic end-effector position, times the symbolic
        end-effector Jacobian (both fully expanded)."""
        from ..model.expression import X, Y, Z

        p = model.symbolic.end_effector_position
        jac = model.symbolic.end_effector_jacobian
        grad = self.symbolic_gradient.xreplace({X: p[0], Y: p[1], Z: p[2]})
        return grad * jac
