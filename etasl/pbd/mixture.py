"""Demonstrations in two groups: a mixture of two trajectory models (the seed's section 5: a population
that passes an obstacle on the left and on the right is two groups, and "the trajectory supervisor can
still choose between these two groups").

Fitting (:func:`fit_mixture`): the stacked demonstrations are split in two by 2-means (started from
the two demonstrations farthest apart, the assignment iterated to a fixed point). Whether two groups
describe them better than one is decided by leave-one-out cross-validation in the space of the
population's modes (where groups differ; the residual of 150 dimensions would decide on how well
few demonstrations estimate it): each demonstration's coordinates z = U_q^T (f - b) on the leading
modes of the others (q as in pPCA), its log-likelihood under one Gaussian of the others' coordinates
against under the mixture of their two groups (split again without it; the groups' means, the pooled
within-group covariance, weights their shares), summed over the demonstrations. Each group needs
``MIN_GROUP`` demonstrations. The groups are then fitted as TrajectoryModel.fit does, each its own model.

Following: the DemonstratedTrajectory of a mixture is p(s, x) = sum_k c_k p_k(s, x), the c_k input
channels (``<name>:component_k``), one of them 1; the Supervisor (supervisor.py) keeps at 1 the
component whose prior predictive gives the executed part the largest posterior probability. A
discrete choice, not a weighting: the weighted mean of a group passing left of an obstacle and one
passing right goes through the obstacle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import SpecError
from .demonstrations import DemonstrationSet, unstack
from .ppca import DEFAULT_EXPLAINED, sample_eigen
from .predictive import _modes
from .trajectory import TrajectoryModel, _prepared

MIN_GROUP = 3


@dataclass(frozen=True)
class TrajectoryMixture:
    """Trajectory models of the groups of a population on one progress grid, and their weights."""

    components: tuple[TrajectoryModel, ...]
    weights: np.ndarray

    def __post_init__(self) -> None:
        weights = np.asarray(self.weights, dtype=float).reshape(-1)
        if len(self.components) < 2 or weights.size != len(self.components):
            raise SpecError("trajectory mixture: needs two or more components and one weight each")
        if not (np.all(weights > 0) and abs(weights.sum() - 1.0) < 1e-9):
            raise SpecError("trajectory mixture: the weights must be > 0 and sum to 1")
        first = self.components[0]
        if any(c.dof != first.dof or not np.array_equal(c.knots, first.knots) for c in self.components):
            raise SpecError("trajectory mixture: the components need the same dof and progress grid")
        object.__setattr__(self, "components", tuple(self.components))
        object.__setattr__(self, "weights", weights)

    @property
    def n_components(self) -> int:
        return len(self.components)

    @property
    def dof(self) -> int:
        return self.components[0].dof

    @property
    def n_modes(self) -> int:
        """The shape parameters a task declares: as many as the component with the most modes."""
        return max(c.n_modes for c in self.components)

    def refit(self, demonstrations) -> "TrajectoryModel | TrajectoryMixture":
        """The fit of the groups' demonstrations and new ones, grouped again (the new ones may join a
        group, or make one group fit better than two)."""
        first, record = self.components[0], self.components[0].record
        if record is None or any(c.record is None for c in self.components):
            raise SpecError("trajectory mixture: a group does not hold its demonstrations, so it cannot be refitted")
        new = _prepared(list(demonstrations), first.n_points, record.path_length)
        if new.dof != first.dof:
            raise SpecError(f"refit: the new demonstrations have {new.dof} dof, the model {first.dof}")
        old = [_demonstrations_of(c) for c in self.components]
        both = DemonstrationSet(first.knots, np.concatenate([d.samples for d in old] + [new.samples]),
                                np.concatenate([d.durations for d in old] + [new.durations]), record.path_length)
        return fit_mixture(both, record.n_modes, record.explained, first.method)


def _demonstrations_of(model: TrajectoryModel) -> DemonstrationSet:
    """The demonstrations a model was fitted to (durations 1 s where it kept none)."""
    assert model.record is not None
    vectors = model.record.vectors
    durations = model.durations if model.durations is not None else np.ones(vectors.shape[0])
    return DemonstrationSet(model.knots, np.stack([unstack(v, model.dof) for v in vectors]), durations,
                            model.record.path_length)


def fit_mixture(demonstrations: DemonstrationSet, n_modes: int | str | None = "auto",
                explained: float = DEFAULT_EXPLAINED, method: str = "cubic") -> TrajectoryModel | TrajectoryMixture:
    """One model of the demonstrations, or the mixture of their two groups when cross-validation
    prefers it (see the module)."""
    vectors = demonstrations.vectors()
    n = vectors.shape[0]
    labels = two_means(vectors)
    if labels is None or (_held_out(demonstrations, True, explained) <= _held_out(demonstrations, False, explained)):
        return TrajectoryModel.fit(demonstrations, n_modes, explained, method)
    groups = [np.flatnonzero(labels == k) for k in (0, 1)]
    components = tuple(TrajectoryModel.fit(_subset(demonstrations, g), n_modes, explained, method) for g in groups)
    return TrajectoryMixture(components, np.array([g.size / n for g in groups]))


def two_means(vectors: np.ndarray) -> np.ndarray | None:
    """Labels 0/1 of the 2-means split (deterministic), or None when a group would have fewer than
    MIN_GROUP vectors."""
    if vectors.shape[0] < 2 * MIN_GROUP:
        return None
    distances = np.linalg.norm(vectors[:, None, :] - vectors[None, :, :], axis=2)
    i, j = np.unravel_index(np.argmax(distances), distances.shape)
    labels = _nearest(vectors, vectors[[i, j]])  # i and j start the groups: neither is empty
    for _ in range(100):
        new = _nearest(vectors, np.stack([vectors[labels == k].mean(axis=0) for k in (0, 1)]))
        if np.array_equal(new, labels) or np.bincount(new, minlength=2).min() == 0:
            break
        labels = new
    counts = np.bincount(labels, minlength=2)
    return labels if counts.min() >= MIN_GROUP else None


def _nearest(vectors: np.ndarray, centres: np.ndarray) -> np.ndarray:
    return np.argmin(np.linalg.norm(vectors[:, None, :] - centres[None], axis=2), axis=1)


def _held_out(demos: DemonstrationSet, two_groups: bool, explained: float = DEFAULT_EXPLAINED) -> float:
    """sum_i log p(z_i | the others' coordinates): one Gaussian, or the mixture of the others' two groups."""
    vectors = demos.vectors()
    total = 0.0
    for i in range(vectors.shape[0]):
        others = np.delete(vectors, i, axis=0)
        mean, eigenvalues, vt = sample_eigen(others)
        q = max(1, _modes(others, "auto", explained))
        z, zi = (others - mean) @ vt[:q].T, (vectors[i] - mean) @ vt[:q].T
        if not two_groups:
            total += _log_normal(zi, z.mean(axis=0), np.cov(z.T, ddof=1).reshape(q, q))
            continue
        labels = two_means(others)
        if labels is None:
            return -np.inf
        centres = [z[labels == k].mean(axis=0) for k in (0, 1)]
        within = np.concatenate([z[labels == k] - centres[k] for k in (0, 1)])
        pooled = within.T @ within / (within.shape[0] - 2)
        total += float(np.logaddexp(*(np.log(np.mean(labels == k)) + _log_normal(zi, centres[k], pooled)
                                      for k in (0, 1))))
    return total


def _log_normal(x: np.ndarray, mean: np.ndarray, covariance: np.ndarray) -> float:
    covariance = covariance + 1e-12 * (1.0 + np.trace(covariance)) * np.eye(covariance.shape[0])
    sign, logdet = np.linalg.slogdet(2 * np.pi * covariance)
    d = x - mean
    return float(-0.5 * (d @ np.linalg.solve(covariance, d) + logdet))


def _subset(demos: DemonstrationSet, index: np.ndarray) -> DemonstrationSet:
    return DemonstrationSet(demos.s, demos.samples[index], demos.durations[index], demos.path_length)
