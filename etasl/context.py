"""The Context: the builder of a Spec (variables, constraints, monitors, inputs, outputs, groups, robot limits).

The Python methods mirror the Lua primitives one to one, with the same field names:
``ctx.variable`` (Variable{}), ``ctx.constraint`` (Constraint{}), ``ctx.box_constraint``
(BoxConstraint{}), ``ctx.velocity_constraint`` (VelocityConstraint{}), ``ctx.monitor`` (Monitor{}),
``ctx.create_input_channel_*``, ``ctx.set_output_expression``, ``ctx.push_group``/``pop_group`` or
``with ctx.group(name):``, ``ctx.activate_cmd``, ``ctx.set_finish_status``.

Each method checks what it is given and adds it to the Spec the Context is; a Context is frozen
(``ctx.freeze()``) when a controller runs it, and from then on it does not change. While the spec
is being defined, ``activate_cmd`` sets the groups a run starts with.
"""

from __future__ import annotations

import contextlib
import math
from typing import Any, Iterator, Sequence, TypeVar, cast

import casadi as ca
import numpy as np

from . import checks
from . import constraints as cons
from .errors import SpecError
from .expr import Double, Expr, Frame, Rotation, Twist, Vector, Wrench, constant, derivative
from .expr.evaluate import dependencies_of
from .expr.types import type_name
from .spec import VARIABLE_TYPES, BoxConstraint, InputChannel, JointLimit, Monitor, Spec, Variable

__all__ = ["Context", "Spec", "Variable", "BoxConstraint", "JointLimit", "Monitor", "InputChannel", "VARIABLE_TYPES",
           "INPUT_TYPES"]

E = TypeVar("E", bound=Expr)

INPUT_TYPES: dict[str, type[Expr]] = {
    "Scalar": Double, "Vector": Vector, "Rotation": Rotation, "Frame": Frame, "Twist": Twist, "Wrench": Wrench,
}


