"""The constraint generators of geometric3 (Coincident_*, Concentric, Perpendicular_*, Parallel_*, Tangent_*):
each adds the original's rows (names, targets, gains, weights, priorities), drives its geometric quantity
to the target on a free-floating body (checked with numpy geometry of the simulated joint values), and
refuses a wrong field by its name, with the spec file and line."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation as SciRotation

import etasl.expr as ex
from etasl import geometric_constraints as gc
from etasl.context import Context
from etasl.errors import SpecError
from etasl.lua import load_lua_files
from etasl.sim import simulate

START = {"x": 0.3, "y": -0.2, "z": 0.4, "a": 0.3, "b": 0.4, "c": -0.2}

#: A free-floating body: F = Trans(x, y, z) RotZ(a) RotY(b) RotX(c) (translations only when ROTATING is false).
BODY = """require("context")
require("geometric3")
local v = {}
for _, n in ipairs({"x", "y", "z", "a", "b", "c"}) do
    v[n] = Variable{ context = ctx, name = n, vartype = "robot", initial = START[n] }
end
local F = translate_x(v.x) * translate_y(v.y) * translate_z(v.z)
if ROTATING then F = F * rotate_z(v.a) * rotate_y(v.b) * rotate_x(v.c) end
local p = origin(F)
local ex_ = rotation(F) * Vector(1, 0, 0)
local ez = rotation(F) * Vector(0, 0, 1)
"""


def lua(tmp_path: Path, body: str, rotating: bool = True, start: dict | None = None, name: str = "task.lua") -> Context:
    values = ", ".join(f"{k} = {v!r}" for k, v in (start or START).items())
    header = f"START = {{ {values} }}\nROTATING = {'true' if rotating else 'false'}\n"
    path = tmp_path / name
    path.write_text(header + BODY + body + "\n")
    return load_lua_files([path])


# --- numpy geometry: the oracle ------------------------------------------------------------------------


def pose(q: dict[str, float], rotating: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """(rotation matrix, origin) of the body at joint values q."""
    R = SciRotation.from_euler("ZYX", [q["a"], q["b"], q["c"]]).as_matrix() if rotating else np.eye(3)
    return R, np.array([q["x"], q["y"], q["z"]])


def unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def point_line(p, q, w) -> float:
    d = np.asarray(p) - np.asarray(q)
    w = unit(w)
    return float(np.linalg.norm(d - w * (w @ d)))


def point_plane(p, q, n) -> float:
    return float(abs((np.asarray(p) - np.asarray(q)) @ unit(n)))


def line_line(q_a, w_a, q_b, w_b) -> float:
    n = np.cross(unit(w_a), unit(w_b))
    if np.linalg.norm(n) < 1e-9:
        return point_line(q_a, q_b, w_b)
    return float(abs((np.asarray(q_a) - np.asarray(q_b)) @ n) / np.linalg.norm(n))


def angle(a, b) -> float:
    return float(np.arccos(np.clip(unit(a) @ unit(b), -1.0, 1.0)))


def sine(a, b) -> float:
    return float(np.linalg.norm(np.cross(unit(a), unit(b))))


Z, X = np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0])
SQ = np.array([0.0, 1.0, 1.0]) / math.sqrt(2)
R_CYL, R_SPH = 0.1, 0.2
CENTER = np.array([0.5, 0.5, 0.5])


# One case per call form: (id, Lua call, rows [(name, numpy value of its expression, target, gain, weight,
# priority)], the measured errors of
# the body pose (R, p) that go to 0, translations only?, seconds simulated).
CASES = [
    ("Coincident_point_point",
     "Coincident_point_point{ context = ctx, point_a = F * Vector(0.1, 0, 0), point_b = Vector(0.5, 0.2, 0.1) }",
     [("coincident_point_point_1", lambda R, p: np.linalg.norm(p + R @ [0.1, 0, 0] - [0.5, 0.2, 0.1]), 0.0, 4.0, 1.0, 2)],
     lambda R, p: [np.linalg.norm(p + R @ [0.1, 0, 0] - [0.5, 0.2, 0.1])], True, 4.0),
    ("Coincident_point_line",
     "Coincident_point_line{ context = ctx, name = 'pl', K = 3, weight = 2, priority = 1, point_a = p, "
     "point_b = Vector(0.2, 0.1, 0), dir_b = Vector(0, 0, 1) }",
     [("pl", lambda R, p: point_line(p, [0.2, 0.1, 0], Z), 0.0, 3.0, 2.0, 1)],
     lambda R, p: [point_line(p, [0.2, 0.1, 0], Z)], True, 5.0),
    ("Coincident_line_point (point a, line b)",
     "Coincident_line_point{ context = ctx, point_a = p, point_b = Vector(0.2, 0.1, 0), dir_b = Vector(0, 0, 1) }",
     [("coincident_point_line_1", lambda R, p: point_line(p, [0.2, 0.1, 0], Z), 0.0, 4.0, 1.0, 2)],
     lambda R, p: [point_line(p, [0.2, 0.1, 0], Z)], True, 4.0),
    ("Coincident_line_point (line a, point b)",
     "Coincident_line_point{ context = ctx, point_a = p, dir_a = ez, point_b = Vector(0.5, 0.3, 0.2) }",
     [("coincident_point_line_1", lambda R, p: point_line([0.5, 0.3, 0.2], p, R @ Z), 0.0, 4.0, 1.0, 2)],
     lambda R, p: [point_line([0.5, 0.3, 0.2], p, R @ Z)], True, 4.0),
    ("Coincident_point_plane",
     "Coincident_point_plane{ context = ctx, point_a = p, point_b = Vector(0, 0, 0.1), dir_b = Vector(0, 0, 1) }",
     [("coincident_point_plane_1", lambda R, p: abs(p[2] - 0.1), 0.0, 4.0, 1.0, 2)],
     lambda R, p: [abs(p[2] - 0.1)], True, 4.0),
    ("Coincident_plane_point (plane a, point b)",
     "Coincident_plane_point{ context = ctx, point_a = p, dir_a = ez, point_b = Vector(0.5, 0.3, 0.9) }",
     [("coincident_point_plane_1", lambda R, p: point_plane([0.5, 0.3, 0.9], p, R @ Z), 0.0, 4.0, 1.0, 2)],
     lambda R, p: [point_plane([0.5, 0.3, 0.9], p, R @ Z)], True, 4.0),
    ("Coincident_line_line",
     "Coincident_line_line{ context = ctx, point_a = p, dir_a = ez, point_b = Vector(0.1, 0, 0), "
     "dir_b = Vector(0, 0, 1) }",
     [("coincident_line_line_1_angle_line_line", lambda R, p: angle(R @ Z, Z), 0.0, 6.0, 1.0, 2),
      ("coincident_line_line_1_distance_line_line", lambda R, p: line_line(p, R @ Z, [0.1, 0, 0], Z), 0.0, 4.0, 1.0, 2)],
     lambda R, p: [angle(R @ Z, Z), point_line(p, [0.1, 0, 0], Z)], True, 5.0),
    ("Concentric",
     "Concentric{ context = ctx, name = 'peg', K = 2, point_a = p, dir_a = ez, point_b = Vector(0.1, 0, 0), "
     "dir_b = Vector(0, 0, 1) }",
     [("peg_angle_line_line", lambda R, p: angle(R @ Z, Z), 0.0, 3.0, 1.0, 2),
      ("peg_distance_line_line", lambda R, p: line_line(p, R @ Z, [0.1, 0, 0], Z), 0.0, 2.0, 1.0, 2)],
     lambda R, p: [angle(R @ Z, Z), point_line(p, [0.1, 0, 0], Z)], True, 12.0),
    ("Coincident_line_plane",
     "Coincident_line_plane{ context = ctx, point_a = p, dir_a = ez, point_b = Vector(0.2, 0, 0), "
     "dir_b = Vector(1, 0, 0) }",
     [("coincident_line_plane_1_angle_line_plane", lambda R, p: angle(R @ Z, X) - math.pi / 2, 0.0, 6.0, 1.0, 2),
      ("coincident_line_plane_1_distance_line_plane", lambda R, p: 0.0, 0.0, 4.0, 1.0, 2)],
     lambda R, p: [abs((R @ Z) @ X), abs(p[0] - 0.2)], True, 8.0),
    ("Coincident_plane_plane",
     "Coincident_plane_plane{ context = ctx, point_a = p, dir_a = ez, point_b = Vector(0, 0, 0.1), "
     "dir_b = Vector(0, 0, 1) }",
     [("coincident_plane_plane_1_angle_plane_plane", lambda R, p: angle(R @ Z, Z), 0.0, 6.0, 1.0, 2),
      ("coincident_plane_plane_1_distance_plane_plane", lambda R, p: 0.0, 0.0, 4.0, 1.0, 2)],
     lambda R, p: [angle(R @ Z, Z), abs(p[2] - 0.1)], True, 8.0),
    ("Perpendicular_line_line",
     "Perpendicular_line_line{ context = ctx, dir_a = ez, dir_b = Vector(0, 0, 1) }",
     [("perpendicular_line_line_1", lambda R, p: angle(R @ Z, Z), math.pi / 2, 4.0, 1.0, 2)],
     lambda R, p: [abs((R @ Z) @ Z)], True, 4.0),
    ("Perpendicular_line_plane",
     "Perpendicular_line_plane{ context = ctx, dir_a = ez, dir_b = Vector(0, 1, 1) / math.sqrt(2) }",
     [("perpendicular_line_plane_1", lambda R, p: abs(angle(R @ Z, SQ) - math.pi / 2), math.pi / 2, 4.0, 1.0, 2)],
     lambda R, p: [sine(R @ Z, SQ)], True, 4.0),
    ("Perpendicular_plane_plane",
     "Perpendicular_plane_plane{ context = ctx, dir_a = ez, dir_b = Vector(0, 0, 1) }",
     [("perpendicular_plane_plane_1", lambda R, p: angle(R @ Z, Z), math.pi / 2, 4.0, 1.0, 2)],
     lambda R, p: [abs((R @ Z) @ Z)], True, 4.0),
    ("Parallel_line_line",
     "Parallel_line_line{ context = ctx, dir_a = ez, dir_b = Vector(0, 1, 1) / math.sqrt(2) }",
     [("parallel_line_line_1", lambda R, p: angle(R @ Z, SQ), 0.0, 4.0, 1.0, 2)],
     lambda R, p: [angle(R @ Z, SQ)], True, 4.0),
    ("Parallel_line_plane",
     "Parallel_line_plane{ context = ctx, dir_a = ez, dir_b = Vector(0, 1, 1) / math.sqrt(2) }",
     [("parallel_line_plane_1", lambda R, p: angle(R @ Z, SQ) - math.pi / 2, 0.0, 4.0, 1.0, 2)],
     lambda R, p: [abs((R @ Z) @ SQ)], True, 4.0),
    ("Parallel_plane_plane",
     "Parallel_plane_plane{ context = ctx, dir_a = ez, dir_b = Vector(0, 1, 1) / math.sqrt(2) }",
     [("parallel_plane_plane_1", lambda R, p: angle(R @ Z, SQ), 0.0, 4.0, 1.0, 2)],
     lambda R, p: [angle(R @ Z, SQ)], True, 4.0),
    ("Tangent_line_cylinder",
     f"Tangent_line_cylinder{{ context = ctx, point_a = p, dir_a = ex_, point_b = Vector(0, 0, 0), "
     f"dir_b = Vector(0, 0, 1), r = {R_CYL} }}",
     [("tangent_line_cylinder_1", lambda R, p: line_line(p, R @ X, [0, 0, 0], Z), R_CYL, 4.0, 1.0, 2)],
     lambda R, p: [line_line(p, R @ X, [0, 0, 0], Z) - R_CYL], True, 4.0),
    ("Tangent_plane_cylinder",
     f"Tangent_plane_cylinder{{ context = ctx, point_a = p, dir_a = ez, point_b = Vector(0, 0, 0), "
     f"dir_b = Vector(1, 0, 0), r = {R_CYL} }}",
     [("tangent_plane_cylinder_1", lambda R, p: abs(p[2]), R_CYL, 4.0, 1.0, 2)],
     lambda R, p: [abs(p[2]) - R_CYL], False, 4.0),
    ("Tangent_line_sphere",
     f"Tangent_line_sphere{{ context = ctx, point_a = p, dir_a = ex_, center = Vector(0.5, 0.5, 0.5), r = {R_SPH} }}",
     [("tangent_line_sphere_1", lambda R, p: point_line(CENTER, p, R @ X), R_SPH, 4.0, 1.0, 2)],
     lambda R, p: [point_line(CENTER, p, R @ X) - R_SPH], True, 4.0),
    ("Tangent_plane_sphere",
     f"Tangent_plane_sphere{{ context = ctx, point_a = p, dir_a = ez, center = Vector(0.5, 0.5, 0.5), "
     f"r = constant({R_SPH}) }}",
     [("tangent_plane_sphere_1", lambda R, p: point_plane(CENTER, p, R @ Z), R_SPH, 4.0, 1.0, 2)],
     lambda R, p: [point_plane(CENTER, p, R @ Z) - R_SPH], True, 4.0),
]
IDS = [case[0] for case in CASES]


def value(e) -> float:
    return float(e.value({})) if isinstance(e, ex.Expr) else float(e)


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_each_generator_adds_the_rows_of_the_original(tmp_path, case):
    _, call, expected, _, rotating, _ = case
    ctx = lua(tmp_path, call, rotating)
    R, p = pose(START, rotating)
    at_start = {**START, "time": 0.0}
    assert [row.name for row in ctx.rows] == [name for name, *_ in expected]
    for row, (name, quantity, target, gain, weight, priority) in zip(ctx.rows, expected):
        assert row.group == "global" and row.is_equality
        assert row.controller_lower.kind == "proportional"
        assert value(row.controller_lower.params["K"]) == pytest.approx(gain)
        assert value(row.weight) == pytest.approx(weight) and row.priority == priority
        # the row's error at the start (an expression target is moved into the measurement)
        error = float(row.meas.value(at_start)) - row.target_lower
        assert error == pytest.approx(quantity(R, p) - target, abs=1e-9)


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_each_generator_drives_its_quantity_to_the_target(tmp_path, case):
    _, call, _, errors, rotating, duration = case
    trace = simulate(lua(tmp_path, call, rotating), duration=duration, dt=0.01)
    assert trace.error is None
    first = {n: trace.column(n)[0] for n in START}
    last = {n: trace.column(n)[-1] for n in START}
    before, after = errors(*pose(first, rotating)), errors(*pose(last, rotating))
    assert min(abs(e) for e in before) > 0.05, before
    assert max(abs(e) for e in after) < 1e-4, (before, after)


# --- defaults, return value, Python ---------------------------------------------------------------------


def test_unnamed_calls_are_counted_per_generator_and_return_nothing(tmp_path):
    ctx = lua(tmp_path, """
    assert(Parallel_line_line{ context = ctx, dir_a = ez, dir_b = Vector(0, 0, 1) } == nil)
    Parallel_line_line{ context = ctx, dir_a = ex_, dir_b = Vector(1, 0, 0) }
    Coincident_point_point{ context = ctx, point_a = p, point_b = Vector(0, 0, 0) }
    local g3 = require("geometric3")
    assert(g3.Concentric == Concentric and g3.Tangent_plane_sphere == Tangent_plane_sphere)
    """)
    assert [row.name for row in ctx.rows] == ["parallel_line_line_1", "parallel_line_line_2", "coincident_point_point_1"]


def test_an_expression_gain_is_scaled_for_the_angle_row(tmp_path):
    ctx = lua(tmp_path, """
    Coincident_line_line{ context = ctx, name = "c", K = constant(2) * 1, point_a = p, dir_a = ez,
                          point_b = Vector(0, 0, 0), dir_b = Vector(0, 0, 1) }
    """)
    assert [value(row.controller_lower.params["K"]) for row in ctx.rows] == [3.0, 2.0]


def test_python_has_the_generators_with_the_same_rows(tmp_path):
    from_lua = lua(tmp_path, "Concentric{ context = ctx, name = 'peg', point_a = p, dir_a = ez, "
                             "point_b = Vector(0.1, 0, 0), dir_b = Vector(0, 0, 1) }")
    ctx = Context()
    q = [ctx.variable(n, "robot", START[n]) for n in "xyzabc"]
    F = (ex.frame(ex.vector(q[0], q[1], q[2])) * ex.frame(ex.rot_z(q[3])) * ex.frame(ex.rot_y(q[4]))
         * ex.frame(ex.rot_x(q[5])))
    names = gc.Concentric(ctx, name="peg", point_a=ex.origin(F), dir_a=ex.rotation(F) * ex.Vector(0, 0, 1),
                          point_b=ex.Vector(0.1, 0, 0), dir_b=ex.Vector(0, 0, 1))
    assert names == ["global.peg_angle_line_line", "global.peg_distance_line_line"]
    at = {**START, "time": 0.0}
    for a, b in zip(ctx.rows, from_lua.rows):
        assert (a.name, a.priority, value(a.controller_lower.params["K"])) == (
            b.name, b.priority, value(b.controller_lower.params["K"]))
        assert float(a.meas.value(at)) == pytest.approx(float(b.meas.value(at)))
    assert set(gc.GENERATORS) == {case[0].split(" ")[0] for case in CASES}
    with pytest.raises(SpecError, match="Parallel_line_line: unknown field 'dir_c'; did you mean 'dir_b'"):
        gc.Parallel_line_line(ctx, dir_a=ex.Vector(1, 0, 0), dir_c=ex.Vector(0, 1, 0))


# --- refused fields -----------------------------------------------------------------------------------------


@pytest.mark.parametrize("call, message", [
    ("Parallel_line_line{ context = ctx, dir_a = ez, dir_c = ez }",
     "Parallel_line_line: unknown field 'dir_c'; did you mean 'dir_b'?"),
    ("Parallel_line_line{ context = ctx, name = 'par', dir_a = ez }",
     "Parallel_line_line 'par': the field 'dir_b' (the direction of line b (Vector)) is required"),
    ("Coincident_point_point{ point_a = p, point_b = p }", "Coincident_point_point: the field 'context' is required"),
    ("Coincident_point_plane{ context = ctx, point_a = p, point_b = 1, dir_b = ez }",
     "Coincident_point_plane: field 'point_b' (a point on plane b (Vector)) must be a Vector expression, "
     "got the number 1"),
    ("Coincident_line_line{ context = ctx, point_a = p, dir_a = coord_x(p), point_b = p, dir_b = ez }",
     "Coincident_line_line: field 'dir_a' (the direction of line a (Vector)) must be a Vector expression, "
     "got a Double expression"),
    ("Tangent_line_sphere{ context = ctx, point_a = p, dir_a = ez, center = p, r = -0.1 }",
     "Tangent_line_sphere: field 'r' (the radius of the sphere (number >= 0 or Double)) must be a number >= 0"),
    ("Tangent_line_cylinder{ context = ctx, point_a = p, dir_a = ez, point_b = p, dir_b = ez, r = 'big' }",
     "Tangent_line_cylinder: field 'r' (the radius of the cylinder (number >= 0 or Double)) must be a number >= 0 "
     "or a Double expression, got a string"),
    ("Perpendicular_plane_plane{ context = ctx, dir_a = ez, dir_b = ez, priority = 3 }",
     "Perpendicular_plane_plane: field 'priority' must be 0, 1 or 2, got the number 3"),
    ("Parallel_plane_plane{ context = ctx, dir_a = ez, dir_b = ez, K = -1 }",
     "Parallel_plane_plane: field 'K' (the control constant) must be a number >= 0"),
    ("Parallel_line_plane{ context = ctx, dir_a = ez, dir_b = ez, weight = {} }",
     "Parallel_line_plane: field 'weight' (the weight of the soft rows) must be a number >= 0 or a Double "
     "expression, got table"),
    ("Concentric{ context = ctx, name = 7, point_a = p, dir_a = ez, point_b = p, dir_b = ez }",
     "Concentric: field 'name' must be a string, got number"),
    ("Coincident_line_point{ context = ctx, point_a = p, dir_a = ez, point_b = p, dir_b = ez }",
     "Coincident_line_point: give the line by one direction field: dir_b (point_a on the line through point_b) "
     "or dir_a (the line through point_a contains point_b), got both"),
    ("Coincident_plane_point{ context = ctx, point_a = p, point_b = p }",
     "Coincident_plane_point: give the plane by one direction field"),
    ("Coincident_plane_plane{ context = ctx, point_a = p, dir_a = ez, point_b = p, dir_b = ez }\n"
     "Coincident_plane_plane{ context = ctx, name = 'coincident_plane_plane_1', point_a = p, dir_a = ez, "
     "point_b = p, dir_b = ez }",
     "Coincident_plane_plane 'coincident_plane_plane_1': a constraint named "
     "'coincident_plane_plane_1_angle_plane_plane' exists already in group global"),
    ("Concentric(ctx, p, ez, p, ez)", "Concentric expects a table of named fields"),
])
def test_a_wrong_field_is_refused_by_name_with_the_file_and_line(tmp_path, call, message):
    with pytest.raises(SpecError) as info:
        lua(tmp_path, call)
    first = str(info.value).splitlines()[0].replace(f"{tmp_path}/", "")
    line = 2 + BODY.count("\n") + call.count("\n") + 1
    assert first.startswith(f"task.lua:{line}: {message}"), first
