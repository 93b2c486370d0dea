"""Lua task specifications: the language of the original (item 1), the seed's specs (item 2), several
files into one context with parameters (item 3), and the same spec document as the Python version of
each spec (item 4)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import etasl.expr as ex
from etasl.cli import main
from etasl.context import Context
from etasl.document import dumps
from etasl.errors import SpecError
from etasl.geometric import geometric3, translate_x
from etasl.lua import LIBRARIES, LuaOptions, load_lua_files
from etasl.motionprofile import MotionProfileTrapezoidal
from etasl.robot import UrdfExpr, find_robot_urdf
from etasl.sim import simulate
from etasl.specfile import load_spec_files

ROOT = Path(__file__).parents[1]
EXAMPLES = ROOT / "examples" / "lua"


def lua(tmp_path: Path, source: str, params: dict | None = None, name: str = "spec.lua",
        options: LuaOptions | None = None) -> Context:
    path = tmp_path / name
    path.write_text(source)
    return load_lua_files([path], params, options=options)


def same_document(a: Context, b: Context) -> None:
    da, db = dumps(a), dumps(b)
    if da != db:  # show where they differ
        for number, (x, y) in enumerate(zip(da.splitlines(), db.splitlines())):
            assert x == y, f"line {number}"
    assert da == db


# --- 1. the language -----------------------------------------------------------------------------

EVERY_CONSTRAINT_FORM = """
require("context")
local q = Variable{ context = ctx, name = "q", vartype = "robot", initial = 0.3 }
local f = Variable{ context = ctx, name = "f", initial = 0.1, weight = 2 }
local s = ctx:createInputChannelScalar("s", 0.5)
Constraint{ context = ctx, name = "eq", expr = q - 0.5 }
Constraint{ context = ctx, expr = 2 * q, target = 0.2, K = 3, weight = 0.5, priority = 1 }
Constraint{ context = ctx, name = "band", expr = q, target_lower = -0.5, target_upper = 0.5, K_lower = 1, K_upper = 2 }
Constraint{ context = ctx, name = "low", expr = q + f, target_lower = 0.1, priority = 0 }
Constraint{ context = ctx, name = "moving", expr = q, target = s * time, weight = f * f }
Constraint{ context = ctx, name = "exprbounds", expr = q, target_lower = -s, target_upper = s }
Constraint{ context = ctx, name = "modelmeas", model = q * q, meas = s, target = 1 }
Constraint{ context = ctx, name = "sat", expr = q, controller = "proportional_saturated", K = 2,
            min_output = -0.5, max_output = 0.5 }
Constraint{ context = ctx, name = "sides", expr = f, target_lower = 0, target_upper = 1,
            controller_lower = "proportional", controller_upper = "proportional_saturated", K = s }
