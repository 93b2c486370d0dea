"""Dense convex QP backends for the velocity-resolved controller.

Every backend solves the same problem::

    minimize    ½ xᵀ H x + gᵀ x
    subject to  lbA ≤ A x ≤ ubA      (m general rows)
                lb  ≤   x ≤ ub       (n simple bounds)

with H symmetric positive definite (the controller always regularizes).
A side equal to ±inf is absent; a row with lbA == ubA is an equality.
Bounds whose magnitude is at least :data:`INFINITE_BOUND` are treated as
absent too, because interior-point solvers slow down badly on huge finite
bounds.

A backend keeps its solver workspace between calls: while the problem
dimensions stay the same it updates the data in place (and an active-set
solver warm-starts from the previous active set); a change of dimensions
sets the solver up afresh.
"""

from __future__ import annotations

import abc
import enum
import functools
import math
from dataclasses import dataclass
from typing import Any, ClassVar

import daqp
import numpy as np
import piqp
from numpy.typing import ArrayLike
from scipy.optimize import linprog

__all__ = [
    "BACKENDS",
    "INFINITE_BOUND",
    "DaqpBackend",
    "PiqpBackend",
    "QPBackend",
    "QPResult",
    "QPStatus",
    "diagnose_infeasible",
    "make_backend",
]

INFINITE_BOUND = 1e20
"""Bounds with ``|b| >= INFINITE_BOUND`` are absent (mapped to ±inf)."""


class QPStatus(enum.Enum):
    """Outcome of one QP solve."""

    SOLVED = "solved"
    INFEASIBLE = "infeasible"
    FAILED = "failed"  # numerical trouble, iteration limit, bad input


@dataclass(frozen=True)
class QPResult:
    """Solution of one QP.

    ``x`` is always finite: when the solve did not succeed it is the zero
    vector (for a velocity controller: stand still) and ``message`` carries
    the solver's own exit flag or status text.
    """

    x: np.ndarray
    status: QPStatus
    iterations: int
    message: str = ""

    @property
    def ok(self) -> bool:
        return self.status is QPStatus.SOLVED


@dataclass(frozen=True, slots=True)
class _Problem:
    """Validated, owned, C-contiguous float64 copy of one QP.

    The bounds are stored stacked, ``lower = [lb; lbA]`` and
    ``upper = [ub; ubA]``, which is exactly DAQP's layout.
    """

    H: np.ndarray
    g: np.ndarray
    A: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    equality: np.ndarray  # mask of the rows with lbA == ubA (finite)

    @property
    def n(self) -> int:
        return self.g.shape[0]

    @property
    def m(self) -> int:
        return self.A.shape[0]

    @property
    def lb(self) -> np.ndarray:
        return self.lower[: self.n]

    @property
    def ub(self) -> np.ndarray:
        return self.upper[: self.n]

    @property
    def lbA(self) -> np.ndarray:
        return self.lower[self.n :]

    @property
    def ubA(self) -> np.ndarray:
        return self.upper[self.n :]


def _owned(a: ArrayLike, shape: tuple[int, ...], name: str) -> np.ndarray:
    # Always copy: the caller may reuse and overwrite its buffers between ticks.
    arr = np.array(a, dtype=np.float64, order="C", copy=True)
    if arr.shape != shape:
        raise ValueError(f"{name} has shape {arr.shape}, expected {shape}")
    return arr


def _stacked_bounds(parts: dict[str, ArrayLike],
                    shapes: tuple[tuple[int, ...], ...]) -> np.ndarray:
    for (name, value), shape in zip(parts.items(), shapes):
        if np.shape(value) != shape:
            raise ValueError(f"{name} has shape {np.shape(value)}, expected {shape}")
    return np.concatenate(tuple(parts.values()), dtype=np.float64)


def _infinite_if_huge(bounds: np.ndarray) -> np.ndarray:
    """Copy of ``bounds`` with |b| >= INFINITE_BOUND replaced by ±inf."""
    bounds = bounds.copy()
    bounds[np.abs(bounds) >= INFINITE_BOUND] *= np.inf  # keeps the sign
    return bounds


