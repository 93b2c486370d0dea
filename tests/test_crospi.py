"""crospi task files run unchanged: packages (libamentlua), a setup's robot (task_requirements'
robot_model), skill parameters (--params/--skill, --set) with crospi's rules, and Lua's own libraries
through require. The files here are small ones written on the patterns of crospi's (see etasl.crospi)."""

from __future__ import annotations

import csv
import json
import math
import textwrap
from pathlib import Path

import pytest

from etasl.cli import main
from etasl.context import Context
from etasl.crospi import PACKAGE_PATH_VARIABLE, PackagePath, cli_setup
from etasl.errors import SpecError
from etasl.lua import LuaOptions, load_lua_files

ARM_URDF = """<robot name="arm">
  <link name="world"/> <link name="base_link"/> <link name="link1"/> <link name="link2"/>
  <link name="link3"/> <link name="tool0"/>
  <joint name="world_joint" type="fixed"><parent link="world"/><child link="base_link"/></joint>
  <joint name="j1" type="revolute"><parent link="base_link"/><child link="link1"/>
    <origin xyz="0 0 0.3"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" velocity="2" effort="10"/></joint>
  <joint name="j2" type="revolute"><parent link="link1"/><child link="link2"/>
    <origin xyz="0 0 0.2"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" velocity="2" effort="10"/></joint>
  <joint name="j3" type="revolute"><parent link="link2"/><child link="link3"/>
    <origin xyz="0.4 0 0"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" velocity="2" effort="10"/></joint>
  <joint name="tool_joint" type="fixed"><parent link="link3"/><child link="tool0"/><origin xyz="0.1 0 0"/></joint>
</robot>
"""

# a robot specification file as crospi's robot_models/robot_specifications/*.etasl.lua are written
ROBOT_SPEC = """\
require("context")
local ament = require("libamentlua")
local urdfreader = require("urdfreader")
local M = {}
local xmlstr = urdfreader.loadFile(ament.get_package_share_directory("demo_app") .. "/robot_models/arm.urdf")
local robot_worldmodel = urdfreader.readUrdf(xmlstr, {})
local VL = {}
M.frames = robot_worldmodel:getExpressions(VL, ctx, {tcp_frame = {"tool0", "base_link"},
                                                     wrist = {"link3", "base_link"}})
M.xmlstr, M.robot_worldmodel, M.urdfreader = xmlstr, robot_worldmodel, urdfreader
return M
"""

# a task in the style of core_task_lib's move_jointspace_trap (written here, not copied)
MOVE_JOINTS = """\
require("context")
require("math")
reqs = require("task_requirements")

param = reqs.parameters("Moves every robot joint to its target along a trapezoidal profile, then stops", {
    reqs.params.scalar({name = "maxvel", description = "Largest joint velocity [rad/s]", default = 0.1,
                        required = true, minimum = 0.01, maximum = 1.0}),
    reqs.params.scalar({name = "maxacc", description = "Largest joint acceleration [rad/s^2]", default = 0.1,
                        required = true, maximum = 2.0}),
    reqs.params.array({name = "target_joints", type = reqs.array_types.number, default = {0, 0, 0},
                       description = "Target of each of robot.robot_joints", required = true,
                       minimum = -180, maximum = 180, minItems = 1}),
    reqs.params.enum({name = "units", type = reqs.enum_types.string, default = "radians",
                      description = "Units of target_joints", required = false, accepted_vals = {"degrees", "radians"}}),
})
robot = reqs.robot_model({})
local target = reqs.adapt_to_units(param.get("target_joints"), param.get("units"))
if #target ~= #robot.robot_joints then error("one target per robot joint") end

local mp = create_motionprofile_trapezoidal()
mp:setProgress(time)
local q = {}
for i, name in ipairs(robot.robot_joints) do
    q[i] = ctx:getScalarExpr(name)
    mp:addOutput(initial_value(time, q[i]), constant(target[i]), constant(param.get("maxvel")),
                 constant(param.get("maxacc")))
end
for i = 1, #q do
    Constraint{context = ctx, name = "joint" .. i, expr = q[i] - get_output_profile(mp, i - 1), K = 3, priority = 2}
end
Monitor{context = ctx, name = "done", upper = 0, actionname = "exit", expr = time - get_duration(mp) - constant(1.5)}
ctx:setOutputExpression("maxvel", constant(param.get("maxvel")))
ctx:setOutputExpression("tcp_z", coord_z(origin(robot.getFrame("tcp_frame"))))
"""

