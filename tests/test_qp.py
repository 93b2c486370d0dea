"""Tests of the QP backends against independent oracles (KKT solve, SLSQP, HiGHS)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pytest
from scipy.optimize import minimize

from etasl.solver.qp import (
    BACKENDS,
    QPStatus,
    diagnose_infeasible,
    make_backend,
)

FEASIBILITY_TOL = 1e-7
EQUALITY_TOL = 1e-9


@dataclass(frozen=True)
class QP:
    H: np.ndarray
    g: np.ndarray
    A: np.ndarray
    lbA: np.ndarray
    ubA: np.ndarray
    lb: np.ndarray
    ub: np.ndarray

    def args(self) -> tuple[np.ndarray, ...]:
        return self.H, self.g, self.A, self.lbA, self.ubA, self.lb, self.ub

    def objective(self, x: np.ndarray) -> float:
        return 0.5 * x @ self.H @ x + self.g @ x

    def violation(self, x: np.ndarray) -> float:
        """Largest violation of any row or bound (0 when feasible)."""
        Ax = self.A @ x
        return float(np.max(np.r_[0.0, self.lbA - Ax, Ax - self.ubA, self.lb - x, x - self.ub]))


def spd(rng: np.random.Generator, n: int) -> np.ndarray:
    M = rng.standard_normal((n, n))
    return M @ M.T + 0.5 * np.eye(n)


def equality_qp(rng: np.random.Generator, n: int = 8, m: int = 3) -> QP:
    b = rng.standard_normal(m)
    return QP(spd(rng, n), rng.standard_normal(n), rng.standard_normal((m, n)), b, b.copy(),
              np.full(n, -np.inf), np.full(n, np.inf))


def kkt_solution(qp: QP) -> np.ndarray:
    """x of the KKT system [[H, Aᵀ], [A, 0]] [x; λ] = [-g; b]."""
    n, m = qp.g.size, qp.lbA.size
    kkt = np.block([[qp.H, qp.A.T], [qp.A, np.zeros((m, m))]])
    return np.linalg.solve(kkt, np.r_[-qp.g, qp.lbA])[:n]


def mixed_qp(rng: np.random.Generator, n: int = 6, m: int = 8, n_eq: int = 1) -> QP:
    """Feasible QP with equality rows, one- and two-sided rows and partly infinite bounds.

    A strong linear term pushes the optimum onto the constraints.
    """
    x0 = rng.uniform(-0.5, 0.5, n)  # a feasible point
    A = rng.standard_normal((m, n))
    lbA = A @ x0 - rng.uniform(0.05, 0.5, m)
    ubA = A @ x0 + rng.uniform(0.05, 0.5, m)
    lbA[:n_eq] = ubA[:n_eq] = A[:n_eq] @ x0
    lbA[n_eq::3] = -np.inf
    ubA[n_eq + 1::3] = np.inf
    lb, ub = x0 - rng.uniform(0.1, 1.0, n), x0 + rng.uniform(0.1, 1.0, n)
    lb[::2] = -np.inf
    ub[1::3] = np.inf
    return QP(spd(rng, n), 5 * rng.standard_normal(n), A, lbA, ubA, lb, ub)


def linear_row(kind: str, a: np.ndarray, b: float, sign: float = 1.0) -> dict:
    """SLSQP constraint sign·(a x − b) {=, ≥} 0."""
    return {"type": kind, "fun": lambda x: sign * (a @ x - b), "jac": lambda x: sign * a}


def slsqp_solution(qp: QP) -> np.ndarray:
    """Reference optimum from scipy's SLSQP."""
    rows = []
    for a, lo, hi in zip(qp.A, qp.lbA, qp.ubA):
        if lo == hi:
            rows.append(linear_row("eq", a, lo))
            continue
        if np.isfinite(lo):
            rows.append(linear_row("ineq", a, lo))
        if np.isfinite(hi):
            rows.append(linear_row("ineq", a, hi, sign=-1.0))
    bounds = [(lo if np.isfinite(lo) else None, hi if np.isfinite(hi) else None)
              for lo, hi in zip(qp.lb, qp.ub)]
    result = minimize(qp.objective, np.zeros(qp.g.size), jac=lambda x: qp.H @ x + qp.g,
                      bounds=bounds, constraints=rows, method="SLSQP",
                      options={"ftol": 1e-12, "maxiter": 500})
    assert result.success, result.message
    return result.x


