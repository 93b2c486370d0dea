"""Assembles the QP of one tick from a compiled problem's views and solves it with a backend."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .formulation import CompiledProblem
from .qp import QPBackend, QPResult, diagnose_infeasible


@dataclass(frozen=True)
class VelocitySolution:
    """The decision velocities (one per problem column), or the reason there are none."""

    velocities: np.ndarray
    result: QPResult
    conflicting: tuple[str, ...] = ()


def assemble(p: CompiledProblem, mu: float):
    """(H, g, A, lbA, ubA, lb, ub) over x = (column velocities, soft inequality slacks).

    H = mu W_var + J_eq^T (W_eq + mu) J_eq (+ diag(W_ineq + mu) on the slacks),  g = -J_eq^T (W_eq + mu) b_eq.
    """
    n, mi, mh = len(p.columns), p.ineq.size, p.hard.size
    eq_weight = p.w_eq + mu
    weighted = p.J_eq.T * eq_weight
    H = np.zeros((n + mi, n + mi))
    H[:n, :n] = weighted @ p.J_eq
    H[np.arange(n), np.arange(n)] += mu * p.var_weight
    H[np.arange(n, n + mi), np.arange(n, n + mi)] = p.w_ineq + mu
    g = np.zeros(n + mi)
    g[:n] = -(weighted @ p.b_eq)
    A = np.zeros((mh + mi, n + mi))
    A[:mh, :n] = p.A_hard
    A[mh:, :n] = p.J_ineq
    A[np.arange(mh, mh + mi), np.arange(n, n + mi)] = 1.0
    lbA = np.concatenate([p.lower_hard, p.lower_ineq])
    ubA = np.concatenate([p.upper_hard, p.upper_ineq])
    lb = np.concatenate([p.box_lower, np.full(mi, -np.inf)])
    ub = np.concatenate([p.box_upper, np.full(mi, np.inf)])
    return H, g, A, lbA, ubA, lb, ub


def solve_velocities(p: CompiledProblem, backend: QPBackend, mu: float) -> VelocitySolution:
    H, g, A, lbA, ubA, lb, ub = assemble(p, mu)
    result = backend.solve(H, g, A, lbA, ubA, lb, ub)
    n = len(p.columns)
    if result.ok:
        return VelocitySolution(result.x[:n], result)
    return VelocitySolution(np.zeros(n), result, _conflicting_rows(p, A, lbA, ubA, lb, ub))


def _conflicting_rows(p: CompiledProblem, A, lbA, ubA, lb, ub) -> tuple[str, ...]:
    """Names of the hard rows that an elastic LP has to relax to become feasible."""
    mh = p.hard.size
    if mh == 0:
        return ()
    n = len(p.columns)
    try:
        rows = diagnose_infeasible(A[:mh, :n], lbA[:mh], ubA[:mh], lb[:n], ub[:n])
    except (ValueError, RuntimeError):
        return ()
    return tuple(p.hard.names[i] for i in rows)
