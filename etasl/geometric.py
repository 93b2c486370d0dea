"""The geometric library of eTaSL: elementary joints, angles, distances, a camera model and a circle.

The functions keep the Lua names and argument orders of the original ``geometric`` module, so a
spec reads the same in Python and in Lua. The point/direction variants of the original
``geometric3`` module are available as the ``geometric3`` namespace (and, where a name would clash
with a frame-based function here, as ``angle_plane_plane3`` and ``distance_line_line3``).

Conventions:

* A *line* or a *plane* given by a Frame is the z axis, respectively the XY plane, of that frame.
* Points and directions are Vector expressions; scalars may be Double expressions or numbers.
* Angles are in radians, distances in the units of the vectors.
* Wrong argument types raise :class:`etasl.errors.ExpressionTypeError`.

Distances (and the |a x b| in angles) use a guarded norm: where it is exactly zero its derivative
is 0 instead of NaN (the norm has a kink there), so a touching pair gives no NaN in a Jacobian.
"""

from __future__ import annotations

import math
from typing import Any

from . import expr as ex
from .errors import SpecError
from .expr import Double, Frame, Vector
from .expr.prebuilt import prebuilt

#: Below this |cross product| of unit directions, two lines (or planes) count as parallel.
PARALLEL_TOLERANCE = 1e-8
#: Squared lengths below this count as zero when dividing (a 1e-10 long segment is a point).
_TINY_SQUARED = 1e-20
#: Relative floor of |d1 x d2|^2 / (|d1|^2 |d2|^2): nearly parallel segments (angle < 1e-6).
_NEARLY_PARALLEL = 1e-12

__all__ = [
    "translate_x", "translate_y", "translate_z", "rotate_x", "rotate_y", "rotate_z",
    "angle_between_vectors", "angle_between_vectors2", "angle_plane_vector", "angle_plane_plane",
    "distance_point_point", "distance_line_point", "distance_line_line",
    "distance_segment_segment", "distance_segment_point", "camera_model", "trajectory_circular",
    "angle_line_line", "angle_line_plane", "angle_plane_plane3", "distance_point_line",
    "distance_point_plane", "distance_line_line3", "distance_line_plane", "distance_plane_plane",
    "geometric3", "FUNCTION_NAMES", "PARALLEL_TOLERANCE",
]


# --- helpers ------------------------------------------------------------------------------------


def _vector(value: Any, what: str) -> Vector:
    return ex.expect(value, Vector, what)


def _frame(value: Any, what: str) -> Frame:
    return ex.expect(value, Frame, what)


def _clamp(x: Double, lower: float, upper: float) -> Double:
    return ex.minimum(ex.maximum(x, lower), upper)


def _length(v: Vector) -> Double:
    """|v|; exactly at v = 0 the constant 0, so the derivative is 0 there instead of 0/0."""
    return ex.near_zero(ex.squared_norm(v), 0.0, ex.constant(0.0), ex.exact_norm(v))


def _guarded_quotient(numerator: Double, denominator: Double, floor: Any) -> Double:
    """numerator / max(denominator, floor) for a denominator >= 0: exact above the floor, finite below."""
    return numerator / ex.maximum(denominator, floor)


def _unit(v: Vector) -> Vector:
    return v / ex.exact_norm(v)


def _cos_between(a: Vector, b: Vector) -> Double:
    """a.b / (|a| |b|), clamped to [-1, 1] so that rounding cannot make acos return NaN."""
    return _clamp(ex.dot(a, b) / (ex.exact_norm(a) * ex.exact_norm(b)), -1.0, 1.0)


# --- elementary joints --------------------------------------------------------------------------


def translate_x(a: Double | float) -> Frame:
    """The pure translation by ``a`` along the x axis: Frame(I, (a, 0, 0))."""
    a = ex.as_double(a, "translate_x() argument")
    return ex.frame(ex.vector(a, 0.0, 0.0))


def translate_y(a: Double | float) -> Frame:
    """The pure translation by ``a`` along the y axis: Frame(I, (0, a, 0))."""
    a = ex.as_double(a, "translate_y() argument")
    return ex.frame(ex.vector(0.0, a, 0.0))


def translate_z(a: Double | float) -> Frame:
    """The pure translation by ``a`` along the z axis: Frame(I, (0, 0, a))."""
    a = ex.as_double(a, "translate_z() argument")
    return ex.frame(ex.vector(0.0, 0.0, a))


