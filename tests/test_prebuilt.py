"""Prebuilt graphs (etasl.expr.prebuilt): a traced function inlined by a CasADi call gives the same
values and derivatives as the same function built from Python, and keeps its operands' auxiliary nodes."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import etasl.expr as ex
from etasl.expr import Double, Frame, Vector
from etasl.expr.evaluate import jacobian
from etasl.expr.prebuilt import prebuilt
from etasl.geometric import _segment_segment


def symbols(prefix: str, count: int) -> list[ca.SX]:
    return [ca.SX.sym(f"{prefix}{i}") for i in range(count)]


def numeric(e, names: list[ca.SX], values: np.ndarray) -> np.ndarray:
    return np.array(ca.Function("f", names, [ca.densify(ca.vec(e.sx))])(*values)).ravel()


def test_a_segment_distance_equals_its_python_body_in_value_and_derivative():
    q = symbols("q", 12)
    points = [Vector(ca.vertcat(*q[3 * i:3 * i + 3])) for i in range(4)]
    built = _segment_segment(*points)
    traced = _segment_segment.traced(*points)
    rng = np.random.default_rng(3)
    for _ in range(20):
        values = rng.normal(size=12)
        for a, b in zip(built, traced):
            np.testing.assert_allclose(numeric(a, q, values), numeric(b, q, values), rtol=1e-14, atol=1e-14)
        at = {s.name(): v for s, v in zip(q, values)}
        variables = [Double(s) for s in q]
        np.testing.assert_allclose(jacobian(built[0], variables, at), jacobian(traced[0], variables, at),
                                   rtol=1e-12, atol=1e-14)


def test_the_frame_products_equal_the_matrix_products_of_numpy():
    q = symbols("q", 2)
    f = ex.frame(ex.rot_x(Double(q[0])), ex.vector(Double(q[1]), 0.2, -0.1))
    g = ex.frame(ex.rot_z(Double(q[1])), ex.vector(0.3, Double(q[0]), 0.0))
    p = ex.vector(Double(q[0]), 1.0, 2.0)
    values = np.array([0.4, -1.1])
    homogeneous = lambda e: np.vstack([numeric(e, q, values).reshape(4, 3).T, [0, 0, 0, 1]])  # noqa: E731
    F, G = homogeneous(f), homogeneous(g)
    np.testing.assert_allclose(homogeneous(f * g), F @ G, atol=1e-15)
    np.testing.assert_allclose(homogeneous(ex.inv(f)), np.linalg.inv(F), atol=1e-15)
    np.testing.assert_allclose(numeric(f * p, q, values), (F @ np.r_[numeric(p, q, values), 1.0])[:3], atol=1e-15)


def test_auxiliary_nodes_of_the_operands_are_kept():
    t = ca.SX.sym("t")
    frozen = ex.make_constant(Double(t) * 2.0)  # an auxiliary node: no derivative through it
    f = Frame(ca.horzcat(ca.SX.eye(3), ca.vertcat(frozen.sx, 0, 0)), aux=frozen.aux)
    product = f * f
    assert product.aux == frozen.aux
    assert np.allclose(ex.origin(product).value({"t": 0.25}), [1.0, 0.0, 0.0])
    assert not jacobian(product, [Double(t)], {"t": 0.25}).any()  # the derivative stops at the node


def test_a_function_that_adds_auxiliary_nodes_cannot_be_prebuilt():
    @prebuilt(Double)
    def frozen(x: Double) -> Double:
        return ex.make_constant(x)

    with pytest.raises(TypeError, match="adds auxiliary nodes"):
        frozen(Double(ca.SX.sym("x")))
