"""Programming by demonstration: a probabilistic model of a population of demonstrated trajectories
(probabilistic PCA over progress-normalized, resampled demonstrations), its continuous form
p(s, x) = b(s) + H(s) x as eTaSL expressions, and its use as feature variables in a task.

demonstrations.py  checking, progress normalization, resampling, stacking
ppca.py            closed-form pPCA, likelihood, sampling, conditioning, prediction, consistency
trajectory.py      the continuous model, as numbers and as expression graphs
estimation.py      shape (and timing) estimation from an executed part of a trajectory
task.py            demonstrated_trajectory(ctx, ...) and update_posterior(controller, ...)
"""

from .demonstrations import Demonstration, DemonstrationSet, demonstration, prepare, stack, unstack
from .estimation import (
    DurationPrior,
    OnlineShapeEstimator,
    ShapeEstimate,
    condition_on_path,
    estimate_extended_state,
)
from .ppca import Consistency, Gaussian, PPCAModel, Prediction
from .task import DemonstratedTrajectory, demonstrated_trajectory, estimating_hook, update_posterior
from .trajectory import TrajectoryModel

__all__ = [
    "Consistency", "DemonstratedTrajectory", "Demonstration", "DemonstrationSet", "DurationPrior", "Gaussian",
    "OnlineShapeEstimator", "PPCAModel", "Prediction", "ShapeEstimate", "TrajectoryModel", "condition_on_path",
    "demonstrated_trajectory", "demonstration", "estimate_extended_state", "estimating_hook", "prepare", "stack",
    "unstack", "update_posterior",
]
