"""The native step (one C call: QP data, checks, DAQP) gives the Python path's solution.

Each tick's QP, as the native step left it in the problem's buffers, is solved again by PIQP (an
interior-point solver, independent of DAQP's active sets: the native solution is feasible and its
cost is PIQP's; the solutions themselves may differ by 1e-2 along the directions only the
regularization of 1e-4 weighs) and by the daqp package (the same solution); a controller on the
Python path, given the native one's state before each tick, gives the same joint velocities. Several controllers and
problems are alive at once, and the group switches go back and forth between sets seen before.
"""

from __future__ import annotations

import gc

import numpy as np
import pytest
import qpsolvers

import etasl.expr as ex
from etasl.context import Context
from etasl.controller import ControllerSettings, TaskController
from etasl.solver.native import compiler, daqp_c_library
from etasl.specfile import load_spec_files

pytestmark = pytest.mark.skipif(compiler() is None or daqp_c_library() is None,
                                reason="needs a C compiler and DAQP's C library in CasADi's wheel")

DT = 0.01
DEMONSTRATOR = "examples/bimanual/bimanual.py"
POSITIONING = "examples/fsm/positioning.py"
SWITCHES = ("+going_to_pos1", "-going_to_pos1 +going_to_pos2", "-going_to_pos2 +going_to_neutral",
            "-going_to_neutral +going_to_pos1")


def native_controller(spec: str | Context, soft_equalities: str = "auto") -> TaskController:
    ctx = load_spec_files([spec]) if isinstance(spec, str) else spec
    return TaskController(ctx, ControllerSettings(native=True, soft_equalities=soft_equalities))


def wait_for_native(controller: TaskController) -> None:
    """The active set's native step is built and taken (the next tick runs it)."""
    controller.problem()
    for thread in controller.native_threads:
        thread.join()
    assert controller.native_errors == []
    problem = controller.problem()
    problem.take_native()
    assert problem.step is not None


def qp_of(controller: TaskController) -> tuple[np.ndarray, ...]:
    """The QP the last native step solved (its data are still in the buffers), as qpsolvers takes it."""
    p = controller.problem()
    nx = p.n_variables
    lower, upper = p.lower[nx:], p.upper[nx:]
    equal = lower == upper
    above, below = ~equal & np.isfinite(upper), ~equal & np.isfinite(lower)
    G, h = np.vstack([p.A[above], -p.A[below]]), np.concatenate([upper[above], -lower[below]])
    return p.H, p.g, G, h, p.A[equal], upper[equal], p.lower[:nx], p.upper[:nx]


def cost_and_violation(qp: tuple[np.ndarray, ...], x: np.ndarray) -> tuple[float, float]:
    H, g, G, h, A, b, lb, ub = qp
    violation = max(np.max(G @ x - h, initial=0), np.max(np.abs(A @ x - b), initial=0),
                    np.max(lb - x, initial=0), np.max(x - ub, initial=0))
    return float(0.5 * x @ H @ x + g @ x), float(violation)


def compare_with_oracles(controller: TaskController) -> tuple[float, float]:
    """(the native cost above PIQP's, relative; |native x - daqp's x|); asserts feasibility."""
    qp, x = qp_of(controller), controller.problem().x
    empty = lambda a: a if a.size else None  # noqa: E731
    arguments = [empty(a) for a in qp]
    piqp = qpsolvers.solve_qp(*arguments, solver="piqp", eps_abs=1e-10, eps_rel=1e-10)
    daqp = qpsolvers.solve_qp(*arguments, solver="daqp")
    assert piqp is not None and daqp is not None
    cost, violation = cost_and_violation(qp, x)
    piqp_cost, _ = cost_and_violation(qp, piqp)
    assert violation < 1e-7
    return (cost - piqp_cost) / max(1.0, abs(piqp_cost)), float(np.abs(x - daqp).max())


class Pair:
    """A native controller and a Python-path one that starts each tick from the native one's state."""

    def __init__(self, spec: str | Context, soft_equalities: str = "auto"):
        self.native = native_controller(spec, soft_equalities)
        ctx = load_spec_files([spec]) if isinstance(spec, str) else spec
        self.python = TaskController(ctx, ControllerSettings(native=False, soft_equalities=soft_equalities))
        self.worst_piqp = self.worst_daqp = self.worst_python = 0.0

    def activate(self, cmd: str) -> None:
        self.native.activate_cmd(cmd)
        self.python.activate_cmd(cmd)
        wait_for_native(self.native)

    def tick(self) -> None:
        self.python.z[:] = self.native.z
        native, python = self.native.tick(DT), self.python.tick(DT)
        assert native.ok and python.ok, (native.message, python.message)
        assert self.native.problem().native
        above_piqp, from_daqp = compare_with_oracles(self.native)
        self.worst_piqp, self.worst_daqp = max(self.worst_piqp, above_piqp), max(self.worst_daqp, from_daqp)
        self.worst_python = max(self.worst_python, np.abs(native.joint_velocities - python.joint_velocities).max())
        np.testing.assert_allclose(self.native.z, self.python.z, atol=1e-8)  # features and time integrated alike
        self.native.set_joint_positions(self.native.joint_positions + native.joint_velocities * DT)

    def agree(self) -> bool:
        return self.worst_piqp < 1e-7 and self.worst_daqp < 1e-6 and self.worst_python < 1e-6


