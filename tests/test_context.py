"""etasl.context: a bad specification gives a clear error (naming the item, the field and the value);
a good one gives the defaults, row names and groups of the original eTaSL."""

from __future__ import annotations

import math

import casadi as ca
import pytest

from etasl.context import Context
from etasl.errors import SpecError
from etasl.expr import Double, constant, frame, rot_x, rot_z, sin, vector


@pytest.fixture
def ctx() -> Context:
    return Context()


@pytest.fixture
def q(ctx: Context) -> Double:
    return ctx.variable("q", vartype="robot")


def ghost() -> Double:
    """An expression of a symbol that no context declared."""
    return Double(ca.SX.sym("ghost"))


def rows_of(ctx: Context, source: str):
    return [r for r in ctx.rows if r.source == source]


def value(e: Double) -> float:
    return float(e.value())


def refused(fn, *fragments: str) -> SpecError:
    with pytest.raises(SpecError) as info:
        fn()
    message = str(info.value)
    for fragment in fragments:
        assert fragment in message, f"{fragment!r} not in {message!r}"
    return info.value


# --- Constraint{}: refused input ------------------------------------------------------------------
def test_unknown_field_is_refused_by_name(ctx, q):
    refused(lambda: ctx.constraint(name="c", expr=q, traget=1.0), "'c'", "unknown field 'traget'", "did you mean 'target'?")


def test_missing_expr_is_refused(ctx):
    refused(lambda: ctx.constraint(name="c", target=1.0), "'c'", "expr")


def test_target_together_with_target_lower_is_refused(ctx, q):
    refused(lambda: ctx.constraint(name="c", expr=q, target=1.0, target_lower=0.0), "'c'", "target", "target_lower")


def test_target_lower_above_target_upper_is_refused(ctx, q):
    refused(lambda: ctx.constraint(name="c", expr=q, target_lower=2.0, target_upper=1.0),
            "'c'", "target_lower = 2.0", "target_upper = 1.0")


def test_negative_gain_is_refused(ctx, q):
    refused(lambda: ctx.constraint(name="c", expr=q, K=-1.0), "'c'", "K = -1.0", ">= 0")


def test_negative_one_sided_gain_is_refused_naming_its_field(ctx, q):
    refused(lambda: ctx.constraint(name="c", expr=q, target_lower=0.0, K_lower=-2.0), "'c'", "K_lower = -2.0")
    refused(lambda: ctx.constraint(name="d", expr=q, target_upper=0.0, K_upper=-3.0), "'d'", "K_upper = -3.0")


def test_non_finite_gain_is_refused(ctx, q):
    refused(lambda: ctx.constraint(name="c", expr=q, K=math.inf), "'c'", "K")
    refused(lambda: ctx.constraint(name="d", expr=q, target_lower=0.0, K_upper=math.nan), "'d'", "K_upper")


@pytest.mark.parametrize("priority", [3, -1, 1.5, "1", True])
def test_priority_outside_0_1_2_is_refused(ctx, q, priority):
    refused(lambda: ctx.constraint(name="c", expr=q, priority=priority), "'c'", f"priority = {priority!r}", "0", "2")


@pytest.mark.parametrize("weight", [-1.0, math.nan, math.inf])
def test_negative_or_non_finite_weight_is_refused(ctx, q, weight):
    refused(lambda: ctx.constraint(name="c", expr=q, weight=weight), "'c'", f"weight = {weight}")


def test_nan_target_is_refused(ctx, q):
    refused(lambda: ctx.constraint(name="c", expr=q, target=math.nan), "'c'", "target", "NaN")
    refused(lambda: ctx.constraint(name="d", expr=q, target_lower=math.nan), "'d'", "target_lower", "NaN")
    refused(lambda: ctx.constraint(name="e", expr=q, target=math.inf), "'e'", "target")


def test_duplicate_constraint_name_in_one_group_is_refused(ctx, q):
    ctx.constraint(name="c", expr=q)
    refused(lambda: ctx.constraint(name="c", expr=q, target=1.0), "'c'", "exists already", "global")
    assert len(rows_of(ctx, "c")) == 1