TARGET = [0.5, 0.6, -0.4]
START = [0.2, -0.3, 0.4]


def write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(textwrap.dedent(text) if not text.startswith("<") else text)
    return path


@pytest.fixture
def app(tmp_path: Path) -> dict[str, Path]:
    """A package demo_app (URDF, robot specification, setup, task list) and a task file outside it."""
    pkg = tmp_path / "ws" / "demo_app"
    write(pkg / "package.xml", "<package><name>demo_app</name></package>")
    write(pkg / "robot_models" / "arm.urdf", ARM_URDF)
    write(pkg / "robot_models" / "arm.etasl.lua", ROBOT_SPEC)
    setup = {"blackboard": {"robot": {
        "robotsimulators": [{"is-simple_kinematic_simulation": True, "initial_joints": START,
                             "robot_joints": ["j1", "j2", "j3"]}],
        "default_robot_specification": {
            "is-inline_robotspecification": True, "urdf_path": "$[demo_app]/robot_models/arm.urdf",
            "tcp_frame": {"child_link": "tool0", "parent_link": "base_link"},
            "additional_frames": [{"name": "elbow", "child_link": "link2", "parent_link": "base_link"}],
            "robot_joints": ["j1", "j2", "j3"]}}}}
    write(pkg / "app.setup.json", json.dumps(setup))
    skills = {"tasks": [
        {"name": "MovingHome", "task_specification": {
            "file_path": "$[demo_app]/tasks/move_joints.etasl.lua",
            "parameters": {"maxvel": 0.5, "maxacc": 0.5, "target_joints": TARGET, "units": "radians"}}},
        {"name": "MovingDegrees", "robot_specification_file": "$[demo_app]/robot_models/arm.etasl.lua",
         "task_specification": {"parameters": {"maxvel": 0.5, "maxacc": 1.0,
                                               "target_joints": [math.degrees(t) for t in TARGET], "units": "degrees"}}},
        {"name": "Deferred", "task_specification": {"parameters": {
            "maxvel": "$blackboard/application_params/maxvel", "maxacc": 0.5, "target_joints": TARGET}}},
    ]}
    write(pkg / "skills.json", json.dumps(skills))
    task = write(tmp_path / "tasks" / "move_joints.etasl.lua", MOVE_JOINTS)
    return {"pkg": pkg, "task": task, "setup": pkg / "app.setup.json", "skills": pkg / "skills.json",
            "tmp": tmp_path}


def simulate(app: dict[str, Path], *extra: str, task: Path | None = None) -> tuple[int, list[dict[str, str]]]:
    out = app["tmp"] / "trace.csv"
    code = main(["simulate", "--setup", str(app["setup"]), str(task or app["task"]), "--package",
                 f"demo_app={app['pkg']}", "--duration", "6", "--out", str(out), *extra])
    rows = list(csv.DictReader(out.open())) if out.exists() else []
    return code, rows


def joints(row: dict[str, str]) -> list[float]:
    return [float(row[name]) for name in ("j1", "j2", "j3")]


# --- the skill runs and does what it says --------------------------------------------------------
def test_moving_home_from_the_setups_start_reaches_the_skills_target(app):
    code, rows = simulate(app, "--params", str(app["skills"]), "--skill", "MovingHome")
    assert code == 0
    assert joints(rows[0]) == pytest.approx(START, abs=1e-2)  # the setup's simulated robot starts there
    assert joints(rows[-1]) == pytest.approx(TARGET, abs=1e-3)
    assert "e_finished" in rows[-1]["events"] and float(rows[-1]["time"]) < 5.0  # the exit monitor ended it
    assert float(rows[-1]["maxvel"]) == 0.5


