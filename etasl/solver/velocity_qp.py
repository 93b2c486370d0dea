"""Solves the QP of one tick, read from a compiled problem's views, with a backend."""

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


def solve_velocities(p: CompiledProblem, backend: QPBackend) -> VelocitySolution:
    if p.n_variables == 0:  # nothing to move (no active constraint uses a variable)
        return VelocitySolution(np.zeros(0), QPResult(np.zeros(0), QPStatus.SOLVED, 0))
    result = backend.solve_stacked(p.H, p.g, p.A, p.lower, p.upper)
    n = len(p.columns)
    if result.ok:
        solution = _new(VelocitySolution)  # as VelocitySolution(x, result), without the frozen __init__
        solution.__dict__.update(velocities=result.x[:n], result=result, conflicting=())
        return solution
    return VelocitySolution(np.zeros(n), result, _conflicting_rows(p))


_new = object.__new__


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