@pytest.mark.parametrize("soft_equalities", ["fold", "slack"])
def test_the_native_step_solves_the_demonstrator_as_piqp_and_the_python_path_do(soft_equalities):
    pair = Pair(DEMONSTRATOR, soft_equalities)
    wait_for_native(pair.native)
    assert (pair.native.problem().slacked.size > 0) == (soft_equalities == "slack")
    for _ in range(300):
        pair.tick()
    assert pair.agree(), (pair.worst_piqp, pair.worst_daqp, pair.worst_python)


def test_several_controllers_and_problems_keep_their_own_native_state_across_group_switches():
    demonstrator, first, second = Pair(DEMONSTRATOR), Pair(POSITIONING), Pair(POSITIONING)
    wait_for_native(demonstrator.native)
    for cmd in SWITCHES:  # every set of both positioning controllers built, alive at once
        first.activate(cmd)
        second.activate(cmd)
        for _ in range(20):
            for pair in (demonstrator, first, second):
                pair.tick()
        gc.collect()  # builds and steps of other sets stay valid when garbage is collected
    pairs = (demonstrator, first, second)
    assert all(pair.agree() for pair in pairs), [(p.worst_piqp, p.worst_daqp, p.worst_python) for p in pairs]
    assert len({id(p.step) for p in first.native._problems.values()}) == len(first.native._problems)


def test_a_dropped_controller_frees_its_native_steps_and_the_others_go_on():
    kept, dropped = Pair(POSITIONING), native_controller(POSITIONING)
    kept.activate("+going_to_pos1")
    dropped.activate_cmd("+going_to_pos1")
    wait_for_native(dropped)
    dropped.tick(DT)
    del dropped
    gc.collect()
    for _ in range(50):
        kept.tick()
    assert kept.agree()


def failing_spec(kind: str) -> Context:
    """A spec whose tick fails once the input ``r`` is set to 0: an infeasible hard set, a negative
    weight or a Jacobian that is not finite."""
    ctx = Context()
    q = ctx.variable("q", vartype="robot", initial=0.5)
    p = ctx.variable("p", vartype="robot", initial=1.0)
    r = ctx.create_input_channel_scalar("r", 1.0)
    ctx.constraint(name="soft", expr=q + p, target=3.0)
    if kind == "infeasible":
        ctx.constraint(name="low", expr=q + r, target_lower=1.0, priority=1)  # q >= 1 - r
        ctx.constraint(name="high", expr=q, target_upper=0.5, priority=1)
    elif kind == "weight":
        ctx.constraint(name="weighed", expr=p, target=0.0, weight=r - 0.5)
    else:
        ctx.constraint(name="divided", expr=q / r, target=0.0)
    return ctx


@pytest.mark.parametrize("kind", ["infeasible", "weight", "not finite"])
def test_a_failed_native_tick_names_its_cause_as_the_python_path_does(kind):
    ctx = failing_spec(kind)
    native = TaskController(ctx, ControllerSettings(native=True))
    python = TaskController(ctx, ControllerSettings(native=False))
    wait_for_native(native)
    assert native.tick(DT).ok and python.tick(DT).ok
    results = []
    for c in (native, python):
        c.set_input("r", 0.0)
        results.append([c.tick(DT) for _ in range(3)])
        c.set_input("r", 1.0)
        results[-1].append(c.tick(DT))
    for (n, p) in zip(*results):
        assert n.ok == p.ok and n.message == p.message and [e.name for e in n.events] == [e.name for e in p.events]
    assert not results[0][0].ok and results[0][0].message and results[0][-1].ok
    assert native.problem().native


def varying_weight() -> Context:
    """Two joints, a soft equality on both whose weight changes with time: H changes each tick."""
    ctx = Context()
    q = [ctx.variable(f"q{i}", vartype="robot", initial=0.2 * i) for i in range(2)]
    t = ctx.get_scalar_expr("time")
    ctx.constraint(name="sum", expr=q[0] + 2.0 * q[1], target=0.5, weight=1.0 + ex.sqr(ex.sin(3.0 * t)), K=2.0)
    ctx.constraint(name="difference", expr=q[0] - q[1], target=-0.1, weight=0.3, K=1.0)
    ctx.constraint(name="limit", expr=q[1], target_upper=0.25, K=4.0)
    return ctx


@pytest.mark.parametrize("soft_equalities", ["fold", "slack"])
def test_a_hessian_that_changes_each_tick_is_factored_again(soft_equalities):
    pair = Pair(varying_weight(), soft_equalities)
    wait_for_native(pair.native)
    hessians = []
    for _ in range(100):
        pair.tick()
        hessians.append(pair.native.problem().H.copy())
    assert max(np.abs(h - hessians[0]).max() for h in hessians) > 0.5  # the weight did change H
    assert pair.agree(), (pair.worst_piqp, pair.worst_daqp, pair.worst_python)
