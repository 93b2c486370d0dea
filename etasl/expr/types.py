"""Typed expression graphs over CasADi SX.

An expression is a thin, immutable wrapper around a CasADi ``SX`` matrix of a fixed shape:

=========  =======  ============================================
type       shape    layout
=========  =======  ============================================
Double     1 x 1    the value
Vector     3 x 1    x, y, z
Rotation   3 x 3    the rotation matrix (columns are the unit axes)
Frame      3 x 4    [R | p]: rotation, then origin
Twist      6 x 1    translational velocity, then rotational velocity
Wrench     6 x 1    force, then torque
=========  =======  ============================================

Sharing is automatic in SX (a sub-expression used twice is one node), so ``cached()`` is free.

Some nodes must not be differentiated through (``make_constant``, ``initial_value``): they are
represented by an auxiliary symbol whose definition travels with the expression (``aux``) and is
substituted only after differentiation, when a function is compiled.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any, ClassVar, TypeVar, cast

import casadi as ca
import numpy as np

from ..errors import ExpressionTypeError

_aux_counter = itertools.count()


@dataclass(frozen=True, eq=False)
class Aux:
    """An auxiliary symbol that stands for ``definition`` without its derivatives.

    kind ``constant``: its value is the definition's value at every evaluation (make_constant);
    kind ``initial``: its value is the definition's value at the first evaluation, then frozen.
    ``order`` is the creation order: a definition refers only to auxiliaries created before it.
    """

    symbol: ca.SX
    kind: str
    definition: "Expr"
    order: int

    @staticmethod
    def create(kind: str, definition: "Expr") -> "Aux":
        order = next(_aux_counter)
        symbol = ca.SX.sym(f"${kind}{order}", *definition.sx.shape)
        return Aux(symbol, kind, definition, order)


def merge_aux(*groups: tuple[Aux, ...]) -> tuple[Aux, ...]:
    """The union of auxiliary definitions, in creation order."""
    non_empty = [g for g in groups if g]
    if len(non_empty) <= 1:
        return non_empty[0] if non_empty else ()
    unique = {aux.order: aux for group in non_empty for aux in group}
    return tuple(unique[k] for k in sorted(unique))


class Expr:
    """Base of the six expression types. ``sx`` holds the graph, ``aux`` the non-differentiated nodes."""

    TYPE: ClassVar[str] = "Expr"
    SHAPE: ClassVar[tuple[int, int]] = (0, 0)
    __slots__ = ("sx", "aux")

    def __init__(self, sx: Any, *, aux: tuple[Aux, ...] = ()):
        # SX(an SX) copies it, at about 37 µs; a graph is never changed in place, so it is shared
        if not isinstance(sx, ca.SX):
            sx = ca.SX(sx)
        if sx.shape != self.SHAPE:
            raise ExpressionTypeError(f"{self.TYPE} needs a {self.SHAPE[0]}x{self.SHAPE[1]} graph, got {sx.shape}")
        self.sx = sx
        self.aux = aux

    # --- inspection -------------------------------------------------------------------------
    def is_constant(self) -> bool:
        """True when the expression depends on no variable (its value is known now)."""
        return not self.aux and not ca.symvar(self.sx)

    def value(self, values: dict | None = None):
        """The numeric value; ``values`` maps variable names (or Double variables) to numbers."""
        from .evaluate import evaluate

        return evaluate(self, values or {})

    def dependencies(self) -> set[str]:
        """Names of the variables the value depends on (through make_constant nodes too)."""
        from .evaluate import dependencies

        return dependencies(self)

    def __repr__(self) -> str:
        deps = sorted(self.dependencies())
        if not deps:
            return f"{self.TYPE}({_format_value(self.value())})"
        return f"<{self.TYPE} expression of {', '.join(deps)}>"

    def __bool__(self) -> bool:
        raise ExpressionTypeError(
            f"a {self.TYPE} expression has no truth value; use conditional(a, b, c) for a choice that "
            "depends on a value"
        )

    __hash__ = object.__hash__

    # --- operators: dispatched on the pair of types (see operators.py) ----------------------
    def __add__(self, other):
        return binary("+", self, other)

    def __radd__(self, other):
        return binary("+", other, self)

    def __sub__(self, other):
        return binary("-", self, other)

    def __rsub__(self, other):
        return binary("-", other, self)

    def __mul__(self, other):
        return binary("*", self, other)

    def __rmul__(self, other):
        return binary("*", other, self)

    def __truediv__(self, other):
        return binary("/", self, other)

    def __rtruediv__(self, other):
        return binary("/", other, self)

    def __neg__(self):
        return negate(self)

    def __pos__(self):
        return self


def _format_value(value) -> str:
    if isinstance(value, float):
        return repr(value)
    return np.array2string(np.asarray(value), precision=6, separator=", ")


class Double(Expr):
    TYPE = "Double"
    SHAPE = (1, 1)
    __slots__ = ()


class Vector(Expr):
    TYPE = "Vector"
    SHAPE = (3, 1)
    __slots__ = ()

    def __init__(self, *args, aux: tuple[Aux, ...] = ()):
        """``Vector(sx)`` wraps a graph; ``Vector(x, y, z)`` with numbers makes a constant."""
        if len(args) == 3:
            args = (ca.vertcat(*(float(a) for a in args)),)
        super().__init__(*args, aux=aux)

    @staticmethod
    def Zero() -> "Vector":
        return Vector(0.0, 0.0, 0.0)

    def x(self):
        return self.value()[0] if self.is_constant() else Double(self.sx[0], aux=self.aux)

    def y(self):
        return self.value()[1] if self.is_constant() else Double(self.sx[1], aux=self.aux)

    def z(self):
        return self.value()[2] if self.is_constant() else Double(self.sx[2], aux=self.aux)


class Rotation(Expr):
    TYPE = "Rotation"
    SHAPE = (3, 3)
    __slots__ = ()

    def __init__(self, *args, aux: tuple[Aux, ...] = ()):
        """``Rotation(sx)`` wraps a graph; ``Rotation(xx, xy, xz, yx, ...)`` (9 numbers, row-major) is a constant;
        ``Rotation(x, y, z)`` has the three Vectors as its columns (the unit axes)."""
        if len(args) == 9:
            args = (ca.SX(np.array(args, dtype=float).reshape(3, 3)),)
        elif len(args) == 3:
            columns = [expect(a, Vector, f"Rotation(x, y, z) axis {i + 1}") for i, a in enumerate(args)]
            args, aux = (ca.horzcat(*(c.sx for c in columns)),), merge_aux(aux, *(c.aux for c in columns))
        super().__init__(*args, aux=aux)

    @staticmethod
    def Identity() -> "Rotation":
        return Rotation(ca.SX.eye(3))

    @staticmethod
    def RotX(angle: float) -> "Rotation":
        from .functions import rot_x

        return rot_x(angle)

    @staticmethod
    def RotY(angle: float) -> "Rotation":
        from .functions import rot_y

        return rot_y(angle)

    @staticmethod
    def RotZ(angle: float) -> "Rotation":
        from .functions import rot_z

        return rot_z(angle)

    @staticmethod
    def Rot(axis, angle) -> "Rotation":
        from .functions import rot

        return rot(axis, angle)

    @staticmethod
    def RPY(roll, pitch, yaw) -> "Rotation":
        """Rotation about fixed x by roll, then fixed y by pitch, then fixed z by yaw: Rz*Ry*Rx."""
        return Rotation.RotZ(yaw) * Rotation.RotY(pitch) * Rotation.RotX(roll)

    @staticmethod
    def EulerZYX(a, b, c) -> "Rotation":
        return Rotation.RotZ(a) * Rotation.RotY(b) * Rotation.RotX(c)

    @staticmethod
    def EulerZYZ(a, b, c) -> "Rotation":
        return Rotation.RotZ(a) * Rotation.RotY(b) * Rotation.RotZ(c)

    @staticmethod
    def Quaternion(x, y, z, w) -> "Rotation":
        from .functions import quaternion, toRot

        return toRot(quaternion(w, Vector(x, y, z)))

    def Inverse(self) -> "Rotation":
        from .functions import inv

        return inv(self)

    def UnitX(self):
        from .functions import unit_x

        return unit_x(self)

    def UnitY(self):
        from .functions import unit_y

        return unit_y(self)

    def UnitZ(self):
        from .functions import unit_z

        return unit_z(self)

    def GetRot(self):
        from .functions import getRotVec

        return getRotVec(self)

    def GetRPY(self):
        from .functions import getRPY

        return getRPY(self)

    def GetQuaternion(self):
        from .functions import toQuat

        return toQuat(self)


class Frame(Expr):
    TYPE = "Frame"
    SHAPE = (3, 4)
    __slots__ = ()

    def __init__(self, *args, aux: tuple[Aux, ...] = ()):
        """``Frame(sx)`` wraps a graph; ``Frame(R, p)``, ``Frame(R)`` or ``Frame(p)`` compose one."""
        if len(args) == 1 and isinstance(args[0], Expr):
            aux = merge_aux(aux, args[0].aux)
            args = (_frame_sx(args[0]),)
        elif len(args) == 2:
            from .functions import frame

            built = frame(*args)
            args, aux = (built.sx,), merge_aux(aux, built.aux)
        super().__init__(*args, aux=aux)

    @staticmethod
    def Identity() -> "Frame":
        return Frame(ca.horzcat(ca.SX.eye(3), ca.SX.zeros(3, 1)))

    def Inverse(self) -> "Frame":
        from .functions import inv

        return inv(self)

    def Rotation(self) -> Rotation:
        from .functions import rotation

        return rotation(self)

    def Origin(self) -> Vector:
        from .functions import origin

        return origin(self)


def _frame_sx(part: Expr) -> ca.SX:
    if isinstance(part, Frame):
        return part.sx
    if isinstance(part, Rotation):
        return ca.horzcat(part.sx, ca.SX.zeros(3, 1))
    if isinstance(part, Vector):
        return ca.horzcat(ca.SX.eye(3), part.sx)
    raise ExpressionTypeError(f"Frame(...) takes a Rotation and/or a Vector, got {type_name(part)}")


class Twist(Expr):
    TYPE = "Twist"
    SHAPE = (6, 1)
    __slots__ = ()

    def __init__(self, *args, aux: tuple[Aux, ...] = ()):
        """``Twist(sx)`` wraps a graph; ``Twist(vel, rotvel)`` composes one."""
        if len(args) == 2:
            from .functions import twist

            built = twist(*args)
            args, aux = (built.sx,), merge_aux(aux, built.aux)
        super().__init__(*args, aux=aux)

    @staticmethod
    def Zero() -> "Twist":
        return Twist(ca.SX.zeros(6, 1))


class Wrench(Expr):
    TYPE = "Wrench"
    SHAPE = (6, 1)
    __slots__ = ()

    def __init__(self, *args, aux: tuple[Aux, ...] = ()):
        """``Wrench(sx)`` wraps a graph; ``Wrench(force, torque)`` composes one."""
        if len(args) == 2:
            from .functions import wrench

            built = wrench(*args)
            args, aux = (built.sx,), merge_aux(aux, built.aux)
        super().__init__(*args, aux=aux)

    @staticmethod
    def Zero() -> "Wrench":
        return Wrench(ca.SX.zeros(6, 1))


class Quaternion(Expr):
    """A quaternion (w, x, y, z), for the quaternion helpers of the original's newer scripts."""

    TYPE = "Quaternion"
    SHAPE = (4, 1)
    __slots__ = ()


