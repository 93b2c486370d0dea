"""etasl against Pink (pin-pink) and mink (MuJoCo): the same task with the same limits, all with DAQP,
step times in one process, for the Panda, the UR10, the PR2 (both hands on the demonstrator's
circles), Talos (both hands and feet) and a synthetic chain of N joints with M task rows.

The same task on every side, from the same URDF text:

=================  ==============================  ==============================  ================================
part               Pink                            mink                            etasl
=================  ==============================  ==============================  ================================
model              pinocchio from the URDF,        MuJoCo from the URDF (its       UrdfExpr from the URDF
                   pin.buildReducedModel with      visual and collision elements
                   the other joints locked at 0    removed, the other joints made
                                                   fixed, fusestatic off so every
                                                   link stays a body)
frame goal         FrameTask(position_cost c_p,    FrameTask(body, c_p, c_o,       pose constraint (or position and
                   orientation_cost c_o, gain g)   gain g)                         rotation), weight c², K = g / dt
posture (start)    PostureTask(cost c, gain g)     PostureTask(cost c, gain g)     desired_joint_positions,
                                                                                   weight c², K = g / dt
position limits    ConfigurationLimit (gain 0.5)   ConfigurationLimit (gain 0.5)   URDF limits, K = 0.5 / dt
velocity limits    VelocityLimit (URDF)            VelocityLimit (URDF)            URDF limits (simple bounds)
damping            1e-12                           1e-12                           regularization 1e-12
QP solver          solve_ik(solver="daqp")         solve_ik(solver="daqp")         backend daqp (VM: daqp package;
                                                                                   native: DAQP's C library)
=================  ==============================  ==============================  ================================

A step is the solve and the integration (Pink and mink: ``solve_ik`` + ``integrate_inplace``; etasl:
``tick`` + ``set_joint_positions``), each with its kinematics; where the targets move (the PR2's
circles) each side is given the new targets before its step (``set_target``, ``set_input``: no
feed-forward on any side). Pink's residual J Δq + g e with Δq = v dt is dt (J v + (g / dt) e): the
same first-order error dynamics as K = g / dt, and its costs enter squared.

ROUNDS rounds; in each, every controller makes one run of STEPS steps from the start posture, the
controllers interleaved in blocks of BLOCK steps (the order rotating; the first step of each block
untimed: after a switch it runs 2-4x slower on caches the others have cooled). A ratio is the median
etasl step over the median peer step of the same round; the tables give the median of the rounds'
ratios.

Run alone:  .venv/bin/python benchmarks/peers.py [--robots panda ur10 pr2 talos] [--chains] [--quick]
"""

from __future__ import annotations

import argparse
import json
import math
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import mink
import mujoco
import numpy as np
import pink
import pinocchio as pin
from pink.limits import ConfigurationLimit, VelocityLimit
from pink.tasks import FrameTask, PostureTask

from etasl.context import Context
from etasl.controller import ControllerSettings, TaskController
from etasl.expr import constant, origin, rotation
from etasl.robot import UrdfExpr, find_robot_urdf
from etasl.robot_definitions import PR2_START
from etasl.tasklib import desired_joint_positions
from benchstats import elapsed_s, stats_us

DT = 0.01
STEPS = 600
ROUNDS = 3
BLOCK = 100
LIMIT_GAIN = 0.5  # Pink's default ConfigurationLimit gain (mink's is 0.95: set to 0.5)
DAMPING = 1e-12  # Pink's and mink's default
CONTROLLERS = ("pink", "mink", "etasl VM", "etasl native")


# --- the task -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class FrameGoal:
    """A frame (a URDF link) to bring to a pose: ``target(t)`` is the 4x4 pose in the root link."""

    frame: str
    target: Callable[[float], np.ndarray]
    position_cost: float = 1.0
    orientation_cost: float = 1.0
    moving: bool = False


