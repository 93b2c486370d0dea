"""One context at run time: its controller, its robot driver, optionally a statechart, and its rate loop.

The rate loop runs on the monotonic clock: ticks are due on a grid of the period, shifted by the
context's phase (the service spreads the phases of its contexts over the period); the loop sleeps until the
deadline (optionally busy-waiting the last ``spin`` seconds), applies the commands that arrived
since the last tick (so an activation received during one period is used by the next tick), then
ticks. A tick that starts more than one period late counts as a missed deadline and the schedule is
re-anchored (ticks are skipped, not bunched). Deadline statistics: see ``stats.DeadlineStats``.

Hand-over without a jump: a context that replaces another (a new upload, a reset) is built and
initialized while the old one keeps running, then starts from the old one's last joint positions
(by joint name), so the robot's joint positions continue where they were.
"""

from __future__ import annotations

import collections
import math
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from etasl.controller import ERROR_EVENT, ControllerSettings, TaskController
from etasl.errors import EtaslError, SpecError
from etasl.groups import ROOT

from .diagnostics import Diagnostics
from .drivers import JUMP_EVENT, TIMEOUT_EVENT, Driver, SimulatedDriver, VelocityLimited, jump_watch
from .protocol import ControlCommand, InputValue, MeasurementSample, SpecFile
from .settings import ContextSettings, EstimatorSettings
from .specs import build_context
from .stats import DeadlineStats
from .statechart import attach_statechart, find_statechart

PUBLISHED_ACTIONS = ("event", "exit")
#: Timed measurement samples are applied at their time from the robot states of the last HISTORY_SECONDS
#: (at most HISTORY_TICKS ticks); an older sample is refused.
HISTORY_SECONDS = 1.0
HISTORY_TICKS = 1001
PRECOMPILE_SECONDS = 10.0


@dataclass
class BuildRequest:
    """What a worker builds: the files and settings, and where to start from."""

    name: str
    files: tuple[SpecFile, ...]
    settings: ContextSettings
    positions: dict[str, float] = field(default_factory=dict)  # joint positions to start from, by name
    active: list[str] | None = None  # groups to restore (None: the spec's own initial groups)
    running: bool = True
    restored: bool = False
    fsm_state: str | None = None  # the statechart's stored active leaf (None: enter its initial state)


@dataclass(frozen=True)
class PublishedEvent:
    name: str
    time: float
    tick: int
    source: str = ""


