"""The named functions of eTaSL expressions (Appendix A and the original's extras), by their Lua names."""

from __future__ import annotations

import math
from typing import Any, TypeVar, overload

import casadi as ca
import numpy as np

from ..errors import ExpressionTypeError, SpecError
from .operators import pos_of, rot_of, wrap
from .prebuilt import prebuilt
from .types import (
    Aux,
    Double,
    Expr,
    Frame,
    Quaternion,
    Rotation,
    Twist,
    Vector,
    Wrench,
    as_double,
    binary,
    expect,
    merge_aux,
    operand_type,
    promote,
    type_name,
)
from .types import negate as _negate

E = TypeVar("E", bound=Expr)

_SMALL = 1e-3  # below it a ratio is replaced by its series (the next term is below rounding)
_FLOOR = 1e-120  # keeps a square root, and the derivatives of a branch not taken, finite
_EPS = 1e-14  # the original's QUAT_EPS: below this norm, normalized() gives its default


def _dispatch(name: str, overloads: dict[tuple[str, ...], Any], args: tuple) -> Any:
    """Calls the overload of ``name`` for the types of ``args`` (a number counts as a Double)."""
    fn = overloads.get(tuple(operand_type(a) for a in args))
    if fn is None:
        valid = ", ".join(f"{name}({', '.join(types)})" for types in overloads)
        raise ExpressionTypeError(
            f"{name}({', '.join(type_name(a) for a in args)}) is not defined; defined: {valid}")
    return fn(*(promote(a) for a in args))


def _number(x: Any, what: str) -> float:
    """A plain number (or a constant Double) as a float."""
    if isinstance(x, Expr) and not (isinstance(x, Double) and x.is_constant()):
        raise ExpressionTypeError(f"{what} must be a number, got a {x.TYPE} expression")
    return float(as_double(x, what).value())


# --- constants and constructors ---------------------------------------------------------------


@overload
def constant(value: float) -> Double: ...
@overload
def constant(value: E) -> E: ...
@overload
def constant(value: Any) -> Expr: ...
def constant(value: Any) -> Expr:
    """A constant expression: a number -> Double, 3 numbers -> Vector, 3x3 -> Rotation, 4x4 -> Frame."""
    if isinstance(value, Expr):
        if not value.is_constant():
            raise ExpressionTypeError(
                f"constant() needs a value; got a {value.TYPE} expression of {sorted(value.dependencies())}"
            )
        return value
    if isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool):
        return Double(float(value))
    array = np.asarray(value, dtype=float)
    if array.shape in ((3,), (3, 1)):
        return Vector(ca.SX(array.reshape(3, 1)))
    if array.shape == (3, 3):
        return Rotation(ca.SX(array))
    if array.shape == (4, 4):
        return Frame(ca.SX(array[:3, :]))
    if array.shape == (6,):
        raise ExpressionTypeError("constant() of 6 numbers is ambiguous: use Twist(...) or Wrench(...)")
    raise ExpressionTypeError(f"constant() cannot make an expression of a value of shape {array.shape}")


Constant = constant


def vector(x: Any, y: Any, z: Any) -> Vector:
    """A Vector expression from three Double expressions or numbers."""
    parts = [as_double(c, f"vector() component {axis}") for c, axis in zip((x, y, z), "xyz")]
    return wrap(Vector, ca.vertcat(*(p.sx for p in parts)), *parts)


def _axis_angle_matrix(axis: ca.SX, angle: ca.SX) -> ca.SX:
    """Rodrigues: I + sin(a) [k]x + (1 - cos(a)) [k]x^2 for a unit axis k."""
    k = ca.skew(axis)
    return ca.SX.eye(3) + ca.sin(angle) * k + (1 - ca.cos(angle)) * ca.mtimes(k, k)


def rot(*args: Any) -> Rotation:
    """rot(axis, angle) or rot(ax, ay, az, angle): rotation about a constant axis (normalized here) by
    an angle expression."""
    if len(args) == 4:
        axis_value = np.array([_number(c, f"rot() axis component {i + 1}") for i, c in enumerate(args[:3])])
    elif len(args) == 2:
        axis_value = _constant_axis(args[0])
    else:
        raise ExpressionTypeError(f"rot() takes (axis, angle) or (ax, ay, az, angle); got {len(args)} arguments")
    angle = args[-1]
    length = np.linalg.norm(axis_value)
    if length == 0.0:
        raise ExpressionTypeError("rot(axis, angle): the axis must not be the zero vector")
    a = as_double(angle, "rot() angle")
    return wrap(Rotation, _axis_angle_matrix(ca.SX(axis_value / length), a.sx), a)