class Context(Spec):
    """The builder of a Spec: variables, constraints, monitors, inputs, outputs and groups of one task."""

    def __init__(self) -> None:
        super().__init__()
        self.variable("time", vartype="time", initial=0.0, weight=1.0)

    # --- variables ---------------------------------------------------------------------------
    def variable(self, name: str, vartype: str = "feature", initial: float = 0.0,
                 weight: Double | float = 1.0) -> Double:
        """Variable{}: declares a scalar variable and returns its expression.

        Args:
            name: the variable's name, unique in the context.
            vartype: ``feature`` (a variable of the task, integrated by the controller), ``robot`` (a
                joint), ``uncertainty`` or ``uncertaintyfeature`` (for estimators) [feature].
            initial: its value at the start of a run [0].
            weight: the weight of its velocity in the QP's regularization (a number >= 0 or a
                Double expression) [1].
        """
        self._check_open("Variable")
        where = f"Variable '{name}'"
        if not isinstance(name, str) or not name or name.startswith("$"):
            raise SpecError(f"Variable: field name = {name!r} must be a non-empty string")
        if name in self.variables:
            raise SpecError(f"{where}: a variable with this name exists already ({self.variables[name].vartype})")
        if vartype not in VARIABLE_TYPES:
            raise SpecError(f"{where}: field vartype = {vartype!r}; valid: {', '.join(VARIABLE_TYPES[:2] + VARIABLE_TYPES[3:])}")
        initial = _finite(initial, "initial", where)
        if isinstance(weight, (int, float)) and not isinstance(weight, bool):
            if _finite(weight, "weight", where) < 0:
                raise SpecError(f"{where}: field weight = {weight} must be >= 0")
            weight = Double(float(weight))
        elif not isinstance(weight, Double):
            raise SpecError(f"{where}: field weight must be a number or a Double expression, got {type_name(weight)}")
        else:
            self._check_variables_known((weight, f"{where}: field weight"))
        expr = Double(ca.SX.sym(name))
        self.variables[name] = Variable(name, vartype, initial, weight, expr)
        return expr

    def set_initial_scalar_values(self, values: dict[str, float]) -> None:
        """setInitialScalarValues{name=value, ...}."""
        self._check_open("setInitialScalarValues")
        for name, value in values.items():
            var = self.variables.get(name)
            if var is None:
                raise SpecError(f"setInitialScalarValues: unknown variable {name!r}")
            self.variables[name] = Variable(name, var.vartype, _finite(value, "initial", name), var.weight, var.expr)

    def deriv(self, e: Expr, varname: str) -> Expr:
        """The derivative expression of e with respect to a variable given by name."""
        return derivative(e, self.get_scalar_expr(varname))

    # --- constraints -------------------------------------------------------------------------
    def constraint(
        self,
        *,
        name: str | None = None,
        expr: Expr | None = None,
        model: Expr | None = None,
        meas: Expr | None = None,
        target: Expr | float | None = None,
        target_lower: Double | float | None = None,
        target_upper: Double | float | None = None,
        weight: Double | float | None = None,
        priority: int | None = None,
        K: Double | float | None = None,
        controller: str | None = None,
        controller_lower: str | None = None,
        controller_upper: str | None = None,
        **controller_params: Double | float | None,
    ) -> str:
        """Constraint{}: adds an equality or inequality constraint; returns its full name ``group.name``.

        A field left at None takes its default, as a field left out of Constraint{} does.

        Args:
            name: the constraint's name in the current group [``no_name<n>``].
            expr: the task function (Double, Vector, Rotation or Frame); or give ``model`` and ``meas``.
            model: the task function whose Jacobian the QP uses (with ``meas``, instead of ``expr``).
            meas: the measured value of the task function [``model``].
            target: the value the task function goes to (an equality) [0]; a non-scalar
                constraint takes a target of its own type.
            target_lower: the lower bound of an inequality (a number or a Double expression).
            target_upper: the upper bound of an inequality (a number or a Double expression).
            weight: the weight of a soft constraint (a number >= 0 or a Double expression) [1].
            priority: 0 (hard, also in initialization), 1 (hard) or 2 (soft) [2].
            K: the control constant of the controller: the error decays as exp(-K t) [4].
            controller: the controller of both sides, ``proportional`` or
                ``proportional_saturated`` [proportional].
            controller_lower: the controller of the lower bound only.
            controller_upper: the controller of the upper bound only.
            **controller_params: any other controller parameter (``min_output``, ``max_output``),
                or one for one side: ``K_lower``, ``K_upper``, ``<parameter>_lower``, ``<parameter>_upper``.
        """
        self._check_open("Constraint")
        given = {"expr": expr, "model": model, "meas": meas, "target": target, "target_lower": target_lower,
                 "target_upper": target_upper, "weight": weight, "priority": priority, "K": K,
                 "controller": controller, "controller_lower": controller_lower,
                 "controller_upper": controller_upper, **controller_params}
        # ``context`` is tolerated as in Constraint{context = ctx, ...}
        fields = {k: v for k, v in given.items() if v is not None and k != "context"}
        if name is None:
            name = self._default_name()
        elif not isinstance(name, str) or not name:
            raise SpecError(f"Constraint: field name = {name!r} must be a non-empty string")
        full = f"{self.groups.current}.{name}"
        if full in self.constraint_names:
            raise SpecError(f"Constraint '{name}': a constraint with this name exists already in group {self.groups.current}")
        defaults = {"weight": self.defaultweight, "priority": self.defaultpriority}
        request = cons.check_request(fields, name, self.groups.current, defaults)
        where = f"Constraint '{name}'"
        rows = cons.expand(request)
        # the rows' models and measurements include the targets
        self._check_variables_known(*((row.model, where) for row in rows),
                                    *((row.meas, f"{where}: field meas") for row in rows),
                                    (request.weight, f"{where}: field weight"),
                                    *((value, f"{where}: field {key}")
                                      for side in (request.controller_lower, request.controller_upper)
                                      for key, value in side.params.items()))
        taken = {r.full_name for r in self.rows} | self.constraint_names
        clash = [r.full_name for r in rows if r.full_name in taken]
        if clash:
            raise SpecError(f"{where}: its row {clash[0]} has the name of an existing constraint row")
        self.rows.extend(rows)
        self.constraint_names.add(full)
        return full

    def _default_name(self) -> str:
        name = f"{self.defaultname}{self.defaultname_counter}"
        self.defaultname_counter += 1
        return name

    def _counted(self, prefix: str) -> str:
        self._counters[prefix] = self._counters.get(prefix, 0) + 1
        return f"{prefix}{self._counters[prefix]}"

    def _check_variables_known(self, *checked: tuple[Expr, str]) -> None:
        """Every variable of the expressions is declared; ``checked`` holds (expression, where it is
        used) pairs. They are walked as one graph: a walk costs about as much for one as for all."""
        known = set(self.variables) | {s.name() for ch in self.inputs.values() for s in ca.symvar(ch.symbols)}
        known |= {f"start_time:{g}" for g in self.start_times}
        if dependencies_of(e for e, _ in checked) <= known:
            return
        for e, where in checked:
            unknown = sorted(e.dependencies() - known)
            if unknown:
                raise SpecError(f"{where}: uses variable(s) {', '.join(unknown)} that are not declared in this context")

    def box_constraint(self, var_name: str, lower: float = -math.inf, upper: float = math.inf, tags: str = "",
                       name: str | None = None) -> None:
        """BoxConstraint{}: bounds the velocity of a variable (in the current group).

        Args:
            var_name: the name of a declared variable.
            lower: the lowest velocity; -inf (or <= -1e20) is no bound [-inf].
            upper: the highest velocity; inf (or >= 1e20) is no bound [inf].
            tags: a free text kept with the constraint [''].
            name: its name [``box<n>``].
        """
        self._check_open("BoxConstraint")

        where = f"BoxConstraint on '{var_name}'"
        checks.check_known_variable(var_name, self.variables, where)
        lower, upper = _bound(lower, "lower", where), _bound(upper, "upper", where)
        checks.check_order(lower, upper, where)
        self.boxes.append(BoxConstraint(name or self._counted("box"), self.groups.current, var_name, lower, upper, tags))

    def velocity_constraint(self, expr: Double, name: str | None = None, target_velocity: float = 0.0,
                            weight: Double | float = 1.0, priority: int = 2) -> str:
        """VelocityConstraint{}: asks d(expr)/dt = target_velocity (a pure feedforward, K = 0); returns
        the constraint's full name.

        Args:
            expr: a Double expression.
            name: the constraint's name [``velocityconstraint_<n>``].
            target_velocity: the velocity asked of ``expr`` [0].
            weight: as in ``constraint`` [1].
            priority: as in ``constraint`` [2].
        """
        name = name or self._counted("velocityconstraint_")
        if not isinstance(expr, Double):
            raise SpecError(f"VelocityConstraint '{name}': field expr must be a Double expression, got {type_name(expr)}")
        target_velocity = _finite(target_velocity, "target_velocity", f"VelocityConstraint '{name}'")
        moving = expr - constant(target_velocity) * self.time
        return self.constraint(name=name, expr=moving, K=0.0, weight=weight, priority=priority)

    # --- monitors ----------------------------------------------------------------------------
    def monitor(self, expr: Double, actionname: str, name: str | None = None, lower: float | None = None,
                upper: float | None = None, argument: str = "") -> str:
        """Monitor{}: fires actionname(argument) once when expr leaves [lower, upper]; returns the
        monitor's full name. Give lower, upper or both.

        Args:
            expr: the Double expression watched.
            actionname: what happens when it fires: ``event`` (sends the argument, prefixed with
                the group, as an event), ``activate`` (runs ``activate_cmd(argument)``) or ``exit``
                (finishes the run).
            name: the monitor's name in the current group [``monitor<n>``].
            lower: fires when expr goes below it [no bound].
            upper: fires when expr goes above it [no bound].
            argument: the event's name, or the groups to activate [''].
        """

        self._check_open("Monitor")
        name = name or self._counted("monitor")
        where = f"Monitor '{name}'"
        if not isinstance(expr, Double):
            raise SpecError(f"{where}: field expr must be a Double expression, got {type_name(expr)}")
        if lower is None and upper is None:
            raise SpecError(f"{where}: give lower and/or upper")
        checks.check_actionname(actionname, where)
        low = -math.inf if lower is None else _bound(lower, "lower", where)
        high = math.inf if upper is None else _bound(upper, "upper", where)
        checks.check_order(low, high, where)
        checks.check_new_monitor(self.monitors, name, self.groups.current, where)
        full = f"{self.groups.current}.{name}"
        self._check_variables_known((expr, where))
        self.monitors.append(Monitor(name, self.groups.current, expr, low, high, actionname, str(argument or "")))
        return full

    # --- inputs and outputs ------------------------------------------------------------------
    def create_input_channel(self, type_name_: str, name: str, default: Any = None) -> Expr:
        """createInputChannel<Type>(name, default): an expression whose value the driver sets.

        Creating a channel that exists (a setup file and a task both declare it) gives the existing
        channel, with its first default; one of another type is refused.

        Args:
            type_name_: ``Scalar``, ``Vector``, ``Rotation``, ``Frame``, ``Twist`` or ``Wrench``.
            name: the channel's name (the driver sets it by this name).
            default: its value until the driver sets it: a constant of the type, or numbers
                (see the typed ``create_input_channel_*``) [zero or identity].
        """
        self._check_open("createInputChannel")
        if type_name_ not in INPUT_TYPES:
            raise SpecError(f"createInputChannel: unknown type {type_name_!r}; valid: {', '.join(INPUT_TYPES)}")
        if not isinstance(name, str) or not name:
            raise SpecError("createInputChannel: the name must be a non-empty string")
        if name in self.inputs:
            existing = self.inputs[name]
            if existing.type_name != type_name_:
                raise SpecError(f"createInputChannel{type_name_}: an input channel {name!r} of type "
                                f"{existing.type_name} exists already")
            return existing.expr
        cls = INPUT_TYPES[type_name_]
        n_rows, n_cols = cls.SHAPE
        symbols = ca.SX.sym(f"input:{name}", n_rows * n_cols)
        expr = cls(ca.reshape(symbols, n_rows, n_cols))
        value = _default_input_value(cls, default, name)
        self.inputs[name] = InputChannel(name, type_name_, expr, symbols, value)
        return expr

    def _channel(self, cls: type[E], name: str, default: Any) -> E:
        type_name_ = "Scalar" if cls is Double else cls.TYPE
        return cast(E, self.create_input_channel(type_name_, name, default))  # INPUT_TYPES[type_name_] is cls

    def create_input_channel_scalar(self, name: str, default: Double | float = 0.0) -> Double:
        """createInputChannelScalar: a Double input.

        Args:
            name: the channel's name (the driver sets it by this name).
            default: its value until the driver sets it (a constant) [0].
        """
        return self._channel(Double, name, default)

    def create_input_channel_vector(self, name: str, default: Vector | Sequence[float] | None = None) -> Vector:
        """createInputChannelVector: a Vector input.

        Args:
            name: the channel's name.
            default: a constant Vector or three numbers [zero].
        """
        return self._channel(Vector, name, default)

    def create_input_channel_rotation(self, name: str, default: Rotation | np.ndarray | None = None) -> Rotation:
        """createInputChannelRotation: a Rotation input.

        Args:
            name: the channel's name.
            default: a constant Rotation or a 3x3 rotation matrix [identity].
        """
        return self._channel(Rotation, name, default)

    def create_input_channel_frame(self, name: str, default: Frame | np.ndarray | None = None) -> Frame:
        """createInputChannelFrame: a Frame input.

        Args:
            name: the channel's name.
            default: a constant Frame or a 4x4 homogeneous matrix [identity].
        """
        return self._channel(Frame, name, default)

    def create_input_channel_twist(self, name: str, default: Twist | None = None) -> Twist:
        """createInputChannelTwist: a Twist input.

        Args:
            name: the channel's name.
            default: a constant Twist [zero].
        """
        return self._channel(Twist, name, default)

    def create_input_channel_wrench(self, name: str, default: Wrench | None = None) -> Wrench:
        """createInputChannelWrench: a Wrench input.

        Args:
            name: the channel's name.
            default: a constant Wrench [zero].
        """
        return self._channel(Wrench, name, default)

    def set_output_expression(self, name: str, expr: Expr) -> None:
        """setOutputExpression: an expression the controller reports each tick under ``name``; setting
        a name again replaces its expression, as in the original (a file of default outputs, then a
        task that sets the same names).

        Args:
            name: the output's name.
            expr: an expression of any type, of declared variables and input channels.
        """
        self._check_open("setOutputExpression")
        if not isinstance(name, str) or not name:
            raise SpecError(f"setOutputExpression: the name must be a non-empty string, got {type_name(name)}")
        if not isinstance(expr, Expr):
            raise SpecError(f"setOutputExpression '{name}': needs an expression, got {type_name(expr)}")
        self._check_variables_known((expr, f"output '{name}'"))
        self.outputs[name] = expr

    def add_provider(self, provider: Any) -> Any:
        """Adds an object whose ``update(controller)`` runs before each evaluation of the task's
        compiled problem (see ``Spec.providers``); returns it."""
        self._check_open("add_provider")
        if not callable(getattr(provider, "update", None)):
            raise SpecError(f"add_provider: a provider needs an update(controller) method, got {type(provider).__name__}")
        self.providers.append(provider)
        return provider

    # --- groups ------------------------------------------------------------------------------
    def push_group(self, name: str) -> str:
        self._check_open("pushGroup")
        return self.groups.push(name)

    def pop_group(self) -> str:
        self._check_open("popGroup")
        return self.groups.pop()

    @contextlib.contextmanager
    def group(self, name: str) -> Iterator[str]:
        """``with ctx.group("name"):`` defines constraints and monitors in the group ``<current>.name``."""
        full = self.push_group(name)
        try:
            yield full
        finally:
            self.pop_group()

    def activate_cmd(self, cmd: str) -> None:
        """activate_cmd("+a -b -prefix*"): changes the groups a run starts with (a running task's
        groups change through its controller: ``TaskController.activate_cmd``)."""
        if self.frozen:
            raise SpecError(f"activate_cmd {cmd!r}: this spec is running and does not change; change the groups "
                            "of a run with its controller (controller.activate_cmd) or a statechart")
        self.groups.apply(cmd)

    def activate(self, name: str) -> None:
        self.activate_cmd(f"+{name}")

    def deactivate(self, name: str) -> None:
        self.activate_cmd(f"-{name}")

    def deactivate_all(self) -> None:
        self.activate_cmd("-*")

    def get_start_time(self, name: str | None = None) -> Double:
        """The time at which a group (default: the current one) was last activated, as an expression."""
        group = self.groups.resolve(name) if name else self.groups.current
        if group not in self.start_times:
            self._check_open("get_start_time")
            self.start_times[group] = Double(ca.SX.sym(f"start_time:{group}"))
        return self.start_times[group]

    # --- robot limits --------------------------------------------------------------------------
    def joint_limit(self, name: str, lower: float = -math.inf, upper: float = math.inf, velocity: float = math.inf,
                    K: float = 4.0) -> JointLimit:
        """The position and velocity limits of a robot joint (from its URDF): bounds on its velocity in
        every QP the joint takes part in, whatever groups are active (see ``JointLimit``).

        Args:
            name: a robot variable of this context.
            lower: the lowest position [-inf].
            upper: the highest position [inf].
            velocity: the highest speed, > 0 [inf].
            K: the joint approaches a position limit no faster than a first order system with time
                constant 1/K [4].
        """
        self._check_open("joint limits")
        where = f"joint limits of '{name}'"
        var = self.variables.get(name)
        if var is None or var.vartype != "robot":
            raise SpecError(f"{where}: {name!r} is not a robot variable of this context")
        lower, upper = _bound(lower, "lower", where), _bound(upper, "upper", where)
        velocity = _bound(velocity, "velocity", where)
        if lower > upper:
            raise SpecError(f"{where}: lower = {lower} is greater than upper = {upper}")
        if not velocity > 0:
            raise SpecError(f"{where}: velocity = {velocity} must be > 0")
        if _finite(K, "K", where) < 0:
            raise SpecError(f"{where}: K = {K} must be >= 0")
        limit = JointLimit(name, lower, upper, velocity, float(K))
        self.joint_limits[name] = limit
        return limit

    # --- solver properties -------------------------------------------------------------------
    def set_solver_property(self, name: str, value: float) -> None:
        """setSolverProperty: a numeric setting for the controller, e.g. "regularization"."""
        self._check_open("setSolverProperty")
        self.solver_properties[str(name)] = _finite(value, name, "setSolverProperty")

    # --- finishing ---------------------------------------------------------------------------
    def set_finish_status(self) -> None:
        """While the spec is being defined: a run of it is finished from the start."""
        self._check_open("setFinishStatus")
        self.finished = True

    def clear_finish_status(self) -> None:
        self._check_open("clearFinishStatus")
        self.finished = False


_finite, _bound = checks.finite, checks.bound


def _default_input_value(cls: type[Expr], default: Any, name: str) -> np.ndarray:
    """The column-major values of an input channel's symbols."""
    if default is None:
        value = Twist.Zero() if cls in (Twist, Wrench) else {
            Double: Double(0.0), Vector: Vector.Zero(), Rotation: Rotation.Identity(), Frame: Frame.Identity()
        }[cls]
    elif isinstance(default, Expr):
        value = default
    else:
        value = constant(default)
    if value.sx.shape != cls.SHAPE or not value.is_constant():
        raise SpecError(f"input channel {name!r}: the default must be a constant {cls.TYPE}")
    values = np.array(ca.evalf(ca.vec(value.sx)), dtype=float).reshape(-1)
    if not np.isfinite(values).all():
        raise SpecError(f"input channel {name!r}: the default must be finite, got {values.tolist()}")
    return values
