"""The PbD supervisor of the seed's section 5 (issue 14 item 5): the consistency of the executed part
is a monitor value, so a statechart gets e_inconsistent and stops; demonstrations in two groups give
a mixture of two models and the one nearest the executed part is followed."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import linalg
from scipy.stats import chi2

from etasl.context import Context
from etasl.errors import SpecError
from etasl.expr import vector
from etasl.fsm import Statechart, activate, build, finish, state, trans
from etasl.fsm.coordinator import simulate as simulate_fsm
from etasl.lua import LuaOptions, load_lua_files
from etasl.pbd.demonstrations import prepare
from etasl.pbd.mixture import TrajectoryMixture, fit_mixture, two_means
from etasl.pbd.model_file import save_model
from etasl.pbd.supervisor import Supervision, Supervisor, supervise
from etasl.pbd.task import demonstrated_trajectory
from etasl.pbd.trajectory import TrajectoryModel
from etasl.sim import simulate

sys.path.insert(0, str(Path(__file__).parents[1] / "examples" / "pbd"))
import obstacle  # noqa: E402

DT = 0.01
PUSH_TIME = 1.5


def robot_task(model, wall=None, supervised=False, **options):
    """A point robot following the trajectory in group ``follow``, with a floor input under it (a hard
    lower bound on z, off at -1), optionally a wall beside it (x at most the trajectory model
    ``wall``'s mean at the current progress, while the input ``wall`` is 1) and the two monitors of
    the statechart."""
    ctx = Context()
    traj = demonstrated_trajectory(ctx, "demo", model, **options)
    start = traj.components[traj.component].position(0.0)
    robot = vector(*(ctx.variable(a, vartype="robot", initial=float(v)) for a, v in zip("xyz", start)))
    if supervised:
        supervise(ctx, traj, robot, period=0.1)
    floor = ctx.create_input_channel_scalar("floor", -1.0)
    ctx.constraint(name="floor", expr=robot.z() - floor, target_lower=0.0, K=10, priority=0)
    if wall is not None:
        on = ctx.create_input_channel_scalar("wall", 0.0)
        bound = wall.expression(traj.progress).x() + 10.0 * (1.0 - on)
        ctx.constraint(name="wall", expr=robot.x() - bound, target_upper=0.0, K=10, priority=0)
    with ctx.group("follow"):
        ctx.constraint(name="follow", expr=robot - traj.position, K=4, priority=2)
        ctx.monitor(name="consistent", expr=traj.consistency, upper=1.0, actionname="event", argument="e_inconsistent")
        ctx.monitor(name="arrived", expr=traj.progress, upper=0.999, actionname="event", argument="e_arrived")
    return ctx, traj


def following():
    return state(
        trans(src="initial", tgt="following"),
        trans(src="following", tgt="stopped", events=["follow.e_inconsistent"]),
        trans(src="following", tgt="done", events=["follow.e_arrived"]),
        following=state(entry=activate("+global.follow"), exit=activate("-global.follow")),
        stopped=state(entry=finish()), done=state(entry=finish()),
    )


def run(model, push=None, duration=6.0, push_time=PUSH_TIME, **options):
    ctx, traj = robot_task(model, **options)
    supervisor = Supervisor(traj, lambda c: [c.value_of(a) for a in "xyz"], period=0.1)

    def before_tick(controller):
        if push is not None and controller.time >= push_time:
            controller.set_input(*push)
        supervisor(controller)

    sc = Statechart(build(following()))
    trace = simulate_fsm(ctx, duration, DT, statechart=sc, before_tick=before_tick)
    assert trace.error is None
    return trace, sc, supervisor


@pytest.fixture(scope="module")
def model():
    return obstacle.model()


def test_a_motion_along_the_demonstrations_stays_consistent_and_arrives(model):
    trace, sc, supervisor = run(model)
    assert sc.active_leaf == "root.done"
    assert "follow.e_inconsistent" not in " ".join(trace.events)
    assert max(v.consistency for v in supervisor.verdicts) < 0.05
    assert supervisor.verdicts[-1].knots >= model.n_points - 2  # the whole motion judged


def test_a_motion_pushed_off_the_demonstrations_raises_e_inconsistent_and_stops(model):
    trace, sc, supervisor = run(model, push=("floor", 0.55))
    assert sc.active_leaf == "root.stopped"
    fired = [t for t, e in zip(trace.column("time"), trace.events) if "follow.e_inconsistent" in e]
    assert len(fired) == 1 and PUSH_TIME < fired[0] < PUSH_TIME + 1.5
    before = [v.consistency for v in supervisor.verdicts if v.time < PUSH_TIME]
    assert max(before) < 0.05 and supervisor.verdicts[-1].consistency > 1.0


def test_a_supervisor_declared_in_the_spec_runs_in_every_run_as_the_hook_does(model):
    """supervise() makes the Supervisor a provider of the spec: a plain simulate (no hook) gets the
    same verdicts as the before_tick hook, and two runs of one spec keep apart what they executed."""
    hooked, _, by_hook = run(model, push=("floor", 0.55))
    ctx, traj = robot_task(model, supervised=True)
    runs = []

    def push(controller):
        if controller.time >= PUSH_TIME:
            controller.set_input("floor", 0.55)
        runs.append(controller)

    sc = Statechart(build(following()))
    trace = simulate_fsm(ctx, 6.0, DT, statechart=sc, before_tick=push)
    assert sc.active_leaf == "root.stopped" and trace.events == hooked.events
    supervision = next(p for p in ctx.providers if isinstance(p, Supervision))
    verdicts = supervision.supervisor_of(runs[0]).verdicts
    assert [v.consistency for v in verdicts] == pytest.approx([v.consistency for v in by_hook.verdicts], rel=1e-12)
    calm = simulate_fsm(ctx, 2.0, DT, statechart=Statechart(build(following())), before_tick=runs.append)
    assert calm.error is None and runs[-1] is not runs[0]  # the same spec again, not pushed
    assert max(v.consistency for v in supervision.supervisor_of(runs[-1]).verdicts) < 0.05


def test_a_bad_supervisor_is_refused_naming_the_field(model, tmp_path):
    ctx = Context()
    traj = demonstrated_trajectory(ctx, "demo", model)
    x = ctx.variable("x", vartype="robot")
    with pytest.raises(SpecError, match="TrajectorySupervisor 'demo': executed has 2 value.s.; the model has 3 dof"):
        supervise(ctx, traj, [x, x])
    with pytest.raises(SpecError, match="executed must be a Vector or a list of scalar expressions, got Double"):
        supervise(ctx, traj, x)
    with pytest.raises(SpecError, match="period = 0 must be > 0"):
        supervise(ctx, traj, vector(x, x, x), period=0)
    save_model(model, tmp_path / "reach.pbd.json")
    spec = tmp_path / "task.lua"
    spec.write_text('require("context")\nrequire("pbd")\n'
                    'local t = DemonstratedTrajectory{ context = ctx, name = "reach", model = "reach.pbd.json" }\n'
                    'TrajectorySupervisor{ context = ctx, trajectory = "reach", executed = vector(1, 2, 3) }\n')
    with pytest.raises(SpecError, match="task.lua:4: .*field trajectory must be a DemonstratedTrajectory, got string"):
        load_lua_files([spec], {}, Context(), LuaOptions())


def test_the_consistency_is_the_nis_of_the_executed_part_over_its_chi_square_bound(model):
    """Against dense Gaussian formulas: the executed part at the knots, its prior predictive."""
    ctx, traj = robot_task(model)
    supervisor = Supervisor(traj, lambda c: [c.value_of(a) for a in "xyz"], period=10.0)
    rng = np.random.default_rng(3)
    f = model.ppca.sample(1, seed=4)[0].reshape(3, -1).T  # a trajectory of the model, knot by knot
    from etasl.controller import TaskController

    controller = TaskController(ctx)
    for k in range(12):
        supervisor.progress.append(float(model.knots[k]))
        supervisor.positions.append(f[k] + 1e-4 * rng.standard_normal(3))
    verdict = supervisor.update(controller)
    s, p = supervisor.executed()
    b, h = model.mean_and_modes(s)
    rows = h.reshape(-1, model.n_modes)
    cov = rows @ rows.T + model.ppca.noise.covariance_at(s)
    r = (p - b).reshape(-1)
    nis = r @ np.linalg.solve(cov, r)
    assert verdict.consistency == pytest.approx(nis / chi2.ppf(0.99, r.size), rel=1e-9)
    assert controller.value_of("input:demo:consistency") == pytest.approx(verdict.consistency)
    sign, logdet = np.linalg.slogdet(2 * np.pi * cov)
    assert verdict.log_likelihoods[0] == pytest.approx(-0.5 * (nis + logdet), rel=1e-9)


def test_the_consistency_monitor_in_lua(tmp_path):
    save_model(obstacle.model(), tmp_path / "reach.pbd.json")
    spec = tmp_path / "task.lua"
    spec.write_text('require("context")\nrequire("pbd")\n'
                    'local t = DemonstratedTrajectory{ context = ctx, name = "reach", model = "reach.pbd.json" }\n'
                    'assert(t.consistency_input == "reach:consistency")\n'
                    'Monitor{ context = ctx, name = "consistent", expr = t.consistency, upper = 1, '
                    'actionname = "event", argument = "e_inconsistent" }\n')
    ctx = load_lua_files([spec], {}, Context(), LuaOptions())
    assert "reach:consistency" in ctx.inputs and any(m.argument == "e_inconsistent" for m in ctx.monitors)


def test_the_supervisor_needs_a_progress_variable(model):
    ctx = Context()
    traj = demonstrated_trajectory(ctx, "demo", model, progress=0.5)
    with pytest.raises(SpecError, match="needs the trajectory's progress variable"):
        Supervisor(traj, lambda c: [0.0, 0.0, 0.0])


# --- two groups --------------------------------------------------------------------------------


def two_groups(count=12, seed=11, side=0.06):
    """The example's motion, half of the demonstrations bending to +x, half to -x."""
    rng = np.random.default_rng(seed)
    demos = []
    for k in range(count):
        duration = 4.0 + 0.2 * rng.standard_normal()
        t = np.arange(0.0, duration + 1e-9, 0.01)
        c = (side if k % 2 else -side) + 0.01 * rng.standard_normal()
        p = obstacle.curve(t / t[-1], 0.15 + 0.02 * rng.standard_normal(), c, 0.01 * rng.standard_normal())
        demos.append((t, p + 0.001 * rng.standard_normal(p.shape)))
    return prepare(demos, n_points=obstacle.N_POINTS)


@pytest.fixture(scope="module")
def mixture():
    return fit_mixture(two_groups())


def test_demonstrations_in_two_groups_give_two_components_and_one_group_one(mixture):
    assert isinstance(mixture, TrajectoryMixture) and mixture.n_components == 2
    sides = sorted(c.position(0.5)[0] for c in mixture.components)
    assert sides[0] == pytest.approx(0.5 - 0.06, abs=0.01) and sides[1] == pytest.approx(0.5 + 0.06, abs=0.01)
    assert np.allclose(mixture.weights, 0.5)
    single = prepare(obstacle.demonstrations(12, 3), n_points=obstacle.N_POINTS)
    assert isinstance(fit_mixture(single), TrajectoryModel)


def test_two_means_splits_by_the_groups_and_refuses_small_ones():
    demos = two_groups()
    labels = two_means(demos.vectors())
    assert set(labels[0::2]) != set(labels[1::2]) and len(set(labels[0::2])) == 1
    assert two_means(demos.vectors()[:5]) is None


def test_the_supervisor_follows_the_group_nearest_the_executed_part(mixture):
    """The robot is to follow the +x group; a wall keeps it on the -x group's side; the supervisor
    switches to the -x group, which the robot then follows consistently to the end."""
    plus = int(np.argmax([c.position(0.5)[0] for c in mixture.components]))
    minus = mixture.components[1 - plus]
    trace, sc, supervisor = run(mixture, push=("wall", 1.0), push_time=0.0, component=plus, duration=7.0,
                                wall=minus)
    switches = [v for v in supervisor.verdicts if v.switched]
    assert len(switches) == 1 and switches[0].component == 1 - plus and switches[0].time < 1.5
    assert sc.active_leaf == "root.done"  # arrived, never inconsistent
    after = [v.consistency for v in supervisor.verdicts if v.time > switches[0].time]
    assert max(after) < 1.0
    x, s = trace.column("x"), trace.column("demo:s")
    late = s > 0.8
    assert np.allclose(x[late], [minus.position(v)[0] for v in s[late]], atol=0.01)


def test_without_a_push_the_supervisor_keeps_the_group_it_started_on(mixture):
    for component in (0, 1):
        trace, sc, supervisor = run(mixture, component=component, duration=7.0)
        assert not any(v.switched for v in supervisor.verdicts) and sc.active_leaf == "root.done"


def test_a_mixture_trajectory_is_the_selected_component(mixture):
    from etasl.controller import TaskController

    ctx = Context()
    traj = demonstrated_trajectory(ctx, "demo", mixture, component=1, progress=0.3)
    ctx.set_output_expression("p", traj.position)
    controller = TaskController(ctx)
    assert np.allclose(np.ravel(controller.outputs()["p"]), mixture.components[1].position(0.3))
    controller.set_input("demo:component_1", 1.0)
    controller.set_input("demo:component_2", 0.0)
    assert np.allclose(np.ravel(controller.outputs()["p"]), mixture.components[0].position(0.3))
    with pytest.raises(SpecError, match="component = 2; valid: 0 .. 1"):
        demonstrated_trajectory(Context(), "demo", mixture, component=2)


def test_a_shape_the_task_cannot_take_is_skipped_and_the_consistency_still_written(model, monkeypatch):
    import etasl.pbd.supervisor as module
    from etasl.controller import TaskController

    def refuse(*args, **kwargs):
        raise SpecError("the posterior's whitening reaches 1e+07")

    monkeypatch.setattr(module, "update_posterior", refuse)
    ctx, traj = robot_task(model)
    supervisor = Supervisor(traj, lambda c: [c.value_of(a) for a in "xyz"], period=10.0, update_shape=True)
    controller = TaskController(ctx)
    for k in range(5):
        supervisor.progress.append(float(model.knots[k]))
        supervisor.positions.append(model.position(float(model.knots[k])) + [0.0, 0.0, 0.1])
    verdict = supervisor.update(controller)
    assert verdict.consistency > 1 and controller.value_of("input:demo:consistency") == verdict.consistency
    assert supervisor.warnings == ["t = 0.000 s: the posterior's whitening reaches 1e+07"]


def test_a_spec_document_keeps_its_supervisor(mixture):
    """dumps / loads: the document holds the supervisor (extensions.pbd), so a Python spec sent to
    the service as a document is supervised there too; the run of the document read back is the
    run of the spec."""
    from etasl.document import dumps, loads

    ctx, traj = robot_task(mixture, supervised=True, component=0)
    text = dumps(ctx)
    back = loads(text)
    assert dumps(back) == text and "pbd" in json.loads(text)["extensions"]
    supervision = next(p for p in back.providers if isinstance(p, Supervision))
    assert supervision.trajectory.selection_inputs == traj.selection_inputs
    runs = {}
    for name, spec in (("spec", ctx), ("document", back)):
        seen = []
        simulate_fsm(spec, 3.0, DT, statechart=Statechart(build(following())), before_tick=seen.append)
        found = next(p for p in spec.providers if isinstance(p, Supervision))
        runs[name] = [v.consistency for v in found.supervisor_of(seen[0]).verdicts]
    assert runs["document"] == pytest.approx(runs["spec"], rel=1e-12) and len(runs["spec"]) > 20


@pytest.mark.parametrize("change, message", [
    (lambda d: d.update(trajectory="other"), "extensions.pbd[0]: DemonstratedTrajectory 'other': the context has no"),
    (lambda d: d.update(component=5), "extensions.pbd[0]: component: expected 0 .. 1, got 5"),
    (lambda d: d.update(period=0), "extensions.pbd[0]: Supervisor: period = 0"),
    (lambda d: d["model"].update(weights=[1.0]), "extensions.pbd[0].model: trajectory mixture: needs two or more"),
    (lambda d: d["executed"].pop(), "extensions.pbd[0]: TrajectorySupervisor 'demo': executed has 2 value(s)"),
])
def test_a_bad_supervisor_in_a_document_is_refused_naming_the_field(mixture, change, message):
    from etasl.document import dumps, loads

    ctx, _ = robot_task(mixture, supervised=True)
    doc = json.loads(dumps(ctx))
    change(doc["extensions"]["pbd"][0])
    with pytest.raises(SpecError) as error:
        loads(json.dumps(doc))
    assert message in str(error.value)
