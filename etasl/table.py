"""Tables of numbers from CSV or Parquet files, read by pyarrow: estimator data sets, demonstrations, traces.

A table has a header with unique column names and one row per sample; an empty cell (a null in
Parquet) is kept as a null. Every problem is a :class:`TableError` naming the file, and the row
(1-based, counted below the header; blank lines are not rows) and the column where there is one::

    data.csv: row 2, column 'z': 'abc' is not a number
    data.csv: row 1 (line 2) has 7 cells; the header has 8

pyarrow is imported when a file is read (the import takes 0.15 s or more).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .errors import SpecError

if TYPE_CHECKING:
    import pyarrow as pa

CSV_SUFFIXES = (".csv", ".txt")
PARQUET_SUFFIXES = (".parquet", ".pq")


class TableError(SpecError):
    """A table file that cannot be read as numbers: names the file, the row and the column."""


@dataclass(frozen=True)
class Table:
    """Float columns (NaN in an empty cell) with a null mask each (True where the cell is empty)."""

    columns: dict[str, np.ndarray]
    nulls: dict[str, np.ndarray]
    source: str

    @property
    def n_rows(self) -> int:
        return len(next(iter(self.columns.values()))) if self.columns else 0


def read_table(path: str | Path, skip: tuple[str, ...] = ()) -> Table:
    """A CSV (.csv, .txt) or Parquet (.parquet, .pq) file as float columns; the columns named in
    ``skip`` (text such as a trace's ``events``) are left out."""
    path = Path(path)
    if not path.is_file():
        raise TableError(f"{path}: no such data file")
    suffix = path.suffix.lower()
    if suffix in PARQUET_SUFFIXES:
        table = _parquet(path)
    elif suffix in CSV_SUFFIXES:
        table = _csv(path)
    else:
        raise TableError(f"{path}: unknown data file type {suffix!r}; expected .csv or .parquet")
    _check_header(table.column_names, path)
    columns, nulls = {}, {}
    for name, column in zip(table.column_names, table.columns):
        if name not in skip:
            columns[name], nulls[name] = _numbers(column, name, path)
    return Table(columns, nulls, str(path))


def _csv(path: Path) -> pa.Table:
    import pyarrow as pa
    import pyarrow.csv as pcsv

    first_bad: list[pcsv.InvalidRow] = []

    def invalid_row(row: pcsv.InvalidRow) -> str:
        first_bad.append(row)
        return "skip"

    try:
        table = pcsv.read_csv(path, read_options=pcsv.ReadOptions(use_threads=False),  # rows numbered in order
                              parse_options=pcsv.ParseOptions(invalid_row_handler=invalid_row),
                              convert_options=pcsv.ConvertOptions(null_values=[""], strings_can_be_null=True,
                                                                  quoted_strings_can_be_null=True))
    except pa.ArrowInvalid as error:
        if not path.read_bytes().strip():
            raise TableError(f"{path}: the file is empty; expected a header line with the column names") from None
        raise TableError(f"{path}: not a CSV text file: {error}") from None
    if first_bad:
        bad = first_bad[0]
        row = f"row {bad.number - 1} (line {bad.number})" if bad.number else f"the row {bad.text[:40]!r}"
        raise TableError(f"{path}: {row} has {bad.actual_columns} cells; the header has {bad.expected_columns}")
    return table


def _parquet(path: Path) -> pa.Table:
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        return pq.read_table(path)
    except (pa.ArrowException, OSError) as error:
        raise TableError(f"{path}: not a Parquet file: {error}") from None


def _check_header(header: list[str], path: Path) -> None:
    seen: set[str] = set()
    for k, name in enumerate(header, start=1):
        if not name.strip():
            raise TableError(f"{path}: column {k} has no name")
        if name in seen:
            raise TableError(f"{path}: column '{name}' appears twice")
        seen.add(name)


def _numbers(column: pa.ChunkedArray, name: str, path: Path) -> tuple[np.ndarray, np.ndarray]:
    import pyarrow as pa
    import pyarrow.types as pat

    nulls = np.asarray(column.is_null().to_numpy(zero_copy_only=False), dtype=bool)
    if pat.is_floating(column.type) or pat.is_integer(column.type) or pat.is_null(column.type):
        return np.asarray(column.cast(pa.float64()).fill_null(math.nan).to_numpy(), dtype=float), nulls
    if path.suffix.lower() in PARQUET_SUFFIXES:
        raise TableError(f"{path}: column '{name}' has type {column.type}; expected numbers")
    values = np.full(len(nulls), math.nan)  # cells pyarrow did not take as numbers: Python's float() judges
    for k, cell in enumerate(_text_cells(path, name)):
        if cell is None or not cell.strip():
            nulls[k] = True
            continue
        try:
            values[k] = float(cell)
        except ValueError:
            raise TableError(f"{path}: row {k + 1}, column '{name}': {cell.strip()!r} is not a number") from None
    return values, nulls


def _text_cells(path: Path, name: str) -> list[str | None]:
    """One column of a CSV file as the text of its cells (read again, as text)."""
    import pyarrow as pa
    import pyarrow.csv as pcsv

    try:
        convert = pcsv.ConvertOptions(include_columns=[name], column_types={name: pa.string()}, null_values=[""],
                                      strings_can_be_null=True)
        table = pcsv.read_csv(path, read_options=pcsv.ReadOptions(use_threads=False), convert_options=convert)
    except pa.ArrowInvalid as error:
        raise TableError(f"{path}: column '{name}': not text: {error}") from None
    return table.column(0).to_pylist()