def _constant_axis(axis: Any) -> np.ndarray:
    if isinstance(axis, Vector) and axis.is_constant():
        return np.asarray(axis.value(), dtype=float)
    try:
        if not isinstance(axis, Expr):
            return np.asarray(axis, dtype=float).reshape(3)
    except (TypeError, ValueError):
        pass
    raise ExpressionTypeError(f"rot(axis, angle): the axis must be a constant Vector or 3 numbers, got "
                              f"{type_name(axis)}; for an axis expression use rotVec(axis, angle)")


def rotVec(axis: Vector, angle: Any) -> Rotation:
    """Rotation about an axis expression (normalized here) by an angle expression; a zero axis (|axis|
    <= 1e-14) gives the identity, as the original's Rot2 does for a zero angle, with no division by zero."""
    axis = expect(axis, Vector, "rotVec() axis")
    a = as_double(angle, "rotVec() angle")
    unit = _normalized_sx(axis.sx, ca.SX.zeros(3, 1))
    return wrap(Rotation, _axis_angle_matrix(unit, a.sx), axis, a)


def _elementary(index: int, angle: Any, name: str) -> Rotation:
    a = as_double(angle, f"{name}() angle")
    c, s = ca.cos(a.sx), ca.sin(a.sx)
    i, j = [(1, 2), (2, 0), (0, 1)][index]
    m = ca.SX.eye(3)
    m[i, i], m[j, j], m[i, j], m[j, i] = c, c, -s, s
    return wrap(Rotation, m, a)


def rot_x(angle: Any) -> Rotation:
    return _elementary(0, angle, "rot_x")


def rot_y(angle: Any) -> Rotation:
    return _elementary(1, angle, "rot_y")


def rot_z(angle: Any) -> Rotation:
    return _elementary(2, angle, "rot_z")


def frame(*parts: Expr) -> Frame:
    """frame(R, p), frame(R) or frame(p): a pose from a rotation and/or an origin."""
    if len(parts) == 1:
        return Frame(parts[0])
    if len(parts) != 2:
        raise ExpressionTypeError(
            f"frame() takes (R, p), (R) or (p); got {len(parts)} arguments: {', '.join(type_name(p) for p in parts)}"
        )
    r = expect(parts[0], Rotation, "frame() rotation")
    p = expect(parts[1], Vector, "frame() origin")
    return wrap(Frame, ca.horzcat(r.sx, p.sx), r, p)


def twist(vel: Vector, rotvel: Vector) -> Twist:
    v = expect(vel, Vector, "twist() velocity")
    w = expect(rotvel, Vector, "twist() rotational velocity")
    return wrap(Twist, ca.vertcat(v.sx, w.sx), v, w)


def wrench(force_: Vector, torque_: Vector) -> Wrench:
    f = expect(force_, Vector, "wrench() force")
    t = expect(torque_, Vector, "wrench() torque")
    return wrap(Wrench, ca.vertcat(f.sx, t.sx), f, t)


def construct_rotation_from_vectors(u1: Vector, u2: Vector, u3: Vector) -> Rotation:
    """A rotation whose columns are the given (orthonormal, right-handed) vectors."""
    cols = [expect(u, Vector, f"construct_rotation_from_vectors() argument {i + 1}") for i, u in enumerate((u1, u2, u3))]
    return wrap(Rotation, ca.horzcat(*(c.sx for c in cols)), *cols)


# --- Double functions --------------------------------------------------------------------------


def _unary(op: int, name: str):
    def apply(d: Any) -> Double:
        x = as_double(d, f"{name}() argument")
        return wrap(Double, ca.SX.unary(op, x.sx), x)  # one SX operation (see operators.py)

    apply.__name__ = name
    apply.__doc__ = f"{name} of a Double expression."
    return apply


sin = _unary(ca.OP_SIN, "sin")
cos = _unary(ca.OP_COS, "cos")
tan = _unary(ca.OP_TAN, "tan")
asin = _unary(ca.OP_ASIN, "asin")
acos = _unary(ca.OP_ACOS, "acos")
atan = _unary(ca.OP_ATAN, "atan")
_exp = _unary(ca.OP_EXP, "exp")
_log = _unary(ca.OP_LOG, "log")
sqrt = _unary(ca.OP_SQRT, "sqrt")
abs = _unary(ca.OP_FABS, "abs")  # noqa: A001 - the eTaSL name
sqr = _unary(ca.OP_SQ, "sqr")