def test_same_constraint_name_in_different_groups_is_allowed(ctx, q):
    ctx.constraint(name="c", expr=q)
    with ctx.group("a"):
        assert ctx.constraint(name="c", expr=q) == "global.a.c"
    with ctx.group("b"):
        assert ctx.constraint(name="c", expr=q) == "global.b.c"
    assert sorted(r.full_name for r in ctx.rows) == ["global.a.c", "global.b.c", "global.c"]


def test_constraint_whose_row_name_is_taken_is_refused(ctx, q):
    ctx.constraint(name="p", expr=vector(q, q, q))
    refused(lambda: ctx.constraint(name="p_x", expr=q), "'p_x'", "global.p_x")
    assert [r.name for r in ctx.rows] == ["p_x", "p_y", "p_z"]


@pytest.mark.parametrize("name", ["", 5])
def test_constraint_name_must_be_a_non_empty_string(ctx, q, name):
    refused(lambda: ctx.constraint(name=name, expr=q), "name", repr(name))


def test_expr_given_as_a_string_is_refused(ctx, q):
    refused(lambda: ctx.constraint(name="c", expr="q"), "'c'", "expr", "str")


def test_vector_constraint_with_bounds_is_refused(ctx, q):
    refused(lambda: ctx.constraint(name="v", expr=vector(q, q, q), target_lower=0.0), "'v'", "Vector", "target")


def test_vector_constraint_with_scalar_target_is_refused(ctx, q):
    refused(lambda: ctx.constraint(name="v", expr=vector(q, q, q), target=q), "'v'", "Vector", "Double")


def test_frame_constraint_with_one_sided_gain_is_refused(ctx, q):
    refused(lambda: ctx.constraint(name="f", expr=frame(rot_z(q)), K_lower=1.0), "'f'", "Frame", "K_lower")


def test_model_and_meas_of_different_types_are_refused(ctx, q):
    refused(lambda: ctx.constraint(name="m", model=q, meas=vector(q, q, q)), "'m'", "Double", "Vector")


def test_expr_together_with_model_is_refused(ctx, q):
    refused(lambda: ctx.constraint(name="m", expr=q, model=q), "'m'", "expr", "model")


def test_unknown_controller_is_refused(ctx, q):
    refused(lambda: ctx.constraint(name="c", expr=q, controller="pid"), "'c'", "pid", "proportional")


def test_undeclared_variable_in_expr_is_refused(ctx, q):
    refused(lambda: ctx.constraint(name="c", expr=q + ghost()), "'c'", "ghost", "not declared")
    assert ctx.rows == []


@pytest.mark.parametrize("field", ["meas", "weight", "K", "target", "target_lower"])
def test_undeclared_variable_in_any_field_is_refused(ctx, q, field):
    fields = {"name": "c", "expr": q, field: ghost()}
    if field == "meas":
        fields = {"name": "c", "model": q, "meas": q + ghost()}
    named = {"meas": "field meas", "weight": "field weight", "K": "field K"}.get(field, "'c'")
    refused(lambda: ctx.constraint(**fields), "'c'", "ghost", named)  # checked at once, named by field
    assert ctx.rows == []


def test_refused_constraint_leaves_no_trace(ctx, q):
    refused(lambda: ctx.constraint(name="c", expr=q, K=-1.0))
    assert ctx.rows == [] and ctx.constraint_names == set()
    assert ctx.constraint(name="c", expr=q) == "global.c"


# --- Variable{} -----------------------------------------------------------------------------------
def test_duplicate_variable_is_refused(ctx, q):
    refused(lambda: ctx.variable("q"), "'q'", "exists already")
    refused(lambda: ctx.variable("time"), "'time'", "exists already")


def test_unknown_vartype_is_refused(ctx):
    refused(lambda: ctx.variable("z", vartype="robott"), "'z'", "robott", "robot", "feature")
    assert not ctx.has_variable("z")


@pytest.mark.parametrize("weight", [-1.0, math.nan])
def test_negative_or_nan_variable_weight_is_refused(ctx, weight):
    refused(lambda: ctx.variable("z", weight=weight), "'z'", "weight")
    assert not ctx.has_variable("z")