def test_skill_names_match_exactly_or_else_without_case_as_crospis_tutorial_asks(app):
    code, rows = simulate(app, "--params", str(app["skills"]), "--skill", "movingHome")
    assert code == 0 and joints(rows[-1]) == pytest.approx(TARGET, abs=1e-3)


def test_set_overrides_the_skills_value(app):
    code, rows = simulate(app, "--params", str(app["skills"]), "--skill", "MovingHome", "--set", "maxvel=0.25",
                          "--set", "target_joints=[0.1, 0.2, 0.3]")
    assert code == 0
    assert float(rows[-1]["maxvel"]) == 0.25
    assert joints(rows[-1]) == pytest.approx([0.1, 0.2, 0.3], abs=1e-3)


def test_values_from_set_alone_and_a_plain_parameter_object(app, tmp_path):
    code, rows = simulate(app, "--set", "maxvel=0.5", "--set", "maxacc=0.5", "--set", "target_joints=[0, 0, 0]")
    assert code == 0 and joints(rows[-1]) == pytest.approx([0, 0, 0], abs=1e-3)
    plain = write(tmp_path / "params.json", json.dumps({"maxvel": 0.5, "maxacc": 0.5, "target_joints": TARGET}))
    code, rows = simulate(app, "--params", str(plain))
    assert code == 0 and joints(rows[-1]) == pytest.approx(TARGET, abs=1e-3)


def test_a_skills_lua_robot_specification_file_gives_the_robot(app):
    code, rows = simulate(app, "--params", str(app["skills"]), "--skill", "MovingDegrees")
    assert code == 0
    assert joints(rows[-1]) == pytest.approx(TARGET, abs=1e-3)  # degrees adapted to radians


def test_the_tcp_frame_is_the_urdfs_pose(app):
    """tcp_z at the end: base 0.3 + 0.2 up, then 0.4 and 0.1 along x of link2/link3 rotated about y."""
    code, rows = simulate(app, "--params", str(app["skills"]), "--skill", "MovingHome")
    q2, q3 = TARGET[1], TARGET[2]
    assert float(rows[-1]["tcp_z"]) == pytest.approx(0.5 - 0.4 * math.sin(q2) - 0.1 * math.sin(q2 + q3), abs=1e-4)


# --- parameter errors name the parameter, the value and the rule ---------------------------------
def run_error(app, capsys, *extra: str, task: Path | None = None) -> str:
    code, _ = simulate(app, *extra, task=task)
    assert code == 2
    return capsys.readouterr().err


@pytest.mark.parametrize("settings, expected", [
    (["maxvel=2"], "parameter 'maxvel' = 2 (from --set): above its maximum 1"),
    (["maxvel=0.001"], "parameter 'maxvel' = 0.001 (from --set): below its minimum 0.01"),
    (["maxvel=fast"], "parameter 'maxvel' = \"fast\" (from --set): expected a number"),
    (["units=grads"], "parameter 'units' = \"grads\" (from --set): not one of the accepted values \"degrees\", "
                      "\"radians\""),
    (["target_joints=[]"], "parameter 'target_joints' = [] (from --set): 0 items, fewer than minItems = 1"),
    (["target_joints=[1, 500, 2]"], "parameter 'target_joints' = [1, 500, 2] (from --set): item 2 = 500: above "
                                    "its maximum 180"),
    (["target_joints=1,2,3"], "parameter 'target_joints' = \"1,2,3\" (from --set): expected an array of numbers"),
])
def test_a_wrong_value_is_refused_with_parameter_value_and_rule(app, capsys, settings, expected):
    extra = [a for s in settings for a in ("--set", s)]
    err = run_error(app, capsys, "--params", str(app["skills"]), "--skill", "MovingHome", *extra)
    assert f"{app['task']}:5: " in err  # the line of reqs.parameters
    assert expected in err


