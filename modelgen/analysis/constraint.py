"""Environmental constraints phi(p, t) = 0 on the end-effector and the quantities built on them.

A constraint is a scalar function of the end-effector position ``p = (x, y, z)`` [m] in the base
frame and of the time ``t`` [s] (paper Eq. 1, rheonomous). From it and a derived
:class:`~modelgen.model.derive.Model` this module gives (paper Eqs. 4-5):

* the constraint Jacobian ``j_phi = (d phi / d p) j_q`` over all coordinates, joints and
  deflections, numerically (:meth:`Constraint.jacobian`) and in SymPy
  (:meth:`Constraint.symbolic_jacobian`);
* the unit normal ``n = grad phi / |grad phi|`` and the multiplier ``lambda = f_n / |grad phi|``;
* the static deflections of paper Eqs. 9-10 (:func:`static_deflection`).

Sign convention (paper Eqs. 2-3 taken literally): the constraint enters the equations of motion as
``M qdd + h + g + K q + j_phi^T lambda = L tau``. Comparing with the generalised force
``j_q^T F`` of a contact force ``F`` on the end-effector gives ``F = -lambda grad phi``: with
``f_n >= 0`` the magnitude of the normal contact force and ``lambda = f_n / |grad phi| >= 0``, the
environment pushes the end-effector along ``-n``. Write phi so that the arm lives on the side
``phi < 0`` (ADAM: ``y - 0.375``, the arm at ``y < 0.375`` pushing along +y, the wall pushing it
back along -y).

Expressions are parsed by SymPy's parser after two checks: the text is one line of the
printable ASCII characters the grammar needs (:data:`ALLOWED_CHARACTERS`: no comments, quotes,
newlines or control characters) nested at most :data:`MAX_NESTING` levels deep, and its syntax
tree admits only numbers, the symbols ``x, y, z, t``, arithmetic (``+ - * / ** ^``) and calls of
the elementary functions in :data:`FUNCTIONS`; nothing else reaches the parser (no attribute
access, no other names). What is emitted into code is :attr:`Constraint.canonical`, printed
from the parsed expression, never the text as written.
"""

from __future__ import annotations

import ast
import logging
import math
import re
import weakref
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np
import sympy as sp
from sympy.parsing.sympy_parser import auto_number, convert_xor, parse_expr
from sympy.printing.str import StrPrinter

from ..errors import ArmError, ConstraintError, ModelgenError

if TYPE_CHECKING:  # pragma: no cover
    from ..model.arm import Arm
    from ..model.derive import Model

log = logging.getLogger(__name__)

#: The symbols a constraint may use: end-effector position [m] and time [s].
X, Y, Z, T = sp.symbols("x y z t", real=True)
SYMBOLS: dict[str, sp.Symbol] = {"x": X, "y": Y, "z": Z, "t": T}
#: The functions a constraint may call.
FUNCTIONS: dict[str, Any] = {
    "sin": sp.sin, "cos": sp.cos, "tan": sp.tan, "exp": sp.exp, "log": sp.log,
    "sqrt": sp.sqrt, "Abs": sp.Abs, "asin": sp.asin, "acos": sp.acos, "atan": sp.atan,
    "sinh": sp.sinh, "cosh": sp.cosh, "tanh": sp.tanh,
}
#: The named constants a constraint may use.
CONSTANTS: dict[str, Any] = {"pi": sp.pi, "E": sp.E}
#: The longest expression accepted [characters].
MAX_LENGTH = 2000
#: The deepest nesting accepted: levels of parentheses (calls included) in the text, and of
#: calls, powers, signs and operators inside operands in the syntax tree (a long flat sum or
#: product counts as one level).
MAX_NESTING = 32
#: The characters a constraint may contain: what the grammar needs, one line of printable ASCII.
ALLOWED_CHARACTERS = frozenset("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ"
                               "0123456789 .,+-*/^()")

