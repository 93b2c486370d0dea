"""The task controller (eTC): one tick = evaluate, solve the QP, check monitors, integrate features.

The robot joints are integrated by the driver (the simulated robot or a real one); the controller
integrates the feature variables and the time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .context import Context, Monitor
from .errors import ControllerError, SpecError
from .expr.evaluate import expand_aux
from .expr.types import Aux, Expr
from .groups import ROOT
from .solver.formulation import CompiledProblem, all_aux, compile_problem
from .solver.layout import StateLayout, build_layout, initial_state
from .solver.native import build_in_background
from .solver.qp import make_backend
from .solver.velocity_qp import solve_velocities

ERROR_EVENT = "e_error"
DEFAULT_REGULARIZATION = 1e-4  # the original's default


@dataclass(frozen=True)
class ControllerSettings:
    """Solver settings; the defaults are the original's (regularization 1e-4, initialization 3 s at 10 ms)."""

    backend: str = "daqp"
    regularization: float | None = None  # None: the context's solver property "regularization", else 1e-4
    init_duration: float = 3.0
    init_sample_time: float = 0.01
    init_convergence: float = 1e-4
    native: bool = False  # build generated C code for each active set in the background

    def __post_init__(self) -> None:
        for name in ("regularization", "init_duration", "init_sample_time", "init_convergence"):
            value = getattr(self, name)
            if value is None:
                continue
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise SpecError(f"controller setting {name} = {value!r} must be a finite number > 0")


@dataclass(frozen=True)
class Event:
    """A monitor fired: ``name`` is what a statechart receives."""

    name: str
    time: float
    monitor: str
    action: str
    argument: str


@dataclass(frozen=True)
class TickResult:
    """Robot joint velocities (in ``robot_names`` order), the events fired, and the status."""

    joint_velocities: np.ndarray
    events: tuple[Event, ...]
    ok: bool = True
    message: str = ""


@dataclass(frozen=True)
class InitializationResult:
    iterations: int
    converged: bool
    change: float


@dataclass
class _MonitorState:
    inside: dict[str, bool] = field(default_factory=dict)


