"""The task controller (eTC): one tick = evaluate, solve the QP, check monitors, integrate features.

The robot joints are integrated by the driver (the simulated robot or a real one); the controller
integrates the feature variables and the time.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass, field
from typing import Any, Mapping

import casadi as ca
import numpy as np

from .errors import ControllerError, SpecError
from .expr.evaluate import expand_aux
from .expr.types import Aux, Expr
from .groups import ROOT
from .inputs import input_components, input_limits, limit_of
from .run import Run
from .solver.diagnosis import explain_failure, numerical_fault
from .solver.formulation import SOFT_EQUALITIES, CompiledProblem, all_aux, compile_problem
from .solver.layout import StateLayout, build_layout, initial_state
from .solver.native import STEP_SOLVED, NativeBuild, NativeStep, build_in_background
from .solver.qp import DaqpBackend, make_backend
from .solver.velocity_qp import solve_velocities
from .spec import Monitor, Spec

ERROR_EVENT = "e_error"
DEFAULT_REGULARIZATION = 1e-4  # the original's default


@dataclass(frozen=True)
class ControllerSettings:
    """Solver settings; the defaults are the original's (regularization 1e-4, initialization 3 s at 10 ms).

    ``input_limits``: channel name (or ``"*"``) -> ``etasl.inputs.InputLimit`` or ``{"value": ..,
    "derivative": ..}``, the largest magnitudes ``set_input`` accepts (default 1e6 for both).
    """

    backend: str = "daqp"
    regularization: float | None = None  # None: the context's solver property "regularization", else 1e-4
    init_duration: float = 3.0
    init_sample_time: float = 0.01
    init_convergence: float = 1e-4
    native: bool = False  # build generated C code for each active set in the background
    input_limits: Mapping[str, Any] = field(default_factory=dict)
    #: soft equality rows on several variables: "fold" into H, "slack", or "auto": the cheaper for
    #: DAQP (see etasl.solver.formulation), and fold for PIQP (an interior point, whose system grows
    #: with the slacks: the demonstrator's tick 240 µs slacked against 195 folded); the QP's solution
    #: is the same
    soft_equalities: str = "auto"

    def __post_init__(self) -> None:
        if self.soft_equalities not in SOFT_EQUALITIES:
            raise SpecError(f"controller setting soft_equalities = {self.soft_equalities!r}; valid: "
                            f"{', '.join(SOFT_EQUALITIES)}")
        object.__setattr__(self, "input_limits", input_limits(self.input_limits, "controller setting input_limits"))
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


_new = object.__new__
_largest = np.maximum.reduce  # of |value| below: NaN propagates, so a NaN is never within a limit


def _solved(qdot: np.ndarray, events: tuple[Event, ...]) -> TickResult:
    """TickResult(qdot, events), made in a third of the time: a frozen dataclass's __init__ sets
    each field through object.__setattr__."""
    result = _new(TickResult)
    result.__dict__.update(joint_velocities=qdot, events=events, ok=True, message="")
    return result


@dataclass(frozen=True)
class InitializationResult:
    iterations: int
    converged: bool
    change: float


class TaskController:
    """Runs a Spec: holds the state vector z, the Run (groups, monitors, finish and error state) and
    the compiled problems (one per active group set).

    A Context given here is frozen: from now on it does not change, and running it again (another
    controller) starts the same run.
    """

    def __init__(self, spec: Spec, settings: ControllerSettings | None = None):
        self.spec = spec.freeze()
        self.settings = settings or ControllerSettings()
        self.mu = self.settings.regularization or spec.get_solver_property("regularization", DEFAULT_REGULARIZATION)
        self.backend = make_backend(self.settings.backend)
        self._soft_equalities = self.settings.soft_equalities
        if self._soft_equalities == "auto" and not isinstance(self.backend, DaqpBackend):
            self._soft_equalities = "fold"
        # the native step solves with DAQP's own settings: only in place of a DAQP backend without any
        self._native_qp = isinstance(self.backend, DaqpBackend) and not self.backend.settings
        self.run = Run.start(self.spec)
        self._initial_values = InitialValues(self.spec)
        self.layout: StateLayout = build_layout(spec, self._initial_values.aux)
        self._initial_values.compile(self.layout)
        self.z = initial_state(spec, self.layout)
        self._problems: dict[frozenset[str], CompiledProblem] = {}
        self._routes: dict[int, tuple[np.ndarray | slice, ...]] = {}
        self._current: CompiledProblem | None = None
        self._current_version = -1
        self.native_threads: list = []
        self._native_started: set[int] = set()
        self.native_errors: list[str] = []
        self.compilations = 0
        self.initialization: InitializationResult | None = None
        self._started = False  # z holds the run's start times
        self._steady = False  # _prepare has nothing to do while the active set stays (see tick)
        self._step_dt = np.zeros(1)  # the dt the native steps integrate with
        self._step_dt_value = 0.0
        # where each start time an expression uses is in z (a CasADi name costs some 10 µs from Python)
        self._start_slots = [(group, self.layout.index[symbol.sx.name()]) for group, symbol in self.spec.start_times.items()]
        self._input_slots: dict[str, tuple] = {}  # channel name -> (channel, value and rate index in z, size, limit)
        self._last_problem: CompiledProblem | None = None
        self.robot_names = list(self.layout.robot)
        self.feature_names = list(self.layout.feature)
        self._robot_slice = slice(0, len(self.robot_names))
        self._q = self.z[self._robot_slice]  # a view: set_joint_positions writes through it
        self._ones = np.ones(len(self.robot_names))
        self._feature_index = np.array([self.layout.index[n] for n in self.feature_names], dtype=int)
        self._time_index = self.layout.index["time"]
        self.velocity_limits = np.array([spec.joint_limits[n].velocity if n in spec.joint_limits else math.inf
                                         for n in self.robot_names])
        self.reset_monitors()

    @property
    def ctx(self) -> Spec:
        """The spec being run (the name the Python and Lua APIs use for it)."""
        return self.spec

    # --- state ---------------------------------------------------------------------------------
    @property
    def time(self) -> float:
        return float(self.z[self._time_index])

    @property
    def joint_positions(self) -> np.ndarray:
        return self.z[self._robot_slice].copy()

    def set_joint_positions(self, q) -> None:
        if type(q) is not np.ndarray or q.ndim != 1 or q.dtype != np.float64:
            q = np.asarray(q, dtype=float).reshape(-1)
        # q . 1 is the sum (a NaN or inf makes it not finite), at half the cost of q.sum()
        if q.size != self._ones.size or not math.isfinite(q.dot(self._ones)):
            raise SpecError(f"joint positions: need {len(self.robot_names)} finite values, got {q.size}")
        self._q[:] = q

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

    def set_input(self, name: str, value, derivative=None, limits: Mapping[str, Any] | None = None) -> None:
        """Sets an input channel's value and, optionally, its time derivative (the feedforward).

        A number beyond the channel's limit (``limits``: channel name or ``"*"`` -> InputLimit, e.g. a
        service context's settings; else the settings' ``input_limits``) is a SpecError, and the
        channel keeps its previous value."""
        slots = self._input_slots.get(name)
        if slots is None:  # a CasADi element and its name cost some 10 µs from Python: once per channel
            channel = self.spec.inputs.get(name)
            if channel is None:
                raise SpecError(f"unknown input channel {name!r}; known: {', '.join(self.spec.inputs) or 'none'}")
            symbol = channel.symbols[0].name()
            plain = channel.type_name not in ("Rotation", "Frame")  # numbers checked against the value limit
            bound = limit_of(self.settings.input_limits, name)[0].value if plain else -1.0
            slots = self._input_slots[name] = (channel, self.layout.index[symbol], self.layout.index[f"rate:{symbol}"],
                                               channel.default.size, bound)
        channel, first, rate_first, size, bound = slots
        z = self.z
        # the usual call, a float array (or a float) within the limit and no derivative, costs 2 µs
        # here instead of 12 in input_components; anything else, a refusal too, goes there
        if derivative is None and limits is None and bound > 0:
            if type(value) is np.ndarray and value.dtype == np.float64 and value.ndim == 1 and value.size == size:
                if _largest(np.abs(value)) <= bound:
                    z[first:first + size] = value
                    z[rate_first:rate_first + size] = 0.0
                    return
            elif type(value) is float and size == 1 and abs(value) <= bound:
                z[first] = value
                z[rate_first] = 0.0
                return
        values, rates = input_components(channel, value, derivative,
                                         self.settings.input_limits if limits is None else limits)
        z[first:first + values.size] = values
        z[rate_first:rate_first + rates.size] = rates

    # --- groups and finishing (the run's) --------------------------------------------------------
    def activate_cmd(self, cmd: str) -> frozenset[str]:
        """Changes the active groups now, at the controller's time: the next tick solves the new set;
        each group named with ``+`` restarts (start time, monitors, initial values). SpecError names a
        bad token and changes nothing."""
        self.run.clock = self.time
        return self.run.activate_cmd(cmd)

    def active_group_names(self) -> list[str]:
        return self.run.active_group_names()

    def finish(self) -> None:
        """setFinishStatus of a running task: the run ends after this tick."""
        self.run.finish()

    @property
    def finished(self) -> bool:
        return self.run.finished

    @property
    def error(self) -> str | None:
        """Why the last tick failed (None when it succeeded), or why the run was halted."""
        return self.run.halted or self.run.error

    # --- compiled problems ---------------------------------------------------------------------
    def problem(self) -> CompiledProblem:
        """The compiled problem of the active group set (compiled once per set, then cached)."""
        run = self.run
        if self._current is not None and self._current_version == run.version:
            return self._current
        problem = self.compile_for(run.active)
        if self.settings.native and id(problem) not in self._native_started:
            self._native_started.add(id(problem))  # built when first used, not for sets compiled ahead
            self._build_native(problem)
        self._current, self._current_version = problem, run.version
        return problem

    def compile_for(self, active: frozenset[str]) -> CompiledProblem:
        """The problem of an active set, compiled once and cached (a switch to it later costs nothing)."""
        problem = self._problems.get(active)
        if problem is None:
            rows = [r for r in self.spec.rows if r.group in active]
            monitors = [m for m in self.spec.monitors if m.group in active]
            columns = set(self.robot_names) | set(self.feature_names)
            problem = compile_problem(self.spec, self.layout, rows, monitors, list(self.spec.outputs.values()), columns,
                                      self.mu, active=active, cse=None if self.settings.native else True,
                                      soft_equalities=self._soft_equalities)
            problem.use_state(self.z)
            self._routes[id(problem)] = self._velocity_routes(problem)
            self._problems[active] = problem
            self.compilations += 1
        return problem

    def _build_native(self, problem: CompiledProblem) -> None:
        """The problem's C build, in a background thread (kept in ``native_threads``); until it
        arrives the controller ticks on the virtual machine."""
        owner = weakref.ref(problem)  # a dropped controller does not wait for its builds

        def done(build: NativeBuild | None, error: str | None) -> None:
            target = owner()
            if build is not None and target is not None:
                target.offer_native(build)
            elif error is not None:
                self.native_errors.append(error)

        self.native_threads.append(build_in_background(problem.function, done, with_step=self._native_qp))

    def _velocity_routes(self, problem: CompiledProblem) -> tuple[np.ndarray | slice, ...]:
        """Indices sending each solution entry to the robot velocities or the feature states
        (slices where they are contiguous, the usual case, as they are cheaper)."""
        positions = np.array([self.layout.index[c] for c in problem.columns], dtype=int)
        robot = positions < len(self.robot_names)
        columns = np.arange(len(problem.columns))
        return tuple(_as_slice(a) for a in (columns[robot], positions[robot], columns[~robot], positions[~robot]))

    def _prepare(self, joined: set[str] | frozenset[str] = frozenset()) -> CompiledProblem:
        """The active set's problem, with z holding the run's start times, the initial values of
        the groups that joined (and of any not frozen yet) and the providers' values."""
        problem = self.problem()
        if joined or not self._started:  # start times change only with an activation
            self._started = True
            for group, index in self._start_slots:
                self.z[index] = self.run.start_times.get(group, 0.0)
        self._initial_values.freeze(self.z, self.layout, self.run.active, joined)
        self._update_providers()
        self._steady = not self.spec.providers and self._initial_values.settled
        return problem

    def _update_providers(self) -> None:
        # after the start times and initial values: what a provider evaluates may depend on them
        for provider in self.spec.providers:
            provider.update(self)

    # --- initialization ------------------------------------------------------------------------
    def initialize(self) -> InitializationResult:
        """Feature variables satisfy the priority-0 constraints before execution: the robot is frozen,
        only features move, each priority-0 row is soft; iterate until |chidot| dt <= convergence.
        The result is kept in ``initialization``; a run that did not converge goes on (the caller
        reports it)."""
        self.initialization = self._initialize()
        return self.initialization

    def _initialize(self) -> InitializationResult:
        s = self.settings
        rows = [r for r in self.spec.rows if r.group in self.run.active and r.priority == 0]
        if not rows or not self.feature_names:
            return InitializationResult(0, True, 0.0)
        problem = compile_problem(self.spec, self.layout, rows, [], [], set(self.feature_names), self.mu,
                                  active=self.run.active, all_soft=True, cse=False,
                                  soft_equalities=self._soft_equalities)
        return self._iterate_initialization(problem)

    def _iterate_initialization(self, problem: CompiledProblem) -> InitializationResult:
        s = self.settings
        self._prepare(set(self.run.active))
        index = np.array([self.layout.index[c] for c in problem.columns], dtype=int)
        change, steps = math.inf, int(round(s.init_duration / s.init_sample_time))
        for iteration in range(1, steps + 1):
            self._update_providers()  # the features moved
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
        for m in self.spec.monitors:
            if groups is None or m.group in groups:
                self.run.monitor_inside[m.full_name] = True

    def tick(self, dt: float) -> TickResult:
        """One control step of length dt: joint velocities for the driver, features and time integrated.

        The groups activated since the last tick join now: their monitors restart and their
        initial values are frozen at this tick's state. A tick that cannot be solved (or whose data
        are not finite) leaves the robot at rest and reports why; the next tick tries again.
        """
        run = self.run
        if run.halted is not None:
            return TickResult(np.zeros(len(self.robot_names)), (), False, run.halted)
        z = self.z
        run.clock = float(z[self._time_index])
        if run.joined:
            joined = run.take_joined()
            self.reset_monitors(joined)
            problem = self._prepare(joined)
        elif self._steady and self._current is not None and self._current_version == run.version:
            problem = self._current  # nothing joined, no provider, every initial value frozen
        else:
            problem = self._prepare()
        self._last_problem = problem
        if problem.pending:
            problem.take_native()
        if problem.step is not None and self._native_qp:
            solved = self._native_tick(problem, problem.step, dt)
            if solved is not None:
                return solved
        return self._python_tick(problem, dt)

    def _native_tick(self, problem: CompiledProblem, step: NativeStep, dt: float) -> TickResult | None:
        """The tick in one C call (QP data, checks, DAQP, q̇ and the integration); None when the
        step did not solve (the Python path then does the tick again and names the cause)."""
        if step.qdot is None:
            self._route(problem, step)
        if dt != self._step_dt_value:
            self._step_dt[0] = self._step_dt_value = dt
        if step.step() != STEP_SOLVED or step.qdot is None:
            return None
        z, run = self.z, self.run
        run.error = None
        events: tuple[Event, ...] = ()
        if problem.monitors:  # events carry the tick's start time: the step left time alone
            events = tuple(self._check_monitors(problem))
            z[self._time_index] += dt
        run.clock = float(z[self._time_index])
        return _solved(step.qdot.copy(), events)

    def _python_tick(self, problem: CompiledProblem, dt: float) -> TickResult:
        """The tick through the compiled function and the QP backend from Python; a failure is named."""
        z, run = self.z, self.run
        problem.evaluate(z)
        if problem.may_fault and (fault := numerical_fault(problem)) is not None:
            return self._fail(f"{fault} at t = {self.time:.4f} s")
        solution = solve_velocities(problem, self.backend)
        if not solution.result.ok:
            return self._fail(explain_failure(problem, solution, self.layout, self.spec, z, self.time))
        velocities = solution.velocities
        run.error = None
        events = tuple(self._check_monitors(problem)) if problem.monitors else ()
        robot_columns, robot_positions, feature_columns, feature_positions = self._routes[id(problem)]
        if type(robot_positions) is slice and robot_positions == self._robot_slice:  # every joint a column, in order
            qdot = velocities[robot_columns].copy()
        else:
            qdot = np.zeros(len(self.robot_names))
            qdot[robot_positions] = velocities[robot_columns]
        if self.feature_names:
            z[feature_positions] += velocities[feature_columns] * dt
        z[self._time_index] += dt
        run.clock = float(z[self._time_index])
        return _solved(qdot, events)

    def _route(self, problem: CompiledProblem, step: NativeStep) -> None:
        columns, positions, feature_columns, feature_positions = (
            np.arange(r.start, r.stop) if isinstance(r, slice) else r for r in self._routes[id(problem)])
        time_index = -1 if problem.monitors else self._time_index  # see _native_tick
        step.route(len(self.robot_names), columns, positions, feature_columns, feature_positions, self.z, time_index,
                   self._step_dt)

    def halt(self, reason: str) -> TickResult:
        """Stops the task safely (e.g. a coordinating statechart failed): from now on every tick
        returns zero joint velocities with ``ok = False`` and this reason."""
        self.run.halted = reason
        return TickResult(np.zeros(len(self.robot_names)), (), False, reason)

    def _fail(self, message: str) -> TickResult:
        """Zero velocities; ``e_error`` once, when the run enters its error state."""
        entering = self.run.error is None
        self.run.error = message
        events = (Event(ERROR_EVENT, self.time, "", "event", ERROR_EVENT),) if entering else ()
        return TickResult(np.zeros(len(self.robot_names)), events, False, message)

    def _check_monitors(self, problem: CompiledProblem) -> list[Event]:
        events, inside_of = [], self.run.monitor_inside
        for monitor, value in zip(problem.monitors, problem.monitor_values):
            inside = monitor.lower <= value <= monitor.upper
            was_inside = inside_of.get(monitor.full_name, True)
            inside_of[monitor.full_name] = inside
            if was_inside and not inside:
                events.append(self._fire(monitor))
        return events

    def _fire(self, monitor: Monitor) -> Event:
        action, argument = monitor.actionname, monitor.argument
        if action == "activate":
            self.activate_cmd(argument)
            name = argument
        elif action == "exit":
            self.finish()
            name = argument or "e_finished"
        else:
            name = event_name(monitor)
        return Event(name, self.time, monitor.full_name, action, argument)

    def outputs(self) -> dict[str, object]:
        """The output expressions' values at the current state."""
        problem = self._prepare()
        problem.evaluate(self.z)
        return output_values(self.spec.outputs, problem.output_values)

    def last_outputs(self) -> dict[str, object]:
        """The output values of the state the last tick started from."""
        if self._last_problem is None:
            return self.outputs()
        return output_values(self.spec.outputs, self._last_problem.output_values)


