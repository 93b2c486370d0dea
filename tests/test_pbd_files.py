"""Trajectory models as files: `etasl pbd fit` from CSV demonstrations, reading a model file back,
and DemonstratedTrajectory{} in Lua (the Lua twin of the obstacle example gives the same document as
the Python one), also as the service builds it from uploaded files."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from etasl.cli import main
from etasl.document import dumps
from etasl.errors import SpecError
from etasl.lua import LuaOptions, load_lua_files
from etasl.context import Context
from etasl.pbd.commands import read_demonstration
from etasl.pbd.model_file import dumps_model, loads_model, read_model, save_model
from etasl.specfile import load_spec_files

EXAMPLE = Path(__file__).parents[1] / "examples" / "pbd"
sys.path.insert(0, str(EXAMPLE))
import obstacle  # noqa: E402


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    """The obstacle example's demonstrations as CSV files, fitted by `etasl pbd fit`."""
    folder = tmp_path_factory.mktemp("pbd")
    paths = obstacle.write_demonstrations(folder)
    out = folder / "obstacle.pbd.json"
    assert main(["pbd", "fit", *map(str, paths), "--out", str(out), "--points", str(obstacle.N_POINTS)]) == 0
    return out


def test_fitting_the_csv_files_gives_the_model_fitted_in_memory(fitted):
    from_files, in_memory = read_model(fitted), obstacle.model()
    for name in ("mean", "modes", "eigenvalues"):
        np.testing.assert_array_equal(getattr(from_files.ppca, name), getattr(in_memory.ppca, name))
    np.testing.assert_array_equal(from_files.ppca.noise.variance, in_memory.ppca.noise.variance)
    assert (from_files.ppca.noise.length, from_files.ppca.noise.white) == (in_memory.ppca.noise.length,
                                                                          in_memory.ppca.noise.white)
    np.testing.assert_array_equal(from_files.record.vectors, in_memory.record.vectors)
    np.testing.assert_array_equal(from_files.knots, in_memory.knots)
    np.testing.assert_array_equal(from_files.durations, in_memory.durations)
    np.testing.assert_array_equal(from_files.coefficients, in_memory.coefficients)


def test_the_example_model_file_is_the_fit_of_the_example_demonstrations(fitted):
    """Equal to rounding: another numpy or BLAS build rounds the eigen-decomposition differently."""
    stored, fresh = json.loads((EXAMPLE / "obstacle.pbd.json").read_text()), json.loads(fitted.read_text())
    assert stored.keys() == fresh.keys()
    for key in stored:
        assert _close(stored[key], fresh[key]), key


def _close(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_close(a[k], b[k]) for k in a)
    if isinstance(a, (list, float)) and not isinstance(a, bool):
        return np.allclose(np.asarray(a, dtype=float), np.asarray(b, dtype=float), rtol=1e-12, atol=1e-14)
    return a == b


def test_a_model_file_round_trips_with_equal_positions(tmp_path):
    model = obstacle.model()
    back = read_model(save_model(model, tmp_path / "m.pbd.json"))
    rng = np.random.default_rng(3)
    for s in rng.uniform(-0.1, 1.1, 7):
        x = rng.normal(size=model.n_modes)
        np.testing.assert_array_equal(back.position(s, x), model.position(s, x))
        np.testing.assert_array_equal(back.velocity(s, x), model.velocity(s, x))


