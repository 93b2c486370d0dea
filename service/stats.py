"""Deadline statistics of a rate loop: period error (interval between tick starts minus the period),
compute time per tick (the tick and what it publishes: events, the state sample), missed deadlines. Recording is two array writes; percentiles are computed
only when a snapshot is asked for (outside the tick)."""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DeadlineSnapshot:
    ticks: int
    missed: int  # deadlines that passed without a tick (a tick started more than a period late; re-anchored)
    period_error_us: dict[str, float]  # p50, p99, max of |interval - period| over the window
    compute_us: dict[str, float]  # mean, p99, max of the tick's own duration over the window
    window: int

    def to_json(self) -> dict:
        return {"ticks": self.ticks, "missed": self.missed, "period_error_us": self.period_error_us,
                "compute_us": self.compute_us, "window": self.window}


class DeadlineStats:
    """A ring buffer of the last ``window`` ticks."""

    def __init__(self, period: float, window: int = 4096):
        self.period = period
        self._errors = np.zeros(window)
        self._compute = np.zeros(window)
        self._lock = threading.Lock()
        self.reset(period)

    def reset(self, period: float) -> None:
        with self._lock:
            self.period = period
            self.ticks = 0
            self.missed = 0
            self.busy = 0.0  # seconds spent ticking since the reset
            self.late = 0  # ticks that started more than half a period after their deadline
            self._count = 0
            self._last_start: float | None = None

    def record(self, start: float, compute: float) -> None:
        i = self._count % self._errors.size
        if self._last_start is not None:
            self._errors[i] = abs(start - self._last_start - self.period)
            self._compute[i] = compute
            self._count += 1
        self._last_start = start
        self.ticks += 1
        self.busy += compute

    def miss(self, ticks: int = 1) -> None:
        """``ticks`` deadlines passed without a tick (the loop re-anchors after them)."""
        self.missed += max(1, ticks)

    def interrupt(self) -> None:
        """The loop paused (stopped, handed over): the next interval is not a period."""
        self._last_start = None

    def snapshot(self) -> DeadlineSnapshot:
        with self._lock:
            n = min(self._count, self._errors.size)
            errors, compute = self._errors[:n] * 1e6, self._compute[:n] * 1e6
        if n == 0:
            zero = {"p50": 0.0, "p99": 0.0, "max": 0.0}
            return DeadlineSnapshot(self.ticks, self.missed, zero, {"mean": 0.0, "p99": 0.0, "max": 0.0}, 0)
        p50, p99 = np.percentile(errors, [50, 99])
        return DeadlineSnapshot(
            self.ticks, self.missed,
            {"p50": round(float(p50), 1), "p99": round(float(p99), 1), "max": round(float(errors.max()), 1)},
            {"mean": round(float(compute.mean()), 1), "p99": round(float(np.percentile(compute, 99)), 1),
             "max": round(float(compute.max()), 1)}, n)
