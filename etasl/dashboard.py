"""A Rerun live dashboard of contexts, fed with their state samples and events.

Targets: ``spawn`` (a local viewer), ``grpc [URL]`` (a running viewer; default
``rerun+http://127.0.0.1:9876/proxy``), ``web [PORT [GRPC_PORT]]`` (a gRPC server, port ``GRPC_PORT``
(default 9876), plus the web viewer served from the installed rerun-sdk wheel on port ``PORT``
(default 9090), no internet needed) or a file ``NAME.rrd``. Rerun's servers listen on all interfaces
(0.0.0.0; rerun-sdk has no bind address option): serve ``web`` only behind a firewall (or reach it
through an SSH tunnel). The address of a ``web`` target is the viewer's URL with ``?url=`` naming the
gRPC server, so that a browser opening it shows the live data.

Per context ``<ctx>``:

* ``<ctx>/<robot name>``: the robot of the context's ``robot`` setting (a robot name of
  example-robot-data or an uploaded URDF), its frames prefixed with ``<ctx>/``; and
  ``<ctx>/robot/joints/<joint>``: the transform of each joint that is a robot variable of the same
  name, logged from each sample;
* ``<ctx>/joints``, ``<ctx>/velocities``, ``<ctx>/features``: time series, one line per variable
  (the joints' measured positions, the velocities commanded to the robot, the features);
  ``<ctx>/measured_velocities``: the joint velocities the robot measured, when its driver gives them
  (a robot on the driver contract that publishes ``velocity``), beside the commanded ones;
* ``<ctx>/constraints``: each active constraint row's error; ``<ctx>/monitors``: monitor values;
* ``<ctx>/estimates`` and ``<ctx>/estimates_std``: an online estimator's estimates and their standard
  deviations;
* ``<ctx>/outputs``: the scalar outputs as time series; ``<ctx>/outputs/<name>``: a Vector or Frame
  output as a point with the path it traced (in the robot's root frame when there is a robot);
* ``<ctx>/events``: text log entries; ``<ctx>/statechart``, ``<ctx>/groups`` and ``<ctx>/status``:
  text log entries when the statechart state, the active groups or the status change.

Samples are logged on the timeline ``time`` (the context's controller time, in seconds) at most
``max_rate`` times a second per context (the state stream may be faster).

``etasl simulate --rerun`` streams a run the same way (:class:`SimulationView`, one context named after
the task file), on the timeline ``sim_time`` (the simulated clock), every tick up to ``max_rate`` samples
a simulated second. ``etasl calibrate --rerun`` shows each measurement against the model's prediction
at the estimate (:func:`show_measurements`).
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable
from urllib.parse import quote

import numpy as np

from .ending import end_after
from .network.errors import ServiceError

DEFAULT_GRPC = "rerun+http://127.0.0.1:9876/proxy"
SIMULATION_RATE = 200.0  # samples a simulated second at most, with simulate --rerun
DEFAULT_WEB_PORT, DEFAULT_GRPC_PORT = 9090, 9876
TARGETS = "spawn, web [PORT [GRPC_PORT]], grpc [URL] or FILE.rrd"  # the target forms, for error messages
TRAIL = 2000  # points kept of an output's path
SHUTDOWN_S = 5.0  # after Ctrl-C, a web target's process ends within this


@dataclass
class _ContextView:
    robot: Any = None  # rerun.urdf.UrdfTree
    frame: str | None = None  # the robot's root frame: the outputs are drawn in it
    joints: dict[str, Any] = field(default_factory=dict)
    series: dict[str, tuple[str, ...]] = field(default_factory=dict)  # entity -> names it was declared with
    trails: dict[str, list[list[float]]] = field(default_factory=dict)
    last: dict[str, Any] = field(default_factory=dict)
    logged_at: float = -1e9
    robot_checked: bool = False


class Dashboard:
    """Thread-safe: Zenoh callbacks of several contexts may call it at once."""

    def __init__(self, target: str, robot_of: Callable[[str], Path | None] | None = None, max_rate: float = 30.0,
                 application: str = "etasl", timeline: str = "time", sample_clock: bool = False):
        """``max_rate``: samples a second per context, a second of the wall clock or, with ``sample_clock``, of
        the samples' own ``time`` (a simulation runs faster than the wall clock)."""
        import rerun as rr

        self.rr = rr
        self.rec = rr.RecordingStream(application)
        self.robot_of = robot_of or (lambda name: None)
        self.min_interval = 1.0 / max_rate if max_rate > 0 else 0.0
        self.timeline = timeline
        self.sample_clock = sample_clock
        self.target = target
        self._views: dict[str, _ContextView] = {}
        self._lock = threading.Lock()
        self.address = self._open(target)

    def _open(self, target: str) -> str:
        kind, _, rest = target.partition(" ")
        if kind == "spawn":
            self.rec.spawn()
            return "a spawned viewer"
        if kind == "grpc":
            url = rest.strip() or DEFAULT_GRPC
            self.rec.connect_grpc(url)
            return url
        if kind == "web":
            web_port, grpc_port = web_ports(target)
            uri = self.rec.serve_grpc(grpc_port=grpc_port)
            self.rr.serve_web_viewer(web_port=web_port, open_browser=False, connect_to=uri)
            return f"the web viewer at http://localhost:{web_port}/?url={quote(uri, safe='')} (data {uri})"
        if target.endswith(".rrd"):
            Path(target).parent.mkdir(parents=True, exist_ok=True)
            self.rec.save(target)
            return target
        raise ServiceError(f"rerun target {target!r}: use {TARGETS}")

    def close(self) -> None:
        with self._lock:
            self.rec.flush()
            self.rec.disconnect()

    # --- input ---------------------------------------------------------------------------------
    def on_event(self, context: str, text: str, time_s: float | None = None) -> None:
        with self._lock:
            view = self._view(context)
            if time_s is None:
                time_s = view.last.get("time", 0.0)
            self.rec.set_time(self.timeline, duration=float(time_s))
            level = "ERROR" if text.startswith("e_error") else "INFO"
            self.rec.log(self._path(context, "events"), self.rr.TextLog(text, level=level))

    def on_state(self, context: str, state: dict[str, Any]) -> None:
        now = float(state.get("time", 0.0)) if self.sample_clock else time.monotonic()
        with self._lock:
            view = self._view(context)
            changed = self._log_changes(context, view, state)
            if now - view.logged_at < self.min_interval * (1 - 1e-6) and not changed:  # a tick of exactly 1/max_rate passes
                return
            view.logged_at = now
            self.rec.set_time(self.timeline, duration=float(state.get("time", 0.0)))
            self._log_robot(context, view, state.get("positions", {}))
            for group in ("positions", "velocities", "measured_velocities", "features", "constraints", "monitors"):
                values = state.get(group) or {}
                entity = "joints" if group == "positions" else group
                if values:
                    self._series(context, view, entity, values)
            self._log_outputs(context, view, state.get("outputs") or {})
            estimates = state.get("estimates") or {}
            if estimates.get("values"):
                self._series(context, view, "estimates", estimates["values"])
                self._series(context, view, "estimates_std", estimates["std"])

    # --- pieces --------------------------------------------------------------------------------
    def _view(self, context: str) -> _ContextView:
        view = self._views.get(context)
        if view is None:
            view = self._views[context] = _ContextView()
        return view

    def _path(self, context: str, *parts: str) -> str:
        escape = self.rr.escape_entity_path_part
        return "/".join([escape(context), *(escape(p) for p in parts)])

    def _log_changes(self, context: str, view: _ContextView, state: dict[str, Any]) -> bool:
        changed = False
        for key, entity in (("fsm", "statechart"), ("active", "groups"), ("status", "status")):
            value = state.get(key)
            if value is not None and value != view.last.get(key):
                self.rec.set_time(self.timeline, duration=float(state.get("time", 0.0)))
                text = " ".join(value) if isinstance(value, list) else str(value)
                self.rec.log(self._path(context, entity), self.rr.TextLog(text, level="INFO"))
                changed = True
        view.last = {"fsm": state.get("fsm"), "active": state.get("active"), "status": state.get("status"),
                     "time": state.get("time", 0.0)}
        return changed

    def _series(self, context: str, view: _ContextView, entity: str, values: dict[str, float]) -> None:
        names = tuple(values)
        path = self._path(context, entity)
        if view.series.get(path) != names:
            view.series[path] = names
            self.rec.log(path, self.rr.SeriesLines(names=list(names)), static=True)
        data = [np.nan if v is None else float(v) for v in values.values()]
        self.rec.log(path, self.rr.Scalars(data))

    def _log_outputs(self, context: str, view: _ContextView, outputs: dict[str, Any]) -> None:
        scalars = {n: v for n, v in outputs.items() if isinstance(v, (int, float))}
        if scalars:
            self._series(context, view, "outputs", scalars)
        for name, value in outputs.items():
            point = _position(value)
            if point is None:
                continue
            if name not in view.trails and view.frame is not None:
                for entity in (self._path(context, "outputs", name), self._path(context, "outputs", name, "path")):
                    self.rec.log(entity, self.rr.CoordinateFrame(view.frame), static=True)
            trail = view.trails.setdefault(name, [])
            trail.append(point)
            del trail[:-TRAIL]
            self.rec.log(self._path(context, "outputs", name), self.rr.Points3D([point], radii=0.01))
            self.rec.log(self._path(context, "outputs", name, "path"), self.rr.LineStrips3D([trail]))

    def _log_robot(self, context: str, view: _ContextView, positions: dict[str, float]) -> None:
        if not view.robot_checked:
            view.robot_checked = True
            urdf = self.robot_of(context)
            if urdf is not None:
                self._load_robot(context, view, urdf)
        for name, joint in view.joints.items():
            if name in positions and positions[name] is not None:
                self.rec.log(self._path(context, "robot", "joints", name),
                             joint.compute_transform(float(positions[name]), clamp=False))

    def _load_robot(self, context: str, view: _ContextView, urdf: Path) -> None:
        _find_meshes_of_example_robot_data()
        tree = self.rr.urdf.UrdfTree.from_file_path(urdf, entity_path_prefix=context,
                                                    frame_prefix=f"{context}/")
        log = getattr(tree, "log_to_recording", None) or tree.log_urdf_to_recording  # renamed in rerun-sdk 0.46
        log(self.rec)
        view.robot = tree
        view.frame = f"{context}/{tree.root_link().name}"
        view.joints = {j.name: j for j in tree.joints() if j.joint_type in ("revolute", "continuous", "prismatic")}