def test_a_missing_required_parameter_is_refused_with_where_to_give_it(app, capsys):
    err = run_error(app, capsys, "--set", "maxvel=0.5", "--set", "target_joints=[0, 0, 0]")
    assert "parameter 'maxacc' (scalar, required): no value is given" in err
    assert "--params FILE --skill NAME" in err and "--set maxacc=VALUE" in err


def test_a_skills_wrong_type_names_the_task_list_and_the_task(app, capsys, tmp_path):
    skills = write(tmp_path / "bad.json", json.dumps({"tasks": [{"name": "T", "task_specification": {
        "parameters": {"maxvel": "0.5", "maxacc": 0.5, "target_joints": TARGET}}}]}))
    err = run_error(app, capsys, "--params", str(skills), "--skill", "T")
    assert f"parameter 'maxvel' = \"0.5\" (from {skills}, task T): expected a number" in err


def test_an_undeclared_parameter_in_the_skill_is_refused(app, capsys, tmp_path):
    skills = write(tmp_path / "extra.json", json.dumps({"maxvel": 0.5, "maxacc": 0.5, "target_joints": TARGET,
                                                        "speed": 3}))
    err = run_error(app, capsys, "--params", str(skills))
    assert "parameter 'speed' is not declared by the task (declared: maxvel, maxacc, target_joints, units)" in err


def test_a_blackboard_value_needs_a_set(app, capsys):
    err = run_error(app, capsys, "--params", str(app["skills"]), "--skill", "Deferred")
    assert "parameter 'maxvel' = \"$blackboard/application_params/maxvel\"" in err
    assert "give it with --set maxvel=VALUE" in err
    code, rows = simulate(app, "--params", str(app["skills"]), "--skill", "Deferred", "--set", "maxvel=0.5")
    assert code == 0 and joints(rows[-1]) == pytest.approx(TARGET, abs=1e-3)


def test_an_unknown_skill_lists_the_tasks(app, capsys):
    err = run_error(app, capsys, "--params", str(app["skills"]), "--skill", "Dance")
    assert "no task named 'Dance' (tasks: MovingHome, MovingDegrees, Deferred)" in err


def declaring(app, body: str, name: str = "decl.etasl.lua") -> Path:
    return write(app["tmp"] / "tasks" / name, 'reqs = require("task_requirements")\n' + textwrap.dedent(body))


@pytest.mark.parametrize("declaration, value, expected", [
    ('reqs.params.string({name="csv", description="d", default="a.csv", pattern=".*\\\\.csv$"})', "csv=a.txt",
     "parameter 'csv' = \"a.txt\" (from --set): does not match the pattern \".*\\\\.csv$\""),
    ('reqs.params.int({name="n", description="d", default=1, maximum=10})', "n=2.5",
     "parameter 'n' = 2.5 (from --set): expected an integer"),
    ('reqs.params.bool({name="on", description="d", default=true})', "on=yes",
     "parameter 'on' = \"yes\" (from --set): expected true or false"),
    ('reqs.params.enum({name="k", description="d", type="integer", default=1, accepted_vals={1, 2}})', "k=3",
     "parameter 'k' = 3 (from --set): not one of the accepted values 1, 2"),
    ('reqs.params.array({name="a", description="d", type="string", default={"x"}, maxItems=1})', 'a=["x", "y"]',
     "parameter 'a' = [\"x\", \"y\"] (from --set): 2 items, more than maxItems = 1"),
])
def test_each_kind_checks_its_rule(app, capsys, declaration, value, expected):
    task = declaring(app, f'param = reqs.parameters("t", {{ {declaration} }})\n')
    err = run_error(app, capsys, "--set", value, task=task)
    assert f"{task}:2: {expected}" in err


