"""Offline calibration: batch smoothing of an estimator's data on a GTSAM factor graph.

The unknowns are the uncertainty variables u_s at each distinct sample time s (one u for all times
when the process model is "constant": f = 0, processCov = 0) and the uncertainty feature variables
w_k of each data row k. The negative log posterior is the sum of squared whitened residuals

    || L0^-1 (u_0 - u0) ||^2                                    prior N(u0, P0)
  + sum_s || Ld_s^-1 (u_{s+1} - u_s - dt_s f(u_s, q_s, t_s)) ||^2  process, Ld Ld^T = dt_s processCov
  + sum_k || W (h(u_s(k), w_k, q_k, t_k) ⊖ z_k) ||^2 (present rows)   measurements and constraints
  + sum_k || (w_k - w_hint) / sigma_w ||^2                         a vague prior on the features

(h ⊖ z is h - z, for a Frame or Rotation the displacement of the model from the measured pose;
measurement constraints have z = 0 and, without cov, a near-hard standard deviation; sigma_w is
FEATURE_PRIOR_SCALE x max(1, |hint|): the seed's "very large variance" of uncertainty feature
variables, it only keeps the linear systems regular).

Gauss-Newton with a backtracking line search: each iteration evaluates all residuals and Jacobians
with one mapped CasADi call per block of rows (exact derivatives of the expression graphs; native
code from 5,000 rows on), eliminates the features of each row by QR, then solves for the u states
and steps along the solution. A constant u takes the eliminated rows' normal equations in numpy.
With a process model, each data row, process step and the prior is a GTSAM JacobianFactor and the
GaussianFactorGraph is eliminated with the features first and the u_s in time order (GTSAM's C++
nonlinear optimizers are not used: with Python factors they scale quadratically with the number of
factors); the last conditionals of the Bayes net give the marginal covariance of u at the last
sample time, and the covariances along the time steps follow backwards from p(u_s | u_{s+1}):
Sigma_s = R^-1 R^-T + G Sigma_{s+1} G^T with G = -R^-1 S.

Consistency: the minimum of the cost is the sum of the normalized innovations squared of a
sequential filter, chi-square distributed with (rows - parameters + tr(Sigma_0 P0^-1) + p)
degrees of freedom: the trace counts how much of the prior is left, and p = sum lambda / (1 + lambda)
over the directions along which the prior is informative (lambda the prior-whitened data information,
see :func:`.observability.prior_dof`) counts the prior's own residual there; it is inside the
two-sided ``confidence`` interval for a consistent model.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass, field
from typing import Callable

import gtsam
import numpy as np
from scipy import linalg, stats

from . import geometry, observability
from .data import MeasurementData
from .features import CHUNK, ranks, solve_features, whiten, whiten_jacobian
from .model import CompiledModel, compile_model, process_noise_sqrt_inv
from .spec import EstimatorSpec

FEATURE_PRIOR_SCALE = 1e3
NATIVE_ROWS = 5000  # from this many data rows on, the model is evaluated as native code (its build: ~0.15 s)
Progress = Callable[[float, str], None]


@dataclass(frozen=True)
class BatchSettings:
    """Stopping rule: the Gauss-Newton model predicts a relative cost decrease below ``tolerance``."""

    max_iterations: int = 50
    tolerance: float = 1e-10
    confidence: float = 0.99


@dataclass
class MeasurementResiduals:
    """Residuals z - h of one measurement at the rows where it was taken (constraints: 0 - c; a Frame
    or Rotation: -(h ⊖ z), the displacement of the measured pose from the model)."""

    name: str
    rows: np.ndarray  # 0-based data rows
    residuals: np.ndarray  # len(rows) x size
    normalized: np.ndarray  # whitened: N(0, I) for a consistent model
    nis: float  # sum of the squared normalized residuals

    @property
    def count(self) -> int:
        return int(self.rows.size)

    def rms(self) -> list[float]:
        if not self.count:
            return [math.nan] * self.residuals.shape[1]
        return [float(x) for x in np.sqrt(np.mean(self.residuals ** 2, axis=0))]


@dataclass
class BatchResult:
    """Estimates (at the last sample time), covariance, residuals, consistency and convergence."""

    names: tuple[str, ...]
    estimate: np.ndarray
    covariance: np.ndarray
    features: np.ndarray  # N x n_w
    feature_names: tuple[str, ...]
    residuals: dict[str, MeasurementResiduals]
    nis: float
    dof: float
    confidence: float
    iterations: int
    converged: bool
    cost_history: list[float]
    observability: observability.Observability
    times: np.ndarray  # the distinct sample times of the u states (one entry for constant u)
    trajectory: np.ndarray  # len(times) x n_u
    trajectory_std: np.ndarray  # len(times) x n_u
    n_measurements: int
    seconds: float = 0.0
    info: dict = field(default_factory=dict)

    @property
    def std(self) -> np.ndarray:
        return np.sqrt(np.diag(self.covariance))

    @property
    def estimates(self) -> dict[str, float]:
        return {n: float(v) for n, v in zip(self.names, self.estimate)}

    @property
    def stds(self) -> dict[str, float]:
        return {n: float(v) for n, v in zip(self.names, self.std)}

    @property
    def nis_interval(self) -> tuple[float, float]:
        """The two-sided chi-square interval of the NIS at ``confidence``."""
        tail = (1.0 - self.confidence) / 2.0
        return float(stats.chi2.ppf(tail, self.dof)), float(stats.chi2.ppf(1.0 - tail, self.dof))

    @property
    def p_value(self) -> float:
        return float(stats.chi2.sf(self.nis, self.dof))

    @property
    def consistent(self) -> bool:
        low, high = self.nis_interval
        return low <= self.nis <= high


_MODELS: "weakref.WeakKeyDictionary[EstimatorSpec, CompiledModel]" = weakref.WeakKeyDictionary()


def model_of(spec: EstimatorSpec) -> CompiledModel:
    """The compiled model of a spec (compiled once)."""
    model = _MODELS.get(spec)
    if model is None:
        model = _MODELS[spec] = compile_model(spec)
    return model


# --- the problem ----------------------------------------------------------------------------------
class _Problem:
    """The data bound to the model: rows, presence, measured values, time steps and priors.

    Rows are processed in blocks of CHUNK rows (one mapped CasADi call, one GaussianFactorGraph
    each), so the work per row stays in the processor's caches and grows linearly with the data.
    """

    def __init__(self, model: CompiledModel, data: MeasurementData):
        spec = model.spec
        self.model, self.spec, self.data = model, spec, data
        self.N = data.n
        self.Q = data.robot_matrix(spec.robot)
        self.T = data.time
        self.Z, self.P = _measured_matrix(model, data)
        if spec.static:
            self.step = np.zeros(self.N, dtype=int)
            self.times = data.time[-1:].copy()
        else:
            self.times, first, self.step = np.unique(data.time, return_index=True, return_inverse=True)
            self.q_step = self.Q[first]
            self.dt = np.diff(self.times)
            self.process_whitening = np.stack([process_noise_sqrt_inv(spec, dt) for dt in self.dt]) \
                if self.dt.size else np.zeros((0, model.n_u, model.n_u))
        self.S = self.times.shape[0]
        self.blocks = [slice(a, min(a + CHUNK, self.N)) for a in range(0, self.N, CHUNK)]
        self.hint = spec.initial_feature_value
        self.sigma_w = FEATURE_PRIOR_SCALE * np.maximum(1.0, np.abs(self.hint))
        self.prior_lower = np.linalg.cholesky(spec.initial_cov)
        self.prior_whitening = linalg.inv(self.prior_lower)

    @property
    def n_rows(self) -> int:
        """Residual rows that count for the NIS: present measurement and constraint rows, process rows."""
        return int(self.P.sum()) + self.model.n_u * (self.S - 1)

    # residual pieces ------------------------------------------------------------------------------
    def measurement_residuals(self, U: np.ndarray, W: np.ndarray, rows: slice, jacobians: bool):
        """W (h ⊖ z) of the given rows and, with ``jacobians``, W J_u and W J_w (zero where absent)."""
        present = self.P[rows]
        out = self.model.evaluate(U[self.step[rows]], W[rows], self.Q[rows], self.T[rows], jacobians, Z=self.Z[rows])
        r = whiten(self.model, out[0], present)
        if not jacobians:
            return r
        return r, whiten_jacobian(self.model, out[1], present), whiten_jacobian(self.model, out[2], present)

    def process_residuals(self, U: np.ndarray, jacobians: bool):
        if self.S == 1:
            return np.zeros((0, self.model.n_u)), None
        f, jac = self.model.process(U[:-1], self.q_step[:-1], self.times[:-1])
        e = U[1:] - U[:-1] - self.dt[:, None] * f
        r = np.einsum("sij,sj->si", self.process_whitening, e)
        if not jacobians:
            return r, None
        eye = np.eye(self.model.n_u)
        a_prev = -np.einsum("sij,sjk->sik", self.process_whitening, eye + self.dt[:, None, None] * jac)
        return r, a_prev

    def prior_residual(self, U: np.ndarray) -> np.ndarray:
        return self.prior_whitening @ (U[0] - self.spec.initial_value)

    def feature_prior_residual(self, W: np.ndarray) -> np.ndarray:
        return (W - self.hint) / self.sigma_w

    def nis(self, U: np.ndarray, W: np.ndarray) -> float:
        """The cost without the vague feature prior: measurements, constraints, process, prior."""
        total = sum(float(np.sum(r * r)) for r in (self.measurement_residuals(U, W, b, False) for b in self.blocks))
        p, _ = self.process_residuals(U, jacobians=False)
        return total + float(np.sum(p * p) + np.sum(self.prior_residual(U) ** 2))

    def cost(self, U: np.ndarray, W: np.ndarray) -> float:
        return self.nis(U, W) + float(np.sum(self.feature_prior_residual(W) ** 2))

    # the linear system ----------------------------------------------------------------------------
    def linearize(self, U: np.ndarray, W: np.ndarray) -> "_Linearization":
        """The whitened Jacobians and right-hand sides of the Gauss-Newton step at (U, W).

        Per block of rows (each row with the vague feature prior appended), the process steps and
        the prior; each row, step and the prior becomes one GTSAM JacobianFactor in :func:`_eliminate`.
        """
        blocks = [self._linearize_block(U, W, rows) for rows in self.blocks]
        p, a_prev = self.process_residuals(U, jacobians=True)
        prior = self.prior_residual(U)
        cost = sum(float(np.sum(b.b * b.b)) for b in blocks) + float(np.sum(p * p) + np.sum(prior * prior))
        return _Linearization(cost, blocks, a_prev, -p, -prior)

    def _linearize_block(self, U: np.ndarray, W: np.ndarray, rows: slice) -> "_Block":
        n_u, n_w = self.model.n_u, self.model.n_w
        r, a_u, a_w = self.measurement_residuals(U, W, rows, jacobians=True)
        feature_jacobian = a_w
        if n_w:
            n = r.shape[0]
            weak = np.broadcast_to(np.diag(1.0 / self.sigma_w), (n, n_w, n_w))
            a_u = np.concatenate([a_u, np.zeros((n, n_w, n_u))], axis=1)
            a_w = np.concatenate([a_w, weak], axis=1)
            r = np.concatenate([r, self.feature_prior_residual(W[rows])], axis=1)
        return _Block(rows, np.ascontiguousarray(a_u), np.ascontiguousarray(a_w), np.ascontiguousarray(-r),
                      feature_jacobian)


@dataclass
class _Block:
    """A delta - b for the rows of one block: the Gauss-Newton step minimizes sum ||A delta - b||^2."""

    rows: slice
    a_u: np.ndarray  # n x rows x n_u
    a_w: np.ndarray  # n x rows x n_w
    b: np.ndarray  # n x rows
    feature_jacobian: np.ndarray  # n x m x n_w whitened (for the feature rank check)


@dataclass
class _Linearization:
    cost: float
    blocks: list[_Block]
    process_prev: np.ndarray | None  # (S-1) x n_u x n_u: d(process residual)/d u_s
    process_b: np.ndarray  # (S-1) x n_u
    prior_b: np.ndarray  # n_u

    def predicted_cost(self, problem: "_Problem", dU: np.ndarray, dW: np.ndarray) -> float:
        """The Gauss-Newton model's cost after the step (dU, dW)."""
        total = 0.0
        for block in self.blocks:
            rows = np.einsum("nij,nj->ni", block.a_u, dU[problem.step[block.rows]]) - block.b
            if problem.model.n_w:
                rows += np.einsum("nij,nj->ni", block.a_w, dW[block.rows])
            total += float(np.sum(rows * rows))
        if problem.S > 1:
            steps = (np.einsum("sij,sj->si", self.process_prev, dU[:-1])
                     + np.einsum("sij,sj->si", problem.process_whitening, dU[1:]) - self.process_b)
            total += float(np.sum(steps * steps))
        prior = problem.prior_whitening @ dU[0] - self.prior_b
        return total + float(prior @ prior)


