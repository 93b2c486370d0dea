"""The settings of one context: rate, state decimation, driver, robot description, statechart, ...

They travel with an upload (``{"files": [...], "settings": {...}}``), are changed by control commands
(``rate 500``, ``fsm task.fsm.lua``) and are stored with the spec. Every field is checked; an
unknown field or a bad value is refused with the name of the field and what is valid.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

import msgspec
from msgspec import Meta
from msgspec.structs import force_setattr, replace

from etasl.errors import SpecError
from etasl.inputs import InputLimit, input_limits
from etasl.network.errors import ProtocolError
from etasl.schema import convert

MAX_RATE = 1000.0
DRIVER_KINDS = ("simulated", "zenoh")
COMMAND_KINDS = ("velocity", "position")
BACKENDS = ("daqp", "piqp")
ESTIMATOR_FILTERS = ("isam2", "kalman")  # etasl.estimators.online.FILTERS

Text = Annotated[str, Meta(min_length=1, max_length=256)]
Plain = bool | int | float | Annotated[str, Meta(max_length=4096)]  # a task parameter of crospi's kinds


class _Settings(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """Settings from JSON: every field checked by its type (etasl.schema), no unknown field."""


def _key(key: str, name: str) -> None:
    if any(c in key for c in "*$?#") or key.startswith("/") or key.endswith("/") or "//" in key:
        raise ValueError(f"{name} = {key!r}: a concrete Zenoh key (no '*', '$', '?', '#', no empty chunk)")


def _finite(values: Any, what: str) -> None:
    for name, v in values.items():
        for item in v if isinstance(v, list) else [v]:
            if isinstance(item, float) and not math.isfinite(item):
                raise ValueError(f"{what}.{name} = {v!r:.80}: expected a finite number")


class DriverSettings(_Settings):
    """The robot driver: the embedded simulated robot, or a robot on Zenoh keys of its own.

    The Zenoh driver contract: the robot publishes its joint state on ``state_key`` as JSON
    ``{"name": [...], "position": [...]}`` (``velocity``, ``time``, ``seq`` optional) and takes
    setpoints on ``command_key`` as JSON ``{"name", "velocity", "position", "time", "period",
    "seq", "hold"}`` (``command`` says which of velocity and position it follows; both are always
    sent). Once states came, none for ``timeout`` seconds, or a jump (a joint that moved more than
    ``jump_margin`` · its velocity limit · (the time between two states + ``timeout``) +
    ``jump_tolerance``; ``jump_margin`` 0: not watched) puts the context in its error state: zero
    setpoints, ``e_driver_timeout`` or ``e_driver_jump`` and ``e_error``, until a reset.
    """

    kind: Literal[DRIVER_KINDS] = "simulated"
    state_key: Text | None = None
    command_key: Text | None = None
    command: Literal[COMMAND_KINDS] = "velocity"
    timeout: Annotated[float, Meta(ge=0.001, le=60.0)] = 0.1
    jump_margin: Annotated[float, Meta(ge=0.0, le=1000.0)] = 1.5
    jump_tolerance: Annotated[float, Meta(ge=0.0, le=100.0)] = 0.01

    def __post_init__(self) -> None:
        if 0 < self.jump_margin < 1:
            raise ValueError(f"jump_margin = {self.jump_margin}: valid 0 (not watched) or 1 .. 1000")
        for name in ("state_key", "command_key"):
            if self.kind == "simulated":
                force_setattr(self, name, None)  # the embedded robot has no keys
            elif getattr(self, name) is None:
                raise ValueError(f"a zenoh driver needs {name}")
            else:
                _key(getattr(self, name), name)

    @classmethod
    def from_json(cls, data: Any, where: str = "settings.driver") -> "DriverSettings":
        return convert({"kind": data} if isinstance(data, str) else data, cls, where, ProtocolError)


class EstimatorSettings(_Settings):
    """The online estimator of a context: an Estimator{} the spec declares (``name``) and, optionally,
    the run-time level of the estimator language's override order: ``initial_value`` (name -> value,
    or a list in uncertaintyVar order), ``initial_cov`` (as in Estimator{}; its rows in the order of
    ``initial_cov_names`` when given), ``meas_cov`` (measurement name -> covariance), e.g. the
    estimates and covariance of an offline calibration; ``filter``: ``isam2`` (the incremental
    smoother, default) or ``kalman`` (the iterated Kalman filter). The estimator's
    own checks judge the values when the context is built."""

    name: Text
    initial_value: dict[str, Any] | list[Any] | None = None  # name -> value, or a list of values
    initial_cov: Any = None
    initial_cov_names: list[str] | None = None  # the variables of initial_cov's rows (default: uncertaintyVar order)
    meas_cov: dict[str, Any] | None = None  # measurement name -> covariance
    filter: Literal[ESTIMATOR_FILTERS] = "isam2"

    @classmethod
    def from_json(cls, data: Any, where: str = "settings.estimator") -> "EstimatorSettings | None":
        if data is None:
            return None
        return convert({"name": data} if isinstance(data, str) else data, cls, where, ProtocolError)


class CrospiSettings(_Settings):
    """What a crospi task (``require("task_requirements")``) reads besides its file: ``setup`` (an
    uploaded ``*.setup.json``: the robot of ``reqs.robot_model``), ``skills`` and ``skill`` (an
    uploaded task list and the task whose parameters the task gets; a JSON object of parameters needs
    no skill), ``parameters`` (name -> value, before the skill's), ``packages`` (names whose
    ``get_package_share_directory`` is the upload: a file inside such a package is found by its name
    among the uploaded files, which have no folders). Files are named as uploaded; see etasl.crospi."""

    setup: Text | None = None
    skills: Text | None = None
    skill: Text | None = None
    parameters: Annotated[dict[str, Plain | Annotated[list[Plain], Meta(max_length=10_000)]], Meta(max_length=256)] = {}
    packages: Annotated[tuple[Annotated[str, Meta(min_length=1, max_length=128)], ...], Meta(max_length=64)] = ()

    def __post_init__(self) -> None:
        if self.skill is not None and self.skills is None:
            raise ValueError(f"skill = {self.skill!r}: name the uploaded task list in skills")
        _finite(self.parameters, "parameters")

    @classmethod
    def from_json(cls, data: Any, where: str = "settings.crospi") -> "CrospiSettings | None":
        return None if data is None else convert(data, cls, where, ProtocolError)


class ContextSettings(_Settings):
    """rate (Hz, up to 1 kHz), decimation (a state sample every n ticks), autostart, driver, robot
    (a robot name of example-robot-data or an uploaded ``.urdf`` file, for dashboards), fsm (an
    uploaded statechart file; statecharts lists every file attached so far, which stays a
    statechart after ``fsm none``), event_postfix (events are sent as ``name@postfix``), backend,
    regularization, native (generated C code for the QP data, built in the background; default on),
    diagnostics (constraint errors and monitor values in the state), estimator (an estimator the spec
    declares, run online beside the task: EstimatorSettings), params (for Lua), input_limits (channel
    name or ``"*"`` -> ``{"value": .., "derivative": ..}``, the largest magnitudes an input accepts;
    default 1e6 for both, see ``etasl.inputs.InputLimit``), crospi (a crospi task's setup, skill
    parameters and packages: CrospiSettings)."""

    rate: Annotated[float, Meta(ge=0.1, le=MAX_RATE)] = 100.0
    decimation: Annotated[int, Meta(ge=1, le=100000)] = 10
    autostart: bool = True
    driver: DriverSettings = DriverSettings()
    robot: Text | None = None
    fsm: Text | None = None
    statecharts: Annotated[tuple[Text, ...], Meta(max_length=256)] = ()  # every file attached as a statechart so far
    event_postfix: Text | None = None
    backend: Literal[BACKENDS] = "daqp"
    regularization: Annotated[float, Meta(ge=1e-12, le=1.0)] | None = None
    native: bool = True
    diagnostics: bool = True
    estimator: EstimatorSettings | None = None
    params: Annotated[dict[str, float | Annotated[str, Meta(max_length=4096)]], Meta(max_length=256)] = {}
    input_limits: dict[str, InputLimit] = {}  # read by etasl.inputs.input_limits
    crospi: CrospiSettings | None = None

    def __post_init__(self) -> None:
        _finite(self.params, "params")

    @property
    def period(self) -> float:
        return 1.0 / self.rate

    @classmethod
    def from_json(cls, data: Any, base: "ContextSettings | None" = None, where: str = "settings") -> "ContextSettings":
        """Settings from JSON; fields not given keep their value in ``base`` (default: the defaults)."""
        if isinstance(data, dict):  # the short forms "driver": "zenoh", "estimator": "name"
            data = {k: {"kind": v} if k == "driver" and isinstance(v, str) else
                    {"name": v} if k == "estimator" and isinstance(v, str) else v for k, v in data.items()}
        given = convert({k: v for k, v in data.items() if k != "input_limits"} if isinstance(data, dict) else data,
                        cls, where, ProtocolError)
        changes = {name: getattr(given, name) for name in data}
        if "input_limits" in data:
            try:
                changes["input_limits"] = input_limits(data["input_limits"], f"{where}.input_limits")
            except SpecError as error:
                raise ProtocolError(str(error)) from None
        s = base or cls()
        known = changes.get("statecharts", s.statecharts)
        changes["statecharts"] = tuple(dict.fromkeys([*known, *([changes["fsm"]] if changes.get("fsm") else [])]))
        return replace(s, **changes)

    def to_json(self) -> dict[str, Any]:
        return msgspec.to_builtins(self)
