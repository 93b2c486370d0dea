"""Spec documents: a Context round-trips through JSON with identical values, derivatives and behaviour,
the text is canonical, and malformed or oversized documents are refused with a clear error."""

from __future__ import annotations

import copy
import json
from typing import Callable

import casadi as ca
import numpy as np
import pytest

from etasl.context import Context
from etasl.controller import TaskController
from etasl.document import (
    BINARY_NODES,
    MAX_BYTES,
    MAX_NODES,
    UNARY_NODES,
    dumps,
    from_document,
    loads,
    to_document,
)
from etasl.errors import SerializationError
from etasl.expr import (
    Double,
    Frame,
    Rotation,
    Twist,
    Vector,
    Wrench,
    atan2,
    conditional,
    cos,
    fmod,
    initial_value,
    make_constant,
    maximum,
    minimum,
    near_zero,
    norm,
    origin,
    rot_x,
    rot_z,
    rotation,
    sin,
    toQuat,
    vector,
)
from etasl.expr.evaluate import expand_aux

# --- a context that uses every part of a spec ------------------------------------------------------


def build_context(with_aux: bool = True) -> Context:
    """Robot and feature variables, every kind of constraint, inputs, outputs, monitors, boxes, groups."""
    ctx = Context()
    q1 = ctx.variable("q1", "robot", initial=0.3)
    q2 = ctx.variable("q2", "robot", initial=-0.2, weight=2.0)
    q3 = ctx.variable("q3", "robot", initial=0.5)
    s = ctx.variable("s", "feature", initial=0.1, weight=1.0 + q1 * q1)
    target = ctx.create_input_channel_scalar("target", 0.4)
    offset = ctx.create_input_channel_vector("offset", [0.1, -0.2, 0.3])
    goal = ctx.create_input_channel_frame("goal", Frame(Rotation.RotZ(0.2), Vector(0.3, 0.1, 0.4)))
    ee = Frame(rot_z(q1) * rot_x(q2), vector(0.3 * cos(q1), 0.3 * sin(q1), q3 + s))

    ctx.constraint(name="sum", expr=q1 + s, target=0.5, K=2.0)
    ctx.constraint(name="upper_only", expr=q2, target_upper=0.8, priority=1)
    ctx.constraint(name="band", expr=q3, target_lower=-1.0, target_upper=target + 0.5 * s)
    ctx.constraint(name="position", expr=origin(ee), target=offset, weight=0.5)
    ctx.constraint(name="orientation", expr=rotation(ee), target=Rotation.RotZ(0.3), K=1.5)
    ctx.constraint(name="pose", expr=ee, target=goal, controller="proportional_saturated", K=3.0, weight=0.1)
    mixed = conditional(q1 - 0.1, atan2(q2, q3 + 2.0), fmod(s, 0.7)) + near_zero(
        q2, 1e-3, minimum(q1, s), maximum(q2, s))
    ctx.constraint(name="mixed", expr=mixed, target_lower=-2.0, target_upper=2.0, weight=0.01)
    if with_aux:
        frozen = q1 - 0.5 * make_constant(q2 * q3) + initial_value(ctx.time, s * 2.0)
        ctx.constraint(name="frozen", expr=frozen, target=0.1)
        nested = make_constant(make_constant(q1) * q2 + s)
        ctx.set_output_expression("frozen_point", make_constant(origin(ee)) + initial_value(ctx.time, offset) * nested)

    with ctx.group("sub"):
        start = ctx.get_start_time()
        ctx.constraint(name="timed", expr=s - 0.1 * (ctx.time - start), target=0.0)
        ctx.monitor(name="timer", expr=ctx.time - start, upper=0.1, actionname="event", argument="e_done")
        ctx.box_constraint("s", lower=-0.5, upper=0.5)
    with ctx.group("idle"):
        ctx.constraint(name="never", expr=q3, target=1.0)
        ctx.monitor(expr=q1, lower=-3.0, actionname="exit")
    ctx.box_constraint("q1", -1.0, 1.0)
    ctx.box_constraint("q2", upper=0.7)

    ctx.set_output_expression("distance", norm(origin(ee)))
    ctx.set_output_expression("point", origin(ee))
    ctx.set_output_expression("orientation", rotation(ee))
    ctx.set_output_expression("pose", ee)
    ctx.set_output_expression("twist", Twist(vector(q1, q2, q3), origin(ee)))
    ctx.set_output_expression("wrench", Wrench(offset, origin(ee)))
    ctx.set_output_expression("quaternion", toQuat(rotation(ee)))
    ctx.activate("sub")
    return ctx