EXPRESSION_TYPES: dict[str, type[Expr]] = {
    cls.TYPE: cls for cls in (Double, Vector, Rotation, Frame, Twist, Wrench, Quaternion)
}


def type_name(value: Any) -> str:
    if isinstance(value, Expr):
        return value.TYPE
    if isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool):
        return "number"
    return type(value).__name__


def as_double(value: Any, what: str = "argument") -> Double:
    """A Double from a Double or a number; anything else is a clear type error."""
    if isinstance(value, Double):
        return value
    if isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool):
        return Double(float(value))
    raise ExpressionTypeError(f"{what} must be a Double expression or a number, got {type_name(value)}")


E = TypeVar("E", bound=Expr)


def expect(value: Any, cls: type[E], what: str = "argument") -> E:
    """``value`` if it is of type ``cls`` (a number is a Double), else a clear type error."""
    if cls is Double:
        return cast(E, as_double(value, what))
    if isinstance(value, cls):
        return value
    raise ExpressionTypeError(f"{what} must be a {cls.TYPE} expression, got {type_name(value)}")


# Filled by operators.py: (op, left type, right type) -> function(left, right).
BINARY_OPERATORS: dict[tuple[str, str, str], Any] = {}
NEGATE: dict[str, Any] = {}


def binary(op: str, left: Any, right: Any) -> Expr:
    """Apply ``op`` to two operands, looked up on their pair of types; numbers are Doubles."""
    lt, rt = operand_type(left), operand_type(right)
    fn = BINARY_OPERATORS.get((op, lt, rt))
    if fn is None:
        valid = sorted(f"{a} {op} {b}" for (o, a, b) in BINARY_OPERATORS if o == op)
        raise ExpressionTypeError(
            f"'{op}' is not defined for {type_name(left)} {op} {type_name(right)}; defined: {', '.join(valid)}"
        )
    return fn(promote(left), promote(right))


def negate(operand: Expr) -> Expr:
    fn = NEGATE.get(operand.TYPE)
    if fn is None:
        raise ExpressionTypeError(f"unary '-' is not defined for {operand.TYPE}; defined for {', '.join(sorted(NEGATE))}")
    return fn(operand)


def operand_type(value: Any) -> str:
    """The expression type a value stands for: its type, "Double" for a number, else its Python type."""
    if isinstance(value, Expr):
        return value.TYPE
    if isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool):
        return "Double"
    return type(value).__name__


def promote(value: Any) -> Expr:
    """An expression, or a number as a constant Double."""
    return value if isinstance(value, Expr) else Double(float(value))
