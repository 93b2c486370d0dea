"""Errors in Lua specs name the spec file and line (and the field) on one first line, details after;
features of the original that etasl does not support are refused by name."""

from __future__ import annotations

from pathlib import Path

import pytest

from etasl.errors import SpecError
from etasl.lua import load_lua_files

HEADER = 'require("context")\nlocal q = Variable{ context = ctx, name = "q", vartype = "robot" }\n'


def first_line(tmp_path: Path, source: str, name: str = "task.lua") -> tuple[str, str]:
    path = tmp_path / name
    path.write_text(source)
    with pytest.raises(SpecError) as info:
        load_lua_files([path])
    text = str(info.value)
    return text.splitlines()[0].replace(f"{tmp_path}/", ""), text


def test_a_misspelt_field_names_the_line_of_the_field_and_the_right_name(tmp_path):
    line, text = first_line(tmp_path, HEADER + "Constraint{\n    context = ctx,\n    name = 'x',\n"
                                      "    expr = q,\n    traget = 0.3,\n}\n")
    assert line == "task.lua:7: Constraint 'x': unknown field 'traget'; did you mean 'target'?"
    assert "valid fields:" in text.splitlines()[1]


def test_the_seeds_contex_typo_is_caught(tmp_path):
    line, _ = first_line(tmp_path, HEADER + "Constraint{ contex = ctx, name = 'follow', expr = q }\n")
    assert line == "task.lua:3: Constraint 'follow': unknown field 'contex'; did you mean 'context'?"


@pytest.mark.parametrize("source, expected", [
    ("Constraint{ context = ctx, name = 'c', target = 1 }", "task.lua:3: Constraint 'c': the field expr (or model) is required"),
    ("Constraint{ name = 'c', expr = q }", "task.lua:3: Constraint 'c': the field 'context' is required"),
    ("Variable{ context = ctx }", "task.lua:3: Variable: the field 'name' is required"),
    ("Monitor{ context = ctx, expr = q, lower = 0 }", "task.lua:3: Monitor: the field 'actionname' is required"),
    ("BoxConstraint{ context = ctx, var_name = 'nothing', lower = -1 }", "task.lua:3: BoxConstraint on 'nothing': unknown variable"),
])
def test_a_missing_or_wrong_required_field(tmp_path, source, expected):
    line, _ = first_line(tmp_path, HEADER + source + "\n")
    assert line.startswith(expected), line


@pytest.mark.parametrize("source, expected", [
    ("Constraint{ context = ctx, name = 'w', expr = q, weight = 'high' }",
     "task.lua:3: Constraint 'w': field weight must be a number or a Double expression, got string"),
    ("Constraint{ context = ctx, name = 'p', expr = q, priority = 5 }", "task.lua:3: Constraint 'p': field priority = 5"),
    ("Constraint{ context = ctx, name = 'k', expr = q, K = -1 }", "task.lua:3: Constraint 'k': field K = -1"),
    ("Constraint{ context = 1, name = 'c', expr = q }", "task.lua:3: Constraint 'c': field 'context' must be the Context"),
    ("local v = q + Vector(1, 2, 3)", "task.lua:3: '+' is not defined for Double + Vector"),
    ("local v = sin(Vector(1, 2, 3))", "task.lua:3: sin() argument must be a Double expression or a number, got Vector"),
    ("local v = vector(q, 'a', 1)", "task.lua:3: vector() component y must be a Double expression or a number, got string"),
    ("local v = sin()", "task.lua:3: sin(): wrong arguments"),
    ("Constraint('oops')", "task.lua:3: Constraint expects a table of named fields"),
    ("local b = q < 1", "task.lua:3: < is not defined for expressions; use conditional(a, b, c)"),
])
def test_type_errors_name_the_line_and_the_field(tmp_path, source, expected):
    line, _ = first_line(tmp_path, HEADER + source + "\n")
    assert line.startswith(expected), line