@pytest.fixture(scope="module")
def original() -> Context:
    return build_context()


@pytest.fixture(scope="module")
def loaded(original: Context) -> Context:
    return loads(dumps(original))


# --- numeric comparison helpers --------------------------------------------------------------------


def leaves(ctx: Context) -> list[ca.SX]:
    """Variables, input channel elements and start times, in an order that depends only on names."""
    symbols = [v.symbol for v in ctx.variables.values()]
    symbols += [c.symbols[k] for c in ctx.inputs.values() for k in range(c.symbols.numel())]
    return symbols + [ctx.start_times[g].sx for g in sorted(ctx.start_times)]


def expressions(ctx: Context):
    exprs = [v.weight for v in ctx.variables.values()]
    for r in ctx.rows:
        exprs += [r.model, r.meas, r.weight, *r.controller_lower.params.values(), *r.controller_upper.params.values()]
    return exprs + [m.expr for m in ctx.monitors] + list(ctx.outputs.values())


def evaluator(ctx: Context, parts: list[ca.SX]) -> Callable[[np.ndarray], np.ndarray]:
    function = ca.Function("check", [ca.vertcat(*leaves(ctx))], [ca.vertcat(*parts)])
    return lambda point: np.array(function(point), dtype=float).reshape(-1)


def all_values(ctx: Context) -> Callable[[np.ndarray], np.ndarray]:
    return evaluator(ctx, [expand_aux(ca.vec(ca.densify(e.sx)), e.aux) for e in expressions(ctx)])


def row_jacobians(ctx: Context) -> Callable[[np.ndarray], np.ndarray]:
    columns = ca.vertcat(*(v.symbol for v in ctx.variables_of("robot", "feature")))
    return evaluator(ctx, [expand_aux(ca.vec(ca.jacobian(r.model.sx, columns)), r.model.aux) for r in ctx.rows])


def random_points(ctx: Context, count: int = 5) -> list[np.ndarray]:
    rng = np.random.default_rng(7)
    return [rng.uniform(-1.0, 1.0, len(leaves(ctx))) for _ in range(count)]


# --- round trip ------------------------------------------------------------------------------------


def test_rows_keep_names_priorities_bounds_and_controllers(original: Context, loaded: Context):
    def summary(ctx: Context):
        return [(r.full_name, r.source, r.priority, r.target_lower, r.target_upper,
                 r.controller_lower.kind, r.controller_upper.kind) for r in ctx.rows]

    assert summary(loaded) == summary(original)
    expected = {"band_lower", "band_upper", "upper_only", "pose_rotz", "orientation_rotx"}
    assert {r.name for r in original.rows} >= expected
    assert loaded.constraint_names == original.constraint_names


def test_declarations_round_trip(original: Context, loaded: Context):
    def variables(ctx):
        return [(v.name, v.vartype, v.initial) for v in ctx.variables.values()]

    def inputs(ctx):
        return [(c.name, c.type_name, c.default.tolist(), [c.symbols[k].name() for k in range(c.symbols.numel())])
                for c in ctx.inputs.values()]

    def monitors(ctx):
        return [(m.full_name, m.lower, m.upper, m.actionname, m.argument) for m in ctx.monitors]

    assert variables(loaded) == variables(original)
    assert inputs(loaded) == inputs(original)
    assert monitors(loaded) == monitors(original)
    assert list(loaded.boxes) == list(original.boxes)
    assert list(loaded.groups.known) == list(original.groups.known)
    assert loaded.groups.active == original.groups.active == {"global", "global.sub"}
    assert loaded.frozen  # a loaded spec does not change
    assert sorted(loaded.start_times) == sorted(original.start_times) == ["global.sub"]
    assert {n: e.TYPE for n, e in loaded.outputs.items()} == {n: e.TYPE for n, e in original.outputs.items()}
    assert list(loaded.outputs) == list(original.outputs)
    assert loaded.time is loaded.variables["time"].expr