def atan2(y: Any, x: Any) -> Double:
    """Angle of (x, y) in ]-pi, pi]."""
    a, b = as_double(y, "atan2() y"), as_double(x, "atan2() x")
    return wrap(Double, ca.SX.binary(ca.OP_ATAN2, a.sx, b.sx), a, b)


def minimum(a: Any, b: Any) -> Double:
    x, y = as_double(a, "minimum() argument"), as_double(b, "minimum() argument")
    return wrap(Double, ca.SX.binary(ca.OP_FMIN, x.sx, y.sx), x, y)


def maximum(a: Any, b: Any) -> Double:
    x, y = as_double(a, "maximum() argument"), as_double(b, "maximum() argument")
    return wrap(Double, ca.SX.binary(ca.OP_FMAX, x.sx, y.sx), x, y)


def saturate(d: Any, lower: Any, upper: Any) -> Double:
    """d clamped to [lower, upper]."""
    return minimum(maximum(d, lower), upper)


def fmod(d: Any, divisor: Any) -> Double:
    """The remainder of d / divisor with the sign of d (C fmod)."""
    x, y = as_double(d, "fmod() argument"), as_double(divisor, "fmod() divisor")
    return wrap(Double, ca.fmod(x.sx, y.sx), x, y)


def _same_type(b: Any, c: Any, name: str) -> tuple[Expr, Expr]:
    b = as_double(b, f"{name}() branch") if not isinstance(b, Expr) else b
    c = as_double(c, f"{name}() branch") if not isinstance(c, Expr) else c
    if type(b) is not type(c):
        raise ExpressionTypeError(f"{name}(): both branches must have the same type, got {b.TYPE} and {c.TYPE}")
    return b, c


@overload
def conditional(a: Any, b: E, c: E) -> E: ...
@overload
def conditional(a: Any, b: Any, c: Any) -> Expr: ...
def conditional(a: Any, b: Any, c: Any) -> Expr:
    """b if a >= 0, otherwise c (any expression type for b and c)."""
    test = as_double(a, "conditional() test")
    b, c = _same_type(b, c, "conditional")
    return wrap(type(b), ca.if_else(test.sx >= 0, b.sx, c.sx), test, b, c)


@overload
def near_zero(a: Any, tolerance: float, b: E, c: E) -> E: ...
@overload
def near_zero(a: Any, tolerance: float, b: Any, c: Any) -> Expr: ...
def near_zero(a: Any, tolerance: float, b: Any, c: Any) -> Expr:
    """b if |a| <= tolerance, otherwise c."""
    test = as_double(a, "near_zero() test")
    tol = as_double(tolerance, "near_zero() tolerance")
    b, c = _same_type(b, c, "near_zero")
    return wrap(type(b), ca.if_else(ca.fabs(test.sx) <= tol.sx, b.sx, c.sx), test, tol, b, c)


def blockwave(t: Any, period: Any, level1: Any, level2: Any) -> Expr:
    """A square wave of time t: level1 during the first half of each period (its end included),
    level2 during the second; the levels are values of any one type (numbers, Vector(...), ...)."""
    x = as_double(t, "blockwave() time")
    p = _number(period, "blockwave() period")
    a, b = _same_type(level1, level2, "blockwave")
    if not (a.is_constant() and b.is_constant()):
        raise ExpressionTypeError("blockwave(): the levels must be values (numbers or constants such as "
                                  f"Vector(1, 2, 3)), got {a.TYPE} and {b.TYPE} expressions of variables")
    s = x.sx / p - ca.floor(x.sx / p)
    return wrap(type(a), ca.if_else(s <= 0.5, a.sx, b.sx), x)


# --- caching and non-differentiated nodes -----------------------------------------------------


def cached(*args: Any) -> Expr:
    """cached(e) or cached(name, e): shares a sub-expression; SX graphs share nodes already."""
    expr = args[-1]
    if not isinstance(expr, Expr) or len(args) > 2:
        raise ExpressionTypeError("cached() takes (expression) or (name, expression)")
    return expr


def make_constant(e: Any) -> Expr:
    """The value of e, but with no derivatives (it counts as constant when differentiating)."""
    e = as_double(e) if not isinstance(e, Expr) else e
    aux = Aux.create("constant", e)
    return type(e)(aux.symbol, aux=merge_aux(e.aux, (aux,)))