def test_non_finite_variable_initial_is_refused(ctx):
    refused(lambda: ctx.variable("z", initial=math.nan), "'z'", "initial")


def test_variable_weight_of_undeclared_symbol_is_refused(ctx):
    refused(lambda: ctx.variable("z", weight=ghost()), "'z'", "ghost")


def test_variable_defaults_are_feature_initial_0_weight_1(ctx):
    ctx.variable("f")
    var = ctx.variables["f"]
    assert (var.vartype, var.initial, value(var.weight)) == ("feature", 0.0, 1.0)


def test_unknown_variable_name_lookup_is_refused(ctx, q):
    assert ctx.get_scalar_expr("q") is q
    refused(lambda: ctx.get_scalar_expr("r"), "'r'")
    refused(lambda: ctx.set_initial_scalar_values({"r": 1.0}), "'r'")


# --- BoxConstraint{}, VelocityConstraint{}, Monitor{} ---------------------------------------------
def test_box_constraint_on_unknown_variable_is_refused(ctx, q):
    refused(lambda: ctx.box_constraint("r", -1.0, 1.0), "'r'", "unknown variable")


def test_box_constraint_with_lower_above_upper_is_refused(ctx, q):
    refused(lambda: ctx.box_constraint("q", 1.0, -1.0), "'q'", "lower = 1.0", "upper = -1.0")
    refused(lambda: ctx.box_constraint("q", math.nan, 1.0), "'q'", "lower")
    assert ctx.boxes == []


def test_box_constraint_defaults_to_no_bounds(ctx, q):
    ctx.box_constraint("q", upper=0.5)
    box = ctx.boxes[0]
    assert (box.name, box.group, box.var_name, box.lower, box.upper) == ("box1", "global", "q", -math.inf, 0.5)


def test_velocity_constraint_with_bad_target_velocity_is_refused(ctx, q):
    refused(lambda: ctx.velocity_constraint(q, name="v", target_velocity=math.nan), "'v'", "target_velocity")
    refused(lambda: ctx.velocity_constraint(q, name="w", target_velocity="fast"), "'w'", "target_velocity")
    refused(lambda: ctx.velocity_constraint(vector(q, q, q), name="x"), "'x'", "Double")


def test_velocity_constraint_is_a_pure_feedforward_row(ctx, q):
    assert ctx.velocity_constraint(q, target_velocity=0.5) == "global.velocityconstraint_1"
    (row,) = ctx.rows
    assert value(row.controller_lower.params["K"]) == 0.0
    assert (row.priority, value(row.weight), row.target_lower, row.target_upper) == (2, 1.0, 0.0, 0.0)
    assert float(row.model.value({"q": 1.0, "time": 2.0})) == pytest.approx(1.0 - 0.5 * 2.0)


def test_monitor_without_bounds_is_refused(ctx, q):
    refused(lambda: ctx.monitor(q, "event", name="m"), "'m'", "lower", "upper")


@pytest.mark.parametrize("actionname", ["", None, 3])
def test_monitor_without_actionname_is_refused(ctx, q, actionname):
    refused(lambda: ctx.monitor(q, actionname, name="m", lower=0.0), "'m'", "actionname")


def test_monitor_with_lower_above_upper_is_refused(ctx, q):
    refused(lambda: ctx.monitor(q, "event", name="m", lower=1.0, upper=0.0), "'m'", "lower = 1.0", "upper = 0.0")
    assert ctx.monitors == []


def test_monitor_of_non_scalar_or_undeclared_expression_is_refused(ctx, q):
    refused(lambda: ctx.monitor(vector(q, q, q), "event", name="m", lower=0.0), "'m'", "Double")
    refused(lambda: ctx.monitor(q + ghost(), "event", name="n", lower=0.0), "'n'", "ghost")