@dataclass
class Scenario:
    name: str
    urdf: str  # the URDF text every side reads
    joints: list[str]  # the joints that move (the others are locked at 0)
    start: dict[str, float]
    goals: list[FrameGoal]
    gain: float = 1.0  # of the frame goals (Pink's default: dead-beat)
    posture_cost: float = 1e-3
    posture_gain: float = 1.0
    steps: int = STEPS
    notes: str = ""

    @property
    def root(self) -> str:
        return root_link(self.urdf)

    @property
    def task_rows(self) -> int:
        return sum(3 * (g.position_cost > 0) + 3 * (g.orientation_cost > 0) for g in self.goals)


def root_link(urdf: str) -> str:
    root = ET.fromstring(urdf)
    children = {j.find("child").get("link") for j in root.findall("joint")}
    return next(link.get("name") for link in root.findall("link") if link.get("name") not in children)


def pin_configuration(model: pin.Model, values: dict[str, float]) -> np.ndarray:
    """A pinocchio configuration from joint angles by name (a continuous joint is (cos, sin))."""
    q = pin.neutral(model)
    for name, value in values.items():
        joint = model.joints[model.getJointId(name)]
        if joint.nq == 2:
            q[joint.idx_q:joint.idx_q + 2] = math.cos(value), math.sin(value)
        else:
            q[joint.idx_q] = value
    return q


def pin_angles(model: pin.Model, q: np.ndarray, names: list[str]) -> dict[str, float]:
    angles = {}
    for name in names:
        joint = model.joints[model.getJointId(name)]
        if joint.nq == 2:
            angles[name] = math.atan2(q[joint.idx_q + 1], q[joint.idx_q])
        else:
            angles[name] = float(q[joint.idx_q])
    return angles


class Kinematics:
    """Pinocchio's kinematics of a scenario's robot (the reduced model), the yardstick of the errors."""

    def __init__(self, scenario: Scenario):
        full = pin.buildModelFromXML(scenario.urdf)
        locked = [full.getJointId(n) for n in full.names[1:] if n not in scenario.joints]
        self.model = pin.buildReducedModel(full, locked, pin.neutral(full)) if locked else full
        self.data = self.model.createData()

    def poses(self, angles: dict[str, float], frames: list[str]) -> list[pin.SE3]:
        pin.framesForwardKinematics(self.model, self.data, pin_configuration(self.model, angles))
        return [self.data.oMf[self.model.getFrameId(f)].copy() for f in frames]


def fixed_target(kinematics: Kinematics, goal_angles: dict[str, float], frame: str) -> Callable[[float], np.ndarray]:
    pose = kinematics.poses(goal_angles, [frame])[0].homogeneous.copy()
    return lambda t: pose


# --- the controllers ------------------------------------------------------------------------------
class PinkRunner:
    name = "pink"

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        self.model = Kinematics(scenario).model
        self.data = self.model.createData()
        self.frames = [FrameTask(g.frame, position_cost=g.position_cost, orientation_cost=g.orientation_cost,
                                 gain=scenario.gain) for g in scenario.goals]
        posture = PostureTask(cost=scenario.posture_cost, gain=scenario.posture_gain)
        posture.set_target(pin_configuration(self.model, scenario.start))
        self.tasks = [*self.frames, posture]
        self.limits = [ConfigurationLimit(self.model, config_limit_gain=LIMIT_GAIN), VelocityLimit(self.model)]
        self.moving = [(task, goal) for task, goal in zip(self.frames, scenario.goals) if goal.moving]
        for task, goal in zip(self.frames, scenario.goals):
            task.set_target(pin.SE3(goal.target(0.0)))
        self.reset()

    def reset(self) -> None:
        self.t = 0.0
        self.configuration = pink.Configuration(self.model, self.data, pin_configuration(self.model, self.scenario.start))

    def step(self) -> None:
        for task, goal in self.moving:
            task.set_target(pin.SE3(goal.target(self.t)))
        v = pink.solve_ik(self.configuration, self.tasks, DT, solver="daqp", damping=DAMPING, limits=self.limits)
        self.configuration.integrate_inplace(v, DT)
        self.t += DT

    def angles(self) -> dict[str, float]:
        return pin_angles(self.model, self.configuration.q, self.scenario.joints)