def initial_value(time: Any, e: Any) -> Expr:
    """The value of e when its constraint joins the problem (the first tick after each activation of
    its group), frozen until the next activation (no derivatives).

    ``time`` is the clock the value is taken on: the context's ``time`` (or an expression of it, such
    as a group's relative time). A constant cannot say when, so it is refused.
    """
    if as_double(time, "initial_value() time").is_constant():
        raise SpecError("initial_value(time, e): the first argument must be the time (an expression of a "
                        "variable such as ctx.time), not a constant")
    e = as_double(e) if not isinstance(e, Expr) else e
    aux = Aux.create("initial", e)
    return type(e)(aux.symbol, aux=merge_aux(e.aux, (aux,)))


def is_constant(e: Expr) -> bool:
    return e.is_constant()


def getDependencies(e: Expr) -> list[str]:
    """The names of the variables e depends on, sorted."""
    return sorted(e.dependencies())


# --- Vector -------------------------------------------------------------------------------------


def _dot(a: Expr, b: Expr) -> Double:
    return wrap(Double, ca.dot(a.sx, b.sx), a, b)


def dot(a: Any, b: Any) -> Double:
    """The dot product of two Vectors, or of two Quaternions (w1 w2 + v1 . v2)."""
    return _dispatch("dot", {("Vector", "Vector"): _dot, ("Quaternion", "Quaternion"): _dot}, (a, b))


def cross(a: Vector, b: Vector) -> Vector:
    a, b = expect(a, Vector, "cross() argument"), expect(b, Vector, "cross() argument")
    return wrap(Vector, ca.cross(a.sx, b.sx), a, b)


def squared_norm(v: Any) -> Double:
    """|v|² of a Vector or a Quaternion."""
    both = lambda x: _dot(x, x)  # noqa: E731
    return _dispatch("squared_norm", {("Vector",): both, ("Quaternion",): both}, (v,))


#: norm(Vector) is sqrt(x² + y² + z² + NORM_EPS2), as the original's: 1e-6 at the zero vector, with a
#: zero (finite) derivative there, so a constraint on a distance that starts at zero has finite rows.
NORM_EPS2 = 1e-12


def norm(v: Any) -> Double:
    """|v| of a Vector, regularised as the original's: sqrt(v . v + 1e-12); |q| of a Quaternion."""
    return _dispatch("norm", {
        ("Vector",): lambda x: wrap(Double, ca.sqrt(ca.dot(x.sx, x.sx) + NORM_EPS2), x),
        ("Quaternion",): lambda x: wrap(Double, ca.norm_2(x.sx), x),
    }, (v,))


def exact_norm(v: Vector) -> Double:
    """|v| of a Vector without the regularisation of ``norm`` (for etasl's own geometry, whose
    angles stay exact for parallel vectors)."""
    v = expect(v, Vector, "exact_norm() argument")
    return wrap(Double, ca.norm_2(v.sx), v)


def _normalized_sx(x: ca.SX, default: ca.SX | ca.DM) -> ca.SX:
    """x / |x|, and ``default`` where |x| <= 1e-14 (as the original)."""
    n2 = ca.dot(x, x)
    return ca.if_else(n2 <= _EPS**2, default, x / ca.sqrt(ca.fmax(n2, _EPS**2)))


def normalized(v: Any) -> Expr:
    """v / |v| of a Vector (zero stays zero) or of a Quaternion (zero gives the identity (1, 0, 0, 0))."""
    return _dispatch("normalized", {
        ("Vector",): lambda x: wrap(Vector, _normalized_sx(x.sx, ca.SX.zeros(3, 1)), x),
        ("Quaternion",): lambda x: wrap(Quaternion, _normalized_sx(x.sx, ca.vertcat(1, 0, 0, 0)), x),
    }, (v,))


def _coordinate(index: int, name: str):
    def extract(v: Vector) -> Double:
        v = expect(v, Vector, f"{name}() argument")
        return wrap(Double, v.sx[index], v)

    extract.__name__ = name
    return extract


coord_x = _coordinate(0, "coord_x")
coord_y = _coordinate(1, "coord_y")
coord_z = _coordinate(2, "coord_z")


# --- Rotation and Frame -----------------------------------------------------------------------


@prebuilt(Frame)
def _inverse_frame(x: Frame) -> Frame:
    rt = rot_of(x).T
    return wrap(Frame, ca.horzcat(rt, -ca.mtimes(rt, pos_of(x))), x)


