"""rFSM's Lua syntax: a file that returns ``rfsm.state{...}``, loaded into the Python model.

The file runs in the sandbox of task specifications (:class:`etasl.lua.sandbox.Sandbox`: no ``io``,
``debug`` but its getinfo, ``package``, ``load*``, ``dofile``; caps on Lua memory, instructions and
seconds). Its globals are the sandbox's plus:

* ``rfsm``: the model elements ``rfsm.state{}`` (aliases ``sista``, ``csta``), ``rfsm.trans{}`` /
  ``rfsm.transition{}``, ``rfsm.conn{}`` / ``rfsm.connector{}``; ``rfsm.yield`` (in a ``doo``:
  ``rfsm.yield(true)`` = idle); the operational functions on statecharts of etasl's engine:
  ``rfsm.init(model)`` (returns the fsm), ``step(fsm, n)``, ``run``, ``send_events(fsm, ...)``,
  ``reset``, ``get_actleaf_fqn``, ``get_active_conf``, ``get_sta_mode(state)``,
  ``pre/post_step_hook_add/rm``, ``exit_state(fsm, fsm)``; ``rfsm.load(file)`` (a file beside the
  statechart, see :mod:`etasl.fsm.lua_files`) and ``rfsm.load_str(text)``; the predicates
  ``is_state`` ... Other fields of rFSM's module (its internal functions) are refused by name.
* ``require`` of rFSM's extensions: ``rfsm.timeevent`` (``e_after(seconds | function [, id])``,
  ``e_at``, ``set_gettime_hook(f)``, ``f`` returning nanoseconds), ``rfsm.emem`` (event memory:
  each state view's ``emem`` table, ``emem_reset(state)``), ``rfsm.ext`` (``gen_monitor_state``,
  ``seqand``, see :mod:`etasl.fsm.seqand`), ``rfsm.pp`` (``gen_dbgcolor``, ``dbgcolorize``,
  ``dbgcolor``, ``fsm2str``), ``rfsm.await`` (``await(e1, e2)`` always works, see
  :mod:`etasl.fsm.awaits`), ``rfsm.checkevents``, ``ansicolors``, and the old names
  (``rfsm_timeevent``, ``rfsmpp`` ...). Modules that need another runtime (``rfsm.rtt``, ``lsdbus``)
  or rFSM's internals (``rfsm.marsh``, ``utils``) are refused by name.
* ``ctx``: the coordination view of the task context: ``ctx:activate_cmd(cmd)``, ``ctx:activate(name)``,
  ``ctx:deactivate(name)``, ``ctx:setFinishStatus()``. It acts on the task of the statechart that is
  running (the specification methods of a task file are not there: the controller has compiled the
  task already).
* ``os.time``, ``os.clock``, ``os.difftime`` (the rest of ``os`` is refused by name) and ``arg``
  (the script's arguments: none).

A state table's named fields are its sub-states and connectors (tables made by ``rfsm.state`` and
``rfsm.conn``) and its hooks ``entry``, ``exit``, ``doo``; its list part holds its transitions
(``src``, ``tgt``, ``events``, ``guard``, ``effect``, ``pn``; events are names, predicate functions
and time events). Lua functions become hooks called through the sandbox, each call under the hook
limits; ``doo`` runs as a Lua coroutine. Lua tables have no order, so sub-states are ordered by their
first mention in their parent's transitions, then by name. The root's fields ``dbg``, ``info``,
``warn``, ``err`` (``true``: print, ``false``, or a function) are the statechart's printers and
``getevents`` its hook of outside events (see :mod:`etasl.fsm.engine`); ``idle_hook`` (rFSM calls
it instead of going idle) is refused.

A file that returns no state but runs statecharts itself (``rfsm.init``, ``rfsm.run``: rFSM's
example scripts) is a script: :func:`load_lua_file` runs it (``etasl fsm run``). While a file loads,
the hooks its statecharts run count against the load's limits; later each hook call has its own.

Python reads the file's tables raw (no ``__index`` runs) and takes names, events and commands only
as strings (a table's ``__tostring`` would run outside any limit). Each call into Lua is a guard of
:mod:`etasl.watchdog` naming the file and the hook, so a watchdog (``etasl simulate``) or the
service's stall watch can say what ran when a hook does not return.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any, Callable, Iterator

import lupa.lua54 as lupa

from etasl import watchdog
from etasl.lua.sandbox import LuaLimits, Sandbox

from .engine import Statechart, running
from .errors import FsmError, FsmModelError
from .lua_files import StatechartFiles
from .lua_host import LuaHost, ScriptExit, lua_kind
from .lua_prelude import PRELUDE
from .machine import MAX_DEPTH, MAX_NODES, MAX_TRANSITIONS, MTransition
from .model import Connector, State, Transition, check_node_name, trans
from .seqand import SeqAnd
from .timeevents import TimeEvent, _seconds

PRINTERS = ("dbg", "info", "warn", "err")
TRANSITION_FIELDS = ("src", "tgt", "events", "guard", "effect", "pn")
SEQAND_FIELDS = ("order", "step", "run", "idle_doo", "seqanddbg", "entry", "exit")
NS_PER_S = 1e9


class LuaError(FsmError, RuntimeError):
    """An error in the Lua code of a statechart (its message has the file and line)."""


@dataclass(frozen=True)
class LuaStatechartLimits:
    """Caps of the sandbox: for loading the file, and for each call of a hook (or resume of a doo)."""

    max_memory: int = 64 * 2**20
    load_instructions: int = 50_000_000
    load_seconds: float = 10.0
    hook_instructions: int = 5_000_000
    hook_seconds: float = 1.0


@dataclass
class LuaFile:
    """What running a statechart file gave: the root state it returned (None for a script) and the
    statecharts it made with rfsm.init (a script's, already run as far as it ran them)."""

    root: State | None
    statecharts: list[Statechart] = field(default_factory=list)
    exit_code: Any = None  # what a script gave os.exit


def load_lua_statechart(source: str, chunkname: str = "statechart.lua", limits: LuaStatechartLimits | None = None,
                        files: StatechartFiles | None = None) -> State:
    """Runs an rFSM file in a new sandbox and converts the state it returns (see the module docstring);
    ``files``: what ``rfsm.load`` may read (none: refused)."""
    return LuaStatechartRuntime(limits or LuaStatechartLimits(), files).load(source, chunkname)


def load_lua_file(source: str, chunkname: str = "statechart.lua", limits: LuaStatechartLimits | None = None,
                  files: StatechartFiles | None = None, print_sink: Callable[[str], None] | None = None) -> LuaFile:
    """Runs an rFSM file, a statechart or a script (see the module docstring)."""
    runtime = LuaStatechartRuntime(limits or LuaStatechartLimits(), files, print_sink)
    root = runtime.run(source, chunkname)
    return LuaFile(root, list(runtime.host.statecharts), runtime.exit_code)


class LuaStatechartRuntime:
    """One sandbox holding one statechart file, and the bridge from its Lua hooks to the engine."""

    def __init__(self, limits: LuaStatechartLimits, files: StatechartFiles | None = None,
                 print_sink: Callable[[str], None] | None = None):
        self.limits, self.files = limits, files
        self.sandbox = Sandbox(LuaLimits(limits.max_memory, limits.load_instructions, limits.load_seconds), print_sink)
        self.host = LuaHost(self)
        rfsm, ctx, require, self.helpers = self.sandbox.runtime.execute(
            PRELUDE, self.host.table(), self.sandbox.api.load, name="=etasl:rfsm.lua", mode="t")
        g = self.sandbox.globals
        g.rfsm, g.ctx, g.require, g.arg = rfsm, ctx, require, self.sandbox.table()
        self.chunkname = "statechart.lua"
        self.sources: dict[str, str] = {}
        self._entries = 0  # fields of the file's state tables read so far (bounded: the file is another's)
        self._depth = 0  # calls into Lua under way (a hook of a statechart that Lua code steps)
        self.loading = False
        self.exit_code: Any = None  # a script's os.exit(code)

    # --- loading ---------------------------------------------------------------------------------
    def load(self, source: str, chunkname: str) -> State:
        root = self.run(source, chunkname)
        if root is None:
            raise FsmModelError(f"{chunkname}: the file returned no state, it ran {len(self.host.statecharts)} "
                                "statechart(s) itself with rfsm.init (a script: run it with etasl fsm run)")
        return root

    def run(self, source: str, chunkname: str) -> State | None:
        """Runs the file; the root state it returns (None: a script that made statecharts itself)."""
        self.chunkname = chunkname
        self.sources[chunkname] = source
        function, message = self.sandbox.load("--" + source if source.startswith("#") else source, f"@{chunkname}")
        if function is None:
            raise FsmModelError(f"{message} (a Lua syntax error)")
        what = f"statechart {chunkname} (loading)"
        with watchdog.guard(what, watchdog.outside_bound(self.limits.load_seconds)):
            self.loading = True
            try:
                results = self.call(function, where=f"{chunkname}", what=what)
            except ScriptExit as end:
                results, self.exit_code = (), end.args[0] if end.args and end.args[0] is not None else True
            finally:
                self.loading = False
            root = results[0] if results else None
            if root is None and self.host.statecharts:
                model = None
            elif self.helpers.kind(root) != "state":
                raise FsmModelError(f"{chunkname}: the file must return the root state (return rfsm.state{{...}}), "
                                    f"it returned {lua_kind(root)}")
            else:
                model = self.convert(root)
        self.sandbox.limits = LuaLimits(self.limits.max_memory, self.limits.hook_instructions, self.limits.hook_seconds)
        return model

    def convert(self, table: Any) -> State:
        """A model table (the root state) as a State, with the root's options."""
        notes: list[str] = []
        model = self._state(table, "root", notes)
        model.notes.extend(notes)
        model.options.update(self._root_options(table))
        model.host = self
        return model

    def _root_options(self, table: Any) -> dict[str, Any]:
        fields, flags, options = dict(table.items()), self.helpers.flags, {}
        if "idle_hook" in fields:
            raise FsmModelError(f"{self._field_where(table, 'idle_hook')}: the root state's field idle_hook (rFSM "
                                "calls it instead of going idle, a debugging aid) is not supported: a statechart's run "
                                "returns when it is idle")
        if "getevents" in fields:
            hook = self._hook(fields["getevents"], "getevents", "the root state")
            options["getevents"] = hook
        printers = {level: p for level in PRINTERS
                    if (p := self.printer(fields.get(level), level, self._field_where(table, level))) is not None}
        if printers:
            options["printers"] = printers
        if flags.emem:
            options["emem"] = True
        if flags.checkevents:
            options["checkevents"] = True
        if flags.gettime is not None:
            options["clock"] = _LuaClock(self, flags.gettime, flags.gettime_line or self.chunkname)
        return options

    def printer(self, value: Any, level: str, where: str) -> Callable[..., Any] | None:
        """A root printer field: a function, true (print) or false/nil (none)."""
        if value is None or value is False:
            return None
        if value is True:
            return _LuaHook(self, self.helpers.print_parts, "printer", level)
        if lupa.lua_type(value) == "function":
            return _LuaHook(self, value, "printer", level)
        raise FsmModelError(f"{where}: field {level} must be a function, true or false, got {lua_kind(value)}")

    def _state(self, table: Any, fqn: str, notes: list[str]) -> State:
        if fqn.count(".") >= MAX_DEPTH:
            raise FsmModelError(f"{self.chunkname}: state {fqn[:80]}...: states nest more than {MAX_DEPTH} deep")
        if self.helpers.kind(table) == "seqand":
            return self._seqand(table, fqn)
        hooks, children, listed = {}, {}, []
        for position, (key, value) in enumerate(table.items()):
            self._entries += 1
            if self._entries > MAX_NODES + MAX_TRANSITIONS:
                raise FsmModelError(f"{self.chunkname}: state {fqn}: the statechart has more than "
                                    f"{MAX_NODES + MAX_TRANSITIONS:,} states, connectors, transitions and fields")
            kind = self.helpers.kind(value)
            if isinstance(key, str) and key in ("entry", "exit", "doo"):
                hooks[key] = self._hook(value, key, f"state {fqn}")
            elif kind == "transition":
                listed.append(((key, 0) if isinstance(key, (int, float)) else (float("inf"), position), value))
            elif isinstance(key, (int, float)):
                what = f"an rfsm.{kind} without a name" if kind else lua_kind(value)
                raise FsmModelError(f"{self._where(table, f'state {fqn}')}: element {key} of its list part is {what}; "
                                    "the list part holds transitions (rfsm.trans{...}), sub-states need a name")
            elif kind in ("state", "connector", "seqand"):
                children[self._name(key, fqn)] = value
            else:
                self._note_field(key, value, fqn, notes)
        transitions = [self._transition(t, fqn, notes) for _, t in sorted(listed, key=lambda item: item[0])]
        ordered = _order(children, transitions)
        nodes = {name: (Connector() if self.helpers.kind(children[name]) == "connector" else
                        self._state(children[name], f"{fqn}.{name}", notes)) for name in ordered}
        if "doo" in hooks and nodes:
            raise FsmModelError(f"{self._where(table, f'state {fqn}')} has sub-states and a doo function; only leaf "
                                "states may have a doo")
        return State(hooks.get("entry"), hooks.get("exit"), hooks.get("doo"), nodes, transitions)

    def _seqand(self, table: Any, fqn: str) -> State:
        """rfsm.ext.seqand{...}: a leaf state running its sub-statecharts (see etasl.fsm.seqand)."""
        fields, where = dict(table.items()), self._where(table, f"seqand state {fqn}")
        regions: dict[str, Statechart] = {}
        for key, value in fields.items():
            ref = self.host.statechart_of(value)
            if ref is not None:
                regions[str(key)] = ref
            elif key not in SEQAND_FIELDS:
                raise FsmModelError(f"{where}: field {key!r} is not a sub-statechart (rfsm.init{{...}}) nor one of "
                                    f"{', '.join(SEQAND_FIELDS)}")
        order = fields.get("order")
        listed = [order[i] for i in range(1, len(order) + 1)] if lupa.lua_type(order) == "table" else []
        for name in listed:
            if name not in regions:
                raise FsmModelError(f"{where}: 'order' names {name!r}, which is not one of its sub-statecharts "
                                    f"({', '.join(sorted(regions)) or 'none'})")
        names = list(dict.fromkeys(listed)) + sorted(set(regions) - set(listed))
        steps = float("inf") if fields.get("run") else fields.get("step", 1)
        hooks = {k: self._hook(fields[k], k, f"state {fqn}") for k in ("entry", "exit") if k in fields}
        if fields.get("seqanddbg"):
            self.sandbox.globals.print(f"seqand {fqn}: order " + ", ".join(names))
        try:
            seqand = SeqAnd([regions[n] for n in names], steps, fields.get("idle_doo", True) is not False,
                            hooks.get("entry"), hooks.get("exit"))
        except FsmModelError as error:
            raise FsmModelError(f"{where}: {error}") from None
        return State(seqand.entry, seqand.exit, seqand.doo)

    def _name(self, key: Any, fqn: str) -> str:
        try:
            check_node_name(key)
        except FsmModelError as error:
            raise FsmModelError(f"{self.chunkname}: in state {fqn}: {error}") from None
        return key

    def _note_field(self, key: Any, value: Any, fqn: str, notes: list[str]) -> None:
        if fqn == "root" and key in PRINTERS + ("getevents", "idle_hook"):
            return
        if lupa.lua_type(value) == "function":
            notes.append(f"{self.chunkname}: state {fqn}: the function in field {key!r} is not a hook "
                         "(entry, exit, doo) and is never called")

    def _transition(self, table: Any, fqn: str, notes: list[str]) -> Transition:
        fields = dict(table.items())
        where = f"{self._where(table, 'transition')} in state {fqn}"
        if "event" in fields:
            notes.append(f"{where}: field 'event' has no meaning, did you mean 'events'?")
        for key in fields:
            if key not in TRANSITION_FIELDS and key != "event":
                notes.append(f"{where}: unknown field {key!r} (a transition has {', '.join(TRANSITION_FIELDS)})")
        for key in ("src", "tgt"):
            if lupa.lua_type(fields.get(key)) is not None:
                raise FsmModelError(f"{where}: field {key} must be a state or connector name, got "
                                    f"{lua_kind(fields[key])}")
        label = f"transition {fields.get('src')!r} -> {fields.get('tgt')!r} in state {fqn}"
        events = fields.get("events")
        if lupa.lua_type(events) == "table":
            entries = dict(events.items())  # raw: an __index of the file's does not run here
            events = [self._event(entries.get(i), label, where) for i in range(1, len(events) + 1)]
        elif lupa.lua_type(events) is not None:
            raise FsmModelError(f"{where}: field events must be a table of events or an event name, got "
                                f"{lua_kind(events)}")
        guard = self._hook(fields["guard"], "guard", label) if "guard" in fields else None
        effect = self._hook(fields["effect"], "effect", label) if "effect" in fields else None
        try:
            return trans(src=fields.get("src"), tgt=fields.get("tgt"), events=events, guard=guard, effect=effect,
                         pn=fields.get("pn", 0))
        except FsmModelError as error:
            raise FsmModelError(f"{where}: {error}") from None

    def _event(self, value: Any, label: str, where: str) -> Any:
        """An event of a transition: a name, a predicate (a function) or a time event of rfsm.timeevent."""
        kind = lupa.lua_type(value)
        if kind is None and isinstance(value, (int, float)) and not isinstance(value, bool):
            return self.sandbox.globals.tostring(value)
        if kind is None:
            return value
        if kind == "function":
            return self._hook(value, "predicate", label)
        if self.helpers.kind(value) == "timeevent":
            fields = dict(value.items())
            name = f"{fields['type']}({fields['id']})"
            at = self._where(value, where)
            if "gettimeout" in fields:
                timeout = self._hook(fields["gettimeout"], "timeout", label)
                return TimeEvent(name, 0.0, fields["kind"] == "at", timeout, fields["id"])
            try:
                seconds = _seconds(fields["seconds"], name)
            except FsmModelError as error:
                raise FsmModelError(f"{at}: {error}") from None
            return TimeEvent(name, seconds, fields["kind"] == "at", None, fields["id"])
        raise FsmModelError(f"{where}: field events must hold event names, predicates (functions) or time events "
                            f"(rfsm.timeevent.e_after), got {lua_kind(value)}")

    def _hook(self, value: Any, kind: str, where: str) -> Any:
        if lupa.lua_type(value) != "function":
            raise FsmModelError(f"{self.chunkname}: {where}: field {kind} must be a function, got {lua_kind(value)}")
        if kind == "doo":
            return _LuaDoo(self, value)
        return _LuaHook(self, value, kind)

    def _where(self, table: Any, what: str) -> str:
        """file:line of where an element was made (by rfsm.state{...} and the like), and what it is."""
        return f"{self.helpers.where(table) or self.chunkname}: {what}"

    def _field_where(self, table: Any, key: str) -> str:
        """file:line of ``key = ...`` in an element (searched from where it was made, or in the whole
        file when that is not known: ``return rfsm.state{...}`` is a tail call, which leaves no line)."""
        made = self.helpers.where(table)
        file, line = made.rsplit(":", 1) if made else (self.chunkname, "1")
        pattern = re.compile(rf"(?<![\w.]){re.escape(key)}\s*=(?!=)")
        lines = self.sources.get(file, "").splitlines()
        for number in range(int(line), len(lines) + 1):
            if pattern.search(lines[number - 1].split("--", 1)[0]):
                return f"{file}:{number}"
        return made or file

    # --- calling Lua -----------------------------------------------------------------------------
    def call(self, function: Any, *args: Any, where: str = "", what: str = "") -> tuple[Any, ...]:
        """Calls a Lua function under the hook limits (inside another call: under that call's)."""
        out = self.sandbox.table()
        self._depth += 1
        try:
            if self._depth > 1:
                self.helpers.protected(out, function, *args)
                if not out.ok:
                    error = out.err
                    self._raise("python" if isinstance(error, BaseException) else "lua", error, where)
            else:
                ok, kind, error, file, line, _tb = self.sandbox.run(self.helpers.capture, out, function, *args,
                                                                    what=what or f"statechart {self.chunkname}")
                if not ok:
                    self._raise(kind, error, where, f"{file}:{line}" if file and line else None)
        finally:
            self._depth -= 1
        packed = out.r
        return tuple(packed[i] for i in range(1, packed.n + 1))

    def resume(self, resumer: Any, *args: Any, what: str = "") -> tuple[str, tuple[Any, ...]]:
        """Resumes a doo coroutine under the hook limits: (its status, the values it yielded)."""
        out = self.sandbox.table()
        self.call(resumer, out, *args, what=what)
        packed = out.r
        if not packed[1]:
            error = packed[2]
            if isinstance(error, BaseException):
                raise error
            raise LuaError(str(error))
        return out.status, tuple(packed[i] for i in range(2, packed.n + 1))

    def coroutine(self, function: Any) -> Any:
        """A Lua function that resumes a new coroutine of ``function`` (see ``resume``)."""
        return self.call(self.helpers.coroutine, function)[0]

    def _raise(self, kind: str, error: Any, where: str, position: str | None = None) -> None:
        """Errors while loading (``where`` is the file) are model errors; in hooks, Lua errors are
        LuaError and Python errors (e.g. of ctx:activate_cmd) are raised as they are. A Python error
        while loading is shown at the file:line (``position``) that called it."""
        if kind == "python" and isinstance(error, BaseException) and (not where or isinstance(error, ScriptExit)):
            raise error
        if kind == "limit":
            text = self.sandbox.limits.describe(self.sandbox.exhausted() or "instructions")
        elif kind == "memory":
            text = f"the memory limit of {self.limits.max_memory / 2**20:g} MiB for Lua was exceeded"
        elif kind == "python" and isinstance(error, BaseException):
            text = str(error) if isinstance(error, FsmError) else f"{type(error).__name__}: {error}"
            text = f"{position}: {text}" if position and not text.startswith(position) else text
        else:
            text = str(error)
        if where:
            raise FsmModelError(text if text.startswith(f"{where}:") else f"{where}: {text}")
        raise LuaError(text)

    # --- views of engine objects for Lua hooks -----------------------------------------------------
    def view(self, obj: Any) -> Any:
        """The Lua view of the running statechart (obj a Statechart), a node or a transition of it."""
        if isinstance(obj, Statechart):
            return self.host.view(obj, None)
        statechart = running()
        if statechart is None:
            raise FsmError("a Lua hook runs only while its statechart steps")
        return self.host.view(statechart, obj)

    def events(self, events: list[str]) -> Any:
        return self.sandbox.table(*events)

    def hook_name(self, kind: str, of: Any) -> str:
        """What a watchdog says runs: the file and the hook (e.g. 'entry of state root.moving')."""
        target = of.label() if isinstance(of, MTransition) else f"state {getattr(of, 'fqn', of)}"
        return f"statechart {self.chunkname}: {kind} of {target}"


class _LuaHook:
    """A Lua function called with rFSM's arguments: entry, exit, guard, effect, an event predicate,
    a time event's timeout, getevents or a printer."""

    def __init__(self, runtime: LuaStatechartRuntime, function: Any, kind: str, level: str = ""):
        self.runtime, self.function, self.kind, self.level = runtime, function, kind, level

    def __call__(self, *args: Any) -> Any:
        rt = self.runtime
        if self.kind == "guard":
            tr, events = args
            result = rt.call(self.function, rt.view(tr), rt.events(events), what=rt.hook_name("guard", tr))
            return None if not result or result[0] is None else result[0] is not False
        if self.kind == "effect":
            fsm, tr, kind, events = args
            rt.call(self.function, rt.view(fsm), rt.view(tr), kind, rt.events(events),
                    what=rt.hook_name("effect", tr))
            return None
        if self.kind in ("predicate", "timeout", "getevents", "printer"):
            return getattr(self, f"_{self.kind}")(*args)
        fsm, state, kind = args
        rt.call(self.function, rt.view(fsm), rt.view(state), kind, what=rt.hook_name(self.kind, state))
        return None

    def _predicate(self, event: str) -> bool:
        rt = self.runtime
        result = rt.call(self.function, event, what=f"statechart {rt.chunkname}: an event predicate")
        return bool(result) and result[0] is not None and result[0] is not False

    def _timeout(self, id: Any) -> Any:
        result = self.runtime.call(self.function, id, what=f"statechart {self.runtime.chunkname}: a timeout function")
        return result[0] if result else None

    def _getevents(self) -> list[str]:
        rt = self.runtime
        result = rt.call(self.function, what=f"statechart {rt.chunkname}: getevents")
        events, problem = _pair(rt.call(rt.helpers.event_list, result[0] if result else None))
        if events is None:
            raise FsmError(f"getevents of the root state: {problem}")
        return [events[i] for i in range(1, len(events) + 1)]

    def _printer(self, *parts: Any) -> None:
        self.runtime.call(self.function, *parts, what=f"statechart {self.runtime.chunkname}: the {self.level} printer")


def _pair(values: tuple[Any, ...]) -> tuple[Any, Any]:
    return (values + (None, None))[:2]


class _LuaClock:
    """A Lua file's ``set_gettime_hook(f)`` as a clock in seconds: ``f`` returns nanoseconds (rFSM since
    2024), or seconds and nanoseconds (``return os.time(), 0``, ``rtt.getTime``: the rFSM before)."""

    def __init__(self, runtime: LuaStatechartRuntime, function: Any, where: str):
        self.runtime, self.function, self.where = runtime, function, where

    def __call__(self) -> float:
        result = self.runtime.call(self.function, what=f"statechart {self.runtime.chunkname}: the gettime hook")
        value = result[0] if result else None
        if not _is_number(value):
            raise FsmError(f"{self.where}: the gettime hook (set_gettime_hook) returned {lua_kind(value)}, not a time "
                           "in nanoseconds (or seconds and nanoseconds)")
        if len(result) >= 2 and result[1] is not None:
            if not _is_number(result[1]):
                raise FsmError(f"{self.where}: the gettime hook (set_gettime_hook) returned seconds and "
                               f"{lua_kind(result[1])}, not seconds and nanoseconds")
            return value + result[1] / NS_PER_S
        return value / NS_PER_S


def _is_number(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, float)) and value == value


class _LuaDoo:
    """A Lua doo: each call starts a fresh coroutine, resumed once per engine resume."""

    def __init__(self, runtime: LuaStatechartRuntime, function: Any):
        self.runtime, self.function = runtime, function

    def __call__(self, fsm: Any, state: Any, kind: str) -> Iterator[bool]:
        return self._resumes(fsm, state, kind)

    def _resumes(self, fsm: Any, state: Any, kind: str) -> Iterator[bool]:
        rt = self.runtime
        what = rt.hook_name("doo", state)
        coroutine = rt.coroutine(self.function)
        status, values = rt.resume(coroutine, rt.view(fsm), rt.view(state), kind, what=what)
        while status != "dead":
            yield bool(values and values[0])
            status, values = rt.resume(coroutine, what=what)


def _order(children: dict[str, Any], transitions: list[Transition]) -> list[str]:
    """Sub-node names by first mention (local or relative reference) in the transitions, then by name."""
    heads = [ref[1:].split(".")[0] if ref.startswith(".") else ref for t in transitions for ref in (t.src, t.tgt)]
    mentioned = [name for name in heads if name in children]
    first = list(dict.fromkeys(mentioned))
    return first + sorted(set(children) - set(first))
