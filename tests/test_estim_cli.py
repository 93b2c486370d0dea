"""The offline calibration job: etasl simulate-measurements and etasl calibrate."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from etasl.cli import main

EXAMPLES = Path(__file__).parents[1] / "examples" / "estimators"
TRUTH = ["--truth", "table_height=0.2", "--truth", "table_angle1=0.2", "--truth", "table_angle2=-0.2"]


def trajectory(path, n=25, seed=0):
    rng = np.random.default_rng(seed)
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["time", "x", "y", "z", "a", "b", "c"])
        for k in range(n):
            writer.writerow([0.1 * k, rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), 0.8, rng.uniform(-3, 3),
                             np.pi + rng.uniform(-0.2, 0.2), 0.0])
    return path




@pytest.mark.parametrize("spec, suffix", [("table.lua", ".csv"),
                                         ("table.py", ".parquet")])
def test_simulate_then_calibrate_writes_the_result_and_the_plot(tmp_path, capsys, spec, suffix):
    data = tmp_path / f"data{suffix}"
    code = main(["simulate-measurements", str(EXAMPLES / spec), "--trajectory", str(trajectory(tmp_path / "t.csv")),
                 *TRUTH, "--seed", "3", "--out", str(data)])
    assert code == 0 and "simulated 25 measurements at 25 rows (seed 3)" in capsys.readouterr().out
    out, plot = tmp_path / "result.json", tmp_path / "fig7.png"
    code = main(["calibrate", str(EXAMPLES / spec), "--data", str(data), "--out", str(out), "--plot", str(plot),
                 *TRUTH, "--progress"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    result = json.loads(out.read_text())
    for key in ("estimates", "std", "covariance", "nis", "consistent", "converged", "iterations"):
        assert key in result
    assert result["converged"] and result["consistent"] and result["observability"]["observable"]
    assert list(result["estimates"]) == ["table_height", "table_angle1", "table_angle2"]
    assert np.array(result["covariance"]).shape == (3, 3)
    for name, truth in (("table_height", 0.2), ("table_angle1", 0.2), ("table_angle2", -0.2)):
        assert abs(result["estimates"][name] - truth) < 3 * result["std"][name]
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "calibrate: 100%|" in captured.err  # the progress bar (tqdm)
    assert "table_height =" in captured.out and "consistent" in captured.out


def test_bad_data_is_reported_with_row_and_column(tmp_path, capsys):
    data = tmp_path / "bad.csv"
    data.write_text("time,x,y,z,a,b,c,distance\n0,0,0,0.8,0,3.1,0,0.6\n1,0,nan,0.8,0,3.1,0,0.6\n")
    code = main(["calibrate", str(EXAMPLES / "table.py"), "--data", str(data), "--out", str(tmp_path / "r.json")])
    assert code == 2
    assert "row 2, column 'y' is nan" in capsys.readouterr().err


def test_an_unobservable_problem_is_a_warning_and_in_the_result(tmp_path, capsys):
    data = tmp_path / "one_point.csv"
    data.write_text("time,x,y,z,a,b,c,distance\n" + "".join(f"{k},0.1,0.2,0.8,0,3.1,0,0.6\n" for k in range(10)))
    out = tmp_path / "r.json"
    assert main(["calibrate", str(EXAMPLES / "table.py"), "--data", str(data), "--out", str(out)]) == 0
    assert "warning: the data do not determine 2 direction(s)" in capsys.readouterr().err
    observability = json.loads(out.read_text())["observability"]
    assert not observability["observable"] and len(observability["unobservable_directions"]) == 2


def test_run_time_covariance_and_unknown_names(tmp_path, capsys):
    data = tmp_path / "d.csv"
    main(["simulate-measurements", str(EXAMPLES / "table.py"), "--trajectory", str(trajectory(tmp_path / "t.csv")),
          *TRUTH, "--out", str(data)])
    out = tmp_path / "r.json"
    assert main(["calibrate", str(EXAMPLES / "table.py"), "--data", str(data), "--out", str(out),
                 "--cov", "distance=1e-4"]) == 0
    assert json.loads(out.read_text())["std"]["table_height"] > 1e-3
    assert main(["calibrate", str(EXAMPLES / "table.py"), "--data", str(data), "--out", str(out),
                 "--cov", "dist=1e-4"]) == 2
    assert "no measurement 'dist'" in capsys.readouterr().err
    assert main(["simulate-measurements", str(EXAMPLES / "table.py"), "--trajectory", str(tmp_path / "t.csv"),
                 "--truth", "table_height=0.2", "--out", str(data)]) == 2
    assert "no true value for uncertainty variable(s) table_angle1, table_angle2" in capsys.readouterr().err