@overload
def inv(x: Rotation) -> Rotation: ...
@overload
def inv(x: Frame) -> Frame: ...
@overload
def inv(x: Quaternion) -> Quaternion: ...
@overload
def inv(x: Expr) -> Expr: ...
def inv(x: Expr) -> Expr:
    """Inverse of a Rotation (transpose), a Frame (R^T, -R^T p) or a Quaternion (conjugate over norm²)."""
    if isinstance(x, Rotation):
        return wrap(Rotation, x.sx.T, x)
    if isinstance(x, Frame):
        return _inverse_frame(x)
    if isinstance(x, Quaternion):
        conj = ca.vertcat(x.sx[0], -x.sx[1:])
        return wrap(Quaternion, conj / ca.dot(x.sx, x.sx), x)
    raise ExpressionTypeError(f"inv() is defined for Rotation, Frame and Quaternion, got {type_name(x)}")


def _unit(index: int, name: str):
    def column(r: Rotation) -> Vector:
        r = expect(r, Rotation, f"{name}() argument")
        return wrap(Vector, r.sx[:, index], r)

    column.__name__ = name
    return column


unit_x = _unit(0, "unit_x")
unit_y = _unit(1, "unit_y")
unit_z = _unit(2, "unit_z")


def origin(f: Frame) -> Vector:
    f = expect(f, Frame, "origin() argument")
    return wrap(Vector, pos_of(f), f)


def rotation(f: Frame) -> Rotation:
    f = expect(f, Frame, "rotation() argument")
    return wrap(Rotation, rot_of(f), f)


def getRotVec(r: Rotation) -> Vector:
    """The rotation vector (axis times angle, angle in [0, pi]) of a rotation.

    From the unit quaternion (w, u) of r with w >= 0: the result is u 2 atan2(|u|, w) / |u|. Below
    |u| = 1e-3 the factor is its series (2/w)(1 - t²/3 + t⁴/5), t² = |u|²/w² (the next term is below
    rounding), so the value and the derivative are exact at the identity. At a half turn (w = 0) the
    value is continuous on the side of the axis chosen, and so is its derivative.
    """
    r = expect(r, Rotation, "getRotVec() argument")
    q = _unit_quaternion(r.sx)
    return wrap(Vector, 2 * q[1:] * _half_angle_ratio(q[0], ca.dot(q[1:], q[1:])), r)


def _half_angle_ratio(w: ca.SX, n2: ca.SX) -> ca.SX:
    """atan2(n, w) / n for a unit quaternion (w, u), n² = |u|² = n2: the logarithm is u times it.

    Where n < 1e-3 and w > 0 (near the identity) the series (1/w)(1 - t²/3 + t⁴/5), t² = n²/w², keeps
    the value and the derivative exact. Each branch is evaluated on arguments that keep it finite:
    CasADi's reverse mode multiplies the derivative of the branch not taken by zero, and 0 * inf is NaN.
    """
    s = ca.sqrt(ca.fmax(n2, _FLOOR))
    exact = ca.atan2(s, w) / s
    w_safe = ca.fmax(w, 0.5)
    t2 = n2 / w_safe**2
    series = (1 / w_safe) * (1 - t2 / 3 + t2**2 / 5)
    return ca.if_else(ca.logic_and(n2 < _SMALL**2, w > 0), series, exact)


def _unit_quaternion(m: ca.SX) -> ca.SX:
    """(w, x, y, z) with w >= 0 of a rotation matrix, smooth in m except where w changes sign.

    4w² = 1 + tr, 4x² = 1 + m00 - m11 - m22, ... add up to 4, so the largest is >= 1: its component
    is found by a square root, the other three by dividing sums or differences of opposite off-diagonal
    entries by it (4wx = m21 - m12, 4xy = m01 + m10, ...). The square roots of the branches not taken
    are clamped to keep their derivatives finite.
    """
    squares = [1 + m[0, 0] + m[1, 1] + m[2, 2], 1 + m[0, 0] - m[1, 1] - m[2, 2],
               1 - m[0, 0] + m[1, 1] - m[2, 2], 1 - m[0, 0] - m[1, 1] + m[2, 2]]
    d = [m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]]  # 4w (x, y, z)
    s = [m[0, 1] + m[1, 0], m[0, 2] + m[2, 0], m[1, 2] + m[2, 1]]  # 4 (xy, xz, yz)
    order = [  # the products 4 q_pivot q_j, for the pivot w, x, y, z
        (None, d[0], d[1], d[2]), (d[0], None, s[0], s[1]), (d[1], s[0], None, s[2]), (d[2], s[1], s[2], None),
    ]
    branches = []
    for i, products in enumerate(order):
        pivot = ca.sqrt(ca.fmax(squares[i], 0.25)) / 2
        branches.append(ca.vertcat(*(pivot if p is None else p / (4 * pivot) for p in products)))
    q = ca.if_else(squares[2] >= squares[3], branches[2], branches[3])
    q = ca.if_else(squares[1] >= ca.fmax(squares[2], squares[3]), branches[1], q)
    q = ca.if_else(squares[0] >= ca.fmax(squares[1], ca.fmax(squares[2], squares[3])), branches[0], q)
    return ca.if_else(q[0] < 0, -q, q)


