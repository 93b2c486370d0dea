"""The predictive model of a population of trajectories: what a fresh demonstration will look like,
estimated from few demonstrations (benchmarks/pbd_consistency.py measures the choices below).

From n stacked demonstrations f_i (D entries on the progress grid s_0..s_{N-1}, dof-major):

1. Modes. The sample mean b and the leading q eigenvectors U_q and eigenvalues lambda_j of the sample
   covariance, q as in plain pPCA (``n_modes``, ``explained``). A fresh demonstration's coordinate
   z_j = u_j^T (f - b) has, with b and lambda_j estimated from n samples, a Student-t predictive with
   n - 1 degrees of freedom and scale lambda_j (n + 1) / (n - 1) (the unbiased variance, widened by
   the sample mean's own variance 1/n). ``H = U_q diag(sqrt(kappa_{n-1} lambda_j (n + 1) / (n - 1)))``
   is its Gaussian, widened by kappa_nu = (t_nu(Phi(2)) / 2)^2, the variance at which a Gaussian's
   +-2 sigma interval is the t's interval of the same probability (95.45 %); kappa_7 = 1.47.
2. Residual, per time step. The residual a fresh demonstration has outside the modes is measured out
   of sample: demonstration i against the model of the other n - 1 (their mean and modes),
   r_i = (I - U U^T)(f_i - b_(-i)). Its variance entry by entry, (1/n) sum r_i^2, averaged over a
   moving window of progress width ``STEP_WIDTH`` (dof by dof), times kappa_n (the t predictive of a
   variance estimated from n residuals), is the residual variance of each time step: large where the
   demonstrations' start and end points scatter, small where only sensor noise remains.
3. Correlation. The residual of neighbouring time steps is correlated (what the modes miss is smooth
   in the progress): the correlation length l and the white share w of noise.py are chosen by
   leave-one-out cross-validation, the (l, w) of ``CORRELATIONS`` whose model of the other n - 1
   demonstrations gives the left-out ones the largest log-likelihood (steps 1 and 2 on n - 1).

``noise="isotropic"`` (the residual of plain pPCA, sigma^2 I), ``few=False`` (no widening: kappa = 1
and lambda_j unscaled) and ``correlation=None`` (independent time steps) or a fixed (l, w) give the
variants the benchmark compares; ``n_modes="cv"`` chooses q by the same cross-validation.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..errors import SpecError
from .noise import Noise
from .ppca import (
    DEFAULT_EXPLAINED,
    PPCAModel,
    _checked_vectors,
    _choose_modes,
    _noise_floor,
    fix_signs,
    sample_eigen,
)

NOISE_MODELS = ("per-step", "isotropic")
STEP_WIDTH = 0.15  # progress width of the moving average of the per-step residual variance
CORRELATIONS = ((0.0, 1.0),) + tuple((length, white) for length in (0.02, 0.05, 0.1, 0.2) for white in (0.3, 0.5, 0.7))
MIN_VARIANCE = 1e-12  # relative to 1 + mean(b^2): a residual variance is never 0


def student_factor(dof: int) -> float:
    """kappa_nu = (t_nu(Phi(2)) / 2)^2: the Gaussian variance whose +-2 sigma holds the Student-t's 95.45 %."""
    from scipy.stats import norm, t

    return float((t.ppf(norm.cdf(2.0), dof) / 2.0) ** 2)


def fit_predictive(vectors: np.ndarray, knots: ArrayLike, dof: int, n_modes: int | str | None = "auto",
                   explained: float = DEFAULT_EXPLAINED, noise: str = "per-step", few: bool = True,
                   correlation: str | tuple[float, float] | None = "cv") -> PPCAModel:
    """The predictive model of the rows of ``vectors`` (n x D, D = len(knots) * dof), see the module."""
    data = _checked_vectors(vectors)
    knots = np.asarray(knots, dtype=float).reshape(-1)
    if knots.size * dof != data.shape[1]:
        raise SpecError(f"predictive model: {knots.size} knots x {dof} dof does not match vectors of {data.shape[1]}")
    if noise not in NOISE_MODELS:
        raise SpecError(f"predictive model: noise = {noise!r}; valid: {', '.join(NOISE_MODELS)}")
    options: dict[str, Any] = dict(noise=noise, few=few)
    q = _cross_validated_modes(data, knots, dof, options) if n_modes == "cv" else _modes(data, n_modes, explained)
    if correlation == "cv":
        correlation = _cross_validated_correlation(data, knots, dof, q, options) if noise == "per-step" else None
    return _build(data, knots, dof, q, correlation, **options)