@pytest.mark.parametrize("change, message", [
    (lambda d: d.pop("knots"), "m: missing field 'knots'"),
    (lambda d: d.update(extra=1), "m: unknown field 'extra'"),
    (lambda d: d.update(format="other"), "m: format 'other' version 2; expected 'etasl-pbd-model' version 2"),
    (lambda d: d.update(version=3), "m: format 'etasl-pbd-model' version 3; expected 'etasl-pbd-model' version 2"),
    (lambda d: d.update(dof=0), "m: dof = 0: expected an integer >= 1"),
    (lambda d: d.update(method="spline"), "m: method = 'spline'; valid: cubic, linear"),
    (lambda d: d["ppca"].update(mean=["a"]), "m: ppca.mean[0] = 'a': expected a number"),
    (lambda d: d["noise"]["variance"].pop(), "m: noise.variance: expected 150 variances > 0"),
    (lambda d: d["noise"].update(white=0.0), "m: noise: length = 0.2 must be >= 0 and white = 0.0 in (0, 1]"),
    (lambda d: d["fit"].update(kind="other"), "m: fit.kind = 'other'; valid: predictive, ppca"),
    (lambda d: d["fit"]["demonstrations"][0].pop(), "m: fit.demonstrations: expected rows of numbers"),
    (lambda d: d["ppca"]["modes"].pop(), "m: ppca.modes: 149 rows; ppca.mean has 150 entries"),
    (lambda d: d["ppca"].update(modes=0), "m: ppca.modes = 0: expected an array"),
    (lambda d: d.update(dof="3"), "m: dof = '3': expected an integer"),
    (lambda d: d.update(fitt=1), "m: unknown field 'fitt'; did you mean 'fit'?"),
    (lambda d: d["ppca"].update(eigenvalues=[1.0]), "m: ppca.eigenvalues: expected at least 3 values >= 0"),
    (lambda d: d["ppca"]["eigenvalues"].reverse(), "m: ppca.eigenvalues: expected at least 3 values >= 0"),
    (lambda d: d.update(durations=[]), "m: durations: expected null or a non-empty array"),
    (lambda d: d.update(knots=d["knots"][:-1]), "m: 49 knots x 3 dof does not match ppca.mean's 150 entries"),
])
def test_a_bad_model_file_is_refused_naming_the_field(change, message):
    data = json.loads(dumps_model(obstacle.model()))
    change(data)
    with pytest.raises(SpecError) as error:
        loads_model(json.dumps(data), "m")
    assert str(error.value).startswith(message)
    with pytest.raises(SpecError, match="m: not valid JSON"):
        loads_model("{", "m")


def test_a_model_file_that_is_not_text_is_refused(tmp_path):
    path = tmp_path / "m.pbd.json"
    path.write_bytes(b"\xff\xfe{}")
    with pytest.raises(SpecError, match=r"m.pbd.json: not UTF-8 text"):
        read_model(path)


def test_bad_csv_demonstrations_are_refused_with_file_row_and_column(tmp_path):
    path = tmp_path / "d.csv"
    path.write_text("time,x\n0,1\n0.1,oops\n")
    with pytest.raises(SpecError, match=r"d.csv: row 2, column 'x': 'oops' is not a number"):
        read_demonstration(path, None)
    path.write_text("time,x\n0,1\n0.1,\n")
    with pytest.raises(SpecError, match=r"d.csv: row 2, column 'x' is empty; a demonstration needs a finite number"):
        read_demonstration(path, None)
    path.write_text("time,x\n0,1\n0.1,inf\n")
    with pytest.raises(SpecError, match=r"d.csv: row 2, column 'x' is inf"):
        read_demonstration(path, None)
    path.write_text("time,x\n0,1\n0.1\n")
    with pytest.raises(SpecError, match=r"d.csv: row 2 \(line 3\) has 1 cells; the header has 2"):
        read_demonstration(path, None)
    path.write_text("time,x\n0,1\n0.1,2\n")
    with pytest.raises(SpecError, match=r"d.csv:1: no column 'y'; the columns are time, x"):
        read_demonstration(path, ["y"])
    path.write_text("t,x\n0,1\n")
    with pytest.raises(SpecError, match=r"d.csv:1: no column 'time'"):
        read_demonstration(path, None)
    path.write_bytes(b"\xff\xfe\x00t")
    with pytest.raises(SpecError, match=r"d.csv: not a CSV text file"):
        read_demonstration(path, None)
    path.write_text("\ufefftime,x\n0,1\n0.1,2\n\n")  # a spreadsheet's byte order mark, a blank last line
    np.testing.assert_array_equal(read_demonstration(path, None).positions, [[1.0], [2.0]])
    assert main(["pbd", "fit", str(path), "--out", str(tmp_path / "m.json")]) == 2  # not a .pbd.json name


