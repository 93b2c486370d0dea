"""The residual of a trajectory model: what its modes leave of a demonstration, eps in f = b + H x + eps.

The residual of the stacked vector f (entry i = d * N + k: dof d at knot s_k, see demonstrations.py) is
eps ~ N(0, Sigma) with

    Sigma[i, j] = a_i a_j ( w [i = j] + (1 - w) [d_i = d_j] exp(-(s_k(i) - s_k(j))^2 / (2 l^2)) ),

a_i^2 = ``variance[i]`` the variance of entry i, ``length`` l the correlation length in progress (l = 0:
uncorrelated entries, Sigma = diag(variance)) and ``white`` w in (0, 1] the share of each entry's
variance that is independent of its neighbours. Plain pPCA has the isotropic residual:
variance[i] = sigma^2 for every entry and l = 0.

Between the knots (an executed sample at any progress s) the standard deviation a_d(s) is interpolated
linearly in s, dof by dof; :meth:`Noise.covariance_at` gives Sigma for samples at progress values s_k.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike

from ..errors import SpecError


@dataclass(frozen=True)
class Noise:
    """The residual covariance of a trajectory vector: per-entry variance, correlation length and white share."""

    variance: np.ndarray
    length: float = 0.0
    white: float = 1.0
    knots: np.ndarray | None = None
    dof: int = 1

    def __post_init__(self) -> None:
        variance = np.asarray(self.variance, dtype=float).reshape(-1)
        if variance.size == 0 or not (np.all(np.isfinite(variance)) and np.all(variance > 0)):
            raise SpecError("noise: the variances must be finite and > 0")
        if not (np.isfinite(self.length) and self.length >= 0):
            raise SpecError(f"noise: length = {self.length} must be a finite number >= 0")
        if not (np.isfinite(self.white) and 0.0 < self.white <= 1.0):
            raise SpecError(f"noise: white = {self.white} must be in (0, 1]")
        object.__setattr__(self, "variance", variance)
        if self.knots is not None:
            knots = np.asarray(self.knots, dtype=float).reshape(-1)
            if knots.size * self.dof != variance.size:
                raise SpecError(f"noise: {variance.size} variances for {knots.size} knots x {self.dof} dof")
            object.__setattr__(self, "knots", knots)
        elif not self.diagonal:
            raise SpecError("noise: a correlated residual needs the progress grid (knots)")

    @classmethod
    def isotropic(cls, variance: float, dimension: int) -> "Noise":
        return cls(np.full(int(dimension), float(variance)))

    @property
    def dimension(self) -> int:
        return self.variance.size

    @property
    def diagonal(self) -> bool:
        """True when the entries are independent (Sigma is diagonal)."""
        return self.length == 0.0 or self.white == 1.0

    @property
    def isotropic_variance(self) -> float | None:
        """sigma^2 when the residual is isotropic (one variance, uncorrelated), else None."""
        return float(self.variance[0]) if self.diagonal and np.all(self.variance == self.variance[0]) else None

    def covariance(self, indices: Sequence[int] | np.ndarray | None = None) -> np.ndarray:
        """Sigma restricted to the entries ``indices`` (all when None), dense."""
        idx = np.arange(self.dimension) if indices is None else np.asarray(indices, dtype=int).reshape(-1)
        std = np.sqrt(self.variance[idx])
        if self.diagonal:
            return np.diag(std**2)
        assert self.knots is not None  # a correlated residual has its knots (checked when made)
        n = self.knots.size
        return self._correlated(std, self.knots[idx % n], idx // n)

    def covariance_at(self, s: ArrayLike) -> np.ndarray:
        """Sigma of samples of every dof at progress values s (K,), in sample-major order (k, d):
        entry k * dof + d; the standard deviations interpolated between the knots."""
        s = np.asarray(s, dtype=float).reshape(-1)
        std = self.std_at(s).reshape(-1)  # (K, dof) -> sample-major
        if self.diagonal:
            return np.diag(std**2)
        return self._correlated(std, np.repeat(s, self.dof), np.tile(np.arange(self.dof), s.size))

    def std_at(self, s: np.ndarray) -> np.ndarray:
        """a_d(s): (K, dof) standard deviations at progress values s (clamped to the grid)."""
        s = np.asarray(s, dtype=float).reshape(-1)
        if self.knots is None:
            raise SpecError("noise: values between the knots need the progress grid (knots)")
        per_dof = np.sqrt(self.variance).reshape(self.dof, -1)
        return np.column_stack([np.interp(s, self.knots, row) for row in per_dof])

    def _correlated(self, std: np.ndarray, s: np.ndarray, dof: np.ndarray) -> np.ndarray:
        same = dof[:, None] == dof[None, :]
        smooth = np.exp(-0.5 * ((s[:, None] - s[None, :]) / self.length) ** 2) * same
        correlation = (1.0 - self.white) * smooth + self.white * np.eye(std.size)
        return std[:, None] * correlation * std[None, :]