class ContextRuntime:
    """A built context, ready to tick; not thread-safe: the loop thread is its only user, but for
    ``status_message``, which reads plain attributes and the ``estimates`` snapshot (replaced whole)."""

    def __init__(self, request: BuildRequest):
        self.name = request.name
        self.files = request.files
        self.settings = request.settings
        self.ctx = build_context(request.files, request.settings.params, request.settings.statecharts,
                                 request.settings.crospi)
        self.controller = TaskController(self.ctx, ControllerSettings(
            backend=request.settings.backend, regularization=request.settings.regularization,
            native=request.settings.native))
        self.warnings: list[str] = []
        self._set_positions(request.positions)
        resume = request.fsm_state if request.settings.fsm else None
        if request.active is not None and (resume or not request.settings.fsm):
            self._restore_groups(request.active)
        self.coordinator = None
        if request.settings.fsm:
            self._attach(request.settings.fsm, resume)
        self.estimation = _online_estimation(self.controller, request.settings.estimator)
        self._measured: dict[str, MeasurementSample] = {}  # samples for the next tick's estimator update
        self._history: collections.deque[tuple[float, np.ndarray]] = collections.deque(maxlen=HISTORY_TICKS)
        self._estimation_errors = (0, "")  # refused updates: how many, the last message
        self.estimates: dict[str, Any] | None = self._estimates() if self.estimation else None
        self._initialize()
        self.diagnostics = Diagnostics(self.controller)
        self.precompiled = self._precompile(PRECOMPILE_SECONDS)
        self.driver: Driver | None = None
        self.running = False
        self.status = "built"
        self.error = ""
        self.tick_count = 0
        self._driver_lost = False  # "waiting for the robot" was reported
        self._robot_seen = False  # a joint state came: losing the robot now is an error
        self._robot_fault = ""  # why the robot's states cannot be used (lost, a jump) until a reset
        self._last_velocities = np.zeros(len(self.controller.robot_names))
        # the controller's state when the last tick started: a state message describes that tick
        # (its time, positions, features and outputs belong together; None before the first tick)
        self._started: np.ndarray | None = None

    # --- building ------------------------------------------------------------------------------
    def _set_positions(self, positions: dict[str, float]) -> None:
        q = self.controller.joint_positions
        for i, name in enumerate(self.controller.robot_names):
            if name in positions and math.isfinite(positions[name]):
                q[i] = positions[name]
        self.controller.set_joint_positions(q)

    def _restore_groups(self, active: list[str]) -> None:
        known = [g for g in active if g in self.ctx.groups.known]
        dropped = sorted(set(active) - set(known))
        if dropped:
            self.warnings.append(f"stored active group(s) {', '.join(dropped)} are not in the spec; left out")
        self.controller.run.restore(known)

    def _initialize(self) -> None:
        """The feature initialization; one that does not converge is reported (status, warnings)."""
        from etasl.sim import initialization_warning

        result = self.controller.initialize()
        if not result.converged:
            self.warnings.append(initialization_warning(result))

    def _precompile(self, budget: float) -> int:
        """Compiles, before the loop starts, the active sets a switch is likely to reach: the initial set,
        and the initial set or ``global`` with each other group added (a statechart state typically
        activates one group). A set not compiled here is compiled by the tick that first needs it."""
        known = self.ctx.groups.known
        initial = self.controller.run.active
        candidates = [initial] + [initial | {g} for g in known if g not in initial]
        candidates += [frozenset({ROOT, g}) for g in known if g != ROOT]
        end, done = time.monotonic() + budget, 0
        for active in dict.fromkeys(candidates):
            if done and time.monotonic() > end:
                break
            self.controller.compile_for(active)
            self.diagnostics.compile_for(active)
            done += 1
        return done

    def _attach(self, name: str, state: str | None = None) -> None:
        self.coordinator = attach_statechart(self.controller, find_statechart(self.files, name), state, self.files)
        self.warnings += list(self.coordinator.warnings)

    def summary(self) -> dict[str, Any]:
        ctx = self.ctx
        return {"context": self.name, "robot_joints": self.controller.robot_names,
                "features": self.controller.feature_names, "inputs": list(ctx.inputs), "outputs": list(ctx.outputs),
                "rows": len(ctx.rows), "monitors": len(ctx.monitors), "groups": list(ctx.groups.known),
                "precompiled_active_sets": self.precompiled,
                "active": self.controller.active_group_names(), "statechart": self.settings.fsm, "warnings": self.warnings,
                "files": [f.name for f in self.files]}

    # --- starting and stopping -----------------------------------------------------------------
    def start(self, positions: dict[str, float], running: bool,
              make_driver: Callable[[np.ndarray], Driver] = SimulatedDriver) -> None:
        """Takes over at the given joint positions (the previous context's last ones) and starts; the
        driver is made at those positions (the simulated robot starts there)."""
        if positions:
            self._set_positions(positions)
            self._initialize()
        names, limits = self.controller.robot_names, self.controller.velocity_limits
        self.driver = VelocityLimited(make_driver(self.controller.joint_positions), limits,
                                      jump_watch(self.settings.driver, names, limits))
        self.running = running
        self.status = "running" if running else "stopped"

    def halt(self) -> None:
        self.running = False
        self._measured.clear()  # a sample is for the tick after it arrived, not for a later start
        if self.driver is not None:
            self.driver.halt()

    def positions(self) -> dict[str, float]:
        return dict(zip(self.controller.robot_names, self.controller.joint_positions.tolist()))

    def persistent_state(self) -> dict[str, Any]:
        """What a restarted service needs to continue as it was."""
        return {"active": self.controller.active_group_names(), "running": self.running, "positions": self.positions(),
                "fsm_state": self.fsm_state, "time": self.controller.time}

    @property
    def fsm_state(self) -> str | None:
        return self.coordinator.active_leaf if self.coordinator is not None else None

    # --- one tick ------------------------------------------------------------------------------
    def tick(self, dt: float) -> list[PublishedEvent]:
        """Reads the driver, ticks the controller (and statechart), sends the velocities; the events."""
        q = self.driver.positions()
        if q is None or self._robot_fault:
            return self._no_robot()
        self._robot_seen = True
        if self._driver_lost:
            self._driver_lost = False
            self.status = "running"
        self.controller.set_joint_positions(q)
        if self.estimation is not None:
            self._estimate()
        self._started = self.controller.z.copy()
        result = (self.coordinator or self.controller).tick(dt)
        self.tick_count += 1
        self.driver.command(result.joint_velocities, dt, self.controller.time)
        self._last_velocities = self.driver.sent  # what the robot got, after the driver boundary
        events = [PublishedEvent(e.name, e.time, self.tick_count, e.monitor)
                  for e in result.events if e.action in PUBLISHED_ACTIONS or e.name == ERROR_EVENT]
        if not result.ok:
            self._tick_failed(result.message)
        elif self.status == "error":  # the problem is solvable again (a group left, new inputs)
            self.status, self.error = "running", ""
        elif self.controller.finished:
            self.running, self.status = False, "finished"
            self.driver.halt()
        return events

    def _estimate(self) -> None:
        """Records the robot's state in the history, updates the estimator with the samples that
        arrived since the last tick (a timed one at its time, with the robot's state then; the others
        at this tick's), predicts to the controller's time and publishes the estimates into the task
        (before the tick uses them). A refused update (not finite, an outlier beyond the gate, too
        old, a failed factorization) costs that update only: the task gets the prediction."""
        now = self.controller.time
        self._history.append((now, self.controller.joint_positions.copy()))
        while now - self._history[0][0] > HISTORY_SECONDS:
            self._history.popleft()
        measured, self._measured = self._measured, {}
        untimed = {name: s.values for name, s in measured.items() if s.time is None}
        timed, refused = [], []
        for name, sample in measured.items():
            if sample.time is not None:
                try:
                    timed.append(self._timed_sample(name, sample))
                except SpecError as error:
                    refused.append(f"measurement {name!r}: {error}")
        before, count = self.estimation.refused, len(refused)
        try:
            self.estimation.step(untimed, timed)
        except (EtaslError, np.linalg.LinAlgError, ValueError) as error:
            refused.append(str(error))
            count += max(1, self.estimation.refused - before)  # the estimator counts the samples it refused
        if refused:
            self._estimation_errors = (self._estimation_errors[0] + count, f"t = {now:.4f} s: {refused[0]}")
        self.estimates = self._estimates()  # one assignment: other threads read a consistent snapshot

    def _timed_sample(self, name: str, sample: MeasurementSample):
        """The estimator's sample at its time: the robot's joint positions then, interpolated between
        the ticks of the history (the joints the sample gives override them)."""
        from etasl.estimators.online import TimedSample

        t = sample.time
        times = np.array([entry[0] for entry in self._history])
        self._check_sample_time(t, times[0], times[-1])
        k = int(np.searchsorted(times, t))
        if times[min(k, times.size - 1)] == t or k == 0:
            q = self._history[min(k, times.size - 1)][1].copy()
        else:
            (t0, q0), (t1, q1) = self._history[k - 1], self._history[k]
            q = q0 + (t - t0) / (t1 - t0) * (q1 - q0)
        if isinstance(sample.q, dict):
            for joint, value in sample.q.items():
                q[self.controller.robot_names.index(joint)] = value
        elif sample.q is not None:
            q = np.array(sample.q)
        return TimedSample(t, self.estimation.robot_values_of(q), {name: sample.values})

    def _check_sample_time(self, t: float, oldest: float, newest: float) -> None:
        if t < oldest:
            raise SpecError(f"the sample at t = {t:.4f} s is older than the state history (oldest state "
                            f"t = {oldest:.4f} s, {HISTORY_SECONDS:g} s kept); refused")
        if t > newest:
            raise SpecError(f"the sample at t = {t:.4f} s is ahead of the context's clock (t = {newest:.4f} s); "
                            "refused")

    def _no_robot(self) -> list[PublishedEvent]:
        """No joint state to tick with: zero (hold) setpoints every tick. Before the robot's first
        state the context waits (``e_driver_timeout`` once) and starts with it. Once states came,
        their loss (none for ``settings.driver.timeout`` s) or a jump (``drivers.JumpWatch``) is the
        context's error state: ``e_driver_timeout`` or ``e_driver_jump`` and ``e_error`` once; it
        stays there, whether the states come back or not, until a reset builds it again."""
        self.driver.halt()
        self._measured.clear()
        self._last_velocities = np.zeros(len(self.controller.robot_names))
        self._started = None  # the controller does not tick: its state is the message's
        if self._robot_fault:
            return []
        t, k, d = self.controller.time, self.tick_count, self.settings.driver
        if self.driver.jump:
            cause, self._robot_fault = JUMP_EVENT, self.driver.jump
        elif self._robot_seen:
            cause, self._robot_fault = TIMEOUT_EVENT, f"lost the robot: no joint state on {d.state_key} for {d.timeout:g} s"
        else:
            if not self._driver_lost:
                self._driver_lost, self.status = True, "waiting for the robot"
                return [PublishedEvent(TIMEOUT_EVENT, t, k, "driver")]
            return []
        self.status, self.error = "error", f"{self._robot_fault}; `control reset` resumes once the robot is back"
        return [PublishedEvent(cause, t, k, "driver"), PublishedEvent(ERROR_EVENT, t, k, "driver")]

    def _fail(self, message: str) -> None:
        self.running, self.status, self.error = False, "error", message
        self.driver.halt()

    def _tick_failed(self, message: str) -> None:
        """A halted run stops; a tick that could not be solved leaves the robot at rest (zero
        velocities went to the driver) and the loop goes on, so the next solvable tick resumes."""
        if self.controller.run.halted is not None:
            self._fail(message)
        else:
            self.status, self.error = "error", message

    # --- commands (between ticks) --------------------------------------------------------------
    def activate(self, cmd: str) -> str:
        """Applies an activate_cmd now (the next tick uses it; the groups it starts restart their
        monitors and initial values there); SpecError names a bad token."""
        self.controller.activate_cmd(cmd)
        return "active: " + " ".join(self.controller.active_group_names())

    def set_input(self, name: str, value: InputValue) -> None:
        self.controller.set_input(name, value.value, value.derivative, self.settings.input_limits)

    def measure(self, name: str, sample: MeasurementSample | tuple[float, ...]) -> None:
        """Keeps a measurement sample for the next tick's estimator update (the newest one of each
        name). A timed sample must lie within the state history (the last HISTORY_SECONDS of ticks)
        and not ahead of the next tick; its joint positions must name the context's robot joints."""
        if self.estimation is None:
            raise SpecError(f"context {self.name} runs no estimator (settings.estimator)")
        if not isinstance(sample, MeasurementSample):
            sample = MeasurementSample(tuple(sample))
        declared = self.estimation.spec.measurement(name)  # names the known measurements if unknown
        if declared.is_constraint:
            raise SpecError("a measurement constraint (typeName constraint) takes no samples")
        if len(sample.values) != declared.size:
            raise SpecError(f"{len(sample.values)} value(s), its model has {declared.size}")
        if sample.time is not None:
            oldest = self._history[0][0] if self._history else self.controller.time
            self._check_sample_time(sample.time, oldest, self.controller.time)
            joints = self.controller.robot_names
            if isinstance(sample.q, dict):
                unknown = sorted(set(sample.q) - set(joints))
                if unknown:
                    raise SpecError(f"q: no robot joint {unknown[0]!r}; the joints: {', '.join(joints)}")
            elif sample.q is not None and len(sample.q) != len(joints):
                raise SpecError(f"q has {len(sample.q)} value(s); the robot has {len(joints)} joints "
                                f"({', '.join(joints)})")
        self._measured[name] = sample

    def control(self, command: ControlCommand) -> str:
        """start, stop, fsm <file>|none, rate <hz>, decimation <n> (reset and delete are the service's)."""
        verb, arg = command.verb, command.argument
        if verb == "start":
            if self.status == "error":
                raise SpecError(f"context {self.name} is in error ({self.error}); reset it or upload a new spec")
            if self.controller.finished:
                self.controller.run.clear_finish()
            self.running, self.status = True, "running"
            return "running"
        if verb == "stop":
            self.halt()
            self.status = "stopped"
            return "stopped"
        if verb == "fsm":
            return self._control_fsm(arg)
        if verb in ("rate", "decimation"):
            try:
                value = float(arg)
            except ValueError:
                raise SpecError(f"control {verb}: {arg!r} is not a number") from None
            self.settings = ContextSettings.from_json({verb: value}, self.settings)
            return f"{verb} {value:g}"
        raise SpecError(f"control {verb}: not handled by the context loop")

    def _control_fsm(self, arg: str) -> str:
        if arg == "none":
            self.coordinator = None
            self.settings = ContextSettings.from_json({"fsm": None}, self.settings)
            return "statechart detached"
        self._attach(arg)
        self.settings = ContextSettings.from_json({"fsm": arg}, self.settings)
        return f"statechart {arg} attached, state {self.fsm_state}"

    # --- messages ------------------------------------------------------------------------------
    def state_message(self) -> dict[str, Any]:
        """The last tick: the state it started from (time, positions, features, outputs, estimates),
        the velocities it sent, and where the groups and statechart went (active, fsm)."""
        c = self.controller
        z, index = self._tick_state(), c.layout.index
        message = {
            "context": self.name, "tick": self.tick_count, "time": float(z[index["time"]]), "status": self.status,
            "positions": self.positions(),
            "velocities": dict(zip(c.robot_names, self._last_velocities.tolist())),
            **self._measured_velocities(),
            "features": {n: float(z[index[n]]) for n in c.feature_names},
            "outputs": {n: _plain(v) for n, v in c.last_outputs().items()},
            "active": self.controller.active_group_names(), "fsm": self.fsm_state,
        }
        if self.settings.diagnostics:
            message["constraints"], message["monitors"] = self.diagnostics.values()
        if self.estimates is not None:
            message["estimates"] = self.estimates
        return message

    def _tick_state(self) -> np.ndarray:
        """The controller's state the positions belong to: the one the last tick started from."""
        return self._started if self._started is not None else self.controller.z

    def _measured_velocities(self) -> dict[str, Any]:
        measured = self.driver.velocities() if self.driver is not None else None
        return {} if measured is None else {"measured_velocities": dict(zip(self.controller.robot_names,
                                                                            measured.tolist()))}

    def _estimates(self) -> dict[str, Any]:
        e, names = self.estimation.estimator, self.estimation.spec.uncertainty
        last = self.estimation.last_update
        refused, error = self._estimation_errors
        return {"estimator": self.estimation.spec.name, "values": dict(zip(names, e.mean.tolist())),
                "std": dict(zip(names, e.std.tolist())), "updates": self.estimation.update_count,
                "last_update": None if last is None else {"time": last.time, "measured": list(last.measured),
                                                          "nis": last.nis, "dof": last.dof,
                                                          "consistent": last.consistent},
                "refused": refused, "error": error}

    def status_message(self) -> dict[str, Any]:
        return {"status": self.status, "error": self.error, "running": self.running, "tick": self.tick_count,
                "time": float(self._tick_state()[self.controller.layout.index["time"]]), "positions": self.positions(), "active": self.controller.active_group_names(),
                "groups": list(self.ctx.groups.known), "fsm": {"file": self.settings.fsm, "state": self.fsm_state},
                "driver": self.driver.status() if self.driver else None, "settings": self.settings.to_json(),
                "robot_joints": self.controller.robot_names, "features": self.controller.feature_names,
                "inputs": list(self.ctx.inputs), "outputs": list(self.ctx.outputs), "warnings": self.warnings,
                "estimates": self.estimates, "initialization": _initialization(self.controller)}