def assert_optimal(qp: QP, x: np.ndarray, reference: np.ndarray) -> None:
    assert qp.violation(x) <= FEASIBILITY_TOL
    equality = qp.lbA == qp.ubA
    assert np.all(np.abs(qp.A[equality] @ x - qp.lbA[equality]) <= EQUALITY_TOL)
    f, f_ref = qp.objective(x), qp.objective(reference)
    assert abs(f - f_ref) <= 1e-6 * max(1.0, abs(f_ref))


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20240611)


@pytest.mark.parametrize("name", BACKENDS)
def test_equality_rows_match_kkt_solution(name: str, rng: np.random.Generator) -> None:
    backend = make_backend(name)
    for _ in range(5):  # one backend, fresh H, g and A each time (the update path)
        qp = equality_qp(rng)
        result = backend.solve(*qp.args())
        assert result.status is QPStatus.SOLVED and result.ok, result.message
        np.testing.assert_allclose(result.x, kkt_solution(qp), rtol=0, atol=1e-8)
        assert np.max(np.abs(qp.A @ result.x - qp.lbA)) <= EQUALITY_TOL


@pytest.mark.parametrize("name", BACKENDS)
def test_inequality_qps_match_slsqp(name: str, rng: np.random.Generator) -> None:
    backend = make_backend(name)
    for _ in range(8):
        qp = mixed_qp(rng)
        result = backend.solve(*qp.args())
        assert result.ok, result.message
        assert_optimal(qp, result.x, slsqp_solution(qp))


def test_backends_agree(rng: np.random.Generator) -> None:
    backends = [make_backend(name) for name in BACKENDS]
    for _ in range(10):
        qp = mixed_qp(rng, n=10, m=14, n_eq=2)
        solutions = [backend.solve(*qp.args()) for backend in backends]
        assert all(s.ok for s in solutions), [s.message for s in solutions]
        for s in solutions[1:]:
            np.testing.assert_allclose(s.x, solutions[0].x, rtol=0, atol=1e-5)
            assert abs(qp.objective(s.x) - qp.objective(solutions[0].x)) <= 1e-7 * max(
                1.0, abs(qp.objective(solutions[0].x)))


@pytest.mark.parametrize("name", BACKENDS)
def test_warm_resolves_and_dimension_changes(name: str, rng: np.random.Generator) -> None:
    backend = make_backend(name)
    first = mixed_qp(rng)
    second = mixed_qp(rng)  # same dims, new H, A and bounds
    sequence = [
        first,
        replace(first, g=rng.standard_normal(first.g.size) * 5),  # new g only
        second,
        mixed_qp(rng, n=9, m=12, n_eq=2),  # dims change: re-setup
        replace(first, g=-first.g),  # and back
    ]
    for qp in sequence:
        result = backend.solve(*qp.args())
        assert result.ok, result.message
        assert_optimal(qp, result.x, slsqp_solution(qp))


@pytest.mark.parametrize("name", BACKENDS)
def test_caller_buffers_overwritten_in_place(name: str, rng: np.random.Generator) -> None:
    """A controller reuses its arrays: same objects, new contents, each tick."""
    backend = make_backend(name)
    buffers = mixed_qp(rng)
    backend.solve(*buffers.args())
    for _ in range(3):
        fresh = mixed_qp(rng)
        for name_, array in zip(("H", "g", "A", "lbA", "ubA", "lb", "ub"), buffers.args()):
            array[...] = getattr(fresh, name_)
        result = backend.solve(*buffers.args())
        assert result.ok, result.message
        assert_optimal(fresh, result.x, slsqp_solution(fresh))


@pytest.mark.parametrize("name", BACKENDS)
def test_equality_pattern_change_with_same_dims(name: str, rng: np.random.Generator) -> None:
    backend = make_backend(name)
    qp = mixed_qp(rng, n_eq=1)
    backend.solve(*qp.args())
    for n_eq in (3, 0, 2):
        qp = mixed_qp(rng, n_eq=n_eq)
        result = backend.solve(*qp.args())
        assert result.ok, result.message
        assert_optimal(qp, result.x, slsqp_solution(qp))