def test_values_are_identical_at_random_points(original: Context, loaded: Context):
    assert [s.name() for s in leaves(loaded)] == [s.name() for s in leaves(original)]
    before, after = all_values(original), all_values(loaded)
    for point in random_points(original):
        np.testing.assert_array_equal(after(point), before(point))


def test_row_jacobians_are_identical(original: Context, loaded: Context):
    before, after = row_jacobians(original), row_jacobians(loaded)
    for point in random_points(original):
        expected = before(point)
        assert np.count_nonzero(expected) > 10
        np.testing.assert_array_equal(after(point), expected)


def test_auxiliary_nodes_are_rebuilt(original: Context, loaded: Context):
    def kinds(ctx):
        return [[a.symbol.shape for a in r.model.aux] for r in ctx.rows]

    assert kinds(loaded) == kinds(original)
    frozen = next(r for r in loaded.rows if r.name == "frozen")
    assert [a.order for a in frozen.model.aux] == sorted(a.order for a in frozen.model.aux)
    point = loaded.outputs["frozen_point"]
    assert len(point.aux) == 4  # make_constant(origin), initial_value(offset), the nested make_constant pair
    q2 = loaded.variables["q2"].symbol
    # make_constant: no derivative through the auxiliary, but its value is the definition's value
    derivative = expand_aux(ca.jacobian(frozen.model.sx, q2), frozen.model.aux)
    assert evaluator(loaded, [derivative])(np.ones(len(leaves(loaded))))[0] == 0.0


def test_document_text_is_canonical(original: Context, loaded: Context):
    text = dumps(original)
    assert dumps(loaded) == text
    assert dumps(loads(text)) == text
    assert json.loads(text) == to_document(original)


def test_contexts_built_twice_give_the_same_text():
    first, second = build_context(), build_context()
    assert [a.order for a in first.outputs["frozen_point"].aux] != [a.order for a in second.outputs["frozen_point"].aux]
    assert dumps(first) == dumps(second)


def test_floats_round_trip_exactly():
    ctx = Context()
    q = ctx.variable("q", "robot", initial=0.1 + 0.2)
    ctx.constraint(name="c", expr=q * (1 / 3) - 1e-300, target_lower=-0.0, target_upper=float(np.nextafter(1.0, 2.0)))
    ctx.set_output_expression("huge", q * 1.7976931348623157e308)
    loaded = loads(dumps(ctx))
    row = loaded.rows[0]
    assert loaded.variables["q"].initial == 0.1 + 0.2
    assert row.target_upper == np.nextafter(1.0, 2.0)
    assert str(row.target_lower) == "-0.0"
    value = evaluator(loaded, [row.model.sx, loaded.outputs["huge"].sx])(np.array([0.0, 0.7]))
    np.testing.assert_array_equal(value, [0.7 * (1 / 3) - 1e-300, 0.7 * 1.7976931348623157e308])


def test_every_node_type_round_trips():
    ctx = Context()
    x, y = ctx.variable("x", initial=0.3), ctx.variable("y", initial=0.7)
    for name, op in UNARY_NODES.items():
        ctx.set_output_expression(name, Double(ca.SX.unary(op, x.sx)))
    for name, op in BINARY_NODES.items():
        second = ca.SX(2.5) if name == "constpow" else y.sx
        ctx.set_output_expression(name, Double(ca.SX.binary(op, x.sx, second)))
    doc = to_document(ctx)
    used = {node[0] for node in doc["graph"]["nodes"]}
    assert used >= set(UNARY_NODES) | set(BINARY_NODES)
    loaded = from_document(doc)
    for point in ([0.3, 0.7], [0.9, -0.4], [-0.5, 0.0]):
        point = np.array([0.0, *point])
        before = evaluator(ctx, [e.sx for e in ctx.outputs.values()])(point)
        np.testing.assert_array_equal(evaluator(loaded, [e.sx for e in loaded.outputs.values()])(point), before)