def test_duplicate_monitor_in_one_group_is_refused(ctx, q):
    ctx.monitor(q, "event", name="m", lower=0.0)
    refused(lambda: ctx.monitor(q, "event", name="m", upper=0.0), "'m'", "exists already")
    with ctx.group("g"):
        assert ctx.monitor(q, "event", name="m", upper=0.0) == "global.g.m"


def test_monitor_defaults(ctx, q):
    assert ctx.monitor(q, "event", lower=0.0) == "global.monitor1"
    assert ctx.monitor(q, "exit", upper=1.0) == "global.monitor2"
    first, second = ctx.monitors
    assert (first.lower, first.upper, first.argument) == (0.0, math.inf, "")
    assert (second.lower, second.upper) == (-math.inf, 1.0)


# --- inputs and outputs ---------------------------------------------------------------------------
def test_input_channels_of_each_type_have_their_defaults(ctx):
    s = ctx.create_input_channel_scalar("s", 2.5)
    v = ctx.create_input_channel_vector("v")
    f = ctx.create_input_channel_frame("f")
    assert (s.TYPE, v.TYPE, f.TYPE) == ("Double", "Vector", "Frame")
    assert list(ctx.inputs["s"].default) == [2.5]
    assert list(ctx.inputs["v"].default) == [0.0, 0.0, 0.0]
    assert ctx.inputs["f"].default.size == 12


def test_bad_input_channels_and_outputs_are_refused(ctx, q):
    s = ctx.create_input_channel_scalar("s", 1.0)
    assert ctx.create_input_channel_scalar("s", 2.0) is s and list(ctx.inputs["s"].default) == [1.0]
    refused(lambda: ctx.create_input_channel_vector("s"), "'s'", "of type Scalar exists already")
    refused(lambda: ctx.create_input_channel("Matrix", "m"), "Matrix")
    ctx.set_output_expression("o", q)
    ctx.set_output_expression("p0", q)
    ctx.set_output_expression("o", 2.0 * q)  # replaces, in its place
    assert list(ctx.outputs) == ["o", "p0"] and ctx.outputs["o"].value({"q": 1.0}) == 2.0
    refused(lambda: ctx.set_output_expression("p", 1.0), "'p'", "expression")
    refused(lambda: ctx.set_output_expression("g", ghost()), "'g'", "ghost")


def test_input_channel_may_be_used_in_a_constraint(ctx, q):
    s = ctx.create_input_channel_scalar("s")
    ctx.constraint(name="c", expr=q - s)
    assert len(ctx.rows) == 1


# --- defaults and row expansion -------------------------------------------------------------------
def test_constraint_defaults_are_K_4_weight_1_priority_2(ctx, q):
    ctx.constraint(name="c", expr=q)
    (row,) = ctx.rows
    assert value(row.controller_lower.params["K"]) == 4.0
    assert value(row.controller_upper.params["K"]) == 4.0
    assert (value(row.weight), row.priority) == (1.0, 2)
    assert (row.target_lower, row.target_upper, row.controller_lower.kind) == (0.0, 0.0, "proportional")


def test_default_constraint_names_are_numbered(ctx, q):
    assert ctx.constraint(expr=q) == "global.no_name1"
    assert ctx.constraint(expr=q) == "global.no_name2"


def test_one_sided_gains_apply_to_their_side_only(ctx, q):
    ctx.constraint(name="c", expr=q, target_lower=-1.0, target_upper=1.0, K=3.0, K_upper=7.0)
    (row,) = ctx.rows
    assert value(row.controller_lower.params["K"]) == 3.0
    assert value(row.controller_upper.params["K"]) == 7.0


def test_scalar_with_numeric_bounds_is_one_row(ctx, q):
    ctx.constraint(name="c", expr=q, target_lower=-1.0, target_upper=2.0)
    ctx.constraint(name="d", expr=q, target_upper=1e20, target_lower=0.5)
    c, d = ctx.rows
    assert (c.name, c.target_lower, c.target_upper) == ("c", -1.0, 2.0)
    assert (d.name, d.target_lower, d.target_upper) == ("d", 0.5, math.inf)


