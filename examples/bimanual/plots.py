"""The two plots of the seed's Fig. 4 from a demonstrator trace.

(a) both end effector paths in the horizontal plane with the nominal circles;
(b) the left path velocity d(progress_left)/dt against time.

Usage: python examples/bimanual/plots.py TRACE.csv [OUTDIR]   (default out/)
"""

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from etasl.sim import read_trace  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from bimanual import CIRCLE_RADIUS, LEFT_CENTER, RIGHT_CENTER  # noqa: E402


def path_velocity(trace: dict[str, np.ndarray]) -> np.ndarray:
    return np.gradient(trace["progress_left"], trace["time"])


def plot_paths(trace: dict[str, np.ndarray], out: Path) -> None:
    fig, ax = plt.subplots(figsize=(6, 6))
    angle = np.linspace(0, 2 * np.pi, 400)
    for center, color, label in ((LEFT_CENTER, "tab:blue", "left"), (RIGHT_CENTER, "tab:red", "right")):
        c = center.value()
        ax.plot(c[0] + CIRCLE_RADIUS * np.cos(angle), c[1] + CIRCLE_RADIUS * np.sin(angle), "--", color=color,
                alpha=0.5, label=f"nominal {label}")
        ax.plot(trace[f"{label}_x"], trace[f"{label}_y"], color=color, label=f"{label} end effector")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")
    ax.legend(loc="best", fontsize=8)
    ax.set_title("End effector paths (horizontal plane)")
    fig.savefig(out, dpi=120, bbox_inches="tight")
    plt.close(fig)


def plot_path_velocity(trace: dict[str, np.ndarray], out: Path) -> None:
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(trace["time"], path_velocity(trace))
    ax.axhline(0.2, ls="--", color="gray", label="nominal 0.2 m/s")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("left path velocity [m/s]")
    ax.legend(loc="best")
    fig.savefig(out, dpi=120, bbox_inches="tight")
    plt.close(fig)


def main(trace_path: str, out_dir: str = "out") -> None:
    trace = read_trace(Path(trace_path))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plot_paths(trace, out / "bimanual_paths.png")
    plot_path_velocity(trace, out / "bimanual_path_velocity.png")
    print(f"plots written to {out / 'bimanual_paths.png'} and {out / 'bimanual_path_velocity.png'}")


if __name__ == "__main__":
    main(*sys.argv[1:3])
