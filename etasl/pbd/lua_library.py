"""``require("pbd")``: the Lua library of etasl.pbd, reached by the core through the entry point
``etasl.lua_libraries`` (pyproject.toml). This module only declares names; the implementation
(etasl.pbd.task, model_file) is imported when a spec calls ``DemonstratedTrajectory{}``.

``DemonstratedTrajectory{ context, name, model = 'file.pbd.json', duration | progress, weight, K,
progress_weight, progress_K, start_time, component }`` returns the trajectory (tag ``DemonstratedTrajectory``):
its fields ``FIELDS`` (read only; ``traj.consistency`` is the supervisor's monitor value) and the methods
``at(s)``, ``points(n)``, ``mean(s [, k])``, ``mean_at(s)``. Groups are numbered from 1 in Lua (``component``,
``mean(s, k)``), as the channels ``<name>:component_k``.

``TrajectorySupervisor{ context, trajectory, executed, period, probability }`` supervises a trajectory
in every run of the spec (etasl.pbd.supervisor.supervise): it writes ``traj.consistency`` each period
and, for a model of two groups, follows the group nearest the executed part.
"""

from __future__ import annotations

from importlib import resources
from typing import Any, Callable

from ..errors import SpecError
from ..lua.bridge import LuaLibrary, ObjectTag
from ..lua.fields import TableConstructor
from ..lua.values import lua_type, to_number

MAX_POINTS = 10_000  # Python work the Lua instruction cap does not see
FIELDS = ("name", "position", "progress", "progress_name", "shape", "shape_names", "duration_input", "consistency",
          "consistency_input")
CONSTRUCTOR_FIELDS = ("context", "name", "model", "duration", "progress", "weight", "K", "progress_weight",
                      "progress_K", "start_time", "component")
HELP = ("  DemonstratedTrajectory{ context = ctx, name = '...', model = 'file.pbd.json', "
        "duration = seconds [the demonstrated mean] (or progress = expression), weight [1], K [2], "
        "progress_weight [0.1], progress_K [1], start_time [0], component [the heaviest group: 1, 2, ...] }")


def _point_count(count: Any) -> int:
    n = to_number(count, "points: count")
    if not (n == int(n) and 1 <= n <= MAX_POINTS):
        raise SpecError(f"points({count!r}): the count must be an integer 1 .. {MAX_POINTS}")
    return int(n)


def _component(k: Any, t: Any) -> int | None:
    """A Lua group number (1, 2, ...: as the channels <name>:component_k) as a Python index."""
    if k is None:
        return None
    n = to_number(k, "component")
    count = len(getattr(t, "components", ())) or 1
    if not (n == int(n) and 1 <= n <= count):
        raise SpecError(f"DemonstratedTrajectory: component = {k!r}; the model has {count} group(s): 1 .. {count}")
    return int(n) - 1


METHODS: dict[str, Callable[..., Any]] = {
    "at": lambda t, s: t.at(s),  # p(s, x) at another progress
    "points": lambda t, count: [{"s": s, "position": p} for s, p in t.points(_point_count(count))],
    "mean": lambda t, s, k=None: t.mean(s, _component(k, t)),  # b(s) (of group k), as an expression
    "mean_at": lambda t, s: t.components[t.component].position(to_number(s, "mean_at: s")).tolist(),  # numbers
}


def _demonstrated_trajectory(ctx: Any, f: dict[str, Any]) -> Any:
    from .model_file import read_model
    from .task import demonstrated_trajectory

    name = f["name"]
    if not isinstance(name, str) or not name:
        raise SpecError(f"DemonstratedTrajectory: field name must be a non-empty string, got {lua_type(name)}")
    if not isinstance(f["model"], str):
        raise SpecError(f"DemonstratedTrajectory '{name}': field model must be a file name, got {lua_type(f['model'])}")
    options = {k: f[k] for k in CONSTRUCTOR_FIELDS[3:-1] if f.get(k) is not None}
    model = read_model(f["model"])
    options["component"] = _component(f.get("component"), model)
    return demonstrated_trajectory(ctx, name, model, **options)


SUPERVISOR_FIELDS = ("context", "trajectory", "executed", "period", "probability")
SUPERVISOR_HELP = ("  TrajectorySupervisor{ context = ctx, trajectory = traj, executed = the robot's position "
                   "(a Vector or a list of expressions), period [0.1 s], probability [0.99] }")


def _trajectory_supervisor(ctx: Any, f: dict[str, Any]) -> Any:
    from .supervisor import supervise
    from .task import DemonstratedTrajectory

    if not isinstance(f["trajectory"], DemonstratedTrajectory):
        raise SpecError(f"TrajectorySupervisor: field trajectory must be a DemonstratedTrajectory, got "
                        f"{lua_type(f['trajectory'])}")
    executed = f["executed"]
    if lua_type(executed) == "table":  # a Lua list of scalar expressions
        executed = [executed[k] for k in range(1, len(executed) + 1)]
    options = {k: to_number(f[k], f"TrajectorySupervisor: {k}") for k in SUPERVISOR_FIELDS[3:] if f.get(k) is not None}
    supervise(ctx, f["trajectory"], executed, **options)
    return f["trajectory"]


LIBRARY = LuaLibrary(
    source=resources.files(__package__).joinpath("pbd.lua").read_text(encoding="utf-8"),
    globals=("DemonstratedTrajectory", "TrajectorySupervisor"),
    tags={"DemonstratedTrajectory": ObjectTag("etasl.pbd.task.DemonstratedTrajectory", METHODS, FIELDS)},
    constructors={"DemonstratedTrajectory": TableConstructor(
        "DemonstratedTrajectory", CONSTRUCTOR_FIELDS, ("context", "name", "model"), _demonstrated_trajectory, HELP,
        file_fields=("model",), string_fields=("name", "model")),
        "TrajectorySupervisor": TableConstructor(
            "TrajectorySupervisor", SUPERVISOR_FIELDS, ("context", "trajectory", "executed"), _trajectory_supervisor,
            SUPERVISOR_HELP)},
)