def _online_estimation(controller: TaskController, settings: EstimatorSettings | None):
    """The online estimator of ``settings.estimator`` (an Estimator{} of the spec, with its run-time
    initial value and covariances), or None."""
    if settings is None:
        return None
    from etasl.estimators.online import OUTLIER_GATE, OnlineEstimation
    from etasl.estimators.spec import get_estimator

    spec = get_estimator(controller.ctx, settings.name)
    cov = settings.initial_cov
    if settings.initial_cov_names is not None and cov is not None:
        cov = _in_order(cov, settings.initial_cov_names, spec.uncertainty, f"estimator {settings.name!r}: initial_cov")
    spec = spec.at_run_time(settings.initial_value, cov, settings.meas_cov)
    return OnlineEstimation(controller, spec, gate=OUTLIER_GATE, history=False, filter=settings.filter)


def _in_order(cov: Any, names: list[str], order: tuple[str, ...], where: str) -> np.ndarray:
    """A covariance whose rows belong to ``names``, rearranged to ``order`` (the same variables)."""
    if sorted(names) != sorted(order):
        raise SpecError(f"{where}: its variables ({', '.join(names)}) are not the estimator's ({', '.join(order)})")
    try:
        matrix = np.asarray(cov, dtype=float).reshape(len(names), len(names))
    except (TypeError, ValueError):
        raise SpecError(f"{where}: expected a {len(names)} x {len(names)} matrix") from None
    index = [names.index(n) for n in order]
    return matrix[np.ix_(index, index)]


