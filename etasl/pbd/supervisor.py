"""The trajectory supervisor of the seed's section 5: it watches the executed part of a demonstrated
trajectory, tells the task how consistent it is with the model, and for demonstrations in groups
(a TrajectoryMixture) follows the group nearest the executed part.

:func:`supervise` declares it in a spec: a provider (``Spec.providers``, the core's per-tick plug-in
hook), so every controller that runs the spec (``etasl simulate``, a statechart, a service context)
runs a Supervisor of its own. ``Supervisor`` itself is also a ``before_tick`` hook of etasl.sim.simulate.

Each tick it records the robot's position p (the ``executed`` expression, or ``observe(controller)``)
and the trajectory's progress s (its progress variable);
every ``period`` seconds it resamples the executed part at the model's knots s_0 .. s_K <= s (linear
interpolation in s), and for each component k computes, under the component's prior predictive
(x ~ N(0, I)),

    r = p - b_k(s),   S = H_k(s) H_k(s)^T + Sigma_k(s) + noise I,
    NIS_k = r^T S^-1 r,   log p_k = -(NIS_k + log det(2 pi S)) / 2,

selects the component with the largest log w_k + log p_k (its posterior probability given the
executed part), and writes NIS / chi2_{(K+1) dof}(probability) of the selected one into the
trajectory's consistency input: 1 at the bound, so that ``Monitor{ expr = traj.consistency, upper = 1,
actionname = "event", argument = "e_inconsistent" }`` fires when the executed motion leaves the
demonstrated population. A statechart then stops, or asks for a new demonstration.

On a switch of component it sets the selection inputs, the duration input (the component's mean
demonstrated duration) and the posterior of the shape given the executed part (update_posterior: the
trajectory jumps to the new group's most likely shape through the executed part; the robot's
tracking constraint catches up). ``update_shape=True`` does the last every period, as estimating_hook.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike
from scipy import linalg

from ..errors import SpecError
from ..expr import Double, Expr, Vector
from ..expr.evaluate import expand_aux
from ..expr.types import type_name
from ..inputs import MAX_LIMIT, InputLimit
from .estimation import noise_covariance
from .mixture import TrajectoryMixture
from .ppca import Gaussian, chi2_quantile, condition
from .task import DemonstratedTrajectory, update_posterior

MIN_KNOTS = 2  # the executed part is judged from two knots on


@dataclass(frozen=True)
class Verdict:
    """What one update found: the selected component, the consistency of the executed part under it
    (NIS over its bound), the log-likelihood of the executed part under each component."""

    time: float
    component: int
    consistency: float
    log_likelihoods: tuple[float, ...]
    knots: int
    switched: bool


class Supervisor:
    """A ``before_tick`` hook that supervises one DemonstratedTrajectory (see the module)."""

    def __init__(self, trajectory: DemonstratedTrajectory, observe: Callable[[object], ArrayLike],
                 period: float = 0.1, probability: float = 0.99, noise: float = 0.0, update_shape: bool = False):
        if trajectory.progress_name is None:
            raise SpecError(f"Supervisor '{trajectory.name}': needs the trajectory's progress variable "
                            "(declared without a progress expression)")
        if not (np.isfinite(period) and period > 0) or not 0 < probability < 1:
            raise SpecError(f"Supervisor: period = {period} must be > 0 and probability = {probability} in (0, 1)")
        if not (np.isfinite(noise) and noise >= 0):
            raise SpecError(f"Supervisor: noise = {noise} must be a variance >= 0")
        self.trajectory, self.observe, self.period = trajectory, observe, float(period)
        self.probability, self.noise, self.update_shape = float(probability), float(noise), update_shape
        self.component = trajectory.component
        model = trajectory.components[0]  # the bounds now, not in a tick: scipy.stats takes 0.3 s to import
        self.bounds = [chi2_quantile(self.probability, k * model.dof) for k in range(1, model.n_points + 1)]
        self.next_time: float | None = None
        self.progress: list[float] = []
        self.positions: list[np.ndarray] = []
        self.verdicts: list[Verdict] = []
        self.warnings: list[str] = []

    # --- the hook -------------------------------------------------------------------------------
    def __call__(self, controller) -> None:
        s = float(controller.value_of(self.trajectory.progress_name))
        p = np.asarray(self.observe(controller), dtype=float).reshape(-1)
        if p.size != self.trajectory.components[0].dof or not np.all(np.isfinite(p)):
            raise SpecError(f"Supervisor '{self.trajectory.name}': observe gave {p.size} values; the model has "
                            f"{self.trajectory.components[0].dof} dof (finite)")
        if not self.progress or s > self.progress[-1]:  # the executed part advances with the progress
            self.progress.append(s)
            self.positions.append(p)
        if self.next_time is None:
            self.next_time = controller.time + self.period
        if controller.time + 1e-12 >= self.next_time:
            self.next_time += self.period
            self.update(controller)

    # --- one update -----------------------------------------------------------------------------
    def executed(self) -> tuple[np.ndarray, np.ndarray]:
        """The knots s_k <= the progress reached and the executed positions there (K x dof)."""
        knots = self.trajectory.components[0].knots
        s, p = np.array(self.progress), np.array(self.positions)
        reached = knots[knots <= s[-1] + 1e-12] if s.size else knots[:0]
        return reached, np.column_stack([np.interp(reached, s, p[:, d]) for d in range(p.shape[1])])

    def update(self, controller) -> Verdict | None:
        s, p = self.executed()
        if s.size < MIN_KNOTS:
            return None
        scores = [self._score(component, s, p) for component in self.trajectory.components]
        weights = self.trajectory.model.weights if isinstance(self.trajectory.model, TrajectoryMixture) else [1.0]
        best = int(np.argmax([np.log(w) + ll for w, (ll, _, _) in zip(weights, scores)]))
        switched = best != self.component
        if switched:
            self._select(controller, best)
        if switched or self.update_shape:
            self._update_shape(controller, scores[best][2], switched)
        consistency = float(np.clip(scores[best][1], 0.0, MAX_LIMIT))
        controller.set_input(self.trajectory.consistency_input, consistency,
                             limits={"*": InputLimit(MAX_LIMIT, MAX_LIMIT)})
        verdict = Verdict(controller.time, best, consistency, tuple(ll for ll, _, _ in scores), s.size, switched)
        self.verdicts.append(verdict)
        return verdict

    def _score(self, model, s: np.ndarray, p: np.ndarray) -> tuple[float, float, Gaussian]:
        """(log-likelihood, NIS / bound, the posterior of its shape parameters) of the executed part.
        The posterior is of the trajectory's shape variables (a component with fewer modes: the
        others keep their prior N(0, 1))."""
        b, h = model.mean_and_modes(s)
        rows, residual = h.reshape(-1, model.n_modes), (p - b).reshape(-1)
        r = noise_covariance(model, s, self.noise)
        factor = linalg.cholesky(rows @ rows.T + r, lower=True)
        whitened = linalg.solve_triangular(factor, residual, lower=True)
        nis = float(whitened @ whitened)
        ll = -0.5 * (nis + residual.size * np.log(2 * np.pi)) - float(np.sum(np.log(np.diag(factor))))
        q = self.trajectory.model.n_modes
        posterior = condition(rows, residual, r, Gaussian(np.zeros(model.n_modes), np.eye(model.n_modes)))
        mean, cov = np.zeros(q), np.eye(q)
        mean[:model.n_modes], cov[:model.n_modes, :model.n_modes] = posterior.mean, posterior.covariance
        return ll, nis / self.bounds[s.size - 1], Gaussian(mean, cov)

    def _update_shape(self, controller, posterior: Gaussian, switched: bool) -> None:
        """The shape given the executed part; one the task cannot take (a std near 0) is skipped and
        kept in ``warnings``: a running task goes on with its shape, the consistency still counts."""
        try:
            update_posterior(controller, self.trajectory, posterior, set_state=switched, set_duration=False)
        except SpecError as error:
            self.warnings.append(f"t = {controller.time:.3f} s: {error}")

    def _select(self, controller, component: int) -> None:
        t = self.trajectory
        for k, name in enumerate(t.selection_inputs):
            controller.set_input(name, 1.0 if k == component else 0.0)
        duration = t.components[component].duration
        if t.duration_input is not None and duration is not None:
            controller.set_input(t.duration_input, float(duration))
        self.component = component


# --- in a spec: a provider ----------------------------------------------------------------------


def supervise(ctx: Any, trajectory: DemonstratedTrajectory, executed: Vector | Sequence[Double],
              period: float = 0.1, probability: float = 0.99) -> "Supervision":
    """Supervises ``trajectory`` in every run of the spec ``ctx``: ``executed`` is the robot's
    position in the model's space (e.g. the end effector's origin), compared with the model."""
    where = f"TrajectorySupervisor '{trajectory.name}'"
    parts = _parts(executed, where)
    if len(parts) != trajectory.components[0].dof:
        raise SpecError(f"{where}: executed has {len(parts)} value(s); the model has "
                        f"{trajectory.components[0].dof} dof")
    ctx._check_variables_known(*((part, f"{where}: executed") for part in parts))
    Supervisor(trajectory, lambda c: (), period, probability)  # checks the options now, at the spec
    return ctx.add_provider(Supervision(trajectory, tuple(parts), float(period), float(probability)))


def _parts(executed: Any, where: str) -> list[Double]:
    if isinstance(executed, Vector):
        return [executed.x(), executed.y(), executed.z()]
    if isinstance(executed, Expr) or not isinstance(executed, (list, tuple)):
        raise SpecError(f"{where}: executed must be a Vector or a list of scalar expressions, got "
                        f"{type_name(executed)}")
    if not all(isinstance(e, Double) for e in executed):
        raise SpecError(f"{where}: executed must be a list of scalar expressions")
    return list(executed)


class Supervision:
    """A spec's provider (``update(controller)`` before each evaluation): one Supervisor per
    controller that runs the spec, so two runs of one spec keep apart what they executed."""

    def __init__(self, trajectory: DemonstratedTrajectory, executed: tuple[Double, ...], period: float,
                 probability: float):
        self.trajectory, self.executed = trajectory, executed
        self.period, self.probability = period, probability
        self._runs: weakref.WeakKeyDictionary[Any, Supervisor] = weakref.WeakKeyDictionary()

    def update(self, controller: Any) -> None:
        supervisor = self._runs.get(controller)
        if supervisor is None:
            observe = ExecutedPosition(self.executed, controller.layout, self.trajectory.name)
            supervisor = self._runs[controller] = Supervisor(self.trajectory, observe, self.period, self.probability)
        supervisor(controller)

    def supervisor_of(self, controller: Any) -> Supervisor | None:
        """The Supervisor of a run (None before its first tick)."""
        return self._runs.get(controller)

    def __repr__(self) -> str:
        return f"Supervision({self.trajectory.name})"


class ExecutedPosition:
    """The executed position, compiled once over the controller's state z (one CasADi call a tick)."""

    def __init__(self, parts: tuple[Double, ...], layout: Any, name: str):
        sx = ca.vertcat(*(expand_aux(p.sx, tuple(a for a in p.aux if a.kind == "constant")) for p in parts))
        unknown = sorted({s.name() for s in ca.symvar(sx)} - set(layout.index))
        if unknown:
            raise SpecError(f"TrajectorySupervisor '{name}': executed depends on {unknown[0]!r}, which the running "
                            "task does not hold (an initial_value?); use robot and feature variables, time, inputs")
        self.function = ca.Function("executed", [layout.z], [ca.densify(sx)])

    def __call__(self, controller: Any) -> np.ndarray:
        return np.array(self.function(controller.z), dtype=float).reshape(-1)
