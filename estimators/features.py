"""The uncertainty feature variables of each sample time for given uncertainty variables.

With u fixed, the feature variables w_k of different sample times are independent, so one small
Gauss-Newton problem per row is solved, all rows at once (batched in numpy):

    w_k = argmin_w || W_k (h(u_k, w, q_k, t_k) ⊖ z_k) ||^2   over the rows present at k,

with the step delta = -(A_k^T A_k + eps I)^-1 A_k^T r_k, A_k = W_k J_w (eps relative to the largest
diagonal entry keeps rank-deficient rows finite), and per-row step halving. The rank of A_k (by SVD)
is computed on request. Used to start the batch smoother and, with the constraint rows only, to
solve the feature variables under the measurement constraints during simulation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .model import CHUNK, CompiledModel

RANK_RTOL = 1e-9


@dataclass
class FeatureSolution:
    """w (N x n_w), the whitened residual per row (N x m, 0 where absent), the rank of A_k per row."""

    w: np.ndarray
    residual: np.ndarray
    rank: np.ndarray
    iterations: int


def whiten(model: CompiledModel, r: np.ndarray, present: np.ndarray) -> np.ndarray:
    """W r per row (r = h ⊖ z, see :meth:`.model.CompiledModel.evaluate`), zero where a row is absent."""
    if model.diagonal_whitening is not None:
        return np.where(present, r * model.diagonal_whitening, 0.0)
    return np.where(present, r @ model.whitening.T, 0.0)


def whitened(model: CompiledModel, h: np.ndarray, z: np.ndarray, present: np.ndarray) -> np.ndarray:
    """W (h - z) per row, zero where a row is absent: the residual of Double and Vector rows, h from
    ``evaluate`` without Z (a Frame or Rotation row needs ``evaluate(..., Z=z)`` and :func:`whiten`)."""
    return whiten(model, h - z, present)


def whiten_jacobian(model: CompiledModel, jac: np.ndarray, present: np.ndarray) -> np.ndarray:
    """W J per row (N x m x n), zero rows where absent."""
    if model.diagonal_whitening is not None:
        return jac * np.where(present, model.diagonal_whitening, 0.0)[:, :, None]
    return np.einsum("ij,njk->nik", model.whitening, jac) * present[:, :, None]


def gauss_newton_step(a: np.ndarray, r: np.ndarray) -> np.ndarray:
    """-(A_k^T A_k + eps I)^-1 A_k^T r_k for all k (batched)."""
    n, _, n_w = a.shape
    if n_w == 0:
        return np.zeros((n, 0))
    at = a.transpose(0, 2, 1)
    gram = at @ a
    scale = np.max(np.einsum("nii->ni", gram), axis=1, initial=0.0)
    gram += (1e-13 * scale + 1e-300)[:, None, None] * np.eye(n_w)
    return -np.linalg.solve(gram, at @ r[:, :, None])[:, :, 0]


def ranks(a: np.ndarray) -> np.ndarray:
    """rank(A_k) per row (singular values above RANK_RTOL times the largest)."""
    n, _, n_w = a.shape
    if n_w == 0:
        return np.zeros(n, dtype=int)
    s = np.linalg.svd(a, compute_uv=False)
    return np.sum(s > RANK_RTOL * np.maximum(s[:, :1], 1e-300), axis=1)


def solve_features(model: CompiledModel, U: np.ndarray, W0: np.ndarray, Q: np.ndarray, T: np.ndarray,
                   Z: np.ndarray, present: np.ndarray, max_iterations: int = 30, tolerance: float = 1e-12,
                   with_rank: bool = False) -> FeatureSolution:
    """Gauss-Newton on the feature variables of every row (u fixed), with per-row step halving.

    The rows are independent; they are solved in blocks of CHUNK rows (cache-sized work).
    """
    n = T.shape[0]
    U = np.broadcast_to(np.asarray(U, dtype=float), (n, model.n_u))
    W0 = np.asarray(W0, dtype=float).reshape(n, model.n_w)
    parts = [_solve_block(model, U[b], W0[b], Q[b], T[b], Z[b], present[b], max_iterations, tolerance, with_rank)
             for b in (slice(a, min(a + CHUNK, n)) for a in range(0, n, CHUNK))]
    if len(parts) == 1:
        return parts[0]
    return FeatureSolution(np.concatenate([p.w for p in parts]), np.concatenate([p.residual for p in parts]),
                           np.concatenate([p.rank for p in parts]), max(p.iterations for p in parts))


def _solve_block(model: CompiledModel, U: np.ndarray, W0: np.ndarray, Q: np.ndarray, T: np.ndarray,
                 Z: np.ndarray, present: np.ndarray, max_iterations: int, tolerance: float,
                 with_rank: bool) -> FeatureSolution:
    w = np.array(W0, dtype=float)
    h, _, jw = model.evaluate(U, w, Q, T, Z=Z)
    r = whiten(model, h, present)
    iteration = 0
    for iteration in range(1, max_iterations + 1):
        step = gauss_newton_step(whiten_jacobian(model, jw, present), r)
        if model.n_w == 0 or np.max(np.abs(step), initial=0.0) <= tolerance * (1.0 + np.max(np.abs(w), initial=0.0)):
            break
        cost = np.sum(r * r, axis=1)
        w = _corrected_step(model, U, w, step, Q, T, Z, present, cost)
        h, _, jw = model.evaluate(U, w, Q, T, Z=Z)
        r = whiten(model, h, present)
    rank = ranks(whiten_jacobian(model, jw, present)) if with_rank else np.full(T.shape[0], model.n_w)
    return FeatureSolution(w, r, rank, iteration)


def _corrected_step(model: CompiledModel, U, w, step, Q, T, Z, present, cost) -> np.ndarray:
    """w after the step, per row: the full step; where it raises the cost, the full step followed by
    a second Gauss-Newton step from there (a second-order correction: a linear step leaves the
    near-hard constraint rows violated to second order, which alone would force tiny steps); where
    that fails too, the step halved until the cost does not rise."""
    trial = w + step
    h, _, jw = model.evaluate(U, trial, Q, T, Z=Z)
    r = whiten(model, h, present)
    worse = np.sum(r * r, axis=1) > cost * (1 + 1e-12) + 1e-300
    if not worse.any():
        return trial
    corrected = trial + gauss_newton_step(whiten_jacobian(model, jw, present), r)
    (h,) = model.evaluate(U, corrected, Q, T, jacobians=False, Z=Z)
    r = whiten(model, h, present)
    fixed = worse & (np.sum(r * r, axis=1) <= cost * (1 + 1e-12) + 1e-300)
    trial[fixed] = corrected[fixed]
    worse &= ~fixed
    alpha = np.where(worse, 0.5, 1.0)
    for _ in range(11):
        if not worse.any():
            break
        candidate = w + alpha[:, None] * step
        (h,) = model.evaluate(U, candidate, Q, T, jacobians=False, Z=Z)
        r = whiten(model, h, present)
        still = worse & (np.sum(r * r, axis=1) > cost * (1 + 1e-12) + 1e-300)
        done = worse & ~still
        trial[done] = candidate[done]
        worse = still
        alpha = np.where(worse, alpha * 0.5, alpha)
    trial[worse] = (w + alpha[:, None] * step)[worse]
    return trial