def _problem(H: ArrayLike, g: ArrayLike, A: ArrayLike, lbA: ArrayLike,
             ubA: ArrayLike, lb: ArrayLike, ub: ArrayLike) -> _Problem:
    g = _owned(g, (np.size(g),), "g")
    n = g.shape[0]
    A = np.asarray(A, dtype=np.float64)
    if A.size == 0:
        A = A.reshape(0, n)  # "no rows" may arrive as [] or shape (0,)
    if A.ndim != 2:
        raise ValueError(f"A must be 2-D, got shape {A.shape}")
    m = A.shape[0]
    lower = _stacked_bounds({"lb": lb, "lbA": lbA}, ((n,), (m,)))
    upper = _stacked_bounds({"ub": ub, "ubA": ubA}, ((n,), (m,)))
    return _Problem(
        H=_owned(H, (n, n), "H"),
        g=g,
        A=_owned(A, (m, n), "A"),
        lower=lower,
        upper=upper,
        equality=(lower[n:] == upper[n:]) & np.isfinite(upper[n:]),
    )


def _non_finite_input(p: _Problem) -> str | None:
    # A sum is the cheap finiteness test. A NaN bound must be caught here:
    # the solvers' comparisons would silently ignore it.
    if not np.isfinite(p.H.sum() + p.g.sum() + p.A.sum()):
        return "non-finite entries in H, g or A"
    if np.isnan(np.minimum(p.lower, p.upper)).any():  # minimum propagates NaN
        return "NaN entries in the bounds"
    return None


class QPBackend(abc.ABC):
    """A QP solver that keeps its workspace between calls."""

    name: ClassVar[str]

    def solve(self, H: ArrayLike, g: ArrayLike, A: ArrayLike, lbA: ArrayLike,
              ubA: ArrayLike, lb: ArrayLike, ub: ArrayLike) -> QPResult:
        """Solve the QP in the module docstring; never returns NaN."""
        p = _problem(H, g, A, lbA, ubA, lb, ub)
        if (problem := _non_finite_input(p)) is not None:
            return self._failure(p.n, QPStatus.FAILED, 0, problem)
        result = self._solve(p)
        if result.ok and not np.isfinite(result.x).all():
            return self._failure(p.n, QPStatus.FAILED, result.iterations,
                                 f"{self.name} returned a non-finite solution")
        return result

    def solve_stacked(self, H: np.ndarray, g: np.ndarray, A: np.ndarray,
                      lower: np.ndarray, upper: np.ndarray) -> QPResult:
        """The controller's fast path: bounds already stacked as ``[lb; lbA]`` and ``[ub; ubA]``.

        The caller guarantees float64 arrays of consistent shapes (it built them); finiteness is
        still checked, and the solution is never NaN.
        """
        n = g.shape[0]
        return self.solve(H, g, A, lower[n:], upper[n:], lower[:n], upper[:n])

    @abc.abstractmethod
    def _solve(self, p: _Problem) -> QPResult:
        """Solve a validated problem."""

    def _failure(self, n: int, status: QPStatus, iterations: int,
                 message: str) -> QPResult:
        self.reset()  # a failed workspace is not a good warm start
        return QPResult(np.zeros(n), status, iterations, message)

    @abc.abstractmethod
    def reset(self) -> None:
        """Drop the workspace; the next solve sets the solver up afresh."""