def test_a_field_line_inside_a_multiline_table(tmp_path):
    source = HEADER + "Constraint{\n  context = ctx,\n  name = 'w',\n  expr = q,\n  weight = 'high',\n}\n"
    line, _ = first_line(tmp_path, source)
    assert line.startswith("task.lua:7: Constraint 'w': field weight")


def test_a_syntax_error(tmp_path):
    line, text = first_line(tmp_path, HEADER + "Constraint{ context = ctx name = 'x' }\n")
    assert line == "task.lua:3: '}' expected near 'name'"
    assert "syntax error" in text


def test_a_runtime_error_in_a_function_gives_the_lines_of_the_calls(tmp_path):
    source = HEADER + "local function helper()\n  return undefined_thing + 1\nend\nhelper()\n"
    line, text = first_line(tmp_path, source)
    assert line == "task.lua:4: attempt to perform arithmetic on a nil value (global 'undefined_thing')"
    assert "task.lua:6:" in text  # the traceback, after the first line


def test_an_error_in_a_library_call_points_at_the_spec_line(tmp_path):
    source = 'require("task_library")\nlocal q = Variable{ context = ctx, name = "q" }\n' \
             'desired_joint_positions(ctx, "bg", { nothing = 0.1 }, 1, 1)\n'
    line, _ = first_line(tmp_path, source)
    assert line.startswith("task.lua:3: getScalarExpr: unknown variable 'nothing'")


def test_the_error_names_the_file_among_several(tmp_path):
    (tmp_path / "robot.lua").write_text(HEADER)
    (tmp_path / "task.lua").write_text("\n\nConstraint{ context = ctx, name = 'x', expr = q }\n")
    with pytest.raises(SpecError) as info:
        load_lua_files([tmp_path / "robot.lua", tmp_path / "task.lua"])
    assert str(info.value).startswith(f"{tmp_path}/task.lua:3: Constraint 'x': the field expr (or model) is required")


def test_a_forgotten_require_is_hinted(tmp_path):
    path = tmp_path / "task.lua"
    path.write_text("Constraint{ context = ctx, expr = time }\n")
    with pytest.raises(SpecError, match=r'Constraint is defined by require\("context"\)'):
        load_lua_files([path])


def test_an_unknown_method_suggests_the_right_one(tmp_path):
    line, text = first_line(tmp_path, HEADER + "ctx:getScalarExp('q')\n")
    assert line == "task.lua:3: a Context has no field or method 'getScalarExp'; did you mean 'getScalarExpr'?"


def test_a_missing_robot_frame_is_named(tmp_path):
    line, _ = first_line(tmp_path, 'require("robot_definitions")\nlocal r = Robot_bimanual{ context = ctx }\n'
                                   'local x = r.leftee\n')
    assert line.startswith("task.lua:3: Robot_bimanual has no frame 'leftee'")


@pytest.mark.parametrize("source, name", [
    ("local u = UrdfExpr()\nu.effortlimits = true", "UrdfExpr:effortlimits"),
    ("local u = UrdfExpr()\nu:setJointsAndConstraintsCallback(function() end)", "UrdfExpr:setJointsAndConstraintsCallback"),
    ("ctx:addOutput('x', 'matlab', q)", "Context:addOutput"),
    ("ctx:setSolverStringProperty('a', 'b')", "Context:setSolverStringProperty"),
    ("q:write_dotfile('a.dot')", "Double:write_dotfile"),
    ("Constraint_old{ context = ctx, expr = q }", "Constraint_old"),
    ("write_expressions_to_dot('a.dot', q)", "write_expressions_to_dot"),
    ("kinematic_chain()", "kinematic_chain"),
])
def test_original_features_that_etasl_lacks_are_refused_by_name(tmp_path, source, name):
    line, _ = first_line(tmp_path, HEADER + source + "\n")
    assert f"{name} is part of the original eTaSL but not supported by etasl yet" in line, line