def test_expression_bounds_give_lower_and_upper_rows(ctx, q):
    ctx.constraint(name="c", expr=q, target_lower=sin(ctx.time), target_upper=2.0)
    ctx.constraint(name="d", expr=q, target_upper=sin(ctx.time))
    assert [(r.name, r.target_lower, r.target_upper) for r in ctx.rows] == [
        ("c_lower", 0.0, math.inf), ("c_upper", -math.inf, 2.0), ("d_upper", -math.inf, 0.0)]
    lower = ctx.rows[0]
    assert float(lower.model.value({"q": 1.0, "time": 0.5})) == pytest.approx(1.0 - math.sin(0.5))


def test_expression_target_moves_into_the_model(ctx, q):
    ctx.constraint(name="c", expr=q, target=2.0 * ctx.time)
    (row,) = ctx.rows
    assert (row.target_lower, row.target_upper) == (0.0, 0.0)
    assert float(row.model.value({"q": 3.0, "time": 1.0})) == pytest.approx(1.0)


def test_vector_constraint_expands_to_x_y_z_rows(ctx, q):
    ctx.constraint(name="p", expr=vector(q, 2.0 * q, 3.0 * q), target=vector(1.0, 1.0, 1.0))
    rows = ctx.rows
    assert [r.name for r in rows] == ["p_x", "p_y", "p_z"]
    assert [float(r.model.value({"q": 1.0})) for r in rows] == pytest.approx([0.0, 1.0, 2.0])


def test_rotation_constraint_expands_to_rotation_vector_rows(ctx, q):
    ctx.constraint(name="r", expr=rot_z(q), target=rot_z(constant(0.25)))
    rows = ctx.rows
    assert [r.name for r in rows] == ["r_rotx", "r_roty", "r_rotz"]
    assert [float(r.model.value({"q": 1.0})) for r in rows] == pytest.approx([0.0, 0.0, 0.75])


def test_frame_constraint_expands_to_six_rows(ctx, q):
    ctx.constraint(name="f", expr=frame(rot_x(q), vector(q, 0.0, 0.0)), K=2.0, weight=3.0, priority=1)
    rows = ctx.rows
    assert [r.name for r in rows] == ["f_x", "f_y", "f_z", "f_rotx", "f_roty", "f_rotz"]
    assert all((r.priority, value(r.weight), value(r.controller_lower.params["K"])) == (1, 3.0, 2.0) for r in rows)
    values = [float(r.model.value({"q": 0.5})) for r in rows]
    assert values == pytest.approx([0.5, 0.0, 0.0, 0.5, 0.0, 0.0])
    assert {r.source for r in rows} == {"f"}


# --- groups ---------------------------------------------------------------------------------------
def test_nested_groups_give_dotted_names(ctx, q):
    with ctx.group("a") as a:
        with ctx.group("b") as b:
            name = ctx.constraint(name="c", expr=q)
            assert ctx.group_name() == "global.a.b"
        assert ctx.group_name() == "global.a"
    assert (a, b, name, ctx.group_name()) == ("global.a", "global.a.b", "global.a.b.c", "global")
    assert ctx.rows[0].group == "global.a.b"


def test_push_and_pop_group(ctx, q):
    assert ctx.push_group("a") == "global.a"
    ctx.monitor(q, "event", name="m", lower=0.0)
    assert ctx.pop_group() == "global.a"
    assert ctx.monitors[0].full_name == "global.a.m"


def test_pop_group_at_global_is_refused(ctx):
    refused(lambda: ctx.pop_group(), "global")
    assert ctx.group_name() == "global"


def test_bad_group_name_is_refused(ctx):
    refused(lambda: ctx.push_group("a.b"), "'a.b'")
    refused(lambda: ctx.push_group(""), "''")


def test_only_global_is_active_at_start(ctx):
    ctx.push_group("a")
    ctx.pop_group()
    assert ctx.active_group_names() == ["global"]


def test_activate_cmd_activates_and_deactivates(ctx):
    for name in ("a", "b"):
        with ctx.group(name):
            pass
    ctx.activate_cmd("+a +b")
    assert ctx.active_group_names() == ["global", "global.a", "global.b"]
    ctx.activate_cmd("+global.a -b")
    assert ctx.active_group_names() == ["global", "global.a"]
    ctx.activate_cmd("-a;+b,+a")
    assert ctx.active_group_names() == ["global", "global.a", "global.b"]


