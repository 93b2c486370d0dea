"""Tests of the geometric library against independent numpy/scipy oracles at seeded random inputs."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation as SciRotation

import etasl.expr as ex
from etasl import geometric as geo
from etasl.errors import ExpressionTypeError, SpecError

TOL = 1e-9
ORACLE_TOL = 1e-7  # the bounded minimiser's accuracy on the distance
SEGMENT_NAMES = ("a1", "a2", "b1", "b2")


# --- helpers ------------------------------------------------------------------------------------


def variable(name: str) -> ex.Double:
    return ex.Double(ca.SX.sym(name))


def vector_variable(name: str) -> ex.Vector:
    return ex.vector(*(variable(f"{name}_{axis}") for axis in "xyz"))


def bind(**points: np.ndarray) -> dict[str, float]:
    """Values for the variables of vector_variable(name) for each named point."""
    return {f"{name}_{axis}": float(value[i]) for name, value in points.items() for i, axis in enumerate("xyz")}


def random_frame(rng: np.random.Generator) -> np.ndarray:
    """A random 4x4 homogeneous transform."""
    pose = np.eye(4)
    pose[:3, :3] = SciRotation.random(random_state=rng).as_matrix()
    pose[:3, 3] = rng.normal(size=3)
    return pose


def unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def numpy_angle(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.arccos(np.clip(unit(a) @ unit(b), -1.0, 1.0)))


@pytest.fixture(scope="module")
def segments():
    """distance_segment_segment on four variable points, built once: (dist, p1, p2)."""
    return geo.distance_segment_segment(*(vector_variable(name) for name in SEGMENT_NAMES))


def segment_segment(segments, a1, a2, b1, b2) -> tuple[float, np.ndarray, np.ndarray]:
    values = bind(a1=a1, a2=a2, b1=b1, b2=b2)
    dist, p1, p2 = segments
    return dist.value(values), p1.value(values), p2.value(values)


def oracle_segment_distance(a1, a2, b1, b2, samples: int = 201) -> tuple[float, float]:
    """(minimum over a dense grid of both segments, that minimum refined by a bounded minimiser)."""
    grid = np.linspace(0.0, 1.0, samples)
    on_a = a1 + grid[:, None] * (a2 - a1)
    on_b = b1 + grid[:, None] * (b2 - b1)
    distances = np.linalg.norm(on_a[:, None, :] - on_b[None, :, :], axis=2)
    i, j = np.unravel_index(distances.argmin(), distances.shape)

    def squared(x: np.ndarray) -> tuple[float, np.ndarray]:
        gap = a1 + x[0] * (a2 - a1) - b1 - x[1] * (b2 - b1)
        return gap @ gap, np.array([2 * gap @ (a2 - a1), -2 * gap @ (b2 - b1)])

    result = minimize(squared, [grid[i], grid[j]], jac=True, bounds=[(0, 1), (0, 1)], method="L-BFGS-B",
                      options={"ftol": 1e-16, "gtol": 1e-12})
    return float(distances.min()), math.sqrt(max(min(result.fun, distances.min() ** 2), 0.0))


def assert_on_segment(point: np.ndarray, start: np.ndarray, end: np.ndarray) -> None:
    direction = end - start
    length2 = direction @ direction
    fraction = 0.0 if length2 == 0.0 else (point - start) @ direction / length2
    assert -TOL <= fraction <= 1 + TOL
    np.testing.assert_allclose(point, start + fraction * direction, atol=1e-9)


def check_segment_case(segments, a1, a2, b1, b2) -> float:
    dist, p1, p2 = segment_segment(segments, a1, a2, b1, b2)
    grid_minimum, oracle = oracle_segment_distance(a1, a2, b1, b2)
    assert_on_segment(p1, a1, a2)
    assert_on_segment(p2, b1, b2)
    assert dist == pytest.approx(np.linalg.norm(p1 - p2), abs=TOL)
    assert dist <= grid_minimum + TOL  # never worse than any sampled pair
    assert dist == pytest.approx(oracle, abs=ORACLE_TOL)
    return dist


# --- elementary joints --------------------------------------------------------------------------


def elementary_rotation(axis: int, angle: float) -> np.ndarray:
    return SciRotation.from_rotvec(angle * np.eye(3)[axis]).as_matrix()


@pytest.mark.parametrize("axis", range(3))
def test_translate_is_a_pure_translation(axis):
    fn = (geo.translate_x, geo.translate_y, geo.translate_z)[axis]
    q = variable("q")
    expected = np.eye(4)
    expected[axis, 3] = 0.7
    np.testing.assert_allclose(fn(q).value({"q": 0.7}), expected, atol=TOL)
    np.testing.assert_allclose(fn(0.7).value(), expected, atol=TOL)


@pytest.mark.parametrize("axis", range(3))
def test_rotate_is_a_pure_rotation(axis):
    fn = (geo.rotate_x, geo.rotate_y, geo.rotate_z)[axis]
    q = variable("q")
    expected = np.eye(4)
    expected[:3, :3] = elementary_rotation(axis, 0.7)
    np.testing.assert_allclose(fn(q).value({"q": 0.7}), expected, atol=TOL)
    np.testing.assert_allclose(fn(ex.constant(0.7)).value(), expected, atol=TOL)


# --- angles -------------------------------------------------------------------------------------


def test_angles_between_vectors_match_arccos():
    rng = np.random.default_rng(1)
    a, b = vector_variable("a"), vector_variable("b")
    angle, line_angle = geo.angle_between_vectors(a, b), geo.angle_between_vectors2(a, b)
    for _ in range(25):
        va, vb = rng.normal(size=3), rng.normal(size=3) * rng.uniform(0.1, 5)
        expected = numpy_angle(va, vb)
        assert angle.value(bind(a=va, b=vb)) == pytest.approx(expected, abs=1e-9)
        assert line_angle.value(bind(a=va, b=vb)) == pytest.approx(min(expected, math.pi - expected), abs=1e-7)


@pytest.mark.parametrize("scale, expected", [(7.322015953741584, 0.0), (-7.322015953741584, math.pi)])
def test_angle_of_parallel_vectors_is_finite(scale, expected):
    # a.b / (|a||b|) rounds beyond +-1 for such vectors; the clamp keeps acos finite
    direction = np.array([-0.535669373161111, 0.36159505490948474, 1.3040000451301372])
    assert abs(direction @ (scale * direction)) / (np.linalg.norm(direction) ** 2 * abs(scale)) > 1.0
    a, b = ex.constant(direction), ex.constant(scale * direction)
    assert geo.angle_between_vectors(a, b).value() == pytest.approx(expected, abs=1e-7)
    assert geo.angle_between_vectors2(a, b).value() == pytest.approx(0.0, abs=1e-7)


def test_angle_plane_vector_and_plane_plane_match_arccos():
    rng = np.random.default_rng(2)
    for _ in range(10):
        pose1, pose2, direction = random_frame(rng), random_frame(rng), rng.normal(size=3)
        plane1, plane2 = ex.constant(pose1), ex.constant(pose2)
        value = geo.angle_plane_vector(plane1, ex.constant(direction)).value()
        assert value == pytest.approx(numpy_angle(pose1[:3, 2], direction), abs=1e-9)
        value = geo.angle_plane_plane(plane1, plane2).value()
        assert value == pytest.approx(numpy_angle(pose1[:3, 2], pose2[:3, 2]), abs=1e-9)


# --- point and line distances -------------------------------------------------------------------


def test_distance_point_point_and_line_point():
    rng = np.random.default_rng(3)
    for _ in range(10):
        pose, p1, p2 = random_frame(rng), rng.normal(size=3), rng.normal(size=3)
        assert geo.distance_point_point(ex.constant(p1), ex.constant(p2)).value() == pytest.approx(
            np.linalg.norm(p1 - p2), abs=TOL)
        expected = np.linalg.norm(np.cross(p1 - pose[:3, 3], pose[:3, 2]))
        assert geo.distance_line_point(ex.constant(pose), ex.constant(p1)).value() == pytest.approx(expected, abs=TOL)


def test_distance_line_line_matches_the_classic_formula():
    rng = np.random.default_rng(4)
    for _ in range(10):
        pose1, pose2 = random_frame(rng), random_frame(rng)
        normal = np.cross(pose1[:3, 2], pose2[:3, 2])
        expected = abs((pose2[:3, 3] - pose1[:3, 3]) @ normal) / np.linalg.norm(normal)
        value = geo.distance_line_line(ex.constant(pose1), ex.constant(pose2)).value()
        assert value == pytest.approx(expected, abs=TOL)


@pytest.mark.parametrize("flip", [False, True])
def test_distance_line_line_of_parallel_lines(flip):
    rng = np.random.default_rng(5)
    pose1, pose2 = random_frame(rng), random_frame(rng)
    pose2[:3, :3] = pose1[:3, :3] @ (np.diag([1.0, -1.0, -1.0]) if flip else np.eye(3))
    expected = np.linalg.norm(np.cross(pose2[:3, 3] - pose1[:3, 3], pose1[:3, 2]))
    value = geo.distance_line_line(ex.constant(pose1), ex.constant(pose2)).value()
    assert np.isfinite(value) and value == pytest.approx(expected, abs=TOL)


# --- segment-point ------------------------------------------------------------------------------


def test_distance_segment_point_matches_the_clamped_projection():
    rng = np.random.default_rng(6)
    a1, a2, p = vector_variable("a1"), vector_variable("a2"), vector_variable("p")
    dist, closest = geo.distance_segment_point(a1, a2, p)
    for _ in range(25):
        va1, va2, vp = rng.normal(size=3), rng.normal(size=3), 2 * rng.normal(size=3)
        fraction = np.clip((vp - va1) @ (va2 - va1) / ((va2 - va1) @ (va2 - va1)), 0.0, 1.0)
        expected = va1 + fraction * (va2 - va1)
        values = bind(a1=va1, a2=va2, p=vp)
        np.testing.assert_allclose(closest.value(values), expected, atol=1e-7)
        assert dist.value(values) == pytest.approx(np.linalg.norm(expected - vp), abs=1e-7)


def test_distance_segment_point_of_a_zero_length_segment():
    a, p = np.array([0.3, -0.2, 0.5]), np.array([1.0, 1.0, 1.0])
    dist, closest = geo.distance_segment_point(ex.constant(a), ex.constant(a), ex.constant(p))
    np.testing.assert_allclose(closest.value(), a, atol=TOL)
    assert dist.value() == pytest.approx(np.linalg.norm(p - a), abs=TOL)


# --- segment-segment ----------------------------------------------------------------------------


def test_segment_segment_at_random_segments(segments):
    rng = np.random.default_rng(7)
    for _ in range(40):
        check_segment_case(segments, *(rng.normal(size=3) for _ in range(4)))


def test_segment_segment_at_short_segments(segments):
    rng = np.random.default_rng(8)
    for _ in range(10):
        check_segment_case(segments, *(1e-4 * rng.normal(size=3) for _ in range(4)))


@pytest.mark.parametrize("scale", [1.0, -0.5, 2.0, 1.0 + 1e-9])
@pytest.mark.parametrize("shift", [-3.0, -0.5, 0.0, 0.4, 1.0, 2.5])
def test_segment_segment_of_parallel_segments(segments, scale, shift):
    # b = a shifted along the common direction (overlapping or apart) and sideways
    rng = np.random.default_rng(9)
    a1, direction, sideways = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
    a2 = a1 + direction
    b1 = a1 + shift * direction + 0.3 * sideways
    check_segment_case(segments, a1, a2, b1, b1 + scale * direction)


def test_segment_segment_of_collinear_segments(segments):
    a1, direction = np.array([0.1, 0.2, 0.3]), np.array([1.0, -1.0, 0.5])
    assert check_segment_case(segments, a1, a1 + direction, a1 + 1.5 * direction, a1 + 3 * direction) == (
        pytest.approx(0.5 * np.linalg.norm(direction)))
    assert check_segment_case(segments, a1, a1 + direction, a1 + 0.5 * direction, a1 + 3 * direction) == (
        pytest.approx(0.0, abs=TOL))


def test_segment_segment_of_nearly_parallel_segments(segments):
    rng = np.random.default_rng(10)
    for angle in (1e-3, 1e-6, 1e-8):
        a1, a2 = rng.normal(size=3), rng.normal(size=3)
        turn = SciRotation.from_rotvec(angle * unit(np.cross(a2 - a1, rng.normal(size=3)))).as_matrix()
        b1 = a1 + 0.2 * rng.normal(size=3)
        check_segment_case(segments, a1, a2, b1, b1 + turn @ (a2 - a1))


def test_segment_segment_of_crossing_segments(segments):
    rng = np.random.default_rng(11)
    for _ in range(10):
        crossing, u, v = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
        s, t = rng.uniform(0.1, 0.9, size=2)
        dist = check_segment_case(segments, crossing - s * u, crossing + (1 - s) * u,
                                  crossing - t * v, crossing + (1 - t) * v)
        assert dist == pytest.approx(0.0, abs=TOL)


def test_segment_segment_of_touching_segments(segments):
    rng = np.random.default_rng(12)
    a1, a2, other = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
    inner = a1 + 0.3 * (a2 - a1)
    assert check_segment_case(segments, a1, a2, inner, other) == pytest.approx(0.0, abs=TOL)  # T-junction
    assert check_segment_case(segments, a1, a2, a2, other) == pytest.approx(0.0, abs=TOL)  # shared end


@pytest.mark.parametrize("degenerate", ["a", "b", "both"])
def test_segment_segment_of_zero_length_segments(segments, degenerate):
    rng = np.random.default_rng(13)
    for _ in range(10):
        a1, a2, b1, b2 = (rng.normal(size=3) for _ in range(4))
        if degenerate in ("a", "both"):
            a2 = a1.copy()
        if degenerate in ("b", "both"):
            b2 = b1.copy()
        check_segment_case(segments, a1, a2, b1, b2)


def test_segment_segment_accepts_constants():
    dist, p1, p2 = geo.distance_segment_segment(ex.constant([0, 0, 0]), ex.constant([1, 0, 0]),
                                                ex.constant([0.5, -1, 1]), ex.constant([0.5, 1, 1]))
    assert dist.value() == pytest.approx(1.0)
    np.testing.assert_allclose(p1.value(), [0.5, 0, 0], atol=TOL)
    np.testing.assert_allclose(p2.value(), [0.5, 0, 1], atol=TOL)


def moving_segments(rng: np.random.Generator, q: ex.Double, clamp_b: bool):
    """Segments whose closest points are interior to A, and interior to B unless ``clamp_b``
    (then B starts beyond its closest point, so the closest point is B's end b1); all four
    ends move linearly with q in random directions."""
    closest_a, u, v = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
    gap = 0.5 * unit(np.cross(u, v))
    closest_b = closest_a + gap
    s, t = rng.uniform(0.3, 0.7, size=2)
    ends = [closest_a - s * u, closest_a + (1 - s) * u]
    ends += [closest_b + 0.2 * v, closest_b + 1.2 * v] if clamp_b else [closest_b - t * v, closest_b + (1 - t) * v]
    return [ex.constant(end) + q * ex.constant(rng.normal(size=3)) for end in ends]


def central_difference(e: ex.Expr, name: str, step: float = 1e-6) -> np.ndarray:
    return (np.asarray(e.value({name: step})) - np.asarray(e.value({name: -step}))) / (2 * step)


@pytest.mark.parametrize("clamp_b", [False, True])
def test_segment_segment_derivatives_match_finite_differences(clamp_b):
    rng = np.random.default_rng(14)
    q = variable("q")
    for _ in range(8):
        dist, p1, p2 = geo.distance_segment_segment(*moving_segments(rng, q, clamp_b))
        for e in (dist, p1, p2):
            analytic = ex.jacobian(e, [q], {"q": 0.0})[:, 0]
            np.testing.assert_allclose(analytic, np.atleast_1d(central_difference(e, "q")), atol=1e-6)


def test_segment_segment_derivative_is_finite_at_zero_distance():
    # crossing segments whose gap grows along (1, 2, 3) q: |gap| has a kink, not a NaN, at q = 0
    q = variable("q")
    shift = ex.constant([1.0, 2.0, 3.0]) * q
    dist, _, _ = geo.distance_segment_segment(ex.constant([-1, 0, 0]), ex.constant([1, 0, 0]),
                                              ex.constant([0, -1, 0]) + shift, ex.constant([0, 1, 0]) + shift)
    assert dist.value({"q": 0.0}) == 0.0
    assert np.all(np.isfinite(ex.jacobian(dist, [q], {"q": 0.0})))


# --- camera model -------------------------------------------------------------------------------


def test_camera_model_matches_the_pinhole_projection():
    rng = np.random.default_rng(15)
    cu, cv, alpha, f = 960.0, 640.0, 1.1, 1920 / 0.036 * 0.050
    for _ in range(10):
        pose = random_frame(rng)
        point = pose[:3, :3] @ np.array([*rng.uniform(-0.5, 0.5, size=2), rng.uniform(1, 3)]) + pose[:3, 3]
        u, v = geo.camera_model(cu, cv, alpha, f, ex.constant(pose), ex.constant(point))
        x, y, z = pose[:3, :3].T @ (point - pose[:3, 3])
        assert u.value() == pytest.approx(cu + f * alpha * x / z, rel=1e-12)
        assert v.value() == pytest.approx(cv + f * y / z, rel=1e-12)


def test_camera_model_puts_the_optical_axis_at_the_principal_point():
    u, v = geo.camera_model(960, 640, 1, 2666.666, ex.Frame.Identity(), ex.constant([0, 0, 2.0]))
    assert (u.value(), v.value()) == pytest.approx((960.0, 640.0))


# --- circular trajectory ------------------------------------------------------------------------


def test_trajectory_circular_radius_plane_and_unit_speed():
    rng = np.random.default_rng(16)
    pose, radius, s = random_frame(rng), 0.15, variable("s")
    position = geo.trajectory_circular(s, ex.constant(pose), radius)
    center, normal = pose[:3, 3], pose[:3, 2]
    for value in rng.uniform(-2, 2, size=10):
        offset = position.value({"s": value}) - center
        assert np.linalg.norm(offset) == pytest.approx(radius, abs=TOL)
        assert offset @ normal == pytest.approx(0.0, abs=TOL)
        assert np.linalg.norm(ex.jacobian(position, [s], {"s": value})) == pytest.approx(1.0, abs=TOL)


def test_trajectory_circular_starts_on_x_and_runs_counter_clockwise():
    rng = np.random.default_rng(17)
    pose, s = random_frame(rng), variable("s")
    position = geo.trajectory_circular(s, ex.constant(pose), 0.3)
    np.testing.assert_allclose(position.value({"s": 0.0}), pose[:3, 3] + 0.3 * pose[:3, 0], atol=TOL)
    np.testing.assert_allclose(ex.jacobian(position, [s], {"s": 0.0})[:, 0], pose[:3, 1], atol=TOL)


def test_trajectory_circular_of_the_demonstrator_left_circle():
    # leftplane and the path variable pvL = 0.2*time of the bimanual example
    time = variable("time")
    leftplane = ex.Frame(ex.Rotation.Identity(), ex.Vector(0.55, 0.08, 0.4))
    trajectory = geo.trajectory_circular(0.2 * time, leftplane, 0.15)
    period = 2 * math.pi * 0.15 / 0.2
    np.testing.assert_allclose(trajectory.value({"time": period}), [0.70, 0.08, 0.4], atol=TOL)
    np.testing.assert_allclose(trajectory.value({"time": period / 4}), [0.55, 0.23, 0.4], atol=TOL)
    assert np.linalg.norm(ex.jacobian(trajectory, [time], {"time": 1.3})) == pytest.approx(0.2, abs=TOL)


def test_trajectory_circular_rejects_a_non_positive_radius():
    with pytest.raises(SpecError):
        geo.trajectory_circular(variable("s"), ex.Frame.Identity(), 0.0)


# --- geometric3: point/direction variants -------------------------------------------------------


def test_geometric3_angles():
    rng = np.random.default_rng(18)
    for _ in range(10):
        wa, wb = rng.normal(size=3), rng.normal(size=3)
        a, b = ex.constant(wa), ex.constant(wb)
        assert geo.angle_line_line(a, b).value() == pytest.approx(numpy_angle(wa, wb), abs=1e-9)
        assert geo.angle_plane_plane3(a, b).value() == pytest.approx(numpy_angle(wa, wb), abs=1e-9)
        assert geo.angle_line_plane(a, b).value() == pytest.approx(-np.arcsin(unit(wa) @ unit(wb)), abs=1e-9)
    assert geo.angle_line_line(ex.constant([1, 0, 0]), ex.constant([2, 0, 0])).value() == 0.0


def test_geometric3_point_distances():
    rng = np.random.default_rng(19)
    for _ in range(10):
        p, q, w = rng.normal(size=3), rng.normal(size=3), 3 * rng.normal(size=3)
        args = [ex.constant(x) for x in (p, q, w)]
        expected_line = np.linalg.norm(np.cross(p - q, w)) / np.linalg.norm(w)
        assert geo.distance_point_line(*args).value() == pytest.approx(expected_line, abs=TOL)
        expected_plane = abs((p - q) @ w) / np.linalg.norm(w)
        assert geo.distance_point_plane(*args).value() == pytest.approx(expected_plane, abs=TOL)


def test_geometric3_distance_line_line():
    rng = np.random.default_rng(20)
    for _ in range(10):
        qa, wa, qb, wb = (rng.normal(size=4 * 3)).reshape(4, 3)
        normal = np.cross(wa, wb)
        expected = abs((qb - qa) @ normal) / np.linalg.norm(normal)
        value = geo.distance_line_line3(*(ex.constant(x) for x in (qa, wa, qb, wb))).value()
        assert value == pytest.approx(expected, abs=TOL)
        parallel = geo.distance_line_line3(*(ex.constant(x) for x in (qa, wa, qb, -2 * wa))).value()
        assert parallel == pytest.approx(np.linalg.norm(np.cross(qa - qb, wa)) / np.linalg.norm(wa), abs=TOL)


def test_geometric3_distance_line_plane_and_plane_plane():
    rng = np.random.default_rng(21)
    for _ in range(10):
        q_a, q_b, n = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
        in_plane = np.cross(n, rng.normal(size=3))
        expected = abs((q_a - q_b) @ unit(n))
        line_plane = geo.distance_line_plane(*(ex.constant(x) for x in (q_a, in_plane, q_b, n)))
        assert line_plane.value() == pytest.approx(expected, abs=TOL)
        crossing = geo.distance_line_plane(*(ex.constant(x) for x in (q_a, n + in_plane, q_b, n)))
        assert crossing.value() == 0.0
        plane_plane = geo.distance_plane_plane(*(ex.constant(x) for x in (q_a, -2 * n, q_b, n)))
        assert plane_plane.value() == pytest.approx(expected, abs=TOL)
        tilted = geo.distance_plane_plane(*(ex.constant(x) for x in (q_a, n + in_plane, q_b, n)))
        assert tilted.value() == 0.0


def test_geometric3_namespace_has_the_original_names():
    for name in geo.geometric3.FUNCTION_NAMES:
        assert callable(getattr(geo.geometric3, name))
    assert geo.geometric3.angle_plane_plane is geo.angle_plane_plane3
    assert geo.geometric3.distance_line_line is geo.distance_line_line3
    with pytest.raises(TypeError):
        geo.geometric3()


def test_function_names_are_all_defined():
    assert all(callable(getattr(geo, name)) for name in geo.FUNCTION_NAMES)


# --- types --------------------------------------------------------------------------------------


@pytest.mark.parametrize("call", [
    lambda: geo.translate_x("0.1"),
    lambda: geo.rotate_z(ex.Vector(1, 0, 0)),
    lambda: geo.angle_between_vectors(1.0, ex.Vector(1, 0, 0)),
    lambda: geo.angle_plane_vector(ex.Vector(0, 0, 1), ex.Vector(1, 0, 0)),
    lambda: geo.distance_line_point(ex.Vector(0, 0, 1), ex.Vector(1, 0, 0)),
    lambda: geo.distance_segment_segment(*[ex.Vector(0, 0, 0)] * 3, ex.Frame.Identity()),
    lambda: geo.distance_segment_point([0, 0, 0], ex.Vector(1, 0, 0), ex.Vector(0, 1, 0)),
    lambda: geo.camera_model(960, 640, 1, 2000, ex.Vector(0, 0, 1), ex.Vector(0, 0, 1)),
    lambda: geo.trajectory_circular(ex.Vector(0, 0, 1), ex.Frame.Identity(), 0.1),
    lambda: geo.distance_point_plane(ex.Vector(0, 0, 0), ex.Vector(0, 0, 0), 1.0),
])
def test_wrong_types_raise_expression_type_error(call):
    with pytest.raises(ExpressionTypeError):
        call()
