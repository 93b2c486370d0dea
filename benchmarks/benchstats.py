"""Helpers shared by the benchmark scripts: statistics of per-call times and a description of the machine."""

from __future__ import annotations

import os
import platform
import time
from importlib import metadata

import numpy as np

PACKAGES = ("casadi", "daqp", "piqp", "pin", "pin-pink", "mink", "mujoco", "qpsolvers", "numpy")


def elapsed_s(start_ns: int) -> float:
    """Seconds since ``start_ns`` (a ``time.perf_counter_ns`` stamp)."""
    return (time.perf_counter_ns() - start_ns) * 1e-9


def stats_us(samples_ns: np.ndarray) -> dict[str, float]:
    """Median, p99, mean and max of per-call times given in ns, in µs."""
    us = np.asarray(samples_ns, dtype=float) * 1e-3
    return {
        "count": int(us.size),
        "median_us": float(np.median(us)),
        "p99_us": float(np.percentile(us, 99)),
        "mean_us": float(us.mean()),
        "max_us": float(us.max()),
    }


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as handle:
            for line in handle:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def load_average() -> tuple[float, float, float]:
    return tuple(round(v, 2) for v in os.getloadavg())


def versions() -> dict[str, str]:
    found = {}
    for name in PACKAGES:
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            found[name] = "not installed"
    return found


def machine() -> dict[str, object]:
    return {
        "nproc": len(os.sched_getaffinity(0)),
        "cpu": cpu_model(),
        "python": platform.python_version(),
        "packages": versions(),
    }