def test_activate_cmd_resolves_nested_names_without_global(ctx):
    with ctx.group("a"):
        with ctx.group("b"):
            pass
    ctx.activate_cmd("+a.b")
    assert ctx.active_group_names() == ["global", "global.a.b"]


def test_activate_cmd_prefix_deactivates_matching_groups(ctx):
    for name in ("move1", "move2", "other"):
        with ctx.group(name):
            pass
    ctx.activate_cmd("+move1 +move2 +other")
    ctx.activate_cmd("-move*")
    assert ctx.active_group_names() == ["global", "global.other"]
    ctx.activate_cmd("-*")
    assert ctx.active_group_names() == []


def test_activate_cmd_with_unknown_group_changes_nothing(ctx):
    with ctx.group("a"):
        pass
    refused(lambda: ctx.activate_cmd("+a +nosuch"), "'nosuch'", "global.a")
    refused(lambda: ctx.activate_cmd("-global -nosuch"), "'nosuch'")
    assert ctx.active_group_names() == ["global"]


@pytest.mark.parametrize(("cmd", "token"), [("a", "'a'"), ("+a *b", "'*b'"), ("+", "'+'"), ("-", "'-'"),
                                            ("+a ++", "'+'")])
def test_activate_cmd_with_malformed_token_changes_nothing(ctx, cmd, token):
    with ctx.group("a"):
        pass
    refused(lambda: ctx.activate_cmd(cmd), token)
    assert ctx.active_group_names() == ["global"]


def test_activate_cmd_needs_a_string(ctx):
    refused(lambda: ctx.activate_cmd(["+global"]), "string")


def test_activation_sets_the_group_start_time_from_the_run_clock(ctx):
    from etasl.run import Run

    with ctx.group("g"):
        start = ctx.get_start_time()
    run = Run.start(ctx.freeze())
    assert run.start_times["global.g"] == 0.0
    run.clock = 2.5
    run.activate_cmd("+g")
    assert run.start_times["global.g"] == 2.5
    run.clock = 4.0
    run.activate_cmd("-g")
    assert run.start_times["global.g"] == 2.5
    run.activate_cmd("+g")
    assert run.start_times["global.g"] == 4.0
    assert ctx.active_group_names() == ["global"]  # the spec keeps its initial groups
    assert ctx.get_start_time("g") is start
    assert ctx.get_start_time("global.g") is start


def test_start_time_may_be_used_in_a_constraint(ctx, q):
    with ctx.group("g"):
        ctx.constraint(name="c", expr=q - (ctx.time - ctx.get_start_time()))
    assert ctx.rows[0].model.dependencies() == {"q", "time", "start_time:global.g"}


def test_start_time_of_unknown_group_is_refused(ctx):
    refused(lambda: ctx.get_start_time("nosuch"), "'nosuch'")


def test_finish_status(ctx):
    assert not ctx.get_finish_status()
    ctx.set_finish_status()
    assert ctx.get_finish_status()
    ctx.clear_finish_status()
    assert not ctx.get_finish_status()


def test_an_output_named_like_a_state_column_gets_a_column_of_its_own():
    from etasl.sim import simulate

    ctx = Context()
    q = ctx.variable("q", vartype="robot")
    ctx.constraint(name="c", expr=q - ctx.time)
    ctx.set_output_expression("time", ctx.time)
    ctx.set_output_expression("twice", 2.0 * q)
    trace = simulate(ctx, 0.05, 0.01)
    assert trace.columns == ["time", "q", "output:time", "twice"]
    assert list(trace.column("output:time")) == list(trace.column("time"))


def test_an_input_default_that_is_not_finite_is_refused(ctx):
    refused(lambda: ctx.create_input_channel_scalar("s", math.inf), "'s'", "finite")
    refused(lambda: ctx.create_input_channel_vector("v", [0.0, math.nan, 0.0]), "'v'", "finite")
