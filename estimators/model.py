"""The compiled estimation model: residuals and Jacobians of all measurements from the expression graphs.

All measurement models of an estimator are stacked into one residual r = h(u, w, q, t) ⊖ z of m
rows (in declaration order, a measurement's components consecutive): h - z for Double and Vector
rows, the displacement (p - p_z, rotvec(R R_z^T)) for a Frame and rotvec(R R_z^T) for a Rotation
(:mod:`.geometry`; z in the residual layout). One CasADi function gives

    r,  J_u = dr/du,  J_w = dr/dw

for one sample time; ``Function.map(N)`` evaluates it for N sample times in one call, so a batch of
100,000 rows costs one call, not 100,000. The Jacobians are exact derivatives of the graphs
(make_constant nodes are expanded after differentiation, so no derivative flows through them).
At z = 0 the residual is the model's value: h, and for a Frame (p, rotvec(R)).

Whitening: a measurement with covariance R = L L^T contributes L^-1 r; a row without
covariance (the seed's "very small value") is near-hard: its standard deviation is
``HARD_RATIO`` times the smallest measurement standard deviation of the estimator, small enough
to act as a constraint and large enough to keep the normal equations well conditioned.
"""

from __future__ import annotations

import functools
import threading
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from etasl.errors import ControllerError
from etasl.expr.evaluate import expand_aux
from etasl.expr.types import merge_aux
from etasl.solver.native import build_native

from . import geometry
from .spec import EstimatorSpec, Measurement, measurement_rows

HARD_RATIO = 1e-3
FALLBACK_HARD_STD = 1e-6
SMALL_CALL = 64  # calls with up to this many rows reuse their buffers
CHUNK = 2048  # rows evaluated (and solved) together: cache-sized work
PROCESS_FLOOR_RATIO = 1e-6  # near-hard floor of a process row, relative to the prior standard deviation


def hard_std(spec: EstimatorSpec) -> float:
    """The standard deviation of a near-hard row: HARD_RATIO x the smallest given measurement std."""
    stds = [np.sqrt(np.linalg.eigvalsh(m.cov).min()) for m in spec.measurements if m.cov is not None]
    return HARD_RATIO * min(stds) if stds else FALLBACK_HARD_STD


def whitening_block(m: Measurement, sigma_hard: float) -> np.ndarray:
    """L^-1 with cov = L L^T, or I / sigma_hard for a near-hard measurement."""
    if m.cov is None:
        return np.eye(m.residual_size) / sigma_hard
    return np.linalg.inv(np.linalg.cholesky(m.cov))