def rotate_x(a: Double | float) -> Frame:
    """The pure rotation by angle ``a`` about the x axis: Frame(RotX(a), 0)."""
    return ex.frame(ex.rot_x(ex.as_double(a, "rotate_x() argument")))


def rotate_y(a: Double | float) -> Frame:
    """The pure rotation by angle ``a`` about the y axis: Frame(RotY(a), 0)."""
    return ex.frame(ex.rot_y(ex.as_double(a, "rotate_y() argument")))


def rotate_z(a: Double | float) -> Frame:
    """The pure rotation by angle ``a`` about the z axis: Frame(RotZ(a), 0)."""
    return ex.frame(ex.rot_z(ex.as_double(a, "rotate_z() argument")))


# --- angles -------------------------------------------------------------------------------------


def angle_between_vectors(a: Vector, b: Vector) -> Double:
    """The angle between two directed vectors, in [0, pi]: acos(a.b / (|a| |b|)).

    The cosine is clamped to [-1, 1]. Undefined (NaN) when a vector is zero.
    """
    a, b = _vector(a, "angle_between_vectors() a"), _vector(b, "angle_between_vectors() b")
    return ex.acos(_cos_between(a, b))


def angle_between_vectors2(a: Vector, b: Vector) -> Double:
    """The smallest angle between the lines along a and b, in [0, pi/2]: asin(|a x b| / (|a| |b|)).

    Equals min(t, pi - t) with t = angle_between_vectors(a, b); the sine is clamped to 1.
    """
    a, b = _vector(a, "angle_between_vectors2() a"), _vector(b, "angle_between_vectors2() b")
    sine = _length(ex.cross(a, b)) / (ex.exact_norm(a) * ex.exact_norm(b))
    return ex.asin(ex.minimum(sine, 1.0))


def angle_plane_vector(P: Frame, a: Vector) -> Double:
    """The angle between the plane P (the XY plane of frame P) and the vector a, in [0, pi].

    As in the original library it is measured from the plane's normal: acos(z_P . a / |a|) with
    z_P the z axis of P; so 0 means a along the normal, pi/2 means a lies in the plane.
    """
    P, a = _frame(P, "angle_plane_vector() P"), _vector(a, "angle_plane_vector() a")
    normal = ex.unit_z(ex.rotation(P))
    return ex.acos(_clamp(ex.dot(normal, a) / ex.exact_norm(a), -1.0, 1.0))


def angle_plane_plane(P1: Frame, P2: Frame) -> Double:
    """The angle between the planes of two frames (their XY planes), in [0, pi]: acos(z_1 . z_2)."""
    P1, P2 = _frame(P1, "angle_plane_plane() P1"), _frame(P2, "angle_plane_plane() P2")
    z1, z2 = ex.unit_z(ex.rotation(P1)), ex.unit_z(ex.rotation(P2))
    return ex.acos(_clamp(ex.dot(z1, z2), -1.0, 1.0))


# --- distances with frames and segments ---------------------------------------------------------


def distance_point_point(p1: Vector, p2: Vector) -> Double:
    """|p1 - p2|."""
    p1, p2 = _vector(p1, "distance_point_point() p1"), _vector(p2, "distance_point_point() p2")
    return _length(p1 - p2)


def distance_line_point(L: Frame, p: Vector) -> Double:
    """The distance of point p to the line L (the z axis of frame L).

    With d = p - origin(L) and n = z_L: |d - n (n . d)|.
    """
    L, p = _frame(L, "distance_line_point() L"), _vector(p, "distance_line_point() p")
    d = p - ex.origin(L)
    n = ex.unit_z(ex.rotation(L))
    return _length(d - n * ex.dot(n, d))


def distance_line_line(L1: Frame, L2: Frame) -> Double:
    """The distance between the z axes of two frames.

    With n = z_1 x z_2: |(o_1 - o_2) . n| / |n|; when |n| <= PARALLEL_TOLERANCE (parallel lines)
    the distance of origin(L1) to the line L2 instead, so there is no division by zero.
    """
    L1, L2 = _frame(L1, "distance_line_line() L1"), _frame(L2, "distance_line_line() L2")
    n = ex.cross(ex.unit_z(ex.rotation(L1)), ex.unit_z(ex.rotation(L2)))
    length = ex.exact_norm(n)
    skew = ex.abs(ex.dot(ex.origin(L1) - ex.origin(L2), n)) / ex.maximum(length, PARALLEL_TOLERANCE)
    return ex.near_zero(length, PARALLEL_TOLERANCE, distance_line_point(L2, ex.origin(L1)), skew)


