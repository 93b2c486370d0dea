"""Estimating the shape parameters x (and the timing) of a trajectory from its executed part.

Geometry with known progress. Executed positions p_k at progress s_k are, in the continuous model,
p_k = b(s_k) + H(s_k) x + eps_k, the eps_k jointly N(0, Sigma(s) + r I) with Sigma(s) the model's residual
at those progress values (noise.py: per time step, correlated in progress; r: extra measurement noise);
with the prior x ~ N(m0, P0) this is linear and Gaussian, and the posterior of x is exact
(:func:`condition_on_path`, the conditioning of ppca.condition on the rows H(s_k)).

Geometry and timing: the extended state (x, T). With s = (t - t0) / T (start time t0 known, the
duration T not), the observation is nonlinear in T. An iterated extended Kalman filter's measurement
update is the Gauss-Newton minimization of the negative log posterior

    J(x, T) = |x - m0|^2_{P0^-1} + (T - T0)^2 / sigma_T^2 + |p - b(s) - H(s) x|^2_{R^-1},

with the prediction's Jacobian  d/dx = H(s_k),  d/dT = -(t_k - t0) / T^2 (b'(s_k) + H'(s_k) x);
:func:`estimate_extended_state` iterates it (with step halving) to convergence and returns the
Gauss-Newton covariance (J^T J)^-1 at the solution; R = Sigma(s0) + r I is the residual covariance at the
progress s0 = (t_k - t0) / T0 of the prior duration (fixed during the iterations). The duration prior
N(T0, sigma_T^2) is the mean and standard deviation of the demonstrated durations (sigma_T at least 1 %
of T0).

Observation density: the model's residual belongs to N points over the whole progress range. The executed samples are therefore resampled (linear interpolation in time) at one sample per
grid spacing T0 / (N - 1) of the prior duration, so a partly executed trajectory carries as many
observations as the discretized model has points over that part; denser samples would count the same
noise many times.

Consistency: the NIS of the observations (at the estimated timing) under the prior predictive
N(b + H m0, H P0 H^T + R) and its chi-square threshold (ppca.consistency); ``ShapeEstimate.
normalized_consistency`` is NIS over the threshold, 1 at the bound (the supervisor's monitor value).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike
from scipy import linalg

from ..errors import SpecError
from .ppca import Consistency, Gaussian, condition, consistency
from .trajectory import TrajectoryModel

MIN_DURATION_STD = 0.01  # relative to the mean duration


@dataclass(frozen=True)
class DurationPrior:
    """N(mean, std^2) on the duration T of the trajectory, in seconds."""

    mean: float
    std: float

    @classmethod
    def from_model(cls, model: TrajectoryModel) -> "DurationPrior":
        if model.duration is None:
            raise SpecError("the trajectory model has no demonstrated durations; give a DurationPrior")
        return cls(model.duration, max(model.duration_std or 0.0, MIN_DURATION_STD * model.duration))


@dataclass(frozen=True)
class ShapeEstimate:
    """The posterior of the shape parameters, and of the duration when it was estimated."""

    shape: Gaussian
    duration: float | None
    duration_std: float | None
    covariance: np.ndarray  # of (x) or (x, T)
    consistency: Consistency
    iterations: int
    n_observations: int

    @property
    def normalized_consistency(self) -> float:
        """NIS / its chi-square threshold: 1 at the bound, above 1 inconsistent."""
        return self.consistency.nis / self.consistency.threshold

    def progress(self, time: float, start_time: float = 0.0) -> float:
        """The progress s = (time - start) / T at a time, with the estimated duration (clamped to [0, 1])."""
        if self.duration is None:
            raise SpecError("this estimate has no duration")
        return float(np.clip((time - start_time) / self.duration, 0.0, 1.0))


def condition_on_path(model: TrajectoryModel, s: ArrayLike, positions, noise: float = 0.0,
                      prior: Gaussian | None = None, probability: float = 0.99) -> ShapeEstimate:
    """The exact posterior of x given positions (K x dof) at known progress values s (K,)."""
    s, positions = _checked_path(model, s, positions, increasing=False)
    covariance = noise_covariance(model, s, noise)
    prior = prior or model.ppca.prior()
    b, h = model.mean_and_modes(s)
    rows, residual = h.reshape(-1, model.n_modes), (positions - b).reshape(-1)
    posterior = condition(rows, residual, covariance, prior)
    check = consistency(rows, residual, covariance, prior, probability)
    return ShapeEstimate(posterior, None, None, posterior.covariance, check, 1, s.size)


def estimate_extended_state(model: TrajectoryModel, times: ArrayLike, positions, start_time: float = 0.0,
                            noise: float = 0.0, prior: Gaussian | None = None,
                            duration_prior: DurationPrior | None = None, probability: float = 0.99,
                            max_iterations: int = 50, tolerance: float = 1e-10) -> ShapeEstimate:
    """The MAP of (x, T) given positions (K x dof) at times (K,) of a trajectory started at start_time."""
    duration_prior = duration_prior or DurationPrior.from_model(model)
    if not (duration_prior.mean > 0 and duration_prior.std > 0):
        raise SpecError(f"duration prior: mean = {duration_prior.mean} and std = {duration_prior.std} must be > 0")
    t, p = resample_executed(model, times, positions, start_time, duration_prior.mean)
    noise_cov = noise_covariance(model, np.clip((t - start_time) / duration_prior.mean, 0.0, 1.0), noise)
    prior = prior or model.ppca.prior()
    problem = _TimingProblem(model, t - start_time, p, noise_cov, prior, duration_prior)
    z, iterations = problem.solve(max_iterations, tolerance)
    covariance = problem.covariance(z)
    q = model.n_modes
    b, h = model.mean_and_modes(problem.progress(z[q]))
    check = consistency(h.reshape(-1, q), (p - b).reshape(-1), noise_cov, prior, probability)
    shape = Gaussian(z[:q], covariance[:q, :q])
    return ShapeEstimate(shape, float(z[q]), float(np.sqrt(covariance[q, q])), covariance, check, iterations, t.size)


def resample_executed(model: TrajectoryModel, times: ArrayLike, positions, start_time: float,
                      duration: float) -> tuple[np.ndarray, np.ndarray]:
    """The executed samples after start_time, interpolated at one sample per duration / (N - 1) seconds."""
    t, p = _checked_path(model, times, positions, what="times")
    keep = t >= start_time
    t, p = t[keep], p[keep]
    if t.size == 0:
        raise SpecError("no executed sample at or after the start time")
    spacing = duration / (model.n_points - 1)
    grid = start_time + spacing * np.arange(int(np.floor((t[-1] - start_time) / spacing + 1e-9)) + 1)
    grid = grid[grid >= t[0]]
    if grid.size == 0:
        return t[-1:], p[-1:]
    return grid, np.column_stack([np.interp(grid, t, p[:, d]) for d in range(model.dof)])


@dataclass
class _TimingProblem:
    """The Gauss-Newton problem of the extended state z = (x, T); residuals are whitened."""

    model: TrajectoryModel
    elapsed: np.ndarray
    positions: np.ndarray
    noise: np.ndarray  # R, sample-major
    prior: Gaussian
    duration_prior: DurationPrior
    whitening: np.ndarray = field(init=False)
    noise_factor: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        information = linalg.inv(self.prior.covariance)
        self.whitening = linalg.cholesky(0.5 * (information + information.T), lower=False)  # A^T A = P0^-1
        self.noise_factor = linalg.cholesky(0.5 * (self.noise + self.noise.T), lower=True)  # L L^T = R

    def _whiten(self, values: np.ndarray) -> np.ndarray:
        return linalg.solve_triangular(self.noise_factor, values, lower=True)

    def progress(self, duration: float) -> np.ndarray:
        return np.clip(self.elapsed / duration, 0.0, 1.0)

    def residuals(self, z: np.ndarray) -> np.ndarray:
        q, T = self.model.n_modes, z[-1]
        x = z[:q]
        predicted = self.model.position(self.progress(T), x)
        measured = self._whiten((self.positions - predicted).reshape(-1))
        return np.concatenate([self.whitening @ (x - self.prior.mean),
                               [(T - self.duration_prior.mean) / self.duration_prior.std], measured])

    def jacobian(self, z: np.ndarray) -> np.ndarray:
        q, T = self.model.n_modes, z[-1]
        s = self.progress(T)
        _, h = self.model.mean_and_modes(s)
        ds_dT = np.where((self.elapsed / T > 0) & (self.elapsed / T < 1), -self.elapsed / T**2, 0.0)
        dp_dT = self.model.velocity(s, z[:q]) * ds_dT[:, None]
        k = s.size * self.model.dof
        rows = np.zeros((q + 1 + k, q + 1))
        rows[:q, :q] = self.whitening
        rows[q, q] = 1.0 / self.duration_prior.std
        rows[q + 1:, :q] = -self._whiten(h.reshape(k, q))
        rows[q + 1:, q] = -self._whiten(dp_dT.reshape(k))
        return rows

    def solve(self, max_iterations: int, tolerance: float) -> tuple[np.ndarray, int]:
        z = np.concatenate([self.prior.mean, [self.duration_prior.mean]])
        cost = float(np.sum(self.residuals(z) ** 2))
        for iteration in range(1, max_iterations + 1):
            step = np.linalg.lstsq(self.jacobian(z), -self.residuals(z), rcond=None)[0]
            z, cost, taken = self._line_search(z, step, cost)
            if not taken or np.linalg.norm(step) <= tolerance * (1.0 + np.linalg.norm(z)):
                return z, iteration
        return z, max_iterations

    def _line_search(self, z: np.ndarray, step: np.ndarray, cost: float) -> tuple[np.ndarray, float, bool]:
        length = 1.0
        for _ in range(30):
            candidate = z + length * step
            if candidate[-1] > 0:
                new_cost = float(np.sum(self.residuals(candidate) ** 2))
                if new_cost <= cost:
                    return candidate, new_cost, True
            length *= 0.5
        return z, cost, False

    def covariance(self, z: np.ndarray) -> np.ndarray:
        j = self.jacobian(z)
        information = j.T @ j
        return linalg.inv(0.5 * (information + information.T))


class OnlineShapeEstimator:
    """Collects the executed samples of one trajectory and estimates its extended state on request.

    ``timing=True`` estimates (x, T) (:func:`estimate_extended_state`); ``timing=False`` takes the
    progress s = (t - start_time) / duration as known and conditions the geometry only.
    """

    def __init__(self, model: TrajectoryModel, start_time: float = 0.0, noise: float = 0.0, timing: bool = True,
                 duration: float | None = None, prior: Gaussian | None = None):
        self.model, self.start_time, self.noise, self.timing = model, float(start_time), float(noise), timing
        if duration is None:
            self.duration_prior = DurationPrior.from_model(model)
        else:
            std = max(model.duration_std or 0.0, MIN_DURATION_STD * float(duration))
            self.duration_prior = DurationPrior(float(duration), std)
        self.prior = prior
        self.times: list[float] = []
        self.positions: list[np.ndarray] = []

    def observe(self, time: float, position: ArrayLike) -> None:
        position = np.asarray(position, dtype=float).reshape(-1)
        if position.size != self.model.dof or not np.all(np.isfinite(position)) or not np.isfinite(time):
            raise SpecError(f"OnlineShapeEstimator.observe: need a finite time and {self.model.dof} finite numbers")
        if self.times and time <= self.times[-1]:
            return  # a repeated tick: keep the first sample of each time
        self.times.append(float(time))
        self.positions.append(position)

    @property
    def n_samples(self) -> int:
        return len(self.times)

    def estimate(self) -> ShapeEstimate:
        if not self.times:
            raise SpecError("OnlineShapeEstimator: nothing observed yet")
        times, positions = np.array(self.times), np.array(self.positions)
        if self.timing:
            return estimate_extended_state(self.model, times, positions, self.start_time, self.noise, self.prior,
                                           self.duration_prior)
        t, p = resample_executed(self.model, times, positions, self.start_time, self.duration_prior.mean)
        s = (t - self.start_time) / self.duration_prior.mean
        return condition_on_path(self.model, s, p, self.noise, self.prior)


def _checked_path(model: TrajectoryModel, s, positions, what: str = "s",
                  increasing: bool = True) -> tuple[np.ndarray, np.ndarray]:
    s = np.asarray(s, dtype=float).reshape(-1)
    p = np.asarray(positions, dtype=float)
    if p.ndim == 1 and model.dof == 1:
        p = p[:, None]
    if p.shape != (s.size, model.dof):
        raise SpecError(f"executed path: {s.size} values of {what} need {s.size} x {model.dof} positions, "
                        f"got {p.shape}")
    if s.size == 0 or not (np.all(np.isfinite(s)) and np.all(np.isfinite(p))):
        raise SpecError("executed path: needs at least one sample, and no NaN or infinite values")
    if increasing and np.any(np.diff(s) <= 0):
        raise SpecError(f"executed path: {what} must be strictly increasing")
    return s, p


def noise_covariance(model: TrajectoryModel, s: np.ndarray, noise: float = 0.0) -> np.ndarray:
    """R = Sigma(s) + noise I: the residual of samples of every dof at progress values s, sample-major."""
    if not (np.isfinite(noise) and noise >= 0):
        raise SpecError(f"measurement noise = {noise} must be a finite variance >= 0")
    covariance = model.ppca.noise.covariance_at(s)
    return covariance + float(noise) * np.eye(covariance.shape[0])
