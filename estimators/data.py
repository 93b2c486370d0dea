"""Data sets of robot values and measurements over time: reading, checking and writing CSV or Parquet.

The file has a column ``time``, one column per robot variable by name, and one column per
measurement component named after the Meas: ``name`` for a scalar model, ``name.0``, ``name.1``,
... for a list or a Vector (a one-element list may also use ``name``), ``name.x``, ``name.y``,
``name.z``, ``name.qw``, ``name.qx``, ``name.qy``, ``name.qz`` for a Frame (the position, then a unit
quaternion) and ``name.qw`` ... ``name.qz`` for a Rotation. An empty cell (a null in Parquet) means
"not measured at that time"; the components of one measurement are measured together. Every
problem is reported with its row (1-based, as counted below the header) and column.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from etasl import table
from etasl.table import Table

from . import geometry
from .errors import DataError
from .spec import EstimatorSpec, Measurement

TIME = "time"


@dataclass
class MeasurementData:
    """Checked data of one estimator: N sample times, robot values, measured values and their presence."""

    time: np.ndarray
    robot: dict[str, np.ndarray]
    values: dict[str, np.ndarray] = field(default_factory=dict)  # name -> N x size (NaN where not measured)
    present: dict[str, np.ndarray] = field(default_factory=dict)  # name -> N booleans
    source: str = "data"

    @property
    def n(self) -> int:
        return int(self.time.shape[0])

    def robot_matrix(self, names: tuple[str, ...]) -> np.ndarray:
        """N x len(names) robot values in the given order."""
        if not names:
            return np.zeros((self.n, 0))
        return np.column_stack([self.robot[n] for n in names])

    def head(self, n: int) -> "MeasurementData":
        """The first n rows."""
        return MeasurementData(self.time[:n], {k: v[:n] for k, v in self.robot.items()},
                               {k: v[:n] for k, v in self.values.items()}, {k: v[:n] for k, v in self.present.items()},
                               self.source)

    def count(self) -> int:
        """The number of measurements (rows in which a measurement was taken)."""
        return int(sum(p.sum() for p in self.present.values()))


# --- reading ------------------------------------------------------------------------------------
def read_table(path: str | Path) -> Table:
    """A CSV (.csv) or Parquet (.parquet, .pq) file as float columns with null masks (etasl.table)."""
    try:
        return table.read_table(path)
    except table.TableError as error:
        raise DataError(str(error)) from None


# --- checking -----------------------------------------------------------------------------------
def measurement_data(spec: EstimatorSpec, table: Table) -> MeasurementData:
    """Checks a table against an estimator and returns its data (errors name the row and column)."""
    source = table.source
    if TIME not in table.columns:
        raise DataError(f"{source}: no column '{TIME}'; the columns are {', '.join(table.columns)}")
    known = _known_columns(spec)
    for name in table.columns:
        if name not in known:
            raise DataError(f"{source}: unknown column '{name}'; {_explain_unknown(spec, name)}")
    time = _required(table, TIME)
    backwards = np.nonzero(np.diff(time) < 0)[0]
    if backwards.size:
        k = int(backwards[0]) + 1
        raise DataError(f"{source}: row {k + 1}, column '{TIME}': the time goes backwards "
                        f"({float(time[k])!r} after {float(time[k - 1])!r})")
    robot = {}
    for name in spec.robot:
        if name not in table.columns:
            raise DataError(f"{source}: no column '{name}' for the robot variable {name!r} that the models use")
        robot[name] = _required(table, name)
    for name in table.columns:
        if name in spec.context.variables and spec.context.variables[name].vartype == "robot" and name not in robot:
            robot[name] = _required(table, name)
    data = MeasurementData(time, robot, source=source)
    for m in spec.measurements:
        if not m.is_constraint:
            _measured(m, table, data)
    if not data.values:
        names = ", ".join(c for m in spec.measurements if not m.is_constraint for c in m.columns)
        raise DataError(f"{source}: no measurement columns; expected some of {names}")
    return data


def _known_columns(spec: EstimatorSpec) -> set[str]:
    robot = {v.name for v in spec.context.variables_of("robot")}
    measured = {c for m in spec.measurements if not m.is_constraint for c in _accepted_columns(m)}
    return {TIME} | robot | measured


def _accepted_columns(m: Measurement) -> tuple[str, ...]:
    return m.columns + ((m.name,) if m.size == 1 and not m.scalar else ())


def _explain_unknown(spec: EstimatorSpec, name: str) -> str:
    base = name.split(".")[0]
    for m in spec.measurements:
        if m.name == base and m.is_constraint:
            return f"'{base}' is a measurement constraint, applied at every sample time without data"
        if m.name == base:
            return f"measurement '{base}' has the column(s) {', '.join(m.columns)}{_layout(m)}"
    robot = [v.name for v in spec.context.variables_of("robot")]
    measured = [c for m in spec.measurements if not m.is_constraint for c in m.columns]
    return (f"expected '{TIME}', robot variables ({', '.join(robot) or 'none'}) and measurements "
            f"({', '.join(measured)})")


def _layout(m: Measurement) -> str:
    return f" ({m.kind}: {geometry.LAYOUT[m.kind]})" if m.pose is not None else ""


def _required(table: Table, name: str) -> np.ndarray:
    values, null = table.columns[name], table.nulls[name]
    bad = np.nonzero(null | ~np.isfinite(values))[0]
    if bad.size:
        k = int(bad[0])
        what = "is empty" if null[k] else f"is {float(values[k])!r}"
        raise DataError(f"{table.source}: row {k + 1}, column '{name}' {what}; a value is needed at every row")
    return values


def _measured(m: Measurement, table: Table, data: MeasurementData) -> None:
    columns = m.columns
    if m.size == 1 and not m.scalar and m.name in table.columns:
        columns = (m.name,)
    given = [c for c in columns if c in table.columns]
    if not given:
        return
    missing = [c for c in columns if c not in table.columns]
    if missing:
        raise DataError(f"{table.source}: measurement '{m.name}' has {len(columns)} components; column "
                        f"'{missing[0]}' is missing{_layout(m)}")
    values = np.column_stack([table.columns[c] for c in columns])
    null = np.column_stack([table.nulls[c] for c in columns])
    nan = ~null & ~np.isfinite(values)
    if nan.any():
        k, j = (int(i) for i in np.argwhere(nan)[0])
        raise DataError(f"{table.source}: row {k + 1}, column '{columns[j]}' is {float(values[k, j])!r}; leave "
                        "the cell empty when nothing was measured")
    partial = null.any(axis=1) & ~null.all(axis=1)
    if partial.any():
        k = int(np.nonzero(partial)[0][0])
        empty = columns[int(np.nonzero(null[k])[0][0])]
        raise DataError(f"{table.source}: row {k + 1}, column '{empty}' is empty while other components of "
                        f"measurement '{m.name}' are given; its components are measured together")
    if m.pose is not None:
        present = ~null[:, 0]
        bad = geometry.bad_quaternions(values[present])
        if bad.size:
            k = int(np.nonzero(present)[0][bad[0]])
            norm = float(geometry.quaternion_norms(values[k:k + 1])[0])
            raise DataError(f"{table.source}: row {k + 1}, columns {', '.join(columns[-4:])}: the quaternion has "
                            f"norm {norm:.6g}; measurement '{m.name}' is a {m.kind}: {geometry.LAYOUT[m.kind]}")
    data.values[m.name] = np.where(null, np.nan, values)
    data.present[m.name] = ~null[:, 0]


def load_data(spec: EstimatorSpec, path: str | Path) -> MeasurementData:
    """Reads and checks a data file for an estimator."""
    return measurement_data(spec, read_table(path))


def from_arrays(spec: EstimatorSpec, time, robot: Mapping[str, object], measured: Mapping[str, object],
                source: str = "data") -> MeasurementData:
    """Data from arrays: ``measured`` maps a measurement name to N x size values (NaN: not measured)."""
    columns: dict[str, np.ndarray] = {TIME: np.asarray(time, dtype=float).reshape(-1)}
    for name, values in robot.items():
        columns[name] = np.asarray(values, dtype=float).reshape(-1)
    nulls = {name: np.zeros(v.shape, dtype=bool) for name, v in columns.items()}
    for name, values in measured.items():
        m = spec.measurement(name)
        array = np.asarray(values, dtype=float).reshape(len(columns[TIME]), m.size)
        for j, column in enumerate(m.columns):
            columns[column] = array[:, j]
            nulls[column] = np.isnan(array[:, j])
    return measurement_data(spec, Table(columns, nulls, source))


# --- writing ------------------------------------------------------------------------------------
def data_columns(spec: EstimatorSpec, data: MeasurementData) -> dict[str, np.ndarray]:
    """The file's columns (NaN stands for an empty cell)."""
    columns = {TIME: data.time}
    columns.update(data.robot)
    for m in spec.measurements:
        if m.name in data.values:
            for j, column in enumerate(m.columns):
                columns[column] = np.where(data.present[m.name], data.values[m.name][:, j], np.nan)
    return columns


def write_data(path: str | Path, spec: EstimatorSpec, data: MeasurementData) -> None:
    """Writes CSV or Parquet (by the suffix); a measurement not taken is an empty cell / a null."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    columns = data_columns(spec, data)
    if path.suffix.lower() in (".parquet", ".pq"):
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:  # pragma: no cover - depends on the installation
            raise DataError(f"{path}: writing Parquet needs the package pyarrow") from None
        arrays = {n: pa.array(v, mask=np.isnan(v)) for n, v in columns.items()}
        pq.write_table(pa.table(arrays), path)
        return
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(list(columns))
        matrix = np.column_stack(list(columns.values()))
        for row in matrix:
            writer.writerow(["" if v != v else repr(float(v)) for v in row])