def _initialization(controller: TaskController) -> dict[str, Any] | None:
    result = controller.initialization
    if result is None:
        return None
    return {"converged": result.converged, "iterations": result.iterations, "change": result.change}


def _plain(value: Any) -> Any:
    return value.tolist() if isinstance(value, np.ndarray) else float(value)


# ================================================================================================
# the rate loop
# ================================================================================================


def wait_until(deadline: float, spin: float) -> None:
    """Sleeps until ``deadline`` on the monotonic clock, busy-waiting its last ``spin`` seconds."""
    remaining = deadline - time.monotonic() - spin
    if remaining > 0:
        time.sleep(remaining)
    while time.monotonic() < deadline:
        pass


#: Commands (activations, controls) waiting for the next tick at most; more are refused.
MAX_PENDING = 1024


class RateLoop:
    """Runs a ContextRuntime at its rate until stopped; commands come through ``commands``.

    ``commands`` is a deque of callables (``runtime -> None``) appended by other threads (Zenoh
    callbacks, the pipe to the service) through :meth:`submit`; the loop runs them between ticks, in
    order. Input values and measurement samples go to ``inputs``
    (``input/<channel>`` or ``measure/<name>`` -> the newest value): a signal's newest sample is all a
    tick needs, so a flood of inputs costs one assignment each (:meth:`set_newest`), not a queue that grows.
    ``publish(events, runtime, start)`` is called after each tick that produced events (``start``: the
    tick's start on the monotonic clock); ``sample(runtime)`` every ``decimation`` ticks.
    """

    def __init__(self, runtime: ContextRuntime,
                 publish: Callable[[list[PublishedEvent], ContextRuntime, float], None],
                 sample: Callable[[ContextRuntime], None], spin: float = 0.0,
                 on_overload: Callable[[int, int], None] | None = None,
                 on_iteration: Callable[[], None] | None = None):
        self.runtime = runtime
        self.commands: collections.deque[Callable[[ContextRuntime], None]] = collections.deque()
        self.inputs: dict[str, Callable[[ContextRuntime], None]] = {}
        self.publish, self.sample, self.spin = publish, sample, spin
        self.on_overload = on_overload  # (reason) of a second in which the loop could not keep its rate
        self.on_iteration = on_iteration  # at the top of every iteration, ticking or not (a heartbeat)
        self.stats = DeadlineStats(runtime.settings.period)
        self.stop_event = threading.Event()
        self.phase = 0.0  # where in the period this loop's deadlines lie (a fraction, see next_slot)
        self._window = (0.0, 0.0, 0, 0)  # start of the window; busy time, late and all ticks at its start

    def submit(self, command: Callable[[ContextRuntime], None]) -> bool:
        """Queues a command for the next tick; False (refused) when MAX_PENDING commands wait already."""
        if len(self.commands) >= MAX_PENDING:
            return False
        self.commands.append(command)
        return True

    def set_newest(self, key: str, apply: Callable[[ContextRuntime], None]) -> bool:
        """Keeps ``apply`` as the newest value of ``key`` (``input/<channel>``, ``measure/<name>``) for
        the next tick; False (refused) for a new key when MAX_PENDING keys wait already (a flood of
        made-up names)."""
        if key not in self.inputs and len(self.inputs) >= MAX_PENDING:
            return False
        self.inputs[key] = apply
        return True

    def _apply_commands(self) -> None:
        for channel in list(self.inputs):  # in arrival order of the channels
            self._run(self.inputs.pop(channel))
        while self.commands:
            self._run(self.commands.popleft())

    def _run(self, command: Callable[[ContextRuntime], None]) -> None:
        try:
            command(self.runtime)
        except Exception:  # commands report their own errors (reply or log); the loop goes on
            pass

    def _check_overload(self, now: float) -> None:
        """Once a second: tells ``on_overload`` when the loop spent more than 90 % of it ticking (its
        ticks are longer than the period), or when most of its ticks started late (the machine has
        more loops than cores can run). A burst of missed deadlines (the machine paused the process
        for a while) does not count."""
        start, busy, late, ticks = self._window
        s = self.stats
        if now - start < 1.0:
            return
        spent, n = s.busy - busy, s.ticks - ticks
        if self.on_overload is not None and start > 0 and n > 0:
            if spent > 0.9 * (now - start):
                self.on_overload(f"busy {100 * spent / (now - start):.0f} % of a second")
            elif s.late - late > 0.5 * n:
                self.on_overload(f"{s.late - late} of {n} ticks late in a second")
        self._window = (now, s.busy, s.late, s.ticks)

    def next_slot(self, now: float, period: float) -> float:
        """The first deadline after ``now`` on this loop's grid: multiples of the period on the
        monotonic clock, shifted by ``phase`` periods. The service gives its contexts different
        phases, so that loops of the same rate do not all wake at once and queue for the cores."""
        offset = self.phase * period
        return (math.floor((now - offset) / period) + 1) * period + offset

    def run(self) -> None:
        period = self.runtime.settings.period
        deadline = self.next_slot(time.monotonic(), period)
        wait_until(deadline, self.spin)
        while not self.stop_event.is_set():
            if self.on_iteration is not None:
                self.on_iteration()
            self._apply_commands()
            if self.runtime.settings.period != period:
                period = self.runtime.settings.period
                self.stats.reset(period)
                deadline = self.next_slot(time.monotonic(), period) - period
            start = time.monotonic()
            if start - deadline > 0.5 * period:
                self.stats.late += 1
            if self.runtime.running:
                self._tick(period, start)
            else:
                self.stats.interrupt()
            deadline += period
            now = time.monotonic()
            if now > deadline + period:
                self.stats.miss(int((now - deadline) / period))
                self.stats.interrupt()
                deadline = self.next_slot(now, period)
            self._check_overload(now)
            wait_until(deadline, self.spin)

    def _tick(self, period: float, start: float) -> None:
        runtime = self.runtime
        try:
            events = runtime.tick(period)
        except Exception as error:  # an unexpected failure stops this context only
            runtime._fail(f"the tick raised {type(error).__name__}: {error}")
            events = [PublishedEvent(ERROR_EVENT, runtime.controller.time, runtime.tick_count, "service")]
        if events:
            self.publish(events, runtime, start)
        if runtime.tick_count % runtime.settings.decimation == 0 or not runtime.running:
            self.sample(runtime)
        self.stats.record(start, time.monotonic() - start)
