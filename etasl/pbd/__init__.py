"""Programming by demonstration: a probabilistic model of a population of demonstrated trajectories
(probabilistic PCA over progress-normalized, resampled demonstrations), its continuous form
p(s, x) = b(s) + H(s) x as eTaSL expressions, and its use as feature variables in a task.

demonstrations.py  checking, progress normalization, resampling, stacking
ppca.py            pPCA, likelihood, sampling, conditioning, prediction, consistency
noise.py           the residual: per time step, correlated in progress
predictive.py      the predictive model of fresh demonstrations from few (the default fit)
trajectory.py      the continuous model, as numbers and as expression graphs
estimation.py      shape (and timing) estimation from an executed part of a trajectory
task.py            demonstrated_trajectory(ctx, ...) and update_posterior(controller, ...)
model_file.py      model files (*.pbd.json) and demonstration files (*.demo.json)
commands.py        `etasl pbd` (entry point etasl.commands)
lua_library.py     require("pbd") (entry point etasl.lua_libraries)

A plug-in of the core: the core names none of this. The names below are imported on first use, so
that the Lua front-end, which loads lua_library.py at start, does not import the models.
"""

from importlib import import_module

_NAMES = {
    "Demonstration": "demonstrations", "DemonstrationSet": "demonstrations", "demonstration": "demonstrations",
    "prepare": "demonstrations", "stack": "demonstrations", "unstack": "demonstrations",
    "DurationPrior": "estimation", "OnlineShapeEstimator": "estimation", "ShapeEstimate": "estimation",
    "condition_on_path": "estimation", "estimate_extended_state": "estimation",
    "Consistency": "ppca", "Gaussian": "ppca", "PPCAModel": "ppca", "Prediction": "ppca",
    "Noise": "noise", "fit_predictive": "predictive",
    "DemonstratedTrajectory": "task", "demonstrated_trajectory": "task", "estimating_hook": "task",
    "update_posterior": "task", "Supervisor": "supervisor", "supervise": "supervisor",
    "TrajectoryMixture": "mixture", "fit_mixture": "mixture",
    "TrajectoryModel": "trajectory",
}

__all__ = sorted(_NAMES)


def __getattr__(name: str):
    if name not in _NAMES:
        raise AttributeError(f"module 'etasl.pbd' has no attribute {name!r}")
    value = getattr(import_module(f".{_NAMES[name]}", __name__), name)
    globals()[name] = value
    return value
