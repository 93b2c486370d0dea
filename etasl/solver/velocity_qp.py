"""Assembles the QP of one tick from a compiled problem's views and solves it with a backend."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .formulation import CompiledProblem
from .qp import QPBackend, QPResult, QPStatus, diagnose_infeasible


@dataclass(frozen=True)
class VelocitySolution:
    """The decision velocities (one per problem column), or the reason there are none."""

    velocities: np.ndarray
    result: QPResult
    conflicting: tuple[str, ...] = ()


def objective(p: CompiledProblem, mu: float) -> tuple[np.ndarray, np.ndarray]:
    """(H, g) over x = (column velocities, soft inequality slacks):

    H = mu W_var + J_eq^T (W_eq + mu) J_eq, and diag(W_ineq + mu) on the slacks;  g = -J_eq^T (W_eq + mu) b_eq.
    """
    n, mi = len(p.columns), p.ineq.size
    weighted = p.J_eq * (p.w_eq + mu)[:, None]
    hx = p.J_eq.T @ weighted
    hx.flat[:: n + 1] += mu * p.var_weight
    g = np.zeros(n + mi)
    g[:n] = -(weighted.T @ p.b_eq)
    if mi == 0:
        return hx, g
    H = np.zeros((n + mi, n + mi))
    H[:n, :n] = hx
    H.flat[n * (n + mi + 1)::n + mi + 1] = p.w_ineq + mu
    return H, g


def solve_velocities(p: CompiledProblem, backend: QPBackend, mu: float) -> VelocitySolution:
    if p.n_variables == 0:  # nothing to move (no active constraint uses a variable)
        return VelocitySolution(np.zeros(0), QPResult(np.zeros(0), QPStatus.SOLVED, 0))
    H, g = objective(p, mu)
    result = backend.solve_stacked(H, g, p.A, p.lower, p.upper)
    n = len(p.columns)
    if result.ok:
        return VelocitySolution(result.x[:n], result)
    return VelocitySolution(np.zeros(n), result, _conflicting_rows(p))


def _conflicting_rows(p: CompiledProblem) -> tuple[str, ...]:
    """Names of the hard rows that an elastic LP has to relax to become feasible."""
    mh, n, nx = p.hard.size, len(p.columns), p.n_variables
    if mh == 0:
        return ()
    try:
        rows = diagnose_infeasible(p.A[:mh, :n], p.lower[nx:nx + mh], p.upper[nx:nx + mh], p.lower[:n], p.upper[:n])
    except (ValueError, RuntimeError):
        return ()
    return tuple(p.hard.names[i] for i in rows)