@dataclass
class CompiledModel:
    """CasADi functions of one estimator and the whitening of its rows."""

    spec: EstimatorSpec
    function: ca.Function  # (u, w, q, t, z) -> (r, J_u, J_w)
    values_only: ca.Function  # (u, w, q, t, z) -> r
    process_function: ca.Function  # (u, q, t) -> (f, F = df/du)
    rows: list[tuple[Measurement, slice]]
    whitening: np.ndarray  # m x m block diagonal
    sigma_hard: float
    _maps: dict[tuple[str, int], ca.Function] = field(default_factory=dict)
    _callers: threading.local = field(default_factory=threading.local)
    _native: ca.Function | None = None  # the function mapped over CHUNK rows, as native code
    _native_lock: threading.Lock = field(default_factory=threading.Lock)
    _native_failed: bool = False

    def use_native_code(self) -> bool:
        """Evaluates calls of up to CHUNK rows from now on through C code generated from the function
        mapped over CHUNK rows (shorter calls are padded): a build of about 0.15 s that makes the
        batch smoother's calls 5-8x faster. False, and the virtual machine stays, where no build is
        possible."""
        with self._native_lock:
            if self._native is None and not self._native_failed:
                try:
                    self._native = build_native(self.function.map(CHUNK, "serial"), with_step=False).function
                except (ControllerError, RuntimeError, OSError):
                    self._native_failed = True  # no compiler, or it refused: no second try
            return self._native is not None

    @functools.cached_property
    def diagonal_whitening(self) -> np.ndarray | None:
        """The diagonal of W when W is diagonal (the common case: a faster product), else None."""
        diagonal = np.diag(self.whitening)
        return diagonal if np.array_equal(np.diag(diagonal), self.whitening) else None

    @property
    def n_u(self) -> int:
        return len(self.spec.uncertainty)

    @property
    def n_w(self) -> int:
        return len(self.spec.features)

    @property
    def n_q(self) -> int:
        return len(self.spec.robot)

    @property
    def m(self) -> int:
        return self.whitening.shape[0]

    def rows_of(self, name: str) -> slice:
        for m, rows in self.rows:
            if m.name == name:
                return rows
        raise KeyError(name)

    def constraint_rows(self) -> np.ndarray:
        """A boolean mask of the rows that belong to measurement constraints."""
        mask = np.zeros(self.m, dtype=bool)
        for m, rows in self.rows:
            mask[rows] = m.is_constraint
        return mask

    def _mapped(self, kind: str, n: int) -> ca.Function:
        key = (kind, n)
        if key not in self._maps:
            base = {"full": self.function, "values": self.values_only, "process": self.process_function}[kind]
            self._maps[key] = base if n == 1 else base.map(n, "serial")
        return self._maps[key]

    def _call(self, kind: str, args: list[np.ndarray], shapes: list[tuple[int, ...]]) -> list[np.ndarray]:
        """One call of the mapped function through CasADi's buffer interface.

        A dense k x N input in CasADi's column-major order is a C-ordered N x k numpy array, so each
        argument and result is passed as the memory of such an array. For up to SMALL_CALL rows the
        buffer and its arrays are made once per thread and reused (setting up a buffer costs some
        30 us, the call itself under 1 us: the online estimators call with one row at a time).
        """
        n = args[0].shape[0]
        if n > SMALL_CALL:
            buffer, call = self._mapped(kind, n).buffer()
            args = [np.ascontiguousarray(a, dtype=float) for a in args]
            for i, a in enumerate(args):
                buffer.set_arg(i, memoryview(a))
            results = [np.zeros(shape) for shape in shapes]
            for i, r in enumerate(results):
                buffer.set_res(i, memoryview(r))
            call()
            return results
        return self._reused_call((kind, n), lambda: self._mapped(kind, n), n, args, shapes)

    def _call_native(self, args: list[np.ndarray], shapes: list[tuple[int, ...]]) -> list[np.ndarray]:
        """The native function's call on the rows of ``args``, padded to its CHUNK rows."""
        native = self._native
        assert native is not None
        return self._reused_call(("native", CHUNK), lambda: native, CHUNK, args, shapes)

    def _reused_call(self, key: tuple[str, int], function, rows: int, args: list[np.ndarray],
                     shapes: list[tuple[int, ...]]) -> list[np.ndarray]:
        """A call of ``function()`` (over ``rows`` rows) through a buffer and arrays made once per thread
        and ``key``: the n <= rows rows of ``args`` are copied in, the n rows of the results out."""
        callers = self._callers.__dict__.setdefault("by_size", {})
        caller = callers.get(key)
        if caller is None:
            buffer, call = function().buffer()
            inputs = [np.zeros((rows, *np.shape(a)[1:])) for a in args]
            outputs = [np.zeros((rows, *shape[1:])) for shape in shapes]
            for i, a in enumerate(inputs):
                buffer.set_arg(i, memoryview(a))
            for i, r in enumerate(outputs):
                buffer.set_res(i, memoryview(r))
            caller = callers[key] = (buffer, call, inputs, outputs)
        _, call, inputs, outputs = caller
        n = args[0].shape[0]
        for target, a in zip(inputs, args):
            target[:n] = a
        call()
        return [r[:n].copy() for r in outputs]

    def evaluate(self, U: np.ndarray, W: np.ndarray, Q: np.ndarray, T: np.ndarray,
                 jacobians: bool = True, Z: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
        """The residual h ⊖ z (N x m) and, with ``jacobians``, J_u (N x m x n_u) and J_w (N x m x n_w)
        for N sample times.

        U is N x n_u (or n_u: the same u for all), W N x n_w, Q N x n_q, T N, Z N x m, the measured
        values in the residual layout (omitted: 0, and the result is the model's value h).
        """
        n = np.asarray(T).reshape(-1).shape[0]
        m = self.m
        args = [np.broadcast_to(np.asarray(U, dtype=float), (n, self.n_u)),
                np.asarray(W, dtype=float).reshape(n, self.n_w), np.asarray(Q, dtype=float).reshape(n, self.n_q),
                np.asarray(T, dtype=float).reshape(n, 1),
                np.zeros((n, m)) if Z is None else np.asarray(Z, dtype=float).reshape(n, m)]
        shapes = [(n, m), (n, self.n_u, m), (n, self.n_w, m)]
        if self._native is not None and SMALL_CALL < n <= CHUNK:
            h, ju, jw = self._call_native(args, shapes)
            if not jacobians:
                return (h,)
        elif not jacobians:
            return tuple(self._call("values", args, shapes[:1]))
        else:
            h, ju, jw = self._call("full", args, shapes)
        return h, ju.transpose(0, 2, 1), jw.transpose(0, 2, 1)

    def process(self, U: np.ndarray, Q: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """f (N x n_u) and F = df/du (N x n_u x n_u) of the process model du/dt = f(u, q, t)."""
        n = np.asarray(T).reshape(-1).shape[0]
        args = [np.asarray(U, dtype=float).reshape(n, self.n_u), np.asarray(Q, dtype=float).reshape(n, self.n_q),
                np.asarray(T, dtype=float).reshape(n, 1)]
        f, jac = self._call("process", args, [(n, self.n_u), (n, self.n_u, self.n_u)])
        return f, jac.transpose(0, 2, 1)


def compile_model(spec: EstimatorSpec) -> CompiledModel:
    """Compiles the stacked measurement model and the process model of an estimator."""
    ctx = spec.context
    u = _symbols(ctx, spec.uncertainty)
    w = _symbols(ctx, spec.features)
    q = _symbols(ctx, spec.robot)
    t = ctx.time.sx
    rows = list(measurement_rows(spec))
    z = ca.SX.sym("z", rows[-1][1].stop if rows else 0)
    aux = merge_aux(*(e.aux for m in spec.measurements for e in m.expressions()))
    h = ca.vertcat(*(_residual(m, z[where]) for m, where in rows))
    ju, jw = ca.jacobian(h, u), ca.jacobian(h, w)
    h_e, ju_e, jw_e = (ca.densify(expand_aux(x, aux)) for x in (h, ju, jw))
    names = ["u", "w", "q", "t", "z"]
    function = ca.Function("measurements", [u, w, q, t, z], [h_e, ju_e, jw_e], names, ["r", "J_u", "J_w"])
    values_only = ca.Function("measurement_values", [u, w, q, t, z], [h_e], names, ["r"])
    f = ca.vertcat(*(e.sx for e in spec.process))
    process_function = ca.Function("process", [u, q, t], [ca.densify(f), ca.densify(ca.jacobian(f, u))],
                                   ["u", "q", "t"], ["f", "F"])
    sigma = hard_std(spec)
    blocks = [whitening_block(m, sigma) for m in spec.measurements]
    whitening = _block_diagonal(blocks)
    return CompiledModel(spec, function, values_only, process_function, rows, whitening, sigma)


def _residual(m: Measurement, z: ca.SX) -> ca.SX:
    """The residual rows of one measurement: h - z, or a pose's displacement (:mod:`.geometry`)."""
    if m.pose is not None:
        return geometry.residual_sx(m.kind, m.pose.sx, z)
    return ca.vertcat(*(c.sx for c in m.components)) - z


def _symbols(ctx, names: tuple[str, ...]) -> ca.SX:
    return ca.vertcat(*(ctx.variables[n].symbol for n in names)) if names else ca.SX(0, 1)


def _block_diagonal(blocks: list[np.ndarray]) -> np.ndarray:
    size = sum(b.shape[0] for b in blocks)
    out = np.zeros((size, size))
    start = 0
    for b in blocks:
        out[start:start + b.shape[0], start:start + b.shape[0]] = b
        start += b.shape[0]
    return out


def process_noise_sqrt_inv(spec: EstimatorSpec, dt: float) -> np.ndarray:
    """(dt processCov)^-1/2 with a near-hard floor for rows without process noise.

    Eigen-directions of dt processCov whose variance is below (PROCESS_FLOOR_RATIO x prior std)^2
    (at least those with no noise: the deterministic part of the process model) get that floor.
    """
    prior_std = float(np.sqrt(np.min(np.diag(spec.initial_cov))))
    floor = (PROCESS_FLOOR_RATIO * prior_std) ** 2
    values, vectors = np.linalg.eigh(dt * spec.process_cov)
    values = np.maximum(values, floor)
    return (vectors / np.sqrt(values)).T
