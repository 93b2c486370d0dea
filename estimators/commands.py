"""The ``etasl calibrate`` and ``etasl simulate-measurements`` commands.

    etasl calibrate SPEC... --data FILE --out result.json [--plot FILE.png]
    etasl simulate-measurements SPEC... --trajectory FILE --truth NAME=VALUE ... --out FILE [--seed N]

SPEC files are loaded as for ``etasl simulate`` (Python ``def spec(ctx, params)``, Lua); they declare
an Estimator{}. This module imports the back-ends only when a command runs.
"""

from __future__ import annotations

import argparse
import sys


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


def run_calibrate(args: argparse.Namespace) -> int:
    from .batch import BatchSettings, smooth
    from .data import load_data
    from .progress import ProgressBar
    from .report import write_result

    spec = _load(args)
    cov = _numbers(args.cov, "--cov")
    spec = spec.at_run_time(initial_value=_numbers(args.initial, "--initial") or None, meas_cov=cov or None)
    bar = ProgressBar("calibrate") if _show_progress(args) else None
    if bar:
        bar(0.0, f"reading {args.data}")
    data = load_data(spec, args.data)
    result = smooth(spec, data, BatchSettings(max_iterations=args.max_iterations), progress=bar)
    write_result(args.out, result, spec.name)
    if args.plot:
        from .online import filter_data
        from .plot import plot_estimates

        plot_bar = ProgressBar("plot     ") if bar else None
        history = filter_data(spec, data, progress=(lambda f: plot_bar(f, "recursive estimates")) if plot_bar else None)
        plot_estimates(history, args.plot, truth=_numbers(args.truth, "--truth") or None, final=result.estimates,
                       title=f"estimator {spec.name}")
        if plot_bar:
            plot_bar(1.0, "done")
            plot_bar.close()
    if bar:
        bar.close()
    _print_summary(spec, data, result, args)
    return 0 if result.converged else 1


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
    write_data(args.out, spec, simulation.data)
    print(f"simulated {simulation.data.count()} measurements at {simulation.data.n} rows (seed {args.seed}); "
          f"data in {args.out}")
    return 0


def add_commands(commands) -> None:
    """Registers the two commands on the ``etasl`` parser's subcommands."""
    cal = commands.add_parser("calibrate", help="offline calibration: batch smoothing of an estimator over a data file")
    cal.add_argument("spec", nargs="+", help="spec files declaring an Estimator{} (.py or .lua), in order")
    cal.add_argument("--data", required=True, help="CSV or Parquet: time, robot variables, measurements")
    cal.add_argument("--out", required=True, help="write the result (estimates, std, covariance, NIS) as JSON")
    cal.add_argument("--plot", help="write estimates with confidence intervals against the measurement index (PNG)")
    cal.add_argument("--truth", action="append", default=[], metavar="NAME=VALUE", help="a true value for the plot")
    cal.add_argument("--initial", action="append", default=[], metavar="NAME=VALUE",
                     help="run-time initial value of an uncertainty variable")
    cal.add_argument("--cov", action="append", default=[], metavar="MEAS=VARIANCE",
                     help="run-time covariance (a variance times I) of a measurement")
    cal.add_argument("--max-iterations", type=int, default=50, help="Gauss-Newton iterations at most (default 50)")
    _common(cal)
    cal.set_defaults(run=run_calibrate)
    sim = commands.add_parser("simulate-measurements", help="simulate an estimator's measurements along a trajectory")
    sim.add_argument("spec", nargs="+", help="spec files declaring an Estimator{} (.py or .lua), in order")
    sim.add_argument("--trajectory", required=True, help="CSV or Parquet with time and robot variables")
    sim.add_argument("--truth", action="append", default=[], metavar="NAME=VALUE",
                     help="the true value of each uncertainty variable")
    sim.add_argument("--seed", type=int, default=0, help="seed of the measurement noise (default 0)")
    sim.add_argument("--out", required=True, help="write the data (.csv or .parquet)")
    _common(sim)
    sim.set_defaults(run=run_simulate_measurements)


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--estimator", help="the Estimator{} to use when the spec declares several")
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="a parameter for the spec")
    parser.add_argument("--progress", action="store_true", help="show the progress bar even when not on a terminal")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