class DaqpBackend(QPBackend):
    """DAQP, a dual active-set solver; warm-starts from the last active set.

    DAQP takes the simple bounds as the first n entries of its bound
    vectors and marks equality rows with ``sense = 5``.
    """

    name = "daqp"
    _EQUALITY = 5
    _EXIT_TEXT: ClassVar[dict[int, str]] = {
        -1: "infeasible", -2: "cycling", -3: "unbounded", -4: "iteration limit",
        -5: "nonconvex", -6: "overdetermined initial active set",
        -7: "time limit", -8: "unsupported problem",
    }

    def __init__(self, **settings: Any) -> None:
        known = daqp.Model().settings
        if unknown := sorted(set(settings) - set(known)):
            raise ValueError(f"unknown daqp settings {unknown}; valid: {sorted(known)}")
        self._settings = dict(settings)
        self.reset()

    @property
    def settings(self) -> dict[str, Any]:
        """The settings given to the constructor (DAQP's defaults for the others)."""
        return dict(self._settings)

    def reset(self) -> None:
        self._model: daqp.Model | None = None
        # The problem last handed to DAQP; also keeps its arrays alive.
        self._last: _Problem | None = None
        self._fast_dims: tuple[int, int] | None = None
        self._fast_pattern: bytes | None = None  # the equality rows DAQP was set up with
        self._fast_arrays: tuple[np.ndarray, ...] | None = None  # A and bounds DAQP reads itself

    def _solve(self, p: _Problem) -> QPResult:
        last = self._last
        if self._model is None or last is None or (last.n, last.m) != (p.n, p.m):
            exitflag = self._setup(p)
        else:
            exitflag = self._update(p, last)
        self._last, self._fast_dims = p, None
        if exitflag < 0:
            return self._failure(p.n, QPStatus.FAILED, 0,
                                 f"daqp setup/update exit flag {exitflag}")
        assert self._model is not None  # set up above
        x, _, exitflag, info = self._model.solve()
        iterations = int(info["iterations"])
        if exitflag > 0:
            return QPResult(np.array(x, dtype=np.float64), QPStatus.SOLVED, iterations)
        status = QPStatus.INFEASIBLE if exitflag == -1 else QPStatus.FAILED
        text = self._EXIT_TEXT.get(exitflag, "unknown")
        return self._failure(p.n, status, iterations,
                             f"daqp exit flag {exitflag} ({text})")

    def solve_stacked(self, H: np.ndarray, g: np.ndarray, A: np.ndarray,
                      lower: np.ndarray, upper: np.ndarray) -> QPResult:
        n, m = g.shape[0], A.shape[0]
        # Python floats: inf + -inf is NaN without numpy's RuntimeWarning
        if (not math.isfinite(float(_sum(H, None)) + float(_sum(g)) + float(_sum(A, None)))
                or math.isnan(_sum(np.minimum(lower, upper)))):
            return self._failure(n, QPStatus.FAILED, 0, "non-finite entries in the QP data")
        pattern = (lower[n:] == upper[n:]).tobytes()
        model = self._model
        if model is None or self._fast_dims != (n, m) or pattern != self._fast_pattern:
            self.reset()
            model = self._model = daqp.Model()
            model.settings = self._settings
            sense = np.zeros(n + m, dtype=np.intc)
            sense[n:][lower[n:] == upper[n:]] = self._EQUALITY
            exitflag, _ = model.setup(H, g, A, upper, lower, sense)
            self._fast_dims, self._fast_pattern, self._last = (n, m), pattern, None
            self._fast_arrays = (A, lower, upper) if _daqp_keeps(A, lower, upper) else None
        elif (arrays := self._fast_arrays) is not None and A is arrays[0] and lower is arrays[1] and upper is arrays[2]:
            # DAQP's problem points into these very arrays (set up with them, contiguous float64),
            # refreshed in place by the caller; a new H (and f) makes DAQP read A and the bounds
            # again: passing only H and f saves the binding's conversions of the other three.
            exitflag = model.update(H=H, f=g)
        else:
            exitflag = model.update(H=H, f=g, A=A if m else None, bupper=upper, blower=lower)
            self._fast_arrays = (A, lower, upper) if _daqp_keeps(A, lower, upper) else None
        if exitflag < 0:
            return self._failure(n, QPStatus.FAILED, 0, f"daqp setup/update exit flag {exitflag}")
        x, _, exitflag, info = model.solve()
        if exitflag > 0:
            if math.isfinite(_sum(x)):  # x is a fresh float64 array from DAQP
                return _solved(x, info["iterations"])
            return self._failure(n, QPStatus.FAILED, int(info["iterations"]), "daqp returned a non-finite solution")
        status = QPStatus.INFEASIBLE if exitflag == -1 else QPStatus.FAILED
        return self._failure(n, status, int(info["iterations"]),
                             f"daqp exit flag {exitflag} ({self._EXIT_TEXT.get(exitflag, 'unknown')})")

    def _sense(self, p: _Problem) -> np.ndarray:
        sense = np.zeros(p.n + p.m, dtype=np.intc)  # DAQP requires C int
        sense[p.n:][p.equality] = self._EQUALITY
        return sense

    def _setup(self, p: _Problem) -> int:
        # DAQP silently accepts an update of the wrong size, hence a fresh
        # model whenever the dimensions change.
        self._model = daqp.Model()
        self._model.settings = self._settings
        exitflag, _ = self._model.setup(p.H, p.g, p.A, p.upper, p.lower, self._sense(p))
        return exitflag

    def _update(self, p: _Problem, last: _Problem) -> int:
        changes: dict[str, np.ndarray] = {"f": p.g, "bupper": p.upper, "blower": p.lower}
        # H or A changes refactor the LDP; skip them when unchanged.
        if not _same(p.H, last.H):
            changes["H"] = p.H
        if not _same(p.A, last.A):
            changes["A"] = p.A
        # Passing sense discards the warm-start active set: only on a new
        # equality pattern.
        if not _same(p.equality, last.equality):
            changes["sense"] = self._sense(p)
        assert self._model is not None  # _solve sets it up before the first update
        return self._model.update(**changes)


