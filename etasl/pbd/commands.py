"""``etasl pbd fit``: a trajectory model from demonstrations in CSV or Parquet files, written as a model file;
``etasl pbd refit``: a model refitted with new demonstrations; ``etasl pbd demo``: a CSV demonstration
as a demonstration file (``*.demo.json``), which refits its model when uploaded with it to the service.

Each CSV or Parquet file is one demonstration: a header row, then one row per sample with a ``time`` column and
one column per degree of freedom (``--columns x,y,z``; default: every column but time, in file
order). The model file (``*.pbd.json``, see :mod:`etasl.pbd.model_file`) is what a Lua spec names in
``DemonstratedTrajectory{ model = ... }`` and what is uploaded with it to the service.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ..errors import SpecError
from ..table import read_table
from .demonstrations import DEFAULT_POINTS, Demonstration, demonstration, prepare
from .mixture import TrajectoryMixture, fit_mixture
from .model_file import DEMONSTRATION_SUFFIX, SUFFIX, AnyModel, dumps_demonstration, read_model, save_model
from .ppca import DEFAULT_EXPLAINED
from .trajectory import KINDS, METHODS, TrajectoryModel

DEFAULT_OUT = Path("out") / f"trajectory{SUFFIX}"  # the model file ``pbd fit`` writes without --out


def read_demonstration(path: Path, columns: list[str] | None, time_column: str = "time") -> Demonstration:
    """One demonstration from a CSV or Parquet file (etasl.table); a SpecError names the file, row and column."""
    table = read_table(path)
    header = list(table.columns)
    where = f"{path}:1"  # the header line
    if time_column not in header:
        raise SpecError(f"{where}: no column {time_column!r}; the columns are {', '.join(header)}")
    wanted = columns or [h for h in header if h != time_column]
    missing = [c for c in wanted if c not in header]
    if missing or not wanted:
        raise SpecError(f"{where}: no column {missing[0]!r}; the columns are {', '.join(header)}" if missing
                        else f"{where}: no column besides {time_column!r}")
    values = np.column_stack([table.columns[c] for c in [time_column, *wanted]])
    bad = np.argwhere(~np.isfinite(values))
    if bad.size:
        row, column = (int(i) for i in bad[0])
        name = [time_column, *wanted][column]
        what = "is empty" if table.nulls[name][row] else f"is {float(values[row, column])!r}"
        raise SpecError(f"{path}: row {row + 1}, column {name!r} {what}; a demonstration needs a finite number in "
                        "every cell")
    try:
        return demonstration(values[:, 0], values[:, 1:])
    except SpecError as error:
        raise SpecError(f"{path}: {error}") from None


def fit_files(paths: list[Path], columns: list[str] | None = None, n_points: int = DEFAULT_POINTS,
              n_modes: int | str | None = "auto", explained: float = DEFAULT_EXPLAINED, method: str = "cubic",
              path_length: bool = False, kind: str = "predictive", groups: str = "1") -> AnyModel:
    """The model of the demonstrations; with ``groups="auto"``, of their two groups when
    cross-validation prefers two (mixture.fit_mixture)."""
    demos = prepare([read_demonstration(p, columns) for p in paths], n_points, path_length)
    if groups == "auto":
        return fit_mixture(demos, n_modes, explained, method)
    return TrajectoryModel.fit(demos, n_modes, explained, method, kind)


def run_fit(args: argparse.Namespace) -> int:
    out = Path(args.out) if args.out else DEFAULT_OUT
    if not out.name.endswith(SUFFIX):
        raise SpecError(f"--out {out}: a model file's name ends in {SUFFIX} (the service tells it from a spec by that)")
    columns = [c.strip() for c in args.columns.split(",") if c.strip()] if args.columns else None
    modes = args.modes if args.modes in ("auto", "all") else _modes(args.modes)
    model = fit_files([Path(p) for p in args.demonstrations], columns, args.points,
                      None if modes == "all" else modes, args.explained, args.method, args.path_length, args.kind,
                      args.groups)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_model(model, out)
    _summary(out, model)
    return 0


def _summary(out: Path, model: AnyModel) -> None:
    if isinstance(model, TrajectoryMixture):
        shares = ", ".join(f"{100 * w:.0f} %" for w in model.weights)
        print(f"{out}: {model.n_components} groups of demonstrations ({shares})")
        for k, component in enumerate(model.components):
            _summary(Path(f"  group {k + 1}"), component)
        return
    duration = f", mean duration {model.duration:.3g} s" if model.duration is not None else ""
    print(f"{out}: {model.n_modes} mode(s) explaining {100 * model.ppca.explained_variance_ratio:.1f} % of the "
          f"variance of {model.ppca.n_samples} demonstrations, {model.dof} dof, {model.n_points} points{duration}")


def _columns(text: str | None) -> list[str] | None:
    return [c.strip() for c in text.split(",") if c.strip()] if text else None


def run_refit(args: argparse.Namespace) -> int:
    out = Path(args.out or args.model)
    if not out.name.endswith(SUFFIX):
        raise SpecError(f"--out {out}: a model file's name ends in {SUFFIX}")
    model = read_model(args.model)
    refitted = model.refit([read_demonstration(Path(p), _columns(args.columns)) for p in args.demonstrations])
    out.parent.mkdir(parents=True, exist_ok=True)
    save_model(refitted, out)
    _summary(out, refitted)
    return 0


def run_demo(args: argparse.Namespace) -> int:
    source = Path(args.demonstration)
    out = Path(args.out) if args.out else source.with_name(source.stem + DEMONSTRATION_SUFFIX)
    if not out.name.endswith(DEMONSTRATION_SUFFIX) or not args.model.endswith(SUFFIX):
        raise SpecError(f"--out {out} / --model {args.model}: a demonstration file's name ends in "
                        f"{DEMONSTRATION_SUFFIX}, the model's in {SUFFIX}")
    demo = read_demonstration(source, _columns(args.columns))
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(dumps_demonstration(demo.time, demo.positions, Path(args.model).name))
    print(f"{out}: {demo.time.size} samples of {demo.dof} dof for {Path(args.model).name}")
    return 0


def _modes(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise SpecError(f"--modes {text!r}: a number of modes, auto or all") from None


def add_pbd_commands(commands: argparse._SubParsersAction) -> None:
    pbd = commands.add_parser("pbd", help="programming by demonstration: fit trajectory models",
                              epilog="examples:\n  etasl pbd fit demo1.csv demo2.csv demo3.csv --out reach.pbd.json")
    sub = pbd.add_subparsers(dest="pbd_command", required=True, help="what to do with demonstrations")
    fit = sub.add_parser("fit", help="fit a trajectory model (pPCA) to demonstrations in CSV or Parquet files",
                         epilog="examples:\n  etasl pbd fit demo1.csv demo2.csv demo3.csv --out reach.pbd.json\n"
                                "  etasl pbd fit demo*.csv --out reach.pbd.json --columns x,y,z --modes 2 --path-length")
    fit.add_argument("demonstrations", nargs="+", help="CSV or Parquet files, one demonstration each: time and the "
                                                                    "dof columns")
    fit.add_argument("--out", help=f"the model file to write, a name ending in {SUFFIX} (default {DEFAULT_OUT})")
    fit.add_argument("--columns", help="the dof columns, comma-separated (default: all but time)")
    fit.add_argument("--points", type=int, default=DEFAULT_POINTS,
                     help=f"progress samples per demonstration (default {DEFAULT_POINTS})")
    fit.add_argument("--modes", default="auto", help="number of modes, auto (default) or all")
    fit.add_argument("--explained", type=float, default=DEFAULT_EXPLAINED,
                     help=f"with --modes auto: the variance the modes explain (default {DEFAULT_EXPLAINED})")
    fit.add_argument("--method", choices=METHODS, default="cubic", help="interpolation in the progress")
    fit.add_argument("--path-length", action="store_true", help="progress by path length instead of time")
    fit.add_argument("--kind", choices=KINDS, default=KINDS[0],
                     help="predictive (default: what fresh demonstrations look like) or ppca (plain pPCA)")
    fit.add_argument("--groups", choices=("1", "auto"), default="1",
                     help="auto: two groups of demonstrations (e.g. left and right of an obstacle) when "
                          "cross-validation prefers them (default 1)")
    fit.set_defaults(run=run_fit)
    refit = sub.add_parser("refit", help="refit a model file with new demonstrations in CSV or Parquet files",
                           epilog="examples:\n  etasl pbd refit reach.pbd.json demo4.csv\n"
                                  "  etasl pbd refit reach.pbd.json demo4.csv demo5.csv --out reach2.pbd.json")
    refit.add_argument("model", help=f"the model file ({SUFFIX}, which holds its demonstrations)")
    refit.add_argument("demonstrations", nargs="+", help="CSV or Parquet files, one new demonstration each")
    refit.add_argument("--out", help="the refitted model file (default: the model file itself)")
    refit.add_argument("--columns", help="the dof columns, comma-separated (default: all but time)")
    refit.set_defaults(run=run_refit)
    demo = sub.add_parser("demo", help=f"a CSV or Parquet demonstration as a demonstration file "
                                       f"({DEMONSTRATION_SUFFIX}) "
                                       "that refits its model when uploaded with it",
                          epilog="examples:\n  etasl pbd demo demo4.csv --model reach.pbd.json")
    demo.add_argument("demonstration", help="the CSV or Parquet file: time and the dof columns")
    demo.add_argument("--model", required=True, help=f"the model file it extends ({SUFFIX}, by its name)")
    demo.add_argument("--out", help=f"the file to write (default: the CSV's name with {DEMONSTRATION_SUFFIX})")
    demo.add_argument("--columns", help="the dof columns, comma-separated (default: all but time)")
    demo.set_defaults(run=run_demo)
