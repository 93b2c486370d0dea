"""The ``etasl calibrate`` and ``etasl simulate-measurements`` commands.

    etasl calibrate SPEC... --data FILE [--out result.json] [--plot FILE.png] [--online [--filter isam2|kalman]]
        [--initial NAME=VALUE] [--initial-cov NAME=VARIANCE] [--start RESULT.json] [--cov MEAS=VARIANCE]
    etasl simulate-measurements SPEC... --trajectory FILE --truth NAME=VALUE ... [--out FILE] [--seed N]

SPEC files are loaded as for ``etasl simulate`` (Python ``def spec(ctx, params)``, Lua); they declare
an Estimator{}. Without --out, the result and the data go to ``out/<spec>_result.json`` and
``out/<spec>_data.csv``. This module imports the back-ends only when a command runs.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

OUT = Path("out")  # where the commands write without --out


def _default_out(args: argparse.Namespace, ending: str) -> None:
    """Without --out: ``out/<last spec file's stem><ending>``."""
    if not args.out:
        args.out = str(OUT / f"{Path(args.spec[-1]).stem}{ending}")


def _pairs(items: list[str], option: str) -> dict[str, str]:
    from .errors import EstimatorSpecError

    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise EstimatorSpecError(f"{option} {item!r}: expected NAME=VALUE")
        out[name.strip()] = value.strip()
    return out


def _numbers(items: list[str], option: str) -> dict[str, float]:
    from .errors import EstimatorSpecError

    out = {}
    for name, value in _pairs(items, option).items():
        try:
            out[name] = float(value)
        except ValueError:
            raise EstimatorSpecError(f"{option} {name}={value!r}: the value must be a number") from None
    return out


def _load(args: argparse.Namespace):
    from etasl.specfile import load_spec_files, parse_settings

    from .spec import get_estimator

    ctx = load_spec_files(args.spec, parse_settings(args.set))
    return get_estimator(ctx, args.estimator)


def _show_progress(args: argparse.Namespace) -> bool:
    return args.progress or (not args.quiet and sys.stderr.isatty())


def _run_time(spec, args: argparse.Namespace):
    """The run-time level of the override order: --start RESULT.json (estimates and covariance of an
    earlier result), then --initial NAME=VALUE and --initial-cov NAME=VARIANCE (that variable's
    variance; its correlations dropped), --cov MEAS=VARIANCE."""
    import numpy as np

    from .errors import EstimatorSpecError

    value = dict(zip(spec.uncertainty, spec.initial_value.tolist()))
    cov = spec.initial_cov.copy()
    if args.start:
        value, cov = _start(args.start, spec)
    value.update(_numbers(args.initial, "--initial"))
    for name, variance in _numbers(args.initial_cov, "--initial-cov").items():
        if name not in spec.uncertainty:
            raise EstimatorSpecError(f"--initial-cov {name}: not an uncertainty variable of estimator '{spec.name}' "
                                     f"({', '.join(spec.uncertainty)})")
        k = spec.uncertainty.index(name)
        cov[k, :] = cov[:, k] = 0.0
        cov[k, k] = variance
    changed = args.start or args.initial or args.initial_cov
    return spec.at_run_time(initial_value=value if changed else None,
                            initial_cov=np.asarray(cov) if changed else None,
                            meas_cov=_numbers(args.cov, "--cov") or None)


def _start(path: str, spec):
    """Initial values and covariance (in the spec's order) from an earlier result.json."""
    import json
    from pathlib import Path

    import numpy as np

    from .errors import EstimatorSpecError

    try:
        result = json.loads(Path(path).read_text())
        names, estimates = list(result["names"]), dict(result["estimates"])
        cov = np.asarray(result["covariance"], dtype=float).reshape(len(names), len(names))
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise EstimatorSpecError(f"--start {path}: not a calibration result (names, estimates, covariance): {error}") \
            from None
    if sorted(names) != sorted(spec.uncertainty):
        raise EstimatorSpecError(f"--start {path}: its variables ({', '.join(names)}) are not estimator "
                                 f"'{spec.name}'s ({', '.join(spec.uncertainty)})")
    index = [names.index(n) for n in spec.uncertainty]
    return {n: float(estimates[n]) for n in spec.uncertainty}, cov[np.ix_(index, index)]