_BINOPS = (ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow, ast.BitXor)
_UNARYOPS = (ast.UAdd, ast.USub)
_ALLOWED_TEXT = ("allowed: numbers, x, y, z, t, + - * / ** ^, parentheses, the functions "
                 + ", ".join(FUNCTIONS) + " and the constants pi, E")


class TaskConstraintError(ArmError, ConstraintError):
    """A constraint given in an arm file's ``task:`` section is invalid (both an
    :class:`~modelgen.errors.ArmError` naming the field and a
    :class:`~modelgen.errors.ConstraintError`)."""


class StaticDeflectionError(ModelgenError):
    """The static deflection (paper Eqs. 9-10) could not be found."""


# --------------------------------------------------------------------------------------------
# Parsing
# --------------------------------------------------------------------------------------------


def _fail(text: str, problem: str) -> ConstraintError:
    shown = text if len(text) <= 80 else text[:77] + "..."
    return ConstraintError(f"constraint {shown!r}: {problem}")


def _check_characters(text: str, allowed: frozenset[str] | None = None) -> None:
    """Refuse any character outside ``allowed`` (default: printable ASCII but ``#``), naming it
    and its column."""
    for column, char in enumerate(text, start=1):
        if (char in allowed) if allowed is not None else (" " <= char <= "~" and char != "#"):
            continue
        if char == "#":
            what = "a comment ('#')"
        elif char in "\n\r":
            what = f"a line break ({char!r})"
        else:
            what = f"the character {char!r} (U+{ord(char):04X})"
        raise _fail(text, f"{what} at column {column} is not allowed: a constraint is one line "
                          "of letters, digits, spaces and . , + - * / ^ ( )")


def _check_parentheses(text: str) -> None:
    depth = 0
    for column, char in enumerate(text, start=1):
        depth += (char == "(") - (char == ")")
        if depth > MAX_NESTING:
            raise _fail(text, f"nested more than {MAX_NESTING} levels of parentheses deep "
                              f"(at column {column})")


def _literal(node: ast.AST) -> float | None:
    """The value of a subtree made of numbers and arithmetic only (None if it has a name).

    Raises OverflowError/ZeroDivisionError/ValueError for numbers that are too large or
    undefined, which guards the parser against ``9**9**9`` and the like."""
    if isinstance(node, ast.Constant):
        return float(node.value)
    if isinstance(node, ast.UnaryOp):
        value = _literal(node.operand)
        return None if value is None else (-value if isinstance(node.op, ast.USub) else value)
    if isinstance(node, ast.BinOp):
        left, right = _literal(node.left), _literal(node.right)
        if left is None or right is None:
            return None
        if isinstance(node.op, ast.Add):
            return left + right
        if isinstance(node.op, ast.Sub):
            return left - right
        if isinstance(node.op, ast.Mult):
            return left * right
        if isinstance(node.op, ast.Div):
            return left / right
        result = math.pow(left, right)  # Pow or BitXor (both powers here)
        if not math.isfinite(result):
            raise OverflowError
        return result
    return None


_FLAT = (ast.Add, ast.Sub, ast.Mult, ast.Div)


def _children(node: ast.AST) -> list[tuple[ast.AST, int]]:
    """The operands of ``node`` with the nesting they add: 0 for the left operand of a flat
    chain (``a + b + c`` is one level), else 1."""
    if isinstance(node, ast.Expression):
        return [(node.body, 0)]
    if isinstance(node, ast.BinOp):
        flat = isinstance(node.op, _FLAT) and isinstance(node.left, ast.BinOp) \
            and isinstance(node.left.op, _FLAT)
        return [(node.left, 0 if flat else 1), (node.right, 1)]
    if isinstance(node, ast.UnaryOp):
        return [(node.operand, 1)]
    if isinstance(node, ast.Call):
        return [(node.args[0], 1)]
    return []


def _check_tree(text: str, tree: ast.AST) -> None:
    """Check every node (:func:`_check_node`) and the nesting depth, without recursion."""
    stack: list[tuple[ast.AST, int]] = [(tree, 0)]
    while stack:
        node, depth = stack.pop()
        if depth > MAX_NESTING:
            raise _fail(text, f"nested more than {MAX_NESTING} levels deep (calls, powers, "
                              "signs and operands)")
        _check_node(text, node)
        stack.extend(reversed([(child, depth + extra) for child, extra in _children(node)]))