def test_controller_gives_identical_joint_velocities():
    # without make_constant / initial_value nodes: the controller's handling of those is checked elsewhere
    original = build_context(with_aux=False)
    loaded = loads(dumps(original))

    def run(ctx: Context):
        controller = TaskController(ctx)
        q = controller.joint_positions
        velocities, events = [], []
        for _ in range(50):
            result = controller.tick(0.01)
            assert result.ok, result.message
            velocities.append(result.joint_velocities.copy())
            events += [e.name for e in result.events]
            q = q + result.joint_velocities * 0.01
            controller.set_joint_positions(q)
        return np.array(velocities), events

    (expected, expected_events), (actual, actual_events) = run(original), run(loaded)
    assert np.abs(expected).max() > 1e-3
    np.testing.assert_array_equal(actual, expected)
    assert actual_events == expected_events == ["sub.e_done"]


# --- refusals --------------------------------------------------------------------------------------


def small_context() -> Context:
    ctx = Context()
    q = ctx.variable("q", "robot", initial=0.2)
    ctx.constraint(name="c", expr=q * q + make_constant(q), target=0.5)
    return ctx


@pytest.fixture()
def doc() -> dict:
    return copy.deepcopy(SMALL_DOC)


SMALL_DOC = to_document(small_context())


def refused(document, *fragments: str, **limits) -> str:
    with pytest.raises(SerializationError) as info:
        if isinstance(document, (str, bytes)):
            loads(document, **limits)
        else:
            from_document(document, **limits)
    message = str(info.value)
    for fragment in fragments:
        assert fragment in message, message
    return message


def first_operation(doc: dict) -> int:
    return next(i for i, node in enumerate(doc["graph"]["nodes"]) if node[0] not in ("const", "symbol"))


def test_small_document_loads(doc: dict):
    assert dumps(from_document(doc)) == dumps(small_context())


@pytest.mark.parametrize("text, fragments", [
    ("{not json", ("not valid JSON", "line 1 column 2")),
    ("[1, 2]", ("the document: expected an object",)),
    ('{"format": "a", "format": "b"}', ("'format' twice",)),
    (b"\xff\xfe", ("not UTF-8",)),
    ("[" * 200_000, ("nested too deeply",)),
])
def test_malformed_text_is_refused(text, fragments):
    refused(text, *fragments)


def test_bare_nan_is_refused(doc: dict):
    text = json.dumps(doc).replace('"initial": 0.2', '"initial": NaN')
    refused(text, "NaN")


def test_wrong_format_and_version_are_refused(doc: dict):
    refused({**doc, "format": "pickle"}, "format: expected 'etasl-spec'", "'pickle'")
    refused({**doc, "version": 2}, "version", "2")
    refused({**doc, "version": True}, "version")


@pytest.mark.parametrize("node_type", ["system", "exec", "eval", "__import__", "call"])
def test_unknown_node_type_is_refused(doc: dict, node_type: str, tmp_path):
    marker = tmp_path / "executed"
    k = first_operation(doc)
    doc["graph"]["nodes"][k] = [node_type, f"open({str(marker)!r}, 'w')"]
    refused(doc, f"graph.nodes[{k}]", f"unknown node type {node_type!r}")
    assert not marker.exists()


def test_forward_reference_is_refused(doc: dict):
    k = first_operation(doc)
    doc["graph"]["nodes"][k] = ["mul", 0, k]
    refused(doc, f"graph.nodes[{k}]", f"argument 2 = {k} refers forward")


def test_out_of_range_argument_is_refused(doc: dict):
    k = first_operation(doc)
    doc["graph"]["nodes"][k] = ["sin", 10_000]
    refused(doc, f"graph.nodes[{k}]", "argument 1 = 10000 is out of range")


def test_out_of_range_symbol_is_refused(doc: dict):
    k = next(i for i, node in enumerate(doc["graph"]["nodes"]) if node[0] == "symbol")
    doc["graph"]["nodes"][k] = ["symbol", 99]
    refused(doc, f"graph.nodes[{k}]", "symbol index 99 out of range")


def test_out_of_range_expression_node_is_refused(doc: dict):
    doc["constraints"][0]["model"]["nodes"] = [12345]
    refused(doc, "constraints[0].model: node 12345 out of range")


def test_too_many_nodes_is_refused(doc: dict):
    refused(doc, "graph.nodes", "limit is 3", max_nodes=3)
    doc["graph"]["nodes"] = [["const", 0.0]] * (MAX_NODES + 1)
    refused(doc, f"{MAX_NODES + 1} nodes", f"limit is {MAX_NODES}")