def distance_segment_segment(a1: Vector, a2: Vector, b1: Vector, b2: Vector) -> tuple[Double, Vector, Vector]:
    """The distance between the segments [a1, a2] and [b1, b2], and the closest points on each.

    Returns (dist, p1, p2) with p1 = a1 + s d1 on the first segment, p2 = b1 + t d2 on the second,
    d1 = a2 - a1, d2 = b2 - b1, s, t in [0, 1], and dist = |p1 - p2|. With r = a1 - b1:

    1. s0 = clamp(((b1 - a1) x d2) . n / |n|^2), n = d1 x d2: the closest point of the infinite lines;
    2. t = clamp((d1.d2 s0 + d2.r) / |d2|^2): the point of the second segment closest to a1 + s0 d1;
    3. s = clamp((d1.d2 t - d1.r) / |d1|^2): the point of the first segment closest to b1 + t d2.

    This is the standard clamped closed form; step 3 changes s only when step 2 had to clamp t.
    Parallel segments (|n|^2 below 1e-12 |d1|^2 |d2|^2) get a bounded s0, from which steps 2 and 3
    find a closest pair; a zero-length segment acts as a point. The divisions are guarded by floors
    (instead of the original's ``+ 1E-8``) so the result is exact for segments of any size.
    """
    a1, a2 = _vector(a1, "distance_segment_segment() a1"), _vector(a2, "distance_segment_segment() a2")
    b1, b2 = _vector(b1, "distance_segment_segment() b1"), _vector(b2, "distance_segment_segment() b2")
    return _segment_segment(a1, a2, b1, b2)


@prebuilt(Vector, Vector, Vector, Vector)
def _segment_segment(a1: Vector, a2: Vector, b1: Vector, b2: Vector) -> tuple[Double, Vector, Vector]:
    d1, d2, r = a2 - a1, b2 - b1, a1 - b1
    d1d1, d2d2, d1d2 = ex.squared_norm(d1), ex.squared_norm(d2), ex.dot(d1, d2)
    n = ex.cross(d1, d2)
    floor = _NEARLY_PARALLEL * d1d1 * d2d2 + _TINY_SQUARED
    s_lines = _clamp(_guarded_quotient(ex.dot(ex.cross(b1 - a1, d2), n), ex.squared_norm(n), floor), 0.0, 1.0)
    t = _clamp(_guarded_quotient(d1d2 * s_lines + ex.dot(d2, r), d2d2, _TINY_SQUARED), 0.0, 1.0)
    s = _clamp(_guarded_quotient(d1d2 * t - ex.dot(d1, r), d1d1, _TINY_SQUARED), 0.0, 1.0)
    p1, p2 = a1 + s * d1, b1 + t * d2
    return _length(p1 - p2), p1, p2


def distance_segment_point(a1: Vector, a2: Vector, p: Vector) -> tuple[Double, Vector]:
    """The distance of point p to the segment [a1, a2], and the closest point of the segment.

    With a12 = a2 - a1: lambda = clamp(a12 . (p - a1) / (a12 . a12 + 1e-8)), closest point
    q = (1 - lambda) a1 + lambda a2, distance |q - p|. The 1e-8 keeps a zero-length segment finite
    (it then acts as the point a1).
    """
    a1, a2 = _vector(a1, "distance_segment_point() a1"), _vector(a2, "distance_segment_point() a2")
    p = _vector(p, "distance_segment_point() p")
    a12 = a2 - a1
    fraction = _clamp(ex.dot(a12, p - a1) / (ex.dot(a12, a12) + 1e-8), 0.0, 1.0)
    closest = (1.0 - fraction) * a1 + fraction * a2
    return _length(closest - p), closest


# --- camera and trajectory ----------------------------------------------------------------------


def camera_model(cu: Double | float, cv: Double | float, alpha: Double | float, f: Double | float,
                 CF: Frame, p: Vector) -> tuple[Double, Double]:
    """The image coordinates (u, v) of point p seen by a pinhole camera with frame CF.

    CF has its z axis along the optical axis, x horizontal and y towards the top of the image;
    CF and p are expressed in the same frame. With (x, y, z) = inv(CF) * p:
    u = cu + f alpha x / z,  v = cv + f y / z, where (cu, cv) is the principal point, alpha the
    ratio of the pixel dimensions and f the focal length in pixels. Example: a 36 x 24 mm sensor
    at 1920 x 1280 pixels with a 50 mm lens and p in metres: alpha = 1, f = 1920/0.036*0.050,
    cu = 960, cv = 640.
    """
    cu, cv = ex.as_double(cu, "camera_model() cu"), ex.as_double(cv, "camera_model() cv")
    alpha, f = ex.as_double(alpha, "camera_model() alpha"), ex.as_double(f, "camera_model() f")
    CF, p = _frame(CF, "camera_model() CF"), _vector(p, "camera_model() p")
    relative = ex.inv(CF) * p
    x, y, z = ex.coord_x(relative), ex.coord_y(relative), ex.coord_z(relative)
    return cu + f * alpha * x / z, cv + f * y / z