def run_calibrate(args: argparse.Namespace) -> int:
    from .data import load_data
    from etasl.progress import Progress

    if args.rerun is not None:
        from etasl.dashboard import rerun_target

        rerun_target(args.rerun)  # a bad target is refused before the work
    _default_out(args, "_result.json")
    spec = _run_time(_load(args), args)
    bar = Progress("calibrate") if _show_progress(args) else None
    if bar:
        bar(0.0, f"reading {args.data}")
    data = load_data(spec, args.data)
    if args.online:
        return _calibrate_online(spec, data, args, bar)
    from .batch import BatchSettings, smooth
    from .report import write_result

    result = smooth(spec, data, BatchSettings(max_iterations=args.max_iterations), progress=bar)
    write_result(args.out, result, spec.name)
    if args.plot:
        from .online import filter_data
        from .plot import plot_estimates

        plot_bar = Progress("plot") if bar else None
        history = filter_data(spec, data, progress=(lambda f: plot_bar(f, "recursive estimates")) if plot_bar else None)
        plot_estimates(history, args.plot, truth=_numbers(args.truth, "--truth") or None, final=result.estimates,
                       title=f"estimator {spec.name}")
        if plot_bar:
            plot_bar(1.0, "done")
            plot_bar.close()
    if bar:
        bar.close()
    _print_summary(spec, data, result, args)
    code = 0 if result.converged else 1
    if args.rerun is not None:
        _show_in_rerun(spec, data, result, args, code)
    return code


def _show_in_rerun(spec, data, result, args: argparse.Namespace, code: int) -> None:
    """``--rerun``: each measurement against the model's prediction at the estimate (z - residual)."""
    from etasl.dashboard import MeasurementSeries, rerun_target, serve_then_close, show_measurements

    series = [MeasurementSeries(name, spec.measurement(name).columns, r.rows, data.time[r.rows],
                                data.values[name][r.rows], data.values[name][r.rows] - r.residuals)
              for name, r in result.residuals.items() if not spec.measurement(name).is_constraint]
    dashboard = show_measurements(rerun_target(args.rerun), spec.name, series,
                                  {n: (result.estimates[n], result.stds[n]) for n in result.names})
    print(f"Rerun: {dashboard.address}", flush=True)
    serve_then_close(dashboard, None, code)


def _calibrate_online(spec, data, args: argparse.Namespace, bar) -> int:
    """The service's online estimator over the data in time order; result.json after the last sample."""
    from .errors import EstimatorSpecError
    from .online import run_online
    from .report import online_result_dict, write_result

    if args.plot:
        raise EstimatorSpecError("--plot draws the batch result; it is not available with --online")
    if args.rerun is not None:
        raise EstimatorSpecError("--rerun shows the batch result; it is not available with --online")
    run = run_online(spec, data, args.filter, progress=(lambda f: bar(f, "online updates")) if bar else None)
    result = online_result_dict(run, spec.name)
    write_result(args.out, result)
    if bar:
        bar(1.0, "done")
        bar.close()
    print(f"estimator {spec.name}, online ({args.filter}): {len(run.updates)} updates, {len(run.refused)} refused, "
          f"{data.n} rows ({run.seconds:.2f} s)")
    for name in result["names"]:
        print(f"  {name:>16} = {result['estimates'][name]: .6g}  (std {result['std'][name]:.3g})")
    if result["consistent"] is not None:
        low, high = result["nis_interval"]
        verdict = "consistent" if result["consistent"] else "INCONSISTENT"
        print(f"  NIS {run.nis:.4g} summed over the updates, {run.dof} degrees of freedom: {verdict} "
              f"(99% interval [{low:.4g}, {high:.4g}])")
    for reason in run.refused[:5]:
        print(f"warning: {reason}", file=sys.stderr)
    print(f"result in {args.out}")
    return 0


def _print_summary(spec, data, result, args) -> None:
    print(f"estimator {spec.name}: {data.count()} measurements in {data.n} rows; "
          f"{'converged' if result.converged else 'NOT converged'} in {result.iterations} iterations "
          f"({result.seconds:.2f} s)")
    for name in result.names:
        print(f"  {name:>16} = {result.estimates[name]: .6g}  (std {result.stds[name]:.3g})")
    low, high = result.nis_interval
    verdict = "consistent" if result.consistent else "INCONSISTENT"
    print(f"  NIS {result.nis:.4g} with {result.dof:.4g} degrees of freedom: {verdict} "
          f"({100 * result.confidence:g}% interval [{low:.4g}, {high:.4g}])")
    if not result.observability.observable:
        print(f"warning: {result.observability.describe()}", file=sys.stderr)
    print(f"result in {args.out}" + (f"; plot in {args.plot}" if args.plot else ""))


