"""The example scripts a user runs by hand: each runs and writes what its docstring promises."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PNG = b"\x89PNG\r\n\x1a\n"


def run(*args: str) -> str:
    done = subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


def etasl(*args: str) -> str:
    return run("-m", "etasl.cli", *args)


def test_the_estimator_examples_simulate_calibrate_and_plot(tmp_path):
    out = run("examples/estimators/run_examples.py", str(tmp_path))
    for name in ("table_estimates.png", "calibration_estimates.png", "conveyor_tracking.png"):
        assert (tmp_path / name).read_bytes()[:8] == PNG, name
    table = json.loads((tmp_path / "table_result.json").read_text())
    assert table["converged"] and abs(table["estimates"]["table_height"] - 0.2) < 5 * table["std"]["table_height"]
    assert "conveyor with the estimator" in out


def test_the_pbd_plots_from_two_simulated_traces(tmp_path):
    free, blocked = tmp_path / "free.csv", tmp_path / "blocked.csv"
    etasl("simulate", "examples/pbd/obstacle.lua", "--duration", "5", "--set", "obstacle=0", "--out", str(free))
    etasl("simulate", "examples/pbd/obstacle.py", "--duration", "5", "--out", str(blocked))
    run("examples/pbd/plots.py", str(free), str(blocked), str(tmp_path))
    pictures = sorted(tmp_path.glob("*.png"))
    assert pictures and all(p.read_bytes()[:8] == PNG for p in pictures)