class SimulationView:
    """Streams an ``etasl simulate`` run to a Dashboard as the service's state samples would: pass
    :meth:`before_tick` and :meth:`on_tick` to etasl.sim.simulate, and a statechart's coordination through
    :meth:`coordinated` (for its state).

    A tick gives one sample at the time it started (the trace's row): the joint positions, features,
    active groups and statechart state it started from, with their constraint errors and monitor values
    (etasl.diagnostics); then the velocities the tick commanded, the outputs and the events it fired.
    """

    def __init__(self, dashboard: Dashboard, context: str, linger: float | None = None):
        self.dashboard, self.context, self.linger = dashboard, context, linger
        self.coordinator: Any = None
        self._diagnostics: Any = None
        self._sample: dict[str, Any] | None = None

    def finish(self, code: int) -> None:
        """After the run (exit status ``code``): a web target goes on serving (``linger`` seconds, None:
        until Ctrl-C), then the dashboard is closed (:func:`serve_then_close`)."""
        serve_then_close(self.dashboard, self.linger, code)

    def close(self) -> None:
        self.dashboard.close()

    def coordinated(self, coordination: Callable[[Any], Any]) -> Callable[[Any], Any]:
        """``coordination`` (simulate's argument), keeping the coordinator it makes."""
        def start(controller):
            self.coordinator = coordination(controller)
            return self.coordinator

        return start

    def before_tick(self, controller) -> None:
        from .diagnostics import Diagnostics

        if self._diagnostics is None or self._diagnostics.controller is not controller:
            self._diagnostics = Diagnostics(controller)
        errors, monitors = self._diagnostics.values()
        c = controller
        self._sample = {
            "context": self.context, "time": c.time, "status": "running",
            "positions": dict(zip(c.robot_names, c.joint_positions.tolist())),
            "features": {n: c.value_of(n) for n in c.feature_names},
            "constraints": errors, "monitors": monitors, "active": c.active_group_names(),
            "fsm": self.coordinator.active_leaf if self.coordinator is not None else None,
        }

    def on_tick(self, controller, result) -> None:
        if self._sample is None:  # no before_tick: the state after the tick
            self.before_tick(controller)
        sample: dict[str, Any] = self._sample or {}
        self._sample = None
        sample["velocities"] = dict(zip(controller.robot_names, np.asarray(result.joint_velocities).tolist()))
        sample["outputs"] = {n: _plain(v) for n, v in controller.last_outputs().items()}
        if not result.ok:
            sample["status"] = "error"
        elif controller.finished:
            sample["status"] = "finished"
        self.dashboard.on_state(self.context, sample)
        for event in result.events:
            self.dashboard.on_event(self.context, event.name, event.time)
        if not result.ok and result.message:
            self.dashboard.on_event(self.context, f"e_error: {result.message}", sample["time"])


