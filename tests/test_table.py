"""The one reader of CSV and Parquet tables (etasl.table, on pyarrow): numbers, empty cells, and
errors that name the file, row and column."""

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from etasl.context import Context
from etasl.sim import read_trace, simulate
from etasl.table import TableError, read_table


def test_empty_cells_are_nulls_and_numbers_are_read_as_python_reads_them(tmp_path):
    path = tmp_path / "t.csv"
    path.write_text("\ufefftime,x,y\n0, 1.5 ,NaN\n\n1,,-inf\n2,  ,1e3\n")  # a byte order mark, a blank line
    table = read_table(path)
    assert list(table.columns) == ["time", "x", "y"] and table.n_rows == 3
    np.testing.assert_array_equal(table.columns["x"], [1.5, np.nan, np.nan])
    np.testing.assert_array_equal(table.nulls["x"], [False, True, True])
    np.testing.assert_array_equal(table.columns["y"], [np.nan, -np.inf, 1000.0])
    assert not table.nulls["y"].any()  # NaN written in a cell is a value, not an empty cell


def test_a_parquet_file_reads_as_its_csv_twin(tmp_path):
    (tmp_path / "t.csv").write_text("time,x\n0,1\n1,\n2,3\n")
    pq.write_table(pa.table({"time": pa.array([0, 1, 2], pa.int32()), "x": pa.array([1.0, None, 3.0])}),
                   tmp_path / "t.parquet")
    csv, parquet = read_table(tmp_path / "t.csv"), read_table(tmp_path / "t.parquet")
    for name in ("time", "x"):
        np.testing.assert_array_equal(parquet.columns[name], csv.columns[name])
        np.testing.assert_array_equal(parquet.nulls[name], csv.nulls[name])
    assert parquet.nulls["x"].tolist() == [False, True, False]


@pytest.mark.parametrize("text, message", [
    ("time,x\n0,1\n1,abc\n", r"t.csv: row 2, column 'x': 'abc' is not a number"),
    ("time,x\n0,1\n1,2,3\n", r"t.csv: row 2 \(line 3\) has 3 cells; the header has 2"),
    ("time,x,time\n0,1,2\n", r"t.csv: column 'time' appears twice"),
    ("time,,x\n0,1,2\n", r"t.csv: column 2 has no name"),
    ("", r"t.csv: the file is empty; expected a header line"),
])
def test_a_bad_csv_file_is_named_with_its_row_and_column(tmp_path, text, message):
    path = tmp_path / "t.csv"
    path.write_text(text)
    with pytest.raises(TableError, match=message):
        read_table(path)


def test_bad_files_and_names(tmp_path):
    with pytest.raises(TableError, match="no such data file"):
        read_table(tmp_path / "none.csv")
    (tmp_path / "t.json").write_text("{}")
    with pytest.raises(TableError, match=r"unknown data file type '.json'; expected .csv or .parquet"):
        read_table(tmp_path / "t.json")
    (tmp_path / "t.parquet").write_text("time,x\n")
    with pytest.raises(TableError, match=r"t.parquet: not a Parquet file"):
        read_table(tmp_path / "t.parquet")
    pq.write_table(pa.table({"time": [0.0], "label": ["a"]}), tmp_path / "s.parquet")
    with pytest.raises(TableError, match=r"column 'label' has type string; expected numbers"):
        read_table(tmp_path / "s.parquet")


def test_a_written_trace_reads_back_without_its_text_columns(tmp_path):
    ctx = Context()
    q = ctx.variable("q", vartype="robot")
    ctx.constraint(name="c", expr=q - 0.5)
    trace = simulate(ctx, 0.5, 0.01)
    trace.write_csv(tmp_path / "trace.csv")
    columns = read_trace(tmp_path / "trace.csv")
    assert list(columns) == trace.columns  # "events" left out
    np.testing.assert_array_equal(columns["q"], trace.column("q"))
