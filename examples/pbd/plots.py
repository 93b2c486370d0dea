"""The demonstrations and the robot's path with and without the planar obstacle, from two traces.

Usage: etasl simulate examples/pbd/obstacle.py --duration 5 --set obstacle=0 --out out/pbd_free.csv
       etasl simulate examples/pbd/obstacle.py --duration 5 --out out/pbd_obstacle.csv
       python examples/pbd/plots.py out/pbd_free.csv out/pbd_obstacle.csv [OUTDIR]   (default out/)
"""

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from etasl.sim import read_trace  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from obstacle import PLANE_NORMAL, PLANE_POINT, demonstrations  # noqa: E402

VIEWS = (("y", "z"), ("y", "x"))


def plane_height(x):
    """z of the plane at x (the plane contains the y direction)."""
    n = PLANE_NORMAL
    return PLANE_POINT[2] - n[0] * (x - PLANE_POINT[0]) / n[2]


def main(free: Path, blocked: Path, out: Path) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    for k, (_, positions) in enumerate(demonstrations()):
        for ax, view in zip(axes, VIEWS):
            columns = ["xyz".index(a) for a in view]
            ax.plot(positions[:, columns[0]], positions[:, columns[1]], color="0.7", lw=0.8,
                    label="demonstrations" if k == 0 else None)
    traces = {}
    for path, color, label in ((free, "tab:blue", "robot, no obstacle"), (blocked, "tab:red", "robot, obstacle")):
        traces[label] = trace = read_trace(path)
        for ax, (h, v) in zip(axes, VIEWS):
            ax.plot(trace[h], trace[v], color=color, lw=2, label=label)
    for (label, trace), style in zip(traces.items(), ("b--", "r--")):
        axes[0].plot(trace["y"], plane_height(trace["x"]), style, lw=1, label=f"plane above the path ({label})")
    for ax, (h, v) in zip(axes, VIEWS):
        ax.set_xlabel(f"{h} [m]")
        ax.set_ylabel(f"{v} [m]")
    axes[0].legend(fontsize=8)
    out.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out / "pbd_obstacle.png", dpi=100)
    print(f"plot written to {out / 'pbd_obstacle.png'}")


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3] if len(sys.argv) > 3 else "out"))