@pytest.mark.parametrize("declaration, expected", [
    ('reqs.params.scalar({name="v", description="d", default=1, maximum=0.5})',
     "reqs.params.scalar: parameter 'v': default = 1: above its maximum 0.5"),
    ('reqs.params.scalar({name="v", description="d", default=1, max=2})',
     "reqs.params.scalar: parameter 'v': the field \"max\" is not valid for a scalar parameter; valid fields: name, "
     "description, default, required, minimum, maximum"),
    ('reqs.params.scalar({name="v", default=1})', "parameter 'v': a parameter needs a non-empty description"),
    ('reqs.params.string({name="s", description="d", default="x", pattern="a*b*c*d*"})',
     "pattern \"a*b*c*d*\": at most 3 repetitions"),
    ('reqs.params.string({name="s", description="d", default="x", pattern="(a+)b", required=false})', None),
    ('reqs.params.string({name="s", description="d", default="x", pattern="(ab)+"})', "no repeated group"),
    ('reqs.params.enum({name="e", description="d", type="string", default="c", accepted_vals={"a", "b"}})',
     "default = \"c\": not one of the accepted values \"a\", \"b\""),
    ('reqs.params.array({name="a", description="d", type="bool", default={true}})',
     "type = \"bool\"; valid types of a array: number, integer, string, boolean"),
    ('reqs.params.number({name="v"})', "task_requirements.params.number: not provided by etasl; it has scalar, int"),
])
def test_declarations_are_checked_where_they_are_written(app, capsys, declaration, expected):
    task = declaring(app, f'param = reqs.parameters("t", {{\n {declaration} }})\n')
    code, _ = simulate(app, task=task)
    err = capsys.readouterr().err
    if expected is None:
        assert code == 0, err
    else:
        assert code == 2 and f"{task}:3: " in err and expected in err


def test_get_of_an_undeclared_parameter_is_refused(app, capsys):
    task = declaring(app, 'param = reqs.parameters("t", {})\nlocal x = param.get("speed")\n')
    assert "decl.etasl.lua:3: param.get('speed'): no parameter of that name is declared" in run_error(
        app, capsys, task=task)


def test_a_declared_boolean_from_set_and_the_array_types_boolean(app, capsys):
    task = declaring(app, """\
        param = reqs.parameters("t", {
            reqs.params.bool({name="on", description="d", default=false, required=false}),
            reqs.params.array({name="flags", description="d", type=reqs.array_types.bool, default={true}}),
        })
        ctx:setOutputExpression("on", constant(param.get("on") and 1 or 0))
        ctx:setOutputExpression("flags", constant(#param.get("flags")))
        """)
    code, rows = simulate(app, "--set", "on=true", "--set", "flags=[true, false]", "--duration", "0.05", task=task)
    assert code == 0 and rows[-1]["on"] == "1.0" and rows[-1]["flags"] == "2.0"


# --- the robot model ------------------------------------------------------------------------------
def test_robot_model_without_a_setup_names_the_option(app, capsys, tmp_path):
    code = main(["simulate", str(app["task"]), "--set", "maxvel=0.5", "--set", "maxacc=0.5",
                 "--set", "target_joints=[0, 0, 0]"])
    assert code == 2
    err = capsys.readouterr().err
    assert f"{app['task']}:16: reqs.robot_model: no robot specification; give the crospi setup with --setup" in err


def test_a_required_frame_the_specification_does_not_define_is_named(app, capsys):
    task = declaring(app, 'robot = reqs.robot_model({"elbow", "camera"})\n')
    err = run_error(app, capsys, task=task)
    assert "decl.etasl.lua:2: reqs.robot_model: the required frame 'camera' is not defined by the robot " \
           "specification" in err and "defines tcp_frame, elbow" in err


def test_required_frames_are_given_and_getframe_refuses_the_others(app, capsys):
    task = declaring(app, """\
        robot = reqs.robot_model({"elbow"})
        ctx:setOutputExpression("elbow_z", coord_z(origin(robot.getFrame("elbow"))))
        local f = robot.getFrame("wrist")
        """)
    err = run_error(app, capsys, task=task)
    assert "decl.etasl.lua:4: robot.getFrame(wrist): no such frame" in err


def test_robot_joints_that_the_model_lacks_are_named(app, capsys):
    setup = json.loads(app["setup"].read_text())
    setup["blackboard"]["robot"]["default_robot_specification"]["robot_joints"] = ["j1", "j2", "elbow_joint"]
    app["setup"].write_text(json.dumps(setup))
    task = declaring(app, "robot = reqs.robot_model({})\n")
    err = run_error(app, capsys, task=task)
    assert "robot_joints elbow_joint of" in err and "are not joints of the robot model (its joints:" in err


