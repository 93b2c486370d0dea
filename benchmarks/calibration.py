"""Calibration as a batch problem of 1,000 to 1,000,000 measurements: etasl's batch smoother against
scipy.optimize.least_squares on the same problem, for the seed's two examples.

    .venv/bin/python benchmarks/calibration.py [--example laser|table] [--sizes 1000 10000 100000]
                                               [--joint-max 1000] [--no-scipy] [--out FILE]

* laser: the laser-sensor calibration (9 uncertainty variables, 7 uncertainty feature variables per
  measurement, uncertain robot positions; examples/estimators/calibration.py);
* table: the table's height and two angles (3 uncertainty variables, 1 feature variable per
  measurement; examples/estimators/table.py).

All solve the same maximum a posteriori problem (the same whitened residuals, the same CasADi
Jacobians, the same start: the prior and the per-row feature initialization):

* etasl: Gauss-Newton (features eliminated per row, see etasl.estimators.batch); the median of
  REPEATS solves, and the first, which includes the native build of the model (from 5,000 rows on);
  the model's compilation is outside the times;
* scipy, reduced: least_squares "lm" on u alone (the median of REPEATS solves); for each u the features are solved per row and the
  Jacobian is the projected one, (I - A_w pinv(A_w)) A_u (variable projection: the same optimum);
* scipy, joint: least_squares "trf" on (u, w_1..w_N) with the sparse Jacobian and the LSMR solver
  (capped at JOINT_EVALUATIONS evaluations; the near-hard constraint rows make LSMR crawl).

Reported: seconds, iterations or evaluations, final cost, the largest difference of the estimates in
standard deviations, the time ratios and the process's peak resident memory after etasl's solve.
Targets: the table at 100,000 rows and the laser at 10,000 rows in <= 1 s each, memory at 1,000,000
table rows <= 2 GB, time linear in the rows.
"""

from __future__ import annotations

import argparse
import datetime
import importlib.util
import json
import resource
import time
from pathlib import Path

import numpy as np
from scipy import optimize, sparse

from etasl.context import Context
from etasl.estimators.batch import FEATURE_PRIOR_SCALE, model_of, smooth
from etasl.estimators.features import solve_features, whiten_jacobian, whitened
from etasl.estimators.simulate import simulate_measurements

ROOT = Path(__file__).resolve().parents[1]
TARGETS = {"table_seconds_100000": 1.0, "laser_seconds_10000": 1.0, "table_peak_mb_1000000": 2048}
JOINT_EVALUATIONS = 30
REPEATS = 3  # etasl and scipy's reduced problem: the median of three solves (the first has the native build)


EXAMPLES = {"laser": ("calibration.py", lambda module: module.calibration_model(Context())["e"]),
            "table": ("table.py", lambda module: module.table_model(Context()))}


def _example(name: str):
    """The example's module and a function making its estimator spec."""
    file, make_spec = EXAMPLES[name]
    spec = importlib.util.spec_from_file_location(f"estimators_example_{name}", ROOT / "examples" / "estimators" / file)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module, lambda: make_spec(module)