def _daqp_keeps(*arrays: np.ndarray) -> bool:
    """Whether DAQP's binding keeps pointers to these arrays themselves (it copies others)."""
    return _daqp_reads_in_place() and all(a.dtype == np.float64 and a.flags.c_contiguous for a in arrays)


@functools.cache
def _daqp_reads_in_place() -> bool:
    """Whether this daqp binding reads A and the bounds from the arrays it was set up with (daqp
    0.11 keeps them): a row bound changed in place must move the solution after update(H, f)."""
    H, f, A = np.eye(2), np.array([-1.0, -1.0]), np.array([[1.0, 1.0]])
    upper, lower = np.array([10.0, 10.0, 1.0]), np.array([-10.0, -10.0, -1.0])
    model = daqp.Model()
    model.setup(H, f, A, upper, lower, np.zeros(3, dtype=np.intc))
    model.solve()
    upper[2] = 0.5
    model.update(H=H, f=f)
    x, _, exitflag, _ = model.solve()
    return exitflag > 0 and abs(x[0] + x[1] - 0.5) < 1e-9


_new = object.__new__
_sum = np.add.reduce  # ndarray.sum without its Python wrapper; axis None sums a matrix whole


def _solved(x: np.ndarray, iterations: int) -> QPResult:
    """QPResult(x, SOLVED, iterations) without the frozen dataclass's per-field object.__setattr__."""
    result = _new(QPResult)
    result.__dict__.update(x=x, status=QPStatus.SOLVED, iterations=iterations, message="")
    return result


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    # Bytewise comparison: several times cheaper than (a == b).all() for
    # small arrays; -0.0 vs 0.0 only costs a needless update.
    return a.tobytes() == b.tobytes()


class PiqpBackend(QPBackend):
    """PIQP, a proximal interior-point solver (dense KKT).

    Equality rows go to PIQP's ``A x = b`` block and the others to
    ``h_l ≤ G x ≤ h_u``; absent bounds are passed as ±inf, which PIQP
    handles far faster than large finite numbers.
    """

    name = "piqp"
    # PIQP's defaults (1e-8, 1e-9) leave equality residuals up to ~1e-8 when
    # it stops after one or two proximal steps; 1e-10 costs ~0.5 iteration.
    DEFAULTS: ClassVar[dict[str, Any]] = {"verbose": False, "eps_abs": 1e-10, "eps_rel": 1e-10}

    def __init__(self, **settings: Any) -> None:
        probe = piqp.DenseSolver().settings
        if unknown := sorted(k for k in settings if not hasattr(probe, k)):
            raise ValueError(f"unknown piqp settings {unknown}")
        self._settings = {**self.DEFAULTS, **settings}
        self.reset()

    def reset(self) -> None:
        self._solver: piqp.DenseSolver | None = None
        self._dims: tuple[int, int, int] | None = None

    def _solve(self, p: _Problem) -> QPResult:
        eq, n = p.equality, p.n
        lower, upper = _infinite_if_huge(p.lower), _infinite_if_huge(p.upper)
        data = dict(
            P=p.H, c=p.g,
            A=np.asfortranarray(p.A[eq]), b=lower[n:][eq],
            G=np.asfortranarray(p.A[~eq]), h_l=lower[n:][~eq], h_u=upper[n:][~eq],
            x_l=lower[:n], x_u=upper[:n],
        )
        dims = (p.n, int(eq.sum()), int((~eq).sum()))
        if self._solver is None or self._dims != dims:
            # PIQP only prints (does not raise) on a wrong-size update.
            self._solver = piqp.DenseSolver()
            for key, value in self._settings.items():
                setattr(self._solver.settings, key, value)
            self._solver.setup(**data)
            self._dims = dims
        else:
            self._solver.update(**data)
        status = self._solver.solve()
        iterations = int(self._solver.result.info.iter)
        if status == piqp.PIQP_SOLVED:
            return QPResult(np.array(self._solver.result.x, dtype=np.float64),
                            QPStatus.SOLVED, iterations)
        infeasible = status == piqp.PIQP_PRIMAL_INFEASIBLE
        return self._failure(p.n, QPStatus.INFEASIBLE if infeasible else QPStatus.FAILED,
                             iterations, f"piqp status {status.name}")