def mujoco_model(urdf: str, joints: list[str]) -> mujoco.MjModel:
    """MuJoCo's model of the URDF: no visual or collision elements (kinematics and inertias suffice
    for IK), the joints not in ``joints`` made fixed (at 0, as the other sides lock them), every link
    a body of its own (``fusestatic`` off: a frame task may name a link behind a fixed joint)."""
    root = ET.fromstring(urdf)
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for element in link.findall(tag):
                link.remove(element)
    for joint in root.findall("joint"):
        if joint.get("type") != "fixed" and joint.get("name") not in joints:
            joint.set("type", "fixed")
            for tag in ("mimic", "limit", "axis", "dynamics", "safety_controller", "calibration"):
                for element in joint.findall(tag):
                    joint.remove(element)
    for element in root.findall("mujoco"):
        root.remove(element)
    options = ET.SubElement(root, "mujoco")
    ET.SubElement(options, "compiler", fusestatic="false", balanceinertia="true", discardvisual="true")
    return mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))


def urdf_velocity_limits(urdf: str, joints: list[str]) -> dict[str, float]:
    limits = {}
    for joint in ET.fromstring(urdf).findall("joint"):
        limit = joint.find("limit")
        if joint.get("name") in joints and limit is not None and float(limit.get("velocity", 0)) > 0:
            limits[joint.get("name")] = float(limit.get("velocity"))
    return limits


class MinkRunner:
    name = "mink"

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        self.model = mujoco_model(scenario.urdf, scenario.joints)
        self.qpos = {name: int(self.model.jnt_qposadr[mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, name)])
                     for name in scenario.joints}
        self.frames = [mink.FrameTask(g.frame, "body", position_cost=g.position_cost,
                                      orientation_cost=g.orientation_cost, gain=scenario.gain) for g in scenario.goals]
        posture = mink.PostureTask(self.model, cost=scenario.posture_cost, gain=scenario.posture_gain)
        posture.set_target(self._q(scenario.start))
        self.tasks = [*self.frames, posture]
        self.limits = [mink.ConfigurationLimit(self.model, gain=LIMIT_GAIN),
                       mink.VelocityLimit(self.model, urdf_velocity_limits(scenario.urdf, scenario.joints))]
        self.moving = [(task, goal) for task, goal in zip(self.frames, scenario.goals) if goal.moving]
        for task, goal in zip(self.frames, scenario.goals):
            task.set_target(mink.SE3.from_matrix(goal.target(0.0)))
        self.reset()

    def _q(self, values: dict[str, float]) -> np.ndarray:
        q = np.zeros(self.model.nq)
        for name, value in values.items():
            q[self.qpos[name]] = value
        return q

    def reset(self) -> None:
        self.t = 0.0
        self.configuration = mink.Configuration(self.model, self._q(self.scenario.start))

    def step(self) -> None:
        for task, goal in self.moving:
            task.set_target(mink.SE3.from_matrix(goal.target(self.t)))
        v = mink.solve_ik(self.configuration, self.tasks, DT, "daqp", damping=DAMPING, limits=self.limits)
        self.configuration.integrate_inplace(v, DT)
        self.t += DT

    def angles(self) -> dict[str, float]:
        q = self.configuration.q
        return {name: float(q[i]) for name, i in self.qpos.items()}


