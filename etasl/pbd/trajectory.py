"""The continuous model of a population: p(s, x) = b(s) + H(s) x, as numbers and as eTaSL expressions.

The mean b and every mode (column of H) are known at the grid s_0 < ... < s_{N-1} (the pPCA of the
stacked vectors, see demonstrations.py for the layout). Each of these dof * (1 + q) channels y is
interpolated in s, one interval [s_i, s_{i+1}] (length h_i) at a time, in the local coordinate
u = (s - s_i) / h_i:

    cubic  (default): the piecewise cubic Hermite polynomial with the slopes m_k of the interpolating
                      C2 cubic spline (not-a-knot ends),
                      y(u) = y_i + h_i m_i u + (3 dy - 2 h_i m_i - h_i m_{i+1}) u^2
                                 + (h_i m_i + h_i m_{i+1} - 2 dy) u^3,
                      dy = y_{i+1} - y_i;  exact at the samples, C2 (so C1) in s;
    linear          : y(u) = y_i + dy u;  exact at the samples, C0.

As an expression graph the piecewise polynomial needs no conditional: with the clamped coordinates
u_i(s) = min(max((s - s_i) / h_i, 0), 1) of every interval, the sum telescopes,

    y(s) = y_0 + sum_i [ y_i(u_i(s)) - y_i ],

since intervals before the one holding s contribute their whole increment y_{i+1} - y_i and intervals
after it contribute 0. Outside [0, 1] the value is held at the end values (s is clamped). The basis
(u_i, u_i^2, u_i^3) is shared by all channels, so p(s, x) is one constant matrix times the basis,
then linear in x. At a knot the derivative of a clamp is 1/2 on each side, which gives the slope
there exactly (the neighbouring pieces share it); at s = 0 and s = 1 it is half the end slope.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Sequence

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from ..errors import SpecError
from ..expr import Double, Vector
from ..expr.operators import wrap
from ..expr.types import as_double
from .demonstrations import DemonstrationSet, prepare, unstack
from .ppca import DEFAULT_EXPLAINED, PPCAModel

METHODS = ("cubic", "linear")
KINDS = ("predictive", "ppca")  # predictive.py's model of fresh demonstrations; plain pPCA


@dataclass(frozen=True)
class FitRecord:
    """What a model was fitted to and how, so that a new demonstration can refit it: the stacked
    demonstrations (n x D), the kind of model, the choice of modes and the progress normalization."""

    vectors: np.ndarray
    kind: str = "predictive"
    n_modes: int | str | None = "auto"
    explained: float = DEFAULT_EXPLAINED
    path_length: bool = False


@dataclass(frozen=True)
class TrajectoryModel:
    """A fitted pPCA with its progress grid: continuous b(s), H(s), and the demonstrated durations.

    ``start`` (N,) holds y at the knots, ``coefficients`` (N - 1, 3, channels) the (a, b, c) of
    y_i(u) = y_i + a u + b u^2 + c u^3 on each interval; channel ``c * dof + d`` is dof d of the mean
    (c = 0) or of mode c - 1.
    """

    ppca: PPCAModel
    knots: np.ndarray
    dof: int
    method: str
    start: np.ndarray
    coefficients: np.ndarray
    durations: np.ndarray | None = None
    record: FitRecord | None = None

    # --- construction ---------------------------------------------------------------------------
    @classmethod
    def from_ppca(cls, ppca: PPCAModel, knots: ArrayLike, dof: int, method: str = "cubic",
                  durations: ArrayLike | None = None, record: FitRecord | None = None) -> "TrajectoryModel":
        knots = np.asarray(knots, dtype=float).reshape(-1)
        if knots.size < 2 or np.any(np.diff(knots) <= 0) or not np.all(np.isfinite(knots)):
            raise SpecError("trajectory model: the progress grid must be at least 2 finite, increasing values")
        if knots.size * dof != ppca.dimension:
            raise SpecError(f"trajectory model: {knots.size} points x {dof} dof does not match the pPCA "
                            f"dimension {ppca.dimension}")
        if method not in METHODS:
            raise SpecError(f"trajectory model: method = {method!r}; valid: {', '.join(METHODS)}")
        channels = np.concatenate([unstack(ppca.mean, dof)[:, :, None],
                                   np.stack([unstack(m, dof) for m in ppca.modes.T], axis=2)
                                   if ppca.n_modes else np.zeros((knots.size, dof, 0))], axis=2)
        values = channels.reshape(knots.size, -1, order="F")  # N x channels, channel = c * dof + d
        coefficients = _coefficients(knots, values, method)
        kept = None if durations is None else np.asarray(durations, dtype=float).reshape(-1)
        if ppca.noise.knots is None:  # plain pPCA's residual: on this grid, so that it has values between knots
            ppca = replace(ppca, noise=replace(ppca.noise, knots=knots, dof=int(dof)))
        elif ppca.noise.dof != dof or not np.allclose(ppca.noise.knots, knots):
            raise SpecError("trajectory model: the residual's progress grid is not the model's")
        return cls(ppca, knots, int(dof), method, values, coefficients, kept, record)

    @classmethod
    def fit(cls, demonstrations: DemonstrationSet, n_modes: int | str | None = "auto",
            explained: float = DEFAULT_EXPLAINED, method: str = "cubic", kind: str = "predictive") -> "TrajectoryModel":
        """The model of the demonstrations' stacked vectors, interpolated on their progress grid:
        ``kind="predictive"`` (predictive.py: what fresh demonstrations look like, the default) or
        ``"ppca"`` (plain maximum likelihood pPCA, isotropic residual)."""
        if kind not in KINDS:
            raise SpecError(f"trajectory model: kind = {kind!r}; valid: {', '.join(KINDS)}")
        vectors = demonstrations.vectors()
        if kind == "ppca":
            ppca = PPCAModel.fit(vectors, n_modes=n_modes, explained=explained)
        else:
            from .predictive import fit_predictive

            ppca = fit_predictive(vectors, demonstrations.s, demonstrations.dof, n_modes, explained)
        record = FitRecord(vectors, kind, n_modes, explained, demonstrations.path_length)
        return cls.from_ppca(ppca, demonstrations.s, demonstrations.dof, method, demonstrations.durations, record)

    def refit(self, demonstrations) -> "TrajectoryModel":
        """The model of its demonstrations and new ones (Demonstration or (time, positions) items),
        fitted the same way: resampled on the same grid, the same kind and choice of modes."""
        if self.record is None:
            raise SpecError("trajectory model: it does not hold its demonstrations, so it cannot be refitted")
        new = _prepared(list(demonstrations), self.n_points, self.record.path_length)
        if new.dof != self.dof:
            raise SpecError(f"refit: the new demonstrations have {new.dof} dof, the model {self.dof}")
        durations = None if self.durations is None else np.concatenate([self.durations, new.durations])
        vectors = np.concatenate([self.record.vectors, new.vectors()])
        both = DemonstrationSet(self.knots, np.stack([unstack(v, self.dof) for v in vectors]),
                                durations if durations is not None else np.ones(vectors.shape[0]),
                                self.record.path_length)
        model = TrajectoryModel.fit(both, self.record.n_modes, self.record.explained, self.method, self.record.kind)
        return model if durations is not None else replace(model, durations=None)

    # --- sizes and timing -----------------------------------------------------------------------
    @property
    def n_modes(self) -> int:
        return self.ppca.n_modes

    @property
    def n_points(self) -> int:
        return self.knots.size

    @property
    def duration(self) -> float | None:
        """The mean demonstrated duration (None when the model was built without durations)."""
        return None if self.durations is None else float(np.mean(self.durations))

    @property
    def duration_std(self) -> float | None:
        """The sample standard deviation of the demonstrated durations (0 with one distinct duration)."""
        if self.durations is None:
            return None
        return float(np.std(self.durations, ddof=1)) if self.durations.size > 1 else 0.0

    # --- numeric evaluation ---------------------------------------------------------------------
    def mean_and_modes(self, s) -> tuple[np.ndarray, np.ndarray]:
        """b(s) (..., dof) and H(s) (..., dof, q) at progress values s (clamped to the grid)."""
        return self._split(self._channels(s, derivative=False))

    def mean_and_modes_derivative(self, s) -> tuple[np.ndarray, np.ndarray]:
        """db/ds and dH/ds at s (zero outside the grid)."""
        return self._split(self._channels(s, derivative=True))

    def position(self, s, x: ArrayLike | None = None) -> np.ndarray:
        """p(s, x) = b(s) + H(s) x, shape (..., dof); x = None is the mean trajectory."""
        b, h = self.mean_and_modes(s)
        return b if x is None else b + h @ self._shape_values(x)

    def velocity(self, s, x: ArrayLike | None = None) -> np.ndarray:
        """dp/ds at s."""
        b, h = self.mean_and_modes_derivative(s)
        return b if x is None else b + h @ self._shape_values(x)

    def _channels(self, s, derivative: bool) -> np.ndarray:
        s = np.asarray(s, dtype=float)
        knots, h = self.knots, np.diff(self.knots)
        i = np.clip(np.searchsorted(knots, s, side="right") - 1, 0, knots.size - 2)
        u = np.clip((s - knots[i]) / h[i], 0.0, 1.0)[..., None]
        a, b, c = (self.coefficients[i, k] for k in range(3))
        if derivative:
            inside = ((s >= knots[0]) & (s <= knots[-1]))[..., None]
            return inside * (a + 2 * b * u + 3 * c * u**2) / h[i][..., None]
        return self.start[i] + a * u + b * u**2 + c * u**3

    def _split(self, channels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        shaped = channels.reshape(channels.shape[:-1] + (1 + self.n_modes, self.dof))
        return shaped[..., 0, :], np.swapaxes(shaped[..., 1:, :], -1, -2)

    def _shape_values(self, x) -> np.ndarray:
        x = np.asarray(x, dtype=float).reshape(-1)
        if x.size != self.n_modes:
            raise SpecError(f"trajectory model: expected {self.n_modes} shape parameters, got {x.size}")
        return x

    # --- expressions ----------------------------------------------------------------------------
    def components(self, s, x: Sequence | None = None) -> list[Double]:
        """p(s, x) as one Double expression per dof; s and the x_j are Double expressions or numbers."""
        shape = self._shape_expressions(x)
        progress = as_double(s, "trajectory progress s")
        operands = [progress, *shape]
        if progress.is_constant():
            b, h = self.mean_and_modes(float(progress.value()))
            mean, modes = ca.DM(b), ca.DM(h)
        else:
            channels = self._channel_graph(progress.sx)
            mean = channels[: self.dof]
            modes = ca.reshape(channels[self.dof:], self.dof, self.n_modes)
        p = mean + ca.mtimes(modes, ca.vertcat(*(e.sx for e in shape))) if shape else ca.SX(mean)
        return [wrap(Double, p[d], *operands) for d in range(self.dof)]

    def vector(self, s, x: Sequence | None = None) -> Vector:
        """p(s, x) as a Vector expression (the model must have 3 dof, e.g. Cartesian positions)."""
        if self.dof != 3:
            raise SpecError(f"trajectory model: a Vector needs 3 degrees of freedom, the model has {self.dof}")
        shape = self._shape_expressions(x)
        parts = self.components(s, shape)
        return wrap(Vector, ca.vertcat(*(p.sx for p in parts)), *parts)

    def expression(self, s, x: Sequence | None = None) -> Vector | list[Double]:
        """A Vector for 3 dof, else the list of components."""
        return self.vector(s, x) if self.dof == 3 else self.components(s, x)

    def _shape_expressions(self, x) -> list[Double]:
        if x is None:
            return [Double(0.0)] * self.n_modes
        x = list(x)
        if len(x) != self.n_modes:
            raise SpecError(f"trajectory model: expected {self.n_modes} shape parameters, got {len(x)}")
        return [as_double(e, f"shape parameter {j + 1}") for j, e in enumerate(x)]

    def _channel_graph(self, s: ca.SX) -> ca.SX:
        """All channels at the symbolic progress s: y_0 + C [u; u^2; u^3] (see the module docstring)."""
        h = np.diff(self.knots)
        u = ca.fmin(ca.fmax((s - ca.DM(self.knots[:-1])) / ca.DM(h), 0.0), 1.0)
        basis = ca.vertcat(u, u * u, u * u * u)
        matrix = np.concatenate([self.coefficients[:, k, :] for k in range(3)], axis=0).T
        return ca.DM(self.start[0]) + ca.mtimes(ca.DM(matrix), basis)


def _prepared(demos: list, n_points: int, path_length: bool) -> DemonstrationSet:
    """New demonstrations on the grid (prepare wants two or more: a single one goes in twice, the copy dropped)."""
    if not demos:
        raise SpecError("refit: no new demonstration")
    prepared = prepare(demos * 2 if len(demos) == 1 else demos, n_points, path_length)
    keep = len(demos)
    return DemonstrationSet(prepared.s, prepared.samples[:keep], prepared.durations[:keep], path_length)


def _coefficients(knots: np.ndarray, values: np.ndarray, method: str) -> np.ndarray:
    """(N - 1, 3, channels): a, b, c of each interval's polynomial in u."""
    h = np.diff(knots)[:, None]
    dy = np.diff(values, axis=0)
    if method == "linear":
        zero = np.zeros_like(dy)
        return np.stack([dy, zero, zero], axis=1)
    from scipy.interpolate import CubicSpline  # imported when a model is built: Lua specs load faster

    slopes = CubicSpline(knots, values, axis=0, bc_type="not-a-knot")(knots, 1)
    m0, m1 = h * slopes[:-1], h * slopes[1:]
    return np.stack([m0, 3 * dy - 2 * m0 - m1, m0 + m1 - 2 * dy], axis=1)