_REGISTRY: dict[str, type[QPBackend]] = {
    DaqpBackend.name: DaqpBackend,
    PiqpBackend.name: PiqpBackend,
}
BACKENDS: tuple[str, ...] = tuple(_REGISTRY)


def make_backend(name: str, **settings: Any) -> QPBackend:
    """Create the backend called ``name``; ``settings`` go to the solver."""
    try:
        backend = _REGISTRY[name]
    except KeyError:
        raise ValueError(
            f"unknown QP backend {name!r}; valid backends: {', '.join(BACKENDS)}"
        ) from None
    return backend(**settings)


def diagnose_infeasible(A: ArrayLike, lbA: ArrayLike, ubA: ArrayLike,
                        lb: ArrayLike, ub: ArrayLike, tol: float = 1e-9) -> list[int]:
    """Indices of a small set of rows that together make the hard set infeasible.

    Solves the elastic LP::

        minimize    Σ (s⁺ + s⁻)
        subject to  lbA ≤ A x + s⁺ − s⁻ ≤ ubA,   lb ≤ x ≤ ub,   s⁺, s⁻ ≥ 0

    with the simple bounds kept hard. At an optimal vertex the slack sits on
    one row of each conflict only (for x₁ ≥ 1 and x₁ ≤ 0 it may put the whole
    violation on either row), so the rows are taken from the LP's dual
    instead: the rows with a nonzero multiplier form a Farkas certificate,
    an infeasible subsystem together with the bounds. That set includes
    every row with nonzero slack. Returns ``[]`` when the rows are feasible.

    Raises ``ValueError`` when lb > ub for some variable (a bound conflict
    needs no LP) and ``RuntimeError`` when the LP solver fails.
    """
    A = np.atleast_2d(np.asarray(A, dtype=np.float64))
    m, n = A.shape
    lower = _infinite_if_huge(_stacked_bounds({"lb": lb, "lbA": lbA}, ((n,), (m,))))
    upper = _infinite_if_huge(_stacked_bounds({"ub": ub, "ubA": ubA}, ((n,), (m,))))
    lb, lbA, ub, ubA = lower[:n], lower[n:], upper[:n], upper[n:]
    if (crossed := np.flatnonzero(lb > ub)).size:
        raise ValueError(f"simple bounds with lb > ub for variables {crossed.tolist()}")

    # Variables [x, s⁺, s⁻]; each finite side of a row becomes one ≤ row.
    elastic = np.hstack((A, np.eye(m), -np.eye(m)))
    has_upper, has_lower = np.flatnonzero(np.isfinite(ubA)), np.flatnonzero(np.isfinite(lbA))
    result = linprog(
        c=np.r_[np.zeros(n), np.ones(2 * m)],
        A_ub=np.vstack((elastic[has_upper], -elastic[has_lower])),
        b_ub=np.r_[ubA[has_upper], -lbA[has_lower]],
        bounds=[(_finite_or_none(l), _finite_or_none(u)) for l, u in zip(lb, ub)]
        + [(0.0, None)] * (2 * m),
        method="highs",
    )
    if result.status != 0:
        raise RuntimeError(f"elastic LP failed: {result.message}")
    if result.fun <= tol:
        return []
    multipliers = np.zeros(m)
    np.add.at(multipliers, np.r_[has_upper, has_lower], np.abs(result.ineqlin.marginals))
    return np.flatnonzero(multipliers > tol).tolist()


def _finite_or_none(value: float) -> float | None:
    return float(value) if np.isfinite(value) else None