class EtaslRunner:
    def __init__(self, scenario: Scenario, native: bool):
        self.scenario = scenario
        self.name = "etasl native" if native else "etasl VM"
        start = time.perf_counter_ns()
        ctx, self.inputs = etasl_context(scenario)
        self.build_s = elapsed_s(start)
        start = time.perf_counter_ns()
        settings = ControllerSettings(backend="daqp", regularization=DAMPING, native=native)
        self.controller = TaskController(ctx, settings)
        self.controller.problem()
        self.compile_s = elapsed_s(start)
        for thread in self.controller.native_threads:
            thread.join()
        if self.controller.native_errors:
            raise RuntimeError(f"{scenario.name}: native build failed: {self.controller.native_errors}")
        self.native_ready_s = elapsed_s(start) if native else None
        self.names = self.controller.robot_names
        self.reset()

    def reset(self) -> None:
        self.t = 0.0
        self._q = np.array([self.scenario.start.get(n, 0.0) for n in self.names])
        self.controller.set_joint_positions(self._q)

    def step(self) -> None:
        controller = self.controller
        for name, goal in self.inputs:
            controller.set_input(name, goal.target(self.t)[:3, 3])
        result = controller.tick(DT)
        if not result.ok:
            raise RuntimeError(f"{self.scenario.name}: {result.message}")
        self._q = self._q + result.joint_velocities * DT
        controller.set_joint_positions(self._q)
        self.t += DT

    def angles(self) -> dict[str, float]:
        return dict(zip(self.names, (float(v) for v in self._q)))


def etasl_context(scenario: Scenario) -> tuple[Context, list[tuple[str, FrameGoal]]]:
    ctx = Context()
    robot = UrdfExpr(K_limits=LIMIT_GAIN / DT)
    robot.readFromString(scenario.urdf)
    for i, goal in enumerate(scenario.goals):
        robot.addTransform(f"goal{i}", goal.frame, scenario.root)
    frames = robot.getExpressions(ctx)
    ctx.set_initial_scalar_values({n: v for n, v in scenario.start.items() if ctx.has_variable(n)})
    K, inputs = scenario.gain / DT, []
    for i, goal in enumerate(scenario.goals):
        frame, pose = frames[f"goal{i}"], goal.target(0.0)
        if goal.moving:  # only moving positions: an input channel, set before each step
            if goal.orientation_cost:
                raise ValueError("moving goals are positions only here")
            channel = ctx.create_input_channel_vector(f"target{i}", list(pose[:3, 3]))
            ctx.constraint(name=f"goal{i}", expr=origin(frame) - channel, K=K, weight=goal.position_cost ** 2,
                           priority=2)
            inputs.append((f"target{i}", goal))
        elif goal.position_cost == goal.orientation_cost:
            ctx.constraint(name=f"goal{i}", expr=frame, target=constant(pose), K=K,
                           weight=goal.position_cost ** 2, priority=2)
        else:
            if goal.position_cost:
                ctx.constraint(name=f"goal{i}:position", expr=origin(frame), target=constant(pose[:3, 3].copy()),
                               K=K, weight=goal.position_cost ** 2, priority=2)
            if goal.orientation_cost:
                ctx.constraint(name=f"goal{i}:rotation", expr=rotation(frame), target=constant(pose[:3, :3].copy()),
                               K=K, weight=goal.orientation_cost ** 2, priority=2)
    desired_joint_positions(ctx, "posture", {n: scenario.start.get(n, 0.0) for n in scenario.joints},
                            K=scenario.posture_gain / DT, weight=scenario.posture_cost ** 2)
    return ctx, inputs


# --- the scenarios --------------------------------------------------------------------------------
def robot_urdf(name: str) -> str:
    return find_robot_urdf(name).read_text()


def reach(name: str, robot: str, joints: list[str], start: list[float], goal: list[float], frames: list[str],
          **options) -> Scenario:
    """Frame goals at the frames' poses in the goal posture, from the start posture."""
    scenario = Scenario(name, robot_urdf(robot), joints, dict(zip(joints, start)), [], **options)
    kinematics = Kinematics(scenario)
    goal_angles = dict(zip(joints, goal))
    scenario.goals = [FrameGoal(f, fixed_target(kinematics, goal_angles, f)) for f in frames]
    return scenario


def panda() -> Scenario:
    joints = [f"panda_joint{i}" for i in range(1, 8)]
    return reach("panda", "panda", joints, [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785],
                 [0.6, -0.3, -0.4, -2.0, 0.4, 2.1, 1.2], ["panda_hand"])


