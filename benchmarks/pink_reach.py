"""The Panda reaching a pose: etasl against Pink (pin-pink), both with DAQP, step times in one process.

The same task on both sides, 7 arm joints (the fingers are not part of it: Pink gets a reduced model
with the finger joints locked, etasl asks for the pose of ``panda_hand``, whose chain has no finger):

===================  ==========================================  ===============================================
part                 Pink                                        etasl
===================  ==========================================  ===============================================
pose of panda_hand   FrameTask(position_cost 1, orientation_     Frame constraint ee == target, weight 1,
                     cost 1), gain 1 (Pink's default)            K = gain / dt
posture (start q)    PostureTask(cost 1e-3), gain 1              desired_joint_positions, weight 1e-6 (= cost²),
                                                                 K = gain / dt
position limits      ConfigurationLimit (gain 0.5)               UrdfExpr position limits (hard), K = 0.5 / dt
velocity limits      VelocityLimit (URDF)                        UrdfExpr box constraints (URDF)
regularization       damping 1e-12                               regularization 1e-12
QP solver            solve_ik(..., solver="daqp")                ControllerSettings(backend="daqp")
===================  ==========================================  ===============================================

Pink's task residual is J Δq + gain e with Δq = v dt, i.e. dt (J v + (gain/dt) e): the same first-order
error dynamics as etasl's K = gain / dt. A step is ``solve_ik`` + ``integrate_inplace`` for Pink and
``tick`` + ``set_joint_positions`` for etasl (each includes its kinematics). ROUNDS rounds; in each, every
controller makes one reach of STEPS steps from the same start configuration to the same target, the three
reaches interleaved in blocks of BLOCK steps (the order rotating). The first step of each block is not
timed (after a switch it runs 2-4x slower on caches the other controllers have cooled). The ratio is
etasl's median step over Pink's median step of the same round; the table gives the median of the ratios.

Run alone:  .venv/bin/python benchmarks/pink_reach.py
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import pink
import pinocchio as pin
from pink.limits import ConfigurationLimit, VelocityLimit
from pink.tasks import FrameTask, PostureTask

from etasl.context import Context
from etasl.controller import ControllerSettings, TaskController
from etasl.expr import constant
from etasl.robot import UrdfExpr, find_robot_urdf
from etasl.tasklib import desired_joint_positions
from benchstats import elapsed_s, stats_us

DT = 0.01
STEPS = 2000
ROUNDS = 5
BLOCK = 200  # steps of one controller before the next one takes its turn
FRAME = "panda_hand"
FINGERS = ("panda_finger_joint1", "panda_finger_joint2")
Q_START = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])  # the Panda's "ready" posture
Q_GOAL = np.array([0.6, -0.3, -0.4, -2.0, 0.4, 2.1, 1.2])  # the target is the hand's pose here
GAIN = 1.0  # Pink's default task gain (dead-beat)
POSTURE_COST = 1e-3
LIMIT_GAIN = 0.5  # Pink's default ConfigurationLimit gain
DAMPING = 1e-12  # Pink's default
REACHED_M = 1e-3  # "reached": position error below 1 mm and orientation error below 1 mrad


# --- the model and the target -------------------------------------------------------------------
def arm_model() -> pin.Model:
    """The Panda without its finger joints (locked at 0)."""
    full = pin.buildModelFromUrdf(str(find_robot_urdf("panda")))
    locked = [full.getJointId(name) for name in FINGERS]
    return pin.buildReducedModel(full, locked, pin.neutral(full))


def hand_pose(model: pin.Model, q: np.ndarray) -> pin.SE3:
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    return data.oMf[model.getFrameId(FRAME)].copy()


def pose_errors(model: pin.Model, q: np.ndarray, target: pin.SE3) -> tuple[float, float]:
    """(position error in m, orientation error in rad) of the hand at q."""
    pose = hand_pose(model, q)
    position = float(np.linalg.norm(pose.translation - target.translation))
    orientation = float(np.linalg.norm(pin.log3(pose.rotation.T @ target.rotation)))
    return position, orientation


# --- the two controllers ------------------------------------------------------------------------
class PinkReach:
    name = "pink"

    def __init__(self, model: pin.Model, target: pin.SE3):
        self.model, self.data = model, model.createData()
        frame = FrameTask(FRAME, position_cost=1.0, orientation_cost=1.0, gain=GAIN)
        frame.set_target(target)
        posture = PostureTask(cost=POSTURE_COST, gain=GAIN)
        posture.set_target(Q_START)
        self.tasks = [frame, posture]
        self.limits = [ConfigurationLimit(model, config_limit_gain=LIMIT_GAIN), VelocityLimit(model)]
        self.reset()

    def reset(self) -> None:
        self.configuration = pink.Configuration(self.model, self.data, Q_START.copy())

    def step(self) -> None:
        v = pink.solve_ik(self.configuration, self.tasks, DT, solver="daqp", damping=DAMPING, limits=self.limits)
        self.configuration.integrate_inplace(v, DT)

    @property
    def q(self) -> np.ndarray:
        return self.configuration.q


def etasl_context(target: pin.SE3) -> tuple[Context, list[str]]:
    ctx = Context()
    robot = UrdfExpr(K_limits=LIMIT_GAIN / DT)
    robot.readFromFile("panda")
    robot.addTransform("ee", FRAME, "panda_link0")
    ee = robot.getExpressions(ctx)["ee"]
    joints = robot.getJointNames()
    ctx.constraint(name="reach", expr=ee, target=constant(target.homogeneous), K=GAIN / DT, weight=1.0, priority=2)
    desired_joint_positions(ctx, "posture", dict(zip(joints, Q_START)), K=GAIN / DT, weight=POSTURE_COST ** 2)
    return ctx, joints


class EtaslReach:
    def __init__(self, target: pin.SE3, native: bool):
        self.name = "etasl native" if native else "etasl VM"
        start = time.perf_counter_ns()
        ctx, joints = etasl_context(target)
        self.build_s = elapsed_s(start)
        start = time.perf_counter_ns()
        settings = ControllerSettings(backend="daqp", regularization=DAMPING, native=native)
        self.controller = TaskController(ctx, settings)
        self.controller.problem()
        self.compile_s = elapsed_s(start)
        for thread in self.controller.native_threads:
            thread.join()
        self.native_ready_s = elapsed_s(start) if native else None
        self.order = np.array([joints.index(name) for name in self.controller.robot_names])
        self.reset()

    def reset(self) -> None:
        self._q = Q_START[self.order].copy()
        self.controller.set_joint_positions(self._q)

    def step(self) -> None:
        result = self.controller.tick(DT)
        if not result.ok:
            raise RuntimeError(result.message)
        self._q = self._q + result.joint_velocities * DT
        self.controller.set_joint_positions(self._q)

    @property
    def q(self) -> np.ndarray:
        q = np.empty(self.order.size)
        q[self.order] = self._q
        return q


# --- measuring ----------------------------------------------------------------------------------
def steps(runner, model: pin.Model, target: pin.SE3, count: int, reach: dict) -> None:
    """``count`` more steps of a reach: their times (ns) and the step at which the target was reached
    (checked after the steps, so that no kinematics of the checker runs between timed steps)."""
    clock = time.perf_counter_ns
    times = np.empty(count, dtype=np.int64)
    visited = np.empty((count, Q_START.size))
    for k in range(count):
        start = clock()
        runner.step()
        times[k] = clock() - start
        visited[k] = runner.q
    if reach["reached_after_steps"] is None:
        arrived = [k for k, q in enumerate(visited) if max(pose_errors(model, q, target)) < REACHED_M]
        reach["reached_after_steps"] = reach["done"] + arrived[0] + 1 if arrived else None
    reach["times"].append(times)
    reach["done"] += count


def reach_round(runners, model: pin.Model, target: pin.SE3, count: int, block: int, turn: int) -> list[dict]:
    """One reach of every runner from the start configuration, in interleaved blocks of ``block`` steps
    (the order rotating), so that slow phases of the machine hit all runners alike."""
    reaches = [{"times": [], "done": 0, "reached_after_steps": None} for _ in runners]
    for runner in runners:
        runner.reset()
    for b in range(-(-count // block)):
        size = min(block, count - b * block)
        for i in np.roll(np.arange(len(runners)), -(b + turn)):
            steps(runners[i], model, target, 1, reaches[i])  # untimed: the caches are cold after a switch
            reaches[i]["times"].pop()
            steps(runners[i], model, target, size - 1, reaches[i])
    for runner, reach in zip(runners, reaches):
        reach["times"] = np.concatenate(reach["times"])
        reach["position_error_m"], reach["orientation_error_rad"] = pose_errors(model, runner.q, target)
    return reaches


def measure(count: int = STEPS, rounds: int = ROUNDS, block: int = BLOCK) -> dict:
    model = arm_model()
    target = hand_pose(model, Q_GOAL)
    runners = [PinkReach(model, target), EtaslReach(target, native=False), EtaslReach(target, native=True)]
    samples: dict[str, list[dict]] = {r.name: [] for r in runners}
    for round_ in range(rounds):
        for runner, reach in zip(runners, reach_round(runners, model, target, count, block, round_)):
            samples[runner.name].append(reach)
    return summary(runners, samples, target, model)


def summary(runners, samples: dict[str, list[dict]], target: pin.SE3, model: pin.Model) -> dict:
    pink_medians = [float(np.median(r["times"])) for r in samples["pink"]]
    result = {"dt": DT, "steps": len(samples["pink"][0]["times"]), "rounds": len(pink_medians),
              "start_error": dict(zip(("position_m", "orientation_rad"), pose_errors(model, Q_START, target))),
              "controllers": {}}
    for runner in runners:
        runs = samples[runner.name]
        medians = [float(np.median(r["times"])) for r in runs]
        entry = {
            "round_medians_us": [m * 1e-3 for m in medians],
            "step": stats_us(np.concatenate([r["times"] for r in runs])),
            "ratio_to_pink_per_round": [m / p for m, p in zip(medians, pink_medians)],
            "position_error_m": runs[-1]["position_error_m"],
            "orientation_error_rad": runs[-1]["orientation_error_rad"],
            "reached_after_steps": runs[-1]["reached_after_steps"],
        }
        entry["ratio_to_pink"] = float(np.median(entry["ratio_to_pink_per_round"]))
        for name in ("build_s", "compile_s", "native_ready_s"):
            if hasattr(runner, name):
                entry[name] = getattr(runner, name)
        result["controllers"][runner.name] = entry
    return result


# --- reporting ----------------------------------------------------------------------------------
def table(result: dict) -> str:
    lines = ["| Panda reach (DAQP) | median step µs | p99 µs | ratio to Pink | final position error m "
             "| final orientation error rad | reached (1 mm, 1 mrad) after steps |",
             "|---|---|---|---|---|---|---|"]
    for name, c in result["controllers"].items():
        s = c["step"]
        lines.append(f"| {name} | {s['median_us']:.1f} | {s['p99_us']:.1f} | {c['ratio_to_pink']:.2f} "
                     f"| {c['position_error_m']:.1e} | {c['orientation_error_rad']:.1e} | {c['reached_after_steps']} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=STEPS)
    parser.add_argument("--rounds", type=int, default=ROUNDS)
    parser.add_argument("--json", type=Path, help="write the results to this file")
    args = parser.parse_args()
    result = measure(args.steps, args.rounds)
    print(table(result))
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