Constraint{ context = ctx, name = "vec", expr = vector(q, f, 1) - Vector(1, 2, 3), K = 1.5 }
Constraint{ context = ctx, name = "vectarget", expr = vector(q, f, 1), target = vector(s, 0, 0) }
Constraint{ context = ctx, name = "rot", expr = rot_z(q) * rot_x(f), target = Rotation.RPY(0.1, 0.2, 0.3) }
Constraint{ context = ctx, name = "frm", expr = frame(rot_y(q), vector(f, q, 0)), target = Frame(Vector(0.1, 0, 0)) }
BoxConstraint{ context = ctx, var_name = "q", lower = -1, upper = 1 }
BoxConstraint{ context = ctx, var_name = "f", upper = 2, tags = "limits" }
VelocityConstraint{ context = ctx, name = "slow", expr = f, target_velocity = 0.1, weight = 0.5 }
VelocityConstraint{ context = ctx, expr = q }
Monitor{ context = ctx, name = "far", expr = q, upper = 2, actionname = "exit", argument = "e_far" }
Monitor{ context = ctx, expr = f, lower = -1, actionname = "event" }
"""


def every_constraint_form_in_python(ctx: Context) -> None:
    q = ctx.variable("q", vartype="robot", initial=0.3)
    f = ctx.variable("f", initial=0.1, weight=2)
    s = ctx.create_input_channel_scalar("s", 0.5)
    ctx.constraint(name="eq", expr=q - 0.5)
    ctx.constraint(expr=2 * q, target=0.2, K=3, weight=0.5, priority=1)
    ctx.constraint(name="band", expr=q, target_lower=-0.5, target_upper=0.5, K_lower=1, K_upper=2)
    ctx.constraint(name="low", expr=q + f, target_lower=0.1, priority=0)
    ctx.constraint(name="moving", expr=q, target=s * ctx.time, weight=f * f)
    ctx.constraint(name="exprbounds", expr=q, target_lower=-s, target_upper=s)
    ctx.constraint(name="modelmeas", model=q * q, meas=s, target=1)
    ctx.constraint(name="sat", expr=q, controller="proportional_saturated", K=2, min_output=-0.5, max_output=0.5)
    ctx.constraint(name="sides", expr=f, target_lower=0, target_upper=1, controller_lower="proportional",
                   controller_upper="proportional_saturated", K=s)
    ctx.constraint(name="vec", expr=ex.vector(q, f, 1) - ex.Vector(1, 2, 3), K=1.5)
    ctx.constraint(name="vectarget", expr=ex.vector(q, f, 1), target=ex.vector(s, 0, 0))
    ctx.constraint(name="rot", expr=ex.rot_z(q) * ex.rot_x(f), target=ex.Rotation.RPY(0.1, 0.2, 0.3))
    ctx.constraint(name="frm", expr=ex.frame(ex.rot_y(q), ex.vector(f, q, 0)), target=ex.Frame(ex.Vector(0.1, 0, 0)))
    ctx.box_constraint("q", lower=-1, upper=1)
    ctx.box_constraint("f", upper=2, tags="limits")
    ctx.velocity_constraint(f, name="slow", target_velocity=0.1, weight=0.5)
    ctx.velocity_constraint(q)
    ctx.monitor(name="far", expr=q, upper=2, actionname="exit", argument="e_far")
    ctx.monitor(expr=f, lower=-1, actionname="event")


def test_every_form_of_the_table_constructors_builds_the_python_context(tmp_path):
    expected = Context()
    every_constraint_form_in_python(expected)
    same_document(lua(tmp_path, EVERY_CONSTRAINT_FORM), expected)


def test_ctx_and_time_are_globals_and_the_libraries_resolve(tmp_path):
    ctx = lua(tmp_path, """
    assert(type(ctx) == "table" and time ~= nil)
    for _, name in ipairs({"context", "geometric", "geometric3", "robot_definitions", "task_library", "pbd"}) do
        assert(require(name), name)
    end
    assert(type(Constraint) == "function" and type(distance_line_line) == "function")
    assert(type(CollisionConstraint) == "function" and type(Robot_bimanual) == "function")
    assert(type(DemonstratedTrajectory) == "function")
    """)
    assert isinstance(ctx, Context)
    assert set(LIBRARIES) == {"context", "geometric", "geometric3", "robot_definitions", "task_library",
                              "estimcontext", "collision", "output_utils", "libexpressiongraph_spline",
                              "libexpressiongraph_bspline", "bspline"}  # pbd: a plug-in (tests/test_layout.py)


def test_every_expression_function_is_a_global(tmp_path):
    names = ", ".join(f'"{n}"' for n in ex.FUNCTION_NAMES)
    lua(tmp_path, f"""
    for _, name in ipairs({{ {names} }}) do
        assert(type(_G[name]) == "function", name)
    end
    """)


def test_operators_mix_expressions_and_numbers(tmp_path):
    ctx = lua(tmp_path, """
    require("context")
    require("geometric")
    local q = Variable{ context = ctx, name = "q" }
    local v = vector(q, 1, 2)
    ctx:setOutputExpression("a", 2 * q + q * 3 - 1 / (q + 4) - (5 - q) / 2 + -q)
    ctx:setOutputExpression("b", 2 * v + v * 3 - v / 2 + -v + Vector(1, 1, 1) - v * v)
    ctx:setOutputExpression("c", (rot_z(q) * Rotation.RotX(0.3)) * v)
    ctx:setOutputExpression("d", translate_x(q) * Frame.Identity() * Vector(0, 1, 0))
    ctx:setOutputExpression("t", 2 * twist(v, v) - Twist.Zero() + twist(v, v) / 2)
    ctx:setOutputExpression("e", wrench(v, v) * 0 - Wrench.Zero() + 3 * Wrench.Zero())
    """)
    q = ctx.get_scalar_expr("q")
    v = ex.vector(q, 1, 2)
    values = {"q": 0.7, "time": 0.0}
    a = 2 * q + q * 3 - 1 / (q + 4) - (5 - q) / 2 + -q
    assert ctx.outputs["a"].value(values) == pytest.approx(a.value(values))
    b = 2 * v + v * 3 - v / 2 + -v + ex.Vector(1, 1, 1) - v * v
    assert np.allclose(ctx.outputs["b"].value(values), b.value(values))
    c = ex.rot_z(q) * ex.Rotation.RotX(0.3) * v
    assert np.allclose(ctx.outputs["c"].value(values), c.value(values))
    assert ctx.outputs["e"].TYPE == "Wrench"


def test_value_types_and_their_methods(tmp_path):
    lines: list[str] = []
    lua(tmp_path, """
    local v = Vector(1, 2, 3)
    assert(v:x() == 1 and v:y() == 2 and v:z() == 3)
    assert(math.abs(Vector(3, 4, 0):Norm() - 5) < 1e-12)
    local r, p, y = Rotation.RPY(0.1, 0.2, 0.3):getRPY()
    assert(math.abs(r - 0.1) < 1e-12 and math.abs(p - 0.2) < 1e-12 and math.abs(y - 0.3) < 1e-12)
    local a, b, c = Rotation.EulerZYZ(0.4, 0.5, 0.6):getEulerZYZ()
    assert(math.abs(a - 0.4) < 1e-12 and math.abs(b - 0.5) < 1e-12 and math.abs(c - 0.6) < 1e-12)
    a, b, c = Rotation.EulerZYX(0.4, 0.5, 0.6):getEulerZYX()
    assert(math.abs(a - 0.4) < 1e-12 and math.abs(b - 0.5) < 1e-12 and math.abs(c - 0.6) < 1e-12)
    local qx, qy, qz, qw = Rotation.RotZ(math.pi / 2):getQuaternion()
    assert(math.abs(qz - math.sqrt(0.5)) < 1e-12 and math.abs(qw - math.sqrt(0.5)) < 1e-12)
    local R = Rotation.Quaternion(qx, qy, qz, qw)
    assert(math.abs(R:UnitX():y() - 1) < 1e-12)
    local F = Frame(Rotation.RotZ(0.5), Vector(1, 0, 0))
    local G = F * F:Inverse()
    assert(math.abs(G:Origin():x()) < 1e-12 and math.abs(F:Rotation():UnitX():x() - math.cos(0.5)) < 1e-12)
    assert(math.abs(Rotation(1, 0, 0, 0, 1, 0, 0, 0, 1):UnitZ():z() - 1) < 1e-12)
    assert(Vector.Zero():x() == 0 and Twist.Zero() ~= nil and Wrench.Zero() ~= nil and Frame.Identity() ~= nil)
    local t = Twist(Vector(1, 0, 0), Vector(0, 0, 1)):RefPoint(Vector(0, 1, 0))
    assert(math.abs(transvel(t):value():x() - 0) < 1e-12)
    assert(constant(2.5):value() == 2.5)
    print(v, Rotation.Identity())
    """, options=LuaOptions(print_sink=lines.append))
    assert "Vector" in lines[0]


def test_getRPY_of_an_expression_gives_three_expressions(tmp_path):
    ctx = lua(tmp_path, """
    local q = ctx:addScalarVariable("q", "robot", 0.0, 1.0)
    local r, p, y = getRPY(rot_z(q))
    ctx:setOutputExpression("yaw", y)
    ctx:setOutputExpression("roll", r)
    """)
    assert ctx.outputs["yaw"].value({"q": 0.4}) == pytest.approx(0.4)


def test_context_methods(tmp_path):
    ctx = lua(tmp_path, """
    require("context")
    local q = Variable{ context = ctx, name = "q", vartype = "robot" }
    assert(ctx:getScalarExpr("q") == q)
    assert(ctx:getScalarNdx("q") == 1 and ctx:getScalarNdx("nothing") == -1)
    ctx:setInitialScalarValues{ q = 0.25 }
    local inputs = {
        ctx:createInputChannelScalar("s"), ctx:createInputChannelVector("v", Vector(1, 2, 3)),
        ctx:createInputChannelRotation("r"), ctx:createInputChannelFrame("f", Frame(Vector(0, 0, 1))),
        ctx:createInputChannelTwist("t"), ctx:createInputChannelWrench("w"),
    }
    assert(ctx:getInputChannelVector("v") ~= nil)
    ctx:setOutputExpression("qs", q * inputs[1])
    assert(ctx:getOutputExpressionScalar("qs") ~= nil)
    assert(ctx:groupName() == "global")
    ctx:pushGroup("approach")
    assert(ctx:groupName() == "global.approach")
    Constraint{ context = ctx, name = "c", expr = q - ctx:get_start_time() }
    ctx:popGroup()
    ctx:activate_cmd("+global.approach")
    ctx:setSolverProperty("regularization", 1e-5)
    assert(ctx:getSolverProperty("regularization", 0) == 1e-5)
    assert(ctx.defaultK == 4 and ctx.defaultweight == 1 and ctx.defaultpriority == 2)
    ctx.defaultweight = 3
    Constraint{ context = ctx, name = "weighted", expr = q }
    assert(not ctx:getFinishStatus())
    ctx:setFinishStatus()
    assert(ctx:getFinishStatus())
    ctx:clearFinishStatus()
    assert(deriv(q * q, "q") ~= nil)
    """)
    assert ctx.variables["q"].initial == 0.25
    assert set(ctx.inputs) == {"s", "v", "r", "f", "t", "w"}
    assert [r.full_name for r in ctx.rows] == ["global.approach.c", "global.weighted"]
    assert ctx.rows[1].weight.value() == 3.0
    assert "global.approach" in ctx.groups.active
    assert ctx.solver_properties["regularization"] == 1e-5


def test_motion_profile_in_lua(tmp_path):
    ctx = lua(tmp_path, """
    require("context")
    local mp = create_motionprofile_trapezoidal()
    mp:setProgress(time)
    mp:addOutput(constant(-1.0), constant(2.0), constant(1.5), constant(0.5))
    mp:addOutput(constant(0), constant(1), 1, 1)
    assert(mp:nrOfOutputs() == 2)
    assert(mp:getStartValue(0):value() == -1.0 and mp:getEndValue(1):value() == 1)
    assert(mp:getMaxVelocity(0):value() == 1.5 and mp:getMaxAcceleration(0):value() == 0.5)
    ctx:setOutputExpression("x", get_output_profile(mp, 0))
    ctx:setOutputExpression("y", mp:get_output_profile(1))
    ctx:setOutputExpression("T", get_duration(mp))
    """)
    duration = 2 * math.sqrt(6.0)  # a triangle: 3 = 0.5 * t1^2 with t1 = T/2
    assert ctx.outputs["T"].value({"time": 0.0}) == pytest.approx(duration)
    assert ctx.outputs["x"].value({"time": duration / 2}) == pytest.approx(0.5)
    assert ctx.outputs["y"].value({"time": duration}) == pytest.approx(1.0)


def test_urdf_expr_in_lua(tmp_path):
    urdf = find_robot_urdf("panda")
    ctx = lua(tmp_path, f"""
    require("context")
    local u = UrdfExpr()
    u:readFromFile("{urdf}")
    u:addTransform("ee", "panda_link8", "panda_link0")
    local frames = u:getExpressions(ctx)
    local names = u:getAllJointNames()
    assert(#names >= 7 and names[1] == "panda_joint1", names[1])
    assert(u.poslimits == true)
    ctx:setOutputExpression("ee", frames.ee)
    local v = UrdfExpr(0.01, 2, 0.5)
    v:readFromString([[{urdf.read_text()}]])
    v.vellimits = false
    v:addTransform("hand", "panda_hand", "panda_link0")
    ctx:setOutputExpression("hand", v:getExpressions(ctx).hand)
    local w = UrdfExpr()
    w:readFromParam("/ur5/robot_description")
    """)
    expected = Context()
    u = UrdfExpr()
    u.readFromFile(urdf)
    u.addTransform("ee", "panda_link8", "panda_link0")
    assert np.allclose(ctx.outputs["ee"].value({f"panda_joint{i}": 0.1 for i in range(1, 8)}),
                       u.getExpressions(expected)["ee"].value({f"panda_joint{i}": 0.1 for i in range(1, 8)}))
    assert len(ctx.joint_limits) == 7 and not ctx.boxes  # the second reader reused the variables
    assert all(math.isfinite(j.velocity) for j in ctx.joint_limits.values())


def test_read_from_param_takes_a_set_value(tmp_path):
    urdf = find_robot_urdf("ur5")
    ctx = lua(tmp_path, """
    require("context")
    local u = UrdfExpr()
    u:readFromParam("robot_description")
    u:addTransform("tool", "tool0", "base_link")
    ctx:setOutputExpression("tool", u:getExpressions(ctx).tool)
    """, params={"robot_description": str(urdf)})
    assert "shoulder_pan_joint" in ctx.variables


def test_urdf_paths_are_found_beside_the_spec(tmp_path):
    (tmp_path / "robot.urdf").write_text(find_robot_urdf("ur5").read_text())
    ctx = lua(tmp_path, """
    require("context")
    local u = UrdfExpr()
    u:readFromFile("robot.urdf")
    u:addTransform("tool", "tool0", "base_link")
    u:getExpressions(ctx)
    """)
    assert "wrist_3_joint" in ctx.variables


def test_print_ctx_describes_the_context(tmp_path):
    lines: list[str] = []
    lua(tmp_path, 'require("context")\nVariable{ context = ctx, name = "q" }\nprint(ctx)\n',
        options=LuaOptions(print_sink=lines.append))
    assert "variables:" in lines[0] and "q" in lines[0]


def test_help_of_a_constructor(tmp_path):
    lines: list[str] = []
    lua(tmp_path, 'require("context")\nConstraint("help")\n', options=LuaOptions(print_sink=lines.append))
    assert "target_lower" in lines[0]


def test_geometric3_functions_are_the_python_ones(tmp_path):
    ctx = lua(tmp_path, """
    require("geometric3")
    ctx:setOutputExpression("d", distance_line_line(Vector(0, 0, 0), Vector(1, 0, 0), Vector(0, 0, 1), Vector(0, 1, 0)))
    """)
    expected = geometric3.distance_line_line(ex.Vector(0, 0, 0), ex.Vector(1, 0, 0), ex.Vector(0, 0, 1),
                                             ex.Vector(0, 1, 0))
    assert ctx.outputs["d"].value({}) == pytest.approx(expected.value({})) == pytest.approx(1.0)


def test_geometric_functions_accept_numbers(tmp_path):
    ctx = lua(tmp_path, 'require("geometric")\nctx:setOutputExpression("F", translate_x(0.5))\n')
    assert np.allclose(ctx.outputs["F"].value({}), translate_x(0.5).value({}))


# --- 2. the seed's specs ----------------------------------------------------------------------------

PAIRS = ["bimanual", "appendix_b", "appendix_c", "appendix_d", "positioning", "motion_profile"]


def python_twin(name: str) -> Path:
    return ROOT / "examples" / "bimanual" / "bimanual.py" if name == "bimanual" else EXAMPLES / f"{name}.py"


@pytest.mark.parametrize("name", PAIRS)
def test_each_lua_example_has_the_document_of_its_python_version(name):
    same_document(load_spec_files([EXAMPLES / f"{name}.lua"]), load_spec_files([python_twin(name)]))


@pytest.mark.parametrize("name", ["appendix_b", "appendix_c", "appendix_d", "positioning", "motion_profile"])
def test_each_seed_example_runs(name):
    trace = simulate(load_spec_files([EXAMPLES / f"{name}.lua"]), duration=1.0, dt=0.01)
    assert trace.error is None and len(trace.rows) == 101


def test_the_hand_defined_robot_reaches_its_goal():
    trace = simulate(load_spec_files([EXAMPLES / "appendix_c.lua"]), duration=4.0, dt=0.01)
    assert trace.error is None
    assert trace.column("ee_error")[-1] < 1e-2 < trace.column("ee_error")[0]


def test_the_camera_centres_the_point():
    trace = simulate(load_spec_files([EXAMPLES / "appendix_d.lua"]), duration=4.0, dt=0.01)
    assert abs(trace.column("u")[-1] - 960) < 1.0 and abs(trace.column("v")[-1] - 640) < 1.0
    assert abs(trace.column("u")[0] - 960) > 50


def test_the_positioning_tasks_are_groups():
    ctx = load_spec_files([EXAMPLES / "positioning.lua"])
    groups = ["global.going_to_neutral", "global.going_to_pos1", "global.going_to_pos2"]
    assert all(g in ctx.groups.known for g in groups)
    assert {m.full_name for m in ctx.monitors} >= {f"{g}.reached" for g in groups}
    assert {r.group for r in ctx.rows if r.source == "left_to_neutral"} == set(groups)
    assert ctx.groups.active == {"global", "global.going_to_neutral"}


def test_the_lua_demonstrator_gives_the_python_trace():
    python = simulate(load_spec_files([ROOT / "examples" / "bimanual" / "bimanual.py"]), duration=3.0, dt=0.01)
    in_lua = simulate(load_spec_files([EXAMPLES / "bimanual.lua"]), duration=3.0, dt=0.01)
    assert python.error is None and in_lua.error is None
    assert python.columns == in_lua.columns
    assert np.max(np.abs(np.array(python.rows) - np.array(in_lua.rows))) <= 1e-9


# --- 3. several files, one context ---------------------------------------------------------------------


def test_robot_and_task_files_load_into_one_context():
    split = load_spec_files([EXAMPLES / "robot.lua", EXAMPLES / "task.lua"], {"speed": 0.2})
    same_document(split, load_spec_files([ROOT / "examples" / "bimanual" / "bimanual.py"]))


def test_a_set_value_reaches_the_spec_as_a_global(tmp_path):
    ctx = lua(tmp_path, 'ctx:setOutputExpression("k", constant(gain) * 2)\nassert(label == "fast")\n',
              params={"gain": 1.5, "label": "fast"})
    assert ctx.outputs["k"].value({}) == 3.0
    with pytest.raises(SpecError, match="already a name"):
        lua(tmp_path, "", params={"print": 1.0})


def test_python_and_lua_files_share_the_context(tmp_path):
    (tmp_path / "robot.py").write_text("def spec(ctx):\n    ctx.variable('q', vartype='robot')\n")
    (tmp_path / "task.lua").write_text('require("context")\nConstraint{ context = ctx, name = "c", expr = ctx:getScalarExpr("q") }\n')
    ctx = load_spec_files([tmp_path / "robot.py", tmp_path / "task.lua"])
    assert [r.full_name for r in ctx.rows] == ["global.c"]


def test_the_cli_runs_robot_and_task_files_with_a_parameter(tmp_path, capsys):
    out = tmp_path / "trace.csv"
    code = main(["simulate", str(EXAMPLES / "robot.lua"), str(EXAMPLES / "task.lua"), "--set", "speed=0.1",
                 "--duration", "0.3", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    assert "simulated 31 ticks" in capsys.readouterr().out
    header = out.read_text().splitlines()[0].split(",")
    assert "progress_left" in header and "min_link_distance" in header


def test_the_cli_reports_a_spec_error_in_one_line_first(tmp_path, capsys):
    bad = tmp_path / "bad.lua"
    bad.write_text('require("context")\nlocal q = Variable{ context = ctx, name = "q" }\n'
                   'Constraint{ context = ctx, name = "c", expr = q, traget = 1 }\n')
    assert main(["simulate", str(bad), "--duration", "0.1"]) == 2
    first = capsys.readouterr().err.splitlines()[0]
    assert first == f"etasl: {bad}:3: Constraint 'c': unknown field 'traget'; did you mean 'target'?"


def test_the_cli_allows_require_beside_the_spec_on_request(tmp_path, capsys):
    (tmp_path / "helpers.lua").write_text('return { name = "q" }\n')
    spec = tmp_path / "spec.lua"
    spec.write_text('local h = require("helpers")\nctx:addScalarVariable(h.name, "robot", 0, 1)\n')
    assert main(["simulate", str(spec), "--duration", "0.02"]) == 2
    assert "not allowed" in capsys.readouterr().err
    assert main(["simulate", str(spec), "--duration", "0.02", "--allow-require"]) == 0


def test_python_objects_from_lua_are_the_core_types(tmp_path):
    ctx = lua(tmp_path, 'ctx:setOutputExpression("mp", constant(1))\n')
    assert isinstance(ctx.outputs["mp"], ex.Double)
    assert MotionProfileTrapezoidal  # the profiles of Lua are the Python class (see test_lua_motionprofile)


def test_output_utils_declares_globals_and_table_entries_as_outputs(tmp_path):
    # the ROS 1 examples require("output_utils"); its functions name outputs "_" .. global, or prefix .. key
    ctx = lua(tmp_path, """
    require("context")
    require("output_utils")
    local q = Variable{context = ctx, name = "q", vartype = "robot"}
    tip = frame(rot_z(q), vector(q, 0, 0))
    reach = 2 * q
    local robot = { hand = tip, arm = { elbow = q, wrist = { angle = rot_x(q) } }, count = 3 }
    robot.arm.up = robot   -- a cycle is visited once
    output_all_expressions(ctx)
    output_table_frame_expressions(ctx, robot, "r_")
    output_recursive_expressions(ctx, robot, "R")
    """)
    assert {"_tip", "_reach", "_time", "r_hand", "Rhand", "Rarm_elbow", "Rarm_wrist_angle"} <= set(ctx.outputs)
    assert "_q" not in ctx.outputs and "r_arm" not in ctx.outputs  # a local; not a Frame
    assert ctx.outputs["_reach"].value({"q": 0.5}) == pytest.approx(1.0)
    with pytest.raises(SpecError, match=r"spec.lua:2: output_table_expressions\(ctx, t \[, prefix\]\): t must be "
                                        r"a Lua table, got Double"):
        lua(tmp_path, 'require("output_utils")\noutput_table_expressions(ctx, time)\n')


def test_library_data_and_helpers(tmp_path):
    ctx = lua(tmp_path, """
    require("robot_definitions")
    local names = {}
    for name, value in pairs(PR2_START) do names[#names + 1] = name end
    assert(names[1] == "torso_lift_joint" and #names == 17, names[1])
    assert(PR2_START.head_tilt_joint == 0.5)
    local folder = rospack_find("ur_description")
    local u = UrdfExpr()
    u:readFromFile(folder .. "/urdf/ur5_robot.urdf")
    u:addTransform("tool", "tool0", "base_link")
    u:getExpressions(ctx)
    addJointsToOutputExpression(u, ctx)
    assert(make_identifier("a-b c") == "a_b_c")
    """)
    assert "shoulder_pan_joint" in ctx.outputs