@dataclass
class _Step:
    """The solved step, the marginal covariances of the u states and the data information on u_0."""

    dU: np.ndarray
    dW: np.ndarray
    covariances: np.ndarray  # S x n_u x n_u
    information: np.ndarray  # n_u x n_u, without the prior


def _eliminate(problem: "_Problem", lin: _Linearization) -> _Step:
    """Solves the Gauss-Newton step: the features are eliminated row by row, then the u states.

    A constant u (one state for all rows) is solved in numpy (:func:`_eliminate_constant`): its
    rows need no graph, and GTSAM's cost per factor made from Python (about 10 µs) is many times the
    arithmetic of a row. A process model's chain of u states goes through GTSAM
    (:func:`_eliminate_chain`).
    """
    if problem.S == 1:
        return _eliminate_constant(problem, lin)
    return _eliminate_chain(problem, lin)


def _eliminate_constant(problem: "_Problem", lin: _Linearization) -> _Step:
    """The features of each row eliminated by a batched Householder QR of their columns (A_w = Q R):
    the rows' part orthogonal to A_w, (I - Q Q^T)(A_u, b), is what they tell about u, without
    squaring the near-hard rows first. Their normal equations on u give the step
    (:func:`_solve_constant`); each row's feature step follows from R dw = Q^T (b - A_u du)."""
    n_u, n_w = problem.model.n_u, problem.model.n_w
    information, eta = np.zeros((n_u, n_u)), np.zeros(n_u)
    eliminated = []
    for block in lin.blocks:
        a_u, b = block.a_u, block.b[:, :, None]
        if n_w:
            q, r = np.linalg.qr(block.a_w)
            qt = q.transpose(0, 2, 1)
            qa, qb = qt @ a_u, qt @ b
            a_u, b = a_u - q @ qa, b - q @ qb
            eliminated.append((block.rows, r, qa, qb))
        rows = a_u.reshape(-1, n_u)  # (batched products and one BLAS product: einsum is far slower here)
        information += rows.T @ rows
        eta += rows.T @ b.reshape(-1)
    dU, covariances = _solve_constant(problem, lin, information, eta)
    dW = np.zeros((problem.N, n_w))
    for rows, r, qa, qb in eliminated:
        dW[rows] = np.linalg.solve(r, qb - qa @ dU[0][:, None])[:, :, 0]
    return _Step(dU, dW, covariances, information)


