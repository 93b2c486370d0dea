"""Trapezoidal motion profiles (create_motionprofile_trapezoidal) against their closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from etasl.context import Context
from etasl.errors import SpecError
from etasl.expr import constant, initial_value
from etasl.motionprofile import MotionProfileTrapezoidal


def closed_form(t: float, start: float, end: float, vmax: float, amax: float, duration: float | None = None):
    """Position of the minimum-time trapezoid, stretched in time to ``duration``."""
    d = abs(end - start)
    s = 1.0 if end >= start else -1.0
    t1 = vmax / amax
    if d > amax * t1 * t1:
        T = 2 * t1 + (d - amax * t1 * t1) / vmax
    else:
        t1 = math.sqrt(d / amax)
        T = 2 * t1
    tau = t * T / (duration or T)
    if tau <= 0:
        return start
    if tau >= T:
        return end
    if tau < t1:
        return start + s * amax * tau * tau / 2
    if tau < T - t1:
        return start + s * amax * t1 * t1 / 2 + s * vmax * (tau - t1)
    return end - s * amax * (T - tau) ** 2 / 2


def profile(*outputs):
    ctx = Context()
    mp = MotionProfileTrapezoidal()
    mp.setProgress(ctx.time)
    for start, end, vmax, amax in outputs:
        mp.addOutput(constant(start), constant(end), constant(vmax), constant(amax))
    return mp


@pytest.mark.parametrize("start, end, vmax, amax", [(-1.0, 2.0, 1.5, 0.5), (0.0, 4.0, 1.0, 2.0), (3.0, -1.0, 0.5, 1.0)])
def test_one_output_is_the_trapezoid(start, end, vmax, amax):
    mp = profile((start, end, vmax, amax))
    x = mp.get_output_profile(0)
    duration = mp.get_duration().value({"time": 0.0})
    for t in np.linspace(-0.5, duration + 0.5, 41):
        assert x.value({"time": t}) == pytest.approx(closed_form(t, start, end, vmax, amax), abs=1e-12)


def test_cruise_duration():
    mp = profile((0.0, 4.0, 1.0, 2.0))  # ramp 0.5 s (0.25 each side), cruise 3.5 m at 1 m/s
    assert mp.get_duration().value({"time": 0.0}) == pytest.approx(4.5)


def test_outputs_are_synchronised_on_the_longest():
    outputs = ((-1.0, 2.0, 1.5, 0.5), (-2.0, 2.0, 1.5, 0.5), (0.0, 0.1, 1.0, 1.0))
    mp = profile(*outputs)
    duration = mp.get_duration().value({"time": 0.0})
    assert duration == pytest.approx(2 * math.sqrt(8.0))  # the second: 4 = 0.5 * t1^2 ... triangle
    for i, (start, end, vmax, amax) in enumerate(outputs):
        x = mp.get_output_profile(i)
        for t in np.linspace(0.0, duration, 17):
            assert x.value({"time": t}) == pytest.approx(closed_form(t, start, end, vmax, amax, duration), abs=1e-12)
        assert x.value({"time": duration}) == pytest.approx(end)


def test_derivative_towards_time_is_the_velocity():
    from etasl.expr import derivative

    mp = profile((0.0, 4.0, 1.0, 2.0))
    ctx_time = mp.progress
    v = derivative(mp.get_output_profile(0), ctx_time)
    assert v.value({"time": 2.0}) == pytest.approx(1.0)
    assert v.value({"time": 0.1}) == pytest.approx(0.2)


def test_start_values_may_be_expressions():
    ctx = Context()
    q = ctx.variable("q", vartype="robot", initial=0.5)
    mp = MotionProfileTrapezoidal(ctx.time)
    mp.addOutput(initial_value(ctx.time, q), constant(1.5), constant(1.0), constant(1.0))
    assert mp.getStartValue(0) is not None and mp.nrOfOutputs() == 1
    assert mp.get_output_profile(0).dependencies() >= {"time"}


def test_misuse_is_refused():
    mp = profile((0.0, 1.0, 1.0, 1.0))
    with pytest.raises(SpecError, match="out of range"):
        mp.get_output_profile(1)
    mp.get_duration()
    with pytest.raises(SpecError, match="add all outputs first"):
        mp.addOutput(constant(0.0), constant(1.0), constant(1.0), constant(1.0))
    with pytest.raises(SpecError, match="must be > 0"):
        MotionProfileTrapezoidal().addOutput(0.0, 1.0, 0.0, 1.0)
    with pytest.raises(SpecError, match="setProgress"):
        empty = MotionProfileTrapezoidal()
        empty.addOutput(0.0, 1.0, 1.0, 1.0)
        empty.get_duration()