def _check_node(text: str, node: ast.AST) -> None:
    """Admit only numbers, allowed names, arithmetic and calls of allowed functions (this node;
    :func:`_check_tree` visits the operands)."""
    if isinstance(node, ast.Expression):
        return
    if isinstance(node, ast.Constant):
        if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
            raise _fail(text, f"{node.value!r} is not a real number; {_ALLOWED_TEXT}")
    elif isinstance(node, ast.Name):
        if node.id in FUNCTIONS:
            raise _fail(text, f"the function {node.id!r} must be called, e.g. {node.id}(x)")
        if node.id not in SYMBOLS and node.id not in CONSTANTS:
            raise _fail(text, f"unknown name {node.id!r}; {_ALLOWED_TEXT}")
    elif isinstance(node, ast.BinOp):
        if not isinstance(node.op, _BINOPS):
            raise _fail(text, f"the operator {type(node.op).__name__} is not allowed; "
                              f"{_ALLOWED_TEXT}")
        if isinstance(node.op, (ast.Pow, ast.BitXor)):
            try:
                _literal(node)
            except (OverflowError, ValueError, ZeroDivisionError, RecursionError):
                raise _fail(text, "a power of numbers is too large or undefined") from None
    elif isinstance(node, ast.UnaryOp):
        if not isinstance(node.op, _UNARYOPS):
            raise _fail(text, f"the operator {type(node.op).__name__} is not allowed; "
                              f"{_ALLOWED_TEXT}")
    elif isinstance(node, ast.Call):
        if isinstance(node.func, ast.Attribute):
            raise _fail(text, "attribute access ('.') is not allowed; " + _ALLOWED_TEXT)
        if not isinstance(node.func, ast.Name):
            raise _fail(text, "only the elementary functions may be called; " + _ALLOWED_TEXT)
        if node.func.id not in FUNCTIONS:
            raise _fail(text, f"unknown function {node.func.id!r}; {_ALLOWED_TEXT}")
        if node.keywords or len(node.args) != 1 or isinstance(node.args[0], ast.Starred):
            raise _fail(text, f"{node.func.id}() takes exactly one argument")
    elif isinstance(node, ast.Attribute):
        raise _fail(text, "attribute access ('.') is not allowed; " + _ALLOWED_TEXT)
    elif isinstance(node, ast.Lambda):
        raise _fail(text, "'lambda' is not allowed; " + _ALLOWED_TEXT)
    elif isinstance(node, ast.Compare):
        raise _fail(text, "write phi, not an equation or comparison: 'y - 0.375' means "
                          "y - 0.375 = 0")
    else:
        raise _fail(text, f"{type(node).__name__} is not allowed; {_ALLOWED_TEXT}")