def trajectory_circular(pathv: Double | float, center: Frame, radius: Double | float) -> Vector:
    """A circle of the given radius in the XY plane of frame ``center``, parametrised by arc length.

    position(s) = center * (radius cos(s / radius), radius sin(s / radius), 0), so |d position/ds| = 1
    and a constraint ``pathv - v*time`` makes the circle be followed at speed v. At s = 0 the point is
    center * (radius, 0, 0), on the x axis of ``center``; increasing s runs counter-clockwise about the
    z axis of ``center`` (first towards its +y direction). This is the original's documented behaviour;
    its code used (sin, cos), which starts on the y axis and runs clockwise.
    """
    s = ex.as_double(pathv, "trajectory_circular() pathv")
    center = _frame(center, "trajectory_circular() center")
    radius = ex.as_double(radius, "trajectory_circular() radius")
    if radius.is_constant() and not radius.value() > 0.0:
        raise SpecError(f"trajectory_circular(): the radius must be positive, got {radius.value()}")
    angle = s / radius
    return center * ex.vector(radius * ex.cos(angle), radius * ex.sin(angle), 0.0)


# --- point/direction variants (geometric3) ------------------------------------------------------


def angle_line_line(w_a: Vector, w_b: Vector) -> Double:
    """The angle between direction vectors w_a and w_b, in [0, pi]: atan2(|w_a x w_b|, w_a . w_b).

    atan2 is accurate for nearly parallel directions, where acos of the dot product is not.
    """
    w_a, w_b = _vector(w_a, "angle_line_line() w_a"), _vector(w_b, "angle_line_line() w_b")
    return ex.atan2(_length(ex.cross(w_a, w_b)), ex.dot(w_a, w_b))


def angle_line_plane(w: Vector, n: Vector) -> Double:
    """The signed angle between a line with direction w and a plane with normal n, in [-pi/2, pi/2].

    angle_line_line(w, n) - pi/2: 0 when the line is parallel to the plane, -pi/2 when w points
    along n, +pi/2 when w points against n.
    """
    w, n = _vector(w, "angle_line_plane() w"), _vector(n, "angle_line_plane() n")
    return angle_line_line(w, n) - math.pi / 2


def angle_plane_plane3(n_a: Vector, n_b: Vector) -> Double:
    """The angle between two planes given by their normals, in [0, pi]: atan2(|n_a x n_b|, n_a . n_b).

    This is geometric3's ``angle_plane_plane`` (renamed here; ``geometric3.angle_plane_plane``).
    """
    n_a, n_b = _vector(n_a, "angle_plane_plane() n_a"), _vector(n_b, "angle_plane_plane() n_b")
    return angle_line_line(n_a, n_b)


def distance_point_line(p: Vector, q: Vector, w: Vector) -> Double:
    """The distance of point p to the line through q with direction w: |d - u (u . d)|, d = p - q.

    u = w / |w|, so w need not be a unit vector (for a unit w this is the original's formula).
    """
    p, q = _vector(p, "distance_point_line() p"), _vector(q, "distance_point_line() q")
    u = _unit(_vector(w, "distance_point_line() w"))
    d = p - q
    return _length(d - u * ex.dot(u, d))


def distance_point_plane(p: Vector, q: Vector, n: Vector) -> Double:
    """The distance of point p to the plane through q with normal n: |(p - q) . n| / |n|."""
    p, q = _vector(p, "distance_point_plane() p"), _vector(q, "distance_point_plane() q")
    n = _vector(n, "distance_point_plane() n")
    return ex.abs(ex.dot(p - q, _unit(n)))