def getRPY(r: Rotation) -> tuple[Double, Double, Double]:
    """Roll, pitch and yaw with R = RotZ(yaw) RotY(pitch) RotX(roll); pitch in [-pi/2, pi/2]."""
    r = expect(r, Rotation, "getRPY() argument")
    m = r.sx
    pitch = ca.atan2(-m[2, 0], ca.sqrt(m[0, 0] ** 2 + m[1, 0] ** 2))
    gimbal = ca.fabs(pitch) > math.pi / 2 - 1e-12
    roll = ca.if_else(gimbal, 0.0, ca.atan2(m[2, 1], m[2, 2]))
    yaw = ca.if_else(gimbal, ca.atan2(-m[0, 1], m[1, 1]), ca.atan2(m[1, 0], m[0, 0]))
    return wrap(Double, roll, r), wrap(Double, pitch, r), wrap(Double, yaw, r)


# --- Twist and Wrench -----------------------------------------------------------------------------


def transvel(t: Twist) -> Vector:
    t = expect(t, Twist, "transvel() argument")
    return wrap(Vector, t.sx[:3], t)


def rotvel(t: Twist) -> Vector:
    t = expect(t, Twist, "rotvel() argument")
    return wrap(Vector, t.sx[3:], t)


def force(w: Wrench) -> Vector:
    w = expect(w, Wrench, "force() argument")
    return wrap(Vector, w.sx[:3], w)


def torque(w: Wrench) -> Vector:
    w = expect(w, Wrench, "torque() argument")
    return wrap(Vector, w.sx[3:], w)


def ref_point(x: Expr, p: Vector) -> Expr:
    """Moves the reference point of a Twist or Wrench by p (expressed in the same base).

    Twist: (v + w x p, w); Wrench: (f, t + f x p).
    """
    p = expect(p, Vector, "ref_point() point")
    if isinstance(x, Twist):
        return wrap(Twist, ca.vertcat(x.sx[:3] + ca.cross(x.sx[3:], p.sx), x.sx[3:]), x, p)
    if isinstance(x, Wrench):
        return wrap(Wrench, ca.vertcat(x.sx[:3], x.sx[3:] + ca.cross(x.sx[:3], p.sx)), x, p)
    raise ExpressionTypeError(f"ref_point() is defined for Twist and Wrench, got {type_name(x)}")


# --- quaternions (w, x, y, z), as the original's newer expression library ---------------------------


def _quaternion(s: Double, v: Vector) -> Quaternion:
    return wrap(Quaternion, ca.vertcat(s.sx, v.sx), s, v)


def quaternion(a: Any, b: Any) -> Quaternion:
    """quaternion(w, v) or quaternion(v, w): real part w, vector part v."""
    return _dispatch("quaternion", {("Double", "Vector"): _quaternion,
                                    ("Vector", "Double"): lambda v, s: _quaternion(s, v)}, (a, b))


def scalar(q: Quaternion) -> Double:
    """The real part w."""
    q = expect(q, Quaternion, "scalar() argument")
    return wrap(Double, q.sx[0], q)


def w(q: Quaternion) -> Double:
    """The real part w (the original's name; scalar(q) is the same)."""
    q = expect(q, Quaternion, "w() argument")
    return wrap(Double, q.sx[0], q)


def vec(q: Quaternion) -> Vector:
    """The vector part (x, y, z)."""
    q = expect(q, Quaternion, "vec() argument")
    return wrap(Vector, q.sx[1:], q)


def conj(q: Quaternion) -> Quaternion:
    """The conjugate (w, -v)."""
    q = expect(q, Quaternion, "conj() argument")
    return wrap(Quaternion, ca.vertcat(q.sx[0], -q.sx[1:]), q)


def apply(q: Quaternion, v: Vector) -> Vector:
    """v rotated by the unit quaternion q: v + 2 u x (u x v + w v), with u the vector part."""
    q, v = expect(q, Quaternion, "apply() quaternion"), expect(v, Vector, "apply() vector")
    u, a = q.sx[1:], ca.cross(q.sx[1:], v.sx) + q.sx[0] * v.sx
    return wrap(Vector, v.sx + 2 * ca.cross(u, a), q, v)