def ur10() -> Scenario:
    joints = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
              "wrist_3_joint"]
    return reach("ur10", "ur10", joints, [0.0, -1.2, 1.4, -1.8, -1.57, 0.0], [0.5, -1.5, 1.8, -2.1, -1.2, 0.6],
                 ["tool0"])


def talos() -> Scenario:
    """Fixed base (etasl's URDF reader has no floating base): legs, torso and arms move the hands and
    the soles to their poses in a crouched posture with the arms raised."""
    legs = [f"leg_{side}_{i}_joint" for side in ("left", "right") for i in range(1, 7)]
    arms = [f"arm_{side}_{i}_joint" for side in ("left", "right") for i in range(1, 8)]
    joints = legs + ["torso_1_joint", "torso_2_joint"] + arms
    leg, arm_left = [0.0, 0.0, -0.411, 0.859, -0.448, -0.001], [0.258, 0.173, -0.0002, -0.525, 0.0, 0.0, 0.1]
    arm_right = [-0.258, -0.173, 0.0002, -0.525, 0.0, 0.0, 0.1]
    start = leg + leg + [0.0, 0.006] + arm_left + arm_right
    crouch, raised_left = [0.05, 0.05, -0.7, 1.3, -0.6, 0.0], [0.6, 0.4, 0.2, -1.2, 0.3, 0.2, 0.1]
    raised_right = [-0.6, -0.4, -0.2, -1.2, -0.3, -0.2, 0.1]
    goal = crouch + [-0.05, -0.05, -0.7, 1.3, -0.6, 0.0] + [0.2, 0.1] + raised_left + raised_right
    frames = ["gripper_left_base_link", "gripper_right_base_link", "left_sole_link", "right_sole_link"]
    return reach("talos", "talos", joints, start, goal, frames)


def circle(center: tuple[float, float, float], radius: float, speed: float) -> Callable[[float], np.ndarray]:
    """The demonstrator's trajectory_circular at path speed ``speed`` (etasl.geometric)."""

    def target(t: float) -> np.ndarray:
        pose = np.eye(4)
        angle = speed * t / radius
        pose[:3, 3] = center[0] + radius * math.cos(angle), center[1] + radius * math.sin(angle), center[2]
        return pose

    return target


def pr2() -> Scenario:
    """The demonstrator's task as far as the peers can state it: both hands' positions on the
    demonstrator's circles (weight 4, K 4; the left at the nominal 0.2 m/s of its path variable), its
    background posture (weight 1e-5, K 1), the robot's limits; not its collision, plane and camera
    constraints or its path variable, and so not its head (the camera's joints)."""
    joints = [name for name in PR2_START if not name.startswith("head")]
    goals = [FrameGoal("l_gripper_tool_frame", circle((0.55, 0.08, 0.8), 0.15, 0.2), 2.0, 0.0, moving=True),
             FrameGoal("r_gripper_tool_frame", circle((0.55, -0.08, 0.8), 0.15, -0.12), 2.0, 0.0, moving=True)]
    return Scenario("pr2", robot_urdf("pr2"), joints, {n: PR2_START[n] for n in joints}, goals, gain=4 * DT,
                    posture_cost=math.sqrt(1e-5), posture_gain=1 * DT, steps=1200)


def chain_urdf(joints: int) -> str:
    """A chain of revolute joints about z and y in turn, links of 0.1 m (mass 0.2 kg)."""
    parts = ['<robot name="chain">']
    for i in range(joints + 1):
        parts.append(f'<link name="link{i}"><inertial><mass value="0.2"/><origin xyz="0 0 0.05"/>'
                     f'<inertia ixx="2e-4" iyy="2e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial></link>')
    for i in range(1, joints + 1):
        axis = "0 0 1" if i % 2 else "0 1 0"
        parts.append(f'<joint name="joint{i}" type="revolute"><parent link="link{i - 1}"/><child link="link{i}"/>'
                     f'<origin xyz="0 0 {0.1 if i > 1 else 0.0}"/><axis xyz="{axis}"/>'
                     f'<limit lower="-2.8" upper="2.8" velocity="2.0" effort="10"/></joint>')
    parts.append("</robot>")
    return "".join(parts)