def _modes(data: np.ndarray, n_modes, explained: float) -> int:
    mean, eigenvalues, _ = sample_eigen(data)
    floor = _noise_floor(None, eigenvalues, mean, data.shape[1])
    return _choose_modes(n_modes, explained, eigenvalues, floor, *data.shape)


def _build(data: np.ndarray, knots: np.ndarray, dof: int, q: int, correlation, noise: str, few: bool) -> PPCAModel:
    n, dim = data.shape
    mean, eigenvalues, vt = sample_eigen(data)
    scale = (n + 1) / (n - 1) * student_factor(n - 1) if few else 1.0
    modes = fix_signs(vt[:q].T * np.sqrt(eigenvalues[:q] * scale))
    floor = MIN_VARIANCE * (1.0 + float(np.mean(mean**2)))
    if noise == "isotropic":
        variance = np.full(dim, max(float(eigenvalues[q:].sum()) / (dim - q), floor))
        length, white = 0.0, 1.0
    else:
        variance = np.maximum(_smoothed(_out_of_sample_variance(data, q), knots, dof), floor)
        length, white = correlation if correlation is not None else (0.0, 1.0)
    if few:
        variance = variance * student_factor(n)
    return PPCAModel(mean, modes, Noise(variance, float(length), float(white), knots, dof), eigenvalues, n)


def _out_of_sample_variance(data: np.ndarray, q: int) -> np.ndarray:
    """(1/n) sum_i r_i^2, r_i the residual of demonstration i outside the model of the others."""
    n = data.shape[0]
    kept = min(q, n - 2)
    total = np.zeros(data.shape[1])
    for i in range(n):
        others = np.delete(data, i, axis=0)
        mean, _, vt = sample_eigen(others)
        d = data[i] - mean
        u = vt[:kept]
        total += (d - (d @ u.T) @ u) ** 2
    return total / n


def _smoothed(variance: np.ndarray, knots: np.ndarray, dof: int) -> np.ndarray:
    """The moving average over a progress window of STEP_WIDTH, dof by dof (shorter at the ends)."""
    half = STEP_WIDTH / 2.0
    rows = variance.reshape(dof, knots.size)
    inside = np.abs(knots[:, None] - knots[None, :]) <= half + 1e-12
    weights = inside / inside.sum(axis=1, keepdims=True)
    return (rows @ weights.T).reshape(-1)


def _held_out_log_likelihood(data: np.ndarray, knots: np.ndarray, dof: int, q: int, correlations,
                             options: dict) -> np.ndarray:
    """sum over i of log p(f_i | the model of the others), for each (length, white) of ``correlations``."""
    n = data.shape[0]
    scores = np.zeros(len(correlations))
    for i in range(n):
        others = np.delete(data, i, axis=0)
        base = _build(others, knots, dof, min(q, others.shape[0] - 1), None, **options)
        for k, (length, white) in enumerate(correlations):
            model = replace(base, noise=replace(base.noise, length=length, white=white))
            scores[k] += float(model.log_likelihood(data[i]))
    return scores


def _cross_validated_correlation(data: np.ndarray, knots: np.ndarray, dof: int, q: int, options: dict):
    if data.shape[0] < 3:
        return None  # the held-out model would have one demonstration: no residual to measure
    scores = _held_out_log_likelihood(data, knots, dof, q, CORRELATIONS, options)
    return CORRELATIONS[int(np.argmax(scores))]


def _cross_validated_modes(data: np.ndarray, knots: np.ndarray, dof: int, options: dict) -> int:
    """The q in 0 .. n - 2 whose held-out log-likelihood (independent time steps) is largest."""
    n = data.shape[0]
    if n < 3:
        return min(1, n - 1)
    candidates = range(0, n - 1)
    scores = [float(_held_out_log_likelihood(data, knots, dof, q, ((0.0, 1.0),), options)[0]) for q in candidates]
    return int(np.argmax(scores))


__all__ = ["CORRELATIONS", "NOISE_MODELS", "STEP_WIDTH", "fit_predictive", "student_factor"]