def _exp_vector(u: Vector) -> Quaternion:
    """(cos |u|, sin |u| u/|u|), with series below |u| = 1e-3 so that the derivative is exact at 0."""
    n2 = ca.dot(u.sx, u.sx)
    n = ca.sqrt(ca.fmax(n2, _SMALL**2))
    near = n2 < _SMALL**2
    c = ca.if_else(near, 1 - n2 / 2 + n2**2 / 24, ca.cos(n))
    k = ca.if_else(near, 1 - n2 / 6 + n2**2 / 120, ca.sin(n) / n)
    return wrap(Quaternion, ca.vertcat(c, k * u.sx), u)


def _exp_quaternion(q: Quaternion) -> Quaternion:
    """e^w (cos |v|, sin |v| v/|v|)."""
    return _exp(scalar(q)) * _exp_vector(vec(q))


def exp(x: Any) -> Expr:
    """exp of a Double; of a Quaternion (e^w (cos |v|, sin |v| v/|v|)); of a Vector u, the unit
    quaternion (cos |u|, sin |u| u/|u|) (u is a pure quaternion)."""
    return _dispatch("exp", {("Double",): _exp, ("Quaternion",): _exp_quaternion, ("Vector",): _exp_vector}, (x,))


def _log_unit(q: Quaternion) -> Vector:
    """u atan2(|u|, w) / |u| of q normalized (the same for q: the ratio does not change with |q|)."""
    m = q.sx / ca.sqrt(ca.fmax(ca.dot(q.sx, q.sx), _FLOOR))
    return wrap(Vector, m[1:] * _half_angle_ratio(m[0], ca.dot(m[1:], m[1:])), q)


def logUnit(q: Quaternion) -> Vector:
    """The logarithm of a unit quaternion, a pure quaternion as a Vector: half the rotation vector."""
    return _log_unit(expect(q, Quaternion, "logUnit() argument"))


def log(x: Any) -> Expr:
    """log of a Double; of a Quaternion, (log |q|, logUnit(q))."""
    def log_quaternion(q: Quaternion) -> Quaternion:
        return _quaternion(_log(norm(q)), _log_unit(q))

    return _dispatch("log", {("Double",): _log, ("Quaternion",): log_quaternion}, (x,))


def axisAngle(q: Quaternion) -> Vector:
    """The rotation vector (axis times the full angle) of a unit quaternion: 2 logUnit(q)."""
    return 2 * _log_unit(expect(q, Quaternion, "axisAngle() argument"))


def pow(q: Quaternion, s: Any) -> Quaternion:  # noqa: A001 - the original's name
    """q to the power s: exp(s log(q))."""
    q, s = expect(q, Quaternion, "pow() quaternion"), as_double(s, "pow() exponent")
    return _exp_quaternion(s * log(q))


def powUnit(q: Quaternion, s: Any) -> Quaternion:
    """A unit quaternion to the power s: exp(s logUnit(q))."""
    q, s = expect(q, Quaternion, "powUnit() quaternion"), as_double(s, "powUnit() exponent")
    return _exp_vector(s * _log_unit(q))


def diffUnit(q1: Quaternion, q2: Quaternion) -> Vector:
    """The rotational velocity that turns the unit quaternion q1 into q2 in one unit of time (the
    shorter way): 2 logUnit(±q2 conj(q1)), the sign making the real part >= 0."""
    q1, q2 = expect(q1, Quaternion, "diffUnit() q1"), expect(q2, Quaternion, "diffUnit() q2")
    d = q2 * conj(q1)
    return conditional(dot(q1, q2), 2 * _log_unit(d), 2 * _log_unit(-d))


def slerp(q1: Quaternion, q2: Quaternion, s: Any) -> Quaternion:
    """Spherical linear interpolation, q1 at s = 0 and q2 at s = 1, along the shorter arc:
    q1 pow(±inv(q1) q2, s)."""
    q1, q2 = expect(q1, Quaternion, "slerp() q1"), expect(q2, Quaternion, "slerp() q2")
    d, s = inv(q1) * q2, as_double(s, "slerp() s")
    return conditional(dot(q1, q2), q1 * pow(d, s), q1 * pow(-d, s))


def slerpUnit(q1: Quaternion, q2: Quaternion, s: Any) -> Quaternion:
    """slerp of unit quaternions: q1 powUnit(±conj(q1) q2, s)."""
    q1, q2 = expect(q1, Quaternion, "slerpUnit() q1"), expect(q2, Quaternion, "slerpUnit() q2")
    d, s = conj(q1) * q2, as_double(s, "slerpUnit() s")
    return conditional(dot(q1, q2), q1 * powUnit(d, s), q1 * powUnit(-d, s))


