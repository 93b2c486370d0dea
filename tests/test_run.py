"""The task as written (Spec) and the task as it runs (Run): group switches, restarts, errors and
robot limits behave as a running robot needs them to."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from etasl.context import Context
from etasl.controller import ControllerSettings, TaskController
from etasl.document import dumps, loads
from etasl.errors import SpecError
from etasl.expr import constant, initial_value, sqrt
from etasl.fsm import Statechart, activate, build, state, trans
from etasl.fsm.coordinator import Coordinator
from etasl.groups import ROOT
from etasl.robot import UrdfExpr
from etasl.sim import simulate

DT = 0.01


def run(c: TaskController, n: int) -> list:
    results = []
    for _ in range(n):
        result = c.tick(DT)
        c.set_joint_positions(c.joint_positions + result.joint_velocities * DT)
        results.append(result)
    return results


# --- 1. Spec and Run --------------------------------------------------------------------------------
def positioning() -> Context:
    ctx = Context()
    q = ctx.variable("q", vartype="robot", initial=0.2)
    ctx.monitor(ctx.time, "activate", name="go", upper=0.5, argument="+back")
    ctx.monitor(q, "exit", name="done", lower=-0.3, argument="e_done")
    with ctx.group("back"):
        ctx.constraint(name="down", expr=q + ctx.time - ctx.get_start_time(), priority=1)
    ctx.constraint(name="up", expr=q, target=1.0)
    return ctx


def test_running_a_spec_twice_gives_the_same_run_and_leaves_the_spec_as_written():
    ctx = positioning()
    before = dumps(ctx)
    first, second = simulate(ctx, 5.0, DT), simulate(ctx, 5.0, DT)
    assert first.finished and second.finished and first.events == second.events
    assert first.rows == second.rows
    assert dumps(ctx) == before and ctx.active_group_names() == ["global"] and not ctx.get_finish_status()


def test_a_running_spec_is_frozen_and_says_how_to_switch_groups():
    ctx = positioning()
    c = TaskController(ctx)
    with pytest.raises(SpecError, match="frozen"):
        ctx.constraint(name="late", expr=ctx.time)
    with pytest.raises(SpecError, match="controller.activate_cmd"):
        ctx.activate_cmd("+back")
    c.activate_cmd("+back")
    assert c.active_group_names() == ["global", "global.back"] and ctx.active_group_names() == ["global"]


def test_two_controllers_of_one_spec_do_not_share_their_runs():
    ctx = positioning()
    a, b = TaskController(ctx), TaskController(ctx)
    trajectory_a = [r.joint_velocities.tolist() for r in run(a, 80)]  # a's monitor switches its groups at 0.5 s
    assert a.active_group_names() == ["global", "global.back"] and a.run.start_times["global.back"] == pytest.approx(0.5)
    assert b.active_group_names() == ["global"] and b.run.start_times["global.back"] == 0.0 and b.time == 0.0
    assert [r.joint_velocities.tolist() for r in run(b, 80)] == trajectory_a


def test_specs_from_python_lua_and_documents_are_frozen_specs_of_one_kind(tmp_path):
    from etasl.lua import load_lua_files
    from etasl.spec import Spec

    (tmp_path / "task.lua").write_text('require("context")\n'
                                       'local q = Variable{context = ctx, name = "q", vartype = "robot"}\n'
                                       'Constraint{context = ctx, name = "c", expr = q, target = 1}\n')
    from_lua = load_lua_files([tmp_path / "task.lua"])
    from_document = loads(dumps(from_lua))
    assert isinstance(from_lua, Spec) and isinstance(from_document, Spec) and from_document.frozen
    TaskController(from_lua)
    assert from_lua.frozen and dumps(from_lua) == dumps(from_document)


def test_two_service_contexts_of_one_upload_run_the_same():
    from etasl.service.context_runner import BuildRequest, ContextRuntime
    from etasl.service.protocol import SpecFile
    from etasl.service.settings import ContextSettings

    text = ('require("context")\nlocal q = Variable{context = ctx, name = "q", vartype = "robot", initial = 0.1}\n'
            'Constraint{context = ctx, name = "c", expr = q - initial_value(time, q) - 0.5 * time}\n')
    runs = []
    for name in ("a", "b"):
        runtime = ContextRuntime(BuildRequest(name, (SpecFile("task.lua", text),), ContextSettings()))
        runtime.start({}, True)
        for _ in range(50):
            runtime.tick(DT)
        runs.append(runtime.positions())
    assert runs[0] == runs[1] and runs[0]["q"] == pytest.approx(0.1 + 0.5 * 0.5, abs=0.01)


# --- 2. initial_value is frozen when its constraint joins the problem --------------------------------
def move_and_hold() -> Context:
    ctx = Context()
    q = ctx.variable("q", vartype="robot")
    with ctx.group("move"):
        ctx.constraint(name="follow", expr=q - ctx.time, priority=1)
    with ctx.group("hold"):
        ctx.constraint(name="here", expr=q, target=initial_value(ctx.time, q), priority=1)
    ctx.activate_cmd("+move")
    return ctx


def test_a_group_activated_later_holds_the_value_at_its_activation():
    c = TaskController(move_and_hold())
    run(c, 100)
    at_switch = c.value_of("q")
    assert at_switch == pytest.approx(1.0, abs=1e-9)
    c.activate_cmd("-move +hold")
    run(c, 100)
    assert c.value_of("q") == pytest.approx(at_switch, abs=1e-12)


def test_a_group_activated_again_holds_the_value_at_its_new_activation():
    c = TaskController(move_and_hold())
    run(c, 50)
    c.activate_cmd("-move +hold")
    run(c, 20)
    first_hold = c.value_of("q")
    c.activate_cmd("-hold +move")
    run(c, 30)  # q catches up with the time again
    second_hold = c.value_of("q")
    c.activate_cmd("-move +hold")
    run(c, 50)
    assert first_hold == pytest.approx(0.5, abs=1e-9) and second_hold > first_hold + 0.2
    assert c.value_of("q") == pytest.approx(second_hold, abs=1e-12)


def test_a_switch_seen_before_restarts_its_groups_and_commands_kept_are_bounded():
    from etasl.run import KEPT_COMMANDS

    c = TaskController(move_and_hold())
    for k in range(3):  # the same command from the same set, three times
        run(c, 10)
        c.activate_cmd("-hold +move")
        assert c.run.start_times[f"{ROOT}.move"] == pytest.approx(c.time)
        c.activate_cmd("-move +hold")
        assert c.run.start_times[f"{ROOT}.hold"] == pytest.approx(c.time) and c.run.active == {ROOT, f"{ROOT}.hold"}
    with pytest.raises(SpecError, match="nothing"):
        c.activate_cmd("+nothing")
    assert c.run.active == {ROOT, f"{ROOT}.hold"}
    for k in range(KEPT_COMMANDS + 10):  # e.g. made-up commands over the network
        c.activate_cmd("-move " * (k % 7 + 1) + "+hold" + " " * (k // 7))
    assert len(c.run._commands) <= KEPT_COMMANDS


def test_initial_value_needs_a_time_argument():
    ctx = Context()
    q = ctx.variable("q", vartype="robot")
    with pytest.raises(SpecError, match="first argument must be the time"):
        initial_value(constant(0.0), q)
    assert initial_value(ctx.time, q).dependencies() == {"q"}


# --- 3. monitors restart on activation ---------------------------------------------------------------
def far_monitor() -> tuple[Context, TaskController]:
    ctx = Context()
    q = ctx.variable("q", vartype="robot", initial=2.0)
    with ctx.group("g"):
        ctx.monitor(q, "event", name="far", upper=1.0, argument="e_far")
    ctx.activate_cmd("+g")
    return ctx, TaskController(ctx)


def names(results) -> list[list[str]]:
    return [[e.name for e in r.events] for r in results]


def test_a_group_restarted_in_one_command_restarts_its_monitors():
    _, c = far_monitor()
    assert names(run(c, 3)) == [["g.e_far"], [], []]
    c.activate_cmd("-g +g")
    assert names(run(c, 2)) == [["g.e_far"], []]
    c.activate_cmd("+g")  # +name of an active group restarts it too
    assert names(run(c, 2)) == [["g.e_far"], []]
    assert c.run.start_times["global.g"] == pytest.approx(0.05)


def test_a_statechart_self_transition_restarts_the_monitors_of_its_state():
    ctx = Context()
    q = ctx.variable("q", vartype="robot", initial=2.0)
    with ctx.group("g"):
        ctx.monitor(q, "event", name="far", upper=1.0, argument="e_far")
    chart = Statechart(build(state(trans(src="initial", tgt="watch"), trans(src="watch", tgt="watch", events=["g.e_far"]),
                                   watch=state(entry=activate("+global.g"), exit=activate("-global.g")))))
    c = TaskController(ctx)
    coordinator = Coordinator(c, chart)
    coordinator.start()
    fired = [[e.name for e in coordinator.tick(DT).events] for _ in range(3)]
    assert fired == [["g.e_far"]] * 3  # re-entered each time, so it fires each tick it is outside


# --- 5. errors are recoverable and name the rows -------------------------------------------------------
def with_bad_group() -> TaskController:
    ctx = Context()
    q = ctx.variable("q", vartype="robot")
    ctx.constraint(name="soft", expr=q, target=1.0)
    with ctx.group("bad"):
        ctx.constraint(name="zero", expr=q, target=0.0, priority=1)
        ctx.constraint(name="one", expr=q, target=1.0, priority=1)
    return TaskController(ctx)


def test_deactivating_the_offending_group_lets_the_next_tick_succeed():
    c = with_bad_group()
    assert run(c, 2)[0].ok
    c.activate_cmd("+bad")
    failed = run(c, 3)
    assert not any(r.ok for r in failed) and all(np.all(r.joint_velocities == 0) for r in failed)
    assert names(failed) == [["e_error"], [], []]  # once, when the run enters its error state
    assert "global.bad.zero" in failed[0].message and "global.bad.one" in failed[0].message
    c.activate_cmd("-bad")
    recovered = run(c, 1)[0]
    assert recovered.ok and recovered.joint_velocities[0] > 0 and c.error is None
    c.activate_cmd("+bad")
    assert names(run(c, 1)) == [["e_error"]]  # a new error state, a new event


def inputs_task() -> TaskController:
    ctx = Context()
    q = ctx.variable("q", vartype="robot", initial=0.5)
    low, high, w, u = (ctx.create_input_channel_scalar(n, d) for n, d in (("low", 0.0), ("high", 1.0), ("w", 1.0),
                                                                        ("u", 1.0)))
    ctx.constraint(name="above", expr=q - low, target_lower=0.0, priority=1)
    ctx.constraint(name="below", expr=q - high, target_upper=0.0, priority=1)
    ctx.constraint(name="pull", expr=q, target=0.8, weight=w)
    ctx.constraint(name="root", expr=q - sqrt(u), target=0.0, weight=0.1)
    ctx.monitor(sqrt(u + 1.0), "event", name="watch", upper=10.0)
    return TaskController(ctx)


@pytest.mark.parametrize("name, bad, good, message", [
    ("low", 2.0, 0.0, "conflicting hard constraints: global.above, global.below"),
    ("w", -1.0, 1.0, "the weight of constraint global.pull is -1"),
    ("w", math.nan, 1.0, "the weight of constraint global.pull is nan"),
    ("u", -1.0, 4.0, "not finite: global.root (bounds)"),
    ("u", -4.0, 1.0, "monitor global.watch evaluates to NaN"),
])
def test_new_inputs_that_make_the_problem_solvable_again_let_the_next_tick_succeed(name, bad, good, message):
    c = inputs_task()
    assert run(c, 1)[0].ok
    c.set_input(name, bad) if math.isfinite(bad) else c.z.__setitem__(c.layout.index[f"input:{name}"], bad)
    failed = run(c, 1)[0]
    assert not failed.ok and message in failed.message and names([failed]) == [["e_error"]]
    assert "unknown" not in failed.message and np.all(failed.joint_velocities == 0)
    c.set_input(name, good)
    assert run(c, 1)[0].ok


def test_velocity_bounds_that_cross_are_named():
    ctx = Context()
    q = ctx.variable("q", vartype="robot", initial=2.0)
    ctx.joint_limit("q", -1.0, 1.0, velocity=10.0, K=4.0)
    ctx.box_constraint("q", lower=0.0)
    ctx.constraint(name="pull", expr=q, target=0.0)
    result = TaskController(ctx).tick(DT)
    assert not result.ok and "velocity bounds (box constraints, joint limits) that cross: q [0, -4]" in result.message


def test_a_failure_without_a_conflicting_set_lists_the_active_hard_rows_and_their_bounds():
    from etasl.solver.diagnosis import explain_failure

    c = with_bad_group()
    c.activate_cmd("+bad")
    problem = c._prepare()
    problem.evaluate(c.z)
    solver = SimpleNamespace(result=SimpleNamespace(message="iteration limit"), conflicting=())
    message = explain_failure(problem, solver, c.layout, c.spec, c.z, 0.0)
    assert message.endswith("no conflicting set was found among the active hard rows and their bounds: "
                            "global.bad.zero [0, 0], global.bad.one [4, 4]")


# --- 7. robot limits belong to the robot ----------------------------------------------------------------
def panda() -> tuple[Context, object]:
    ctx = Context()
    urdf = UrdfExpr()
    urdf.readFromFile("panda")
    urdf.addTransform("ee", "panda_hand", "panda_link0")
    urdf.getExpressions(ctx)
    q1 = ctx.get_scalar_expr("panda_joint1")
    with ctx.group("task"):
        ctx.constraint(name="far", expr=q1, target=10.0, K=50.0)  # past the joint's upper limit
    ctx.activate_cmd("+task")
    return ctx, urdf.model.joint("panda_joint1")


def test_joint_limits_add_no_rows_and_survive_deactivating_every_group():
    ctx, joint = panda()
    c = TaskController(ctx)
    c.activate_cmd("-* +task")  # the original's -* removes the user's groups, not the robot's limits
    problem = c.problem()
    assert problem.hard.size == 0 and problem.slacked.size == 0 and len(ctx.rows) == 1  # the task's own row
    positions = [c.value_of("panda_joint1")]
    for _ in range(400):
        run(c, 1)
        positions.append(c.value_of("panda_joint1"))
    assert max(positions) <= joint.upper + 1e-9 and positions[-1] == pytest.approx(joint.upper, abs=1e-3)
    steps = np.diff(positions) / DT
    assert np.all(steps <= joint.velocity + 1e-9) and steps.max() == pytest.approx(joint.velocity, rel=1e-6)


def test_a_joint_outside_its_limit_is_driven_back_at_the_limited_velocity():
    ctx, joint = panda()
    c = TaskController(ctx)
    q = c.joint_positions
    q[c.robot_names.index("panda_joint1")] = joint.upper + 1.0  # K (upper - q) = -4 is beyond -v
    c.set_joint_positions(q)
    result = c.tick(DT)
    assert result.ok
    assert result.joint_velocities[c.robot_names.index("panda_joint1")] == pytest.approx(-joint.velocity, abs=1e-9)


def test_joint_limits_round_trip_through_documents():
    ctx, _ = panda()
    loaded = loads(dumps(ctx))
    assert dict(loaded.joint_limits) == dict(ctx.joint_limits) and len(ctx.joint_limits) == 7


# --- 8. a feature initialization that does not converge is reported --------------------------------------
def unconverging() -> Context:
    ctx = Context()
    x = ctx.variable("x", vartype="feature")
    ctx.variable("q", vartype="robot")
    ctx.constraint(name="never", model=x, meas=constant(0.0), target=1.0, priority=0)  # its error stays 1
    return ctx


def test_simulate_warns_when_the_feature_initialization_does_not_converge():
    trace = simulate(unconverging(), 0.05, DT, ControllerSettings(init_duration=0.1))
    assert not trace.initialization.converged
    assert trace.warnings == ["the feature initialization did not converge in 10 iterations (last change 0.04); "
                              "the task starts from where it got"]


def test_etasl_simulate_prints_the_initialization_warning(tmp_path, capsys):
    from etasl.cli import main

    (tmp_path / "task.lua").write_text(
        'require("context")\nlocal x = Variable{context = ctx, name = "x"}\n'
        'Constraint{context = ctx, name = "never", model = x, meas = constant(0), target = 1, priority = 0}\n')
    assert main(["simulate", str(tmp_path / "task.lua"), "--duration", "0.02"]) == 0
    assert "warning: the feature initialization did not converge in 300 iterations" in capsys.readouterr().err


def test_the_service_status_says_the_initialization_did_not_converge():
    from etasl.service.context_runner import BuildRequest, ContextRuntime
    from etasl.service.protocol import SpecFile
    from etasl.service.settings import ContextSettings

    runtime = ContextRuntime(BuildRequest("c", (SpecFile("task.json", dumps(unconverging())),), ContextSettings()))
    status = runtime.status_message()
    assert status["initialization"] == {"converged": False, "iterations": 300, "change": pytest.approx(0.04, rel=1e-3)}
    assert any("did not converge" in w for w in status["warnings"])


# --- 9. statechart coupling ---------------------------------------------------------------------------------
def test_a_statechart_activation_is_in_the_run_before_the_next_tick():
    ctx = Context()
    q = ctx.variable("q", vartype="robot")
    with ctx.group("move"):
        ctx.constraint(name="up", expr=q, target=1.0, priority=1)
    c = TaskController(ctx)
    coordinator = Coordinator(c, build(state(trans(src="initial", tgt="moving"),
                                             moving=state(entry=activate("+global.move")))))
    coordinator.start()
    assert c.active_group_names() == ["global", "global.move"]  # no tick, no poll: it is the run's
    assert coordinator.tick(DT).joint_velocities[0] == pytest.approx(4.0)


def test_a_service_context_in_error_resumes_when_its_inputs_make_the_task_solvable():
    from etasl.service.context_runner import BuildRequest, ContextRuntime
    from etasl.service.protocol import InputValue, SpecFile
    from etasl.service.settings import ContextSettings

    ctx = Context()
    q = ctx.variable("q", vartype="robot", initial=0.5)
    low = ctx.create_input_channel_scalar("low", 0.0)
    ctx.constraint(name="above", expr=q - low, target_lower=0.0, priority=1)
    ctx.constraint(name="below", expr=q, target_upper=1.0, priority=1)
    ctx.constraint(name="pull", expr=q, target=0.8)
    runtime = ContextRuntime(BuildRequest("c", (SpecFile("task.json", dumps(ctx)),), ContextSettings()))
    runtime.start({}, True)
    runtime.tick(DT)
    runtime.set_input("low", InputValue(2.0))
    events = runtime.tick(DT) + runtime.tick(DT)
    assert runtime.status == "error" and "global.above, global.below" in runtime.error and runtime.running
    assert [e.name for e in events] == ["e_error"]
    assert runtime.state_message()["velocities"] == {"q": 0.0}
    runtime.set_input("low", InputValue(0.0))
    runtime.tick(DT)
    assert runtime.status == "running" and runtime.error == "" and runtime.state_message()["velocities"]["q"] > 0


def test_a_service_statechart_loads_its_sub_statechart_from_the_uploaded_files():
    from etasl.service.context_runner import BuildRequest, ContextRuntime
    from etasl.service.protocol import SpecFile
    from etasl.service.settings import ContextSettings

    ctx = Context()
    q = ctx.variable("q", vartype="robot")
    with ctx.group("move"):
        ctx.constraint(name="up", expr=q, target=1.0, priority=1)
    sub = 'return rfsm.state{ entry = function() ctx:activate_cmd("+global.move") end }\n'
    main = ('local rfsm = require("rfsm")\nreturn rfsm.state{ moving = rfsm.load("moving.fsm.lua"),\n'
            '  rfsm.trans{ src = "initial", tgt = "moving" } }\n')
    files = (SpecFile("task.json", dumps(ctx)), SpecFile("task.fsm.lua", main), SpecFile("moving.fsm.lua", sub))
    runtime = ContextRuntime(BuildRequest("c", files, ContextSettings.from_json({"fsm": "task.fsm.lua"})))
    assert runtime.fsm_state == "root.moving" and runtime.controller.active_group_names() == ["global", "global.move"]