@dataclass
class MeasurementSeries:
    """One measurement of a calibration at the data rows where it was taken: the measured values and the
    model's prediction at the estimate (rows x components)."""

    name: str
    components: tuple[str, ...]
    rows: np.ndarray
    time: np.ndarray
    measured: np.ndarray
    predicted: np.ndarray


def show_measurements(target: str, title: str, series: list[MeasurementSeries],
                      estimates: dict[str, tuple[float, float]]) -> Dashboard:
    """Logs ``<title>/<measurement>/measured`` (points) and ``<title>/<measurement>/predicted`` (lines), one
    series per component, on the timelines ``row`` (the data row) and ``time`` (the data's time column);
    ``<title>/estimates/<name>``: each estimate with its standard deviation, as text. Returns the
    dashboard: :func:`keep_serving`, then close it."""
    dashboard = Dashboard(target)
    rr, rec, path = dashboard.rr, dashboard.rec, dashboard._path
    for s in series:
        indexes = [rr.TimeColumn("row", sequence=np.asarray(s.rows, dtype=np.int64)),
                   rr.TimeColumn("time", duration=np.asarray(s.time, dtype=float))]
        for kind, values, style in (("measured", s.measured, rr.SeriesPoints), ("predicted", s.predicted, rr.SeriesLines)):
            entity = path(title, s.name, kind)
            rec.log(entity, style(names=[f"{c} {kind}" for c in s.components]), static=True)
            rec.send_columns(entity, indexes=indexes,
                             columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=float).reshape(len(s.rows), -1)))
    for name, (value, std) in estimates.items():
        rec.log(path(title, "estimates", name), rr.TextLog(f"{name} = {value:.6g} (std {std:.3g})"), static=True)
    return dashboard