def distance_line_line3(q_a: Vector, w_a: Vector, q_b: Vector, w_b: Vector) -> Double:
    """The distance between the line (q_a, w_a) and the line (q_b, w_b) (point, direction).

    With n = u_a x u_b for the unit directions: |(q_a - q_b) . n| / |n|; when |n| <= PARALLEL_TOLERANCE
    the lines are parallel and the distance is that of q_a to the second line.
    This is geometric3's ``distance_line_line`` (``geometric3.distance_line_line``).
    """
    q_a, q_b = _vector(q_a, "distance_line_line() q_a"), _vector(q_b, "distance_line_line() q_b")
    u_a, u_b = _unit(_vector(w_a, "distance_line_line() w_a")), _unit(_vector(w_b, "distance_line_line() w_b"))
    n = ex.cross(u_a, u_b)
    length = ex.exact_norm(n)
    skew = ex.abs(ex.dot(q_a - q_b, n)) / ex.maximum(length, PARALLEL_TOLERANCE)
    return ex.near_zero(length, PARALLEL_TOLERANCE, distance_point_line(q_a, q_b, u_b), skew)


def distance_line_plane(q_l: Vector, w: Vector, q_p: Vector, n: Vector) -> Double:
    """The distance between the line (q_l, w) and the plane (q_p, n) (point, normal).

    A line that is not parallel to the plane meets it: 0. When |u_w . u_n| <= PARALLEL_TOLERANCE
    (unit vectors) the line is parallel and the distance is that of q_l to the plane.
    """
    q_l, q_p = _vector(q_l, "distance_line_plane() q_l"), _vector(q_p, "distance_line_plane() q_p")
    w, n = _vector(w, "distance_line_plane() w"), _vector(n, "distance_line_plane() n")
    sine = ex.dot(_unit(w), _unit(n))
    return ex.near_zero(sine, PARALLEL_TOLERANCE, distance_point_plane(q_l, q_p, n), ex.constant(0.0))


def distance_plane_plane(q_a: Vector, n_a: Vector, q_b: Vector, n_b: Vector) -> Double:
    """The distance between the plane (q_a, n_a) and the plane (q_b, n_b) (point, normal).

    Planes that are not parallel intersect: 0. When |u_a x u_b| <= PARALLEL_TOLERANCE (unit normals)
    they are parallel and the distance is that of q_a to the second plane.
    """
    q_a, q_b = _vector(q_a, "distance_plane_plane() q_a"), _vector(q_b, "distance_plane_plane() q_b")
    n_a, n_b = _vector(n_a, "distance_plane_plane() n_a"), _vector(n_b, "distance_plane_plane() n_b")
    sine = ex.exact_norm(ex.cross(_unit(n_a), _unit(n_b)))
    return ex.near_zero(sine, PARALLEL_TOLERANCE, distance_point_plane(q_a, q_b, n_b), ex.constant(0.0))


class geometric3:  # noqa: N801 - the Lua module name
    """The original ``geometric3`` module: lines and planes as (point, direction/normal) vectors."""

    translate_x = staticmethod(translate_x)
    translate_y = staticmethod(translate_y)
    translate_z = staticmethod(translate_z)
    rotate_x = staticmethod(rotate_x)
    rotate_y = staticmethod(rotate_y)
    rotate_z = staticmethod(rotate_z)
    angle_line_line = staticmethod(angle_line_line)
    angle_line_plane = staticmethod(angle_line_plane)
    angle_plane_plane = staticmethod(angle_plane_plane3)
    distance_point_point = staticmethod(distance_point_point)
    distance_point_line = staticmethod(distance_point_line)
    distance_point_plane = staticmethod(distance_point_plane)
    distance_line_line = staticmethod(distance_line_line3)
    distance_line_plane = staticmethod(distance_line_plane)
    distance_plane_plane = staticmethod(distance_plane_plane)

    FUNCTION_NAMES = (
        "translate_x", "translate_y", "translate_z", "rotate_x", "rotate_y", "rotate_z",
        "angle_line_line", "angle_line_plane", "angle_plane_plane", "distance_point_point",
        "distance_point_line", "distance_point_plane", "distance_line_line", "distance_line_plane",
        "distance_plane_plane",
    )

    def __init__(self) -> None:
        raise TypeError("geometric3 is a namespace of functions, not a class to instantiate")


#: The names the original ``geometric`` module exports (its function table), all defined here.
FUNCTION_NAMES = (
    "translate_x", "translate_y", "translate_z", "rotate_x", "rotate_y", "rotate_z",
    "angle_between_vectors", "angle_between_vectors2", "angle_plane_vector", "angle_plane_plane",
    "distance_point_point", "distance_line_point", "distance_line_line", "camera_model",
    "distance_segment_segment", "distance_segment_point", "trajectory_circular",
)
