"""The seed's demonstrator (Fig. 4): what the figure shows, asserted on a simulated trace."""

import sys
from pathlib import Path

import numpy as np
import pytest

from etasl.robot import RobotModel
from etasl.sim import simulate
from etasl.specfile import load_spec_files

EXAMPLE = Path(__file__).parents[1] / "examples" / "bimanual"
sys.path.insert(0, str(EXAMPLE))
import bimanual  # noqa: E402

DT = 0.01


@pytest.fixture(scope="module")
def trace():
    ctx = load_spec_files([EXAMPLE / "bimanual.py"])
    result = simulate(ctx, duration=12.0, dt=DT)
    assert result.error is None
    return result


@pytest.fixture(scope="module")
def pr2():
    return RobotModel.from_urdf("pr2")


def test_demonstrator_has_the_seeds_size(trace):
    robot = [c for c in trace.columns if c.endswith("_joint")]
    assert len(robot) == 17
    assert "progress_left" in trace.columns and "cam_distance" in trace.columns


def test_both_hands_track_their_circles_within_a_millimetre(trace):
    on_circles = trace.column("time") > 3.0
    assert trace.column("left_error")[on_circles].max() < 1e-3
    assert trace.column("right_error")[on_circles].max() < 1e-3
    assert trace.column("left_error")[0] > 0.05  # they start outside the circles


def test_left_path_velocity_is_nominal_away_from_the_crossing_and_lower_near_it(trace):
    t = trace.column("time")
    velocity = np.gradient(trace.column("progress_left"), t)
    hands_apart = np.hypot(trace.column("left_x") - trace.column("right_x"),
                           trace.column("left_y") - trace.column("right_y"))
    far = (t > 1.5) & (hands_apart > 0.2)
    near = (t > 1.5) & (hands_apart < 0.15)
    assert far.sum() > 300 and near.sum() > 10
    assert np.allclose(velocity[far], 0.2, atol=2e-3)
    assert velocity[near].min() < 0.15


def test_no_joint_position_or_velocity_limit_is_exceeded(trace, pr2):
    for name, (lower, upper) in pr2.position_limits.items():
        if name in trace.columns:
            q = trace.column(name)
            assert q.min() >= lower - 1e-6 and q.max() <= upper + 1e-6, name
    for name, vmax in pr2.velocity_limits.items():
        if name in trace.columns:
            speed = np.abs(np.diff(trace.column(name))) / DT
            assert speed.max() <= vmax * (1 + 1e-6), name


def test_links_never_come_closer_than_the_collision_bound(trace):
    assert trace.column("min_link_distance").min() >= bimanual.COLLISION_MARGIN - 1e-3


def test_camera_follows_the_right_hand(trace):
    assert trace.column("camera_error")[trace.column("time") > 3.0].max() < 5e-3