def simulation_view(args: Any) -> SimulationView | None:
    """``etasl simulate --rerun``: the run streamed to Rerun, the robot of ``--robot``; None without."""
    from .errors import EtaslError
    from .robot import find_robot_urdf

    if args.rerun is None:
        if args.robot or args.rerun_linger is not None:
            raise EtaslError(f"{'--robot' if args.robot else '--rerun-linger'} is an option of --rerun: give --rerun too")
        return None
    target = rerun_target(args.rerun) or "spawn"  # (never None: --rerun was given)
    urdf = find_robot_urdf(args.robot) if args.robot else None
    dashboard = Dashboard(target, robot_of=lambda context: urdf, max_rate=SIMULATION_RATE, timeline="sim_time",
                          sample_clock=True)
    print(f"Rerun: {dashboard.address}", flush=True)
    return SimulationView(dashboard, Path(args.spec[-1]).stem, args.rerun_linger)


def add_simulate_rerun(commands: Any) -> None:
    """Adds ``--rerun``, ``--robot`` and ``--rerun-linger`` to ``etasl simulate`` (an ``etasl.commands``
    entry point: the core's command line names no dashboard)."""
    simulate = commands.choices.get("simulate")
    if simulate is None:
        return
    simulate.add_argument("--rerun", nargs="*", metavar="TARGET",
                          help="stream the run to Rerun on the simulated clock: alone a spawned viewer; web [PORT "
                               "[GRPC_PORT]] (the web viewer, defaults 9090 and 9876, listening on all interfaces; "
                               "served after the run until Ctrl-C); grpc [URL] (a running viewer); or FILE.rrd")
    simulate.add_argument("--robot", metavar="ROBOT_OR_URDF",
                          help="with --rerun: the robot to show, a robot name of example-robot-data or a .urdf file")
    simulate.add_argument("--rerun-linger", type=float, default=None, metavar="S",
                          help="with --rerun web: serve S seconds after the run instead of until Ctrl-C")
    simulate.set_defaults(view=simulation_view)


