"""The velocity-resolved formulation: one compiled CasADi function gives all QP data of a tick.

For a row i with task function e_i(q, chi, t):   d e_i/dt = J_i x + de_i/dt = controller(target - meas),
so   J_i x  in  [ c_lower(tl - meas) - de/dt ,  c_upper(tu - meas) - de/dt ]   with x = (qdot, chidot).

    minimize   1/2 mu x^T W_var x + 1/2 sum_soft (w_i + mu) eps_i^2
    subject to hard rows (priority 0, 1):      lower <= J x <= upper
               soft inequality rows:            lower <= J x + eps <= upper
               soft equality rows:              J x + eps = b
               box constraints, robot limits:   lb <= x <= ub

A soft equality row is either *folded*, its eps = b - J x eliminated into the cost (H gains
J^T (w + mu) J), or *slacked*, kept as a row with a slack variable as the soft inequalities are.
Folding keeps the QP small; slacking keeps H diagonal, which the solver factors in O(n) instead of
O(n^3). A row on one variable (a joint's posture) is always folded: it adds to H's diagonal only.
The others are slacked when that is cheaper by the operation count of ``_slack_is_cheaper``: many
variables and few rows (a 48-joint chain with two pose goals) slack; few variables and many rows fold.
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..constraints import ScalarConstraint
from ..controllers import Controller
from ..spec import Monitor, Spec
from ..expr.evaluate import expand_aux, variable_symbols
from ..expr.types import Aux, Expr, merge_aux
from .layout import StateLayout, refuse_uncertainty_features
from .native import NativeBuild, NativeStep


SOFT_EQUALITIES = ("auto", "fold", "slack")  # see compile_problem
CSE_INSTRUCTIONS = 16_000  # see compile_problem (the demonstrator has 8,530 unmerged)


@dataclass(frozen=True)
class RowBlock:
    """Rows of one kind, with the names that error messages use."""

    names: tuple[str, ...]

    @property
    def size(self) -> int:
        return len(self.names)


class CompiledProblem:
    """QP data for one active set: call :meth:`evaluate` with z, then read the views.

    The QP variables are x = (column velocities (n), slacks of the slacked rows (mi)); the QP is
    min 1/2 x^T H x + g^T x subject to ``lower <= (x; A x) <= upper``. Refreshed by each evaluate:
    ``H`` ((n + mi) x (n + mi)), ``g`` (n + mi), ``A`` ((mh + mi) x (n + mi): hard rows, then the
    slacked rows with their slack columns), ``lower``/``upper`` (stacked simple bounds then row
    bounds, n + mi + mh + mi), ``monitor_values``, ``output_values``: views of the compiled
    function's output buffer (H and A filled from it when there are slacks, see ``_make_views``).
    """

    def __init__(self, function: ca.Function, columns: list[str], blocks: dict[str, RowBlock],
                 monitors: list[Monitor], output_sizes: list[int], rows: tuple[ScalarConstraint, ...] = (),
                 weighed: tuple[str, ...] = ()):
        self.function = function
        self.columns = columns
        self.hard, self.folded, self.slacked = blocks["hard"], blocks["folded"], blocks["slacked"]
        self.monitors = monitors
        self.rows = rows  # in QP order: hard, folded, slacked (for error reports)
        self.weighed = weighed  # the rows whose weight is an expression, checked each tick (row_weights)
        self.may_fault = bool(weighed or monitors)  # else numerical_fault has nothing to look at
        self.z = np.zeros(function.size1_in(0))
        self.out = np.zeros(function.size1_out(0))
        self.x = np.zeros(self.n_variables)  # the native step's solution
        self.step: NativeStep | None = None  # set when a native build with etasl_step is taken
        self._pending: NativeBuild | None = None
        self.pending = False  # a build was offered and is not taken yet
        self.native = False
        self._offsets: dict[str, int] = {}
        self._bind(function)
        self._make_views(output_sizes)

    def _bind(self, function: ca.Function) -> None:
        self._buffer, self._call = function.buffer()
        self._buffer.set_arg(0, self.z.data)
        self._buffer.set_res(0, self.out.data)

    def use_state(self, z: np.ndarray) -> None:
        """Reads the state from ``z`` itself (the controller's state vector, float64, contiguous) instead
        of a copy: ``evaluate(z)`` and the native step then copy nothing."""
        if z.shape != self.z.shape or z.dtype != np.float64 or not z.flags.c_contiguous:
            raise ValueError(f"state of shape {z.shape}, expected a contiguous float64 array of {self.z.shape}")
        self.z = z
        self._bind(self.function)
        if self.step is not None:
            self.step = self._bound_step(self.step.library)

    def offer_native(self, build: NativeBuild | ca.Function) -> None:
        """Takes a native build of the same function; it is used from the next evaluation on
        (it may arrive from another thread, so the swap happens in ``take_native``)."""
        self._pending = build if isinstance(build, NativeBuild) else NativeBuild(build)
        self.pending = True

    def take_native(self) -> None:
        """Swaps in an offered native build (on the thread that evaluates); with its library, the
        native step is bound to this problem's buffers."""
        self.pending = False  # before the swap: an offer arriving meanwhile is taken next time
        build, self._pending = self._pending, None
        if build is None:
            return
        self.function, self.native = build.function, True
        self._bind(self.function)
        if build.library is not None and self.n_variables:
            self.step = self._bound_step(build.library)

    def _bound_step(self, library: ctypes.CDLL) -> NativeStep:
        o = self._offsets
        sizes = (len(self.columns), self.slacked.size, self.hard.size, len(self.monitors), len(self.weighed))
        offsets = tuple(o[k] for k in ("_h_velocity", "_slack_weights", "g", "_row_jacobian", "lower", "upper",
                                       "monitor_values", "row_weights"))
        return NativeStep(library, self.z, self.out, self.H, self.A, self.x, sizes, offsets)

    @property
    def n_variables(self) -> int:
        return len(self.columns) + self.slacked.size

    def _make_views(self, output_sizes: list[int]) -> None:
        """Views of the output: the velocity block of H, the slack weights, g, the rows' Jacobian
        (hard rows, then slacked rows), bounds, monitors, outputs. Without slacked rows H and A are
        those views themselves; with them, H and A are arrays of their own that ``evaluate`` fills:
        their slack parts would make the output grow with the square of the number of slacked rows."""
        n, mi, m = len(self.columns), self.slacked.size, self.hard.size + self.slacked.size
        nx = n + mi
        shapes = [("_h_velocity", (n, n)), ("_slack_weights", (mi,)), ("g", (nx,)), ("_row_jacobian", (m, n)),
                  ("lower", (nx + m,)), ("upper", (nx + m,)), ("monitor_values", (len(self.monitors),)),
                  ("output_values", (sum(output_sizes),)), ("row_weights", (len(self.weighed),))]
        views, offset = {}, 0
        for name, shape in shapes:
            size = math.prod(shape)
            views[name] = self.out[offset:offset + size].reshape(shape)  # row-major: what DAQP takes
            self._offsets[name] = offset
            offset += size
        self._h_velocity, self._slack_weights, self.g = views["_h_velocity"], views["_slack_weights"], views["g"]
        self._row_jacobian, self.lower, self.upper = views["_row_jacobian"], views["lower"], views["upper"]
        self.monitor_values, self.output_values = views["monitor_values"], views["output_values"]
        self.row_weights = views["row_weights"]
        if mi == 0:
            self.H, self.A = self._h_velocity, self._row_jacobian
            return
        self.H, self.A = np.zeros((nx, nx)), np.zeros((m, nx))
        self.A[self.hard.size:, n:] = np.eye(mi)  # each slacked row has its own slack

    def evaluate(self, z: np.ndarray) -> None:
        if self.pending:
            self.take_native()
        if z is not self.z:
            self.z[:] = z
        self._call()
        if self.slacked.size:
            n = len(self.columns)
            self.H[:n, :n] = self._h_velocity
            self.H.flat[n * (self.H.shape[0] + 1)::self.H.shape[0] + 1] = self._slack_weights
            self.A[:, :n] = self._row_jacobian


def _decision_columns(rows: list[ScalarConstraint], layout: StateLayout, allowed: set[str]) -> list[str]:
    """The variables that appear in the rows' models (derivatives through make_constant are zero)."""
    used = {s.name() for s in variable_symbols(ca.vertcat(*(r.model.sx for r in rows)))} if rows else set()
    ordered = layout.robot + layout.feature
    return [name for name in ordered if name in used and name in allowed]


def compile_problem(spec: Spec, layout: StateLayout, rows: list[ScalarConstraint], monitors: list[Monitor],
                    outputs: list[Expr], columns_from: set[str], regularization: float,
                    active: frozenset[str] = frozenset(), all_soft: bool = False, cse: bool | None = True,
                    soft_equalities: str = "auto") -> CompiledProblem:
    """Builds the one CasADi function that gives all QP data, monitor values and outputs of a tick.

    ``regularization`` is mu of the objective (see the module docstring): H and g are outputs of
    the function, so numpy forms no matrix products in a tick. ``active`` are the active groups
    (their box constraints apply; the robot's joint limits always do).

    ``columns_from`` limits the decision variables (e.g. features only, for initialization);
    ``all_soft`` makes every row soft (initialization treats priority-0 rows as soft).
    ``soft_equalities``: the soft equality rows on several variables are folded (``"fold"``),
    slacked (``"slack"``) or, with ``"auto"``, whichever costs fewer operations.
    make_constant nodes are expanded after differentiation; initial_value nodes stay symbols of z
    (the controller freezes their values).

    ``cse``: the function's common subexpressions are merged: a quarter fewer operations for the
    demonstrator's virtual machine, and three quarters of the compile time. ``None``: only for a
    function of more than CSE_INSTRUCTIONS operations unmerged; below, the C compiler merges about
    as well (a problem that goes native soon), beyond, the merge takes 6x fewer operations (a chain
    with 1002 rows) and gcc would not find them.
    """
    if spec.variables_of("uncertaintyfeature"):  # else there is nothing to refuse
        used = set()
        for e in [r.model for r in rows] + [r.meas for r in rows] + [m.expr for m in monitors] + outputs:
            used |= e.dependencies()
        refuse_uncertainty_features(spec, used, "the task specification")
    columns = _decision_columns(rows, layout, columns_from)
    x = ca.vertcat(*(spec.variables[c].symbol for c in columns)) if columns else ca.SX(0, 1)
    w, wdot = layout.timed_symbols()

    hard: list[ScalarConstraint] = []
    equalities: list[ScalarConstraint] = []
    inequalities: list[ScalarConstraint] = []
    for row in rows:
        soft = all_soft or row.priority == 2
        (hard if not soft else equalities if row.is_equality else inequalities).append(row)

    var_weight = ca.vertcat(*(spec.variables[c].weight.sx for c in columns)) if columns else ca.SX(0, 1)
    h_jac, h_low, h_high, _ = _rows_data(hard, x, w, wdot)
    e_jac, e_low, _, e_weight = _rows_data(equalities, x, w, wdot)
    i_jac, i_low, i_high, i_weight = _rows_data(inequalities, x, w, wdot)
    fold = _rows_to_fold(e_jac, len(hard) + len(inequalities), soft_equalities)
    if not all(fold):  # the slacked equalities go before the inequalities, with lower = upper = b
        kept, moved = [i for i, f in enumerate(fold) if f], [i for i, f in enumerate(fold) if not f]
        inequalities = [equalities[i] for i in moved] + inequalities
        i_jac, i_weight = ca.vertcat(e_jac[moved, :], i_jac), ca.vertcat(e_weight[moved, :], i_weight)
        i_low, i_high = ca.vertcat(e_low[moved, :], i_low), ca.vertcat(e_low[moved, :], i_high)
        equalities = [equalities[i] for i in kept]
        e_jac, e_low, e_weight = e_jac[kept, :], e_low[kept, :], e_weight[kept, :]
    blocks = {"hard": hard, "folded": equalities, "slacked": inequalities}
    velocity_hessian, gradient = _objective(var_weight, e_jac, e_low, e_weight, regularization)
    mi = len(inequalities)
    slack_weights = i_weight + regularization
    row_jacobian = ca.vertcat(h_jac, i_jac)
    box_lower, box_upper = _simple_bounds(spec, columns, active)
    no_bound = ca.DM.ones(mi, 1) * ca.inf
    lower = ca.vertcat(box_lower, -no_bound, h_low, i_low)
    upper = ca.vertcat(box_upper, no_bound, h_high, i_high)
    monitor_values = ca.vertcat(*(m.expr.sx for m in monitors)) if monitors else ca.SX(0, 1)
    output_values = ca.vertcat(*(ca.vec(o.sx) for o in outputs)) if outputs else ca.SX(0, 1)
    ordered = hard + equalities + inequalities
    weighed = [r for r in ordered if r.priority == 2 and not all_soft and not r.weight.is_constant()]
    row_weights = ca.vertcat(*(r.weight.sx for r in weighed)) if weighed else ca.SX(0, 1)
    flat = ca.vertcat(ca.vec(velocity_hessian.T), slack_weights, gradient, ca.SX(mi, 1), ca.vec(row_jacobian.T),
                      lower, upper, monitor_values, output_values, row_weights)

    constants = tuple(a for a in all_aux(rows, monitors, outputs) if a.kind == "constant")
    flat = expand_aux(ca.densify(flat), constants)
    flat = ca.densify(flat)
    function = ca.Function("qp_data", [layout.z], [flat], {"cse": bool(cse)})
    if cse is None and function.n_instructions() > CSE_INSTRUCTIONS:
        function = ca.Function("qp_data", [layout.z], [flat], {"cse": True})
    names = {k: RowBlock(tuple(r.full_name for r in blocks[k])) for k in blocks}
    sizes = [o.sx.numel() for o in outputs]
    return CompiledProblem(function, columns, names, monitors, sizes, tuple(ordered),
                           tuple(r.full_name for r in weighed))


def _rows_to_fold(jacobian: ca.SX, other_rows: int, choice: str) -> list[bool]:
    """For each soft equality row (its Jacobian's rows), whether it is folded into H (see the module
    docstring); ``other_rows``: the hard and soft inequality rows; ``choice``: fold, slack or auto."""
    if jacobian.size1() == 0:
        return []
    row_of_nonzero = np.array(jacobian.sparsity().get_triplet()[0], dtype=int)
    single = np.bincount(row_of_nonzero, minlength=jacobian.size1()) <= 1
    if choice == "auto":
        choice = "slack" if _slack_is_cheaper(jacobian.size2(), int((~single).sum()), other_rows) else "fold"
    return list(single | (choice == "fold"))


def _slack_is_cheaper(n: int, rows: int, other_rows: int) -> bool:
    """Whether slacking ``rows`` soft equalities of several of the n variables makes a tick cheaper
    than folding them, by counts of floating-point operations.

    Folded: H's product J^T W J (rows n^2), its Cholesky factor and that factor's inverse (n^3 / 3),
    the other rows scaled by the inverse (other_rows n^2 / 2). Slacked: the rows, always active,
    enter the solver's working set each tick (rows^2 (n + rows), weighed 3 times: what the
    robots and chains of benchmarks/peers.py measured; both cost the same at about n = 2 rows),
    the other rows scaled by a diagonal (other_rows (n + rows)).
    """
    folded = rows * n**2 + n**3 / 3 + other_rows * n**2 / 2
    slacked = 3 * rows**2 * (n + rows) + other_rows * (n + rows)
    return slacked < folded


def _rows_data(rows: list[ScalarConstraint], x: ca.SX, w: ca.SX, wdot: ca.SX):
    """The rows' Jacobian, their bounds on d(model)/dt from the controllers, and their weights.

    Each CasADi operation called from Python costs some 10 µs whatever its size, so the rows are
    treated as vectors: one time derivative, one bound per side and controller kind (the
    controllers' bounds are element-wise). Not the Jacobian: CasADi's Jacobian of the stacked rows
    is a graph with 70 % more operations than the rows' Jacobians stacked (the demonstrator)."""
    m, n = len(rows), x.numel()
    if not rows:
        return ca.SX(0, n), ca.SX(0, 1), ca.SX(0, 1), ca.SX(0, 1)
    model = ca.vertcat(*(r.model.sx for r in rows))
    jac = ca.vertcat(*(ca.jacobian(r.model.sx, x) for r in rows)) if n else ca.SX(m, 0)
    feedforward = -ca.jtimes(model, w, wdot)
    meas = ca.vertcat(*(r.meas.sx for r in rows))
    sides = []
    for side in ("lower", "upper"):
        bound = ca.SX(np.full((m, 1), -np.inf if side == "lower" else np.inf))
        groups: dict[str, list[int]] = {}
        for i, row in enumerate(rows):
            if not math.isinf(getattr(row, f"target_{side}")):
                groups.setdefault(getattr(row, f"controller_{side}").kind, []).append(i)
        for kind, index in groups.items():
            controllers = [getattr(rows[i], f"controller_{side}") for i in index]
            params: dict[str, Any] = {name: _Stacked(ca.vertcat(*(c.params[name].sx for c in controllers)))
                      for name in controllers[0].params}
            targets = ca.DM([getattr(rows[i], f"target_{side}") for i in index])
            bound[index] = Controller(kind, params).bound(targets - meas[index], feedforward[index])
        sides.append(bound)
    return jac, sides[0], sides[1], ca.vertcat(*(r.weight.sx for r in rows))


@dataclass(frozen=True)
class _Stacked:
    """The parameters of several rows' controllers, one per row (what Controller.bound reads)."""

    sx: ca.SX


def row_report(rows: tuple[ScalarConstraint, ...], layout: StateLayout, columns: list[str], spec: Spec) -> ca.Function:
    """A function of z giving, for each row, [lower, upper, weight, Jacobian...]: what an error
    report names rows by (built only when a tick fails)."""
    x = ca.vertcat(*(spec.variables[c].symbol for c in columns)) if columns else ca.SX(0, 1)
    w, wdot = layout.timed_symbols()
    jac, low, high, weight = _rows_data(list(rows), x, w, wdot)
    table = ca.horzcat(low, high, weight, jac) if rows else ca.SX(0, 3 + len(columns))
    constants = tuple(a for a in all_aux(list(rows), [], []) if a.kind == "constant")
    return ca.Function("row_report", [layout.z], [ca.densify(expand_aux(ca.densify(table), constants))])


def _objective(var_weight: ca.SX, e_jac: ca.SX, b_eq: ca.SX, w_eq: ca.SX, mu: float) -> tuple[ca.SX, ca.SX]:
    """The velocity block of H and of g (the slacks add diag(W_ineq + mu) to H and nothing to g):

    H_v = mu W_var + J_eq^T (W_eq + mu) J_eq,   g_v = -J_eq^T (W_eq + mu) b_eq.
    """
    weighted = ca.diag(w_eq + mu) @ e_jac
    return e_jac.T @ weighted + ca.diag(mu * var_weight), -(weighted.T @ b_eq)


def all_aux(rows, monitors, outputs) -> tuple[Aux, ...]:
    """Every auxiliary node the rows, monitors and outputs use, in creation order."""
    groups = [r.model.aux for r in rows] + [r.meas.aux for r in rows] + [r.weight.aux for r in rows]
    groups += [p.aux for r in rows for c in (r.controller_lower, r.controller_upper) for p in c.params.values()]
    groups += [m.expr.aux for m in monitors] + [o.aux for o in outputs]
    return merge_aux(*groups)


def _simple_bounds(spec: Spec, columns: list[str], active: frozenset[str]) -> tuple[ca.SX, ca.SX]:
    """Bounds on each decision variable's velocity: the intersection of the active box constraints
    and, for robot joints, of their limits (see ``etasl.spec.JointLimit``); built as vectors (see
    ``_rows_data``)."""
    if not columns:
        return ca.SX(0, 1), ca.SX(0, 1)
    lower, upper = np.full(len(columns), -np.inf), np.full(len(columns), np.inf)
    position = {name: i for i, name in enumerate(columns)}
    for box in spec.boxes:
        if box.group in active and box.var_name in position:
            i = position[box.var_name]
            lower[i], upper[i] = max(lower[i], box.lower), min(upper[i], box.upper)
    low, high = ca.SX(lower), ca.SX(upper)
    limited = [(position[name], limit) for name, limit in spec.joint_limits.items() if name in position]
    for side, bounds, combine in (("lower", low, ca.fmax), ("upper", high, ca.fmin)):
        # per joint: velocity -v (+v) where the position is unlimited on this side, else
        # K (limit - q), clamped to ±v where v is finite
        sign = -1.0 if side == "lower" else 1.0
        constant = [(i, sign * l.velocity) for i, l in limited if not math.isfinite(getattr(l, side))]
        clamped = [(i, l) for i, l in limited if math.isfinite(getattr(l, side)) and math.isfinite(l.velocity)]
        free = [(i, l) for i, l in limited if math.isfinite(getattr(l, side)) and not math.isfinite(l.velocity)]
        if constant:
            index = [i for i, _ in constant]
            bounds[index] = combine(bounds[index], ca.DM([v for _, v in constant]))
        for group, clamp in ((clamped, True), (free, False)):
            if not group:
                continue
            index = [i for i, _ in group]
            q = ca.vertcat(*(spec.variables[columns[i]].symbol for i in index))
            value = ca.DM([l.K for _, l in group]) * (ca.DM([getattr(l, side) for _, l in group]) - q)
            if clamp:
                v = ca.DM([l.velocity for _, l in group])
                value = ca.fmin(v, ca.fmax(-v, value))
            bounds[index] = combine(bounds[index], value)
    return low, high
