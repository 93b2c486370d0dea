"""A demonstrated trajectory in a task specification: shape and progress as feature variables.

:func:`demonstrated_trajectory` declares, for a trajectory model p(s, x) = b(s) + H(s) x,

* feature variables ``<name>:x1 .. <name>:xq`` (the shape parameters), initial value the prior mean
  m, variable weight diag(P^-1) (so the regularization, and the feature initialization, measure a
  change of shape in the metric of the prior);
* soft constraints ``<name>:prior_i`` on the whitened deviation  r = A (x - m),  A^T A = P^-1
  (A upper triangular, the Cholesky factor of the prior information), weight ``weight``, control
  constant ``K``. At an equilibrium under other constraints g(x) >= 0 the shape is the most likely one,
  argmin (x - m)^T P^-1 (x - m) subject to g(x) >= 0. This is the impedance of the trajectory: a
  force from another constraint moves it cheaply along the population's directions of variation
  (large prior variance) and not at all in the directions the demonstrations never varied in;
* the progress: a feature variable ``<name>:s`` (initial 0) with a soft constraint on
  s - clamp((time - start_time) / T, 0, 1), control constant ``progress_K``, weight ``progress_weight``
  (so it advances at 1/T, may fall behind when other constraints hold the robot back, and catches up
  at the rate progress_K), or a given progress expression (then no variable, no duration);
* input channels for m (``<name>:prior_mean_j``), A (``<name>:whitening_i_j``, i <= j) and T
  (``<name>:duration``), so that :func:`update_posterior` can replace the prior by a posterior while the
  controller runs;
* an input channel ``<name>:consistency`` (0 until written): the consistency of the executed part with
  the model, NIS over its 99 % chi-square bound, which the Supervisor (supervisor.py) writes; so
  ``Monitor{ expr = traj.consistency, upper = 1, actionname = "event", argument = "e_inconsistent" }``
  raises an event when the executed motion leaves the demonstrated population;
* for a TrajectoryMixture (mixture.py), input channels ``<name>:component_k``, one of them 1 (the
  ``component`` argument, default the heaviest), and p(s, x) = sum_k c_k p_k(s, x): the Supervisor
  switches to the component nearest the executed part.

It returns a :class:`DemonstratedTrajectory` whose ``position`` is p(s, x) for use in constraints,
e.g. ``ctx.constraint(name="follow", expr=origin(ee) - traj.position)``; ``traj.at(s_k)`` gives the
trajectory at other progress values (e.g. to keep points of the trajectory away from an obstacle).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from numpy.typing import ArrayLike
from scipy import linalg

from ..context import Context
from ..errors import SpecError
from ..expr import Double, Vector, constant, minimum, maximum
from ..expr.types import as_double
from ..inputs import MAX_LIMIT, InputLimit
from .estimation import OnlineShapeEstimator, ShapeEstimate
from .mixture import TrajectoryMixture
from .ppca import Gaussian
from .trajectory import TrajectoryModel


@dataclass(frozen=True)
class DemonstratedTrajectory:
    """The expressions and names :func:`demonstrated_trajectory` declared."""

    name: str
    model: TrajectoryModel | TrajectoryMixture
    shape: tuple[Double, ...]
    shape_names: tuple[str, ...]
    progress: Double
    progress_name: str | None
    position: Vector | list[Double]
    prior_mean_inputs: tuple[str, ...]
    whitening_inputs: dict[tuple[int, int], str]
    duration_input: str | None
    start_time: float
    consistency: Double = Double(0.0)
    consistency_input: str = ""
    selection: tuple[Double, ...] = ()
    selection_inputs: tuple[str, ...] = ()
    component: int = 0  # the component selected when declared

    @property
    def components(self) -> tuple[TrajectoryModel, ...]:
        return self.model.components if isinstance(self.model, TrajectoryMixture) else (self.model,)

    def at(self, s) -> Vector | list[Double]:
        """p(s, x) at another progress value or expression (the same shape parameters)."""
        return _position(self.components, s, self.shape, self.selection)

    def mean(self, s, component: int | None = None) -> Vector | list[Double]:
        """b(s): the mean trajectory (of the selected component, or of ``component``) at a progress
        value or expression."""
        if component is None:
            return _position(self.components, s, None, self.selection)
        if isinstance(component, bool) or not 0 <= component < len(self.components):
            raise SpecError(f"DemonstratedTrajectory '{self.name}': component = {component!r}; valid: 0 .. "
                            f"{len(self.components) - 1}")
        return self.components[component].expression(s, None)

    def points(self, count: int) -> list[tuple[float, Vector | list[Double]]]:
        """(s_k, p(s_k, x)) at ``count`` evenly spaced progress values in [0, 1]."""
        if count < 1:
            raise SpecError(f"points: count = {count} must be >= 1")
        return [(float(s), self.at(float(s))) for s in np.linspace(0.0, 1.0, count)]

    def shape_values(self, controller) -> np.ndarray:
        """The current shape parameters in a running controller."""
        return np.array([controller.value_of(n) for n in self.shape_names])


def demonstrated_trajectory(ctx: Context, name: str, model: TrajectoryModel | TrajectoryMixture, progress=None,
                            duration: float | None = None, prior: Gaussian | None = None, weight: float = 1.0,
                            K: float = 2.0, progress_weight: float = 0.1, progress_K: float = 1.0,
                            start_time: float = 0.0, component: int | None = None) -> DemonstratedTrajectory:
    """Declares the shape (and progress) feature variables and the prior constraints; returns p(s, x)."""
    if not isinstance(model, (TrajectoryModel, TrajectoryMixture)):
        raise SpecError(f"demonstrated_trajectory '{name}': model must be a TrajectoryModel or a TrajectoryMixture")
    q = model.n_modes
    prior = prior or Gaussian(np.zeros(q), np.eye(q))
    mean, whitening = _mean_and_whitening(prior, q, name)
    mean_inputs, whitening_inputs, mean_expr, a = _prior_inputs(ctx, name, mean, whitening)
    shape, shape_names = _shape_variables(ctx, name, mean, a)
    for i in range(q):
        row = sum((a[i][j] * (shape[j] - mean_expr[j]) for j in range(i, q)), Double(0.0))
        ctx.constraint(name=f"{name}:prior_{i + 1}", expr=row, K=K, weight=weight, priority=2)
    chosen, selection, selection_inputs = _selection(ctx, name, model, component)
    components = model.components if isinstance(model, TrajectoryMixture) else (model,)
    s, s_name, duration_input = _progress(ctx, name, components[chosen], progress, duration, progress_weight,
                                          progress_K, start_time)
    consistency_input = f"{name}:consistency"
    consistency = ctx.create_input_channel_scalar(consistency_input, 0.0)
    position = _position(components, s, shape, selection)
    return DemonstratedTrajectory(name, model, tuple(shape), tuple(shape_names), s, s_name, position,
                                  tuple(mean_inputs), whitening_inputs, duration_input, float(start_time),
                                  consistency, consistency_input, selection, selection_inputs, chosen)


def declared_trajectory(ctx: Context, name: str, model: TrajectoryModel | TrajectoryMixture, component: int = 0,
                        start_time: float = 0.0) -> DemonstratedTrajectory:
    """The trajectory :func:`demonstrated_trajectory` declared in ``ctx`` with a progress variable,
    found again by its names (a spec document read back holds its variables and inputs, not the
    Python object); a SpecError names what the context lacks."""
    q = model.n_modes
    shape_names = tuple(f"{name}:x{j + 1}" for j in range(q))
    mean_inputs = tuple(f"{name}:prior_mean_{j + 1}" for j in range(q))
    whitening = {(i, j): f"{name}:whitening_{i + 1}_{j + 1}" for i in range(q) for j in range(i, q)}
    n = model.n_components if isinstance(model, TrajectoryMixture) else 0
    selection_inputs = tuple(f"{name}:component_{k + 1}" for k in range(n))
    inputs = (*mean_inputs, *whitening.values(), f"{name}:duration", f"{name}:consistency", *selection_inputs)
    missing = [v for v in (*shape_names, f"{name}:s") if v not in ctx.variables] + [i for i in inputs
                                                                                   if i not in ctx.inputs]
    if missing:
        raise SpecError(f"DemonstratedTrajectory '{name}': the context has no {missing[0]!r} (declared by "
                        "demonstrated_trajectory with this model and a duration)")
    shape = tuple(ctx.variables[v].expr for v in shape_names)
    s = ctx.variables[f"{name}:s"].expr
    selection = tuple(as_double(ctx.inputs[i].expr, i) for i in selection_inputs)
    consistency = as_double(ctx.inputs[f"{name}:consistency"].expr, "consistency")
    components = model.components if isinstance(model, TrajectoryMixture) else (model,)
    return DemonstratedTrajectory(name, model, shape, shape_names, s, f"{name}:s",
                                  _position(components, s, shape, selection), mean_inputs, whitening,
                                  f"{name}:duration", float(start_time), consistency, f"{name}:consistency",
                                  selection, selection_inputs, component)


def _selection(ctx: Context, name: str, model, component: int | None) -> tuple[int, tuple, tuple]:
    """The initial component and, for a mixture, its selection input channels (one-hot)."""
    if not isinstance(model, TrajectoryMixture):
        if component not in (None, 0):
            raise SpecError(f"demonstrated_trajectory '{name}': component = {component!r}; one model has component 0")
        return 0, (), ()
    chosen = int(np.argmax(model.weights)) if component is None else component
    if isinstance(chosen, bool) or not 0 <= chosen < model.n_components:
        raise SpecError(f"demonstrated_trajectory '{name}': component = {component!r}; valid: 0 .. "
                        f"{model.n_components - 1}")
    inputs = tuple(f"{name}:component_{k + 1}" for k in range(model.n_components))
    selection = tuple(ctx.create_input_channel_scalar(n, 1.0 if k == chosen else 0.0) for k, n in enumerate(inputs))
    return chosen, selection, inputs


def _position(components, s, shape, selection) -> Vector | list[Double]:
    """p(s, x) of one model, or sum_k c_k p_k(s, x) of a mixture (shape None: the mean b(s))."""
    parts = [c.expression(s, None if shape is None else shape[:c.n_modes]) for c in components]
    if not selection:
        return parts[0]
    if isinstance(parts[0], Vector):
        return sum((c * p for c, p in zip(selection[1:], parts[1:])), selection[0] * parts[0])
    return [sum((c * p[d] for c, p in zip(selection[1:], parts[1:])), selection[0] * parts[0][d])
            for d in range(len(parts[0]))]


def _mean_and_whitening(prior: Gaussian, q: int, name: str) -> tuple[np.ndarray, np.ndarray]:
    """m and the upper triangular A with A^T A = P^-1."""
    mean = np.asarray(prior.mean, dtype=float).reshape(-1)
    cov = np.asarray(prior.covariance, dtype=float)
    if mean.shape != (q,) or cov.shape != (q, q) or not (np.all(np.isfinite(mean)) and np.all(np.isfinite(cov))):
        raise SpecError(f"demonstrated_trajectory '{name}': the prior needs {q} finite means and a "
                        f"{q} x {q} covariance")
    try:
        information = linalg.cho_solve(linalg.cho_factor(cov), np.eye(q)) if q else np.zeros((0, 0))
        whitening = linalg.cholesky(0.5 * (information + information.T), lower=False) if q else information
    except linalg.LinAlgError:
        raise SpecError(f"demonstrated_trajectory '{name}': the prior covariance is not positive definite") from None
    return mean, whitening


def _prior_inputs(ctx: Context, name: str, mean: np.ndarray, whitening: np.ndarray):
    q = mean.size
    mean_inputs = [f"{name}:prior_mean_{j + 1}" for j in range(q)]
    mean_expr = [ctx.create_input_channel_scalar(n, float(m)) for n, m in zip(mean_inputs, mean)]
    whitening_inputs: dict[tuple[int, int], str] = {}
    a: list[list[Double | None]] = [[None] * q for _ in range(q)]
    for i in range(q):
        for j in range(i, q):
            whitening_inputs[(i, j)] = f"{name}:whitening_{i + 1}_{j + 1}"
            a[i][j] = ctx.create_input_channel_scalar(whitening_inputs[(i, j)], float(whitening[i, j]))
    return mean_inputs, whitening_inputs, mean_expr, a


def _shape_variables(ctx: Context, name: str, mean: np.ndarray, a) -> tuple[list[Double], list[str]]:
    names = [f"{name}:x{j + 1}" for j in range(mean.size)]
    shape = []
    for j, var_name in enumerate(names):
        precision = sum((a[i][j] * a[i][j] for i in range(j + 1)), Double(0.0))  # (A^T A)_jj = (P^-1)_jj
        shape.append(ctx.variable(var_name, vartype="feature", initial=float(mean[j]), weight=precision))
    return shape, names


def _progress(ctx: Context, name: str, model: TrajectoryModel, progress, duration, weight: float, K: float,
              start_time: float) -> tuple[Double, str | None, str | None]:
    if progress is not None:
        if duration is not None:
            raise SpecError(f"demonstrated_trajectory '{name}': give a progress expression or a duration, not both")
        return as_double(progress, f"demonstrated_trajectory '{name}': progress"), None, None
    duration = model.duration if duration is None else duration
    if duration is None or not (np.isfinite(duration) and duration > 0):
        raise SpecError(f"demonstrated_trajectory '{name}': duration = {duration!r}; give a duration > 0 "
                        "(the model has no demonstrated durations)")
    duration_input = f"{name}:duration"
    T = ctx.create_input_channel_scalar(duration_input, float(duration))
    s_name = f"{name}:s"
    s = ctx.variable(s_name, vartype="feature", initial=0.0)
    nominal = minimum(maximum((ctx.time - constant(float(start_time))) / T, 0.0), 1.0)
    ctx.constraint(name=f"{name}:timing", expr=s - nominal, K=K, weight=weight, priority=2)
    return s, s_name, duration_input


# --- updating a running controller --------------------------------------------------------------


def update_posterior(controller, trajectory: DemonstratedTrajectory, estimate: ShapeEstimate | Gaussian,
                     set_state: bool = True, set_duration: bool = True) -> None:
    """Replaces the prior of the shape parameters by a posterior in a running controller.

    Sets the prior mean and whitening inputs (the soft prior constraints and the variable weights
    follow), the duration input when the estimate has a duration, and, with ``set_state``, the shape
    feature variables themselves to the posterior mean (the trajectory jumps to the new estimate; the
    robot's tracking constraint then catches up). Without it, x moves to the posterior at the rate K of
    the prior constraints.
    """
    posterior = estimate.shape if isinstance(estimate, ShapeEstimate) else estimate
    mean, whitening = _mean_and_whitening(posterior, trajectory.model.n_modes, trajectory.name)
    if not (np.all(np.isfinite(whitening)) and np.abs(whitening).max(initial=0.0) <= MAX_LIMIT):
        raise SpecError(f"DemonstratedTrajectory '{trajectory.name}': the posterior's whitening reaches "
                        f"{np.abs(whitening).max():g} (a standard deviation near 0); the prior is left as it was")
    internal = {"*": InputLimit(MAX_LIMIT, MAX_LIMIT)}  # the library's own channels: 1/std may exceed 1e6
    for input_name, value in zip(trajectory.prior_mean_inputs, mean):
        controller.set_input(input_name, float(value), limits=internal)
    for (i, j), input_name in trajectory.whitening_inputs.items():
        controller.set_input(input_name, float(whitening[i, j]), limits=internal)
    if set_state:
        for var_name, value in zip(trajectory.shape_names, mean):
            controller.set_value(var_name, float(value))
    duration = getattr(estimate, "duration", None)
    if set_duration and duration is not None and trajectory.duration_input is not None:
        controller.set_input(trajectory.duration_input, float(duration))


def estimating_hook(trajectory: DemonstratedTrajectory, estimator: OnlineShapeEstimator,
                    observe: Callable[[object], ArrayLike], period: float,
                    set_state: bool = False) -> "EstimatingHook":
    """An ``on_tick`` callback for etasl.sim.simulate: each tick it observes ``observe(controller)``
    (e.g. a measured position), and every ``period`` seconds it re-estimates and calls
    :func:`update_posterior`. The estimates are kept in the callback's ``estimates`` list."""
    if not (np.isfinite(period) and period > 0):
        raise SpecError(f"estimating_hook: period = {period} must be > 0")
    return EstimatingHook(trajectory, estimator, observe, period, set_state)


class EstimatingHook:
    """See :func:`estimating_hook`; ``estimates`` holds (time, ShapeEstimate) of each re-estimation."""

    def __init__(self, trajectory: DemonstratedTrajectory, estimator: OnlineShapeEstimator,
                 observe: Callable[[object], ArrayLike], period: float, set_state: bool):
        self.trajectory, self.estimator, self.observe = trajectory, estimator, observe
        self.period, self.set_state = period, set_state
        self.next = estimator.start_time + period
        self.estimates: list[tuple[float, ShapeEstimate]] = []

    def __call__(self, controller: Any, result: Any) -> None:
        self.estimator.observe(controller.time, self.observe(controller))
        if controller.time + 1e-12 >= self.next:
            estimate = self.estimator.estimate()
            update_posterior(controller, self.trajectory, estimate, set_state=self.set_state)
            self.estimates.append((controller.time, estimate))
            self.next += self.period