def chain(joints: int, frames: int, steps: int = 300) -> Scenario:
    """``frames`` pose goals (6 rows each) on links spread along the chain (several on one link when
    there are more goals than links), at the links' poses in a random posture."""
    names = [f"joint{i}" for i in range(1, joints + 1)]
    rng = np.random.default_rng(joints * 1000 + frames)
    scenario = Scenario(f"chain {joints} x {6 * frames}", chain_urdf(joints), names,
                        dict(zip(names, 0.1 * rng.standard_normal(joints))), [], steps=steps)
    kinematics = Kinematics(scenario)
    goal = dict(zip(names, 0.4 * rng.standard_normal(joints)))
    links = [f"link{joints - (k * joints) // frames % joints}" for k in range(frames)]  # the first at the end
    scenario.goals = [FrameGoal(link, fixed_target(kinematics, goal, link)) for link in links]
    return scenario


ROBOTS: dict[str, Callable[[], Scenario]] = {"panda": panda, "ur10": ur10, "pr2": pr2, "talos": talos}
# rows at a fixed number of joints, joints at a fixed number of rows (6 rows a frame goal)
# (generated C code grows with rows x joints; at 100 joints gcc takes 90 s to build it)
ROW_SWEEP = [(12, k) for k in (2, 5, 17, 50, 167)]
JOINT_SWEEP = [(n, 2) for n in (6, 12, 24, 48)]


# --- measuring ------------------------------------------------------------------------------------
def run_steps(runner, count: int) -> np.ndarray:
    clock = time.perf_counter_ns
    times = np.empty(count, dtype=np.int64)
    for k in range(count):
        start = clock()
        runner.step()
        times[k] = clock() - start
    return times


def task_errors(kinematics: Kinematics, scenario: Scenario, angles: dict[str, float], t: float) -> tuple[float, float]:
    """The largest position (m) and orientation (rad) error of the frame goals at time t."""
    poses = kinematics.poses(angles, [g.frame for g in scenario.goals])
    position = orientation = 0.0
    for pose, goal in zip(poses, scenario.goals):
        target = goal.target(t)
        position = max(position, float(np.linalg.norm(pose.translation - target[:3, 3])))
        if goal.orientation_cost:
            orientation = max(orientation, float(np.linalg.norm(pin.log3(pose.rotation.T @ target[:3, :3]))))
    return position, orientation