@pytest.mark.parametrize("name", BACKENDS)
@pytest.mark.parametrize("absent", [np.inf, 1e20, 1e30])
def test_absent_bounds_give_unconstrained_optimum(name: str, absent: float,
                                                  rng: np.random.Generator) -> None:
    n, m = 5, 3
    H, g = spd(rng, n), rng.standard_normal(n)
    A = rng.standard_normal((m, n))
    lbA, ubA = np.full(m, -absent), np.full(m, absent)
    lbA[0] = -np.inf  # mix genuine infinities with the large numbers
    result = make_backend(name).solve(H, g, A, lbA, ubA, np.full(n, -absent), np.full(n, absent))
    assert result.ok, result.message
    np.testing.assert_allclose(result.x, np.linalg.solve(H, -g), rtol=0, atol=1e-8)


def test_problem_without_general_rows(rng: np.random.Generator) -> None:
    n = 4
    H, g = spd(rng, n), 10 * rng.standard_normal(n)
    lb, ub = -np.ones(n), np.ones(n)
    qp = QP(H, g, np.zeros((0, n)), np.zeros(0), np.zeros(0), lb, ub)
    reference = slsqp_solution(qp)
    for name in BACKENDS:
        result = make_backend(name).solve(H, g, np.zeros((0, n)), [], [], lb, ub)
        assert result.ok, result.message
        assert_optimal(qp, result.x, reference)


def conflicting_qp(rng: np.random.Generator, n: int = 5, m_other: int = 6) -> tuple[QP, list[int]]:
    """Rows x₀ ≥ 1 and x₀ ≤ 0 hidden among loose, feasible rows."""
    A = rng.standard_normal((m_other + 2, n))
    lbA, ubA = np.full(m_other + 2, -10.0), np.full(m_other + 2, 10.0)
    conflict = [2, 5]
    A[conflict] = np.eye(n)[0]
    lbA[2], ubA[2] = 1.0, np.inf
    lbA[5], ubA[5] = -np.inf, 0.0
    qp = QP(spd(rng, n), rng.standard_normal(n), A, lbA, ubA, -np.ones(n) * 2, np.ones(n) * 2)
    return qp, conflict


@pytest.mark.parametrize("name", BACKENDS)
def test_infeasible_problem_is_reported_and_backend_recovers(name: str,
                                                             rng: np.random.Generator) -> None:
    backend = make_backend(name)
    qp, _ = conflicting_qp(rng)
    result = backend.solve(*qp.args())
    assert result.status is QPStatus.INFEASIBLE and not result.ok
    assert np.isfinite(result.x).all()
    assert name in result.message and "infeasible" in result.message.lower()
    # Same dims, feasible again: the workspace must not stay poisoned.
    feasible = replace(qp, lbA=np.full(qp.lbA.size, -10.0), ubA=np.full(qp.ubA.size, 10.0))
    result = backend.solve(*feasible.args())
    assert result.ok, result.message
    assert_optimal(feasible, result.x, slsqp_solution(feasible))


@pytest.mark.parametrize("name", BACKENDS)
@pytest.mark.parametrize("where", ["A", "g", "H", "ubA", "lb"])
def test_non_finite_input_fails_without_nan(name: str, where: str,
                                            rng: np.random.Generator) -> None:
    qp = mixed_qp(rng)
    poisoned = getattr(qp, where).copy()
    poisoned.flat[1] = np.nan
    result = make_backend(name).solve(*replace(qp, **{where: poisoned}).args())
    assert result.status is QPStatus.FAILED
    assert np.isfinite(result.x).all() and result.message


def test_diagnose_names_exactly_the_conflicting_rows(rng: np.random.Generator) -> None:
    qp, conflict = conflicting_qp(rng)
    assert diagnose_infeasible(qp.A, qp.lbA, qp.ubA, qp.lb, qp.ub) == conflict


