"""The operators of Appendix A, registered on the pair of operand types.

A Frame is [R | p]; the products follow KDL: F1*F2 = (R1 R2, R1 p2 + p1), F*v = R v + p,
F*twist moves the reference point to the new origin: (R v + p x R w, R w). Quaternions (w, x, y, z)
multiply by Hamilton's product; a Vector times a Quaternion is the pure quaternion (0, v) times it.
"""

from __future__ import annotations

from typing import Any, TypeVar

import casadi as ca

from .prebuilt import prebuilt
from .types import (
    BINARY_OPERATORS,
    NEGATE,
    Double,
    Expr,
    Frame,
    Quaternion,
    Rotation,
    Twist,
    Vector,
    Wrench,
    merge_aux,
)


E = TypeVar("E", bound=Expr)


def wrap(cls: type[E], sx: Any, *operands: Expr) -> E:
    """A new expression of type ``cls`` that carries the auxiliary nodes of its operands."""
    return cls(sx, aux=merge_aux(*(o.aux for o in operands)))


def rot_of(f: Frame) -> ca.SX:
    return f.sx[:, :3]


def pos_of(f: Frame) -> ca.SX:
    return f.sx[:, 3]


def register(op: str, left: type[Expr], right: type[Expr]):
    def decorate(fn):
        BINARY_OPERATORS[(op, left.TYPE, right.TYPE)] = fn
        return fn

    return decorate


# One SX operation each. The SX operators and ca.plus, ca.times, ... first resolve the bindings'
# overloads: about 17 µs a call here, against 3 for SX.binary and SX.unary.
_binary, _unary = ca.SX.binary, ca.SX.unary


def _elementwise(cls: type[Expr]) -> None:
    BINARY_OPERATORS[("+", cls.TYPE, cls.TYPE)] = lambda a, b: wrap(cls, _binary(ca.OP_ADD, a.sx, b.sx), a, b)
    BINARY_OPERATORS[("-", cls.TYPE, cls.TYPE)] = lambda a, b: wrap(cls, _binary(ca.OP_SUB, a.sx, b.sx), a, b)
    NEGATE[cls.TYPE] = lambda a: wrap(cls, _unary(ca.OP_NEG, a.sx), a)


def _scalable(cls: type[Expr]) -> None:
    BINARY_OPERATORS[("*", cls.TYPE, "Double")] = lambda a, s: wrap(cls, _binary(ca.OP_MUL, a.sx, s.sx), a, s)
    BINARY_OPERATORS[("*", "Double", cls.TYPE)] = lambda s, a: wrap(cls, _binary(ca.OP_MUL, s.sx, a.sx), s, a)
    BINARY_OPERATORS[("/", cls.TYPE, "Double")] = lambda a, s: wrap(cls, _binary(ca.OP_DIV, a.sx, s.sx), a, s)


for _cls in (Double, Vector, Twist, Wrench, Quaternion):
    _elementwise(_cls)
for _cls in (Vector, Twist, Wrench, Quaternion):
    _scalable(_cls)

BINARY_OPERATORS[("*", "Double", "Double")] = lambda a, b: wrap(Double, _binary(ca.OP_MUL, a.sx, b.sx), a, b)
BINARY_OPERATORS[("/", "Double", "Double")] = lambda a, b: wrap(Double, _binary(ca.OP_DIV, a.sx, b.sx), a, b)


@register("*", Vector, Vector)
def _cross(a: Vector, b: Vector) -> Vector:
    return wrap(Vector, ca.cross(a.sx, b.sx), a, b)


@register("*", Rotation, Rotation)
def _rot_rot(a: Rotation, b: Rotation) -> Rotation:
    return wrap(Rotation, ca.mtimes(a.sx, b.sx), a, b)


@register("*", Rotation, Vector)
def _rot_vec(r: Rotation, v: Vector) -> Vector:
    return wrap(Vector, ca.mtimes(r.sx, v.sx), r, v)


@register("*", Rotation, Twist)
def _rot_twist(r: Rotation, t: Twist) -> Twist:
    return wrap(Twist, ca.vertcat(ca.mtimes(r.sx, t.sx[:3]), ca.mtimes(r.sx, t.sx[3:])), r, t)


@register("*", Rotation, Wrench)
def _rot_wrench(r: Rotation, w: Wrench) -> Wrench:
    return wrap(Wrench, ca.vertcat(ca.mtimes(r.sx, w.sx[:3]), ca.mtimes(r.sx, w.sx[3:])), r, w)


# The frame products are prebuilt: one CasADi call each instead of 10 to 40 (see prebuilt.py).
@register("*", Frame, Frame)
@prebuilt(Frame, Frame)
def _frame_frame(a: Frame, b: Frame) -> Frame:
    r = ca.mtimes(rot_of(a), rot_of(b))
    p = ca.mtimes(rot_of(a), pos_of(b)) + pos_of(a)
    return wrap(Frame, ca.horzcat(r, p), a, b)


@register("*", Frame, Vector)
@prebuilt(Frame, Vector)
def _frame_vec(f: Frame, v: Vector) -> Vector:
    return wrap(Vector, ca.mtimes(rot_of(f), v.sx) + pos_of(f), f, v)


@register("*", Frame, Twist)
@prebuilt(Frame, Twist)
def _frame_twist(f: Frame, t: Twist) -> Twist:
    rot = ca.mtimes(rot_of(f), t.sx[3:])
    vel = ca.mtimes(rot_of(f), t.sx[:3]) + ca.cross(pos_of(f), rot)
    return wrap(Twist, ca.vertcat(vel, rot), f, t)


@register("*", Frame, Wrench)
@prebuilt(Frame, Wrench)
def _frame_wrench(f: Frame, w: Wrench) -> Wrench:
    force = ca.mtimes(rot_of(f), w.sx[:3])
    torque = ca.mtimes(rot_of(f), w.sx[3:]) + ca.cross(pos_of(f), force)
    return wrap(Wrench, ca.vertcat(force, torque), f, w)


@register("*", Quaternion, Quaternion)
def _hamilton(a: Quaternion, b: Quaternion) -> Quaternion:
    aw, av = a.sx[0], a.sx[1:]
    bw, bv = b.sx[0], b.sx[1:]
    w = aw * bw - ca.dot(av, bv)
    v = aw * bv + bw * av + ca.cross(av, bv)
    return wrap(Quaternion, ca.vertcat(w, v), a, b)


def _pure(v: Vector) -> Quaternion:
    """A Vector as the pure quaternion (0, v)."""
    return wrap(Quaternion, ca.vertcat(0, v.sx), v)


@register("*", Vector, Quaternion)
def _vec_quat(v: Vector, q: Quaternion) -> Quaternion:
    return _hamilton(_pure(v), q)


@register("*", Quaternion, Vector)
def _quat_vec(q: Quaternion, v: Vector) -> Quaternion:
    return _hamilton(q, _pure(v))