def _eliminate_chain(problem: "_Problem", lin: _Linearization) -> _Step:
    """The step of a process model on GTSAM: each block of rows is a GaussianFactorGraph whose feature
    variables are eliminated by QR (eliminatePartialSequential with EliminateQR: no squaring of the
    near-hard rows), leaving factors on the u states; the features follow by back-substitution given
    the u step. (One graph over all rows gives the same result, but GTSAM's bookkeeping of a variable
    that many rows touch grows quadratically with the number of rows.) The u states: see
    :func:`_solve_chain`.
    """
    n_u, n_w, S = problem.model.n_u, problem.model.n_w, problem.S
    top = gtsam.GaussianFactorGraph()
    nets = []
    for block in lin.blocks:
        unit_rows = gtsam.noiseModel.Unit.Create(block.b.shape[1])
        graph = gtsam.GaussianFactorGraph()
        keys = list(range(S + block.rows.start, S + block.rows.stop))
        steps = problem.step[block.rows]
        for i, key in enumerate(keys):
            if n_w:
                graph.push_back(gtsam.JacobianFactor(int(steps[i]), block.a_u[i], key, block.a_w[i], block.b[i],
                                                     unit_rows))
            else:
                graph.push_back(gtsam.JacobianFactor(int(steps[i]), block.a_u[i], block.b[i], unit_rows))
        if not n_w:
            top.push_back(graph)
            continue
        ordering = gtsam.Ordering()
        for key in keys:
            ordering.push_back(key)
        net, remaining = graph.eliminatePartialSequential(ordering, gtsam.EliminateQR)
        top.push_back(remaining)
        nets.append((net, keys))
    unit_u = gtsam.noiseModel.Unit.Create(n_u)
    for s in range(S - 1):
        top.push_back(gtsam.JacobianFactor(s, lin.process_prev[s], s + 1, problem.process_whitening[s],
                                           lin.process_b[s], unit_u))
    information = _data_information(problem, top)
    dU, covariances = _solve_chain(problem, top, lin)
    du = gtsam.VectorValues()
    for s in range(S):
        du.insert(s, dU[s])
    dW = np.zeros((problem.N, n_w))
    for net, keys in nets:
        dW[keys[0] - S: keys[-1] - S + 1] = np.asarray(net.optimize(du).vector(keys)).reshape(len(keys), n_w)
    return _Step(dU, dW, covariances, information)