def test_diagnose_conflict_with_a_simple_bound(rng: np.random.Generator) -> None:
    qp, _ = conflicting_qp(rng)
    lbA, ubA = np.full(qp.lbA.size, -10.0), np.full(qp.ubA.size, 10.0)
    lbA[3] = 5.0  # row 3 cannot reach 5 inside the box |x| ≤ 2 ...
    qp = replace(qp, A=qp.A.copy(), lbA=lbA, ubA=ubA)
    qp.A[3] = np.eye(qp.g.size)[1]  # ... once it is the row x₁ ≥ 5
    assert diagnose_infeasible(qp.A, qp.lbA, qp.ubA, qp.lb, qp.ub) == [3]


def test_diagnose_feasible_rows_and_equalities() -> None:
    A = np.array([[1.0, 1.0], [1.0, -1.0], [1.0, 0.0]])
    feasible = diagnose_infeasible(A, [1.0, 0.0, -1.0], [1.0, 0.0, 1.0], [-5, -5], [5, 5])
    assert feasible == []
    # x₀ + x₁ = 1, x₀ − x₁ = 0 force x₀ = ½, contradicting x₀ ≥ 1.
    conflict = diagnose_infeasible(A, [1.0, 0.0, 1.0], [1.0, 0.0, np.inf], [-5, -5], [5, 5])
    assert conflict == [0, 1, 2]


def test_diagnose_rejects_crossed_simple_bounds() -> None:
    with pytest.raises(ValueError, match=r"lb > ub.*\[1\]"):
        diagnose_infeasible(np.eye(2), [0, 0], [1, 1], [0.0, 2.0], [1.0, 1.0])


def test_unknown_backend_name_lists_the_valid_ones() -> None:
    with pytest.raises(ValueError, match="'quadprog'") as error:
        make_backend("quadprog")
    for name in BACKENDS:
        assert name in str(error.value)


@pytest.mark.parametrize("name", BACKENDS)
def test_settings_are_passed_and_checked(name: str, rng: np.random.Generator) -> None:
    with pytest.raises(ValueError, match="no_such_setting"):
        make_backend(name, no_such_setting=1.0)
    tight = {"daqp": {"primal_tol": 1e-9}, "piqp": {"eps_abs": 1e-10}}[name]
    backend = make_backend(name, **tight)
    assert backend.name == name
    qp = mixed_qp(rng)
    assert_optimal(qp, backend.solve(*qp.args()).x, slsqp_solution(qp))


def test_shape_mismatch_is_an_error(rng: np.random.Generator) -> None:
    qp = mixed_qp(rng)
    with pytest.raises(ValueError, match="lbA"):
        make_backend("daqp").solve(qp.H, qp.g, qp.A, qp.lbA[:-1], qp.ubA, qp.lb, qp.ub)
    with pytest.raises(ValueError, match="A"):
        make_backend("piqp").solve(qp.H, qp.g, qp.A.T, qp.lbA, qp.ubA, qp.lb, qp.ub)


# --- solve_stacked: the controller's fast path (DAQP's own, the default one for PIQP) -------------

def stacked(qp: QP) -> tuple[np.ndarray, ...]:
    """(H, g, A, lower, upper) with the bounds stacked as [lb; lbA] and [ub; ubA]."""
    return qp.H, qp.g, qp.A, np.r_[qp.lb, qp.lbA], np.r_[qp.ub, qp.ubA]


@pytest.mark.parametrize("name", BACKENDS)
def test_solve_stacked_matches_solve(name: str, rng: np.random.Generator) -> None:
    fast, reference = make_backend(name), make_backend(name)
    for n_eq in (1, 2, 1, 3):  # equality rows, one- and two-sided rows, infinite bounds
        qp = mixed_qp(rng, n_eq=n_eq)
        result = fast.solve_stacked(*stacked(qp))
        expected = reference.solve(*qp.args())
        assert result.ok and expected.ok, (result.message, expected.message)
        np.testing.assert_allclose(result.x, expected.x, rtol=0, atol=1e-8)
        assert_optimal(qp, result.x, expected.x)