def parse_constraint(text: Any) -> sp.Expr:
    """Parse ``text`` into a SymPy expression in x, y, z, t, or raise ConstraintError.

    The text must be one line of :data:`ALLOWED_CHARACTERS` (no comments, quotes, newlines or
    control characters: the message names the first other character and its column), nested
    at most :data:`MAX_NESTING` levels deep, depend on the position (x, y or z) and evaluate
    to a real expression."""
    if not isinstance(text, str):
        raise ConstraintError(f"a constraint must be an expression string, got {text!r}")
    if not text.strip():
        raise ConstraintError("the constraint expression is empty")
    if len(text) > MAX_LENGTH:
        raise _fail(text[:40] + "...", f"longer than {MAX_LENGTH} characters")
    # What the syntax tree never shows (comments, line breaks, control characters) first;
    # then the syntax; then every character must be one the grammar needs.
    _check_characters(text)
    if "=" in text and "==" not in text and "<=" not in text and ">=" not in text:
        raise _fail(text, "write phi, not an equation: 'y - 0.375' means y - 0.375 = 0")
    _check_parentheses(text)
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        where = f" at column {exc.offset}" if exc.offset else ""
        raise _fail(text, f"does not parse ({exc.msg}{where})") from None
    except (ValueError, RecursionError, MemoryError) as exc:
        raise _fail(text, f"does not parse ({type(exc).__name__})") from None
    _check_tree(text, tree)
    _check_characters(text, ALLOWED_CHARACTERS)
    local_dict: dict[str, Any] = {**SYMBOLS, **FUNCTIONS, **CONSTANTS}
    global_dict: dict[str, Any] = {"__builtins__": {}, "Integer": sp.Integer, "Float": sp.Float,
                                   "Rational": sp.Rational}
    try:
        expr = parse_expr(text.strip(), local_dict=local_dict, global_dict=global_dict,
                          transformations=(auto_number, convert_xor))
    except Exception as exc:  # noqa: BLE001 - any parser failure is the user's input
        raise _fail(text, f"does not parse ({type(exc).__name__}: {exc})") from None
    if not isinstance(expr, sp.Expr):
        raise _fail(text, f"is not a scalar expression (got {type(expr).__name__})")
    if expr.has(sp.I, sp.zoo, sp.nan, sp.oo, -sp.oo):
        raise _fail(text, "is not a finite real expression")
    if not expr.free_symbols & {X, Y, Z}:
        raise _fail(text, "is constant in the position (it does not depend on x, y or z), "
                          "so it constrains nothing")
    return expr


class _CanonicalPrinter(StrPrinter):
    """SymPy's string printer with floats as their shortest round-trip decimal."""

    def _print_Float(self, expr: sp.Float) -> str:
        return repr(float(expr))


_CANONICAL_TOKEN = re.compile(r"\s*(?:(?P<name>[A-Za-z]+)|(?P<number>\d+(?:\.\d*)?"
                              r"(?:[eE][+-]?\d+)?)|(?P<op>\*\*|[-+*/()]))")


def _check_canonical(text: str) -> None:
    """Refuse (ConstraintError) a printed expression with anything but the allowed names,
    numbers, operators, parentheses and spaces (SymPy printing something unexpected)."""
    allowed = set(SYMBOLS) | set(FUNCTIONS) | set(CONSTANTS)
    pos = 0
    while pos < len(text.rstrip()):
        match = _CANONICAL_TOKEN.match(text, pos)
        if match is None or (match.group("name") and match.group("name") not in allowed):
            raise ConstraintError(f"constraint prints as {text!r}, which has more than the "
                                  "allowed names, numbers and operators")
        pos = match.end()


