"""Data files of robot values and measurements: CSV and Parquet, and errors that name the row and column."""


import numpy as np
import pytest

from etasl.context import Context
from etasl.estimators import DataError, Meas, Estimator
from etasl.estimators.data import load_data, write_data
from etasl.estimators.simulate import simulate_measurements
from etasl.expr import vector
from estimator_examples import example


TABLE = example("table")


def table_file(tmp_path, name="data.csv", n=6):
    spec = TABLE.table_model(Context())
    time, robot = TABLE.robot_poses(n, seed=2)
    simulation = simulate_measurements(spec, time, robot, TABLE.TRUTH, seed=1,
                                       measured={"distance": np.arange(n) != 2})
    path = tmp_path / name
    write_data(path, spec, simulation.data)
    return spec, path, simulation


def write_csv(path, header, rows):
    path.write_text("\n".join([",".join(header)] + [",".join(r) for r in rows]) + "\n")
    return path




@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_a_written_file_reads_back_with_empty_cells_as_not_measured(tmp_path, suffix):
    spec, path, simulation = table_file(tmp_path, "data" + suffix)
    data = load_data(spec, path)
    assert data.n == 6 and list(data.present["distance"]) == [True, True, False, True, True, True]
    np.testing.assert_array_equal(data.time, simulation.data.time)
    np.testing.assert_array_equal(data.robot["x"], simulation.data.robot["x"])
    present = data.present["distance"]
    np.testing.assert_array_equal(data.values["distance"][present], simulation.data.values["distance"][present])


def test_the_csv_layout(tmp_path):
    _, path, _ = table_file(tmp_path)
    lines = path.read_text().splitlines()
    assert lines[0] == "time,x,y,z,a,b,c,distance"
    assert lines[3].endswith(",")  # row 3: not measured: an empty cell


def test_vector_measurements_use_numbered_columns(tmp_path):
    ctx = Context()
    u = ctx.variable("u", vartype="uncertainty")
    m = Meas(name="p", model=vector(u, 2 * u, 3 * u), cov=1e-2)
    spec = Estimator(context=ctx, name="e", uncertaintyVar=["u"], measurements=[m])
    path = write_csv(tmp_path / "v.csv", ["time", "p.0", "p.1", "p.2"], [["0", "1", "2", "3"], ["1", "", "", ""]])
    data = load_data(spec, path)
    assert list(data.present["p"]) == [True, False]
    bad = write_csv(tmp_path / "w.csv", ["time", "p.0", "p.1", "p.2"], [["0", "1", "", "3"]])
    with pytest.raises(DataError, match=r"row 1, column 'p.1' is empty while other components of measurement 'p'"):
        load_data(spec, bad)
    missing = write_csv(tmp_path / "x.csv", ["time", "p.0", "p.1"], [["0", "1", "2"]])
    with pytest.raises(DataError, match=r"measurement 'p' has 3 components; column 'p.2' is missing"):
        load_data(spec, missing)


HEADER = ["time", "x", "y", "z", "a", "b", "c", "distance"]
GOOD = ["0", "0", "0", "0.8", "0", "3.14", "0", "0.6"]


@pytest.mark.parametrize("change, message", [
    ({1: {"x": "nan"}}, r"row 2, column 'x' is nan; a value is needed at every row"),
    ({2: {"y": ""}}, r"row 3, column 'y' is empty; a value is needed at every row"),
    ({1: {"distance": "NaN"}}, r"row 2, column 'distance' is nan; leave the cell empty"),
    ({2: {"time": "-1"}}, r"row 3, column 'time': the time goes backwards"),
    ({1: {"z": "abc"}}, r"row 2, column 'z': 'abc' is not a number"),
])
def test_bad_cells_are_named_by_row_and_column(tmp_path, change, message):
    spec = TABLE.table_model(Context())
    rows = []
    for k in range(3):
        row = dict(zip(HEADER, GOOD))
        row["time"] = str(k)
        row.update(change.get(k, {}))
        rows.append([row[h] for h in HEADER])
    with pytest.raises(DataError, match=message):
        load_data(spec, write_csv(tmp_path / "bad.csv", HEADER, rows))


@pytest.mark.parametrize("header, message", [
    (["time", "x", "y", "z", "a", "distance"], r"no column 'b' for the robot variable 'b'"),
    (HEADER + ["speed"], r"unknown column 'speed'; expected 'time', robot variables"),
    (HEADER + ["c1"], r"unknown column 'c1'; 'c1' is a measurement constraint"),
    (["x", "y", "z", "a", "b", "c", "distance"], r"no column 'time'"),
    (["time", "x", "y", "z", "a", "b", "c"], r"no measurement columns; expected some of distance"),
])
def test_missing_and_unknown_columns_are_named(tmp_path, header, message):
    spec = TABLE.table_model(Context())
    row = [dict(zip(HEADER, GOOD)).get(h, "1") for h in header]
    with pytest.raises(DataError, match=message):
        load_data(spec, write_csv(tmp_path / "cols.csv", header, [row]))


def test_a_ragged_row_and_a_missing_file(tmp_path):
    spec = TABLE.table_model(Context())
    path = tmp_path / "ragged.csv"
    path.write_text(",".join(HEADER) + "\n" + ",".join(GOOD[:-1]) + "\n")
    with pytest.raises(DataError, match=r"row 1 \(line 2\) has 7 cells; the header has 8"):
        load_data(spec, path)
    with pytest.raises(DataError, match="no such data file"):
        load_data(spec, tmp_path / "nope.csv")