def measure(scenario: Scenario, rounds: int = ROUNDS, block: int = BLOCK, steps: int | None = None) -> dict:
    steps = steps or scenario.steps
    started = time.perf_counter()
    runners = [PinkRunner(scenario), MinkRunner(scenario), EtaslRunner(scenario, native=False),
               EtaslRunner(scenario, native=True)]
    kinematics = Kinematics(scenario)
    medians: dict[str, list[float]] = {r.name: [] for r in runners}
    samples: dict[str, list[np.ndarray]] = {r.name: [] for r in runners}
    errors: dict[str, tuple[float, float]] = {}
    for round_ in range(rounds):
        for runner in runners:
            runner.reset()
        times: dict[str, list[np.ndarray]] = {r.name: [] for r in runners}
        for b in range(-(-steps // block)):
            size = min(block, steps - b * block)
            for i in np.roll(np.arange(len(runners)), -(b + round_)):
                run_steps(runners[i], 1)  # untimed: the caches are cold after a switch
                times[runners[i].name].append(run_steps(runners[i], size - 1))
        for runner in runners:
            joined = np.concatenate(times[runner.name])
            medians[runner.name].append(float(np.median(joined)))
            samples[runner.name].append(joined)
            errors[runner.name] = task_errors(kinematics, scenario, runner.angles(), runner.t - DT)
    result = {"scenario": scenario.name, "joints": len(scenario.joints), "task_rows": scenario.task_rows,
              "posture_rows": len(scenario.joints), "steps": steps, "rounds": rounds, "notes": scenario.notes,
              "controllers": {}}
    for runner in runners:
        name = runner.name
        entry = {"step": stats_us(np.concatenate(samples[name])), "round_medians_us": [m * 1e-3 for m in medians[name]],
                 "final_position_error_m": errors[name][0], "final_orientation_error_rad": errors[name][1]}
        for peer in ("pink", "mink"):
            entry[f"ratio_to_{peer}"] = float(np.median([m / p for m, p in zip(medians[name], medians[peer])]))
        for attr in ("build_s", "compile_s", "native_ready_s"):
            if hasattr(runner, attr):
                entry[attr] = getattr(runner, attr)
        result["controllers"][name] = entry
    result["duration_s"] = round(time.perf_counter() - started, 1)
    return result


def growth(results: list[dict], key: str) -> dict[str, float]:
    """The exponent of each controller's median step against ``key`` (a log-log fit over the sweep)."""
    sizes = np.log([r[key] for r in results])
    return {name: float(np.polyfit(sizes, np.log([r["controllers"][name]["step"]["median_us"] for r in results]), 1)[0])
            for name in CONTROLLERS}


def measure_all(robots: list[str], chains: bool, quick: bool = False) -> dict:
    rounds, steps = (1, 200) if quick else (ROUNDS, None)
    result = {"robots": [measure(ROBOTS[name](), rounds, steps=steps) for name in robots]}
    if chains:
        rows = [measure(chain(n, k), rounds, steps=steps) for n, k in ROW_SWEEP]
        joints = [measure(chain(n, k), rounds, steps=steps) for n, k in JOINT_SWEEP]
        result["chain_rows"] = {"runs": rows, "exponent": growth(rows, "task_rows")}
        result["chain_joints"] = {"runs": joints, "exponent": growth(joints, "joints")}
    return result


# --- reporting ------------------------------------------------------------------------------------
def table(runs: list[dict], title: str) -> str:
    lines = [f"| {title} | joints | task rows | Pink µs | mink µs | etasl VM µs | etasl native µs "
             "| native / Pink | native / mink | VM / Pink | VM / mink | final error (m, rad): Pink; mink; etasl |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in runs:
        c = r["controllers"]
        med = {n: c[n]["step"]["median_us"] for n in CONTROLLERS}
        err = "; ".join(f"{c[n]['final_position_error_m']:.0e}, {c[n]['final_orientation_error_rad']:.0e}"
                        for n in ("pink", "mink", "etasl native"))
        lines.append(f"| {r['scenario']} | {r['joints']} | {r['task_rows']} | {med['pink']:.1f} | {med['mink']:.1f} "
                     f"| {med['etasl VM']:.1f} | {med['etasl native']:.1f} "
                     f"| {c['etasl native']['ratio_to_pink']:.3f} | {c['etasl native']['ratio_to_mink']:.3f} "
                     f"| {c['etasl VM']['ratio_to_pink']:.3f} | {c['etasl VM']['ratio_to_mink']:.3f} | {err} |")
    return "\n".join(lines)


def growth_line(sweep: dict, what: str) -> str:
    parts = ", ".join(f"{name} {value:.2f}" for name, value in sweep["exponent"].items())
    return f"Step time ~ {what}^k, k fitted over the sweep: {parts}."


def report(result: dict) -> str:
    parts = [table(result["robots"], "robot")]
    if "chain_rows" in result:
        parts += [table(result["chain_rows"]["runs"], "chain, rows sweep"), growth_line(result["chain_rows"], "rows"),
                  table(result["chain_joints"]["runs"], "chain, joints sweep"),
                  growth_line(result["chain_joints"], "joints")]
    return "\n\n".join(parts)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", nargs="*", default=list(ROBOTS), choices=list(ROBOTS))
    parser.add_argument("--chains", action="store_true", help="also the synthetic chain's sweeps")
    parser.add_argument("--quick", action="store_true", help="one round of 200 steps (a check, not a measurement)")
    parser.add_argument("--json", type=Path, help="write the results to this file")
    args = parser.parse_args()
    result = measure_all(args.robots, args.chains, args.quick)
    print(report(result))
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