def keep_serving(dashboard: Dashboard, seconds: float | None, say: Callable[[str], None] = print) -> bool:
    """After a run, a ``web`` target goes on serving the data (its gRPC server holds them; the browser
    holds no copy to reload from) for ``seconds`` (None: until Ctrl-C). Other targets return at once: a
    spawned or connected viewer has the data, a file is written. True when Ctrl-C ended the serving."""
    if dashboard.target.split()[:1] != ["web"]:
        return False
    deadline = None if seconds is None else time.monotonic() + seconds
    try:
        say(f"serving {dashboard.address} " + ("until Ctrl-C" if seconds is None else f"for {seconds:g} s"))
        while deadline is None or time.monotonic() < deadline:
            time.sleep(0.2 if deadline is None else max(0.0, min(0.2, deadline - time.monotonic())))
    except KeyboardInterrupt:
        return True
    return False


def serve_then_close(dashboard: Dashboard, seconds: float | None, code: int) -> None:
    """:func:`keep_serving`, then :meth:`Dashboard.close`. After a Ctrl-C the process ends within
    SHUTDOWN_S with exit status ``code``, even when Rerun's web server holds on to a connection at the
    interpreter's exit (rerun-io/rerun#1843)."""
    try:
        if keep_serving(dashboard, seconds, lambda line: print(line, flush=True)):
            end_after(SHUTDOWN_S, code)
    finally:
        dashboard.close()


def _plain(value: Any) -> Any:
    """An output value as the state stream has it: a number, or nested lists."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    return float(value) if isinstance(value, (int, float, np.floating)) else value

def web_ports(target: str, name: str | None = None) -> tuple[int, int]:
    """The web viewer and gRPC ports of a ``web [PORT [GRPC_PORT]]`` target; a ServiceError naming the target
    (as ``name``, default ``rerun target 'web …'``) and the bad field otherwise. Starts nothing."""
    name = name or f"rerun target {target!r}"
    kind, *words = target.split() or [""]
    if kind != "web" or len(words) > 2:
        raise ServiceError(f"{name}: use {TARGETS}")
    ports = [DEFAULT_WEB_PORT, DEFAULT_GRPC_PORT]
    for i, (field_name, word) in enumerate(zip(("web viewer port (PORT)", "gRPC port (GRPC_PORT)"), words)):
        port = int(word) if word.isascii() and word.isdigit() else 0
        if not 1 <= port <= 65535:
            raise ServiceError(f"{name}: {field_name} {word!r} is not an integer 1..65535")
        ports[i] = port
    if ports[0] == ports[1]:
        raise ServiceError(f"{name}: web viewer port (PORT) and gRPC port (GRPC_PORT) are both {ports[0]}")
    return ports[0], ports[1]


def _find_meshes_of_example_robot_data() -> None:
    """Rerun's URDF loader resolves ``package://example-robot-data/...`` through ROS_PACKAGE_PATH."""
    from etasl.errors import EtaslError
    from etasl.robot import robots_directory

    try:
        share = str(robots_directory().parent.parent)
    except EtaslError:
        return
    paths = [p for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if p]
    if share not in paths:
        os.environ["ROS_PACKAGE_PATH"] = os.pathsep.join(paths + [share])


def _position(value: Any) -> list[float] | None:
    """The point of a Vector (3 numbers) or a Frame (4x4) output."""
    array = np.asarray(value, dtype=float) if isinstance(value, list) else None
    if array is None:
        return None
    if array.shape == (3,):
        return array.tolist()
    if array.shape == (4, 4):
        return array[:3, 3].tolist()
    return None


def rerun_target(values: list[str] | None) -> str | None:
    """``--rerun`` alone: spawn a viewer; ``--rerun web [PORT [GRPC_PORT]]``; ``--rerun grpc [URL]``;
    ``--rerun FILE.rrd``."""
    if values is None:
        return None
    if not values:
        return "spawn"
    target = " ".join(values)
    if values[0] == "web":
        web_ports(target, name=f"--rerun {target}")
    elif len(values) > 2 or (len(values) == 2 and values[0] != "grpc"):
        raise ServiceError(f"--rerun {target}: use {TARGETS}")
    return target