def test_a_parquet_demonstration_reads_as_its_csv_twin(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    (tmp_path / "d.csv").write_text("time,x,y\n0,1,5\n0.1,2,6\n0.3,4,7\n")
    pq.write_table(pa.table({"time": [0.0, 0.1, 0.3], "x": [1, 2, 4], "y": [5.0, 6.0, 7.0]}), tmp_path / "d.parquet")
    csv, parquet = (read_demonstration(tmp_path / name, ["y", "x"]) for name in ("d.csv", "d.parquet"))
    np.testing.assert_array_equal(parquet.time, csv.time)
    np.testing.assert_array_equal(parquet.positions, [[5.0, 1.0], [6.0, 2.0], [7.0, 4.0]])
    np.testing.assert_array_equal(parquet.positions, csv.positions)
    pq.write_table(pa.table({"time": [0.0, 0.1], "x": pa.array([1.0, None])}), tmp_path / "gap.parquet")
    with pytest.raises(SpecError, match=r"gap.parquet: row 2, column 'x' is empty"):
        read_demonstration(tmp_path / "gap.parquet", None)
    pq.write_table(pa.table({"time": [0.0, 0.1], "x": ["a", "b"]}), tmp_path / "text.parquet")
    with pytest.raises(SpecError, match=r"text.parquet: column 'x' has type string; expected numbers"):
        read_demonstration(tmp_path / "text.parquet", None)


def test_the_lua_twin_gives_the_same_document_as_the_python_example(fitted):
    for on in (0.0, 1.0):
        lua = load_spec_files([EXAMPLE / "obstacle.lua"], {"obstacle": on, "model_file": str(fitted)})
        assert dumps(lua) == dumps(load_spec_files([EXAMPLE / "obstacle.py"], {"obstacle": on}))


def lua_spec(tmp_path, body: str, confine: bool = False) -> Context:
    spec = tmp_path / "task.lua"
    spec.write_text('require("context")\nrequire("pbd")\n' + body)
    return load_lua_files([spec], {}, Context(), LuaOptions(confine_files=confine))


def test_demonstrated_trajectory_fields_in_lua(tmp_path):
    save_model(obstacle.model(), tmp_path / "reach.pbd.json")
    ctx = lua_spec(tmp_path, """
        local t = DemonstratedTrajectory{ context = ctx, name = "reach", model = "reach.pbd.json", duration = 2 }
        assert(#t.shape == 3 and t.shape_names[1] == "reach:x1" and t.progress_name == "reach:s")
        assert(#t:points(4) == 4 and t:points(4)[4].s == 1.0)
        ctx:setOutputExpression("p", t.position)
    """)
    assert {"reach:x1", "reach:x2", "reach:x3", "reach:s"} <= set(ctx.variables)
    assert ctx.inputs["reach:duration"].default[0] == 2.0


@pytest.mark.parametrize("body, message", [
    ('DemonstratedTrajectory{ context = ctx, name = "r" }', "the field 'model' is required"),
    ('DemonstratedTrajectory{ context = ctx, name = "r", model = "reach.pbd.json", durration = 2 }',
     "unknown field 'durration'; did you mean 'duration'?"),
    ('DemonstratedTrajectory{ context = ctx, name = "r", model = "/etc/passwd" }',
     "file '/etc/passwd': here a spec reads only files uploaded with it"),
    ('DemonstratedTrajectory{ context = ctx, name = "r", model = "panda" }',  # a robot name is no model file
     "file 'panda': here a spec reads only files uploaded with it"),
    ('local t = DemonstratedTrajectory{ context = ctx, name = "r", model = "reach.pbd.json" }\nt.name = "x"',
     "DemonstratedTrajectory.name is read-only"),
    ('local t = DemonstratedTrajectory{ context = ctx, name = "r", model = "reach.pbd.json" }\nt:points(1e7)',
     "points(10000000.0): the count must be an integer 1 .. 10000"),
])
def test_demonstrated_trajectory_errors_in_lua_name_the_field_and_line(tmp_path, body, message):
    save_model(obstacle.model(), tmp_path / "reach.pbd.json")
    with pytest.raises(SpecError) as error:
        lua_spec(tmp_path, body, confine=True)
    assert message in str(error.value) and "task.lua:" in str(error.value)


def test_the_service_builds_the_lua_task_with_its_uploaded_model():
    from etasl.service.protocol import SpecFile
    from etasl.service.specs import build_context

    files = [SpecFile("obstacle.lua", (EXAMPLE / "obstacle.lua").read_text()),
             SpecFile("obstacle.pbd.json", (EXAMPLE / "obstacle.pbd.json").read_text())]
    ctx = build_context(files)
    assert dumps(ctx) == dumps(load_spec_files([EXAMPLE / "obstacle.py"]))