def _solve_constant(problem: "_Problem", lin: _Linearization, information: np.ndarray,
                    eta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The step of a constant u in the prior-whitened coordinates y = L^-1 delta (P0 = L L^T).

    With the data's quadratic 1/2 d^T I_d d - eta^T d and M = L^T I_d L = V Lambda V^T, the step
    solving (M + I) y = L^T eta - r0 (r0 = L^-1 (u - u0)) and the covariance L V (Lambda + I)^-1 V^T L^T
    are taken with Lambda = 0 and no data gradient along the unobservable directions (Lambda below
    the observability threshold, i.e. rounding noise): there the estimate goes to the prior mean and
    the covariance is the prior's, instead of following noise.
    """
    lower = problem.prior_lower
    values, vectors = np.linalg.eigh(0.5 * (lower.T @ information @ lower + (lower.T @ information @ lower).T))
    unobservable = observability.unobservable_mask(values)
    values = np.where(unobservable, 0.0, values)
    gradient = vectors.T @ (lower.T @ eta)
    gradient[unobservable] = 0.0
    y = vectors @ ((gradient + vectors.T @ lin.prior_b) / (values + 1.0))
    covariance = lower @ (vectors / (values + 1.0)) @ vectors.T @ lower.T
    return (lower @ y).reshape(1, -1), (0.5 * (covariance + covariance.T))[None]


def _solve_chain(problem: "_Problem", top: gtsam.GaussianFactorGraph,
                 lin: _Linearization) -> tuple[np.ndarray, np.ndarray]:
    """The u states of a process model: the prior added, eliminated by QR in time order."""
    n_u, S = problem.model.n_u, problem.S
    graph = gtsam.GaussianFactorGraph()
    graph.push_back(top)
    graph.push_back(gtsam.JacobianFactor(0, problem.prior_whitening, lin.prior_b, gtsam.noiseModel.Unit.Create(n_u)))
    ordering = gtsam.Ordering()
    for s in range(S):
        ordering.push_back(s)
    net = graph.eliminateSequential(ordering, gtsam.EliminateQR)
    return np.asarray(net.optimize().vector()).reshape(S, n_u), _covariances(problem, net)


def _measured_matrix(model: CompiledModel, data: MeasurementData) -> tuple[np.ndarray, np.ndarray]:
    """Z (N x m, measured values in the residual layout, 0 for constraints) and the presence mask P (N x m)."""
    Z = np.zeros((data.n, model.m))
    P = np.zeros((data.n, model.m), dtype=bool)
    for m, rows in model.rows:
        if m.is_constraint:
            P[:, rows] = True
        elif m.name in data.values:
            present = data.present[m.name]
            P[:, rows] = present[:, None]
            values = data.values[m.name][present]
            Z[present, rows] = values if m.pose is None else geometry.to_internal(m.kind, values)
    return Z, P


# --- the solver -----------------------------------------------------------------------------------
def smooth(spec: EstimatorSpec, data: MeasurementData, settings: BatchSettings | None = None,
           progress: Progress | None = None) -> BatchResult:
    """Batch smoothing (maximum a posteriori) of an estimator's uncertainty variables over a data set.

    Run-time overrides (initial value and covariance, measurement covariances) are applied with
    ``spec.at_run_time(...)`` before the call.
    """
    import time as _time

    started = _time.perf_counter()
    settings = settings or BatchSettings()
    model = model_of(spec)
    if data.n >= NATIVE_ROWS:
        model.use_native_code()
    problem = _Problem(model, data)
    report = progress or (lambda fraction, message: None)
    U = np.tile(spec.initial_value, (problem.S, 1))
    W = _initial_features(problem, U)
    report(0.05, "features initialized")
    history, converged, lin, step = [], False, None, None
    iteration = 0
    for iteration in range(1, settings.max_iterations + 1):
        lin = problem.linearize(U, W)
        history.append(lin.cost)
        step = _eliminate(problem, lin)
        predicted = lin.predicted_cost(problem, step.dU, step.dW)
        report(min(0.9, 0.05 + 0.85 * iteration / (iteration + 3)), f"iteration {iteration}: cost {lin.cost:.6g}")
        if lin.cost - predicted <= settings.tolerance * (1.0 + lin.cost):
            converged = True
            break
        U, W = _line_search(problem, U, W, step.dU, step.dW, lin.cost)
    if not converged:  # the covariance at the last iterate
        report(0.92, "covariance")
        lin = problem.linearize(U, W)
        step = _eliminate(problem, lin)
    result = _result(problem, U, W, lin, step, settings, iteration, converged, history)
    result.seconds = _time.perf_counter() - started
    report(1.0, "done")
    return result


def _initial_features(problem: _Problem, U: np.ndarray) -> np.ndarray:
    """Feature variables of each row that best fit its rows at the initial u (Gauss-Newton per row)."""
    hint = np.tile(problem.hint, (problem.N, 1))
    return _features(problem, U, hint, iterations=6)


def _line_search(problem: _Problem, U, W, dU, dW, cost: float) -> tuple[np.ndarray, np.ndarray]:
    """The Gauss-Newton step, halved until the cost decreases.

    After each trial step the feature variables are corrected with u fixed (a few Gauss-Newton
    iterations per row): this restores the near-hard constraints that the linear step violates
    to second order, so full steps are taken where a penalty alone would force tiny ones.
    """
    alpha = 1.0
    for _ in range(30):
        trial_u, trial_w = U + alpha * dU, _corrected(problem, U + alpha * dU, W + alpha * dW)
        trial = problem.cost(trial_u, trial_w)
        if np.isfinite(trial) and trial <= cost:
            return trial_u, trial_w
        alpha *= 0.5
    return U, W


def _corrected(problem: _Problem, U: np.ndarray, W: np.ndarray) -> np.ndarray:
    return _features(problem, U, W, iterations=2)


def _features(problem: _Problem, U: np.ndarray, W: np.ndarray, iterations: int) -> np.ndarray:
    """The per-row feature Gauss-Newton from W (W is kept where it fails)."""
    if not problem.model.n_w:
        return W
    solution = solve_features(problem.model, U[problem.step], W, problem.Q, problem.T, problem.Z, problem.P,
                              max_iterations=iterations)
    return np.where(np.isfinite(solution.w), solution.w, W)


def _result(problem: _Problem, U, W, lin: _Linearization, final: _Step, settings: BatchSettings, iterations: int,
            converged: bool, history: list[float]) -> BatchResult:
    spec, model = problem.spec, problem.model
    covariances = final.covariances
    residuals = _residuals(problem, U, W)
    rank_deficient = _undetermined(problem, lin)
    obs = observability.analyse(final.information, spec.initial_cov, spec.uncertainty, rank_deficient)
    undetermined = sum(len(rows) for rows in rank_deficient.values())
    n_params = model.n_u * problem.S + model.n_w * problem.N - undetermined
    prior_left = float(np.trace(covariances[0] @ np.linalg.inv(spec.initial_cov)))
    nis = problem.nis(U, W)
    dof = max(problem.n_rows - n_params + prior_left + observability.prior_dof(obs.information), 1e-9)
    std = np.sqrt(np.maximum(np.einsum("sii->si", covariances), 0.0))
    return BatchResult(
        names=spec.uncertainty, estimate=U[-1].copy(), covariance=covariances[-1], features=W,
        feature_names=spec.features, residuals=residuals, nis=nis, dof=dof, confidence=settings.confidence,
        iterations=iterations, converged=converged, cost_history=history, observability=obs,
        times=problem.times, trajectory=U, trajectory_std=std, n_measurements=problem.data.count(),
    )


def _covariances(problem: _Problem, bayes_net: gtsam.GaussianBayesNet) -> np.ndarray:
    """Marginal covariances of u_0 ... u_{S-1} from the Bayes net's conditionals (S x n_u x n_u)."""
    n_u, S = problem.model.n_u, problem.S
    first = bayes_net.size() - S  # the u states are the last S conditionals, u_0 first
    out = np.zeros((S, n_u, n_u))
    later = None
    for s in range(S - 1, -1, -1):
        conditional = bayes_net.at(first + s)
        r_inv = linalg.solve_triangular(conditional.R(), np.eye(n_u))
        own = r_inv @ r_inv.T
        if s < S - 1:
            gain = -r_inv @ conditional.S()
            own = own + gain @ later @ gain.T
        out[s] = later = 0.5 * (own + own.T)
    return out


def _residuals(problem: _Problem, U, W) -> dict[str, MeasurementResiduals]:
    model = problem.model
    raw = -np.concatenate([model.evaluate(U[problem.step[b]], W[b], problem.Q[b], problem.T[b], jacobians=False,
                                          Z=problem.Z[b])[0] for b in problem.blocks])
    out = {}
    for m, rows in model.rows:
        present = problem.P[:, rows.start]
        values = raw[present][:, rows]
        normalized = values @ model.whitening[rows, rows].T
        out[m.name] = MeasurementResiduals(m.name, np.nonzero(present)[0], values, normalized,
                                           float(np.sum(normalized ** 2)))
    return out


def _undetermined(problem: _Problem, lin: _Linearization) -> dict[str, list[int]]:
    """Feature variables that the rows of some sample time do not determine."""
    n_w = problem.model.n_w
    if not n_w:
        return {}
    found: dict[str, list[int]] = {}
    for block in lin.blocks:
        rank = ranks(block.feature_jacobian)
        deficient = rank < n_w
        if deficient.any():
            local = observability.undetermined_features(rank, block.feature_jacobian[deficient], problem.spec.features)
            for name, rows in local.items():
                found.setdefault(name, []).extend(r + block.rows.start for r in rows)
    return found


def _data_information(problem: _Problem, data_graph: gtsam.GaussianFactorGraph) -> np.ndarray:
    """I_d: the information of the data (measurements, constraints, process) on u_0, no prior.

    ``data_graph`` holds the factors on the u states left after eliminating the features; u_{S-1}
    ... u_1 are eliminated by QR, leaving factors on u_0 alone.
    """
    ordering = gtsam.Ordering()
    for s in range(problem.S - 1, 0, -1):
        ordering.push_back(s)
    remaining = data_graph
    if ordering.size():
        _, remaining = data_graph.eliminatePartialSequential(ordering, gtsam.EliminateQR)
    if remaining.size() == 0:
        return np.zeros((problem.model.n_u, problem.model.n_u))
    information, _ = remaining.hessian()
    return np.asarray(information)