class ScipyProblem:
    """The batch smoother's cost as residuals of x = (u, w_1, ..., w_N) for least_squares."""

    def __init__(self, spec, data):
        self.spec, self.model = spec, model_of(spec)
        model = self.model
        self.n = data.n
        self.Q, self.T = data.robot_matrix(spec.robot), data.time
        self.Z = np.zeros((self.n, model.m))
        self.P = np.zeros((self.n, model.m), dtype=bool)
        for m, rows in model.rows:
            if m.is_constraint:
                self.P[:, rows] = True
            elif m.name in data.values:
                self.P[:, rows] = data.present[m.name][:, None]
                self.Z[:, rows] = np.nan_to_num(data.values[m.name])
        self.hint = spec.initial_feature_value
        self.sigma_w = FEATURE_PRIOR_SCALE * np.maximum(1.0, np.abs(self.hint))
        self.prior_whitening = np.linalg.inv(np.linalg.cholesky(spec.initial_cov))
        n_u, n_w, rows = model.n_u, model.n_w, model.m + model.n_w
        block_rows = np.arange(self.n)[:, None, None] * rows + np.arange(rows)[None, :, None]
        u_cols = np.broadcast_to(np.arange(n_u), (self.n, rows, n_u))
        w_cols = n_u + np.arange(self.n)[:, None, None] * n_w + np.arange(n_w)[None, None, :]
        self._rows = np.concatenate([np.broadcast_to(block_rows, (self.n, rows, n_u)).ravel(),
                                     np.broadcast_to(block_rows, (self.n, rows, n_w)).ravel(),
                                     self.n * rows + np.repeat(np.arange(n_u), n_u)])
        self._cols = np.concatenate([u_cols.ravel(), np.broadcast_to(w_cols, (self.n, rows, n_w)).ravel(),
                                     np.tile(np.arange(n_u), n_u)])
        self.shape = (self.n * rows + n_u, n_u + self.n * n_w)

    def split(self, x):
        n_u = self.model.n_u
        return x[:n_u], x[n_u:].reshape(self.n, self.model.n_w)

    def residuals(self, x):
        u, w = self.split(x)
        (h,) = self.model.evaluate(u, w, self.Q, self.T, jacobians=False)
        rows = np.concatenate([whitened(self.model, h, self.Z, self.P), (w - self.hint) / self.sigma_w], axis=1)
        return np.concatenate([rows.ravel(), self.prior_whitening @ (u - self.spec.initial_value)])

    def jacobian(self, x):
        u, w = self.split(x)
        _, ju, jw = self.model.evaluate(u, w, self.Q, self.T)
        n_w = self.model.n_w
        a_u = np.concatenate([whiten_jacobian(self.model, ju, self.P), np.zeros((self.n, n_w, self.model.n_u))], axis=1)
        weak = np.broadcast_to(np.diag(1.0 / self.sigma_w), (self.n, n_w, n_w))
        a_w = np.concatenate([whiten_jacobian(self.model, jw, self.P), weak], axis=1)
        values = np.concatenate([a_u.ravel(), a_w.ravel(), self.prior_whitening.ravel()])
        return sparse.csr_matrix((values, (self._rows, self._cols)), shape=self.shape)


class ReducedScipyProblem:
    """The same cost as a function of u alone: w_k(u) solved per row (variable projection)."""

    def __init__(self, joint: ScipyProblem, w0: np.ndarray):
        self.joint, self.w = joint, w0.copy()

    def _features(self, u):
        j = self.joint
        self.w = solve_features(j.model, u, self.w, j.Q, j.T, j.Z, j.P, max_iterations=8).w
        return self.w

    def residuals(self, u):
        j = self.joint
        (h,) = j.model.evaluate(u, self._features(u), j.Q, j.T, jacobians=False)
        return np.concatenate([whitened(j.model, h, j.Z, j.P).ravel(), j.prior_whitening @ (u - j.spec.initial_value)])

    def jacobian(self, u):
        j = self.joint
        _, ju, jw = j.model.evaluate(u, self._features(u), j.Q, j.T)
        a_u, a_w = whiten_jacobian(j.model, ju, j.P), whiten_jacobian(j.model, jw, j.P)
        a_wt = a_w.transpose(0, 2, 1)
        gram = a_wt @ a_w + 1e-300 * np.eye(a_w.shape[2])
        projection = a_w @ np.linalg.solve(gram, a_wt @ a_u)
        return np.vstack([(a_u - projection).reshape(-1, j.model.n_u), j.prior_whitening])


