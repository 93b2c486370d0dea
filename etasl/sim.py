"""The simulated robot (the embedded default driver) and the simulation loop that writes a trace."""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Protocol

import numpy as np

from .context import Context
from .controller import ControllerSettings, InitializationResult, TaskController, TickResult
from .errors import SpecError


CLAMP_TOLERANCE = 1e-6  # relative: a QP meets its bounds to about its tolerance, which is no fault


def limit_velocities(qdot: np.ndarray, limits: np.ndarray) -> tuple[np.ndarray, bool]:
    """What may reach a robot: ``qdot`` within ``±limits`` (one per joint, inf: none), and whether
    that changed it beyond CLAMP_TOLERANCE.

    The QP already bounds the joint velocities by these limits; this is the safety net behind it. A
    setpoint beyond them is scaled down as a whole, so that the joints keep the direction of motion
    the controller chose (clipping each joint alone would bend the path); one with a non-finite
    velocity means nothing, and becomes zeros.
    """
    qdot = np.asarray(qdot, dtype=float)
    if not np.all(np.isfinite(qdot)):
        return np.zeros_like(qdot), True
    speed = np.abs(qdot)
    over = speed > limits * (1.0 + CLAMP_TOLERANCE) + CLAMP_TOLERANCE
    scale = float(np.min(limits[over] / speed[over])) if over.any() else 1.0
    return np.clip(qdot * scale, -limits, limits), bool(over.any())


@dataclass
class SimulatedRobot:
    """A perfect velocity-controlled robot: q(t + dt) = q(t) + qdot dt.

    With ``velocity_limits`` (one per joint, inf: none) each step's qdot goes through
    ``limit_velocities`` first; ``clamped`` counts the steps it changed.
    """

    q: np.ndarray
    velocity_limits: np.ndarray | None = None
    clamped: int = 0

    def step(self, qdot: np.ndarray, dt: float) -> np.ndarray:
        if self.velocity_limits is not None:
            qdot, changed = limit_velocities(qdot, self.velocity_limits)
            self.clamped += changed
        self.q = self.q + qdot * dt
        return self.q


TEXT_COLUMNS = ("events", "fsm_state")  # the trace file's columns that are not numbers


def read_trace(path: str | Path) -> dict[str, np.ndarray]:
    """The numeric columns of a trace file that ``Trace.write_csv`` wrote (etasl.table: CSV or Parquet)."""
    from .table import read_table

    return read_table(path, skip=TEXT_COLUMNS).columns


@dataclass
class Trace:
    """One row per tick: time, robot and feature variables, scalar outputs, the events of that tick."""

    columns: list[str]
    rows: list[list[float]] = field(default_factory=list)
    events: list[str] = field(default_factory=list)
    error: str | None = None
    initialization: InitializationResult | None = None
    fsm_state: list[str] | None = None  # with a statechart: its active leaf's full name during each tick
    warnings: list[str] = field(default_factory=list)
    finished: bool = False  # the run finished (an exit monitor, setFinishStatus) before its duration
    joints: list[str] = field(default_factory=list)  # which columns are robot variables,
    features: list[str] = field(default_factory=list)  # and which feature variables
    velocities: list[np.ndarray] = field(default_factory=list)  # each row's joint velocities (the tick's setpoint)
    frames: dict[str, list[np.ndarray]] = field(default_factory=dict)  # each Frame output, 4x4, one per row

    def column(self, name: str) -> np.ndarray:
        if name == "fsm_state" and self.fsm_state is not None:
            return np.array(self.fsm_state, dtype=object)
        return np.array([row[self.columns.index(name)] for row in self.rows])

    def write_csv(self, path: str | Path) -> None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("w", newline="") as handle:
            writer = csv.writer(handle)
            states = self.fsm_state
            writer.writerow(self.columns + ["events"] + (["fsm_state"] if states is not None else []))
            for k, (row, events) in enumerate(zip(self.rows, self.events)):
                writer.writerow([repr(float(v)) for v in row] + [events] + ([states[k]] if states is not None else []))

    def write(self, path: str | Path) -> None:
        """As MCAP with ROS 2 messages for a ``.mcap`` name (etasl.recording), else as CSV."""
        if Path(path).suffix.lower() == ".mcap":
            from .recording import write_trace_mcap

            write_trace_mcap(self, path)
        else:
            self.write_csv(path)

    def keep(self, outputs: dict[str, object], velocities: np.ndarray) -> None:
        """The Frame outputs and joint velocities of the row just added."""
        self.velocities.append(np.array(velocities, dtype=float))
        for name, values in self.frames.items():
            values.append(np.asarray(outputs[name], dtype=float))


def scalar_outputs(ctx: Context) -> list[str]:
    return [name for name, e in ctx.outputs.items() if e.TYPE == "Double"]