class InitialValues:
    """The ``initial_value`` nodes of a spec and when to freeze them.

    A node is frozen (its definition evaluated at the current state and kept) when a constraint or
    monitor using it joins the problem: at the first tick after each activation of its group, so a
    group activated later holds the value at its activation, and a group activated again holds the
    value at its new activation. A node only outputs use is frozen at its first evaluation.
    """

    def __init__(self, spec: Spec):
        self.aux: list[Aux] = [a for a in _spec_aux(spec) if a.kind == "initial"]
        orders = {a.order for a in self.aux}
        self._groups: dict[int, set[str]] = {order: set() for order in orders}
        for group, exprs in _group_expressions(spec):
            for e in exprs:
                for a in e.aux:
                    if a.order in orders:
                        self._groups[a.order].add(group)
        self._frozen: set[int] = set()
        self._functions: dict[int, ca.Function] = {}

    def compile(self, layout: StateLayout) -> None:
        """Each node's definition as a function of z, built with the controller rather than at the
        first tick."""
        for aux in self.aux:
            constants = tuple(a for a in aux.definition.aux if a.kind == "constant")
            definition = expand_aux(ca.vec(aux.definition.sx), constants)
            self._functions[aux.order] = ca.Function("initial", [layout.z], [ca.densify(definition)])

    @property
    def settled(self) -> bool:
        """Every node frozen: only a group joining changes one now."""
        return len(self._frozen) == len(self.aux)

    def freeze(self, z: np.ndarray, layout: StateLayout, active: frozenset[str], joined: set[str] | frozenset[str]) -> None:
        if not joined and len(self._frozen) == len(self.aux):
            return  # the usual tick: nothing joined, nothing waits for its first value
        for aux in self.aux:  # creation order: an inner node is frozen before an outer one uses it
            users = self._groups[aux.order]
            first = aux.order not in self._frozen and (not users or users & (active | {_OUTPUTS}))
            if first or users & joined:
                self._freeze(aux, z, layout)

    def _freeze(self, aux: Aux, z: np.ndarray, layout: StateLayout) -> None:
        value = np.array(self._functions[aux.order](z)).reshape(-1)
        first = layout.frozen[aux.symbol.name() if aux.symbol.numel() == 1 else aux.symbol[0].name()]
        z[first:first + value.size] = value
        self._frozen.add(aux.order)


def _spec_aux(spec: Spec) -> tuple[Aux, ...]:
    return all_aux(spec.rows, spec.monitors, list(spec.outputs.values()))


def _group_expressions(spec: Spec):
    """(group, expressions) of each constraint row and monitor."""
    for r in spec.rows:
        params = [p for c in (r.controller_lower, r.controller_upper) for p in c.params.values()]
        yield r.group, [r.model, r.meas, r.weight, *params]
    for m in spec.monitors:
        yield m.group, [m.expr]
    yield _OUTPUTS, list(spec.outputs.values())


_OUTPUTS = ""  # the outputs' part in InitialValues: evaluated whatever groups are active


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

    values: dict[str, object] = {}
    offset = 0
    for name, expr in outputs.items():
        size = expr.sx.numel()
        values[name] = to_numpy(expr, flat[offset:offset + size].reshape(expr.SHAPE, order="F"))
        offset += size
    return values