@pytest.mark.parametrize("name", BACKENDS)
def test_solve_stacked_with_controller_buffers(name: str, rng: np.random.Generator) -> None:
    """Fortran-ordered views of one buffer, overwritten in place each tick, as the controller has them."""
    backend = make_backend(name)
    first = mixed_qp(rng)
    n, m = first.g.size, first.lbA.size
    buffer = np.zeros(n * n + n + m * n + 2 * (n + m))
    sizes = np.cumsum([0, n * n, n, m * n, n + m, n + m])
    H, g, A, lower, upper = (buffer[a:b] for a, b in zip(sizes[:-1], sizes[1:]))
    H, A = H.reshape((n, n), order="F"), A.reshape((m, n), order="F")
    for _ in range(3):
        qp = mixed_qp(rng)
        for view, value in zip((H, g, A, lower, upper), stacked(qp)):
            view[...] = value
        result = backend.solve_stacked(H, g, A, lower, upper)
        assert result.ok, result.message
        assert_optimal(qp, result.x, slsqp_solution(qp))


@pytest.mark.parametrize("name", BACKENDS)
def test_solve_stacked_infeasible_gives_zero_and_recovers(name: str, rng: np.random.Generator) -> None:
    backend = make_backend(name)
    qp, _ = conflicting_qp(rng)
    result = backend.solve_stacked(*stacked(qp))
    assert result.status is QPStatus.INFEASIBLE and not result.ok
    assert np.array_equal(result.x, np.zeros(qp.g.size))
    feasible = replace(qp, lbA=np.full(qp.lbA.size, -10.0), ubA=np.full(qp.ubA.size, 10.0))
    result = backend.solve_stacked(*stacked(feasible))
    assert result.ok, result.message
    assert_optimal(feasible, result.x, slsqp_solution(feasible))


@pytest.mark.parametrize("name", BACKENDS)
def test_solve_stacked_equality_pattern_change(name: str, rng: np.random.Generator) -> None:
    """Same dimensions, other rows become equalities (or none is): the solver must not keep the old pattern."""
    backend = make_backend(name)
    qp = mixed_qp(rng, n_eq=1)
    assert backend.solve_stacked(*stacked(qp)).ok
    for n_eq in (3, 0, 2, 2):
        qp = mixed_qp(rng, n_eq=n_eq)
        result = backend.solve_stacked(*stacked(qp))
        assert result.ok, result.message
        equality = qp.lbA == qp.ubA
        assert np.all(np.abs(qp.A[equality] @ result.x - qp.lbA[equality]) <= EQUALITY_TOL)
        assert_optimal(qp, result.x, slsqp_solution(qp))


@pytest.mark.parametrize("name", BACKENDS)
def test_solve_stacked_without_general_rows(name: str, rng: np.random.Generator) -> None:
    n = 4
    H, g = spd(rng, n), 10 * rng.standard_normal(n)
    qp = QP(H, g, np.zeros((0, n)), np.zeros(0), np.zeros(0), -np.ones(n), np.r_[np.ones(n - 1), np.inf])
    result = make_backend(name).solve_stacked(*stacked(qp))
    assert result.ok, result.message
    assert_optimal(qp, result.x, slsqp_solution(qp))


@pytest.mark.parametrize("name", BACKENDS)
def test_solve_stacked_alternates_with_solve(name: str, rng: np.random.Generator) -> None:
    """One backend used through both entry points keeps giving the optimum (no stale workspace)."""
    backend = make_backend(name)
    for k in range(4):
        qp = mixed_qp(rng, n_eq=1 + k % 2)
        result = backend.solve_stacked(*stacked(qp)) if k % 2 else backend.solve(*qp.args())
        assert result.ok, result.message
        assert_optimal(qp, result.x, slsqp_solution(qp))


@pytest.mark.parametrize("name", BACKENDS)
@pytest.mark.parametrize("where", [0, 1, 2, 3])
def test_solve_stacked_non_finite_input_fails_without_nan(name: str, where: int,
                                                          rng: np.random.Generator) -> None:
    data = [a.copy() for a in stacked(mixed_qp(rng))]
    data[where].flat[1] = np.nan  # H, g, A or the lower bounds
    result = make_backend(name).solve_stacked(*data)
    assert result.status is QPStatus.FAILED
    assert np.array_equal(result.x, np.zeros(data[1].size)) and result.message