class TaskController:
    """Runs a Context: holds the state vector z, the compiled problems (one per active group set)."""

    def __init__(self, ctx: Context, settings: ControllerSettings | None = None):
        self.ctx = ctx
        self.settings = settings or ControllerSettings()
        self.mu = self.settings.regularization or ctx.get_solver_property("regularization", DEFAULT_REGULARIZATION)
        self.backend = make_backend(self.settings.backend)
        self._initial_aux = [a for a in self._context_aux() if a.kind == "initial"]
        self.layout: StateLayout = build_layout(ctx, self._initial_aux)
        self.z = initial_state(ctx, self.layout)
        self._frozen: set[int] = set()
        self._problems: dict[frozenset[str], CompiledProblem] = {}
        self._routes: dict[int, tuple[np.ndarray | slice, ...]] = {}
        self._current: CompiledProblem | None = None
        self._current_version = -1
        self.native_threads: list = []
        self._native_started: set[int] = set()
        self.native_errors: list[str] = []
        self._monitors = _MonitorState()
        self._seen_active: set[str] = set(ctx.groups.active)
        self.compilations = 0
        self.error: str | None = None
        self._last_problem: CompiledProblem | None = None
        self.robot_names = list(self.layout.robot)
        self.feature_names = list(self.layout.feature)
        self._robot_slice = slice(0, len(self.robot_names))
        self._feature_index = np.array([self.layout.index[n] for n in self.feature_names], dtype=int)
        self._time_index = self.layout.index["time"]
        self.reset_monitors()

    # --- state ---------------------------------------------------------------------------------
    @property
    def time(self) -> float:
        return float(self.z[self._time_index])

    @property
    def joint_positions(self) -> np.ndarray:
        return self.z[self._robot_slice].copy()

    def set_joint_positions(self, q) -> None:
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.size != len(self.robot_names) or not math.isfinite(q.sum()):
            raise SpecError(f"joint positions: need {len(self.robot_names)} finite values, got {q.size}")
        self.z[self._robot_slice] = q

    def value_of(self, name: str) -> float:
        """The current value of a variable (robot, feature, time, uncertainty) by name."""
        if name not in self.layout.index:
            raise SpecError(f"unknown variable {name!r}")
        return float(self.z[self.layout.index[name]])

    def set_value(self, name: str, value: float, rate: float | None = None) -> None:
        """Sets a variable's value (e.g. an uncertainty variable from an estimator) and its rate."""
        if name not in self.layout.index:
            raise SpecError(f"unknown variable {name!r}")
        self.z[self.layout.index[name]] = float(value)
        if rate is not None and f"rate:{name}" in self.layout.index:
            self.z[self.layout.index[f"rate:{name}"]] = float(rate)

    def set_input(self, name: str, value, derivative=None) -> None:
        """Sets an input channel's value and, optionally, its time derivative (the feedforward)."""
        from .inputs import input_components

        channel = self.ctx.inputs.get(name)
        if channel is None:
            raise SpecError(f"unknown input channel {name!r}; known: {', '.join(self.ctx.inputs) or 'none'}")
        values, rates = input_components(channel, value, derivative)
        first = self.layout.index[channel.symbols[0].name()]
        self.z[first:first + values.size] = values
        rate_first = self.layout.index[f"rate:{channel.symbols[0].name()}"]
        self.z[rate_first:rate_first + rates.size] = rates

    # --- compiled problems ---------------------------------------------------------------------
    def _context_aux(self) -> tuple[Aux, ...]:
        ctx = self.ctx
        return all_aux(ctx.rows, ctx.monitors, list(ctx.outputs.values()))

    def _active(self):
        active = self.ctx.groups.active
        rows = [r for r in self.ctx.rows if r.group in active]
        monitors = [m for m in self.ctx.monitors if m.group in active]
        return rows, monitors

    def problem(self) -> CompiledProblem:
        """The compiled problem of the active group set (compiled once per set, then cached)."""
        groups = self.ctx.groups
        if self._current is not None and self._current_version == groups.version:
            return self._current
        key = frozenset(groups.active)
        problem = self._problems.get(key)
        if problem is None:
            rows, monitors = self._active()
            columns = set(self.robot_names) | set(self.feature_names)
            problem = compile_problem(self.ctx, self.layout, rows, monitors, list(self.ctx.outputs.values()), columns,
                                      self.mu)
            self._routes[id(problem)] = self._velocity_routes(problem)
            self._problems[key] = problem
            self.compilations += 1
            self._freeze_initial_values()
        if self.settings.native and id(problem) not in self._native_started:
            self._native_started.add(id(problem))  # built when first used, not for sets compiled ahead
            self._build_native(problem)
        self._current, self._current_version = problem, groups.version
        return problem

    def _build_native(self, problem: CompiledProblem) -> None:
        def done(function, error) -> None:
            if function is not None:
                problem.offer_native(function)
            else:
                self.native_errors.append(error)

        self.native_threads.append(build_in_background(problem.function, done))

    def _velocity_routes(self, problem: CompiledProblem) -> tuple[np.ndarray | slice, ...]:
        """Indices sending each solution entry to the robot velocities or the feature states
        (slices where they are contiguous, the usual case, as they are cheaper)."""
        positions = np.array([self.layout.index[c] for c in problem.columns], dtype=int)
        robot = positions < len(self.robot_names)
        columns = np.arange(len(problem.columns))
        return tuple(_as_slice(a) for a in (columns[robot], positions[robot], columns[~robot], positions[~robot]))

    def _freeze_initial_values(self) -> None:
        """initial_value nodes take the value of their definition at their first evaluation."""
        for aux in self._initial_aux:
            if aux.order in self._frozen:
                continue
            constants = tuple(a for a in aux.definition.aux if a.kind == "constant")
            definition = expand_aux(ca.vec(aux.definition.sx), constants)
            value = np.array(ca.Function("initial", [self.layout.z], [ca.densify(definition)])(self.z)).reshape(-1)
            first = self.layout.frozen[aux.symbol.name() if aux.symbol.numel() == 1 else aux.symbol[0].name()]
            self.z[first:first + value.size] = value
            self._frozen.add(aux.order)

    # --- initialization ------------------------------------------------------------------------
    def initialize(self) -> InitializationResult:
        """Feature variables satisfy the priority-0 constraints before execution: the robot is frozen,
        only features move, each priority-0 row is soft; iterate until |chidot| dt <= convergence."""
        s = self.settings
        rows = [r for r in self._active()[0] if r.priority == 0]
        if not rows or not self.feature_names:
            return InitializationResult(0, True, 0.0)
        problem = compile_problem(self.ctx, self.layout, rows, [], [], set(self.feature_names), self.mu, all_soft=True)
        self._freeze_initial_values()
        index = np.array([self.layout.index[c] for c in problem.columns], dtype=int)
        change, steps = math.inf, int(round(s.init_duration / s.init_sample_time))
        for iteration in range(1, steps + 1):
            problem.evaluate(self.z)
            solution = solve_velocities(problem, self.backend)
            if not solution.result.ok:
                raise ControllerError(f"feature initialization: the QP failed: {solution.result.message}")
            self.z[index] += solution.velocities * s.init_sample_time
            change = float(np.linalg.norm(solution.velocities) * s.init_sample_time)
            if change <= s.init_convergence:
                return InitializationResult(iteration, True, change)
        return InitializationResult(steps, False, change)

    # --- execution -----------------------------------------------------------------------------
    def reset_monitors(self, groups: set[str] | None = None) -> None:
        """Monitors (of the given groups, default all) count as inside: they fire if outside at start."""
        for m in self.ctx.monitors:
            if groups is None or m.group in groups:
                self._monitors.inside[m.full_name] = True

    def _copy_start_times(self) -> None:
        """Group start times live in the context (activate_cmd sets them); z needs them too."""
        for group, symbol in self.ctx.start_times.items():
            self.z[self.layout.index[symbol.sx.name()]] = self.ctx.start_time_values.get(group, 0.0)

    def _restart_monitors_of_new_groups(self) -> None:
        """Monitoring starts up again for groups activated since the last tick (by anyone)."""
        active = self.ctx.groups.active
        started = active - self._seen_active
        if started:
            self.reset_monitors(started)
        self._seen_active = set(active)

    def tick(self, dt: float) -> TickResult:
        """One control step of length dt: joint velocities for the driver, features and time integrated."""
        if self.error is not None:
            return TickResult(np.zeros(len(self.robot_names)), (), False, self.error)
        self.ctx.clock = self.time
        self._restart_monitors_of_new_groups()
        problem = self.problem()
        self._copy_start_times()
        problem.evaluate(self.z)
        self._last_problem = problem
        solution = solve_velocities(problem, self.backend)
        if not solution.result.ok:
            return self._fail(problem, solution)
        events = self._check_monitors(problem)
        robot_columns, robot_positions, feature_columns, feature_positions = self._routes[id(problem)]
        qdot = np.zeros(len(self.robot_names))
        qdot[robot_positions] = solution.velocities[robot_columns]
        self.z[feature_positions] += solution.velocities[feature_columns] * dt
        self.z[self._time_index] += dt
        self.ctx.clock = self.time
        return TickResult(qdot, tuple(events))

    def halt(self, reason: str) -> TickResult:
        """Stops the task safely (e.g. a coordinating statechart failed): from now on every tick
        returns zero joint velocities with ``ok = False`` and this reason."""
        self.error = reason
        return TickResult(np.zeros(len(self.robot_names)), (), False, reason)

    def _fail(self, problem: CompiledProblem, solution) -> TickResult:
        names = ", ".join(solution.conflicting) if solution.conflicting else "unknown"
        self.error = f"the QP failed at t = {self.time:.4f} s ({solution.result.message}); conflicting hard constraints: {names}"
        event = Event(ERROR_EVENT, self.time, "", "event", ERROR_EVENT)
        return TickResult(np.zeros(len(self.robot_names)), (event,), False, self.error)

    def _check_monitors(self, problem: CompiledProblem) -> list[Event]:
        events = []
        for monitor, value in zip(problem.monitors, problem.monitor_values):
            inside = monitor.lower <= value <= monitor.upper
            was_inside = self._monitors.inside.get(monitor.full_name, True)
            self._monitors.inside[monitor.full_name] = inside
            if was_inside and not inside:
                events.append(self._fire(monitor))
        return events

    def _fire(self, monitor: Monitor) -> Event:
        action, argument = monitor.actionname, monitor.argument
        if action == "activate":
            self.ctx.activate_cmd(argument)
            name = argument
        elif action == "exit":
            self.ctx.set_finish_status()
            name = argument or "e_finished"
        else:
            name = event_name(monitor)
        return Event(name, self.time, monitor.full_name, action, argument)

    def outputs(self) -> dict[str, object]:
        """The output expressions' values at the current state."""
        problem = self.problem()
        self._copy_start_times()
        problem.evaluate(self.z)
        return output_values(self.ctx.outputs, problem.output_values)

    def last_outputs(self) -> dict[str, object]:
        """The output values of the state the last tick started from."""
        if self._last_problem is None:
            return self.outputs()
        return output_values(self.ctx.outputs, self._last_problem.output_values)

    @property
    def finished(self) -> bool:
        return self.ctx.get_finish_status()


def _as_slice(indices: np.ndarray) -> np.ndarray | slice:
    """A slice for consecutive indices, else the index array itself."""
    if indices.size and np.array_equal(indices, np.arange(indices[0], indices[0] + indices.size)):
        return slice(int(indices[0]), int(indices[0]) + indices.size)
    return indices if indices.size else slice(0, 0)


def event_name(monitor: Monitor) -> str:
    """The argument, prefixed with the monitor's group relative to global (``going_to_pos1.e_arrived``)."""
    argument = monitor.argument or "e_finished"
    if monitor.group == ROOT:
        return argument
    return f"{monitor.group.removeprefix(ROOT + '.')}.{argument}"


def output_values(outputs: dict[str, Expr], flat: np.ndarray) -> dict[str, object]:
    from .expr.evaluate import to_numpy

    values, offset = {}, 0
    for name, expr in outputs.items():
        size = expr.sx.numel()
        values[name] = to_numpy(expr, flat[offset:offset + size].reshape(expr.SHAPE, order="F"))
        offset += size
    return values