def toRot(q: Quaternion) -> Rotation:
    """The rotation of a quaternion (normalized here)."""
    q = expect(q, Quaternion, "toRot() argument")
    u = q.sx / ca.norm_2(q.sx)
    k = ca.skew(u[1:])
    return wrap(Rotation, ca.SX.eye(3) + 2 * u[0] * k + 2 * ca.mtimes(k, k), q)


def _rotation_quaternion(r: Rotation) -> Quaternion:
    """A unit quaternion with w >= 0, smooth except at a half turn (where w changes sign)."""
    q = _unit_quaternion(r.sx)
    return wrap(Quaternion, q / ca.norm_2(q), r)  # unit to rounding already; |q| >= 1/2 keeps this smooth


def toQuat(*args: Any) -> Quaternion:
    """toQuat(R): the unit quaternion of a rotation (w >= 0); toQuat(v): of the rotation vector v
    (axis times the full angle), exp(v/2); toQuat(axis, angle): toQuat(normalized(axis) angle)."""
    return _dispatch("toQuat", {
        ("Rotation",): _rotation_quaternion,
        ("Vector",): lambda v: _exp_vector(v * 0.5),
        ("Vector", "Double"): lambda v, a: _exp_vector(normalized(v) * (a * 0.5)),
    }, args)


# --- the original's operator functions, products by name, tests on values -----------------------------


def _operator(op: str, name: str):
    def apply_operator(a: Any, b: Any) -> Expr:
        try:
            return binary(op, a, b)
        except ExpressionTypeError as error:
            raise ExpressionTypeError(f"{name}(): {error}") from None

    apply_operator.__name__ = name
    apply_operator.__doc__ = f"a {op} b, for the pairs of types the operator {op} is defined for."
    return apply_operator


add = _operator("+", "add")
sub = _operator("-", "sub")
mul = _operator("*", "mul")
div = _operator("/", "div")


def unm(a: Any) -> Expr:
    """-a (negate(a) is the same)."""
    a = a if isinstance(a, Expr) else as_double(a, "unm() argument")
    try:
        return _negate(a)
    except ExpressionTypeError as error:
        raise ExpressionTypeError(f"unm(): {error}") from None


negate = unm


def compose(a: Any, b: Any) -> Expr:
    """a * b of two Rotations or two Frames."""
    product = lambda x, y: x * y  # noqa: E731
    return _dispatch("compose", {("Rotation", "Rotation"): product, ("Frame", "Frame"): product}, (a, b))


def transform(a: Any, b: Any) -> Expr:
    """a * b: a Rotation or Frame applied to a point (Vector), a Rotation applied to a Twist or Wrench
    (both of its parts rotated)."""
    product = lambda x, y: x * y  # noqa: E731
    return _dispatch("transform", {("Rotation", "Vector"): product, ("Frame", "Vector"): product,
                                   ("Rotation", "Twist"): product, ("Rotation", "Wrench"): product}, (a, b))


def getRPY_raw(r: Rotation) -> Vector:
    """getRPY as one Vector (roll, pitch, yaw)."""
    return vector(*getRPY(r))


def _value(x: Any, name: str, kinds: tuple[str, ...]) -> np.ndarray:
    """The value of a number or a constant expression of one of ``kinds``."""
    kind = operand_type(x)
    if kind not in kinds:
        raise ExpressionTypeError(f"{name}({type_name(x)}) is not defined; defined for {', '.join(kinds)}")
    x = promote(x)
    if not x.is_constant():
        raise ExpressionTypeError(f"{name}() needs a value (a constant); got a {x.TYPE} expression of "
                                  f"{', '.join(sorted(x.dependencies()))}")
    return np.asarray(x.value(), dtype=float)


def is_zero(x: Any) -> bool:
    """True when every element of a value (number, Vector, Twist, Wrench) is within 1e-15 of 0."""
    return bool(np.all(np.abs(_value(x, "is_zero", ("Double", "Vector", "Twist", "Wrench"))) <= 1e-15))


def is_one(x: Any) -> bool:
    """True when a number is within 1e-15 of 1."""
    return bool(math.fabs(float(_value(x, "is_one", ("Double",))) - 1.0) <= 1e-15)


def is_identity(x: Any) -> bool:
    """True when a Rotation or Frame value is the identity to within 1e-15."""
    value = _value(x, "is_identity", ("Rotation", "Frame"))
    return bool(np.all(np.abs(value - np.eye(len(value))) <= 1e-15))
