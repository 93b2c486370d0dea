"""What the Lua side of a statechart file calls in Python, and the Lua views of engine objects.

``rfsm.init(model)`` builds a :class:`~etasl.fsm.engine.Statechart` (at most ``MAX_STATECHARTS`` per
file) and returns its *fsm*: the view of its root state. A view is a Lua table per statechart and
node: ``_fqn``, ``_id``, ``_parent``, one field per sub-node (its view) and, with event memory,
``emem`` (a live table of the state's counts). Hooks get these views (``fsm``, ``state``, a
transition's ``src``/``tgt``), and the rfsm functions map a view back to its statechart and node, so
``rfsm.send_events(fsm, ...)``, ``rfsm.step(fsm)`` act on that statechart (one that is not an fsm:
the statechart whose step runs).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import lupa.lua54 as lupa

from .engine import Statechart, running
from .errors import FsmError
from .lua_files import MAX_LOADS
from .machine import MNode, MState, MTransition, build

if TYPE_CHECKING:
    from .lua_loader import LuaStatechartRuntime

MAX_STATECHARTS = 100
SCRIPT_MAX_STEPS = 100_000  # a run of a statechart a file made (the file's limits bound its Lua code)


class ScriptExit(BaseException):
    """os.exit() of a script while it loads: ends the run (a BaseException: no hook's error handling
    catches it on its way out)."""


@dataclass(frozen=True, eq=False)
class Ref:
    """What a view stands for: a statechart and one of its nodes or transitions (None: the statechart)."""

    statechart: Statechart
    node: MNode | MTransition | None = None


class LuaHost:
    """The Python functions of one statechart sandbox (the ``host`` table of the prelude)."""

    def __init__(self, runtime: "LuaStatechartRuntime"):
        self.rt = runtime
        self.statecharts: list[Statechart] = []
        self._views: dict[int, dict[Any, Any]] = {}  # id(statechart) -> {node or transition: view}
        self._owners: dict[int, Statechart] = {}  # keeps the statecharts of the views alive
        self._loads = 0

    def table(self) -> Any:
        names = ("init", "step", "reset", "send", "actleaf", "active_conf", "mode", "exit", "step_hooks", "read",
                 "emem_get", "emem_set", "emem_all", "emem_reset", "printer", "log", "rows", "ctx_call",
                 "os_time", "os_clock", "os_exit")
        return self.rt.sandbox.table_from({name: getattr(self, name) for name in names})

    # --- statecharts ------------------------------------------------------------------------------
    def init(self, model: Any, where: str | None) -> Any:
        if len(self.statecharts) >= MAX_STATECHARTS:
            raise FsmError(f"rfsm.init: a statechart file makes at most {MAX_STATECHARTS} statecharts")
        machine = build(self.rt.convert(model))
        outer = running()
        statechart = Statechart(machine, ctx=outer.ctx if outer is not None else None, max_steps=SCRIPT_MAX_STEPS)
        self.statecharts.append(statechart)
        return self.view(statechart, None)

    def statechart_of(self, value: Any) -> Statechart | None:
        """The statechart of an fsm (a value rfsm.init returned), else None."""
        ref = self.rt.helpers.owner(value) if lupa.lua_type(value) == "table" else None
        return ref.statechart if isinstance(ref, Ref) and ref.node is None else None

    def step(self, ref: Ref, n: Any) -> bool:
        if isinstance(n, bool) or not isinstance(n, (int, float)) or math.isnan(n) or n < 1:
            raise FsmError(f"rfsm.step(fsm, n): n is a number of steps >= 1, got {n!r}")
        return ref.statechart.step(n)

    def reset(self, ref: Ref) -> None:
        ref.statechart.reset()

    def exit(self, ref: Ref) -> None:
        ref.statechart.exit()

    def send(self, ref: Ref | None, events: Any) -> None:
        statechart = ref.statechart if ref is not None else _current("rfsm.send_events")
        statechart.send_events(*[events[i] for i in range(1, len(events) + 1)])

    def actleaf(self, ref: Ref | None) -> str | None:
        return (ref.statechart if ref is not None else _current("rfsm.get_actleaf_fqn")).active_leaf

    def active_conf(self, ref: Ref) -> Any:
        return self.rt.sandbox.table(*ref.statechart.active_configuration())

    def mode(self, ref: Ref) -> str:
        if not isinstance(ref.node, MState) and ref.node is not None:
            raise FsmError("rfsm.get_sta_mode: the argument is not a state")
        return ref.statechart.mode(ref.node.fqn if ref.node is not None else "root")

    def step_hooks(self, ref: Ref, which: str, hooks: Any) -> None:
        """Runs the Lua list ``hooks`` (rfsm.pre/post_step_hook_add) at each step of the statechart."""
        rt, statechart = self.rt, ref.statechart
        fsm = self.view(statechart, None)

        def run(_fsm: Statechart, events: list[str]) -> None:
            rt.call(rt.helpers.run_hooks, hooks, fsm, rt.sandbox.table(*events),
                    what=f"statechart {rt.chunkname}: a {which}-step hook")

        (statechart.pre_step_hooks if which == "pre" else statechart.post_step_hooks).append(run)

    def read(self, name: Any, caller: Any = "rfsm.load") -> tuple[str, str]:
        caller = caller if caller in ("rfsm.load", "dofile") else "rfsm.load"
        files = self.rt.files
        if files is None:
            raise FsmError(f"{caller}('{name}'): this statechart was given as text, with no files beside it")
        self._loads += 1
        if self._loads > MAX_LOADS:
            raise FsmError(f"{caller}('{name}'): a statechart loads at most {MAX_LOADS} files")
        display, text = files.read(name, caller)
        self.rt.sources[display] = text
        return ("--" + text if text.startswith("#") else text), f"@{display}"

    # --- event memory ------------------------------------------------------------------------------
    def emem_get(self, ref: Ref, event: Any) -> int | None:
        return ref.statechart.emem(_state_of(ref).fqn).get(event) if isinstance(event, str) else None

    def emem_set(self, ref: Ref, event: Any, count: Any) -> None:
        if not isinstance(event, str) or isinstance(count, bool) or not isinstance(count, int):
            raise FsmError("emem: a state's event memory maps event names to counts (integers)")
        ref.statechart.emem_set(_state_of(ref).fqn, event, count)

    def emem_all(self, ref: Ref) -> Any:
        return self.rt.sandbox.table_from(ref.statechart.emem(_state_of(ref).fqn))

    def emem_reset(self, ref: Ref) -> None:
        ref.statechart.emem_reset(_state_of(ref).fqn)

    # --- printers and rfsm.pp ------------------------------------------------------------------------
    def printer(self, ref: Ref, level: str, value: Any) -> None:
        """``fsm.dbg = f`` after rfsm.init: the statechart's printer of that level."""
        printer = self.rt.printer(value, level, "root")
        ref.statechart.set_printer(level, printer)

    def log(self, ref: Ref, level: str, *parts: Any) -> None:
        """fsm.dbg(...), fsm.warn(...) ... called from Lua: the statechart's printer of that level."""
        ref.statechart.log(level, *parts)

    def rows(self, ref: Ref) -> Any:
        statechart, rows = ref.statechart, []
        for node in statechart.machine.nodes.values():
            if isinstance(node, MState):
                kind = "CS" if node.is_composite else "LS"
                rows.append(self.rt.sandbox.table_from({"depth": node.fqn.count("."), "id": node.name, "kind": kind,
                                                        "mode": statechart.mode(node.fqn)}))
        return self.rt.sandbox.table(*rows)

    # --- ctx and os ---------------------------------------------------------------------------------
    def ctx_call(self, name: str, *args: Any) -> None:
        ctx = _current(f"ctx:{name}").ctx
        if ctx is None:
            raise FsmError(f"ctx:{name}(): this statechart drives no task")
        args = tuple(a for a in args if a is not None)
        if any(not isinstance(a, str) for a in args):
            raise FsmError(f"ctx:{name}() takes strings, got {', '.join(lua_kind(a) for a in args)}")
        if name == "activate_cmd":
            ctx.activate_cmd(_one_string(name, args, "command (e.g. '+global.moving')"))
        elif name == "activate":
            ctx.activate_cmd(f"+{_one_string(name, args)}")
        elif name == "deactivate":
            ctx.activate_cmd(f"-{_one_string(name, args)}")
        else:
            ctx.set_finish_status()

    def os_time(self, date: Any = None) -> int:
        if date is not None:
            raise FsmError("os.time(t): a statechart has os.time() (the current time) only")
        return int(time.time())

    def os_clock(self) -> float:
        return time.process_time()

    def os_exit(self, code: Any = None, close: Any = None) -> None:
        """os.exit() ends a script (a file running the statecharts it made) while it loads, as rFSM's
        example scripts end; elsewhere it is refused."""
        if not (self.rt.loading and self.statecharts):
            raise FsmError("os.exit(): a statechart cannot end the program (a script that runs the statecharts it "
                           "made with rfsm.init may end its own run so)")
        raise ScriptExit(code)

    # --- views ---------------------------------------------------------------------------------------
    def view(self, statechart: Statechart, obj: MNode | MTransition | None) -> Any:
        """The Lua view of a statechart's node or transition (None or its root: the fsm)."""
        views = self._views.get(id(statechart))
        if views is None:
            views = self._views[id(statechart)] = self._node_views(statechart)
            self._owners[id(statechart)] = statechart
        key = statechart.machine.root if obj is None else obj
        if key not in views:
            views[key] = self._transition_view(statechart, key, views)
        return views[key]

    def _node_views(self, statechart: Statechart) -> dict[Any, Any]:
        sandbox, helpers, machine = self.rt.sandbox, self.rt.helpers, statechart.machine
        views: dict[Any, Any] = {}
        for node in machine.nodes.values():  # parents come before their children
            table = sandbox.table(_fqn=node.fqn, _id=node.name)
            root = node is machine.root
            views[node] = helpers.view(Ref(statechart, None if root else node), table,
                                       machine.emem and isinstance(node, MState), root,
                                       "state" if isinstance(node, MState) else "connector")
            parent = node.parent
            table._parent = views[parent] if parent is not None else table
            if parent is not None:
                views[parent][node.name] = table
        return views

    def _transition_view(self, statechart: Statechart, tr: MTransition, views: dict[Any, Any]) -> Any:
        table = self.rt.sandbox.table(src=views[tr.src], tgt=views[tr.target], events=self.rt.sandbox.table(
            *(tr.events or ())), pn=tr.pn)
        return self.rt.helpers.view(Ref(statechart, tr), table, False, False, "transition")


def _state_of(ref: Ref) -> MState:
    node = ref.node if ref.node is not None else ref.statechart.machine.root
    if not isinstance(node, MState):
        raise FsmError(f"emem: {getattr(node, 'fqn', 'a transition')} is not a state")
    return node


def _current(what: str) -> Statechart:
    statechart = running()
    if statechart is None:
        raise FsmError(f"{what}: only available while the statechart runs (in its hooks), or on an fsm of rfsm.init")
    return statechart


def _one_string(name: str, args: tuple[Any, ...], what: str = "group name") -> str:
    if len(args) != 1 or not isinstance(args[0], str):
        raise FsmError(f"ctx:{name}() takes one {what}, got {len(args)} arguments")
    return args[0]


def lua_kind(value: Any) -> str:
    if value is None:
        return "nothing"
    kind = lupa.lua_type(value)
    if kind:
        return f"a Lua {kind}"
    return {bool: "a boolean", str: "a string"}.get(type(value), "a number" if isinstance(value, (int, float)) else
                                                     f"a {type(value).__name__}")

