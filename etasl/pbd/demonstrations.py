"""Demonstrated trajectories: checked arrays, normalized to a progress variable, resampled and stacked.

A demonstration is a time array ``t`` (K,) and a position array (K x dof). Its start and end are
known, so time is scaled to a progress variable

    s(t) = (t - t_0) / (t_end - t_0)   in [0, 1],

or, optionally, renormalized to path length,

    s(t) = L(t) / L(t_end),   L(t) = sum of |p_{k+1} - p_k| up to t,

which removes the variation in timing along the path (and with it every information on timing).
Each demonstration is then sampled at N points s_k = k / (N - 1) by linear interpolation and the
degrees of freedom are stacked **dof-major**, one after the other:

    f = [ p_1(s_0) ... p_1(s_{N-1}),  p_2(s_0) ... p_2(s_{N-1}),  ...,  p_dof(s_0) ... p_dof(s_{N-1}) ]

so entry ``d * N + k`` of f is dof d at sample k (:func:`stack` and :func:`unstack`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike

from ..errors import SpecError

MIN_DEMONSTRATIONS = 2
DEFAULT_POINTS = 50


@dataclass(frozen=True)
class Demonstration:
    """One demonstrated trajectory: strictly increasing times (K,) and positions (K x dof)."""

    time: np.ndarray
    positions: np.ndarray

    @property
    def dof(self) -> int:
        return self.positions.shape[1]

    @property
    def duration(self) -> float:
        return float(self.time[-1] - self.time[0])

    def progress(self, path_length: bool = False) -> np.ndarray:
        """s at each sample: normalized time, or normalized path length."""
        if not path_length:
            return (self.time - self.time[0]) / self.duration
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(self.positions, axis=0), axis=1))])
        return arc / arc[-1]

    def resample(self, s: np.ndarray, path_length: bool = False) -> np.ndarray:
        """Positions at the progress values s (len(s) x dof), linear interpolation."""
        progress, positions = self.progress(path_length), self.positions
        if path_length:  # drop samples that do not advance along the path (np.interp needs increasing s)
            keep = np.concatenate([[True], np.diff(progress) > 1e-12])
            keep[-1] = True
            progress, positions = progress[keep], positions[keep]
            progress[-1] = 1.0
        return np.column_stack([np.interp(s, progress, positions[:, d]) for d in range(self.dof)])


def demonstration(time: ArrayLike, positions: ArrayLike, index: int | None = None) -> Demonstration:
    """A checked demonstration; ``positions`` is (K x dof) or, for one dof, (K,)."""
    where = "demonstration" if index is None else f"demonstration {index}"
    t = np.asarray(time, dtype=float)
    p = np.asarray(positions, dtype=float)
    if p.ndim == 1:
        p = p[:, None]
    if t.ndim != 1 or p.ndim != 2:
        raise SpecError(f"{where}: time must be 1-D and positions samples x dof, got shapes {t.shape} and {p.shape}")
    if t.size < 2 or p.shape[0] != t.size:
        raise SpecError(f"{where}: needs at least 2 samples and one time per sample; "
                        f"got {t.size} times and {p.shape[0]} samples")
    if p.shape[1] < 1:
        raise SpecError(f"{where}: positions have no degree of freedom")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(p))):
        raise SpecError(f"{where}: time or positions contain NaN or infinite values")
    steps = np.diff(t)
    if np.any(steps <= 0):
        k = int(np.argmax(steps <= 0))
        raise SpecError(f"{where}: time must be strictly increasing; t[{k}] = {t[k]} and t[{k + 1}] = {t[k + 1]}")
    return Demonstration(t, p)


@dataclass(frozen=True)
class DemonstrationSet:
    """A population of demonstrations resampled on one progress grid.

    ``s`` (N,) the grid, ``samples`` (n_demos x N x dof), ``durations`` (n_demos,) in seconds.
    """

    s: np.ndarray
    samples: np.ndarray
    durations: np.ndarray
    path_length: bool = False

    @property
    def n_demonstrations(self) -> int:
        return self.samples.shape[0]

    @property
    def n_points(self) -> int:
        return self.samples.shape[1]

    @property
    def dof(self) -> int:
        return self.samples.shape[2]

    def vectors(self) -> np.ndarray:
        """One stacked (dof-major) vector per demonstration: n_demos x (N * dof)."""
        return np.stack([stack(sample) for sample in self.samples])


def prepare(demonstrations: Sequence[Demonstration | tuple], n_points: int = DEFAULT_POINTS,
            path_length: bool = False) -> DemonstrationSet:
    """Checks a population, normalizes each to s in [0, 1] and resamples it at ``n_points`` values of s.

    Items are :class:`Demonstration` or ``(time, positions)`` pairs. Needs at least 2 demonstrations of
    the same dof; ``path_length`` renormalizes s to path length (each path must have a length).
    """
    demos = [d if isinstance(d, Demonstration) else _from_pair(d, i) for i, d in enumerate(demonstrations)]
    if len(demos) < MIN_DEMONSTRATIONS:
        raise SpecError(f"programming by demonstration needs at least {MIN_DEMONSTRATIONS} demonstrations, "
                        f"got {len(demos)}")
    if isinstance(n_points, bool) or not isinstance(n_points, (int, np.integer)) or n_points < 2:
        raise SpecError(f"n_points = {n_points!r} must be an integer >= 2")
    dofs = {d.dof for d in demos}
    if len(dofs) > 1:
        listing = ", ".join(f"{i}: {d.dof}" for i, d in enumerate(demos))
        raise SpecError(f"the demonstrations have different numbers of degrees of freedom ({listing})")
    if path_length:
        for i, d in enumerate(demos):
            if np.linalg.norm(np.diff(d.positions, axis=0), axis=1).sum() <= 0:
                raise SpecError(f"demonstration {i}: has zero path length; it cannot be normalized to path length")
    s = np.linspace(0.0, 1.0, int(n_points))
    samples = np.stack([d.resample(s, path_length) for d in demos])
    durations = np.array([d.duration for d in demos])
    return DemonstrationSet(s, samples, durations, path_length)


def _from_pair(item: tuple, index: int) -> Demonstration:
    if isinstance(item, Demonstration):
        return item
    try:
        time, positions = item
    except (TypeError, ValueError):
        raise SpecError(f"demonstration {index}: expected a Demonstration or a (time, positions) pair") from None
    return demonstration(time, positions, index)


def stack(samples: np.ndarray) -> np.ndarray:
    """(N x dof) samples -> the dof-major vector [dof 0 at all s, dof 1 at all s, ...]."""
    return np.asarray(samples, dtype=float).T.reshape(-1)


def unstack(vector: np.ndarray, dof: int) -> np.ndarray:
    """The inverse of :func:`stack`: a vector (N * dof,) -> samples (N x dof)."""
    vector = np.asarray(vector, dtype=float)
    if vector.size % dof:
        raise SpecError(f"a vector of {vector.size} entries cannot hold {dof} degrees of freedom")
    return vector.reshape(dof, -1).T


def stacked_indices(points: Sequence[int] | np.ndarray, n_points: int, dof: int) -> np.ndarray:
    """The entries of a stacked vector that hold the given sample indices, for every dof."""
    points = np.asarray(points, dtype=int).reshape(-1)
    return (np.arange(dof)[:, None] * n_points + points[None, :]).reshape(-1)