def measure(n: int, joint: bool, scipy: bool, example, make_spec) -> dict:
    spec = make_spec()
    t_sim = time.perf_counter()
    robot_time, robot = example.robot_poses(n, seed=11)
    simulation = simulate_measurements(spec, robot_time, robot, example.TRUTH, seed=12)
    simulate_s = time.perf_counter() - t_sim
    model_of(spec)  # compile once, outside the timings
    result, times = _timed(lambda: smooth(spec, simulation.data))
    etasl_s = float(np.median(times))
    row = {"measurements": n, "simulate_s": round(simulate_s, 3), "etasl_s": round(etasl_s, 3),
           "etasl_first_s": round(times[0], 3),
           "etasl_iterations": result.iterations, "etasl_converged": result.converged,
           "etasl_cost": result.cost_history[-1], "nis": result.nis, "nis_dof": result.dof,
           "consistent": result.consistent,
           "max_error_in_std": float(np.max(np.abs(result.estimate - [example.TRUTH[k] for k in result.names])
                                            / result.std)),
           "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)}
    if not scipy:
        return row
    problem = ScipyProblem(spec, simulation.data)
    w0 = solve_features(problem.model, spec.initial_value, np.tile(problem.hint, (n, 1)), problem.Q, problem.T,
                        problem.Z, problem.P, max_iterations=6).w
    row.update(_reduced(problem, w0, result, etasl_s))
    if joint:
        row.update(_joint(problem, w0, result, etasl_s))
    return row


def _timed(solve):
    """The last of REPEATS solves and the seconds of each."""
    result, times = None, []
    for _ in range(REPEATS):
        started = time.perf_counter()
        result = solve()
        times.append(time.perf_counter() - started)
    return result, times


def _difference(u, result) -> float:
    observable = np.array([n not in result.observability.variables for n in result.names])
    return float(np.max((np.abs(u - result.estimate) / result.std)[observable]))


def _reduced(problem: ScipyProblem, w0, result, etasl_s: float) -> dict:
    reduced = ReducedScipyProblem(problem, w0)
    solution, times = _timed(lambda: optimize.least_squares(
        reduced.residuals, problem.spec.initial_value.copy(), jac=reduced.jacobian, method="lm", ftol=1e-12,
        xtol=1e-12, gtol=1e-12))
    seconds = float(np.median(times))
    return {"scipy_reduced_s": round(seconds, 3), "scipy_reduced_nfev": int(solution.nfev),
            "scipy_reduced_cost": float(2 * solution.cost),
            "scipy_reduced_minus_etasl_in_std": _difference(solution.x, result),
            "ratio_scipy_reduced_to_etasl": round(seconds / max(etasl_s, 1e-9), 2)}


def _joint(problem: ScipyProblem, w0, result, etasl_s: float) -> dict:
    x0 = np.concatenate([problem.spec.initial_value, w0.ravel()])
    started = time.perf_counter()
    solution = optimize.least_squares(problem.residuals, x0, jac=problem.jacobian, method="trf", tr_solver="lsmr",
                                      x_scale="jac", ftol=1e-12, xtol=1e-12, gtol=1e-10, max_nfev=JOINT_EVALUATIONS)
    seconds = time.perf_counter() - started
    u, _ = problem.split(solution.x)
    return {"scipy_joint_s": round(seconds, 3), "scipy_joint_nfev": int(solution.nfev),
            "scipy_joint_converged": bool(solution.status > 0), "scipy_joint_cost": float(2 * solution.cost),
            "scipy_joint_minus_etasl_in_std": _difference(u, result),
            "ratio_scipy_joint_to_etasl": round(seconds / max(etasl_s, 1e-9), 2)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--example", choices=sorted(EXAMPLES), default="laser")
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 10000, 100000])
    parser.add_argument("--joint-max", type=int, default=1000,
                        help="run scipy on the joint problem only up to this many measurements (default 1000)")
    parser.add_argument("--no-scipy", action="store_true", help="etasl alone (the memory measurement)")
    parser.add_argument("--out", type=Path, default=None,
                        help="the JSON report (default out/calibration_benchmark_<example>.json)")
    args = parser.parse_args()
    example, make_spec = _example(args.example)
    rows = []
    for n in args.sizes:
        row = measure(n, n <= args.joint_max and not args.no_scipy, not args.no_scipy, example, make_spec)
        rows.append(row)
        print(json.dumps(row), flush=True)
    command = (f".venv/bin/python benchmarks/calibration.py --example {args.example} --sizes "
               + " ".join(map(str, args.sizes)) + (" --no-scipy" if args.no_scipy else ""))
    report = {"date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"), "command": command,
              "targets": TARGETS, "results": rows}
    try:
        from benchstats import machine

        report["machine"] = machine()
    except ImportError:
        pass
    out = args.out or ROOT / "out" / f"calibration_benchmark_{args.example}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=2) + "\n")
    print(_table(rows))


def _table(rows: list[dict]) -> str:
    lines = ["| measurements | etasl s (iterations; first solve) | scipy lm, reduced s (evaluations) | ratio | "
             "scipy trf, joint s (evaluations) | ratio | estimates differ (std) | peak memory MB |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        joint = "-"
        if "scipy_joint_s" in r:
            note = "" if r["scipy_joint_converged"] else ", not converged"
            joint = f"{r['scipy_joint_s']} ({r['scipy_joint_nfev']}{note})"
        reduced = (f"{r['scipy_reduced_s']} ({r['scipy_reduced_nfev']}) | {r['ratio_scipy_reduced_to_etasl']}"
                   if "scipy_reduced_s" in r else "- | -")
        differ = f"{r['scipy_reduced_minus_etasl_in_std']:.2g}" if "scipy_reduced_s" in r else "-"
        lines.append(f"| {r['measurements']} | {r['etasl_s']} ({r['etasl_iterations']}; {r['etasl_first_s']}) | {reduced} | {joint} | "
                     f"{r.get('ratio_scipy_joint_to_etasl', '-')} | {differ} | {r['peak_rss_mb']} |")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