def test_too_large_text_is_refused(doc: dict):
    text = json.dumps(doc)
    refused(text, "too large", f"limit is {len(text) - 1}", max_bytes=len(text) - 1)
    refused(" " * (MAX_BYTES + 1), "too large")


def test_auxiliary_that_uses_itself_is_refused(doc: dict):
    symbol = doc["graph"]["symbols"].index(["aux", 0, 0])
    node = doc["graph"]["nodes"].index(["symbol", symbol])
    doc["auxiliaries"][0]["definition"]["nodes"] = [node]
    refused(doc, "auxiliaries[0].definition: uses auxiliary 0, which is not defined before it")


MUTATIONS: list[tuple[str, Callable[[dict], None], str]] = [
    ("missing field", lambda d: d["variables"][1].pop("vartype"),
     "variables[1]: missing field 'vartype'; valid fields: name, vartype"),
    ("unknown field", lambda d: d["variables"][1].update(shell="rm -rf /"),
     "variables[1]: unknown field 'shell'; valid fields"),
    ("misspelled top-level field", lambda d: d.update(monitor=d.pop("monitors")),
     "the document: unknown field 'monitor'; did you mean 'monitors'?"),
    ("node index not an integer", lambda d: d["constraints"][0]["model"]["nodes"].__setitem__(0, "1"),
     "constraints[0].model.nodes[0] = '1': expected an integer"),
    ("unknown controller parameter",
     lambda d: d["constraints"][0]["controller_lower"]["params"].update(gain=d["constraints"][0]["weight"]),
     "constraints[0].controller_lower.params: unknown field 'gain'; valid fields of a proportional controller: K"),
    ("wrong type", lambda d: d["variables"][1].update(name=5), "variables[1].name = 5: expected a string"),
    ("unknown vartype", lambda d: d["variables"][1].update(vartype="joint"), "unknown vartype 'joint'"),
    ("duplicate variable", lambda d: d["variables"].append(copy.deepcopy(d["variables"][1])), "variables[2]"),
    ("duplicate row", lambda d: d["constraints"].append(copy.deepcopy(d["constraints"][0])),
     "constraints[1]: Constraint 'c': its row global.c has the name of an existing constraint row"),
    ("unknown group", lambda d: d["constraints"][0].update(group="global.nowhere"), "constraints[0].group"),
    ("wrong expression type", lambda d: d["constraints"][0]["model"].update(type="Vector"),
     "constraints[0].model.nodes: a Vector has 3 elements"),
    ("unknown controller", lambda d: d["constraints"][0]["controller_lower"].update(kind="pid"),
     "unknown controller 'pid'"),
    ("bad symbol", lambda d: d["graph"]["symbols"].append(["file", "/etc/passwd"]), "graph.symbols[3]"),
    ("undeclared variable", lambda d: d["graph"]["symbols"].__setitem__(1, ["variable", "ghost"]), "'ghost'"),
    ("NaN bound", lambda d: d["constraints"][0].update(target_lower="nan"),
     "constraints[0].target_lower: Constraint 'c': field target_lower is NaN"),
    ("infinite initial", lambda d: d["variables"][1].update(initial="inf"),
     "variables[1]: Variable 'q': field initial = inf must be finite"),
    ("node not an array", lambda d: d["graph"]["nodes"].__setitem__(0, {"op": "add"}),
     "graph.nodes[0]: a node is an array"),
    ("wrong arity", lambda d: d["graph"]["nodes"].__setitem__(first_operation(d), ["sin", 0, 0]),
     "takes 1 argument(s)"),
    ("unknown aux kind", lambda d: d["auxiliaries"][0].update(kind="lambda"), "auxiliaries[0].kind: unknown kind"),
    ("time not first", lambda d: d["variables"].reverse(), "variables[0]: the first variable must be 'time'"),
]


@pytest.mark.parametrize("mutate, fragment", [m[1:] for m in MUTATIONS], ids=[m[0] for m in MUTATIONS])
def test_invalid_documents_are_refused(doc: dict, mutate, fragment: str):
    mutate(doc)
    refused(doc, fragment)