def run_simulate_measurements(args: argparse.Namespace) -> int:
    from .data import TIME, read_table, write_data
    from .errors import DataError
    from .simulate import simulate_measurements

    _default_out(args, "_data.csv")
    spec = _load(args)
    table = read_table(args.trajectory)
    if TIME not in table.columns:
        raise DataError(f"{args.trajectory}: no column '{TIME}'")
    robot_names = {v.name for v in spec.context.variables_of("robot")}
    robot = {}
    for name, values in table.columns.items():
        if name == TIME:
            continue
        if name not in robot_names:
            raise DataError(f"{args.trajectory}: unknown column '{name}'; a trajectory has '{TIME}' and robot "
                            f"variables ({', '.join(sorted(robot_names))})")
        bad = table.nulls[name] | ~(values == values)
        if bad.any():
            raise DataError(f"{args.trajectory}: row {int(bad.argmax()) + 1}, column '{name}' is empty or NaN")
        robot[name] = values
    truth = _numbers(args.truth, "--truth")
    simulation = simulate_measurements(spec, table.columns[TIME], robot, truth, seed=args.seed)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    write_data(args.out, spec, simulation.data)
    print(f"simulated {simulation.data.count()} measurements at {simulation.data.n} rows (seed {args.seed}); "
          f"data in {args.out}")
    return 0


def add_commands(commands) -> None:
    """Registers the two commands on the ``etasl`` parser's subcommands."""
    cal = commands.add_parser("calibrate", help="offline calibration: batch smoothing of an estimator over a data file",
                              epilog="examples:\n  etasl calibrate examples/estimators/calibration.lua --data data.csv "
                                     "--out result.json --plot result.png\n"
                                     "  etasl calibrate task.lua --data data.csv --out result.json --online --filter kalman")
    cal.add_argument("spec", nargs="+", help="spec files declaring an Estimator{} (.py or .lua), in order")
    cal.add_argument("--data", required=True, help="CSV or Parquet: time, robot variables, measurements")
    cal.add_argument("--out", help="write the result (estimates, std, covariance, NIS) as JSON "
                     f"(default {OUT}/<spec>_result.json)")
    cal.add_argument("--plot", help="write estimates with confidence intervals against the measurement index (PNG)")
    cal.add_argument("--truth", action="append", default=[], metavar="NAME=VALUE", help="a true value for the plot")
    cal.add_argument("--rerun", nargs="*", metavar="TARGET",
                     help="show each measurement against the model at the estimate in Rerun: alone a spawned viewer; "
                          "web [PORT [GRPC_PORT]] (served until Ctrl-C); grpc [URL]; or FILE.rrd")
    cal.add_argument("--initial", action="append", default=[], metavar="NAME=VALUE",
                     help="run-time initial value of an uncertainty variable")
    cal.add_argument("--initial-cov", action="append", default=[], metavar="NAME=VARIANCE",
                     help="run-time initial variance of an uncertainty variable (its correlations dropped)")
    cal.add_argument("--start", metavar="RESULT.json",
                     help="run-time initial values and covariance: the estimates and covariance of an earlier result")
    cal.add_argument("--cov", action="append", default=[], metavar="MEAS=VARIANCE",
                     help="run-time covariance (a variance times I) of a measurement")
    cal.add_argument("--online", action="store_true",
                     help="run the service's online estimator over the data in time order (not the batch smoother); "
                          "the result after the last sample")
    cal.add_argument("--filter", choices=("isam2", "kalman"), default="isam2",
                     help="the online estimator with --online: isam2 (incremental smoother, default) or kalman")
    cal.add_argument("--max-iterations", type=int, default=50, help="Gauss-Newton iterations at most (default 50)")
    _common(cal)
    cal.set_defaults(run=run_calibrate)
    sim = commands.add_parser("simulate-measurements", help="simulate an estimator's measurements along a trajectory",
                              epilog="examples:\n  etasl simulate-measurements examples/estimators/calibration.lua "
                                     "--trajectory trace.csv --truth upos_x=0.05 --out data.csv")
    sim.add_argument("spec", nargs="+", help="spec files declaring an Estimator{} (.py or .lua), in order")
    sim.add_argument("--trajectory", required=True, help="CSV or Parquet with time and robot variables")
    sim.add_argument("--truth", action="append", default=[], metavar="NAME=VALUE",
                     help="the true value of each uncertainty variable")
    sim.add_argument("--seed", type=int, default=0, help="seed of the measurement noise (default 0)")
    sim.add_argument("--out", help=f"write the data (.csv or .parquet; default {OUT}/<spec>_data.csv)")
    _common(sim)
    sim.set_defaults(run=run_simulate_measurements)


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--estimator", help="the Estimator{} to use when the spec declares several")
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="a parameter for the spec")
    parser.add_argument("--progress", action="store_true", help="show the progress bar even when not on a terminal")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
