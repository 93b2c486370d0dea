"""The expression library against independent oracles: numpy closed forms, scipy rotations, finite differences."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from scipy.spatial.transform import Rotation as SciRot

import etasl.expr as ex
from etasl.errors import ExpressionTypeError
from etasl.expr import Double, Frame, Quaternion, Rotation, Twist, Vector, Wrench
from etasl.expr.evaluate import derivative, jacobian

H = 1e-6  # central finite-difference step


def var(name: str) -> Double:
    return Double(ca.SX.sym(name))


def rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


def unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def skew(v) -> np.ndarray:
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def vee(m) -> np.ndarray:
    return np.array([m[2, 1], m[0, 2], m[1, 0]])


def homogeneous(r, p) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = r, p
    return m


def random_rotation(g: np.random.Generator) -> np.ndarray:
    return SciRot.from_rotvec(unit(g.normal(size=3)) * g.uniform(0.1, 3.0)).as_matrix()


def rodrigues(axis, angle) -> np.ndarray:
    return SciRot.from_rotvec(unit(axis) * angle).as_matrix()


def rot_x_np(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y_np(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z_np(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def fd(fun, x: np.ndarray) -> np.ndarray:
    """Central differences of a vector-valued function of a vector; one column per input."""
    x = np.asarray(x, dtype=float)
    cols = []
    for k in range(x.size):
        step = np.zeros_like(x)
        step[k] = H
        cols.append((np.ravel(fun(x + step)) - np.ravel(fun(x - step))) / (2 * H))
    return np.column_stack(cols)


def fd_angular(rot_of_x, x: np.ndarray) -> np.ndarray:
    """Angular velocity columns w_k with dR/dx_k = [w_k]x R, from central differences of R."""
    x = np.asarray(x, dtype=float)
    r0 = rot_of_x(x)
    cols = []
    for k in range(x.size):
        step = np.zeros_like(x)
        step[k] = H
        dr = (rot_of_x(x + step) - rot_of_x(x - step)) / (2 * H)
        cols.append(vee(dr @ r0.T))
    return np.column_stack(cols)


def close(a, b, tol=1e-9):
    np.testing.assert_allclose(np.asarray(a, dtype=float), np.asarray(b, dtype=float), rtol=tol, atol=tol)


# --- Double ------------------------------------------------------------------------------------

UNARY = [
    ("sin", np.sin, (-3, 3)),
    ("cos", np.cos, (-3, 3)),
    ("tan", np.tan, (-1.4, 1.4)),
    ("asin", np.arcsin, (-0.99, 0.99)),
    ("acos", np.arccos, (-0.99, 0.99)),
    ("atan", np.arctan, (-10, 10)),
    ("exp", np.exp, (-3, 3)),
    ("log", np.log, (0.01, 10)),
    ("sqrt", np.sqrt, (0.01, 10)),
    ("abs", np.abs, (-5, 5)),
    ("sqr", np.square, (-5, 5)),
]


@pytest.mark.parametrize("name, oracle, domain", UNARY, ids=[u[0] for u in UNARY])
def test_double_function_matches_numpy(name, oracle, domain):
    q = var("q")
    e = getattr(ex, name)(q)
    for x in rng(1).uniform(*domain, size=5):
        close(e.value({"q": x}), oracle(x))
        close(jacobian(e, [q], {"q": x}), fd(lambda v: oracle(v[0]), [x]), 1e-6)


def test_double_operators_match_numpy():
    a, b = var("a"), var("b")
    exprs = {
        "+": (a + b, np.add),
        "-": (a - b, np.subtract),
        "*": (a * b, np.multiply),
        "/": (a / b, np.divide),
        "neg": (-a + 0 * b, lambda x, y: -x),
        "number": (2 * a - 1 / b + 3, lambda x, y: 2 * x - 1 / y + 3),
    }
    for x, y in rng(2).uniform(0.5, 3, size=(5, 2)) * [[1, -1]]:
        for e, oracle in exprs.values():
            close(e.value({"a": x, "b": y}), oracle(x, y))


def test_atan2_covers_all_quadrants():
    y, x = var("y"), var("x")
    e = ex.atan2(y, x)
    for yv, xv in rng(3).normal(size=(8, 2)):
        close(e.value({"y": yv, "x": xv}), np.arctan2(yv, xv))


def test_minimum_maximum():
    a, b = var("a"), var("b")
    for x, y in rng(4).normal(size=(6, 2)):
        close(ex.minimum(a, b).value({"a": x, "b": y}), min(x, y))
        close(ex.maximum(a, b).value({"a": x, "b": y}), max(x, y))


def test_norm_of_a_vector_is_regularised_as_the_originals_finite_at_zero():
    # the original's norm is sqrt(x² + y² + z² + 1e-12): a distance that starts at zero has a finite row
    q = var("q")
    v = ex.vector(q, 2 * q, ex.constant(0.0))
    for x in (0.0, 1e-3, -0.4, 3.0):
        close(ex.norm(v).value({"q": x}), math.sqrt(5 * x * x + 1e-12))
    close(jacobian(ex.norm(v), [q], {"q": 0.0}), [[0.0]])
    close(jacobian(ex.norm(v), [q], {"q": 2.0}), [[math.sqrt(5.0)]])
    normalized_by_hand = v / ex.norm(v)  # the task libraries' normalize(): zero stays zero, finitely
    close(normalized_by_hand.value({"q": 0.0}), [0.0, 0.0, 0.0])
    assert np.isfinite(jacobian(normalized_by_hand, [q], {"q": 0.0})).all()


def test_saturate_clamps_between_bounds():
    q = var("q")
    e = ex.saturate(q, -1.0, 2.0)
    for x in (-5.0, -1.0, 0.3, 2.0, 7.0):
        close(e.value({"q": x}), np.clip(x, -1.0, 2.0))
    close(jacobian(e, [q], {"q": 0.3}), [[1.0]])
    close(jacobian(e, [q], {"q": 5.0}), [[0.0]])


def test_fmod_has_sign_of_dividend():
    q = var("q")
    for x, d in ((5.5, 2.0), (-5.5, 2.0), (5.5, -2.0), (-7.25, -3.0)):
        close(ex.fmod(q, d).value({"q": x}), np.fmod(x, d))
        assert math.copysign(1.0, ex.fmod(q, d).value({"q": x})) == math.copysign(1.0, x)


def test_blockwave_alternates_levels_per_half_period():
    t = var("t")
    e = ex.blockwave(t, 2.0, 3.0, -1.0)
    for time in rng(5).uniform(-10, 10, size=20):
        expected = 3.0 if np.mod(time, 2.0) < 1.0 else -1.0
        close(e.value({"t": time}), expected)


# --- Vector ------------------------------------------------------------------------------------


def test_vector_operations_match_numpy():
    g = rng(6)
    for _ in range(3):
        a, b, s = g.normal(size=3), g.normal(size=3), g.normal()
        va, vb, ds = ex.constant(a), ex.constant(b), Double(s)
        close(ex.dot(va, vb).value(), a @ b)
        close((va * vb).value(), np.cross(a, b))
        close(ex.cross(va, vb).value(), np.cross(a, b))
        close((va + vb).value(), a + b)
        close((va - vb).value(), a - b)
        close((-va).value(), -a)
        close((ds * va).value(), s * a)
        close((va * ds).value(), s * a)
        close((va / ds).value(), a / s)
        close(ex.norm(va).value(), np.linalg.norm(a))
        close(ex.squared_norm(va).value(), a @ a)
        close(ex.normalized(va).value(), unit(a))
        close([ex.coord_x(va).value(), ex.coord_y(va).value(), ex.coord_z(va).value()], a)
        close([va.x(), va.y(), va.z()], a)


def test_vector_builds_from_double_expressions():
    q = var("q")
    e = ex.vector(q, 2 * q, 1.5)
    close(e.value({"q": 0.7}), [0.7, 1.4, 1.5])
    close(jacobian(e, [q], {"q": 0.7}), [[1.0], [2.0], [0.0]])


# --- Rotation ----------------------------------------------------------------------------------


def test_elementary_rotations_match_closed_forms():
    for a in rng(7).uniform(-3, 3, size=4):
        close(ex.rot_x(a).value(), rot_x_np(a))
        close(ex.rot_y(a).value(), rot_y_np(a))
        close(ex.rot_z(a).value(), rot_z_np(a))
        close(Rotation.RotX(a).value(), SciRot.from_euler("x", a).as_matrix())


def test_rot_about_axis_matches_scipy_rotvec():
    g = rng(8)
    for _ in range(5):
        axis, angle = g.normal(size=3), g.uniform(-3, 3)
        expected = SciRot.from_rotvec(unit(axis) * angle).as_matrix()
        close(ex.rot(axis, angle).value(), expected)
        close(ex.rot(ex.constant(axis), Double(angle)).value(), expected)
        close(ex.rotVec(ex.constant(axis), angle).value(), expected)


def test_rotation_composition_vector_and_inverse():
    g = rng(9)
    a, b, v = random_rotation(g), random_rotation(g), g.normal(size=3)
    ra, rb = ex.constant(a), ex.constant(b)
    close((ra * rb).value(), a @ b)
    close((ra * ex.constant(v)).value(), a @ v)
    close(ex.inv(ra).value(), a.T)
    close(ra.Inverse().value(), a.T)
    close((ra * ex.inv(ra)).value(), np.eye(3))
    for k, f in enumerate((ex.unit_x, ex.unit_y, ex.unit_z)):
        close(f(ra).value(), a[:, k])


def test_rotation_from_nine_numbers_is_row_major():
    m = random_rotation(rng(10))
    close(Rotation(*m.reshape(-1)).value(), m)


def test_construct_rotation_from_vectors_uses_columns():
    m = random_rotation(rng(11))
    r = ex.construct_rotation_from_vectors(*(ex.constant(m[:, k]) for k in range(3)))
    close(r.value(), m)


def test_static_rotation_constructors_match_scipy():
    for r, p, y in rng(12).uniform(-1.5, 1.5, size=(4, 3)):
        close(Rotation.RPY(r, p, y).value(), SciRot.from_euler("xyz", [r, p, y]).as_matrix())
        close(Rotation.EulerZYX(r, p, y).value(), SciRot.from_euler("ZYX", [r, p, y]).as_matrix())
        close(Rotation.EulerZYZ(r, p, y).value(), SciRot.from_euler("ZYZ", [r, p, y]).as_matrix())
    close(Rotation.Identity().value(), np.eye(3))
    close(Rotation.Rot([0, 0, 2], 0.4).value(), rot_z_np(0.4))


def test_rotation_quaternion_constructor_is_xyzw():
    for seed in range(4):
        s = SciRot.random(random_state=13 + seed)
        x, y, z, w = s.as_quat()
        close(Rotation.Quaternion(x, y, z, w).value(), s.as_matrix())
        close(Rotation.Quaternion(2 * x, 2 * y, 2 * z, 2 * w).value(), s.as_matrix())


# --- getRotVec -----------------------------------------------------------------------------------


def test_get_rot_vec_matches_scipy_for_random_rotations():
    for seed in range(8):
        s = SciRot.random(random_state=100 + seed)
        close(ex.getRotVec(ex.constant(s.as_matrix())).value(), s.as_rotvec())
        close(ex.constant(s.as_matrix()).GetRot().value(), s.as_rotvec())


@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-7, 1e-5, 1e-3])
def test_get_rot_vec_near_identity_value_and_derivative(angle):
    q = var("q")
    axis = unit(rng(14).normal(size=3))
    e = ex.getRotVec(ex.rot(axis, q))
    close(e.value({"q": angle}), axis * angle, 1e-12)
    close(jacobian(e, [q], {"q": angle})[:, 0], axis, 1e-9)
    close(derivative(e, q).value({"q": angle}), axis, 1e-9)


def test_get_rot_vec_of_rot_z_has_unit_z_derivative_at_zero():
    q = var("q")
    close(jacobian(ex.getRotVec(ex.rot_z(q)), [q], {"q": 0.0})[:, 0], [0.0, 0.0, 1.0], 1e-12)


@pytest.mark.parametrize("axis", [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [-1, 2, 3], [0.3, -0.2, -0.9]])
def test_get_rot_vec_near_half_turn(axis):
    axis = unit(axis)
    for delta in (1e-9, 1e-7, 1e-5):
        close(ex.getRotVec(ex.constant(rodrigues(axis, math.pi - delta))).value(), axis * (math.pi - delta), 1e-8)
    at_pi = ex.getRotVec(ex.constant(rodrigues(axis, math.pi))).value()
    close(np.linalg.norm(at_pi), math.pi, 1e-12)
    close(SciRot.from_rotvec(at_pi).as_matrix(), rodrigues(axis, math.pi), 1e-12)


@pytest.mark.parametrize("delta, tol", [(1e-9, 1e-9), (1e-7, 1e-9), (1e-5, 1e-5)])
def test_get_rot_vec_derivative_near_half_turn(delta, tol):
    q = var("q")
    axis = unit([-1.0, 2.0, 3.0])
    close(jacobian(ex.getRotVec(ex.rot(axis, q)), [q], {"q": math.pi - delta})[:, 0], axis, tol)


def test_rot_vec_with_axis_expression_matches_finite_differences():
    a, b = var("a"), var("b")
    e = ex.rotVec(ex.vector(1.0, a, b * b), a * b)

    def rot_np(x):
        return rodrigues([1.0, x[0], x[1] ** 2], x[0] * x[1])

    for x in rng(26).uniform(0.3, 1.5, size=(3, 2)):
        values = {"a": x[0], "b": x[1]}
        close(e.value(values), rot_np(x))
        close(jacobian(e, [a, b], values), fd_angular(rot_np, x), 1e-6)


def test_rot_vec_about_a_zero_axis_is_the_identity_with_finite_derivatives():
    # crospi's relative motion with no rotation: rotVec(normalize(getRotVec(identity)), progress)
    a = var("a")
    e = ex.rotVec(ex.vector(0.0, 0.0, 0.0), a)
    close(e.value({"a": 0.3}), np.eye(3))
    close(jacobian(e, [a], {"a": 0.3}), np.zeros((3, 1)))
    close(ex.rotVec(ex.vector(0.0, 0.0, 2.0), a).value({"a": 0.3}), rodrigues([0.0, 0.0, 1.0], 0.3))


def test_get_rot_vec_jacobian_matches_finite_differences():
    q = var("q")
    axis = unit([0.2, -0.5, 0.7])
    e = ex.getRotVec(ex.rot(axis, q) * ex.rot_x(2 * q))
    for x in (0.3, 1.1, -0.8):
        expected = fd(lambda v: SciRot.from_matrix(rodrigues(axis, v[0]) @ rot_x_np(2 * v[0])).as_rotvec(), [x])
        close(jacobian(e, [q], {"q": x}), expected, 1e-6)


# --- getRPY ------------------------------------------------------------------------------------


def test_get_rpy_matches_closed_form():
    for r, p, y in rng(15).uniform([-3, -1.5, -3], [3, 1.5, 3], size=(8, 3)):
        m = rot_z_np(y) @ rot_y_np(p) @ rot_x_np(r)
        got = [d.value() for d in ex.getRPY(ex.constant(m))]
        close(got, [r, p, y])
        close([d.value() for d in ex.constant(m).GetRPY()], [r, p, y])


@pytest.mark.parametrize("pitch", [math.pi / 2, -math.pi / 2])
def test_get_rpy_in_gimbal_lock_sets_roll_zero(pitch):
    m = rot_z_np(0.7) @ rot_y_np(pitch) @ rot_x_np(0.4)
    roll, p, yaw = (d.value() for d in ex.getRPY(ex.constant(m)))
    assert roll == 0.0
    close(p, pitch)
    close(yaw, 0.7 - 0.4 if pitch > 0 else 0.7 + 0.4)
    close(rot_z_np(yaw) @ rot_y_np(p) @ rot_x_np(roll), m)


# --- quaternions ---------------------------------------------------------------------------------


def test_to_quat_matches_scipy_and_round_trips():
    for seed in range(6):
        s = SciRot.random(random_state=200 + seed)
        x, y, z, w = s.as_quat()
        expected = np.array([w, x, y, z]) * (1 if w >= 0 else -1)
        q = ex.toQuat(ex.constant(s.as_matrix()))
        assert isinstance(q, Quaternion)
        close(q.value(), expected)
        close(ex.scalar(q).value(), expected[0])
        close(ex.vec(q).value(), expected[1:])
        close(ex.toRot(q).value(), s.as_matrix())
        close(ex.constant(s.as_matrix()).GetQuaternion().value(), expected)


def test_to_quat_of_identity_and_half_turn():
    close(ex.toQuat(Rotation.Identity()).value(), [1, 0, 0, 0])
    q = ex.toQuat(ex.rot_y(math.pi)).value()
    close(np.abs(q), [0, 0, 1, 0], 1e-12)


def test_quaternion_helpers_and_hamilton_product():
    g = rng(16)
    a, b = SciRot.random(random_state=17), SciRot.random(random_state=18)

    def wxyz(s):
        x, y, z, w = s.as_quat()
        return ex.quaternion(w, ex.constant([x, y, z]))

    close(ex.toRot(wxyz(a) * wxyz(b)).value(), (a * b).as_matrix())
    close(ex.toRot(ex.inv(wxyz(a))).value(), a.inv().as_matrix())
    w, v = g.normal(), g.normal(size=3)
    q = ex.quaternion(w, ex.constant(v))
    close(ex.scalar(q).value(), w)
    close(ex.vec(q).value(), v)
    close((q + q - 0.5 * q).value(), 1.5 * np.r_[w, v])


def test_to_quat_jacobian_matches_finite_differences():
    q = var("q")
    axis = unit([1.0, -2.0, 0.5])
    e = ex.toQuat(ex.rot(axis, q))

    def oracle(v):
        x, y, z, w = SciRot.from_rotvec(axis * v[0]).as_quat()
        return np.array([w, x, y, z])

    for x in (0.0, 0.4, 2.0):
        close(jacobian(e, [q], {"q": x}), fd(oracle, [x]), 1e-6)


# --- Frame ---------------------------------------------------------------------------------------


def test_frame_operations_match_homogeneous_matrices():
    g = rng(19)
    ra, rb, pa, pb, v = random_rotation(g), random_rotation(g), g.normal(size=3), g.normal(size=3), g.normal(size=3)
    ta, tb = homogeneous(ra, pa), homogeneous(rb, pb)
    fa, fb = ex.frame(ex.constant(ra), ex.constant(pa)), Frame(ex.constant(rb), ex.constant(pb))
    close(fa.value(), ta)
    close(ex.constant(ta).value(), ta)
    close((fa * fb).value(), ta @ tb)
    close((fa * ex.constant(v)).value(), (ta @ np.r_[v, 1])[:3])
    close(ex.inv(fa).value(), np.linalg.inv(ta))
    close(fa.Inverse().value(), np.linalg.inv(ta))
    close(ex.origin(fa).value(), pa)
    close(ex.rotation(fa).value(), ra)
    close(fa.Origin().value(), pa)
    close(fa.Rotation().value(), ra)
    close(ex.frame(ex.constant(ra)).value(), homogeneous(ra, np.zeros(3)))
    close(ex.frame(ex.constant(pa)).value(), homogeneous(np.eye(3), pa))
    close(Frame.Identity().value(), np.eye(4))


# --- Twist and Wrench ----------------------------------------------------------------------------


def test_twist_and_wrench_arithmetic():
    g = rng(20)
    v, w, s = g.normal(size=3), g.normal(size=3), g.normal()
    t = ex.twist(ex.constant(v), ex.constant(w))
    close(t.value(), np.r_[v, w])
    close(ex.transvel(t).value(), v)
    close(ex.rotvel(t).value(), w)
    close((t + t).value(), 2 * np.r_[v, w])
    close((t - 2 * t).value(), -np.r_[v, w])
    close((-t).value(), -np.r_[v, w])
    close((t * s).value(), s * np.r_[v, w])
    wr = Wrench(ex.constant(v), ex.constant(w))
    close(ex.force(wr).value(), v)
    close(ex.torque(wr).value(), w)
    close((s * wr - wr).value(), (s - 1) * np.r_[v, w])
    close(Twist.Zero().value(), np.zeros(6))
    close(Wrench.Zero().value(), np.zeros(6))
    close(Vector.Zero().value(), np.zeros(3))


def test_ref_point_follows_kdl():
    g = rng(21)
    a, b, p = g.normal(size=3), g.normal(size=3), g.normal(size=3)
    t = ex.ref_point(Twist(ex.constant(a), ex.constant(b)), ex.constant(p))
    close(t.value(), np.r_[a + np.cross(b, p), b])
    w = ex.ref_point(ex.wrench(ex.constant(a), ex.constant(b)), ex.constant(p))
    close(w.value(), np.r_[a, b + np.cross(a, p)])


def test_rotation_and_frame_transform_twist_and_wrench():
    g = rng(22)
    r, p, a, b = random_rotation(g), g.normal(size=3), g.normal(size=3), g.normal(size=3)
    rot, pos = ex.constant(r), ex.constant(p)
    f = ex.frame(rot, pos)
    t = ex.twist(ex.constant(a), ex.constant(b))
    w = ex.wrench(ex.constant(a), ex.constant(b))
    close((rot * t).value(), np.r_[r @ a, r @ b])
    close((rot * w).value(), np.r_[r @ a, r @ b])
    close((f * t).value(), np.r_[r @ a + np.cross(p, r @ b), r @ b])
    close((f * w).value(), np.r_[r @ a, r @ b + np.cross(p, r @ a)])


# --- Jacobians -----------------------------------------------------------------------------------


def test_double_and_vector_jacobians_match_finite_differences():
    a, b = var("a"), var("b")
    scalar_expr = ex.sin(a) * ex.exp(b) + ex.atan2(b, a) + ex.sqr(a - b)
    vector_expr = ex.cross(ex.vector(a, b, a * b), ex.vector(ex.cos(b), 1.0, a)) * ex.norm(ex.vector(a, b, 1.0))

    def scalar_np(x):
        return np.sin(x[0]) * np.exp(x[1]) + np.arctan2(x[1], x[0]) + (x[0] - x[1]) ** 2

    def vector_np(x):
        return np.cross([x[0], x[1], x[0] * x[1]], [np.cos(x[1]), 1.0, x[0]]) * np.linalg.norm([x[0], x[1], 1.0])

    for x in rng(23).uniform(0.2, 2.0, size=(4, 2)):
        values = {"a": x[0], "b": x[1]}
        close(jacobian(scalar_expr, [a, b], values), fd(scalar_np, x), 1e-6)
        close(jacobian(vector_expr, [a, b], values), fd(vector_np, x), 1e-6)


def test_rotation_derivative_is_angular_velocity():
    a, b = var("a"), var("b")
    axis = unit([0.3, 0.9, -0.4])
    e = ex.rot_x(a) * ex.rot(axis, a * b) * ex.rot_z(ex.sin(b))

    def rot_np(x):
        return rot_x_np(x[0]) @ rodrigues(axis, x[0] * x[1]) @ rot_z_np(np.sin(x[1]))

    for x in rng(24).uniform(-1.5, 1.5, size=(4, 2)):
        values = {"a": x[0], "b": x[1]}
        jac = jacobian(e, [a, b], values)
        close(jac, fd_angular(rot_np, x), 1e-6)
        close(derivative(e, a).value(values), jac[:, 0])
        close(derivative(e, b).value(values), jac[:, 1])


def test_frame_derivative_is_velocity_and_angular_velocity():
    a, b = var("a"), var("b")
    e = ex.frame(ex.rot_y(a) * ex.rot_x(b * b), ex.vector(a * b, ex.cos(a), 2.0)) * ex.frame(
        ex.rot_z(b), ex.vector(0.1, a, 0.3)
    )

    def frame_np(x):
        t1 = homogeneous(rot_y_np(x[0]) @ rot_x_np(x[1] ** 2), [x[0] * x[1], np.cos(x[0]), 2.0])
        return t1 @ homogeneous(rot_z_np(x[1]), [0.1, x[0], 0.3])

    for x in rng(25).uniform(-1.5, 1.5, size=(4, 2)):
        values = {"a": x[0], "b": x[1]}
        jac = jacobian(e, [a, b], values)
        close(jac[:3], fd(lambda v: frame_np(v)[:3, 3], x), 1e-6)
        close(jac[3:], fd_angular(lambda v: frame_np(v)[:3, :3], x), 1e-6)
        close(derivative(e, a).value(values), jac[:, 0])
        close(derivative(e, b).value(values), jac[:, 1])


def test_twist_jacobian_is_elementwise():
    a = var("a")
    f = ex.frame(ex.rot_z(a), ex.vector(a, 0.0, 1.0))
    e = f * ex.twist(ex.vector(1.0, a, 0.0), ex.vector(0.0, 0.0, a))

    def oracle(x):
        r, p = rot_z_np(x[0]), np.array([x[0], 0.0, 1.0])
        rot = r @ [0.0, 0.0, x[0]]
        return np.r_[r @ [1.0, x[0], 0.0] + np.cross(p, rot), rot]

    close(jacobian(e, [a], {"a": 0.6}), fd(oracle, [0.6]), 1e-6)
    close(derivative(e, a).value({"a": 0.6}), fd(oracle, [0.6])[:, 0], 1e-6)


def test_derivative_of_double_equals_jacobian_column():
    a, b = var("a"), var("b")
    e = ex.log(a) * b + ex.tan(a * b)
    values = {"a": 1.3, "b": 0.4}
    jac = jacobian(e, [a, b], values)
    close([derivative(e, a).value(values), derivative(e, b).value(values)], jac[0])


def test_jacobian_of_unused_variable_is_zero():
    a, b = var("a"), var("b")
    close(jacobian(ex.rot_x(a), [a, b], {"a": 0.2, "b": 1.0})[:, 1], np.zeros(3))


# --- make_constant and initial_value -------------------------------------------------------------


def test_make_constant_keeps_value_and_drops_derivatives():
    a, b = var("a"), var("b")
    d = ex.make_constant(ex.sin(a) * b)
    values = {"a": 0.7, "b": 1.9}
    close(d.value(values), np.sin(0.7) * 1.9)
    close(jacobian(d, [a, b], values), np.zeros((1, 2)))
    r = ex.make_constant(ex.rot_x(a))
    close(r.value(values), rot_x_np(0.7))
    close(jacobian(r, [a], values), np.zeros((3, 1)))
    f = ex.make_constant(ex.frame(ex.rot_z(a), ex.vector(a, b, 0.0)))
    close(jacobian(f, [a, b], values), np.zeros((6, 2)))


def test_make_constant_and_initial_value_of_structurally_sparse_expressions():
    q, t = var("q"), var("time")
    for e in (ex.rot_x(q), ex.rot_z(0.3), Frame.Identity(), ex.frame(ex.rot_y(q)), Rotation.Identity()):
        for wrapped in (ex.make_constant(e), ex.initial_value(t, e)):
            close(wrapped.value({"q": 0.4}), e.value({"q": 0.4}))
            rows = 3 if isinstance(e, Rotation) else 6
            close(jacobian(wrapped, [q], {"q": 0.4}), np.zeros((rows, 1)))


def test_make_constant_times_variable_has_derivative_of_variable():
    q = var("q")
    e = ex.make_constant(q) * q
    for x in (0.5, -2.0):
        close(e.value({"q": x}), x * x)
        close(jacobian(e, [q], {"q": x}), [[x]])
        close(derivative(e, q).value({"q": x}), x)


def test_nested_make_constant():
    q = var("q")
    e = ex.make_constant(ex.make_constant(q) * q) * q
    close(e.value({"q": 2.0}), 8.0)
    close(jacobian(e, [q], {"q": 2.0}), [[4.0]])


def test_initial_value_is_definition_value_without_derivative():
    t, q = var("time"), var("q")
    e = ex.initial_value(t, ex.vector(q, 2 * q, ex.sin(q)))
    values = {"q": 0.3, "time": 0.0}
    close(e.value(values), [0.3, 0.6, np.sin(0.3)])
    close(jacobian(e, [q], values), np.zeros((3, 1)))
    close(ex.initial_value(t, 4.0).value(), 4.0)


# --- conditional, near_zero ----------------------------------------------------------------------


def test_conditional_for_several_types():
    a, q = var("a"), var("q")
    branches = [
        (q, 2 * q, lambda x: x, lambda x: 2 * x),
        (ex.vector(q, 0, 1), ex.vector(0, q, 1), lambda x: [x, 0, 1], lambda x: [0, x, 1]),
        (ex.rot_x(q), ex.rot_y(q), rot_x_np, rot_y_np),
        (ex.frame(ex.vector(q, 0, 0)), Frame.Identity(), lambda x: homogeneous(np.eye(3), [x, 0, 0]), lambda x: np.eye(4)),
        (ex.twist(ex.vector(q, 0, 0), Vector.Zero()), Twist.Zero(), lambda x: [x, 0, 0, 0, 0, 0], lambda x: np.zeros(6)),
    ]
    for b, c, b_np, c_np in branches:
        e = ex.conditional(a, b, c)
        close(e.value({"a": 0.5, "q": 0.3}), b_np(0.3))
        close(e.value({"a": 0.0, "q": 0.3}), b_np(0.3))
        close(e.value({"a": -0.5, "q": 0.3}), c_np(0.3))
    close(ex.conditional(a, 1.0, 2.0).value({"a": -1.0}), 2.0)


def test_conditional_derivative_follows_selected_branch():
    a, q = var("a"), var("q")
    e = ex.conditional(a, ex.sqr(q), 3 * q)
    close(jacobian(e, [q], {"a": 1.0, "q": 2.0}), [[4.0]])
    close(jacobian(e, [q], {"a": -1.0, "q": 2.0}), [[3.0]])


def test_near_zero_for_several_types():
    a, q = var("a"), var("q")
    for b, c, b_np, c_np in [
        (q, -q, lambda x: x, lambda x: -x),
        (ex.vector(q, 1, 1), ex.vector(1, 1, q), lambda x: [x, 1, 1], lambda x: [1, 1, x]),
        (ex.rot_z(q), Rotation.Identity(), rot_z_np, lambda x: np.eye(3)),
    ]:
        e = ex.near_zero(a, 1e-3, b, c)
        for av in (0.0, 1e-3, -5e-4):
            close(e.value({"a": av, "q": 0.4}), b_np(0.4))
        for av in (2e-3, -1.0):
            close(e.value({"a": av, "q": 0.4}), c_np(0.4))


# --- dependencies, repr, is_constant -------------------------------------------------------------


def test_dependencies_list_exactly_the_used_variables():
    a, b, c = var("a"), var("b"), var("c")
    assert ex.rot_x(a).dependencies() == {"a"}
    assert ex.frame(ex.rot_x(a), ex.vector(b, 0, 0)).dependencies() == {"a", "b"}
    assert (ex.make_constant(a * b) * c).dependencies() == {"a", "b", "c"}
    assert ex.make_constant(ex.vector(a, 1, 2)).dependencies() == {"a"}
    assert ex.initial_value(c, ex.sin(b)).dependencies() == {"b"}
    assert ex.getDependencies(ex.conditional(c, a, 1.0)) == ["a", "c"]
    assert ex.constant(3.0).dependencies() == set()
    assert (a - a + 1).dependencies() <= {"a"}


def test_repr_shows_value_or_variables():
    assert repr(Double(3.0)) == "Double(3.0)"
    assert repr(Vector(1, 2, 3)) == "Vector([1., 2., 3.])"
    assert repr(var("q") * var("p")) == "<Double expression of p, q>"
    assert repr(ex.rot_x(var("q"))) == "<Rotation expression of q>"
    assert repr(ex.make_constant(var("q"))) == "<Double expression of q>"
    assert repr(Frame.Identity()).startswith("Frame(")


def test_is_constant():
    q = var("q")
    assert ex.constant(2.0).is_constant()
    assert ex.is_constant(ex.rot_x(0.3) * ex.rot_y(0.2))
    assert Frame.Identity().is_constant()
    assert not ex.is_constant(q)
    assert not ex.rot_x(q).is_constant()
    assert not ex.make_constant(q).is_constant()


def test_cached_is_identity():
    q = var("q")
    e = ex.sin(q)
    assert ex.cached(e) is e
    assert ex.cached("name", e) is e


def test_constant_builds_each_type():
    assert isinstance(ex.constant(1), Double)
    assert isinstance(ex.constant([1, 2, 3]), Vector)
    assert isinstance(ex.constant(np.eye(3)), Rotation)
    assert isinstance(ex.constant(np.eye(4)), Frame)
    e = ex.rot_x(0.2)
    assert ex.constant(e) is e


# --- type errors -----------------------------------------------------------------------------------


def raises_naming(fn, *words):
    with pytest.raises(ExpressionTypeError) as info:
        fn()
    for word in words:
        assert word in str(info.value), (word, str(info.value))


def test_vector_plus_frame_is_a_type_error():
    raises_naming(lambda: ex.vector(var("q"), 0, 0) + Frame.Identity(), "Vector", "Frame")


def test_rotation_times_double_is_a_type_error():
    raises_naming(lambda: ex.rot_x(var("q")) * var("q"), "Rotation", "Double")
    raises_naming(lambda: ex.rot_x(0.1) * 2.0, "Rotation", "number")


def test_dot_of_vector_and_frame_is_a_type_error():
    raises_naming(lambda: ex.dot(Vector(1, 2, 3), Frame.Identity()), "Vector", "Frame")


def test_vector_with_frame_component_is_a_type_error():
    raises_naming(lambda: ex.vector(1.0, Frame.Identity(), 2.0), "Double", "Frame")


def test_frame_with_three_arguments_is_a_type_error():
    raises_naming(lambda: ex.frame(Rotation.Identity(), Vector.Zero(), Vector.Zero()), "3", "Rotation", "Vector")


def test_constant_of_variable_expression_is_a_type_error():
    raises_naming(lambda: ex.constant(ex.vector(var("q"), 0, 0)), "Vector", "q")


def test_other_type_errors_name_the_types():
    raises_naming(lambda: -Rotation.Identity(), "Rotation")
    raises_naming(lambda: ex.conditional(1.0, Vector.Zero(), Frame.Identity()), "Vector", "Frame")
    raises_naming(lambda: Frame(var("q")), "Double")
    raises_naming(lambda: ex.ref_point(Vector.Zero(), Vector.Zero()), "Vector")
    raises_naming(lambda: ex.inv(Vector.Zero()), "Vector")
    raises_naming(lambda: ex.rot_x(Vector.Zero()), "Vector")


def test_truth_value_of_expression_raises():
    q = var("q")
    with pytest.raises(ExpressionTypeError):
        if q:
            pass
    with pytest.raises(ExpressionTypeError):
        bool(Vector.Zero())