def frame_outputs(ctx: Context) -> list[str]:
    return [name for name, e in ctx.outputs.items() if e.TYPE == "Frame"]


def output_columns(outputs: list[str], state_columns: list[str]) -> list[str]:
    """The trace's names of the outputs: ``output:<name>`` where an output has the name of a state
    column (task files often set an output ``time``), so no column is there twice."""
    taken = set(state_columns)
    return [f"output:{name}" if name in taken else name for name in outputs]


def simulate(ctx: Context, duration: float, dt: float, settings: ControllerSettings | None = None,
             progress: Callable[[float], None] | None = None,
             on_tick: Callable[[TaskController, TickResult], None] | None = None,
             coordination: Callable[[TaskController], Coordination] | None = None,
             before_tick: Callable[[TaskController], None] | None = None) -> Trace:
    """Runs a context on the simulated robot for ``duration`` seconds (or until it finishes or fails).

    With ``coordination`` (e.g. a statechart's coordinator, see ``etasl.fsm.coordinator.simulate``) the ticks go
    through it: it starts before the feature initialization, reacts to each tick's events, and the
    trace gets ``fsm_state``. ``before_tick(controller)`` sees the state each tick starts from (the trace's row),
    ``on_tick(controller, result)`` each tick's result, before the robot moves.
    """
    if not (math.isfinite(dt) and dt > 0 and math.isfinite(duration) and duration >= 0):
        raise SpecError(f"simulate: need dt > 0 and duration >= 0, got dt = {dt}, duration = {duration}")
    controller = TaskController(ctx, settings)
    robot = SimulatedRobot(controller.joint_positions, controller.velocity_limits)
    outputs = scalar_outputs(ctx)
    state_columns = ["time"] + controller.robot_names + controller.feature_names
    trace = Trace(state_columns + output_columns(outputs, state_columns), joints=list(controller.robot_names),
                  features=list(controller.feature_names), frames={name: [] for name in frame_outputs(ctx)})
    coordinator = _start(coordination, controller, trace)
    tick = coordinator.tick if coordinator is not None else controller.tick
    trace.initialization = controller.initialize()
    if not trace.initialization.converged:
        trace.warnings.append(initialization_warning(trace.initialization))
    steps = int(round(duration / dt))
    for k in range(steps + 1):
        state = [controller.time] + list(robot.q) + [controller.value_of(n) for n in controller.feature_names]
        _record_fsm_state(trace, coordinator)
        if before_tick:
            before_tick(controller)
        result = tick(dt)
        values = controller.last_outputs() if outputs or trace.frames else {}
        trace.rows.append(state + [values[n] for n in outputs])
        trace.events.append(" ".join(e.name for e in result.events))
        trace.keep(values, result.joint_velocities)
        if on_tick:
            on_tick(controller, result)
        if not result.ok:
            trace.error = result.message
            break
        controller.set_joint_positions(robot.step(result.joint_velocities, dt))
        if progress and k % max(1, steps // 100) == 0:
            progress(k / max(steps, 1))
        if controller.finished:
            trace.finished = True
            break
    if robot.clamped:
        trace.warnings.append(f"the joint velocities of {robot.clamped} tick(s) were beyond the robot's velocity "
                              "limits and were scaled down at the robot (the QP should have bounded them)")
    if coordinator is not None and trace.error is None and (trace.fsm_state or [])[-1:] != [coordinator.active_leaf]:
        _final_row(trace, controller, robot, coordinator, outputs)
    return trace


def _final_row(trace: Trace, controller: TaskController, robot: SimulatedRobot, coordinator, outputs) -> None:
    """The state after the last tick, so the trace ends in the statechart's final state."""
    values = controller.outputs() if outputs or trace.frames else {}
    state = [controller.time] + list(robot.q) + [controller.value_of(n) for n in controller.feature_names]
    trace.rows.append(state + [values[n] for n in outputs])
    trace.events.append("")
    trace.keep(values, np.zeros(len(robot.q)))  # the run is over: the robot is at rest
    _record_fsm_state(trace, coordinator)


def _record_fsm_state(trace: Trace, coordinator: Coordination | None) -> None:
    if coordinator is not None and trace.fsm_state is not None:
        trace.fsm_state.append(coordinator.active_leaf)


def initialization_warning(result: InitializationResult) -> str:
    return (f"the feature initialization did not converge in {result.iterations} iterations (last change "
            f"{result.change:.3g}); the task starts from where it got")


class Coordination(Protocol):
    """What drives a controller's groups from its events (a statechart): see etasl.fsm.coordinator."""

    active_leaf: str

    def start(self) -> bool: ...

    def tick(self, dt: float) -> TickResult: ...


def _start(coordination, controller: TaskController, trace: Trace) -> Coordination | None:
    if coordination is None:
        return None
    coordinator = coordination(controller)
    coordinator.start()
    trace.fsm_state = []
    return coordinator