def _number(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ConstraintError(f"{what} must be a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise ConstraintError(f"{what} must be finite, got {value!r}")
    return number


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

    Raises
    ------
    ConstraintError
        The expression does not parse, uses names other than x, y, z, t and the elementary
        functions, or does not depend on the position.
    """

    expression: str
    expr: sp.Expr = field(init=False, repr=False, compare=False)
    _value_fn: Any = field(init=False, repr=False, compare=False)
    _grad_fns: Any = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        expr = parse_constraint(self.expression)
        grad = [sp.diff(expr, s) for s in (X, Y, Z)]
        args = (X, Y, Z, T)
        object.__setattr__(self, "expr", expr)
        object.__setattr__(self, "_value_fn", sp.lambdify(args, expr, modules="numpy"))
        object.__setattr__(self, "_grad_fns",
                           tuple(sp.lambdify(args, g, modules="numpy") for g in grad))

    def __reduce__(self) -> tuple[Any, tuple[str]]:
        return (Constraint, (self.expression,))

    # ---- construction ----

    @classmethod
    def plane(cls, normal: Sequence[float], offset: float) -> Constraint:
        """The plane ``n . p = offset`` with ``n = normal / |normal|`` (so ``|grad phi| = 1``
        and ``lambda = f_n``); ``offset`` [m] is the plane's signed distance from the origin.

        ``Constraint.plane([0, 1, 0], 0.375)`` is ADAM's wall ``y - 0.375``."""
        if not isinstance(normal, (Sequence, np.ndarray)) or isinstance(normal, str) \
                or len(normal) != 3:
            raise ConstraintError(f"a plane's normal must be 3 numbers, got {normal!r}")
        vec = np.array([_number(v, f"plane normal[{i}]") for i, v in enumerate(normal)])
        norm = float(np.linalg.norm(vec))
        if norm < 1e-12:
            raise ConstraintError("a plane's normal must not be the zero vector")
        vec = vec / norm
        d = _number(offset, "plane offset")
        terms = []
        for coefficient, name in zip(vec, "xyz", strict=True):
            if coefficient == 0.0:
                continue
            c = float(coefficient)
            if c == 1.0:
                terms.append(f"+ {name}")
            elif c == -1.0:
                terms.append(f"- {name}")
            else:
                terms.append(f"{'+' if c > 0 else '-'} {abs(c)!r}*{name}")
        if d != 0.0:
            terms.append(f"{'-' if d > 0 else '+'} {abs(d)!r}")
        text = " ".join(terms)
        text = text[2:] if text.startswith("+ ") else "-" + text[2:]
        return cls(text)

    @classmethod
    def from_task(cls, task: Mapping[str, Any], source: str | None = None) -> Constraint:
        """The constraint of an arm file's ``task:`` section (``constraint:`` or ``plane:``).

        Raises :class:`TaskConstraintError` (an ArmError naming ``task.<key>``) when the
        section is invalid or names no constraint."""
        settings = TaskSettings.from_task(task, source=source)
        if settings.constraint is None:
            raise TaskConstraintError("missing: give 'constraint: <expression>' or "
                                      "'plane: {normal: [..], offset: ..}'", source=source,
                                      field="task.constraint")
        return settings.constraint

    # ---- properties ----

    @property
    def is_rheonomous(self) -> bool:
        """Whether phi depends on time."""
        return T in self.expr.free_symbols

    @property
    def is_linear(self) -> bool:
        """Whether phi is affine in the position (a plane: constant normal)."""
        return all(not sp.diff(self.expr, s).free_symbols & {X, Y, Z} for s in (X, Y, Z))

    @property
    def symbolic_gradient(self) -> sp.Matrix:
        """grad phi = d phi / d p as a SymPy row (1 x 3) in x, y, z, t."""
        return sp.Matrix([[sp.diff(self.expr, s) for s in (X, Y, Z)]])

    @property
    def canonical(self) -> str:
        """phi printed from the parsed expression, e.g. ``"y - 0.375"``: only x, y, z, t, the
        functions of :data:`FUNCTIONS`, the constants pi and E, numbers, operators, parentheses
        and spaces (floats as their shortest exact decimal). It parses back to phi. This, never
        the text as written, is what emitted code contains."""
        text = _CanonicalPrinter().doprint(self.expr)
        _check_canonical(text)
        return text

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
        p = model.symbolic.end_effector_position
        return self.expr.xreplace({X: p[0], Y: p[1], Z: p[2]})

    def symbolic_jacobian(self, model: Model) -> sp.Matrix:
        """``j_phi`` (paper Eq. 4) as a SymPy row (1 x n) in ``model.symbolic.q`` (and t).

        ``grad phi`` evaluated at the symbolic end-effector position, times the symbolic
        end-effector Jacobian (both fully expanded)."""
        p = model.symbolic.end_effector_position
        jac = model.symbolic.end_effector_jacobian
        grad = self.symbolic_gradient.xreplace({X: p[0], Y: p[1], Z: p[2]})
        return grad * jac


# --------------------------------------------------------------------------------------------
# The task section of an arm file
# --------------------------------------------------------------------------------------------

#: Keys of an arm file's ``task:`` section that this module reads.
TASK_KEYS = frozenset({"constraint", "plane", "nominal_posture", "nominal_posture_deg",
                       "decomposition"})
#: Keys of ``task.decomposition``.
DECOMPOSITION_KEYS = frozenset({"range_deg", "samples", "threshold", "deflections", "seed"})


@dataclass(frozen=True)
class TaskSettings:
    """What an arm file's ``task:`` section says about the constraint and the decomposition.

    ``nominal`` maps joint names to angles [rad]; the decomposition settings are None where the
    file gives none (the library defaults apply)."""

    constraint: Constraint | None = None
    nominal: Mapping[str, float] = field(default_factory=dict)
    range_deg: float | None = None
    samples: int | None = None
    threshold: float | None = None
    deflections: str | None = None
    seed: int | None = None

    @classmethod
    def from_arm(cls, arm: Arm) -> TaskSettings:
        """Read and validate ``arm.task`` (joint names checked against the arm)."""
        return cls.from_task(arm.task, source=arm.source, joint_names=arm.joint_names)

    @classmethod
    def from_task(cls, task: Mapping[str, Any], source: str | None = None,
                  joint_names: Sequence[str] | None = None) -> TaskSettings:
        """Read and validate a ``task:`` mapping; raises :class:`TaskConstraintError`.

        Format::

            task:
              constraint: "y - 0.375"               # or: plane: {normal: [0, 1, 0], offset: 0.375}
              nominal_posture_deg: {theta2: 30, theta4: -30}   # and/or nominal_posture [rad]
              decomposition: {range_deg: 20, samples: 200, threshold: 0.05,
                              deflections: static, seed: 0}
        """
        from ..model.arm import _Reader  # the arm file's reader, for the same messages

        def fail(path: str, problem: str) -> TaskConstraintError:
            return TaskConstraintError(problem, source=source, field=path)

        r = _Reader(source)
        try:
            data = r.mapping(task if task is not None else {}, "task", set(TASK_KEYS), set())
        except ArmError as exc:
            raise fail(exc.field or "task", exc.problem) from None
        if "constraint" in data and "plane" in data:
            raise fail("task.plane", "give 'constraint' or 'plane', not both")

        constraint = None
        try:
            if "constraint" in data:
                constraint = Constraint(data["constraint"])
            elif "plane" in data:
                plane = r.mapping(data["plane"], "task.plane", {"normal", "offset"},
                                  {"normal", "offset"})
                constraint = Constraint.plane(
                    r.vector(plane["normal"], "task.plane.normal", nonzero=True),
                    r.number(plane["offset"], "task.plane.offset"))
        except ArmError as exc:
            raise fail(exc.field or "task.plane", exc.problem) from None
        except ConstraintError as exc:
            raise fail("task.constraint" if "constraint" in data else "task.plane",
                       str(exc)) from None

        nominal: dict[str, float] = {}
        for key, scale in (("nominal_posture", 1.0), ("nominal_posture_deg", math.pi / 180)):
            if key not in data:
                continue
            posture = data[key]
            path = f"task.{key}"
            if not isinstance(posture, Mapping):
                raise fail(path, "must be a mapping from joint name to angle")
            for name, angle in posture.items():
                if joint_names is not None and name not in joint_names:
                    raise fail(f"{path}.{name}", f"unknown joint; the arm's joints are "
                                                 f"{', '.join(joint_names)}")
                if name in nominal:
                    raise fail(f"{path}.{name}", "given in both 'nominal_posture' and "
                                                 "'nominal_posture_deg'")
                try:
                    nominal[str(name)] = r.number(angle, f"{path}.{name}") * scale
                except ArmError as exc:
                    raise fail(exc.field or path, exc.problem) from None

        options: dict[str, Any] = {}
        if "decomposition" in data:
            try:
                dec = r.mapping(data["decomposition"], "task.decomposition",
                                set(DECOMPOSITION_KEYS), set())
                if "range_deg" in dec:
                    options["range_deg"] = r.number(dec["range_deg"],
                                                    "task.decomposition.range_deg", positive=True)
                if "threshold" in dec:
                    value = r.number(dec["threshold"], "task.decomposition.threshold")
                    if not 0.0 < value < 1.0:
                        raise r.fail("task.decomposition.threshold",
                                     f"must be between 0 and 1 (exclusive), got {value}")
                    options["threshold"] = value
                for key in ("samples", "seed"):
                    if key in dec:
                        value = dec[key]
                        if isinstance(value, bool) or not isinstance(value, int) \
                                or value < (1 if key == "samples" else 0):
                            raise r.fail(f"task.decomposition.{key}",
                                         f"must be an integer >= {1 if key == 'samples' else 0}"
                                         f", got {value!r}")
                        options[key] = value
                if "deflections" in dec:
                    if dec["deflections"] not in ("zero", "static"):
                        raise r.fail("task.decomposition.deflections",
                                     f"must be 'zero' or 'static', got {dec['deflections']!r}")
                    options["deflections"] = dec["deflections"]
            except ArmError as exc:
                raise fail(exc.field or "task.decomposition", exc.problem) from None
        return cls(constraint=constraint, nominal=nominal, **options)


# --------------------------------------------------------------------------------------------
# Fast batched kernels (CasADi) shared with the decomposition
# --------------------------------------------------------------------------------------------


class _Kernels:
    """CasADi functions of one model, fused and mapped over batches of configurations."""

    def __init__(self, model: Model):
        n, nj = model.n, model.n_joints
        q = ca.MX.sym("q", n)
        f = model.functions
        p = f["end_effector_position"](q)
        jac = f["end_effector_jacobian"](q)
        g = f["gravity_vector"](q)
        force = f["elastic_force"](q)
        stiff = f["stiffness_matrix"](q)
        defl = list(range(nj, n))
        resid = (force + g)[defl]
        d_resid = stiff[defl, defl] + ca.jacobian(g, q)[defl, defl]
        self.n, self.nj, self.m = n, nj, n - nj
        self._kin = self._expand(ca.Function("kin", [q], [p, jac]))
        self._static = self._expand(ca.Function("static", [q], [resid, d_resid]))
        self._mass = f["mass_matrix"]
        self._maps: dict[tuple[str, int], ca.Function] = {}

    @staticmethod
    def _expand(fn: ca.Function) -> ca.Function:
        try:
            return fn.expand()
        except RuntimeError:  # pragma: no cover - a model with MX functions
            return fn

    def _mapped(self, key: str, fn: ca.Function, N: int) -> ca.Function:
        if (key, N) not in self._maps:
            self._maps[(key, N)] = fn.map(N)
        return self._maps[(key, N)]

    def kinematics(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """p shape (N, 3) and j_q shape (N, 3, n) at configurations ``Q`` (N, n)."""
        N = len(Q)
        p, jac = self._mapped("kin", self._kin, N)(Q.T)
        p = np.asarray(p).T
        jac = np.asarray(jac).reshape(3, N, self.n).transpose(1, 0, 2)
        return p, jac

    def static(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Deflection rows of ``dV_e/dq + g`` (N, m) and their derivative in e (N, m, m)."""
        N = len(Q)
        res, dres = self._mapped("static", self._static, N)(Q.T)
        res = np.asarray(res).T.reshape(N, self.m)
        dres = np.asarray(dres).reshape(self.m, N, self.m).transpose(1, 0, 2)
        return res, dres

    def mass(self, Q: np.ndarray) -> np.ndarray:
        """M at configurations ``Q`` (N, n): shape (N, n, n)."""
        N = len(Q)
        out = np.asarray(self._mapped("mass", self._mass, N)(Q.T))
        return out.reshape(self.n, N, self.n).transpose(1, 0, 2)


_KERNELS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _kernels(model: Model) -> _Kernels:
    try:
        return _KERNELS[model]
    except KeyError:
        kern = _KERNELS[model] = _Kernels(model)
        return kern


# --------------------------------------------------------------------------------------------
# Static deflections (paper Eqs. 9-10)
# --------------------------------------------------------------------------------------------


def static_deflection(model: Model, theta: Any, *, constraint: Constraint | None = None,
                      f_n: float = 0.0, t: float = 0.0, e0: Any = None, tol: float = 1e-12,
                      max_iter: int = 50) -> np.ndarray:
    """Static deflections ``e_0`` at joint angles ``theta`` (paper Eqs. 9-10).

    Solves, for the deflections ``e`` with ``q = [theta; e]``::

        dV_e/de (q) + g_2(q) + j_phi_e(q)^T lambda(q) = 0,   lambda = f_n / |grad phi(p(q))|

    (``K22 e + g2(theta, e) + j_phi_e^T lambda = 0`` for the lumped cantilever model, nonlinear
    in ``e`` when the tip slope turns the distal links) by Newton's method: the derivative of
    the elastic and gravity terms is exact (``K22 + d g2 / de`` by automatic differentiation),
    the contact term's by central differences.

    Parameters
    ----------
    model : Model
    theta : array_like, shape (n_joints,)
        Joint angles [rad].
    constraint : Constraint, optional
        Needed when ``f_n != 0``.
    f_n : float
        Normal contact force [N]; ``f_n > 0`` pushes the end-effector along ``-n`` (out of the
        environment). 0 gives the deflection under gravity alone (Eq. 10).
    t : float
        Time [s] for rheonomous constraints.
    e0 : array_like, shape (m,), optional
        Starting guess (default zeros).
    tol : float
        Convergence tolerance on the residual, relative to the largest generalised force
        acting (gravity, contact) [N, N m].

    Returns
    -------
    numpy.ndarray, shape (m,)
        The deflections, ordered as ``model.deflection_names`` [m, rad].

    Raises
    ------
    StaticDeflectionError
        Newton's method did not converge (e.g. a link too soft to carry its load).
    """
    nj, n = model.n_joints, model.n
    m = n - nj
    theta = np.asarray(theta, dtype=float).reshape(-1)
    if theta.shape != (nj,):
        raise ValueError(f"expected {nj} joint angles {model.joint_names}, got {theta.shape}")
    f_n = float(f_n)
    if f_n != 0.0 and constraint is None:
        raise ConstraintError("a contact force f_n needs a constraint")
    if m == 0:
        return np.zeros(0)
    kern = _kernels(model)
    e = np.zeros(m) if e0 is None else np.asarray(e0, dtype=float).reshape(m).copy()

    def contact(q: np.ndarray) -> np.ndarray:
        if f_n == 0.0:
            return np.zeros(m)
        assert constraint is not None
        p, jac = kern.kinematics(q[None, :])
        grad = constraint.gradient(p, t)[0]
        norm = float(np.linalg.norm(grad))
        if norm < 1e-14:
            raise ConstraintError(f"constraint {constraint.expression!r}: grad phi vanishes "
                                  "at the end-effector")
        return (grad @ jac[0][:, nj:]) * (f_n / norm)

    def residual(e: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        q = np.concatenate([theta, e])
        res, dres = kern.static(q[None, :])
        c = contact(q)
        return res[0] + c, dres[0], c

    scale = 1.0
    for iteration in range(max_iter + 1):
        r, dr, c = residual(e)
        if iteration == 0:
            g = model.gravity_vector(np.concatenate([theta, e]))[nj:]
            scale = max(1.0, float(np.abs(g).max(initial=0.0)), float(np.abs(c).max()))
        if not np.all(np.isfinite(r)):
            break
        if np.abs(r).max() <= tol * scale:
            return e
        if f_n != 0.0:
            h = 1e-7
            for k in range(m):
                step = np.zeros(m)
                step[k] = h
                plus = contact(np.concatenate([theta, e + step]))
                minus = contact(np.concatenate([theta, e - step]))
                dr[:, k] += (plus - minus) / (2 * h)
        try:
            delta = np.linalg.solve(dr, -r)
        except np.linalg.LinAlgError:
            break
        e = e + delta
    raise StaticDeflectionError(
        f"static deflection of {model.arm.name!r} at theta = {np.round(theta, 6).tolist()} rad "
        f"(f_n = {f_n} N) did not converge in {max_iter} Newton steps; residual "
        f"{float(np.abs(r).max()):.3g}: is a link too soft for its load?")
