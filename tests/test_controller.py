"""etasl.controller: each behaviour the task controller promises, checked against a closed form on
tiny hand-made robots (a few robot variables with simple kinematics).

Closed forms follow the discrete controller exactly: each tick solves the QP at the current state and
the driver integrates q += qdot dt. With the regularization mu, a soft equality row of weight w on a
linear task with Jacobian J (unit variable weights) moves the task function at the rate
rho K e with rho = (w + mu)|J|^2 / ((w + mu)|J|^2 + mu); a hard row moves it at exactly K e.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from etasl.context import Context
from etasl.controller import ControllerSettings, TaskController, TickResult
from etasl.errors import SpecError
from etasl.expr import cos, frame, rot_z, sin, vector
from etasl.sim import simulate
from etasl.specfile import load_spec_files

DT = 0.01
MU = 1e-4  # the default regularization
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def controller(ctx: Context, **settings) -> TaskController:
    return TaskController(ctx, ControllerSettings(**settings))


def step(c: TaskController, dt: float = DT) -> TickResult:
    """One tick, then the driver integrates the robot joints."""
    result = c.tick(dt)
    c.set_joint_positions(c.joint_positions + result.joint_velocities * dt)
    return result


def run(c: TaskController, steps: int, dt: float = DT) -> list[TickResult]:
    return [step(c, dt) for _ in range(steps)]


def rho(weight: float, jac_sq: float, mu: float = MU) -> float:
    """The rate factor of a soft equality row (see the module docstring)."""
    return (weight + mu) * jac_sq / ((weight + mu) * jac_sq + mu)


def event_names(results: list[TickResult]) -> list[list[str]]:
    return [[e.name for e in r.events] for r in results]


# --- first-order dynamics of equality constraints -------------------------------------------------
@pytest.mark.parametrize("K", [1.0, 4.0, 10.0])
def test_hard_equality_decays_as_first_order_system(K):
    ctx = Context()
    q1 = ctx.variable("q1", vartype="robot", initial=0.3)
    q2 = ctx.variable("q2", vartype="robot", initial=0.6)
    ctx.constraint(name="e", expr=q1 + 2.0 * q2, target=1.0, K=K, priority=1)
    c = controller(ctx)
    e0 = 0.3 + 1.2 - 1.0
    for k in range(1, 101):
        step(c)
        e = c.value_of("q1") + 2.0 * c.value_of("q2") - 1.0
        assert e == pytest.approx(e0 * (1.0 - K * DT) ** k, abs=1e-9)


def test_soft_equality_decays_as_first_order_system():
    ctx = Context()
    q1 = ctx.variable("q1", vartype="robot", initial=0.3)
    q2 = ctx.variable("q2", vartype="robot", initial=0.6)
    ctx.constraint(name="e", expr=q1 + 2.0 * q2, target=1.0, K=4.0)
    exact = controller(ctx)
    tiny_mu = controller(ctx, regularization=1e-9)
    e0, factor = 0.5, 1.0 - 4.0 * DT * rho(1.0, 5.0)
    for k in range(1, 101):
        step(exact)
        step(tiny_mu)
        e = exact.value_of("q1") + 2.0 * exact.value_of("q2") - 1.0
        assert e == pytest.approx(e0 * factor**k, abs=1e-12)
        e = tiny_mu.value_of("q1") + 2.0 * tiny_mu.value_of("q2") - 1.0
        assert e == pytest.approx(e0 * (1.0 - 4.0 * DT) ** k, abs=1e-6)


def test_default_gain_is_4():
    ctx = Context()
    ctx.variable("q", vartype="robot", initial=1.0)
    ctx.constraint(name="e", expr=ctx.get_scalar_expr("q"), priority=1)
    c = controller(ctx)
    assert c.tick(DT).joint_velocities[0] == pytest.approx(-4.0, abs=1e-9)


# --- inequality constraints ------------------------------------------------------------------------
def _bounded(side: str, with_bound: bool = True) -> TaskController:
    """q starts at -+1; a soft constraint pulls it (K 1) to -+1 past a hard bound at 0 (K 4)."""
    sign = 1.0 if side == "lower" else -1.0
    ctx = Context()
    q = ctx.variable("q", vartype="robot", initial=sign)
    if with_bound:
        bound = {"target_lower": 0.0} if side == "lower" else {"target_upper": 0.0}
        ctx.constraint(name="limit", expr=q, K=4.0, priority=1, **bound)
    ctx.constraint(name="pull", expr=q, target=-sign, K=1.0)
    return controller(ctx)


@pytest.mark.parametrize("side", ["lower", "upper"])
def test_inequality_is_inactive_far_from_its_bound(side):
    bounded, free = _bounded(side), _bounded(side, with_bound=False)
    # the bound row allows qdot >= -4 q, the pull asks -(q + 1): inactive while q > 1/3
    while abs(free.value_of("q")) > 0.34:
        assert step(bounded).joint_velocities == pytest.approx(step(free).joint_velocities, abs=1e-12)
    assert free.value_of("q") == pytest.approx(bounded.value_of("q"), abs=1e-12)


@pytest.mark.parametrize("side", ["lower", "upper"])
def test_inequality_approaches_its_bound_no_faster_than_first_order(side):
    c, free = _bounded(side), _bounded(side, with_bound=False)
    run(free, 500)
    assert free.value_of("q") * c.value_of("q") < 0.0 and abs(free.value_of("q")) > 0.9  # the pull alone goes past 0
    q = [c.value_of("q")]
    for _ in range(300):
        step(c)
        q.append(c.value_of("q"))
    q = np.abs(q)
    assert np.all(q > 0.0)  # never reaches the bound
    assert np.all(q[1:] >= (1.0 - 4.0 * DT) * q[:-1] - 1e-12)
    # near the bound the row is active: exactly the first order system with K 4
    near = np.flatnonzero(q[:-1] < 0.3)
    assert near.size > 200
    assert q[near + 1] == pytest.approx((1.0 - 4.0 * DT) * q[near], rel=1e-9)


def test_soft_inequality_yields_to_a_heavier_pull():
    ctx = Context()
    q = ctx.variable("q", vartype="robot", initial=0.0)
    ctx.constraint(name="limit", expr=q, target_upper=0.0, K=4.0, weight=1.0)
    ctx.constraint(name="pull", expr=q, target=1.0, K=4.0, weight=3.0)
    c = controller(ctx)
    run(c, 2000)
    # the rows ask qdot <= -4 q and qdot = 4 (1 - q): equilibrium of the weighted compromise
    w1, w2 = 1.0 + MU, 3.0 + MU
    assert c.value_of("q") == pytest.approx(w2 / (w1 + w2), abs=1e-6)


# --- explicit time: feedforward -------------------------------------------------------------------
def test_ramp_of_time_tracks_with_zero_error():
    ctx = Context()
    q = ctx.variable("q", vartype="robot")
    ctx.constraint(name="ramp", expr=q, target=0.7 * ctx.time, priority=1)
    c = controller(ctx)
    for _ in range(200):
        step(c)
        assert c.value_of("q") == pytest.approx(0.7 * c.time, abs=1e-12)


def test_trajectory_of_time_tracks_without_lag():
    K = 4.0
    ctx = Context()
    q = ctx.variable("q", vartype="robot")
    ctx.constraint(name="sine", expr=q - sin(ctx.time), K=K, priority=1)
    c = controller(ctx)
    e = 0.0
    errors = []
    for k in range(500):
        t = k * DT
        e = (1.0 - K * DT) * e + DT * math.cos(t) - (math.sin(t + DT) - math.sin(t))  # the discrete closed form
        step(c)
        errors.append(c.value_of("q") - math.sin(c.time))
        assert errors[-1] == pytest.approx(e, abs=1e-12)
    # the feedforward leaves only the O(dt^2) Euler defect per tick: |e| <= dt^2 / 2 / (K dt) = dt / (2 K)
    assert max(abs(x) for x in errors[300:]) <= DT / (2 * K) * 1.01


def _tracking_input(with_derivative: bool, K: float = 4.0) -> list[float]:
    ctx = Context()
    q = ctx.variable("q", vartype="robot")
    r = ctx.create_input_channel_scalar("r")
    ctx.constraint(name="follow", expr=q - r, K=K, priority=1)
    c = controller(ctx)
    errors = []
    for k in range(500):
        t = k * DT
        c.set_input("r", math.sin(t), math.cos(t) if with_derivative else None)
        step(c)
        errors.append(c.value_of("q") - math.sin(c.time))
    return errors


def test_input_with_derivative_tracks_with_much_smaller_lag():
    K = 4.0
    with_ff, without_ff = _tracking_input(True, K), _tracking_input(False, K)
    lag_with, lag_without = max(map(abs, with_ff[300:])), max(map(abs, without_ff[300:]))
    # without the derivative the error is the first order lag of a sine: amplitude ~ 1 / sqrt(1 + K^2)
    assert lag_without == pytest.approx(1.0 / math.hypot(1.0, K), rel=0.05)
    assert lag_with <= DT / (2 * K) * 1.01
    assert lag_with < lag_without / 100
    e = 0.0
    for k, error in enumerate(without_ff):
        t = k * DT
        e = (1.0 - K * DT) * e - (math.sin(t + DT) - math.sin(t))
        assert error == pytest.approx(e, abs=1e-12)


def test_input_derivative_gives_the_same_feedforward_as_explicit_time():
    ctx = Context()
    q = ctx.variable("q", vartype="robot")
    ctx.constraint(name="sine", expr=q - sin(ctx.time), priority=1)
    c = controller(ctx)
    explicit = []
    for _ in range(300):
        step(c)
        explicit.append(c.value_of("q") - math.sin(c.time))
    assert _tracking_input(True)[:300] == pytest.approx(explicit, abs=1e-12)


# --- priorities and weights -----------------------------------------------------------------------
def test_hard_constraint_wins_over_conflicting_soft_constraint():
    ctx = Context()
    q = ctx.variable("q", vartype="robot", initial=1.0)
    ctx.constraint(name="hard", expr=q, target=0.0, priority=1)
    ctx.constraint(name="soft", expr=q, target=2.0, weight=100.0)
    c = controller(ctx)
    for k in range(1, 51):
        step(c)
        assert c.value_of("q") == pytest.approx((1.0 - 4.0 * DT) ** k, abs=1e-9)


def test_priority_0_is_hard_during_execution():
    ctx = Context()
    q = ctx.variable("q", vartype="robot", initial=1.0)
    ctx.constraint(name="hard", expr=q, target=0.0, priority=0)
    ctx.constraint(name="soft", expr=q, target=2.0, weight=100.0)
    c = controller(ctx)
    c.initialize()
    assert c.tick(DT).joint_velocities[0] == pytest.approx(-4.0, abs=1e-9)


def test_two_soft_constraints_settle_at_weighted_compromise():
    ctx = Context()
    q = ctx.variable("q", vartype="robot", initial=0.0)
    ctx.constraint(name="a", expr=q, target=0.0, weight=1.0)
    ctx.constraint(name="b", expr=q, target=2.0, weight=3.0)
    c = controller(ctx)
    w1, w2 = 1.0 + MU, 3.0 + MU
    for _ in range(20):
        x = c.value_of("q")
        expected = 4.0 * (w1 * (0.0 - x) + w2 * (2.0 - x)) / (w1 + w2 + MU)  # weighted least squares
        assert step(c).joint_velocities[0] == pytest.approx(expected, abs=1e-9)
    run(c, 1000)
    assert c.value_of("q") == pytest.approx((w1 * 0.0 + w2 * 2.0) / (w1 + w2), abs=1e-9)


def _planar_arm(weights: tuple[float, float, float], q0: tuple[float, float, float]):
    ctx = Context()
    qs = [ctx.variable(f"q{i}", vartype="robot", initial=q0[i], weight=weights[i]) for i in range(3)]
    a1, a12, a123 = qs[0], qs[0] + qs[1], qs[0] + qs[1] + qs[2]
    x = cos(a1) + cos(a12) + 0.5 * cos(a123)
    y = sin(a1) + sin(a12) + 0.5 * sin(a123)
    ctx.constraint(name="x", expr=x, target=1.2, priority=1)
    ctx.constraint(name="y", expr=y, target=0.9, priority=1)
    return ctx


def _planar_closed_form(q, weights, K=4.0):
    a = np.cumsum(q)
    x = np.cos(a[0]) + np.cos(a[1]) + 0.5 * np.cos(a[2])
    y = np.sin(a[0]) + np.sin(a[1]) + 0.5 * np.sin(a[2])
    lengths = np.array([1.0, 1.0, 0.5])
    jx = np.array([-np.sum(lengths[i:] * np.sin(a[i:])) for i in range(3)])
    jy = np.array([np.sum(lengths[i:] * np.cos(a[i:])) for i in range(3)])
    J = np.vstack([jx, jy])
    b = K * np.array([1.2 - x, 0.9 - y])
    W_inv = np.diag(1.0 / np.asarray(weights))
    return W_inv @ J.T @ np.linalg.solve(J @ W_inv @ J.T, b)  # weighted minimum norm


@pytest.mark.parametrize("weights", [(1.0, 1.0, 1.0), (1.0, 10.0, 0.1), (5.0, 1.0, 1.0)])
def test_variable_weights_shape_null_space_motion(weights):
    q0 = (0.3, 0.8, -0.4)
    c = controller(_planar_arm(weights, q0))
    for _ in range(5):
        expected = _planar_closed_form(c.joint_positions, weights)
        assert step(c).joint_velocities == pytest.approx(expected, abs=1e-8)


def test_heavier_joint_moves_less():
    ctx = Context()
    q1 = ctx.variable("q1", vartype="robot", weight=1.0)
    q2 = ctx.variable("q2", vartype="robot", weight=4.0)
    ctx.constraint(name="sum", expr=q1 + q2, target=1.0)
    qdot = controller(ctx).tick(DT).joint_velocities
    assert qdot[0] / qdot[1] == pytest.approx(4.0, rel=1e-9)
    assert qdot.sum() == pytest.approx(4.0 * rho(1.0, 1.25), rel=1e-9)  # |J|^2 in the metric W^-1: 1 + 1/4


def test_box_constraint_caps_joint_velocity():
    ctx = Context()
    q = ctx.variable("q", vartype="robot", initial=1.0)
    ctx.constraint(name="home", expr=q)
    ctx.box_constraint("q", lower=-0.5, upper=0.5)
    c = controller(ctx)
    for k in range(1, 200):
        qdot = step(c).joint_velocities[0]
        assert -0.5 - 1e-9 <= qdot <= 0.5 + 1e-9
        if c.value_of("q") > 0.2:
            assert c.value_of("q") == pytest.approx(1.0 - 0.5 * DT * k, abs=1e-9)


def test_box_constraint_of_inactive_group_has_no_effect():
    ctx = Context()
    q = ctx.variable("q", vartype="robot", initial=1.0)
    ctx.constraint(name="home", expr=q)
    with ctx.group("slow"):
        ctx.box_constraint("q", lower=-0.5, upper=0.5)
    c = controller(ctx)
    assert c.tick(DT).joint_velocities[0] == pytest.approx(-4.0 * rho(1.0, 1.0), abs=1e-9)
    c.activate_cmd("+slow")
    assert c.tick(DT).joint_velocities[0] == pytest.approx(-0.5, abs=1e-9)


def test_velocity_constraint_gives_the_target_rate():
    ctx = Context()
    q1 = ctx.variable("q1", vartype="robot", initial=0.2)
    q2 = ctx.variable("q2", vartype="robot", initial=-0.1)
    ctx.velocity_constraint(q1 + 2.0 * q2, target_velocity=0.3)
    ctx.velocity_constraint(q1 - q2, name="hard", target_velocity=-0.2, priority=1)
    c = controller(ctx)
    for k in range(1, 101):
        step(c)
        t = k * DT
        assert c.value_of("q1") - c.value_of("q2") == pytest.approx(0.3 - 0.2 * t, abs=1e-9)
    # the soft one gets 0.1 from the hard row's minimum norm motion and the rest along the free
    # direction n = (1, 1) / sqrt(2), where its Jacobian has |J n|^2 = 4.5
    rate = 0.1 + 0.2 * rho(1.0, 4.5)
    assert c.value_of("q1") + 2.0 * c.value_of("q2") == pytest.approx(0.0 + rate * t, abs=1e-9)  # starts at 0


# --- feature variables ----------------------------------------------------------------------------
@pytest.mark.parametrize(("robot_weight", "feature_weight"), [(1.0, 0.01), (1.0, 100.0)])
def test_feature_variable_moves_instead_of_robot_when_cheaper(robot_weight, feature_weight):
    ctx = Context()
    q = ctx.variable("q", vartype="robot", weight=robot_weight)
    f = ctx.variable("f", vartype="feature", weight=feature_weight)
    ctx.constraint(name="reach", expr=q + f, target=1.0)
    c = controller(ctx)
    result = c.tick(DT)
    qdot = result.joint_velocities[0]
    fdot = c.value_of("f") / DT  # the controller integrates the feature, the driver the robot
    assert fdot / qdot == pytest.approx(robot_weight / feature_weight, rel=1e-9)
    # the task rate: 4 (1 - q - f) rho, with the variable weights in the regularization
    total = 4.0 * (1.0 + MU) / ((1.0 + MU) + MU / (1.0 / robot_weight + 1.0 / feature_weight))
    assert qdot + fdot == pytest.approx(total, rel=1e-9)
    assert c.value_of("q") == 0.0 and result.joint_velocities.shape == (1,)


def _feature_init_context() -> Context:
    ctx = Context()
    q = ctx.variable("q", vartype="robot", initial=0.5)
    f = ctx.variable("f", vartype="feature", initial=0.0)
    ctx.constraint(name="close", expr=f - 2.0 * q, priority=0)
    ctx.constraint(name="elsewhere", expr=f, target=5.0, priority=2)  # not used by the initialization
    return ctx


def test_feature_initialization_follows_priority_0_constraints_with_robot_frozen():
    c = controller(_feature_init_context())
    result = c.initialize()
    # pseudo-time steps of 0.01 s with the soft rate factor of a lone feature, until |fdot| 0.01 <= 1e-4
    rate = 4.0 * (1.0 + MU) / (1.0 + 2 * MU)
    steps = next(k for k in range(1, 301) if rate * (1.0 - rate * 0.01) ** (k - 1) * 0.01 <= 1e-4)
    assert result.converged and result.iterations == steps
    assert c.value_of("f") == pytest.approx(1.0 - (1.0 - rate * 0.01) ** steps, abs=1e-12)
    assert c.value_of("q") == 0.5 and c.time == 0.0


def test_feature_initialization_converges_to_the_closed_form_value():
    c = controller(_feature_init_context(), init_duration=10.0, init_convergence=1e-10)
    result = c.initialize()
    assert result.converged and result.change <= 1e-10
    assert c.value_of("f") == pytest.approx(1.0, abs=1e-8)
    assert c.value_of("q") == 0.5 and list(c.joint_positions) == [0.5] and c.time == 0.0


def test_feature_initialization_runs_in_simulate():
    ctx = _feature_init_context()
    trace = simulate(ctx, 0.0, DT, ControllerSettings(init_duration=10.0, init_convergence=1e-10))
    assert trace.initialization.converged
    assert trace.column("f")[0] == pytest.approx(1.0, abs=1e-8)
    assert trace.column("q")[0] == 0.5


# --- monitors -------------------------------------------------------------------------------------
def _held_robot(initial: float = 0.0) -> tuple[Context, object]:
    """A context with one robot joint held at its initial value (so that the QP is never empty)."""
    ctx = Context()
    q = ctx.variable("q", vartype="robot", initial=initial)
    ctx.constraint(name="hold", expr=q, target=initial, priority=1)
    return ctx, q


def test_monitor_is_edge_triggered():
    ctx, _ = _held_robot()
    ctx.monitor(sin(ctx.time), "event", name="high", upper=0.5, argument="e_high")
    c = controller(ctx)
    results = run(c, 1400)
    fired = [k for k, names in enumerate(event_names(results)) if names]
    values = [math.sin(k * DT) for k in range(1400)]
    expected = [k for k in range(1400) if values[k] > 0.5 and (k == 0 or values[k - 1] <= 0.5)]
    assert fired == expected and len(expected) == 3  # once per period, re-armed when back inside
    assert all(event_names(results)[k] == ["e_high"] for k in fired)
    assert results[fired[0]].events[0].time == pytest.approx(fired[0] * DT)


def test_monitor_fires_at_start_when_already_outside():
    ctx, q = _held_robot(initial=2.0)
    ctx.monitor(q, "event", name="far", upper=1.0, argument="e_far")
    c = controller(ctx)
    results = run(c, 20)
    assert event_names(results) == [["e_far"]] + [[]] * 19
    assert results[0].events[0].time == 0.0 and results[0].events[0].monitor == "global.far"


def test_monitor_of_inactive_group_does_not_fire():
    ctx, q = _held_robot(initial=2.0)
    with ctx.group("g"):
        ctx.monitor(q, "event", name="far", upper=1.0, argument="e_far")
    c = controller(ctx)
    assert event_names(run(c, 10)) == [[]] * 10
    c.activate_cmd("+g")
    assert event_names(run(c, 3)) == [["g.e_far"], [], []]


def test_monitor_fires_again_when_its_group_is_reactivated_outside():
    ctx, q = _held_robot(initial=2.0)
    with ctx.group("g"):
        ctx.monitor(q, "event", name="far", upper=1.0, argument="e_far")
    ctx.activate_cmd("+g")
    c = controller(ctx)
    assert event_names(run(c, 3)) == [["g.e_far"], [], []]
    c.activate_cmd("-g")
    assert event_names(run(c, 3)) == [[], [], []]
    c.activate_cmd("+g")  # the monitoring starts up again, outside the interval
    assert event_names(run(c, 3)) == [["g.e_far"], [], []]


def test_event_name_is_prefixed_by_the_group():
    ctx, q = _held_robot(initial=2.0)
    ctx.monitor(q, "event", name="m", upper=1.0, argument="e_x")
    with ctx.group("g"):
        ctx.monitor(q, "event", name="m", upper=1.0, argument="e_x")
        with ctx.group("h"):
            ctx.monitor(q, "event", name="m", upper=1.0, argument="e_x")
            ctx.monitor(q, "event", name="n", upper=1.0)
    ctx.activate_cmd("+g +g.h")
    names = sorted(e.name for e in controller(ctx).tick(DT).events)
    assert names == ["e_x", "g.e_x", "g.h.e_finished", "g.h.e_x"]


def test_exit_action_finishes():
    ctx, _ = _held_robot()
    ctx.monitor(ctx.time, "exit", name="done", upper=0.505, argument="e_done")
    trace = simulate(ctx, 2.0, DT)
    assert trace.finished and not ctx.get_finish_status()  # the run finished; the spec is as written
    assert trace.column("time")[-1] == pytest.approx(0.51)
    assert trace.events[-1] == "e_done" and not any(trace.events[:-1])


def test_activate_action_runs_activate_cmd():
    ctx = Context()
    q = ctx.variable("q", vartype="robot")
    with ctx.group("a"):
        ctx.constraint(name="up", expr=q, target=1.0, priority=1)
        ctx.monitor(q, "activate", name="reached", upper=0.5, argument="+b -a")
    with ctx.group("b"):
        ctx.constraint(name="down", expr=q, target=-1.0, priority=1)
    ctx.activate_cmd("+a")
    c = controller(ctx)
    results = run(c, 100)
    k = next(i for i, r in enumerate(results) if r.events)
    assert results[k].events[0].name == "+b -a" and results[k].events[0].action == "activate"
    assert c.active_group_names() == ["global", "global.b"] and ctx.active_group_names() == ["global", "global.a"]
    assert results[k - 1].joint_velocities[0] > 0 > results[k + 1].joint_velocities[0]
    q_k = 1.0 - (1.0 - 4.0 * DT) ** (k + 1)  # position after tick k, still driven by a
    assert results[k + 1].joint_velocities[0] == pytest.approx(4.0 * (-1.0 - q_k), abs=1e-9)


# --- groups ---------------------------------------------------------------------------------------
def test_constraints_of_inactive_groups_have_no_effect():
    ctx, _ = _held_robot()
    p = ctx.variable("p", vartype="robot", initial=1.0)
    with ctx.group("g"):
        ctx.constraint(name="home", expr=p, priority=1)
    c = controller(ctx)
    assert all(np.all(r.joint_velocities == 0.0) for r in run(c, 10))
    assert c.value_of("p") == 1.0
    c.activate_cmd("+g")
    for k in range(1, 11):
        step(c)
        assert c.value_of("p") == pytest.approx((1.0 - 4.0 * DT) ** k, abs=1e-9)


@pytest.mark.parametrize("backend", ["daqp", "piqp"])
def test_no_active_constraint_keeps_the_robot_still(backend):
    ctx = Context()
    q = ctx.variable("q", vartype="robot", initial=1.0)
    with ctx.group("g"):
        ctx.constraint(name="home", expr=q, priority=1)
    c = controller(ctx, backend=backend)
    results = run(c, 5)
    assert all(r.ok and np.all(r.joint_velocities == 0.0) for r in results)


def test_each_active_set_is_compiled_once():
    ctx, q = _held_robot()
    with ctx.group("a"):
        ctx.constraint(name="up", expr=q, target=1.0)
    with ctx.group("b"):
        ctx.constraint(name="down", expr=q, target=-1.0)
    c = controller(ctx)
    counts = []
    for cmd in ["+a", "-a +b", "-b +a", "-a +b", "-b +a"]:
        c.activate_cmd(cmd)
        run(c, 3)
        counts.append(c.compilations)
    assert counts == [1, 2, 2, 2, 2]


def test_group_start_time_is_the_activation_time():
    ctx, _ = _held_robot()
    p = ctx.variable("p", vartype="robot")
    ctx.monitor(ctx.time, "activate", name="go", upper=0.985, argument="+move")
    with ctx.group("move"):
        start = ctx.get_start_time()
        ctx.constraint(name="ramp", expr=p, target=0.5 * (ctx.time - start), priority=1)
    ctx.set_output_expression("start", start)
    c = controller(ctx)
    results = run(c, 100)
    assert [e.time for e in results[-1].events] == [pytest.approx(0.99)]  # fired in the last tick
    assert c.run.start_times["global.move"] == pytest.approx(0.99)
    run(c, 100)
    assert c.outputs()["start"] == pytest.approx(0.99)
    # from t = 1.0 on the ramp starts 0.005 ahead of p = 0; a hard ramp row removes that error as (1 - K dt)^k
    assert c.value_of("p") == pytest.approx(0.5 * (c.time - 0.99) - 0.005 * (1.0 - 4.0 * DT) ** 100, abs=1e-9)


def test_group_start_time_follows_activate_cmd_between_ticks():
    ctx, _ = _held_robot()
    p = ctx.variable("p", vartype="robot")
    with ctx.group("move"):
        ctx.constraint(name="ramp", expr=p, target=0.5 * (ctx.time - ctx.get_start_time()), priority=1)
    c = controller(ctx)
    run(c, 50)
    c.activate_cmd("+move")
    run(c, 50)
    assert c.value_of("p") == pytest.approx(0.5 * 0.5, abs=1e-9)


def test_run_clock_is_the_controller_time_between_ticks():
    ctx, _ = _held_robot()
    with ctx.group("g"):
        pass
    c = controller(ctx)
    run(c, 50)
    assert c.run.clock == pytest.approx(c.time) and c.time == pytest.approx(0.5)
    c.activate_cmd("+g")
    assert c.run.start_times["global.g"] == pytest.approx(0.5)


# --- infeasible hard constraints ------------------------------------------------------------------
@pytest.mark.parametrize("backend", ["daqp", "piqp"])
def test_infeasible_hard_set_puts_controller_in_error_state(backend):
    ctx = Context()
    q = ctx.variable("q", vartype="robot", initial=0.5)
    p = ctx.variable("p", vartype="robot", initial=1.0)
    ctx.constraint(name="zero", expr=q, target=0.0, priority=1)
    ctx.constraint(name="one", expr=q, target=1.0, priority=1)
    ctx.constraint(name="other", expr=p, target=0.0, priority=1)
    ctx.constraint(name="soft", expr=q + p, target=3.0)
    c = controller(ctx, backend=backend)
    first = step(c)
    assert not first.ok and np.all(first.joint_velocities == 0.0)
    assert [e.name for e in first.events] == ["e_error"]
    assert "global.zero" in first.message and "global.one" in first.message
    assert "global.other" not in first.message and "global.soft" not in first.message
    for result in run(c, 5):
        assert not result.ok and result.message == first.message
        assert np.all(result.joint_velocities == 0.0) and result.events == ()
    assert np.all(np.isfinite(c.z)) and list(c.joint_positions) == [0.5, 1.0]


# --- backends -------------------------------------------------------------------------------------
def _random_task(rng: np.random.Generator) -> Context:
    ctx = Context()
    qs = [ctx.variable(f"q{i}", vartype="robot", initial=float(rng.uniform(-1, 1)),
                       weight=float(rng.uniform(0.5, 2.0))) for i in range(3)]
    f = ctx.variable("f", vartype="feature", initial=float(rng.uniform(-1, 1)))
    a = rng.uniform(-1, 1, size=(4, 4))
    ctx.constraint(name="nonlinear", expr=sin(qs[0]) * qs[1] + a[0, 0] * f, target=float(a[0, 1]),
                   weight=float(rng.uniform(0.5, 2.0)))
    ctx.constraint(name="linear", expr=a[1, 0] * qs[0] + a[1, 1] * qs[2] + f, target=float(a[1, 2]), K=2.0)
    ctx.constraint(name="lower", expr=qs[1] + qs[2], target_lower=float(a[2, 0]) - 2.0, priority=1)
    ctx.constraint(name="band", expr=cos(qs[2]) + qs[0], target_lower=-0.1, target_upper=0.1, weight=3.0)
    ctx.constraint(name="time", expr=qs[1] - 0.2 * sin(ctx.time), K=1.0, weight=0.5)
    ctx.box_constraint("q0", -0.3, 0.3)
    return ctx


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_backends_agree_on_a_random_task(seed):
    ctx = _random_task(np.random.default_rng(seed))
    daqp_c, piqp_c = controller(ctx, backend="daqp"), controller(ctx, backend="piqp")
    for _ in range(20):
        a, b = daqp_c.tick(DT), piqp_c.tick(DT)
        assert a.ok and b.ok
        assert a.joint_velocities == pytest.approx(b.joint_velocities, abs=1e-6)
        assert daqp_c.value_of("f") == pytest.approx(piqp_c.value_of("f"), abs=1e-8)
        q = daqp_c.joint_positions + a.joint_velocities * DT
        daqp_c.set_joint_positions(q)
        piqp_c.set_joint_positions(q)
        piqp_c.set_value("f", daqp_c.value_of("f"))


# --- input channels and outputs -------------------------------------------------------------------
def test_scalar_input_changes_the_target():
    ctx = Context()
    q = ctx.variable("q", vartype="robot")
    ctx.constraint(name="follow", expr=q - ctx.create_input_channel_scalar("r", 1.0), priority=1)
    c = controller(ctx)
    assert c.tick(DT).joint_velocities[0] == pytest.approx(4.0, abs=1e-9)
    c.set_input("r", -2.0)
    assert c.tick(DT).joint_velocities[0] == pytest.approx(-8.0, abs=1e-9)


def test_vector_input_changes_the_target():
    ctx = Context()
    qs = [ctx.variable(f"q{i}", vartype="robot") for i in range(3)]
    target = ctx.create_input_channel_vector("p")
    ctx.constraint(name="point", expr=vector(*qs), target=target, priority=1)
    c = controller(ctx)
    c.set_input("p", [1.0, -2.0, 3.0])
    for k in range(1, 51):
        step(c)
        assert c.joint_positions == pytest.approx(np.array([1.0, -2.0, 3.0]) * (1 - (1 - 4.0 * DT) ** k), abs=1e-9)


def _frame_robot() -> tuple[Context, object]:
    ctx = Context()
    x, y, z, a = (ctx.variable(n, vartype="robot") for n in ("x", "y", "z", "a"))
    pose = frame(rot_z(a), vector(x, y, z))
    target = ctx.create_input_channel_frame("goal")
    ctx.constraint(name="pose", expr=pose, target=target, priority=1)
    ctx.set_output_expression("pose", pose)
    return ctx, target


def test_frame_input_changes_the_target():
    ctx, _ = _frame_robot()
    c = controller(ctx)
    goal = np.eye(4)
    goal[:3, :3] = [[math.cos(0.4), -math.sin(0.4), 0.0], [math.sin(0.4), math.cos(0.4), 0.0], [0.0, 0.0, 1.0]]
    goal[:3, 3] = [0.5, -0.2, 0.1]
    c.set_input("goal", goal)
    for k in range(1, 51):
        step(c)
        assert c.value_of("a") == pytest.approx(0.4 * (1 - (1 - 4.0 * DT) ** k), abs=1e-9)  # rotz row: a - 0.4
    run(c, 500)
    assert c.joint_positions == pytest.approx([0.5, -0.2, 0.1, 0.4], abs=1e-8)
    assert np.asarray(c.outputs()["pose"]) == pytest.approx(goal, abs=1e-8)


def test_frame_input_with_twist_feeds_forward():
    ctx, _ = _frame_robot()
    c = controller(ctx)
    lagging = controller(ctx)
    for k in range(200):
        t = k * DT
        goal = np.eye(4)
        goal[:3, 3] = [0.3 * t, 0.0, 0.0]
        c.set_input("goal", goal, [0.3, 0.0, 0.0, 0.0, 0.0, 0.0])
        lagging.set_input("goal", goal)
        step(c)
        step(lagging)
        assert c.value_of("x") == pytest.approx(0.3 * (t + DT), abs=1e-12)  # a ramp: no lag at all
    assert 0.3 * 2.0 - lagging.value_of("x") == pytest.approx(0.3 / 4.0, rel=1e-3)  # first order lag v / K


def test_outputs_report_the_output_expressions():
    ctx = Context()
    q = ctx.variable("q", vartype="robot", initial=0.25)
    ctx.constraint(name="hold", expr=q, target=0.25, priority=1)
    ctx.set_output_expression("double", 2.0 * q)
    ctx.set_output_expression("point", vector(q, 1.0, ctx.time))
    c = controller(ctx)
    run(c, 10)
    out = c.outputs()
    assert out["double"] == pytest.approx(0.5)
    assert np.asarray(out["point"]).reshape(-1) == pytest.approx([0.25, 1.0, 0.1])


def test_unknown_input_or_variable_is_refused():
    ctx, _ = _held_robot()
    c = controller(ctx)
    with pytest.raises(Exception, match="nosuch"):
        c.set_input("nosuch", 1.0)
    with pytest.raises(Exception, match="nosuch"):
        c.value_of("nosuch")


def _two_equalities_and_a_limit() -> Context:
    ctx = Context()
    q = [ctx.variable(f"q{i}", vartype="robot", initial=0.1 * (i + 1), weight=w) for i, w in enumerate((1.0, 2.0, 0.5))]
    ctx.constraint(name="e1", expr=2.0 * q[0] - q[1], target=1.0, weight=2.0, K=3.0)
    ctx.constraint(name="e2", expr=q[1] + 3.0 * q[2], target=-1.0, weight=0.5, K=5.0)
    ctx.constraint(name="limit", expr=q[0], target_upper=0.05, weight=7.0)
    return ctx


def test_compiled_objective_matches_its_closed_form():
    """H = mu W_var + J^T (W_eq + mu) J (slack block diag(w_ineq + mu)), g = -J^T (W_eq + mu) b."""
    c = controller(_two_equalities_and_a_limit(), soft_equalities="fold")
    p = c.problem()
    p.evaluate(c.z)
    J = np.array([[2.0, -1.0, 0.0], [0.0, 1.0, 3.0]])
    z = np.array([0.1, 0.2, 0.3])
    b = np.array([3.0 * (1.0 - (2 * z[0] - z[1])), 5.0 * (-1.0 - (z[1] + 3 * z[2]))])
    w = np.diag([2.0 + MU, 0.5 + MU])
    H = np.zeros((4, 4))
    H[:3, :3] = MU * np.diag([1.0, 2.0, 0.5]) + J.T @ w @ J
    H[3, 3] = 7.0 + MU
    g = np.concatenate([-J.T @ w @ b, [0.0]])
    assert p.columns == ["q0", "q1", "q2"]
    np.testing.assert_allclose(p.H, H, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(p.g, g, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(p.A, [[1.0, 0.0, 0.0, 1.0]])  # the soft inequality row with its slack


def test_slacked_soft_equalities_match_their_closed_form():
    """Slacked, each soft equality is a row J x + eps = b with its slack's weight on H's diagonal:
    H = diag(mu W_var, W_eq + mu, w_ineq + mu), g = 0, A = [J I 0; limit row 0 1]."""
    c = controller(_two_equalities_and_a_limit(), soft_equalities="slack")
    p = c.problem()
    p.evaluate(c.z)
    z = np.array([0.1, 0.2, 0.3])
    b = np.array([3.0 * (1.0 - (2 * z[0] - z[1])), 5.0 * (-1.0 - (z[1] + 3 * z[2]))])
    assert (p.folded.names, p.slacked.names) == ((), ("global.e1", "global.e2", "global.limit"))
    np.testing.assert_allclose(p.H, np.diag([MU, 2 * MU, 0.5 * MU, 2.0 + MU, 0.5 + MU, 7.0 + MU]), rtol=1e-12)
    np.testing.assert_array_equal(p.g, np.zeros(6))
    np.testing.assert_array_equal(p.A, [[2, -1, 0, 1, 0, 0], [0, 1, 3, 0, 1, 0], [1, 0, 0, 0, 0, 1]])
    np.testing.assert_allclose(p.lower[6:8], b, rtol=1e-12)
    np.testing.assert_allclose(p.upper[6:8], b, rtol=1e-12)


def test_folded_and_slacked_soft_equalities_give_the_same_motion():
    """The same QP either way: 50 ticks of the positioning example (joint limits, a soft distance)
    agree. With DAQP: an active-set solver's solution is exact (PIQP's differs by up to 1e-2 in
    the directions only the regularization weighs, whichever the formulation)."""
    velocities = {}
    for choice in ("fold", "slack"):
        c = controller(load_spec_files([EXAMPLES / "fsm" / "positioning.py"]), soft_equalities=choice)
        c.activate_cmd("+going_to_pos1")
        velocities[choice] = np.array([step(c).joint_velocities for _ in range(50)])
        assert (c.problem().slacked.size > 0) == (choice == "slack")
    assert np.abs(velocities["fold"]).max() > 0.01  # the robot moves
    np.testing.assert_allclose(velocities["slack"], velocities["fold"], atol=1e-6)


@pytest.mark.parametrize("backend, slacked", [("daqp", True), ("piqp", False)])
def test_auto_slacks_for_daqp_and_folds_for_piqp(backend, slacked):
    """The 48-joint-like case: many variables, one soft equality on all of them."""
    ctx = Context()
    q = [ctx.variable(f"q{i}", vartype="robot") for i in range(40)]
    total = q[0]
    for v in q[1:]:
        total = total + v
    ctx.constraint(name="sum", expr=total, target=1.0)
    problem = controller(ctx, backend=backend).problem()
    assert (problem.slacked.names == ("global.sum",)) == slacked


def test_an_unknown_soft_equality_choice_is_refused():
    with pytest.raises(SpecError, match="soft_equalities = 'merge'; valid: auto, fold, slack"):
        ControllerSettings(soft_equalities="merge")