def test_a_lua_robot_specification_must_return_its_table(app, capsys, tmp_path):
    write(app["pkg"] / "robot_models" / "bare.etasl.lua", "require('context')\nx = 1\n")
    skills = write(tmp_path / "s.json", json.dumps({"tasks": [{"name": "T", "robot_specification_file":
                                                               "$[demo_app]/robot_models/bare.etasl.lua",
                                                               "task_specification": {"parameters": {}}}]}))
    task = declaring(app, "robot = reqs.robot_model({})\n")
    err = run_error(app, capsys, "--params", str(skills), "--skill", "T", task=task)
    assert "bare.etasl.lua: a Lua robot specification returns a table {frames, xmlstr, robot_worldmodel, " \
           "urdfreader}; it returned a nil" in err


def test_adapt_to_units_and_unknown_units(app, capsys):
    task = declaring(app, """\
        local t = reqs.adapt_to_units({180, 90}, "degrees")
        assert(math.abs(t[1] - math.pi) < 1e-12 and math.abs(t[2] - math.pi / 2) < 1e-12)
        assert(reqs.adapt_to_units({1}, "radians")[1] == 1)
        reqs.adapt_to_units({1}, "turns")
        """)
    err = run_error(app, capsys, task=task)
    assert "decl.etasl.lua:5: reqs.adapt_to_units(t, turns): units are \"degrees\" or \"radians\"" in err


def test_an_unknown_member_of_task_requirements_is_refused_by_name(app, capsys):
    task = declaring(app, "reqs.load_schema('x')\n")
    err = run_error(app, capsys, task=task)
    assert "decl.etasl.lua:2: task_requirements.load_schema: not provided by etasl" in err


# --- packages -------------------------------------------------------------------------------------
def spec(tmp_path: Path, source: str, setup=None) -> Context:
    path = write(tmp_path / "spec.lua", source)
    return load_lua_files([path], options=LuaOptions(crospi=setup))


def test_an_unknown_package_is_refused_with_where_to_declare_it(tmp_path, monkeypatch):
    monkeypatch.delenv(PACKAGE_PATH_VARIABLE, raising=False)
    with pytest.raises(SpecError, match=r"spec.lua:2: get_package_share_directory\('nowhere'\): no package of that "
                                        r"name is declared \(declared: none\); declare it with --package NAME=DIR or "
                                        r"ETASL_PACKAGE_PATH"):
        spec(tmp_path, 'local ament = require("libamentlua")\nlocal d = ament.get_package_share_directory("nowhere")\n')


def test_the_package_path_variable_and_package_options(tmp_path, monkeypatch):
    for name in ("alpha", "beta"):
        write(tmp_path / "src" / name / "package.xml", "<package/>")
    (tmp_path / "src" / "not_a_package").mkdir()
    other = tmp_path / "elsewhere" / "gamma"
    other.mkdir(parents=True)
    monkeypatch.setenv(PACKAGE_PATH_VARIABLE, f"{tmp_path / 'src'}:gamma={other}:{tmp_path / 'gone'}")
    packages = PackagePath.from_options()
    assert packages.packages == {"alpha": (tmp_path / "src" / "alpha").resolve(),
                                 "beta": (tmp_path / "src" / "beta").resolve(), "gamma": other.resolve()}
    assert packages.ignored == (str(tmp_path / "gone"),)
    assert PackagePath.from_options([f"alpha={other}"]).packages["alpha"] == other.resolve()  # --package wins
    ctx = spec(tmp_path, f"""
        local ament = require("libamentlua")
        assert(ament.get_package_share_directory("beta") == [[{(tmp_path / 'src' / 'beta').resolve()}]])
        """, cli_setup())
    assert isinstance(ctx, Context)
    with pytest.raises(SpecError, match=r"--package 'x=/no/such/dir': /no/such/dir is not a directory"):
        cli_setup(["x=/no/such/dir"])


def test_rospack_find_answers_a_declared_package_before_the_robots(tmp_path, monkeypatch):
    # the ROS 1 eTaSL projects read their URDFs with rospack_find("<their package>") .. "/robot_description/..."
    monkeypatch.delenv(PACKAGE_PATH_VARIABLE, raising=False)
    pkg = tmp_path / "my_application"
    write(pkg / "robot_description" / "arm.urdf", ARM_URDF)
    ctx = spec(tmp_path, """require("context")
        local u = UrdfExpr()
        u:readFromFile(rospack_find("my_application") .. "/robot_description/arm.urdf")
        u:addTransform("tool", "tool0", "base_link")
        local r = u:getExpressions(ctx)
        assert(rospack_find("ur_description"):match("ur_description$"))
        """, cli_setup([f"my_application={pkg}"]))
    assert [n for n, v in ctx.variables.items() if v.vartype == "robot"] == ["j1", "j2", "j3"]
    with pytest.raises(SpecError, match=r"spec.lua:1: rospack_find\('nowhere'\): no such package; the robot "
                                        r"packages here are: .*ur_description.*; declared packages: my_application "
                                        r"\(declare one with --package NAME=DIR or ETASL_PACKAGE_PATH\)"):
        spec(tmp_path, 'require("context"); local d = rospack_find("nowhere")\n', cli_setup([f"my_application={pkg}"]))


def test_loadfile_reads_only_beside_the_spec_or_inside_a_package(tmp_path):
    pkg = tmp_path / "pkg"
    write(pkg / "arm.urdf", ARM_URDF)
    outside = write(tmp_path / "secret.urdf", ARM_URDF)
    (pkg / "link.urdf").symlink_to(outside)
    setup = cli_setup([f"pkg={pkg}"])
    task = tmp_path / "tasks"
    task.mkdir()
    ok = spec(task, f'local u = require("urdfreader")\nassert(#u.loadFile([[{pkg / "arm.urdf"}]]) > 100)\n', setup)
    assert isinstance(ok, Context)
    for path in (outside, pkg / "link.urdf", Path("/etc/hostname"), "../secret.urdf"):
        with pytest.raises(SpecError, match=r"urdfreader.loadFile\(.*\): no such file among those a spec may read"):
            spec(task, f'local u = require("urdfreader")\nlocal x = u.loadFile([[{path}]])\n', setup)


# --- Lua's own libraries through require ----------------------------------------------------------
def test_require_of_lua_libraries_returns_the_globals(tmp_path):
    ctx = spec(tmp_path, """
        assert(require("math") == math and require("string") == string and require("table") == table)
        assert(require("coroutine") == coroutine and require("utf8") == utf8)
        local m = math
        math = nil
        assert(require("math") == m)  -- the library, not the global a spec replaced
        ctx:setOutputExpression("pi", constant(require("math").pi))
        """)
    assert ctx.outputs["pi"].value({}) == pytest.approx(math.pi)


def test_an_unknown_require_is_still_refused_by_name_with_file_and_line(tmp_path):
    with pytest.raises(SpecError, match=r"spec.lua:3: require\('JSON'\): no shipped library of that name \(available: "
                                        r".*task_requirements, math, string"):
        spec(tmp_path, '\nlocal m = require("math")\nlocal j = require("JSON")\n')
    with pytest.raises(SpecError, match=r"spec.lua:1: require\('os'\): the os library is not available to a spec"):
        spec(tmp_path, 'local o = require("os")\n')


# --- the service --------------------------------------------------------------------------------------
def test_an_upload_with_crospi_settings_builds_the_task(app):
    from etasl.service.protocol import SpecFile
    from etasl.service.settings import ContextSettings
    from etasl.service.specs import build_context

    robot_spec = ROBOT_SPEC  # a package file found by its name among the uploaded files (they have no folders)
    files = [SpecFile("move_joints.etasl.lua", MOVE_JOINTS), SpecFile("arm.urdf", ARM_URDF),
             SpecFile("arm.etasl.lua", robot_spec),
             SpecFile("app.setup.json", app["setup"].read_text()), SpecFile("skills.json", app["skills"].read_text())]
    settings = ContextSettings.from_json({"crospi": {"setup": "app.setup.json", "skills": "skills.json",
                                                     "skill": "MovingDegrees", "packages": ["demo_app"],
                                                     "parameters": {"maxvel": 0.3}}})
    ctx = build_context([files[0], *files[1:]], {}, (), settings.crospi)
    assert [ctx.variables[j].initial for j in ("j1", "j2", "j3")] == START
    assert ctx.outputs["maxvel"].value({}) == pytest.approx(0.3)  # settings.crospi.parameters before the skill's
    settings = ContextSettings.from_json({"crospi": {"skills": "skills.json", "skill": "MovingHome",
                                                     "packages": ["demo_app"]}})
    with pytest.raises(SpecError, match=r"move_joints.etasl.lua:16: reqs.robot_model: no robot specification; give "
                                        r"the crospi setup with settings.crospi.setup"):
        build_context([files[0], files[1], files[4]], {}, (), settings.crospi)


def test_the_services_context_runtime_passes_the_crospi_settings(app):
    from etasl.service.context_runner import BuildRequest, ContextRuntime
    from etasl.service.protocol import SpecFile
    from etasl.service.settings import ContextSettings

    files = (SpecFile("move_joints.etasl.lua", MOVE_JOINTS), SpecFile("arm.urdf", ARM_URDF),
             SpecFile("app.setup.json", app["setup"].read_text()), SpecFile("skills.json", app["skills"].read_text()))
    settings = ContextSettings.from_json({"native": False, "crospi": {
        "setup": "app.setup.json", "skills": "skills.json", "skill": "MovingHome", "packages": ["demo_app"]}})
    runtime = ContextRuntime(BuildRequest("crospi", files, settings))
    assert runtime.ctx.variables["j2"].initial == START[1]
    assert runtime.ctx.outputs["maxvel"].value({}) == pytest.approx(0.5)


def test_crospi_settings_are_checked(app):
    from etasl.network.errors import ProtocolError
    from etasl.service.settings import ContextSettings

    with pytest.raises(ProtocolError, match=r"settings.crospi.skill = 'Home': name the uploaded task list in "
                                            r"skills"):
        ContextSettings.from_json({"crospi": {"skill": "Home"}})
    with pytest.raises(ProtocolError, match=r"settings.crospi: unknown field 'package'"):
        ContextSettings.from_json({"crospi": {"package": ["x"]}})
    with pytest.raises(ProtocolError, match=r"settings.crospi.parameters.v = \{'a': 1\}: expected true or false, a "
                                            r"number, a string or an array"):
        ContextSettings.from_json({"crospi": {"parameters": {"v": {"a": 1}}}})
    stored = ContextSettings.from_json({"crospi": {"skills": "s.json", "skill": "T", "packages": ["p"]}})
    again = ContextSettings.from_json({"crospi": json.loads(json.dumps(stored.to_json()["crospi"]))})
    assert again.crospi == stored.crospi  # as the store keeps it


def test_an_upload_reads_no_file_outside_it(app):
    from etasl.service.protocol import SpecFile
    from etasl.service.specs import build_context

    source = (f'local u = require("urdfreader")\nlocal x = u.loadFile([[{app["pkg"] / "robot_models" / "arm.urdf"}]])\n')
    with pytest.raises(SpecError, match=r"task.lua:2: urdfreader.loadFile\(.*\): no such file among those a spec may "
                                        r"read: the files uploaded with the spec"):
        build_context([SpecFile("task.lua", source)], {}, (), None)
    with pytest.raises(SpecError, match=r"get_package_share_directory\('demo_app'\): no package of that name is "
                                        r"declared \(declared: none\); declare it with settings.crospi.packages"):
        build_context([SpecFile("task.lua", 'local a = require("libamentlua")\n'
                                            'local d = a.get_package_share_directory("demo_app")\n')], {}, (), None)
